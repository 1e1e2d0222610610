"""Speed and accuracy of every method on the same pairs, in one process: ``farm-stereo bench``.

:func:`bench_pairs` renders (or makes) the pairs with their true disparity, :func:`run_benchmark`
times every method on them, interleaved, and :func:`build_report` / :func:`format_report` turn
the runs into figures, a Markdown table and the verdict on the speed targets.
"""

from .accuracy import TOLERANCE_PX, Accuracy, accuracy_of
from .errors import BenchmarkError
from .pairs import FARM_SCENES, BenchPair, bench_pairs, farm_pairs, plane_pairs
from .plane import PLANE_CALIBRATION, plane_pair
from .report import TARGET_RATIO, TARGET_TOTAL_MS, build_report, format_report
from .runner import MethodRun, run_benchmark
from .system import machine_info

__all__ = [
    'FARM_SCENES',
    'PLANE_CALIBRATION',
    'TARGET_RATIO',
    'TARGET_TOTAL_MS',
    'TOLERANCE_PX',
    'Accuracy',
    'BenchPair',
    'BenchmarkError',
    'MethodRun',
    'accuracy_of',
    'bench_pairs',
    'build_report',
    'farm_pairs',
    'format_report',
    'machine_info',
    'plane_pair',
    'plane_pairs',
    'run_benchmark',
]

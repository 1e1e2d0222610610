"""The paper's tables over a synthetic suite with exact ground truth.

:func:`paper_suite` lists scenes shaped like the paper's 60 field pairs (plus watery ones),
:func:`evaluate` renders each once and runs every method on it, and :func:`write_report` and
:func:`write_figures` write results.md, results.json and the figures. The measures themselves
are in :mod:`.metrics`.
"""

from .errors import EvaluationError
from .figures import FIGURE_FILES, write_figures
from .metrics import (
    ACCURACY_THRESHOLDS_PX,
    DenseErrors,
    MatchAccuracy,
    PointError,
    block_uniformity,
    both_views,
    dense_errors,
    depth_accuracy,
    error_by_distance,
    matching_accuracy,
    point_errors,
)
from .report import markdown_report, write_report
from .runner import EvaluationRun, MethodRecord, evaluate
from .suite import SuiteScene, paper_suite, quick_suite
from .tables import Summary, Target, summarize, targets

__all__ = [
    'ACCURACY_THRESHOLDS_PX',
    'FIGURE_FILES',
    'DenseErrors',
    'EvaluationError',
    'EvaluationRun',
    'MatchAccuracy',
    'MethodRecord',
    'PointError',
    'Summary',
    'SuiteScene',
    'Target',
    'block_uniformity',
    'both_views',
    'dense_errors',
    'depth_accuracy',
    'error_by_distance',
    'evaluate',
    'markdown_report',
    'matching_accuracy',
    'paper_suite',
    'point_errors',
    'quick_suite',
    'summarize',
    'targets',
    'write_figures',
    'write_report',
]

"""Running every method on the same pairs, interleaved, in one process.

Each method has one :class:`~farm_stereo_depth.pipeline.StereoPipeline` for the whole run, fed
the pairs one after another as a camera would feed frames. A first untimed round over all pairs
and methods warms up imports, caches and scratch buffers; then in every timed round each method
in turn runs all the pairs. Rounds interleave the methods, so that a change of machine load
(other processes on the shared cores) falls on all of them alike, while within a round a method
runs pair after pair as it would in a node. Alternating the methods pair by pair instead let
SIFT and SGBM evict ``improved``'s working set between two of its frames (on this project's VM,
four farm pairs: 51 to 54 ms median against 39 to 49 ms in blocks), and no deployment runs two
methods at once.
Accuracy is that of the last round. After each pair, the road stage runs on the method's depth
map (one :class:`~farm_stereo_depth.road.RoadEstimator` per method, fed the pairs 1/30 s apart
as a node would be): its time is the ``road`` entry of the timings, outside ``total``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import statistics

from ..pipeline import METHODS, PipelineParams, StereoPipeline
from ..road import RoadEstimator
from .accuracy import Accuracy, accuracy_of
from .errors import BenchmarkError
from .pairs import BenchPair

__all__ = ['ROAD_STAGE', 'MethodRun', 'run_benchmark']

#: The road stage's entry in the timings (after the pipeline's ``total``, not part of it).
ROAD_STAGE = 'road'
#: Stamps of the pairs fed to the road stage: 30 Hz.
_FRAME_NS = 33_333_333


@dataclass(frozen=True)
class MethodRun:
    """What one method did over the run.

    Attributes
    ----------
    method : str
    timings_ms : list of dict
        The result's ``timings_ms`` of every timed run (rounds x pairs).
    accuracy : Accuracy
        Added up over the pairs, from the last round.

    """

    method: str
    timings_ms: list[dict[str, float]]
    accuracy: Accuracy

    def median_ms(self, stage: str) -> float:
        """Median time of ``stage`` over the timed runs that have it (NaN if none)."""
        values = [t[stage] for t in self.timings_ms if stage in t]
        return statistics.median(values) if values else float('nan')

    @property
    def stages(self) -> list[str]:
        """Stages in the order they ran, ``total`` last (and ``road``, after it, if run)."""
        seen: dict[str, None] = {}
        for timings in self.timings_ms:
            for stage in timings:
                if stage not in ('total', ROAD_STAGE):
                    seen.setdefault(stage, None)
        road = any(ROAD_STAGE in t for t in self.timings_ms)
        return [*seen, 'total', *((ROAD_STAGE,) if road else ())]


def run_benchmark(pairs: Sequence[BenchPair], methods: Sequence[str], *, repeats: int,
                  threads: int = 2,
                  progress: Callable[[str], None] | None = None) -> list[MethodRun]:
    """Time ``methods`` on ``pairs``: one warm-up round, then ``repeats`` timed rounds.

    Raises
    ------
    BenchmarkError
        If there is no pair, an unknown method, or ``repeats`` is not positive.

    """
    if not pairs:
        raise BenchmarkError('the benchmark needs at least one pair')
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        msg = f'methods must be some of {", ".join(METHODS)}, got {", ".join(methods) or "none"}'
        raise BenchmarkError(msg)
    if repeats < 1:
        msg = f'repeats must be at least 1, got {repeats}'
        raise BenchmarkError(msg)
    pipelines = {m: StereoPipeline(PipelineParams.for_method(m), threads=threads) for m in methods}
    roads = {m: RoadEstimator() for m in methods}
    frames = dict.fromkeys(methods, 0)
    timings: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    accuracy = {m: Accuracy(0, 0, 0, 0, 0) for m in methods}
    try:
        for round_index in range(repeats + 1):
            if progress is not None:
                progress('warm-up round' if round_index == 0
                         else f'round {round_index} of {repeats}')
            last = round_index == repeats
            for method, pipeline in pipelines.items():
                for pair in pairs:
                    result = pipeline.process(pair.left, pair.right, pair.calibration)
                    frames[method] += 1
                    road = roads[method].update(result.depth_m, pair.calibration,
                                                stamp_ns=frames[method] * _FRAME_NS,
                                                images=(pair.left, pair.right),
                                                matches=(result.matches.left_xy,
                                                         result.matches.depth_m))
                    if round_index > 0:
                        timings[method].append({**result.timings_ms,
                                                ROAD_STAGE: road.timings_ms['total']})
                    if last:
                        accuracy[method] = accuracy[method].plus(
                            accuracy_of(result, pair.disparity_gt_px))
    finally:
        for pipeline in pipelines.values():
            pipeline.close()
    return [MethodRun(m, timings[m], accuracy[m]) for m in methods]

"""The work on one stereo pair of a bag: decode, run the pipeline, build outputs, measure.

A :class:`PairJob` holds only bytes and names, so that it can go to a worker process; the
:class:`PairDone` that comes back holds the serialized output messages, the pair's
:class:`FrameRecord` and, when asked, a small :class:`Snapshot` for the report. A pair that
cannot be decoded or processed comes back ``rejected`` with the reason; nothing is raised for
bad data.

A :class:`~farm_stereo_depth.pipeline.StereoPipeline` carries the automatic Canny threshold
from one frame to the next (it warm-starts the search), so a pair's result depends on the pairs
processed before it by the same pipeline. To make the results of a bag the same whatever runs
them (one process, several, or the actors of ``fleet process``), a bag is cut into chunks of
:data:`CHUNK_PAIRS` consecutive pairs (pairs ``0..15``, ``16..31``, ...), each chunk is run by
one worker in order, and the worker starts a new pipeline at the first pair of every chunk: a
pair's result then depends only on the pairs before it in its own chunk. The new pipeline costs
one cold threshold search (about 1 ms) per chunk; the compiled kernels stay loaded.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import signal
from typing import Any

import numpy as np

from .accuracy import Accuracy, depth_accuracy, gt_depth_from_message
from .frames import FrameRecord
from .report import Snapshot

__all__ = ['CHUNK_PAIRS', 'PairDone', 'PairJob', 'PairWorker', 'chunk_of', 'init_pool_worker',
           'run_pool_chunk', 'run_pool_job']

#: Width of the pictures kept for the report, px.
SNAPSHOT_WIDTH_PX = 320

#: Consecutive pairs run by one pipeline from a fresh start (see the module docstring).
CHUNK_PAIRS = 16


def chunk_of(index: int, chunk_pairs: int = CHUNK_PAIRS) -> int:
    """Return the chunk a pair belongs to."""
    return index // chunk_pairs


@dataclass(frozen=True)
class PairJob:
    """One left/right pair to process, as the bag holds it."""

    index: int
    stamp_ns: int
    log_time_ns: int
    left: bytes
    left_type: str
    right: bytes
    right_type: str
    left_info: bytes | None
    right_info: bytes | None
    depth_gt: bytes | None = None
    depth_gt_type: str | None = None
    snapshot: bool = False


@dataclass(frozen=True)
class PairDone:
    """What came of one pair.

    Attributes
    ----------
    record : FrameRecord
        The row of ``frames.csv``.
    outputs : dict of str to bytes
        Serialized ``depth``, ``points2``, ``disparity`` and ``diagnostics``; empty when
        rejected.
    snapshot : Snapshot or None
        Pictures for the report, when the job asked for them.
    depth_m, calibration, header
        The dense depth map, the calibration and the left image's stamp (sec, nanosec) and
        frame_id, for the road stage (None when rejected).
    grey : (ndarray, ndarray) or None
        The pair in grey (uint8), for the road stage's check of its obstacles against the
        images (grey: a third of the RGB images' bytes between processes).
    matches : (ndarray, ndarray) or None
        The kept matches' left points and depths, for the same check.

    """

    job_index: int
    stamp_ns: int
    log_time_ns: int
    record: FrameRecord
    outputs: dict[str, bytes]
    snapshot: Snapshot | None = None
    depth_m: Any = None
    calibration: Any = None
    header: tuple[int, int, str] | None = None
    grey: tuple[Any, Any] | None = None
    matches: tuple[Any, Any] | None = None


def _shrink(image: Any) -> Any:
    step = max(1, math.ceil(image.shape[1] / SNAPSHOT_WIDTH_PX))
    return np.ascontiguousarray(image[::step, ::step])


class PairWorker:
    """Process pairs with one pipeline (kept between pairs).

    Parameters
    ----------
    params : PipelineParams
        The pipeline's parameters.
    node_name : str
        Name in the diagnostics status (``'<node_name>: pipeline'``).
    threads : int
        Pipeline threads (1 or 2; the results are the same).
    chunk_pairs : int
        A new pipeline starts at every pair whose index is a multiple of this.

    """

    def __init__(self, params: Any, node_name: str = 'bag_process', *, threads: int = 2,
                 chunk_pairs: int = CHUNK_PAIRS) -> None:
        from ..pipeline import StereoPipeline
        from ..pipeline.warmup import warm_up

        if isinstance(chunk_pairs, bool) or not isinstance(chunk_pairs, int) or chunk_pairs < 1:
            msg = f'chunk_pairs must be a positive integer, got {chunk_pairs!r}'
            raise ValueError(msg)
        self.params = params
        self.node_name = node_name
        self.warmup_s = warm_up(params)  # before the first pair, so that no pair pays it
        self.threads = threads
        self.chunk_pairs = chunk_pairs
        self.pipeline = StereoPipeline(params, threads=threads)
        self._fresh = True  # the pipeline has processed nothing yet
        self._calibrations: dict[tuple[bytes, bytes], Any] = {}

    def close(self) -> None:
        """End the pipeline's worker thread (the worker stays usable)."""
        self.pipeline.close()

    def _start_chunk(self) -> None:
        """Start from a new pipeline, so that nothing of earlier pairs carries over."""
        from ..pipeline import StereoPipeline

        if not self._fresh:
            self.pipeline.close()
            self.pipeline = StereoPipeline(self.params, threads=self.threads)

    def run_chunk(self, jobs: Sequence[PairJob]) -> list[PairDone]:
        """Process the consecutive jobs of one chunk, in order."""
        return [self.run(job) for job in jobs]

    def _calibration(self, job: PairJob, classes: dict[str, Any]) -> tuple[Any, Any]:
        from ..ros.camera_info import calibration_from_camera_info

        if job.left_info is None or job.right_info is None:
            side = 'left' if job.left_info is None else 'right'
            raise _Rejected(f'no {side} camera_info before this pair')
        key = (job.left_info, job.right_info)
        cached = self._calibrations.get(key)
        if cached is None:
            info_class = classes['sensor_msgs/msg/CameraInfo']
            left_info = _deserialize(job.left_info, info_class, 'left camera_info')
            right_info = _deserialize(job.right_info, info_class, 'right camera_info')
            cached = (calibration_from_camera_info(left_info, right_info),
                      (int(left_info.width), int(left_info.height)))
            if len(self._calibrations) > 16:
                self._calibrations.clear()
            self._calibrations[key] = cached
        return cached

    def run(self, job: PairJob) -> PairDone:
        """Process one pair; bad data gives a rejected record, never an exception."""
        from ..pipeline import PipelineError
        from ..ros.errors import RosLayerError

        if job.index % self.chunk_pairs == 0:
            self._start_chunk()
        self._fresh = False
        record = FrameRecord(index=job.index, stamp_ns=job.stamp_ns)
        try:
            return self._run(job, record)
        except _Rejected as exc:
            reason = str(exc)
        except (RosLayerError, PipelineError) as exc:
            reason = ' '.join(str(exc).split())
        record.status = f'rejected: {reason}'
        return PairDone(job.index, job.stamp_ns, job.log_time_ns, record, {})

    def _run(self, job: PairJob, record: FrameRecord) -> PairDone:
        from rclpy.serialization import serialize_message

        from ..road.evidence import grey_u8
        from ..ros.image_codec import compressed_msg_to_rgb8, to_rgb8
        from ..ros.outputs import build_outputs
        from .msgtypes import CAMERA_INFO, COMPRESSED_IMAGE, message_class

        classes = {name: message_class(name) for name in {job.left_type, job.right_type,
                                                          CAMERA_INFO}}
        calibration, info_size = self._calibration(job, classes)
        messages = [_deserialize(job.left, classes[job.left_type], 'left image'),
                    _deserialize(job.right, classes[job.right_type], 'right image')]
        images = [compressed_msg_to_rgb8(m) if t == COMPRESSED_IMAGE else to_rgb8(m)
                  for m, t in zip(messages, (job.left_type, job.right_type), strict=True)]
        size = (images[0].shape[1], images[0].shape[0])
        if info_size[0] > 0 and info_size[1] > 0 and size != info_size:
            raise _Rejected(f'image of {size[0]}x{size[1]} px but camera_info says '
                            f'{info_size[0]}x{info_size[1]}')
        result = self.pipeline.process(images[0], images[1], calibration)
        outputs = build_outputs(result, images[0], calibration, messages[0].header, self.params)

        depth = result.depth_m
        valid = np.isfinite(depth)
        record.left_features = int(result.left_points.shape[0])
        record.right_features = int(result.right_points.shape[0])
        record.initial_matches = int(result.initial_match_count)
        record.matches = int(result.matches.count)
        record.energy_kept_percent = 100.0 * float(result.energy_kept_ratio)
        record.uniformity_left_percent = float(result.uniformity_left.percent)
        record.uniformity_right_percent = float(result.uniformity_right.percent)
        record.canny_high_threshold = float(result.canny_high_threshold)
        record.depth_valid_percent = 100.0 * float(valid.mean())
        record.median_depth_m = float(np.median(depth[valid])) if valid.any() else math.nan
        record.timings_ms = dict(result.timings_ms)
        record.time_total_ms = float(result.timings_ms.get('total', math.nan))

        gt = None
        if job.depth_gt is not None and job.depth_gt_type is not None:
            gt_msg = _deserialize(job.depth_gt, message_class(job.depth_gt_type),
                                  'ground-truth depth')
            gt = gt_depth_from_message(gt_msg, job.depth_gt_type)
            if gt.shape != depth.shape:
                record.accuracy = Accuracy.unknown()
            else:
                record.accuracy = depth_accuracy(
                    result.matches.left_xy, result.matches.depth_m, depth, gt,
                    focal_baseline_px_m=calibration.focal_baseline_px_m)

        diagnostics = self._diagnostics(record, messages[0].header)
        serialized = {
            'depth': serialize_message(outputs.depth),
            'depth/camera_info': serialize_message(outputs.depth_info),
            'points2': serialize_message(outputs.points2),
            'disparity': serialize_message(outputs.disparity),
            'diagnostics': serialize_message(diagnostics),
        }
        snapshot = None
        if job.snapshot:
            snapshot = Snapshot(job.index, job.stamp_ns, _shrink(images[0]), _shrink(depth),
                                _shrink(gt) if gt is not None else None)
        header = messages[0].header
        return PairDone(job.index, job.stamp_ns, job.log_time_ns, record, serialized, snapshot,
                        depth_m=depth, calibration=calibration,
                        header=(int(header.stamp.sec), int(header.stamp.nanosec),
                                str(header.frame_id)),
                        grey=(grey_u8(images[0]), grey_u8(images[1])),
                        matches=(result.matches.left_xy, result.matches.depth_m))

    def _diagnostics(self, record: FrameRecord, header: Any) -> Any:
        from ..ros.diagnostics import TaskReport, to_diagnostic_array

        report = TaskReport('pipeline')
        report.merge_summary(0, f'{record.matches} matches')
        report.add('method', self.params.method)
        report.add('left features', record.left_features)
        report.add('right features', record.right_features)
        report.add('initial matches', record.initial_matches)
        report.add('matches', record.matches)
        report.add('uniformity left %', record.uniformity_left_percent)
        report.add('canny high threshold', record.canny_high_threshold)
        for stage, ms in record.timings_ms.items():
            report.add(f'time {stage} ms', ms)
        return to_diagnostic_array([report], node_name=self.node_name,
                                   hardware_id=str(header.frame_id), stamp=header.stamp)


class _Rejected(Exception):
    """A pair that cannot be processed, with the reason."""


def _deserialize(data: bytes, message_type: Any, what: str) -> Any:
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(data, message_type)
    except RuntimeError as exc:  # rclpy raises RMWError, a RuntimeError, for bad CDR.
        text = ' '.join(str(exc).split())[:120]
        raise _Rejected(f'{what} does not deserialize ({text})') from None


_POOL_WORKER: PairWorker | None = None


def init_pool_worker(params_dict: dict[str, Any], node_name: str,
                     chunk_pairs: int = CHUNK_PAIRS) -> None:
    """Set up a worker process (SIGINT and SIGTERM are left to the parent, which stops it)."""
    global _POOL_WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from ..pipeline import PipelineParams

    _POOL_WORKER = PairWorker(PipelineParams.from_mapping(params_dict), node_name,
                              chunk_pairs=chunk_pairs)


def run_pool_job(job: PairJob) -> PairDone:
    """Process one job in a worker process set up by :func:`init_pool_worker`."""
    if _POOL_WORKER is None:  # pragma: no cover - the pool's initializer always runs first.
        raise RuntimeError('worker process was not initialized')
    return _POOL_WORKER.run(job)


def run_pool_chunk(jobs: Sequence[PairJob]) -> list[PairDone]:
    """Process the jobs of one chunk in a worker process set up by :func:`init_pool_worker`."""
    if _POOL_WORKER is None:  # pragma: no cover - the pool's initializer always runs first.
        raise RuntimeError('worker process was not initialized')
    return _POOL_WORKER.run_chunk(jobs)

"""Getting the compiled kernels ready before the first real frame.

A process's first call of each compiled kernel loads it from numba's disk cache (a fraction of a
second in all), or compiles it when the cache is empty or stale (a first run on a machine: tens
of seconds on this project's 2-core VM). :func:`warm_up` makes that happen on a small generated
pair, so that a node's first camera frame, or a benchmark's first timed run, does not pay it.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from .calibration import Calibration
from .kernels import enabled
from .params import PipelineParams
from .run import StereoPipeline

__all__ = ['warm_up']

_SIZE_PX = (160, 120)
_SHIFT_PX = 12


def warm_up(params: PipelineParams | None = None) -> float:
    """Run the pipeline once on a small textured pair; return the seconds it took.

    Every kernel the method uses is then loaded (or compiled and cached). Without the compiled
    kernels there is nothing to load and this returns at once.
    """
    if not enabled():
        return 0.0
    start = time.perf_counter()
    width, height = _SIZE_PX
    rng = np.random.default_rng(0)
    texture = cv2.resize(rng.random((height // 4, (width + _SHIFT_PX) // 4, 3)).astype(
        np.float32), (width + _SHIFT_PX, height), interpolation=cv2.INTER_CUBIC)
    texture = np.clip(texture * 255.0, 0, 255).astype(np.uint8)
    # The right camera sees the texture shifted left: a disparity of _SHIFT_PX everywhere.
    left = np.ascontiguousarray(texture[:, :width])
    right = np.ascontiguousarray(texture[:, _SHIFT_PX:])
    calibration = Calibration(fx_px=200.0, fy_px=200.0, cx_px=width / 2, cy_px=height / 2,
                              baseline_m=0.1)
    base = params if params is not None else PipelineParams()
    with StereoPipeline(base, threads=1) as pipeline:
        pipeline.process(left, right, calibration)
    return time.perf_counter() - start

"""Step 7: depth and 3-D points from disparity.

``Z = fx * B / d``; ``X = (x - cx) Z / fx``, ``Y = (y - cy) Z / fy``, in the left camera's
optical frame (REP 103: z forward, x right, y down). A disparity that is not positive, or whose
depth would not fit a float32, has no depth: NaN (REP 117).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .calibration import Calibration

__all__ = ['depth_from_disparity', 'points_from_disparity', 'project']


def depth_from_disparity(disparity_px: NDArray[np.floating],
                         calibration: Calibration) -> NDArray[np.float32]:
    """Depth in metres of each disparity; NaN where the disparity is not positive or NaN."""
    d = np.asarray(disparity_px)
    if d.dtype != np.float32:
        d = d.astype(np.float64)
    # In the disparity's own float type: for a dense float32 map this makes no float64 copies
    # (~0.3 ms instead of ~0.8 ms at 640x480); the result is float32 either way.
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        depth = np.divide(d.dtype.type(calibration.focal_baseline_px_m), d)
    depth = np.asarray(depth, np.float32)
    # A depth beyond float32 (a tiny disparity) is as unknown as a disparity that is not positive.
    np.copyto(depth, np.float32(np.nan), where=~((d > 0) & np.isfinite(depth)))
    return depth


def points_from_disparity(xy: NDArray[np.floating], disparity_px: NDArray[np.floating],
                          calibration: Calibration) -> NDArray[np.float32]:
    """3-D points (M, 3) in metres of left image points ``xy`` (M, 2) with their disparities."""
    z = depth_from_disparity(disparity_px, calibration).astype(np.float64)
    x = (np.asarray(xy[:, 0], np.float64) - calibration.cx_px) * z / calibration.fx_px
    y = (np.asarray(xy[:, 1], np.float64) - calibration.cy_px) * z / calibration.fy_px
    return np.stack([x, y, z], axis=1).astype(np.float32)


def project(points_m: NDArray[np.floating], calibration: Calibration) -> NDArray[np.float64]:
    """Left image coordinates (M, 2) of 3-D points (M, 3); NaN for points not in front."""
    p = np.asarray(points_m, np.float64)
    with np.errstate(divide='ignore', invalid='ignore'):
        z = np.where(p[:, 2] > 0, p[:, 2], np.nan)
        u = calibration.fx_px * p[:, 0] / z + calibration.cx_px
        v = calibration.fy_px * p[:, 1] / z + calibration.cy_px
    return np.stack([u, v], axis=1)

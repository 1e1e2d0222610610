"""Sub-pixel refinement of matched disparities by 1-D least squares along the row.

The matcher's equiangular fit through the 5x5 descriptor cost leaves about 0.2 px of error
(median) on road texture. This step refines each match by Gauss-Newton on the sum of squared
differences of a window of the mean images, the right window sampled with linear interpolation
along the row at the current disparity; both windows are first brought to the same mean and
contrast, so the camera gain and offset difference does not bias the result. It moves a match by
at most ``max_step_px`` in all; a match whose window has no horizontal texture, or whose window
reaches past an image border in either image, is left as it is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['refine_disparity']

_MIN_GRADIENT_ENERGY = 1e-3


def refine_disparity(left_mean: NDArray[np.float32], right_mean: NDArray[np.float32],
                     xy: NDArray[np.floating], disparity_px: NDArray[np.float32], *,
                     half_width_px: int = 4, half_height_px: int = 2, iterations: int = 3,
                     max_step_px: float = 1.0) -> NDArray[np.float32]:
    """Refine the disparity of matches at integer left points.

    Parameters
    ----------
    left_mean, right_mean : ndarray of float32, shape (H, W)
        The mean images (step 1) of the pair.
    xy : ndarray, shape (N, 2)
        Left points, integer-valued.
    disparity_px : ndarray of float32, shape (N,)
        Their disparities, from the matcher.
    half_width_px, half_height_px : int
        The window is (2 * half_width + 1) x (2 * half_height + 1) px.
    iterations : int
        Gauss-Newton steps.
    max_step_px : float
        Largest total change; matches that would move farther keep their disparity.

    Returns
    -------
    ndarray of float32, shape (N,)

    """
    n = disparity_px.shape[0]
    if n == 0:
        return disparity_px.copy()
    height, width = left_mean.shape
    dx, dy = np.meshgrid(np.arange(-half_width_px, half_width_px + 1),
                         np.arange(-half_height_px, half_height_px + 1))
    dx, dy = dx.ravel(), dy.ravel()
    xs = np.asarray(xy[:, 0], np.int64)
    ys = np.asarray(xy[:, 1], np.int64)
    wx = np.clip(xs[:, None] + dx[None, :], 1, width - 2)
    wy = np.clip(ys[:, None] + dy[None, :], 0, height - 1)
    left_win = left_mean[wy, wx]
    gradient = 0.5 * (left_mean[wy, wx + 1] - left_mean[wy, wx - 1])
    left_win = left_win - left_win.mean(axis=1, keepdims=True)
    left_std = np.sqrt((left_win * left_win).mean(axis=1))
    gradient_energy = (gradient * gradient).sum(axis=1)
    flat_right = right_mean.ravel()
    d = disparity_px.astype(np.float64).copy()
    for _ in range(iterations):
        sample_x = wx - d[:, None]
        x0 = np.floor(sample_x)
        share = sample_x - x0
        x0i = np.clip(x0.astype(np.int64), 0, width - 2)
        base = wy * width + x0i
        right_win = (flat_right[base] * (1.0 - share) + flat_right[base + 1] * share)
        right_win = right_win - right_win.mean(axis=1, keepdims=True)
        right_std = np.sqrt((right_win * right_win).mean(axis=1))
        scale = np.where(right_std > 1e-6, left_std / np.maximum(right_std, 1e-6), 1.0)
        residual = right_win * scale[:, None] - left_win
        with np.errstate(invalid='ignore', divide='ignore'):
            step = (gradient * residual).sum(axis=1) / gradient_energy
        step = np.where(gradient_energy > _MIN_GRADIENT_ENERGY, step, 0.0)
        d += np.clip(step, -0.5, 0.5)
    # Windows that reach past an image border, on either side, are not refined.
    margin = half_width_px + max_step_px + 2
    inside = ((xs - margin >= 0) & (xs + margin < width) & (xs - disparity_px - margin >= 0)
              & (xs - disparity_px + margin < width) & (ys - half_height_px >= 0)
              & (ys + half_height_px < height))
    keep_initial = ~inside | ~np.isfinite(d) | (np.abs(d - disparity_px) > max_step_px)
    d[keep_initial] = disparity_px[keep_initial]
    return d.astype(np.float32)

"""Sub-pixel refinement of matched disparities by 1-D least squares along the row.

The matcher's equiangular fit through the 5x5 descriptor cost leaves about 0.2 px of error
(median) on road texture. This step refines each match by Gauss-Newton on the sum of squared
differences of a window of the mean images, the right window sampled with linear interpolation
along the row at the current disparity; both windows are first brought to the same mean and
contrast, so the camera gain and offset difference does not bias the result. It moves a match by
at most ``max_step_px`` in all; a match whose window has no horizontal texture, or whose window
reaches past an image border in either image, is left as it is.

Speed (640x480, this project's 2-core VM). The compiled kernel (:mod:`.kernels.refine`, used
when the kernels are on) takes ~1.2 ms for the ~4600 matches of a frame of the sample farm drive
(11x5 window, min of 10 runs on 4 frames; ~1.05 ms for their first 4000), where the numpy
version takes ~9 ms. Its values equal those of the direct formulation (interpolated, centred
windows) in float32 on those frames; the numpy version's float32 sums put it up to ~6e-4 px away.

The numpy version, the reference and the fallback: only matches whose windows stay inside both
images are computed (the others keep their disparity anyway), so no index is clipped; each
window row is one contiguous run of pixels, read for all matches by one fancy index of a strided
view; and since all pixels of a window share one sub-pixel shift, an iteration needs only three
sums per match (of the right window, of its square and of its product with the gradient), which
are mixes of sums over the gathered pixels, so neither the interpolated nor the residual window
is ever formed (the kernel does the same per match). The result is that of the direct
formulation up to float rounding (~3e-4 px at most on a scene), ~3x faster (3400 matches of a
farm scene: ~4.5 ms instead of ~12.7 ms). The images may be the exact channel sums (5 x the
mean, uint16): the fit ignores a common scale.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from . import kernels
from .kernels.refine import MIN_GRADIENT_ENERGY, refine_kernel

__all__ = ['refine_disparity']

#: Pixel types the compiled kernel reads as they are; others are converted to float32 first.
_KERNEL_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))


def _runs(image: NDArray[np.generic], ys: NDArray[np.int64], x0: NDArray[np.int64],
          length: int) -> NDArray[np.float32]:
    """Pixels ``x0 .. x0 + length - 1`` of rows ``ys`` of ``image``; ys (N, R), x0 (N, 1)."""
    height, width = image.shape
    view = as_strided(image, shape=(height, width - length + 1, length),
                      strides=(image.strides[0], image.strides[1], image.strides[1]),
                      writeable=False)
    return np.asarray(view[ys, x0], np.float32)


def refine_disparity(left_mean: NDArray[np.generic], right_mean: NDArray[np.generic],
                     xy: NDArray[np.floating], disparity_px: NDArray[np.float32], *,
                     half_width_px: int = 4, half_height_px: int = 2, iterations: int = 3,
                     max_step_px: float = 1.0) -> NDArray[np.float32]:
    """Refine the disparity of matches at integer left points.

    Parameters
    ----------
    left_mean, right_mean : ndarray, shape (H, W)
        The mean images (step 1) of the pair, or their channel sums (any common scale):
        uint8, uint16 or float32 (other types are read as float32).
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
    if left_mean.ndim != 2 or left_mean.shape != right_mean.shape:
        msg = (f'the two images must be (H, W) and of the same size, not {left_mean.shape} '
               f'and {right_mean.shape}')
        raise ValueError(msg)
    result = np.array(disparity_px, np.float32)
    n = result.shape[0]
    if n == 0:
        return result
    refine = _refine_compiled if kernels.enabled() else _refine_numpy
    return refine(left_mean, right_mean, xy, result, half_width_px=half_width_px,
                  half_height_px=half_height_px, iterations=iterations, max_step_px=max_step_px)


def _refine_numpy(left_mean: NDArray[np.generic], right_mean: NDArray[np.generic],
                  xy: NDArray[np.floating], result: NDArray[np.float32], *, half_width_px: int,
                  half_height_px: int, iterations: int,
                  max_step_px: float) -> NDArray[np.float32]:
    """:func:`refine_disparity` in numpy, the reference; refines ``result`` (N,) in place."""
    height, width = left_mean.shape
    xs = np.asarray(xy[:, 0], np.int64)
    ys = np.asarray(xy[:, 1], np.int64)
    # Windows that reach past an image border, on either side, are not refined.
    margin = half_width_px + max_step_px + 2
    inside = ((xs - margin >= 0) & (xs + margin < width) & (xs - result - margin >= 0)
              & (xs - result + margin < width) & (ys - half_height_px >= 0)
              & (ys + half_height_px < height))
    index = np.nonzero(inside)[0]
    if index.size == 0:
        return result
    xs, ys, d0 = xs[index], ys[index], result[index].astype(np.float64)
    rows = ys[:, None] + np.arange(-half_height_px, half_height_px + 1)[None, :]
    count = rows.shape[1] * (2 * half_width_px + 1)
    # Left window and its horizontal gradient, from runs one pixel wider on each side.
    run = _runs(left_mean, rows, (xs - half_width_px - 1)[:, None], 2 * half_width_px + 3)
    left_win = run[:, :, 1:-1].reshape(-1, count)
    gradient = (0.5 * (run[:, :, 2:] - run[:, :, :-2])).reshape(-1, count)
    left_c = left_win - left_win.mean(axis=1, keepdims=True)
    left_std = np.sqrt(np.einsum('ij,ij->i', left_c, left_c) / count)
    g_energy = np.einsum('ij,ij->i', gradient, gradient).astype(np.float64)
    g_sum = gradient.sum(axis=1, dtype=np.float64)
    g_left = np.einsum('ij,ij->i', gradient, left_c).astype(np.float64)
    # The right window at a sub-pixel shift s is (1 - s) R0 + s R1, R0 and R1 the runs of one
    # row without their last and first pixel. Its sum, its product with the gradient and its
    # square are therefore mixes of sums over the gathered runs, taken once per iteration:
    # the gradient sums by one batched product with these weights (gradient under R0, under
    # R1, and ones), the squares and the R0 R1 products by einsum.
    run_len = 2 * half_width_px + 2
    g3 = gradient.reshape(-1, rows.shape[1], 2 * half_width_px + 1)
    spread = np.zeros((g3.shape[0], rows.shape[1], run_len, 3), np.float32)
    spread[:, :, :-1, 0] = g3
    spread[:, :, 1:, 1] = g3
    spread[:, :, :, 2] = 1.0
    weights = spread.reshape(g3.shape[0], -1, 3)
    d = d0.copy()
    for _ in range(iterations):
        sample = (xs - half_width_px).astype(np.float64) - d
        x0 = np.floor(sample)
        share = sample - x0
        # Inside matches stay inside; the clip only guards matches that run away (not kept).
        x0i = np.clip(x0.astype(np.int64), 0, width - run_len)
        right = _runs(right_mean, rows, x0i[:, None], run_len)          # (N, R, run_len)
        flat = right.reshape(right.shape[0], -1)
        mixed = np.matmul(flat[:, None, :], weights)[:, 0, :].astype(np.float64)
        first, last = right[:, :, 0], right[:, :, -1]
        square_all = np.einsum('ij,ij->i', flat, flat).astype(np.float64)
        sum0 = mixed[:, 2] - last.sum(axis=1, dtype=np.float64)
        sum1 = mixed[:, 2] - first.sum(axis=1, dtype=np.float64)
        square0 = square_all - np.einsum('ij,ij->i', last, last)
        square1 = square_all - np.einsum('ij,ij->i', first, first)
        cross = np.einsum('nrc,nrc->n', right[:, :, :-1], right[:, :, 1:]).astype(np.float64)
        keep_share = 1.0 - share
        total = keep_share * sum0 + share * sum1
        g_right = keep_share * mixed[:, 0] + share * mixed[:, 1]
        squares = (keep_share * keep_share * square0 + 2.0 * share * keep_share * cross
                   + share * share * square1)
        mean_r = total / count
        var_r = np.maximum(squares / count - mean_r * mean_r, 0.0)
        right_std = np.sqrt(var_r)
        with np.errstate(invalid='ignore', divide='ignore'):
            scale = np.where(right_std > 1e-6, left_std / np.maximum(right_std, 1e-6), 1.0)
            # sum g (scale (r - mean r) - left_c) = scale (sum g r - mean r sum g) - sum g left_c
            step = (scale * (g_right - mean_r * g_sum) - g_left) / g_energy
        step = np.where(g_energy > MIN_GRADIENT_ENERGY, step, 0.0)
        d += np.clip(step, -0.5, 0.5)
    keep = np.isfinite(d) & (np.abs(d - d0) <= max_step_px)
    result[index[keep]] = d[keep].astype(np.float32)
    return result


def _kernel_image(image: NDArray[np.generic]) -> NDArray[np.generic]:
    """``image`` as the kernel reads it: C-contiguous uint8, uint16 or float32 (no copy if so)."""
    if image.dtype in _KERNEL_DTYPES:
        return np.ascontiguousarray(image)
    return np.ascontiguousarray(image, np.float32)  # as the numpy version reads the pixels


def _refine_compiled(left_mean: NDArray[np.generic], right_mean: NDArray[np.generic],
                     xy: NDArray[np.floating], disparity: NDArray[np.float32], *,
                     half_width_px: int, half_height_px: int, iterations: int,
                     max_step_px: float) -> NDArray[np.float32]:
    """:func:`refine_disparity` by the compiled kernel (:mod:`.kernels.refine`).

    ``disparity`` (N,) is not changed: the refined values are a new array.
    """
    xs = np.ascontiguousarray(xy[:, 0], np.int64)
    ys = np.ascontiguousarray(xy[:, 1], np.int64)
    disparity = np.ascontiguousarray(disparity, np.float32)
    gradient = np.empty((2 * half_height_px + 1, 2 * half_width_px + 1), np.float64)
    out = np.empty(disparity.shape[0], np.float32)
    refine_kernel(_kernel_image(left_mean), _kernel_image(right_mean), xs, ys, disparity,
                  int(half_width_px), int(half_height_px), int(iterations), float(max_step_px),
                  gradient, out)
    return out

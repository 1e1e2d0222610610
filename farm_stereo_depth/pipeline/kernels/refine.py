"""The sub-pixel refinement as one loop over matches (see :func:`..refine.refine_disparity`).

Per match, without intermediate arrays: the border test, the sums of the left window that the
Gauss-Newton step needs (of its pixels, their squares, the horizontal gradient, its square and
its product with the pixels), then the steps. As in the numpy version, the right window at a
sub-pixel shift is a mix of the run of pixels under it, so a step needs the run's sums only, and
these are taken again only when the run moves by a pixel (about 1.5 times per match over the
3 steps, on a farm scene). All sums are in float64, exact for integer images: on farm frames
the results equal those of the direct formulation (interpolated, centred windows) once rounded
to float32, where the numpy version's float32 sums leave up to ~6e-4 px of difference.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['MIN_GRADIENT_ENERGY', 'refine_kernel']

#: A window whose squared gradient sums to less than this has no horizontal texture: no step.
MIN_GRADIENT_ENERGY = 1e-3

_MIN_STD = 1e-6


@compiled
def refine_kernel(left: NDArray[np.generic], right: NDArray[np.generic], xs: NDArray[np.int64],
                  ys: NDArray[np.int64], disparity: NDArray[np.float32], half_width: int,
                  half_height: int, iterations: int, max_step: float,
                  gradient: NDArray[np.float64], out: NDArray[np.float32]) -> None:
    """Refine ``disparity`` of the matches at (xs[i], ys[i]) into ``out``.

    ``left`` and ``right`` are (H, W) images of the same size; ``gradient`` is scratch of
    (2 half_height + 1) x (2 half_width + 1) values. A match whose window (widened by
    ``max_step`` + 2 px) leaves either image, that has no horizontal texture, or that would
    move by more than ``max_step`` keeps its disparity.
    """
    height = left.shape[0]
    width = left.shape[1]
    rows = 2 * half_height + 1
    cols = 2 * half_width + 1
    count = float(rows * cols)
    margin = half_width + max_step + 2.0
    last_start = width - (cols + 1)  # a row's run is one pixel wider than the window
    for i in range(xs.shape[0]):
        x = xs[i]
        y = ys[i]
        d0 = np.float64(disparity[i])
        out[i] = disparity[i]
        right_x = x - d0
        if not (x - margin >= 0.0 and x + margin < width and right_x - margin >= 0.0
                and right_x + margin < width and y - half_height >= 0
                and y + half_height < height):
            continue
        top = y - half_height
        # Left window: its mean, contrast and horizontal gradient, from sums over its pixels.
        l_sum = 0.0
        l_squares = 0.0
        g_energy = 0.0
        g_sum = 0.0
        g_dot = 0.0
        for r in range(rows):
            # Sums of one row first: the rows' chains of additions are independent.
            row = left[top + r, x - half_width - 1:x + half_width + 2]
            back = np.float64(row[0])
            value = np.float64(row[1])
            row_sum = row_squares = row_energy = row_g = row_dot = 0.0
            for c in range(cols):
                ahead = np.float64(row[c + 2])
                g = 0.5 * (ahead - back)
                gradient[r, c] = g
                row_sum += value
                row_squares += value * value
                row_energy += g * g
                row_g += g
                row_dot += g * value
                back = value
                value = ahead
            l_sum += row_sum
            l_squares += row_squares
            g_energy += row_energy
            g_sum += row_g
            g_dot += row_dot
        mean_l = l_sum / count
        std_l = math.sqrt(max(l_squares - l_sum * mean_l, 0.0) / count)
        g_left = g_dot - mean_l * g_sum  # sum g (l - mean l)
        # At a sub-pixel shift s the right window is (1 - s) R0 + s R1, R0 and R1 the run of
        # each row without its last and its first pixel: its sum, its product with the
        # gradient and its square are mixes of sums over the run, which only change when the
        # run moves by a pixel.
        run_start = -1
        sum0 = sum1 = square0 = square1 = cross = g_right0 = g_right1 = 0.0
        d = d0
        for _ in range(iterations):
            if not math.isfinite(d):
                break  # from NaN pixels: not kept, as in numpy
            sample = np.float64(x - half_width) - d
            x0 = np.floor(sample)
            share = sample - x0
            # Inside matches stay inside; the clip only guards matches that run away.
            start = min(max(int(x0), 0), last_start)
            if start != run_start:
                run_start = start
                total = 0.0
                squares = 0.0
                first_sum = first_squares = last_sum = last_squares = 0.0
                cross = g_right0 = g_right1 = 0.0
                for r in range(rows):
                    run = right[top + r, start:start + cols + 1]
                    grad = gradient[r]
                    prev = np.float64(run[0])
                    first_sum += prev
                    first_squares += prev * prev
                    row_sum = row_squares = row_cross = 0.0
                    row_g0 = grad[0] * prev
                    row_g1 = 0.0
                    for c in range(1, cols):
                        value = np.float64(run[c])
                        row_sum += value
                        row_squares += value * value
                        row_g0 += grad[c] * value
                        row_g1 += grad[c - 1] * value
                        row_cross += prev * value
                        prev = value
                    value = np.float64(run[cols])
                    last_sum += value
                    last_squares += value * value
                    total += row_sum
                    squares += row_squares
                    g_right0 += row_g0
                    g_right1 += row_g1 + grad[cols - 1] * value
                    cross += row_cross + prev * value
                sum0 = total + first_sum
                sum1 = total + last_sum
                square0 = squares + first_squares
                square1 = squares + last_squares
            keep_share = 1.0 - share
            mean_r = (keep_share * sum0 + share * sum1) / count
            g_right = keep_share * g_right0 + share * g_right1
            squares_r = (keep_share * keep_share * square0 + 2.0 * share * keep_share * cross
                         + share * share * square1)
            variance = squares_r / count - mean_r * mean_r
            if variance < 0.0:
                variance = 0.0
            std_r = math.sqrt(variance)
            scale = std_l / std_r if std_r > _MIN_STD else 1.0
            step = 0.0
            if g_energy > MIN_GRADIENT_ENERGY:
                # sum g (scale (r - mean r) - (l - mean l))
                step = (scale * (g_right - mean_r * g_sum) - g_left) / g_energy
            # Clipped by comparisons, so that NaN (from NaN pixels) passes as in numpy's clip.
            if step > 0.5:
                step = 0.5
            elif step < -0.5:
                step = -0.5
            d += step
        if math.isfinite(d) and abs(d - d0) <= max_step:
            out[i] = np.float32(d)

"""The improved matcher's search as one loop over points (see :func:`.matching.match_dense`).

Per point, in one pass and without intermediate arrays: the coarse cost of every candidate of
its row (zero-mean normalized correlation of the 8 box means, read from the coarse maps of
:mod:`..coarse`), its two lowest local minima, their fine 40-value descriptor costs, the
sub-pixel fit, the uniqueness ratio and the left-right check. The numpy version gathers
(N, 8, M) windows and several (N, M) cost arrays, of which this keeps one row of M floats.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['FLAT_NORM_SQ', 'FLAT_STD', 'NORMALIZATIONS', 'PAD_PX', 'inverse_norms',
           'match_points_kernel']

#: Code of each descriptor normalization, as the kernel takes it.
NORMALIZATIONS = {'none': 0, 'zero_mean': 1, 'zero_mean_unit': 2}

# The descriptor's constants live here, where the kernels read them, so that a change reaches
# numba's cache of the compiled kernels (it does not see changes to other modules' globals);
# the numpy steps import them from here.
#: Margin in px that a point needs on every side for its 5x5 neighbourhood.
PAD_PX = 2
#: Centred squared norm below which a coarse descriptor counts as flat (no direction: score 0).
FLAT_NORM_SQ = 1e-6
#: Standard deviation (grey levels) below which a channel counts as flat when normalizing.
FLAT_STD = 0.5


@compiled
def _unit(maps: NDArray[np.float32], base: int, offsets: NDArray[np.int64],
          out: NDArray[np.float64]) -> None:
    total = 0.0
    for k in range(8):
        out[k] = maps[base + offsets[k]]
        total += out[k]
    mean = total / 8.0
    squared = 0.0
    for k in range(8):
        out[k] -= mean
        squared += out[k] * out[k]
    inv = 1.0 / math.sqrt(squared) if squared > FLAT_NORM_SQ else 0.0
    for k in range(8):
        out[k] *= inv


@compiled
def inverse_norms(mean_u8: NDArray[np.uint8], guard: int,
                  inv_norm: NDArray[np.float32]) -> None:
    """Every pixel's ``1 / |v - mean v|``, v its coarse descriptor (:mod:`..coarse`).

    Written at ``guard + y * W + x``; 0 where flat, and for pixels within 2 px of a border,
    which are never candidates. The box sums (2x2, 3x2 and 2x3 of ``mean_u8 - 128``, the border
    replicated as in the coarse maps) are exact integers, made again here for the last four rows
    in a small buffer that stays in the cache: reading the 8 values from the coarse maps, which
    do not, took twice as long.
    """
    height, width = mean_u8.shape
    # Sums (not means) of the three boxes of the last four rows (row r in slot r % 4), and the
    # horizontal 2- and 3-sums of the last three image rows (row r in slot r % 3).
    box = np.zeros((4, 3, width), np.int32)
    pair = np.zeros((3, width), np.int32)
    triple = np.zeros((3, width), np.int32)
    line = np.empty(width + 2, np.int32)
    for y in range(-2, height + 2):
        # Image row y + 2 (replicated past the bottom) into the horizontal sums.
        source = min(y + 2, height - 1)
        if source >= 0 and y + 2 <= height + 1:
            for x in range(width):
                line[x] = np.int32(mean_u8[source, x]) - 128
            line[width] = line[width - 1]
            line[width + 1] = line[width - 1]
            slot = (y + 2) % 3
            for x in range(width):
                pair[slot, x] = line[x] + line[x + 1]
                triple[slot, x] = line[x] + line[x + 1] + line[x + 2]
        if 0 <= y < height:
            r0 = y % 3
            r1 = (y + 1) % 3
            r2 = (y + 2) % 3
            at = y % 4
            for x in range(width):
                s22 = pair[r0, x] + pair[r1, x]
                box[at, 0, x] = s22
                box[at, 1, x] = triple[r0, x] + triple[r1, x]
                box[at, 2, x] = s22 + pair[r2, x]
        # Row c = y - 1 has its boxes of rows c - 2, c - 1 and c + 1 in the buffer now.
        c = y - 1
        if c < 0 or c >= height:
            continue
        out = guard + c * width
        if c < PAD_PX or c >= height - PAD_PX:
            for x in range(width):
                inv_norm[out + x] = 0.0
            continue
        up2 = (c - 2) % 4
        up1 = (c - 1) % 4
        down = (c + 1) % 4
        for x in range(PAD_PX):
            inv_norm[out + x] = 0.0
            inv_norm[out + width - 1 - x] = 0.0
        for x in range(PAD_PX, width - PAD_PX):
            v1 = box[up2, 0, x - 2] * 0.25
            v2 = box[up2, 1, x - 1] * (1.0 / 6.0)
            v3 = box[up2, 0, x + 1] * 0.25
            v4 = box[up1, 2, x + 1] * (1.0 / 6.0)
            v5 = box[down, 0, x + 1] * 0.25
            v6 = box[down, 1, x - 1] * (1.0 / 6.0)
            v7 = box[down, 0, x - 2] * 0.25
            v8 = box[up1, 2, x - 2] * (1.0 / 6.0)
            total = v1 + v2 + v3 + v4 + v5 + v6 + v7 + v8
            squares = (v1 * v1 + v2 * v2 + v3 * v3 + v4 * v4 + v5 * v5 + v6 * v6 + v7 * v7
                       + v8 * v8)
            centred = squares - total * total * 0.125
            inv_norm[out + x] = 1.0 / math.sqrt(centred) if centred > FLAT_NORM_SQ else 0.0


@compiled
def _coarse_costs(unit: NDArray[np.float64], maps: NDArray[np.float32],
                  inv_norm: NDArray[np.float32], base: int, offsets: NDArray[np.int64],
                  dot: NDArray[np.float32], out: NDArray[np.float64]) -> None:
    """``1 - cosine`` of ``unit`` against the pixels ``base .. base + len(out) - 1`` of a row.

    Box by box over contiguous runs of the maps (loops the compiler vectorizes), in float32 as
    the numpy version; ``unit`` has zero mean, so ``unit . (v - mean v) = unit . v``.
    """
    length = out.shape[0]
    dot[:length] = 0.0
    for k in range(8):
        u = np.float32(unit[k])
        start = base + offsets[k]
        for j in range(length):
            dot[j] += u * maps[start + j]
    for j in range(length):
        out[j] = 1.0 - dot[j] * inv_norm[base + j]


@compiled
def _column(rows: NDArray[np.uint8], y: int,
            at: int) -> tuple[np.int32, np.int32, np.int32]:
    """Sum rows 0-1, 1-3 and 3-4 of one column of a 5x5 neighbourhood (one channel)."""
    p0 = np.int32(rows[y - 2, at])
    p1 = np.int32(rows[y - 1, at])
    p2 = np.int32(rows[y, at])
    p3 = np.int32(rows[y + 1, at])
    p4 = np.int32(rows[y + 2, at])
    return p0 + p1, p1 + p2 + p3, p3 + p4


@compiled
def _boxes(rows: NDArray[np.uint8], first: int, y: int, c: int,
           normalization: int) -> tuple[float, float, float, float, float, float, float, float]:
    """Return the 8 box means of channel ``c`` of the neighbourhood from column ``first`` on.

    Normalized as asked: 0 none, 1 zero mean, 2 zero mean and unit standard deviation (a flat
    channel divided by :data:`FLAT_STD` instead).
    """
    t0, m0, b0 = _column(rows, y, first + c)
    t1, m1, b1 = _column(rows, y, first + 5 + c)
    t2, _, b2 = _column(rows, y, first + 10 + c)
    t3, m3, b3 = _column(rows, y, first + 15 + c)
    t4, m4, b4 = _column(rows, y, first + 20 + c)
    quarter = np.float32(0.25)
    sixth = np.float32(1.0 / 6.0)
    # Box means as float32 (the numpy version's uint16 sums times float32 1 / area).
    v1 = float(np.float32(t0 + t1) * quarter)
    v2 = float(np.float32(t1 + t2 + t3) * sixth)
    v3 = float(np.float32(t3 + t4) * quarter)
    v4 = float(np.float32(m3 + m4) * sixth)
    v5 = float(np.float32(b3 + b4) * quarter)
    v6 = float(np.float32(b1 + b2 + b3) * sixth)
    v7 = float(np.float32(b0 + b1) * quarter)
    v8 = float(np.float32(m0 + m1) * sixth)
    if normalization == 0:
        return v1, v2, v3, v4, v5, v6, v7, v8
    mean = (v1 + v2 + v3 + v4 + v5 + v6 + v7 + v8) / 8.0
    v1 -= mean
    v2 -= mean
    v3 -= mean
    v4 -= mean
    v5 -= mean
    v6 -= mean
    v7 -= mean
    v8 -= mean
    if normalization == 2:
        var = (v1 * v1 + v2 * v2 + v3 * v3 + v4 * v4 + v5 * v5 + v6 * v6 + v7 * v7
               + v8 * v8) / 8.0
        scale = 1.0 / max(math.sqrt(var), FLAT_STD)
        v1 *= scale
        v2 *= scale
        v3 *= scale
        v4 *= scale
        v5 *= scale
        v6 *= scale
        v7 *= scale
        v8 *= scale
    return v1, v2, v3, v4, v5, v6, v7, v8


@compiled
def _fine(rows: NDArray[np.uint8], x: int, y: int, normalization: int,
          out: NDArray[np.float64]) -> None:
    """Write the 40-value descriptor at (x, y) into ``out`` (40,), channel by channel.

    ``rows`` is the 5-channel image as (H, 5 W) bytes. The 8 boxes of a channel are sums of the
    column sums of the neighbourhood's rows 0-1 (top), 1-3 (middle) and 3-4 (bottom), all held
    in registers.
    """
    first = (x - 2) * 5
    for c in range(5):
        v = _boxes(rows, first, y, c, normalization)
        for k in range(8):
            out[8 * c + k] = v[k]


@compiled
def _fine_cost(src: NDArray[np.float64], rows: NDArray[np.uint8], x: int, y: int,
               normalization: int) -> float:
    """Mean absolute difference of ``src`` (from :func:`_fine`) and the descriptor at (x, y)."""
    if x < PAD_PX or x >= rows.shape[1] // 5 - PAD_PX:
        return np.inf
    first = (x - 2) * 5
    total = 0.0
    for c in range(5):
        v1, v2, v3, v4, v5, v6, v7, v8 = _boxes(rows, first, y, c, normalization)
        at = 8 * c
        total += (abs(v1 - src[at]) + abs(v2 - src[at + 1]) + abs(v3 - src[at + 2])
                  + abs(v4 - src[at + 3]) + abs(v5 - src[at + 4]) + abs(v6 - src[at + 5])
                  + abs(v7 - src[at + 6]) + abs(v8 - src[at + 7]))
    return total / 40.0


@compiled
def _subpixel(c_minus: float, c0: float, c_plus: float) -> float:
    denominator = 2.0 * (max(c_minus, c_plus) - c0)
    if not denominator > 0.0:
        return 0.0
    offset = (c_minus - c_plus) / denominator
    if not math.isfinite(offset):
        return 0.0
    return min(max(offset, -0.5), 0.5)


@compiled
def match_points_kernel(xs: NDArray[np.int64], ys: NDArray[np.int64],
                        maps_l: NDArray[np.float32], maps_r: NDArray[np.float32],
                        inv_l: NDArray[np.float32], inv_r: NDArray[np.float32],
                        offsets: NDArray[np.int64], guard: int, width: int,
                        stack_l: NDArray[np.uint8], stack_r: NDArray[np.uint8], d_low: int,
                        d_high: int, normalization: int, subpixel: bool, fine_subpixel: bool,
                        max_ratio: float, max_cost: float, lr_tolerance_px: float,
                        keep: NDArray[np.bool_], disparity: NDArray[np.float32],
                        cost: NDArray[np.float32], ratio: NDArray[np.float32]) -> None:
    """Match each point (xs[i], ys[i]); results into ``keep``, ``disparity``, ``cost``, ``ratio``.

    ``stack_l`` and ``stack_r`` are the 5-channel images as (H, 5 W) bytes.
    ``lr_tolerance_px`` < 0 skips the left-right check. The points' whole disparity range must
    lie inside the right image's maps (their guards hold at least ``d_high + 1`` values).
    """
    length = d_high - d_low + 1
    costs = np.empty(length, np.float64)
    back = np.empty(length, np.float64)
    dot = np.empty(length, np.float32)
    unit = np.empty(8, np.float64)
    src = np.empty(40, np.float64)
    inf = np.inf
    for i in range(xs.shape[0]):
        x = xs[i]
        y = ys[i]
        keep[i] = False
        disparity[i] = np.nan
        cost[i] = inf
        ratio[i] = 0.0
        row = guard + y * width
        _unit(maps_l, row + x, offsets, unit)
        # Column j: right pixel x - d_high + j, disparity d_high - j.
        first_x = x - d_high
        _coarse_costs(unit, maps_r, inv_r, row + first_x, offsets, dot, costs)
        for j in range(min(length, PAD_PX - first_x)):
            costs[j] = inf  # right pixels without a full neighbourhood
        # The two lowest local minima (a column not above its lower neighbour), best first.
        best_j = 0
        for j in range(1, length):
            if costs[j] < costs[best_j]:
                best_j = j
        second_j = -1
        second = inf
        for j in range(length):
            lower = min(costs[j - 1] if j > 0 else inf, costs[j + 1] if j < length - 1 else inf)
            c = costs[j] if costs[j] <= lower and j != best_j else inf
            if c < second:
                second = c
                second_j = j
        if second_j < 0:
            # No second minimum: the lowest column not next to the first (when it is finite).
            for j in range(length):
                if j == best_j or (costs[best_j] < inf and abs(j - best_j) <= 1):
                    continue
                if second_j < 0 or costs[j] < costs[second_j]:
                    second_j = j
        if not costs[best_j] < inf:
            continue
        _fine(stack_l, x, y, normalization, src)
        d0 = d_high - best_j
        f0 = _fine_cost(src, stack_r, x - d0, y, normalization)
        if second_j >= 0 and costs[second_j] < inf:
            d1 = d_high - second_j
            f1 = _fine_cost(src, stack_r, x - d1, y, normalization)
        else:
            d1 = -1
            f1 = inf
        if f1 < f0:
            best_d, best_cost, second_cost = d1, f1, f0
        else:
            best_d, best_cost, second_cost = d0, f0, f1
        if fine_subpixel:
            # Walk to the fine minimum next to the coarse one, then fit through its neighbours.
            c_minus = _fine_cost(src, stack_r, x - (best_d - 1), y, normalization)
            c_plus = _fine_cost(src, stack_r, x - (best_d + 1), y, normalization)
            if c_minus < min(best_cost, c_plus):
                far = _fine_cost(src, stack_r, x - (best_d - 2), y, normalization)
                c_plus = best_cost
                best_cost = c_minus
                c_minus = far
                best_d -= 1
            elif c_plus < best_cost:
                far = _fine_cost(src, stack_r, x - (best_d + 2), y, normalization)
                c_minus = best_cost
                best_cost = c_plus
                c_plus = far
                best_d += 1
            c_fit = best_cost
        else:
            jm = d_high - (best_d - 1)
            jp = d_high - (best_d + 1)
            c_minus = costs[jm] if 0 <= jm < length else inf
            c_plus = costs[jp] if 0 <= jp < length else inf
            c_fit = costs[d_high - best_d] if 0 <= d_high - best_d < length else inf
        d = float(best_d)
        if subpixel:
            d += _subpixel(c_minus, c_fit, c_plus)
        r = 0.0
        if second_cost < inf:
            r = min(best_cost / max(second_cost, 1e-6), 1.0)
        disparity[i] = d
        cost[i] = best_cost
        ratio[i] = r
        if not (best_cost < inf and c_minus < inf and c_plus < inf and d_low < best_d < d_high):
            continue
        if max_ratio < 1.0 and r > max_ratio:
            continue
        if max_cost > 0.0 and best_cost > max_cost:
            continue
        if lr_tolerance_px >= 0.0:
            # The right pixel's best coarse match in the left row must come back to the point.
            rx = int(np.rint(x - np.float32(d)))
            _unit(maps_r, row + rx, offsets, unit)
            # Column j: left pixel rx + d_low + j, which needs a full neighbourhood.
            inside = min(length, width - PAD_PX - (rx + d_low))
            back_j = -1
            if inside > 0:
                _coarse_costs(unit, maps_l, inv_l, row + rx + d_low, offsets, dot,
                              back[:inside])
                back_j = 0
                for j in range(1, inside):
                    if back[j] < back[back_j]:
                        back_j = j
            if back_j < 0 or abs(rx + d_low + back_j - x) > max(1.0, lr_tolerance_px):
                continue
        keep[i] = True

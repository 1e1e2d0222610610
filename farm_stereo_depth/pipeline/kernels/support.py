"""The loops of the dense stage driven by the support points (see :mod:`..support`).

* :func:`consistent_support` keeps the matches that enough neighbours agree with (a grid of
  cells, as the energy filter's kernel; a point stops looking once it has found enough).
* :func:`triangle_corners` gives each grid node the sorted disparities of its support
  triangle's corners (all three the least where the triangle's plane is not steep).
* :func:`extend_prior` gives the grid nodes outside every support triangle the prior of the
  nearest covered node of their row (or of the nearest covered row).
* :func:`match_rows` matches every pixel of a set of rows: the candidate disparities around
  its prior, their Hamming costs and the prior's penalty, the best, the right image's best
  for the left-right check, and the sub-pixel fit.

Each computes what its numpy counterpart in :mod:`..support` does: the same arrays exactly (the
energies are integers), up to the float rounding of the sub-pixel offsets.

Speed of :func:`match_rows` (one 640x480 farm scene, ~6.7 candidates a pixel, the least of 5
runs on this project's 2-core VM under the load of other work): the best candidate and each
right pixel's best by selects rather than branches (which candidate wins is unpredictable, and
a mispredicted branch cost more than a candidate): 34 -> 26 ms; what depends on the grid node
only (the band, the span between its triangle's corners) worked out once per node and row, and
the band and the span searched as one range: 22 -> 20 ms. The remaining cost is about 8 ns a
candidate (the popcount, the penalty, two minima) and 15 ns a pixel; half of the rows go to
each of the pipeline's two threads.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['ENERGY_SCALE', 'KEY_BITS', 'NO_KEY', 'UNMATCHED_BITS', 'consistent_support',
           'extend_prior', 'match_rows', 'triangle_corners']

#: Energies are integers: 16 per descriptor bit; the prior's penalty is computed from the
#: disparities in 1/16 px and the weight in 1/16 bit (so ``>> 4`` scales it back).
ENERGY_SCALE = 16
#: Bits of a key below the energy, which hold the disparity (at most 1024: 11 bits).
KEY_BITS = 11
#: The key of no candidate (greater than every real one).
NO_KEY = 1 << 62
#: ``cost_bits`` of a pixel left unmatched (a match differs in at most 64 bits).
UNMATCHED_BITS = 255


@compiled
def consistent_support(xy: NDArray[np.float64], disparity: NDArray[np.float64], radius: float,
                       tolerance: float, slope: float, needed: int,
                       keep: NDArray[np.bool_]) -> None:
    """Mark the points with at least ``needed`` others that agree with them.

    Point j agrees with point i when it lies within ``radius`` px of it and their disparities
    differ by at most ``tolerance + slope * distance``.
    """
    count = xy.shape[0]
    if count == 0:
        return
    cell = max(radius, 1.0)
    min_x = xy[:, 0].min()
    min_y = xy[:, 1].min()
    cols = int((xy[:, 0].max() - min_x) // cell) + 1
    rows = int((xy[:, 1].max() - min_y) // cell) + 1
    head = np.full(cols * rows, -1, np.int64)
    after = np.full(count, -1, np.int64)
    col_of = np.empty(count, np.int64)
    row_of = np.empty(count, np.int64)
    for i in range(count):
        col_of[i] = int((xy[i, 0] - min_x) // cell)
        row_of[i] = int((xy[i, 1] - min_y) // cell)
        c = row_of[i] * cols + col_of[i]
        after[i] = head[c]
        head[c] = i
    radius_sq = radius * radius
    for i in range(count):
        found = 0
        for r in range(max(row_of[i] - 1, 0), min(row_of[i] + 2, rows)):
            for c in range(max(col_of[i] - 1, 0), min(col_of[i] + 2, cols)):
                j = head[r * cols + c]
                while j >= 0 and found < needed:  # enough found: the answer is known
                    if j != i:
                        dx = xy[j, 0] - xy[i, 0]
                        dy = xy[j, 1] - xy[i, 1]
                        distance_sq = dx * dx + dy * dy
                        if distance_sq <= radius_sq and (abs(disparity[j] - disparity[i])
                                                         <= tolerance
                                                         + slope * math.sqrt(distance_sq)):
                            found += 1
                    j = after[j]
        keep[i] = found >= needed


@compiled
def triangle_corners(grid_xy: NDArray[np.float64], values: NDArray[np.float64],
                     simplices: NDArray[np.int64], step: float, steep: float,
                     triangle: NDArray[np.int32], corners: NDArray[np.float32]) -> None:
    """Write into ``corners`` (Hc, Wc, 3) the sorted corner values of each node's triangle.

    ``triangle`` (Hc, Wc) names each node's triangle (-1: none; its corners are left as they
    are). A triangle whose plane has a gradient of at most ``steep`` px of disparity per px
    (the corners ``grid_xy * step``) gets its least value on all three corners.
    """
    count = simplices.shape[0]
    sorted_values = np.empty((count, 3), np.float32)
    for t in range(count):
        i0, i1, i2 = simplices[t, 0], simplices[t, 1], simplices[t, 2]
        v0, v1, v2 = values[i0], values[i1], values[i2]
        # The gradient of the triangle's plane, as the numpy reference computes it.
        x0, y0 = grid_xy[i0, 0] * step, grid_xy[i0, 1] * step
        e1x, e1y = grid_xy[i1, 0] * step - x0, grid_xy[i1, 1] * step - y0
        e2x, e2y = grid_xy[i2, 0] * step - x0, grid_xy[i2, 1] * step - y0
        dv1, dv2 = v1 - v0, v2 - v0
        det = e1x * e2y - e1y * e2x
        gentle = False
        if det != 0.0:
            gx = (dv1 * e2y - dv2 * e1y) / det
            gy = (e1x * dv2 - e2x * dv1) / det
            gradient = math.hypot(gx, gy)
            gentle = math.isfinite(gradient) and gradient <= steep
        low, middle, high = v0, v1, v2
        if low > middle:
            low, middle = middle, low
        if middle > high:
            middle, high = high, middle
        if low > middle:
            low, middle = middle, low
        sorted_values[t, 0] = low
        sorted_values[t, 1] = low if gentle else middle
        sorted_values[t, 2] = low if gentle else high
    rows, cols = triangle.shape
    for r in range(rows):
        for c in range(cols):
            t = triangle[r, c]
            if t >= 0:
                for k in range(3):
                    corners[r, c, k] = sorted_values[t, k]


@compiled
def extend_prior(prior: NDArray[np.float32], corners: NDArray[np.float32],
                 extended: NDArray[np.bool_]) -> None:
    """Fill the nodes of ``prior`` (Hc, Wc) that are NaN, and their ``corners`` (Hc, Wc, 3).

    Along each row the nodes before the first covered node take its values, those after the
    last covered node take that one's; a row without a covered node takes the row's above
    (the first covered row's, above that). ``extended`` marks every node filled so.
    """
    rows, cols = prior.shape
    first_row = -1
    covered = np.zeros(rows, np.bool_)
    for r in range(rows):
        first = -1
        last = -1
        for c in range(cols):
            if not math.isnan(prior[r, c]):
                if first < 0:
                    first = c
                last = c
        if first < 0:
            continue
        covered[r] = True
        if first_row < 0:
            first_row = r
        for c in range(cols):
            source = first if c < first else (last if c > last else c)
            if source != c and math.isnan(prior[r, c]):
                prior[r, c] = prior[r, source]
                for k in range(3):
                    corners[r, c, k] = corners[r, source, k]
                extended[r, c] = True
    if first_row < 0:
        return
    source_row = first_row
    for r in range(rows):
        if covered[r]:
            source_row = r
            continue
        for c in range(cols):
            prior[r, c] = prior[source_row, c]
            for k in range(3):
                corners[r, c, k] = corners[source_row, c, k]
            extended[r, c] = True


@compiled
def _popcount(v: np.uint64) -> int:
    """Set bits of a 64-bit word (the classic parallel count, which compiles to ``popcnt``)."""
    v = v - ((v >> np.uint64(1)) & np.uint64(0x5555555555555555))
    v = (v & np.uint64(0x3333333333333333)) + ((v >> np.uint64(2))
                                               & np.uint64(0x3333333333333333))
    v = (v + (v >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((v * np.uint64(0x0101010101010101)) >> np.uint64(56))


@compiled
def _merge(lows: NDArray[np.int64], highs: NDArray[np.int64], count: int) -> int:
    """Sort the ranges ``lows[:count] .. highs[:count]`` and merge those that touch; new count."""
    for i in range(1, count):
        lo = lows[i]
        hi = highs[i]
        j = i - 1
        while j >= 0 and lows[j] > lo:
            lows[j + 1] = lows[j]
            highs[j + 1] = highs[j]
            j -= 1
        lows[j + 1] = lo
        highs[j + 1] = hi
    kept = 0
    for i in range(count):
        if highs[i] < lows[i]:
            continue
        if kept > 0 and lows[i] <= highs[kept - 1] + 1:
            highs[kept - 1] = max(highs[kept - 1], highs[i])
        else:
            lows[kept] = lows[i]
            highs[kept] = highs[i]
            kept += 1
    return kept


@compiled
def match_rows(left: NDArray[np.uint64], right: NDArray[np.uint64], prior: NDArray[np.float32],
               textured: NDArray[np.bool_], corners: NDArray[np.float32],
               extended: NDArray[np.bool_], step: int,
               d_low: int, d_high: int, band: int, band_extended: int, weight: float,
               cap: float, span_min: float, span_full: float, margin: int, tolerance: float,
               y0: int, y1: int, stride: int, out: NDArray[np.float32],
               cost_bits: NDArray[np.uint8]) -> None:
    """Disparity of every pixel of rows ``y0, y0 + stride, ..`` below ``y1`` into ``out`` (H, W).

    NaN where unmatched; ``cost_bits`` (H, W) gets the Hamming distance of each matched pixel's
    best candidate (:data:`UNMATCHED_BITS` where unmatched). ``left`` and ``right`` are the
    descriptors flattened (H * W); only
    ``textured`` pixels are matched; the other parameters as :func:`..support.match_support`
    takes them (``corners`` sorted).
    Pixel (x, y) reads its grid node's ``corners`` and ``extended`` at ``(y // step,
    x // step)``; what depends on the node only is worked out once per node and row.
    """
    height, width = prior.shape
    rows, cols = extended.shape
    # A candidate's energy is a key: 16 x (Hamming distance + penalty), rounded, shifted above
    # the disparity, so that the least key is the least energy and, on a tie, the smaller
    # disparity, and a right pixel's best is one integer minimum. (A float compare and two
    # selects took half of the candidates' time.)
    best_key = np.empty(width, np.int64)
    right_key = np.empty(width, np.int64)
    mask = (1 << KEY_BITS) - 1
    # The prior's penalty in integers too: disparities in 1/16 px, the weight in 1/16 bit.
    weight16 = int(math.floor(weight * ENERGY_SCALE + 0.5))
    cap16 = int(math.floor(cap * ENERGY_SCALE + 0.5))
    lows = np.empty(4, np.int64)
    highs = np.empty(4, np.int64)
    spans_lo = np.empty(3, np.int64)
    spans_hi = np.empty(3, np.int64)
    for y in range(y0, y1, stride):
        node_r = min(y // step, rows - 1)
        right_key[:] = NO_KEY
        best_key[:] = NO_KEY
        out[y, :] = np.nan
        cost_bits[y, :] = UNMATCHED_BITS
        for node_c in range(cols):
            first = max(node_c * step, margin)
            last = min(node_c * step + step, width - margin) if node_c < cols - 1 \
                else width - margin
            if first >= last:
                continue
            outside = extended[node_r, node_c]
            r = band_extended if outside else band
            c_low = float(corners[node_r, node_c, 0])
            c_high = float(corners[node_r, node_c, 2])
            span = c_high - c_low
            spans = 0
            if span > span_min:
                if span <= span_full:
                    spans_lo[0] = int(math.floor(c_low)) - 1
                    spans_hi[0] = int(math.ceil(c_high)) + 1
                    spans = 1
                else:
                    for k in range(3):
                        at = int(math.floor(float(corners[node_r, node_c, k]) + 0.5))
                        spans_lo[k] = at - 1
                        spans_hi[k] = at + 1
                    spans = 3
            for x in range(first, last):
                mu = float(prior[y, x])
                if math.isnan(mu) or not textured[y, x]:
                    continue
                high_ok = min(d_high, x - margin)
                if high_ok < d_low:
                    continue
                low = int(math.floor(mu)) - r
                high = int(math.ceil(mu)) + r
                if outside and high_ok < d_high:
                    # Left of the support, where the matches could not look for their whole
                    # range: all of what is left of it.
                    low = d_low
                    high = high_ok
                if spans == 1:
                    # Inside the hull the prior lies between its triangle's corners (outside,
                    # near them): the band and the span make one range.
                    low = min(low, spans_lo[0])
                    high = max(high, spans_hi[0])
                lows[0] = max(low, d_low)
                highs[0] = min(high, high_ok)
                ranges = 1
                if spans == 3:
                    for k in range(3):
                        lows[1 + k] = max(spans_lo[k], d_low)
                        highs[1 + k] = min(spans_hi[k], high_ok)
                    ranges = _merge(lows, highs, 4)
                here = np.uint64(y * width + x)
                word = left[here]
                mu16 = int(math.floor(mu * ENERGY_SCALE + 0.5))
                key_best = NO_KEY
                for k in range(ranges):
                    for d in range(lows[k], highs[k] + 1):
                        far = min(abs(d * ENERGY_SCALE - mu16), cap16)
                        energy = (_popcount(word ^ right[here - np.uint64(d)]) * ENERGY_SCALE
                                  + ((weight16 * far + ENERGY_SCALE // 2) >> 4))
                        key = (energy << KEY_BITS) | d
                        key_best = min(key_best, key)
                        xr = np.uint64(x - d)  # unsigned: no wrap-around test on the index
                        right_key[xr] = min(right_key[xr], key)
                best_key[x] = key_best
        for x in range(margin, width - margin):
            if best_key[x] == NO_KEY:
                continue
            d = best_key[x] & mask
            if abs((right_key[x - d] & mask) - d) > tolerance:
                continue
            here = np.uint64(y * width + x)
            word = left[here]
            best_bits = _popcount(word ^ right[here - np.uint64(d)])
            cost_bits[y, x] = best_bits
            offset = 0.0
            if x - d - 1 >= margin and d >= 1:
                c_minus = float(_popcount(word ^ right[here - np.uint64(d - 1)]))
                c_zero = float(best_bits)
                c_plus = float(_popcount(word ^ right[here - np.uint64(d + 1)]))
                curvature = c_minus - 2.0 * c_zero + c_plus
                if curvature > 0.0:
                    offset = min(max(0.5 * (c_minus - c_plus) / curvature, -0.5), 0.5)
            out[y, x] = np.float32(d + offset)

"""The dense stage's cleanup as loops along rows and columns (see :mod:`..cleanup`).

:func:`smooth_rows` and :func:`smooth_columns` are the two passes of the edge-aware mean,
:func:`fill_lines` one pass of the gap filling (rows, or the columns of a transposed copy);
each works on the lines from ``first`` to ``last - 1``, so that two threads can take half
each. Each computes what its numpy counterpart in :mod:`..cleanup` does, up to float rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['cut_occlusions', 'fill_lines', 'smooth_columns', 'smooth_rows', 'speckle_fixed',
           'speckle_seam', 'speckle_unknown']


@compiled
def speckle_fixed(disparity: NDArray[np.float32], out: NDArray[np.int16]) -> None:
    """Disparities (H, W) in 1/16 px, rounded down from + 1/32 px, into ``out``; NaN: -1.

    Computed in float32 as the numpy version: ``floor(d * 16 + 0.5)``.
    """
    height, width = disparity.shape
    for y in range(height):
        source = disparity[y]
        target = out[y]
        for x in range(width):
            value = source[x]
            if math.isnan(value):
                target[x] = -1
            else:
                target[x] = np.int16(math.floor(value * np.float32(16.0) + np.float32(0.5)))


@compiled
def speckle_unknown(fixed: NDArray[np.int16], disparity: NDArray[np.float32]) -> None:
    """Set ``disparity`` (H, W) to NaN where ``fixed`` is negative (a removed segment)."""
    height, width = disparity.shape
    for y in range(height):
        source = fixed[y]
        target = disparity[y]
        for x in range(width):
            if source[x] < 0:
                target[x] = np.nan


@compiled
def speckle_seam(original: NDArray[np.int16], fixed: NDArray[np.int16], seam: int,
                 max_size: int, step: int) -> None:
    """Undo what removing the speckles of each half alone got wrong at row ``seam``.

    ``original`` is the map in 1/16 px (-1: unknown) before, ``fixed`` after OpenCV's
    ``filterSpeckles`` ran on rows ``0 .. seam - 1`` and ``seam ..`` separately. Only a segment
    that crosses the seam can be judged wrongly there: each half saw a part of it. So, from each
    removed pixel on either side of the seam that is joined to the other side, the removed
    pixels joined to it are followed (across the seam, 4-neighbours differing by at most
    ``step``). They are put back when they touch a pixel that was kept (their segment is larger
    than any speckle) or number more than ``max_size``: the map is then what the whole map's
    ``filterSpeckles`` gives.
    """
    height, width = original.shape
    if seam <= 0 or seam >= height:
        return
    queue = np.empty(height * width, np.int64)
    for u in range(width):
        above = np.int32(original[seam - 1, u])
        below = np.int32(original[seam, u])
        if above < 0 or below < 0 or abs(above - below) > step:
            continue
        for v0 in (seam - 1, seam):
            if fixed[v0, u] != -1 or original[v0, u] < 0:
                continue  # kept, or already followed from another column
            fixed[v0, u] = -2  # being followed
            queue[0] = v0 * width + u
            end = 1
            head = 0
            large = False
            while head < end:
                p = queue[head]
                head += 1
                v = p // width
                x = p - v * width
                value = np.int32(original[v, x])
                for k in range(4):
                    vv = v + (k == 1) - (k == 0)
                    xx = x + (k == 3) - (k == 2)
                    if vv < 0 or vv >= height or xx < 0 or xx >= width:
                        continue
                    other = np.int32(original[vv, xx])
                    if other < 0 or abs(other - value) > step:
                        continue
                    now = fixed[vv, xx]
                    if now == -1:
                        fixed[vv, xx] = -2
                        queue[end] = vv * width + xx
                        end += 1
                    elif now >= 0:
                        large = True
            restore = large or end > max_size
            for i in range(end):
                p = queue[i]
                v = p // width
                x = p - v * width
                fixed[v, x] = original[v, x] if restore else -1


@compiled
def smooth_rows(disparity: NDArray[np.float32], radius: int, tolerance: float, first: int,
                last: int, out: NDArray[np.float32]) -> None:
    """Each known value of rows ``first .. last - 1``: the mean of its row's close neighbours.

    The neighbours are the known values within ``radius`` along the row that differ from it by
    at most ``tolerance`` (the value itself included); unknown (NaN) values stay unknown. The
    loops run across the row with the neighbour's offset fixed, which compiles to vector code.
    """
    width = disparity.shape[1]
    total = np.empty(width, np.float32)
    count = np.empty(width, np.float32)
    tol = np.float32(tolerance)
    for y in range(first, last):
        source = disparity[y]
        target = out[y]
        total[:] = 0.0
        count[:] = 0.0
        for shift in range(-radius, radius + 1):
            lo = max(0, -shift)
            hi = min(width, width - shift)
            if lo >= hi:
                continue
            centre = source[lo:hi]
            value = source[lo + shift:hi + shift]
            sums = total[lo:hi]
            counts = count[lo:hi]
            for i in range(hi - lo):
                near = abs(value[i] - centre[i]) <= tol  # False for NaN
                sums[i] += value[i] if near else np.float32(0.0)
                counts[i] += np.float32(1.0) if near else np.float32(0.0)
        for i in range(width):
            target[i] = total[i] / count[i] if count[i] > 0 else np.float32(np.nan)


@compiled
def smooth_columns(disparity: NDArray[np.float32], radius: int, tolerance: float, first: int,
                   last: int, out: NDArray[np.float32]) -> None:
    """:func:`smooth_rows` along the columns, for rows ``first .. last - 1`` of ``out``."""
    height, width = disparity.shape
    total = np.empty(width, np.float32)
    count = np.empty(width, np.float32)
    tol = np.float32(tolerance)
    for y in range(first, last):
        centre = disparity[y]
        total[:] = 0.0
        count[:] = 0.0
        for row in range(max(0, y - radius), min(height, y + radius + 1)):
            value = disparity[row]
            for i in range(width):
                near = abs(value[i] - centre[i]) <= tol
                total[i] += value[i] if near else np.float32(0.0)
                count[i] += np.float32(1.0) if near else np.float32(0.0)
        target = out[y]
        for i in range(width):
            target[i] = total[i] / count[i] if count[i] > 0 else np.float32(np.nan)


@compiled
def fill_lines(disparity: NDArray[np.float32], max_gap: int, tolerance: float, first: int,
               last: int) -> None:
    """Fill, in place, the runs of NaN of lines ``first .. last - 1`` between two close values.

    A run of at most ``max_gap`` unknown values between two known ones that differ by at most
    ``tolerance`` becomes the straight line between them; any other run stays unknown.
    """
    length = disparity.shape[1]
    for line in range(first, last):
        values = disparity[line]
        before = -1
        for i in range(length):
            if math.isnan(values[i]):
                continue
            gap = i - before - 1
            if before >= 0 and 0 < gap <= max_gap:
                a = float(values[before])
                b = float(values[i])
                if abs(a - b) <= tolerance:
                    for k in range(before + 1, i):
                        t = (k - before) / (i - before)
                        values[k] = np.float32(a + t * (b - a))
            before = i



@compiled
def cut_occlusions(disparity: NDArray[np.float32], jump: float, slope: float, reach: int,
                   first: int, last: int) -> None:
    """Set to NaN, in place, what rows ``first .. last - 1`` hold inside occluded bands.

    Along a row, known pixels a < b (nothing known between them) whose disparities rise by
    more than ``jump + slope * (b - a)`` are a depth edge, a nearer surface beginning at b.
    With D the highest disparity known in ``b .. b + reach - 1`` (the nearer surface's, also
    where its first pixels came out too low): if a is seen by the right camera, the nearer
    surface cannot begin before a + 1 + D - d(a) (it would hide a), so what is known nearer
    than a there (more than ``jump`` above it) came from the nearer side, spread into the
    band the right camera does not see: it is removed. Values farther than a stay.
    """
    width = disparity.shape[1]
    for y in range(first, last):
        values = disparity[y]
        before = -1
        x = 0
        while x < width:
            if math.isnan(values[x]):
                x += 1
                continue
            if before >= 0:
                a = float(values[before])
                b = float(values[x])
                if b - a > jump + slope * (x - before):
                    top = b
                    for k in range(x, min(x + reach, width)):
                        if values[k] > top:  # False for NaN
                            top = values[k]
                    end = min(before + 1 + int(math.ceil(top - a)), width)
                    if end > x:
                        for k in range(x, end):
                            if values[k] > a + jump:  # False for NaN; farther ones stay
                                values[k] = np.nan
                        x = end
                        continue
            before = x
            x += 1

"""The energy filter's neighbour counts by a uniform grid (see :func:`..energy.energy`).

The points of each image are bucket-sorted into square cells at least as wide as the radius, so
that all neighbours of a point lie in its own cell and the eight around it. Each close pair of
left points (squared distance at most radius squared, in float64) counts for both points'
``M_l``, and for their ``m_c`` when their right points are close too; each close pair of right
points counts for ``M_r``. A pair is tested once, from the earlier of its two points in cell
order.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['energy_kernel']

#: Cells are this much wider than the radius, so that rounding cannot put two points within
#: the radius of each other more than one cell apart.
_CELL_MARGIN = 1e-6
#: At most this many cells per point (and at least _MIN_CELLS): far-apart points and a small
#: radius get wider cells rather than a huge grid.
_CELLS_PER_POINT = 2
_MIN_CELLS = 64


@compiled
def _grid(xy: NDArray[np.float64], radius: float, order: NDArray[np.int64],
          starts: NDArray[np.int64], sorted_xy: NDArray[np.float64],
          cell_x: NDArray[np.int64], cell_y: NDArray[np.int64]) -> tuple[int, int]:
    """Bucket-sort the points ``xy`` (N, 2) into a grid of cells; return its (columns, rows).

    Fills ``order`` (the point at each sorted position), ``sorted_xy`` (its coordinates),
    ``cell_x`` and ``cell_y`` (its cell) and ``starts`` (the first sorted position of each
    cell, row-major, and N after the last; room for ``max(_CELLS_PER_POINT N, _MIN_CELLS) + 1``
    values).
    """
    n = xy.shape[0]
    min_x = max_x = xy[0, 0]
    min_y = max_y = xy[0, 1]
    for i in range(1, n):
        min_x = min(min_x, xy[i, 0])
        max_x = max(max_x, xy[i, 0])
        min_y = min(min_y, xy[i, 1])
        max_y = max(max_y, xy[i, 1])
    span_x = max_x - min_x
    span_y = max_y - min_y
    limit = float(max(_CELLS_PER_POINT * n, _MIN_CELLS))
    cell = radius * (1.0 + _CELL_MARGIN)
    if not cell > 0.0:
        cell = 1.0  # any size: only coinciding points are within a zero radius
    cols = rows = 1
    if math.isfinite(span_x) and math.isfinite(span_y):  # else one cell (far beyond pixels)
        while (span_x / cell + 1.0) * (span_y / cell + 1.0) > limit:
            cell *= 2.0
        cols = int(span_x / cell) + 1
        rows = int(span_y / cell) + 1
    cells = cols * rows
    cell_of = np.empty(n, np.int64)
    starts[:cells + 1] = 0
    for i in range(n):
        cx = min(int((xy[i, 0] - min_x) / cell), cols - 1) if cols > 1 else 0
        cy = min(int((xy[i, 1] - min_y) / cell), rows - 1) if rows > 1 else 0
        cell_of[i] = cy * cols + cx
        starts[cell_of[i] + 1] += 1
    for c in range(cells):
        starts[c + 1] += starts[c]
    # Each point after the ones of its cell already placed: the order within a cell is the
    # points' order.
    ends = starts[:cells].copy()
    for i in range(n):
        c = cell_of[i]
        k = ends[c]
        ends[c] = k + 1
        order[k] = i
        sorted_xy[k, 0] = xy[i, 0]
        sorted_xy[k, 1] = xy[i, 1]
        cell_x[k] = c % cols
        cell_y[k] = c // cols
    return cols, rows


@compiled
def _count(xy: NDArray[np.float64], other: NDArray[np.float64], radius_sq: float,
           cols: int, rows: int, starts: NDArray[np.int64], cell_x: NDArray[np.int64],
           cell_y: NDArray[np.int64], size: NDArray[np.int64],
           common: NDArray[np.int64]) -> None:
    """Count, per sorted position, the points within the radius (itself included) into ``size``.

    ``common`` counts those of them whose ``other`` points are within the radius of its own
    too. Each pair is tested once: from the earlier point, against the later points of its
    cell, those of the next cell of its row and those of the three cells of the next row
    around it.
    """
    n = xy.shape[0]
    size[:] = 1
    common[:] = 1
    for a in range(n):
        ax = xy[a, 0]
        ay = xy[a, 1]
        ox = other[a, 0]
        oy = other[a, 1]
        cx = cell_x[a]
        cy = cell_y[a]
        own = 0
        own_common = 0
        # Cells are row-major, so the later points of its cell and those of the next cell of
        # its row are one run of sorted positions, and the three cells below it another.
        row = cy * cols
        below = row + cols
        runs = 2 if cy + 1 < rows else 1
        for run in range(runs):
            if run == 0:
                first = a + 1
                last = starts[row + min(cx + 1, cols - 1) + 1]
            else:
                first = starts[below + max(cx - 1, 0)]
                last = starts[below + min(cx + 1, cols - 1) + 1]
            for b in range(first, last):
                # Without branches: whether a pair is close is a coin toss.
                ex = xy[b, 0] - ax
                ey = xy[b, 1] - ay
                fx = other[b, 0] - ox
                fy = other[b, 1] - oy
                close = ex * ex + ey * ey <= radius_sq
                both = close & (fx * fx + fy * fy <= radius_sq)
                hit = int(close)
                hit_both = int(both)
                size[b] += hit
                common[b] += hit_both
                own += hit
                own_common += hit_both
        size[a] += own
        common[a] += own_common


@compiled
def energy_kernel(left: NDArray[np.float64], right: NDArray[np.float64], radius: float,
                  out: NDArray[np.float64]) -> None:
    """Energy ``P`` of each match (left[i], right[i]) into ``out``; points (N, 2), finite.

    Points are neighbours when their squared distance is at most ``radius * radius`` (so a
    negative radius acts as its absolute value, as in the k-d tree; with NaN, none are).
    """
    n = left.shape[0]
    if n == 0:
        return
    radius = abs(radius)
    radius_sq = radius * radius
    order = np.empty(n, np.int64)
    starts = np.empty(max(_CELLS_PER_POINT * n, _MIN_CELLS) + 1, np.int64)
    cell_x = np.empty(n, np.int64)
    cell_y = np.empty(n, np.int64)
    points = np.empty((n, 2), np.float64)
    others = np.empty((n, 2), np.float64)
    size = np.empty(n, np.int64)
    common = np.empty(n, np.int64)
    size_left = np.empty(n, np.int64)
    common_left = np.empty(n, np.int64)
    # Left neighbours, and which of them are right neighbours too.
    cols, rows = _grid(left, radius, order, starts, points, cell_x, cell_y)
    for k in range(n):
        others[k, 0] = right[order[k], 0]
        others[k, 1] = right[order[k], 1]
    _count(points, others, radius_sq, cols, rows, starts, cell_x, cell_y, size, common)
    for k in range(n):
        size_left[order[k]] = size[k]
        common_left[order[k]] = common[k]
    # Right neighbours.
    cols, rows = _grid(right, radius, order, starts, points, cell_x, cell_y)
    _count(points, points, radius_sq, cols, rows, starts, cell_x, cell_y, size, common)
    for k in range(n):
        i = order[k]
        out[i] = common_left[i] / ((size_left[i] + size[k]) / 2.0)

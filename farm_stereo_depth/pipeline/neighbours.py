"""Pairs of points within a distance of each other, in numpy (a grid of cells, no tree).

The numpy references of the energy filter and of the support points' agreement need every pair
of points closer than a radius. A k-d tree (scipy's) answers that, but importing
``scipy.spatial`` costs 0.4 s of a node's start (of ~1.5 s on the 2-core AMD EPYC VM), and a
node runs these references for its first frames, while its compiled kernels load. Points are
put in square cells of the radius' size; a pair can only join a cell and itself or one of four of
its neighbours (right, and the three below), so each pair is found once, and its distance is
tested exactly: ``d^2 <= r^2`` in float64, as the tree tests it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['pairs_within']

#: Offsets (columns, rows) of the cells a cell's points are paired with; with the cell itself,
#: every neighbouring pair of cells once.
_OFFSETS = ((0, 0), (1, 0), (-1, 1), (0, 1), (1, 1))


def pairs_within(xy: NDArray[np.floating], radius_px: float) -> NDArray[np.int64]:
    """Every pair ``(i, j)``, ``i < j``, of the points ``xy`` (M, 2) at most ``radius_px`` apart.

    Returns
    -------
    ndarray of int64, shape (P, 2)
        In no particular order.

    Raises
    ------
    ValueError
        When a coordinate is not finite or the radius is NaN. (The test is ``d^2 <= r^2``,
        as the compiled kernels and scipy's k-d tree make it: a negative radius counts as its
        absolute value, an infinite one pairs every two points.)

    """
    points = np.asarray(xy, np.float64).reshape(-1, 2)
    radius = abs(float(radius_px))
    if not np.isfinite(points).all():
        msg = 'data must be finite, check for nan or inf values'
        raise ValueError(msg)
    if np.isnan(radius):
        msg = f'the radius must be a number, got {radius_px!r}'
        raise ValueError(msg)
    count = points.shape[0]
    if count < 2:
        return np.zeros((0, 2), np.int64)
    origin = points.min(axis=0)
    extent = points.max(axis=0) - origin
    # Cells of the radius' size, or larger while there would be far more cells than points
    # (a tiny radius): a pair of points within the radius still lies in neighbouring cells.
    cell = max(radius, 1e-9)
    budget = 4 * count + 4096
    if (extent[0] / cell + 3) * (extent[1] / cell + 3) > budget:
        cell = max(cell, float(np.sqrt((extent[0] + cell) * (extent[1] + cell) / budget)),
                   float(max(extent[0], extent[1])) / (budget - 3))
    cells = np.floor((points - origin) / cell).astype(np.int64)
    cols = int(cells[:, 0].max()) + 3  # a column either side: offsets never wrap to a row
    key = (cells[:, 1] + 1) * cols + (cells[:, 0] + 1)
    # Each cell's run of points in the order of their keys.
    order = np.argsort(key, kind='stable')
    per_cell = np.bincount(key, minlength=(int(cells[:, 1].max()) + 3) * cols)
    first_of_cell = np.cumsum(per_cell) - per_cell
    # Every point against the five cells at once: (5 M) cell keys.
    shift = np.array([dy * cols + dx for dx, dy in _OFFSETS], np.int64)
    wanted = (key[None, :] + shift[:, None]).ravel()
    start = first_of_cell[wanted]
    size = per_cell[wanted]
    total = int(size.sum())
    if total == 0:
        return np.zeros((0, 2), np.int64)
    first = np.repeat(np.tile(np.arange(count, dtype=np.int64), len(_OFFSETS)), size)
    # Position within each point's run of candidates: 0, 1, .. size - 1.
    within = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(size) - size, size)
    second = order[np.repeat(start, size) + within]
    # In its own cell (the first M keys) a pair is met twice: keep it once.
    own = int(size[:count].sum())
    keep = np.ones(total, bool)
    keep[:own] = first[:own] < second[:own]
    delta = points[first] - points[second]
    keep &= np.einsum('ij,ij->i', delta, delta) <= radius * radius
    first, second = first[keep], second[keep]
    return np.stack((np.minimum(first, second), np.maximum(first, second)), axis=1)

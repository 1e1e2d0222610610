"""Step 6: the energy filter of initial matches.

For a match (pL, pR): ``M_l`` are the initial matches whose left point lies within radius ``c``
of pL (the match itself included), ``M_r`` those whose right point lies within ``c`` of pR, and
``m_c`` the matches in both. ``P = m_c / ((|M_l| + |M_r|) / 2)`` is 1 when the neighbourhood moves
together from the left image to the right, and falls when the match disagrees with its
neighbours. A match is kept when ``P >= P_min``.

Speed: both neighbour searches are k-d trees built without balancing (~0.4 ms instead of ~0.8 ms
for 4000 points); ``m_c`` is read off the left pairs. ~3.2 ms for the 4158 matches of a farm
scene at c = 6 px where the first version took ~3.9 ms, with the same values.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ['energy']


def _pairs(xy: NDArray[np.floating], radius_px: float) -> NDArray[np.int64]:
    # A tree built for one query: skipping the balancing and compaction halves its build time
    # (~0.4 ms instead of ~0.8 ms for 4000 points); the pairs are the same.
    tree = cKDTree(xy, balanced_tree=False, compact_nodes=False)
    pairs = tree.query_pairs(radius_px, output_type='ndarray')
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def _neighbour_counts(pairs: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    return 1 + np.bincount(pairs[:, 0], minlength=n) + np.bincount(pairs[:, 1], minlength=n)


def energy(left_xy: NDArray[np.floating], right_xy: NDArray[np.floating], *,
           radius_px: float) -> NDArray[np.float64]:
    """Energy ``P`` (0..1] of each match; ``left_xy`` and ``right_xy`` are (M, 2)."""
    n = left_xy.shape[0]
    if n == 0:
        return np.zeros(0, np.float64)
    right = np.asarray(right_xy, np.float64)
    pairs_left = _pairs(left_xy, radius_px)
    pairs_right = _pairs(right, radius_px)
    size_left = _neighbour_counts(pairs_left, n)
    size_right = _neighbour_counts(pairs_right, n)
    # m_c: the left pairs whose right points are within the radius too (the same test as the
    # tree's, d^2 <= r^2 in float64), instead of sorting and intersecting both pair lists.
    offset = right[pairs_left[:, 0]] - right[pairs_left[:, 1]]
    close = np.einsum('ij,ij->i', offset, offset) <= radius_px * radius_px
    common = _neighbour_counts(pairs_left[close], n)
    return common / ((size_left + size_right) / 2.0)

"""Step 6: the energy filter of initial matches.

For a match (pL, pR): ``M_l`` are the initial matches whose left point lies within radius ``c``
of pL (the match itself included), ``M_r`` those whose right point lies within ``c`` of pR, and
``m_c`` the matches in both. ``P = m_c / ((|M_l| + |M_r|) / 2)`` is 1 when the neighbourhood moves
together from the left image to the right, and falls when the match disagrees with its
neighbours. A match is kept when ``P >= P_min``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ['energy']


def _pairs(xy: NDArray[np.floating], radius_px: float) -> NDArray[np.int64]:
    pairs = cKDTree(xy).query_pairs(radius_px, output_type='ndarray')
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def _neighbour_counts(pairs: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    return 1 + np.bincount(pairs[:, 0], minlength=n) + np.bincount(pairs[:, 1], minlength=n)


def energy(left_xy: NDArray[np.floating], right_xy: NDArray[np.floating], *,
           radius_px: float) -> NDArray[np.float64]:
    """Energy ``P`` (0..1] of each match; ``left_xy`` and ``right_xy`` are (M, 2)."""
    n = left_xy.shape[0]
    if n == 0:
        return np.zeros(0, np.float64)
    pairs_left = _pairs(left_xy, radius_px)
    pairs_right = _pairs(right_xy, radius_px)
    size_left = _neighbour_counts(pairs_left, n)
    size_right = _neighbour_counts(pairs_right, n)
    key_left = pairs_left[:, 0] * n + pairs_left[:, 1]
    key_right = pairs_right[:, 0] * n + pairs_right[:, 1]
    common = np.intersect1d(key_left, key_right, assume_unique=True)
    both = _neighbour_counts(np.stack([common // n, common % n], axis=1), n)
    return both / ((size_left + size_right) / 2.0)

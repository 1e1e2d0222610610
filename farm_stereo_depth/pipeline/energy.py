"""Step 6: the energy filter of initial matches.

For a match (pL, pR): ``M_l`` are the initial matches whose left point lies within radius ``c``
of pL (the match itself included), ``M_r`` those whose right point lies within ``c`` of pR, and
``m_c`` the matches in both. ``P = m_c / ((|M_l| + |M_r|) / 2)`` is 1 when the neighbourhood moves
together from the left image to the right, and falls when the match disagrees with its
neighbours. A match is kept when ``P >= P_min``.

Speed (this project's 2-core VM, c = 6 px, min of 10 runs on 4 frames of the sample farm drive,
~4600 matches each): the compiled kernel (:mod:`.kernels.energy`, used when the kernels are on)
bucket-sorts the points into a grid of cells of width c and tests each pair of points of the
same or neighbouring cells once: ~0.4 ms (~0.35 ms for the first 4000 matches), with the
same values as the numpy version (the same test, d^2 <= c^2 in float64).

The numpy version, the reference and the fallback: both neighbour searches are
:func:`.neighbours.pairs_within` (cells too, vectorized: ~2.8 ms for 4000 points on the AMD
EPYC VM, where scipy's k-d tree took ~2.0 ms but its import 0.4 s of a node's start); ``m_c``
is read off the left pairs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .kernels.energy import energy_kernel
from .neighbours import pairs_within

__all__ = ['energy']


def _neighbour_counts(pairs: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    return 1 + np.bincount(pairs[:, 0], minlength=n) + np.bincount(pairs[:, 1], minlength=n)


def energy(left_xy: NDArray[np.floating], right_xy: NDArray[np.floating], *,
           radius_px: float) -> NDArray[np.float64]:
    """Energy ``P`` (0..1] of each match; ``left_xy`` and ``right_xy`` are (M, 2)."""
    n = left_xy.shape[0]
    if n == 0:
        return np.zeros(0, np.float64)
    if kernels.enabled():
        return _energy_compiled(left_xy, right_xy, radius_px)
    return _energy_numpy(left_xy, right_xy, radius_px)


def _energy_numpy(left_xy: NDArray[np.floating], right_xy: NDArray[np.floating],
                  radius_px: float) -> NDArray[np.float64]:
    """:func:`energy` in numpy, the reference; at least one match."""
    n = left_xy.shape[0]
    right = np.asarray(right_xy, np.float64)
    pairs_left = pairs_within(left_xy, radius_px)
    pairs_right = pairs_within(right, radius_px)
    size_left = _neighbour_counts(pairs_left, n)
    size_right = _neighbour_counts(pairs_right, n)
    # m_c: the left pairs whose right points are within the radius too (the same test as the
    # pairs', d^2 <= r^2 in float64), instead of sorting and intersecting both pair lists.
    offset = right[pairs_left[:, 0]] - right[pairs_left[:, 1]]
    close = np.einsum('ij,ij->i', offset, offset) <= radius_px * radius_px
    common = _neighbour_counts(pairs_left[close], n)
    return common / ((size_left + size_right) / 2.0)


def _energy_compiled(left_xy: NDArray[np.floating], right_xy: NDArray[np.floating],
                     radius_px: float) -> NDArray[np.float64]:
    """:func:`energy` by the compiled kernel (:mod:`.kernels.energy`): the same values."""
    left = np.ascontiguousarray(left_xy, np.float64)
    right = np.ascontiguousarray(right_xy, np.float64)
    if left.ndim != 2 or left.shape[1] != 2 or left.shape != right.shape:
        msg = f'the points must be two (M, 2) arrays, not {left.shape} and {right.shape}'
        raise ValueError(msg)
    if not (np.isfinite(left).all() and np.isfinite(right).all()):
        msg = 'data must be finite, check for nan or inf values'  # as the numpy version says
        raise ValueError(msg)
    out = np.empty(left.shape[0], np.float64)
    energy_kernel(left, right, float(radius_px), out)
    return out

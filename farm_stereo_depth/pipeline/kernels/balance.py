"""Block-balanced selection of Canny points in two passes (see :func:`..balance.balance_points`).

The numpy version ranks the points of each block by one stable sort of a combined key; here a
per-block histogram of the gradient strength (11 bits) gives each block the strength at which
its share is reached, and one pass in the points' own order keeps those above it and, of those
at it, the first ones: the same points, in the same order, without a sort.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['block_strength', 'select_strongest']

#: Strengths are below this (|dx| + |dy| of a 3x3 Sobel on 8-bit pixels: at most 2040).
LEVELS = 2048


@compiled
def block_strength(xy: NDArray[np.int32], gx: NDArray[np.int16], gy: NDArray[np.int16],
                   width: int, height: int, cols: int, rows: int, block: NDArray[np.int64],
                   strength: NDArray[np.int64], available: NDArray[np.int64]) -> None:
    """Each point's block and ``|gx| + |gy|``; the points per block into ``available``."""
    available[:] = 0
    for i in range(xy.shape[0]):
        x = xy[i, 0]
        y = xy[i, 1]
        b = min(y * rows // height, rows - 1) * cols + min(x * cols // width, cols - 1)
        block[i] = b
        strength[i] = abs(np.int64(gx[y, x])) + abs(np.int64(gy[y, x]))
        available[b] += 1


@compiled
def select_strongest(block: NDArray[np.int64], strength: NDArray[np.int64],
                     take: NDArray[np.int64], chosen: NDArray[np.int64]) -> int:
    """Keep the ``take[b]`` strongest points of each block b, the earlier ones first at a tie.

    Their indices, ascending, go to the start of ``chosen``; returns how many.
    """
    blocks = take.shape[0]
    histogram = np.zeros((blocks, LEVELS), np.int64)
    for i in range(block.shape[0]):
        histogram[block[i], min(strength[i], LEVELS - 1)] += 1
    # Per block: the strength at which its share is reached, and how many of its ties to keep.
    cut = np.full(blocks, LEVELS, np.int64)
    ties = np.zeros(blocks, np.int64)
    for b in range(blocks):
        wanted = take[b]
        if wanted <= 0:
            continue
        above = 0
        for level in range(LEVELS - 1, -1, -1):
            here = histogram[b, level]
            if above + here >= wanted:
                cut[b] = level
                ties[b] = wanted - above
                break
            above += here
        else:
            cut[b] = -1  # the block has fewer points than its share: keep them all
    count = 0
    for i in range(block.shape[0]):
        b = block[i]
        s = min(strength[i], LEVELS - 1)
        if s > cut[b] or (s == cut[b] and ties[b] > 0):
            if s == cut[b]:
                ties[b] -= 1
            chosen[count] = i
            count += 1
    return count

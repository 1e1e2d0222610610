"""Block-balanced feature points: Canny points spread over the image, for uniformity.

Canny points crowd where the texture is strongest (near gravel, crop rows) and leave the far
road nearly empty: the paper's uniformity U measures exactly that. Balancing runs Canny at a
threshold low enough to give ``feature_oversample`` times the points wanted, then keeps, in each
of the ``rows x cols`` blocks, at most an equal share of the target, strongest gradient first;
the share a block cannot use (sky, blank road) is handed on to the blocks that have more
candidates. The points are still Canny edge pixels of the mean image, so the rest of the
pipeline is unchanged.

Speed (18000 candidates, 640x480): ~0.7 ms in numpy, most of it indexing and sorting; the
compiled selection (:mod:`.kernels.balance`) keeps the same points in ~0.1 ms.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from . import kernels
from .features import EdgePoints
from .kernels.balance import block_strength, select_strongest

__all__ = ['balance_points']

#: Largest |dx| + |dy| of a 3x3 Sobel on 8-bit pixels (4 x 255 each), within 11 bits.
_MAX_STRENGTH = 2047


def _shares(available: NDArray[np.int64], target: int) -> NDArray[np.int64]:
    """Points to take from each block: equal shares, the unused rest passed on (water-filling)."""
    take = np.zeros_like(available)
    left = target
    open_blocks = available > 0
    while left > 0 and open_blocks.any():
        share = max(1, left // int(open_blocks.sum()))
        room = available - take
        add = np.where(open_blocks, np.minimum(room, share), 0)
        if add.sum() == 0:
            break
        if add.sum() > left:
            # Last round: hand out what is left to the blocks with the most room.
            order = np.argsort(-room.ravel())
            add = np.zeros(room.size, np.int64)
            add[order[:left]] = 1
            add = add.reshape(room.shape) * (room > 0)
        take += add
        left -= int(add.sum())
        open_blocks = (available - take) > 0
    return take


def balance_points(candidates: EdgePoints, smoothed: NDArray[np.uint8], *, target_count: int,
                   cols: int, rows: int) -> EdgePoints:
    """Keep about ``target_count`` of the candidate points, spread evenly over the blocks.

    Parameters
    ----------
    candidates : EdgePoints
        Canny points of ``smoothed`` at a low threshold (more than the target).
    smoothed : ndarray of uint8, shape (H, W)
        The smoothed mean image, for the gradient strength that ranks points in a block.
    target_count : int
        Points wanted.
    cols, rows : int
        The blocks (those of the uniformity measure).

    """
    xy = candidates.xy
    if xy.shape[0] <= target_count:
        return candidates
    height, width = smoothed.shape
    # int16 Sobel: the same values as float Sobel, at a fraction of the memory and time.
    gx = np.asarray(cv2.Sobel(smoothed, cv2.CV_16S, 1, 0, ksize=3), np.int16)
    gy = np.asarray(cv2.Sobel(smoothed, cv2.CV_16S, 0, 1, ksize=3), np.int16)
    if kernels.enabled():
        n = xy.shape[0]
        block, strength = np.empty(n, np.int64), np.empty(n, np.int64)
        available = np.empty(rows * cols, np.int64)
        block_strength(np.ascontiguousarray(xy, np.int32), gx, gy, width, height, cols, rows,
                       block, strength, available)
        chosen = np.empty(n, np.int64)
        count = select_strongest(block, strength, _shares(available, target_count), chosen)
        return EdgePoints(xy=xy[chosen[:count]], high_threshold=candidates.high_threshold)
    strength = (np.abs(gx[xy[:, 1], xy[:, 0]].astype(np.int32))
                + np.abs(gy[xy[:, 1], xy[:, 0]].astype(np.int32)))
    block = (np.minimum(xy[:, 1] * rows // height, rows - 1) * cols
             + np.minimum(xy[:, 0] * cols // width, cols - 1))
    available = np.bincount(block, minlength=rows * cols).astype(np.int64)
    take = _shares(available, target_count)
    # Rank inside each block by strength: sort by (block, -strength), keep the first take[b].
    # One stable sort of a combined key (block major, strength descending) orders as the
    # lexsort of (block, -strength) did. Strength is at most 2040 (11 bits): with up to 32
    # blocks the key fits 16 bits, where numpy's stable sort is a radix sort (~0.08 ms for
    # 18000 points, against ~0.7 ms for the 64-bit key and ~2 ms for the lexsort).
    inverted = _MAX_STRENGTH - strength
    if rows * cols <= 32:
        key = (block.astype(np.uint16) << 11) | inverted.astype(np.uint16)
        order = np.argsort(key, kind='stable')
    else:
        order = np.argsort(block.astype(np.int64) * (_MAX_STRENGTH + 1) + inverted,
                           kind='stable')
    sorted_block = block[order]
    starts = np.searchsorted(sorted_block, np.arange(rows * cols))
    rank = np.arange(order.size) - starts[sorted_block]
    chosen = np.sort(order[rank < take[sorted_block]])
    return EdgePoints(xy=xy[chosen], high_threshold=candidates.high_threshold)

"""Step 3: uniformity of the feature points over a grid of blocks.

``U = 1 - sum_i |N_i - T/k| / T`` with ``N_i`` points in block ``i`` of ``k`` and ``T`` in all,
in percent (the printed formula divides by ``k*T``, which would put every image above 92%; the
paper's own figures fit this form). All points in one block give the formula's minimum,
``1 - 2 (k - 1) / k`` (-92% for 5x5): U can be negative for very clustered points.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .result import Uniformity

__all__ = ['block_counts', 'uniformity', 'uniformity_from_counts']


def block_counts(xy: NDArray[np.integer], *, width: int, height: int, cols: int,
                 rows: int) -> NDArray[np.int64]:
    """Count the points of ``xy`` (N, 2) in each of ``rows x cols`` equal blocks of the image."""
    col = np.clip((xy[:, 0].astype(np.int64) * cols) // width, 0, cols - 1)
    row = np.clip((xy[:, 1].astype(np.int64) * rows) // height, 0, rows - 1)
    counts = np.bincount(row * cols + col, minlength=rows * cols)
    return counts.astype(np.int64).reshape(rows, cols)


def uniformity_from_counts(counts: NDArray[np.int64]) -> float:
    """U in percent for given block counts; NaN when there is no point."""
    total = float(counts.sum())
    if total <= 0.0:
        return float('nan')
    k = counts.size
    return 100.0 * (1.0 - float(np.abs(counts - total / k).sum()) / total)


def uniformity(xy: NDArray[np.integer], *, width: int, height: int, cols: int = 5,
               rows: int = 5) -> Uniformity:
    """Uniformity of the points ``xy`` (N, 2) over ``rows x cols`` blocks (paper: 5x5)."""
    counts = block_counts(xy, width=width, height=height, cols=cols, rows=rows)
    return Uniformity(percent=uniformity_from_counts(counts), block_counts=counts)

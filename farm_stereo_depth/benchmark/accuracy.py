"""How right a result is: matches within 1 px of the true disparity, and the dense map's.

A match counts as right when ``|disparity - truth|`` at its left point (rounded to the pixel)
is at most 1 px; a match where the truth is unknown (sky, beyond the range) counts as wrong.
The dense map is judged where both it and the truth are known.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..pipeline import PipelineResult

__all__ = ['TOLERANCE_PX', 'Accuracy', 'accuracy_of']

#: Largest disparity error of a right match, px.
TOLERANCE_PX = 1.0


class Accuracy(NamedTuple):
    """Counts from one or more results; add them up with :meth:`plus`."""

    matches: int
    matches_right: int
    dense_known: int
    dense_right: int
    pixels: int

    def plus(self, other: Accuracy) -> Accuracy:
        """Both counts together."""
        return Accuracy(*(a + b for a, b in zip(self, other, strict=True)))

    @property
    def share_right(self) -> float:
        """Share of matches within the tolerance (NaN without matches)."""
        return self.matches_right / self.matches if self.matches else float('nan')

    @property
    def dense_share_known(self) -> float:
        """Share of pixels the dense map knows, where the truth is known too."""
        return self.dense_known / self.pixels if self.pixels else float('nan')

    @property
    def dense_share_right(self) -> float:
        """Share of known dense pixels within the tolerance (NaN when none is known)."""
        return self.dense_right / self.dense_known if self.dense_known else float('nan')


def accuracy_of(result: PipelineResult, truth_px: NDArray[np.floating]) -> Accuracy:
    """Count the right matches and dense pixels of ``result`` against the true disparity."""
    height, width = truth_px.shape
    matches = result.matches
    xs = np.clip(np.rint(matches.left_xy[:, 0]).astype(np.int64), 0, width - 1)
    ys = np.clip(np.rint(matches.left_xy[:, 1]).astype(np.int64), 0, height - 1)
    with np.errstate(invalid='ignore'):
        right = np.abs(matches.disparity_px - truth_px[ys, xs]) <= TOLERANCE_PX
        truth_known = np.isfinite(truth_px)
        known = np.isfinite(result.disparity_px) & truth_known
        dense_right = known & (np.abs(result.disparity_px - truth_px) <= TOLERANCE_PX)
    return Accuracy(matches=matches.count, matches_right=int(right.sum()),
                    dense_known=int(known.sum()), dense_right=int(dense_right.sum()),
                    pixels=int(truth_known.sum()))

"""What one run of the pipeline returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ['Matches', 'PipelineResult', 'Uniformity']


@dataclass(frozen=True)
class Uniformity:
    """Uniformity of a set of points over a grid of blocks (step 3).

    Attributes
    ----------
    percent : float
        ``100 * (1 - sum_i |N_i - T/k| / T)``; 100 is perfectly even, NaN when there is no point.
    block_counts : ndarray of int64, shape (rows, cols)
        Points in each block, row-major from the top-left block.

    """

    percent: float
    block_counts: NDArray[np.int64]


@dataclass(frozen=True)
class Matches:
    """Kept matches; every array has one entry per match.

    Image coordinates have pixel centres at integers, x right and y down. Points are in the left
    camera's optical frame (REP 103: z forward, x right, y down), in metres.

    Attributes
    ----------
    left_xy : ndarray of float32, shape (M, 2)
    right_xy : ndarray of float32, shape (M, 2)
        Right x is sub-pixel where the method refines it.
    disparity_px : ndarray of float32, shape (M,)
        ``left x - right x``.
    depth_m : ndarray of float32, shape (M,)
        ``fx * B / d``.
    points_m : ndarray of float32, shape (M, 3)
        X, Y, Z of each match.
    confidence : ndarray of float32, shape (M,)
        0..1, higher is more certain.
    cost : ndarray of float32, shape (M,)
        Matching cost of the kept match (mean absolute descriptor difference or distance).

    """

    left_xy: NDArray[np.float32]
    right_xy: NDArray[np.float32]
    disparity_px: NDArray[np.float32]
    depth_m: NDArray[np.float32]
    points_m: NDArray[np.float32]
    confidence: NDArray[np.float32]
    cost: NDArray[np.float32]

    @property
    def count(self) -> int:
        """Number of matches."""
        return int(self.disparity_px.shape[0])

    @staticmethod
    def empty() -> Matches:
        """No match."""
        z1 = np.zeros(0, np.float32)
        z2 = np.zeros((0, 2), np.float32)
        return Matches(z2, z2.copy(), z1, z1.copy(), np.zeros((0, 3), np.float32), z1.copy(),
                       z1.copy())


@dataclass(frozen=True)
class PipelineResult:
    """Everything one image pair gave.

    Attributes
    ----------
    method : str
    image_size : (width, height) in px
    left_points, right_points : ndarray of int32, shape (N, 2)
        Feature points (x, y) of each image.
    initial_match_count : int
        Matches before the energy filter.
    matches : Matches
        Matches kept after every filter.
    energy_kept_ratio : float
        Share of the initial matches the energy filter kept (NaN without initial matches).
    uniformity_left, uniformity_right : Uniformity
        Of the feature points of each image.
    depth_m : ndarray of float32, shape (H, W)
        Dense depth in metres along the optical axis; NaN where unknown.
    disparity_px : ndarray of float32, shape (H, W)
        Dense disparity in pixels; NaN where unknown.
    canny_high_threshold : float
        The Canny high threshold used for the left image (NaN for methods without Canny).
    timings_ms : dict of str to float
        Time of each stage, in the order run, and ``total``.

    """

    method: str
    image_size: tuple[int, int]
    left_points: NDArray[np.int32]
    right_points: NDArray[np.int32]
    initial_match_count: int
    matches: Matches
    energy_kept_ratio: float
    uniformity_left: Uniformity
    uniformity_right: Uniformity
    depth_m: NDArray[np.float32]
    disparity_px: NDArray[np.float32]
    canny_high_threshold: float
    timings_ms: dict[str, float] = field(default_factory=dict)

"""The paper's "conventional SIFT" baseline: OpenCV SIFT with Lowe's ratio test.

Keypoints and descriptors come from OpenCV's SIFT on the grey image; each left keypoint is matched
to the right keypoints that satisfy the same epipolar (row tolerance) and disparity constraints
as the other methods, and kept when its best distance is below ``ratio`` times the second best.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['SiftMatches', 'sift_match']


@dataclass(frozen=True)
class SiftMatches:
    """Keypoints of both images and the kept matches between them."""

    left_keypoints_xy: NDArray[np.float32]
    right_keypoints_xy: NDArray[np.float32]
    left_index: NDArray[np.int64]
    right_index: NDArray[np.int64]
    distance: NDArray[np.float32]
    ratio: NDArray[np.float32]


def _detect(grey: NDArray[np.uint8]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    sift = cv2.SIFT.create()
    keypoints, descriptors = sift.detectAndCompute(grey, None)
    xy = np.array([k.pt for k in keypoints], np.float32).reshape(-1, 2)
    if descriptors is None:
        descriptors = np.zeros((0, 128), np.float32)
    return xy, descriptors.astype(np.float32)


def sift_match(left_grey: NDArray[np.uint8], right_grey: NDArray[np.uint8], *,
               min_disparity_px: float, max_disparity_px: float, tolerance_rows: float,
               ratio: float) -> SiftMatches:
    """Detect, describe and match SIFT keypoints under the epipolar and disparity constraints."""
    lxy, ldesc = _detect(left_grey)
    rxy, rdesc = _detect(right_grey)
    none = np.zeros(0, np.int64)
    if lxy.shape[0] == 0 or rxy.shape[0] == 0:
        return SiftMatches(lxy, rxy, none, none.copy(), np.zeros(0, np.float32),
                           np.zeros(0, np.float32))
    d = lxy[:, None, 0] - rxy[None, :, 0]
    allowed = ((np.abs(lxy[:, None, 1] - rxy[None, :, 1]) <= tolerance_rows + 0.5)
               & (d >= min_disparity_px) & (d <= max_disparity_px))
    squared = ((ldesc * ldesc).sum(1)[:, None] + (rdesc * rdesc).sum(1)[None, :]
               - 2.0 * ldesc @ rdesc.T)
    distance = np.sqrt(np.maximum(squared, 0.0))
    distance[~allowed] = np.inf
    if distance.shape[1] >= 2:
        two = np.argpartition(distance, 1, axis=1)[:, :2]
    else:
        two = np.zeros((distance.shape[0], 2), np.int64)
    d2 = np.take_along_axis(distance, two, axis=1)
    swap = d2[:, 1] < d2[:, 0]
    two[swap] = two[swap][:, ::-1]
    d2[swap] = d2[swap][:, ::-1]
    best, second = d2[:, 0], d2[:, 1] if distance.shape[1] >= 2 else np.full(len(d2), np.inf)
    with np.errstate(invalid='ignore', divide='ignore'):
        r = np.where(np.isfinite(second), best / np.maximum(second, 1e-9), 0.0)
    keep = np.isfinite(best) & (r < ratio)
    index = np.nonzero(keep)[0]
    return SiftMatches(lxy, rxy, index.astype(np.int64), two[index, 0].astype(np.int64),
                       best[index].astype(np.float32), r[index].astype(np.float32))

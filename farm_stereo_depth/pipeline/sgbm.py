"""OpenCV's semi-global block matching, the dense method most ROS users would pick instead."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['sgbm_disparity']


def sgbm_disparity(left_grey: NDArray[np.uint8], right_grey: NDArray[np.uint8], *,
                   min_disparity_px: float, max_disparity_px: float, block_size_px: int,
                   uniqueness_percent: int) -> NDArray[np.float32]:
    """Dense disparity (H, W) float32 in px by StereoSGBM; NaN where SGBM found none."""
    min_d = int(math.floor(min_disparity_px))
    count = int(math.ceil((max_disparity_px - min_d + 1) / 16.0)) * 16
    # OpenCV needs width - (min_d + count) > block / 2: a range wider than the image is cut to
    # what the image can hold (larger disparities have no overlap to match in anyway).
    width = left_grey.shape[1]
    fits = (width - min_d - block_size_px // 2 - 1) // 16 * 16
    if fits < 16:
        return np.full(left_grey.shape[:2], np.nan, np.float32)
    count = min(count, fits)
    area = block_size_px * block_size_px
    matcher = cv2.StereoSGBM.create(
        minDisparity=min_d, numDisparities=count, blockSize=block_size_px, P1=8 * area,
        P2=32 * area, disp12MaxDiff=1, uniquenessRatio=uniqueness_percent,
        speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM)
    raw = np.asarray(matcher.compute(left_grey, right_grey), np.int16)
    disparity = raw.astype(np.float32) / 16.0
    disparity[(raw < min_d * 16) | (disparity > max_disparity_px)] = np.nan
    return disparity

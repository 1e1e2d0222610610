"""The pair with its matches drawn, for rqt_image_view (``~/matches/image``)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['draw_matches']


def draw_matches(left_rgb: NDArray[np.uint8], right_rgb: NDArray[np.uint8], left_xy: NDArray[Any],
                 right_xy: NDArray[Any], confidence: NDArray[Any], *,
                 max_lines: int = 400) -> NDArray[np.uint8]:
    """Draw the left and right images side by side with a line per match.

    Parameters
    ----------
    left_rgb, right_rgb : ndarray of uint8, shape (H, W, 3)
        The pair.
    left_xy, right_xy : ndarray, shape (M, 2)
        Matched points (x, y) in each image.
    confidence : ndarray, shape (M,)
        0..1; the line goes from red (0) to green (1).
    max_lines : int
        At most this many matches are drawn, evenly chosen, so that the picture stays readable.

    Returns
    -------
    ndarray of uint8, shape (H, 2 W, 3)
        RGB.

    """
    height, width = left_rgb.shape[:2]
    canvas = np.ascontiguousarray(np.concatenate([left_rgb, right_rgb], axis=1))
    left_xy = np.asarray(left_xy, dtype=np.float64).reshape(-1, 2)
    right_xy = np.asarray(right_xy, dtype=np.float64).reshape(-1, 2)
    confidence = np.clip(np.nan_to_num(np.asarray(confidence, dtype=np.float64)), 0.0, 1.0)
    count = left_xy.shape[0]
    chosen = np.linspace(0, count - 1, min(count, max_lines)).astype(int) if count else \
        np.zeros(0, int)
    for i in chosen:
        c = confidence[i] if i < confidence.shape[0] else 0.0
        colour = (int(255 * (1.0 - c)), int(255 * c), 0)
        p = (int(round(left_xy[i, 0])), int(round(left_xy[i, 1])))
        q = (int(round(right_xy[i, 0])) + width, int(round(right_xy[i, 1])))
        cv2.line(canvas, p, q, colour, 1, cv2.LINE_AA)
        cv2.circle(canvas, p, 2, colour, -1)
        cv2.circle(canvas, q, 2, colour, -1)
    assert canvas.shape == (height, 2 * width, 3)
    return canvas

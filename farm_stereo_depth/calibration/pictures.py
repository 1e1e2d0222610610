"""Pictures for a person to check a calibration: the corners found, and a rectified pair."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import numpy.typing as npt

from farm_stereo_depth.rectify.rectifier import StereoRectifier

from .board import Chessboard
from .rig import DetectedPair
from .stereo import StereoCalibration
from .views import ViewPair

__all__ = ['corner_mosaic', 'rectified_pair_picture']

_GREEN = (0, 200, 0)
_RED = (0, 0, 230)


def _bgr(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    if image.ndim == 2:
        converted = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.shape[2] == 1:
        converted = cv2.cvtColor(image[:, :, 0], cv2.COLOR_GRAY2BGR)
    elif image.shape[2] == 4:
        converted = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    else:
        converted = image.copy()
    return np.asarray(converted, dtype=np.uint8)


def _label(image: npt.NDArray[np.uint8], text: str, colour: tuple[int, int, int]) -> None:
    scale = max(0.45, image.shape[1] / 1200.0)
    thickness = max(1, round(scale * 1.5))
    cv2.putText(image, text, (6, int(30 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0),
                thickness + 2, cv2.LINE_AA)
    cv2.putText(image, text, (6, int(30 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, colour,
                thickness, cv2.LINE_AA)


def _with_corners(image: npt.NDArray[np.uint8], corners: npt.NDArray[np.float32] | None,
                  board: Chessboard, text: str, width_px: int) -> npt.NDArray[np.uint8]:
    picture = _bgr(image)
    if corners is not None:
        cv2.drawChessboardCorners(picture, board.pattern_size,
                                  corners.reshape(-1, 1, 2).astype(np.float32), True)
    scale = width_px / image.shape[1]
    picture = np.asarray(cv2.resize(picture, None, fx=scale, fy=scale,
                                    interpolation=cv2.INTER_AREA), dtype=np.uint8)
    if corners is not None:
        _label(picture, text, _GREEN)
    else:
        _label(picture, f'{text}: not found', _RED)
    return picture


def corner_mosaic(pairs: Sequence[ViewPair], detections: Sequence[DetectedPair],
                  board: Chessboard, *, max_pairs: int = 12,
                  thumbnail_width_px: int = 320) -> npt.NDArray[np.uint8]:
    """Draw the detected corners of up to ``max_pairs`` view pairs, left beside right.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        A BGR mosaic, two pairs to a row; pairs without a board say so in red.

    """
    tiles = []
    for pair, found in list(zip(pairs, detections, strict=True))[:max_pairs]:
        left = _with_corners(pair.left, found.left_corners, board, f'{pair.name} left',
                             thumbnail_width_px)
        right = _with_corners(pair.right, found.right_corners, board, 'right',
                              thumbnail_width_px)
        tiles.append(np.hstack([left, right]))
    if len(tiles) % 2:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i:i + 2]) for i in range(0, len(tiles), 2)]
    return np.vstack(rows)


def rectified_pair_picture(pair: ViewPair, calibration: StereoCalibration, *,
                           line_spacing_px: int = 24) -> npt.NDArray[np.uint8]:
    """Rectify one pair and draw horizontal lines across both images.

    In a good calibration every feature lies on the same line in the left and the right image.

    Returns
    -------
    ndarray, shape (H, 2 W, 3), uint8
        The rectified left and right images side by side (BGR) with green lines.

    """
    rectifier = StereoRectifier()
    left, right, _ = rectifier.rectify_pair(pair.left, pair.right, calibration.left,
                                            calibration.right)
    picture = np.hstack([_bgr(left), _bgr(right)])
    for y in range(line_spacing_px // 2, picture.shape[0], line_spacing_px):
        cv2.line(picture, (0, y), (picture.shape[1] - 1, y), _GREEN, 1)
    _label(picture, f'rectified {pair.name}', _GREEN)
    return picture

"""Chessboard corners in one image, refined to sub-pixel accuracy."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from .board import Chessboard
from .errors import RigCalibrationError

__all__ = ['detect_chessboard', 'to_gray']

_FIND_FLAGS = (cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
               | cv2.CALIB_CB_FAST_CHECK)
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 40, 1e-3)
_MAX_HALF_WINDOW_PX = 11
_MIN_HALF_WINDOW_PX = 2


def to_gray(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """Return a uint8 grey image of an HxW, HxWx1, HxWx3 (BGR) or HxWx4 (BGRA) image.

    Raises
    ------
    RigCalibrationError
        If the image is not uint8 or has another shape.

    """
    array = np.asarray(image)
    if array.dtype != np.uint8:
        msg = f'calibration images must be 8-bit, got dtype {array.dtype}'
        raise RigCalibrationError(msg)
    if array.ndim == 2:
        return array
    if array.ndim == 3 and array.shape[2] == 1:
        return array[:, :, 0]
    if array.ndim == 3 and array.shape[2] == 3:
        return np.asarray(cv2.cvtColor(array, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    if array.ndim == 3 and array.shape[2] == 4:
        return np.asarray(cv2.cvtColor(array, cv2.COLOR_BGRA2GRAY), dtype=np.uint8)
    msg = f'calibration images must be HxW or HxWx1/3/4, got shape {array.shape}'
    raise RigCalibrationError(msg)


def _half_window_px(corners: npt.NDArray[np.float32], board: Chessboard) -> int:
    grid = corners.reshape(board.rows, board.cols, 2)
    along_rows = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    down_cols = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    spacing_px = float(min(along_rows.min(), down_cols.min()))
    # The search window must stay inside the squares that meet at the corner.
    return int(np.clip(spacing_px * 0.4, _MIN_HALF_WINDOW_PX, _MAX_HALF_WINDOW_PX))


def detect_chessboard(image: npt.NDArray[np.uint8],
                      board: Chessboard) -> npt.NDArray[np.float32] | None:
    """Find the inner corners of ``board`` in ``image``.

    Parameters
    ----------
    image : ndarray
        8-bit image, grey or BGR.
    board : Chessboard
        The target.

    Returns
    -------
    ndarray, shape (cols * rows, 2), float32, or None
        Corner pixel coordinates (x right, y down; pixel centres at integers) in the order of
        :meth:`Chessboard.object_points`, refined by ``cv2.cornerSubPix`` with a window that
        scales with the square size in the image; None when the whole board is not found.

    """
    gray = to_gray(image)
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=_FIND_FLAGS)
    if not found or corners is None or len(corners) != board.corner_count:
        return None
    corners = np.asarray(corners, dtype=np.float32).reshape(-1, 1, 2)
    half = _half_window_px(corners.reshape(-1, 2), board)
    refined = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return np.asarray(refined, dtype=np.float32).reshape(-1, 2)

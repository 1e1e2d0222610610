"""The chessboard target: its inner-corner grid, its square size and its corners in metres."""

from __future__ import annotations

from dataclasses import dataclass
import math
import re

import numpy as np
import numpy.typing as npt

from .errors import RigCalibrationError

__all__ = ['Chessboard', 'parse_board']

_BOARD_PATTERN = re.compile(r'^\s*(\d+)\s*[xX]\s*(\d+)\s*$')


@dataclass(frozen=True)
class Chessboard:
    """A chessboard of ``cols`` x ``rows`` inner corners and squares of ``square_m`` metres.

    ``cols`` and ``rows`` count inner corners (where four squares meet), as OpenCV and ROS's
    camera_calibration do: a board of 10 x 7 squares has 9 x 6 inner corners. A board with one
    count even and the other odd has no 180-degree symmetry, which keeps corner order steady.

    Raises
    ------
    RigCalibrationError
        If a count is below 2 or the square size is not a positive, finite number.

    """

    cols: int
    rows: int
    square_m: float

    def __post_init__(self) -> None:
        for name in ('cols', 'rows'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                msg = f'board {name} must be an integer of at least 2 inner corners, got {value!r}'
                raise RigCalibrationError(msg)
        if not (isinstance(self.square_m, (int, float)) and math.isfinite(self.square_m)
                and self.square_m > 0.0):
            msg = f'board square size must be a positive number of metres, got {self.square_m!r}'
            raise RigCalibrationError(msg)

    @property
    def pattern_size(self) -> tuple[int, int]:
        """``(cols, rows)`` as ``cv2.findChessboardCorners`` takes it."""
        return self.cols, self.rows

    @property
    def corner_count(self) -> int:
        """Number of inner corners."""
        return self.cols * self.rows

    def object_points(self) -> npt.NDArray[np.float32]:
        """Return the inner corners in the board frame, in OpenCV's detection order.

        Returns
        -------
        ndarray, shape (cols * rows, 3), float32
            ``(x, y, 0)`` in metres: x along a row (``cols`` corners), y down the rows, the
            first corner at the origin.

        """
        ys, xs = np.mgrid[0:self.rows, 0:self.cols]
        points = np.zeros((self.corner_count, 3), dtype=np.float32)
        points[:, 0] = xs.ravel() * self.square_m
        points[:, 1] = ys.ravel() * self.square_m
        return points

    def __str__(self) -> str:
        return f'{self.cols}x{self.rows} board of {self.square_m * 1000:g} mm squares'


def parse_board(text: str, square_m: float) -> Chessboard:
    """Build a :class:`Chessboard` from ``'COLSxROWS'`` (inner corners) and the square size.

    Raises
    ------
    RigCalibrationError
        If ``text`` is not two integers joined by ``x`` or the board is invalid.

    """
    match = _BOARD_PATTERN.match(text)
    if match is None:
        msg = f'board must be COLSxROWS inner corners, such as 9x6, got {text!r}'
        raise RigCalibrationError(msg)
    return Chessboard(cols=int(match.group(1)), rows=int(match.group(2)), square_m=square_m)

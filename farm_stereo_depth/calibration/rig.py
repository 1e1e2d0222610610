"""Calibrating the rig from view pairs: find the board in both images, then fit the pair."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .board import Chessboard
from .detect import detect_chessboard
from .errors import RigCalibrationError
from .stereo import DEFAULT_MIN_VIEWS, StereoCalibration, calibrate_stereo
from .views import ViewPair

__all__ = ['DetectedPair', 'RigCalibration', 'calibrate_rig', 'detect_pairs']


@dataclass(frozen=True, eq=False)
class DetectedPair:
    """The board corners found in one view pair (None on a side where it was not found)."""

    name: str
    left_corners: npt.NDArray[np.float32] | None
    right_corners: npt.NDArray[np.float32] | None

    @property
    def usable(self) -> bool:
        """Whether the board was found in both images."""
        return self.left_corners is not None and self.right_corners is not None

    @property
    def problem(self) -> str:
        """Why the pair is not used ('' when it is)."""
        if self.usable:
            return ''
        missing = [side for side, corners in (('left', self.left_corners),
                                              ('right', self.right_corners)) if corners is None]
        return f'board not found in the {" and ".join(missing)} image'


@dataclass(frozen=True, eq=False)
class RigCalibration:
    """A calibration with the detections it came from."""

    calibration: StereoCalibration
    detections: tuple[DetectedPair, ...]

    @property
    def used(self) -> tuple[DetectedPair, ...]:
        """The pairs that went into the calibration."""
        return tuple(d for d in self.detections if d.usable)

    @property
    def rejected(self) -> tuple[DetectedPair, ...]:
        """The pairs left out, each with its :attr:`DetectedPair.problem`."""
        return tuple(d for d in self.detections if not d.usable)


def _same_order(left: npt.NDArray[np.float32],
                right: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    # A parallel rig sees the board alike from both cameras: the first-to-last corner vectors
    # point the same way. When they do not, the detector started from the opposite corner.
    if float(np.dot(left[-1] - left[0], right[-1] - right[0])) < 0.0:
        return np.ascontiguousarray(right[::-1])
    return right


def detect_pairs(pairs: Sequence[ViewPair], board: Chessboard) -> tuple[DetectedPair, ...]:
    """Find ``board`` in both images of each pair, with the corners of a pair in one order."""
    detections = []
    for pair in pairs:
        left = detect_chessboard(pair.left, board)
        right = detect_chessboard(pair.right, board)
        if left is not None and right is not None:
            right = _same_order(left, right)
        detections.append(DetectedPair(pair.name, left, right))
    return tuple(detections)


def calibrate_rig(pairs: Sequence[ViewPair], board: Chessboard, *, fix_k3: bool = True,
                  rational: bool = False, alpha: float = 0.0,
                  min_views: int = DEFAULT_MIN_VIEWS, left_name: str = 'left',
                  right_name: str = 'right') -> RigCalibration:
    """Calibrate the rig from view pairs of ``board``.

    Parameters
    ----------
    pairs : sequence of ViewPair
        Views of one size (:func:`~farm_stereo_depth.calibration.views.load_view_pairs`).
    board : Chessboard
        The target.
    fix_k3, rational, alpha, min_views, left_name, right_name
        As :func:`~farm_stereo_depth.calibration.stereo.calibrate_stereo`.

    Raises
    ------
    RigCalibrationError
        If there are no pairs, the board is found in no pair, too few pairs are usable, or the
        fit fails.

    """
    if not pairs:
        msg = 'no view pairs to calibrate from'
        raise RigCalibrationError(msg)
    detections = detect_pairs(pairs, board)
    used = [d for d in detections if d.usable]
    if not any(d.left_corners is not None or d.right_corners is not None for d in detections):
        msg = (f'the {board.cols}x{board.rows} board was not found in any of the {len(pairs)} '
               'pair(s); --board counts inner corners (a board of 10x7 squares is 9x6), and '
               'the whole board must be in view')
        raise RigCalibrationError(msg)
    if len(used) < min_views:
        left_only = sum(d.left_corners is not None and d.right_corners is None for d in detections)
        right_only = sum(d.right_corners is not None and d.left_corners is None
                         for d in detections)
        msg = (f'too few usable views: the {board.cols}x{board.rows} board was found in both '
               f'images of {len(used)} of {len(pairs)} pair(s) (in the left image only: '
               f'{left_only}, in the right only: {right_only}); at least {min_views} are '
               'needed, with the whole board in view of both cameras')
        raise RigCalibrationError(msg)
    height, width = pairs[0].left.shape[:2]
    calibration = calibrate_stereo(
        [d.left_corners for d in used if d.left_corners is not None],
        [d.right_corners for d in used if d.right_corners is not None], board, (width, height),
        fix_k3=fix_k3, rational=rational, alpha=alpha, min_views=min_views,
        left_name=left_name, right_name=right_name)
    return RigCalibration(calibration=calibration, detections=detections)

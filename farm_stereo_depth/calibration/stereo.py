"""Stereo calibration and rectification of the rig from chessboard corners.

Each camera is first calibrated alone (``cv2.calibrateCamera``), then both are refined together
with the rotation and translation between them (``cv2.stereoCalibrateExtended``), and
``cv2.stereoRectify`` gives the rectifying rotations R1, R2 and projections P1, P2. The result
holds the two :class:`~farm_stereo_depth.rectify.model.CameraModel` that the camera_info YAML
files carry, and the figures that tell whether the calibration is good: the RMS reprojection
error, the baseline, the focal length, and how well rectified rows of the corners agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from farm_stereo_depth.rectify.maps import rectify_points
from farm_stereo_depth.rectify.model import CameraModel

from .board import Chessboard
from .errors import RigCalibrationError

__all__ = ['DEFAULT_MIN_VIEWS', 'StereoCalibration', 'calibrate_stereo']

#: Fewest view pairs accepted; more (15-30, varied in tilt and place) calibrate better.
DEFAULT_MIN_VIEWS = 6

_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-10)


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """A calibrated, rectified stereo pair and the figures of its quality.

    Attributes
    ----------
    left, right : CameraModel
        Raw K and D of each camera with the rectification R and projection P; the right P
        carries ``Tx = -fx * baseline_m``.
    rotation : ndarray, shape (3, 3)
        R of OpenCV: ``X_right = rotation @ X_left + translation_m``.
    translation_m : ndarray, shape (3,)
        T of OpenCV, in metres.
    rms_px : float
        RMS reprojection error of the joint stereo fit over both cameras, px.
    view_rms_px : ndarray, shape (views, 2)
        RMS reprojection error of each view pair, left and right, px.
    rectified_row_error_px : float
        Mean of ``|y_left - y_right|`` of the corners after rectification, px (0 is perfect).
    rectified_row_error_max_px : float
        Largest such difference, px.
    view_count : int
        View pairs used.

    """

    left: CameraModel
    right: CameraModel
    rotation: npt.NDArray[np.float64]
    translation_m: npt.NDArray[np.float64]
    rms_px: float
    view_rms_px: npt.NDArray[np.float64]
    rectified_row_error_px: float
    rectified_row_error_max_px: float
    view_count: int

    @property
    def baseline_m(self) -> float:
        """Distance between the optical centres, ``|T|``, metres."""
        return float(np.linalg.norm(self.translation_m))

    @property
    def focal_px(self) -> float:
        """Focal length of the rectified pair, ``P[0, 0]``, px (what the pipeline uses)."""
        return self.left.fx_px


def _as_views(corners: Sequence[npt.NDArray[np.float32]],
              board: Chessboard) -> list[npt.NDArray[np.float32]]:
    views = []
    for index, view in enumerate(corners):
        array = np.asarray(view, dtype=np.float32).reshape(-1, 2)
        if array.shape[0] != board.corner_count:
            msg = (f'view {index} has {array.shape[0]} corners; the {board} has '
                   f'{board.corner_count}')
            raise RigCalibrationError(msg)
        views.append(array.reshape(-1, 1, 2))
    return views


def _f64(values: object) -> npt.NDArray[np.float64]:
    return np.asarray(values, dtype=np.float64)


def _flags(*, fix_k3: bool, rational: bool) -> int:
    flags = 0
    if rational:
        flags |= cv2.CALIB_RATIONAL_MODEL
    if fix_k3:
        flags |= cv2.CALIB_FIX_K3
    return flags


def calibrate_stereo(left_corners: Sequence[npt.NDArray[np.float32]],
                     right_corners: Sequence[npt.NDArray[np.float32]], board: Chessboard,
                     image_size: tuple[int, int], *, fix_k3: bool = True,
                     rational: bool = False, alpha: float = 0.0,
                     min_views: int = DEFAULT_MIN_VIEWS, left_name: str = 'left',
                     right_name: str = 'right') -> StereoCalibration:
    """Calibrate a stereo pair from the chessboard corners seen by both cameras.

    Parameters
    ----------
    left_corners, right_corners : sequence of ndarray, shape (cols * rows, 2)
        Corners of each view pair in raw pixel coordinates, in the order of
        :meth:`Chessboard.object_points`, the i-th left view taken with the i-th right view.
    board : Chessboard
        The target, whose square size sets the unit (metres) of the baseline.
    image_size : tuple of int
        ``(width, height)`` of every image, px.
    fix_k3 : bool
        Hold the third radial coefficient at 0 (ROS camera_calibration's default; k3 overfits
        with few views).
    rational : bool
        Fit the 8-coefficient ``rational_polynomial`` model instead of ``plumb_bob``.
    alpha : float
        Free scaling of ``cv2.stereoRectify``: 0 keeps only valid pixels, 1 keeps every raw
        pixel; -1 lets OpenCV choose.
    min_views : int
        Fewest view pairs accepted.
    left_name, right_name : str
        ``camera_name`` of each model.

    Returns
    -------
    StereoCalibration

    Raises
    ------
    RigCalibrationError
        If the two sides have different numbers of views, there are fewer than ``min_views``,
        a view has the wrong number of corners, ``alpha`` is out of range, or OpenCV's fit
        fails.

    """
    if len(left_corners) != len(right_corners):
        msg = (f'left and right must have as many views: got {len(left_corners)} left and '
               f'{len(right_corners)} right')
        raise RigCalibrationError(msg)
    if len(left_corners) < min_views:
        msg = (f'too few usable views: the board was found in both images of '
               f'{len(left_corners)} pair(s), at least {min_views} are needed (15-30 varied '
               'views calibrate well)')
        raise RigCalibrationError(msg)
    if not (alpha == -1.0 or 0.0 <= alpha <= 1.0):
        msg = f'alpha must be in [0, 1] or -1, got {alpha}'
        raise RigCalibrationError(msg)
    width, height = image_size
    left_views = _as_views(left_corners, board)
    right_views = _as_views(right_corners, board)
    objects = [board.object_points().reshape(-1, 1, 3)] * len(left_views)
    flags = _flags(fix_k3=fix_k3, rational=rational)
    try:
        _, k1, d1, _, _ = cv2.calibrateCamera(objects, left_views, image_size, None, None,
                                              flags=flags, criteria=_CRITERIA)
        _, k2, d2, _, _ = cv2.calibrateCamera(objects, right_views, image_size, None, None,
                                              flags=flags, criteria=_CRITERIA)
        result = cv2.stereoCalibrateExtended(
            objects, left_views, right_views, k1, d1, k2, d2, image_size, np.eye(3),
            np.zeros((3, 1)),
            flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS, criteria=_CRITERIA)
        rms_px, k1, d1, k2, d2, rotation, translation = result[:7]
        view_errors = np.asarray(result[-1], dtype=np.float64).reshape(-1, 2)
        r1, r2, p1, p2, _, _, _ = cv2.stereoRectify(
            k1, d1, k2, d2, image_size, rotation, translation, flags=cv2.CALIB_ZERO_DISPARITY,
            alpha=alpha)
    except cv2.error as error:
        msg = f'OpenCV could not calibrate the views: {str(error).strip().splitlines()[-1]}'
        raise RigCalibrationError(msg) from error
    model_name = 'rational_polynomial' if rational else 'plumb_bob'
    count = 8 if rational else 5
    left = CameraModel(width, height, _f64(k1), model_name, _f64(d1).ravel()[:count], _f64(r1),
                       _f64(p1), left_name)
    right = CameraModel(width, height, _f64(k2), model_name, _f64(d2).ravel()[:count],
                        _f64(r2), _f64(p2), right_name)
    if not (np.all(np.isfinite(right.projection)) and right.baseline_m > 0.0):
        msg = (f'the calibration puts the right camera at T = {np.ravel(translation).tolist()} '
               'm: is the right camera on the right, and are --left and --right swapped?')
        raise RigCalibrationError(msg)
    rows_left = np.concatenate([rectify_points(v.reshape(-1, 2), left)[:, 1] for v in left_views])
    rows_right = np.concatenate([rectify_points(v.reshape(-1, 2), right)[:, 1]
                                 for v in right_views])
    row_error = np.abs(rows_left - rows_right)
    return StereoCalibration(
        left=left, right=right, rotation=np.asarray(rotation, dtype=np.float64),
        translation_m=np.asarray(translation, dtype=np.float64).ravel(), rms_px=float(rms_px),
        view_rms_px=view_errors, rectified_row_error_px=float(row_error.mean()),
        rectified_row_error_max_px=float(row_error.max()), view_count=len(left_views))

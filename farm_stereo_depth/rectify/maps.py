"""Undistort-and-rectify maps of one camera, built from K, D, R and P.

The maps send every pixel of the rectified image to the raw pixel it comes from, as
``cv2.initUndistortRectifyMap`` (or ``cv2.fisheye.initUndistortRectifyMap`` for the
``equidistant`` model) computes them. They are built whenever the camera is calibrated, also when
its distortion is all zero: a rectification R that is not the identity still moves the pixels
(image_proc's shortcut of skipping such cameras leaves the pair unrectified).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from .errors import RectifyError
from .model import DISTORTION_COEFFICIENT_COUNTS, DISTORTION_MODELS, CameraModel

__all__ = ['RectifyMaps', 'build_rectify_maps', 'check_rectifiable', 'rectify_points',
           'undistort_points']


@dataclass(frozen=True, eq=False)
class RectifyMaps:
    """The two maps ``cv2.remap`` takes, for one camera model.

    Attributes
    ----------
    map1 : ndarray, shape (H, W, 2), int16
        Fixed-point source coordinates (``CV_16SC2``).
    map2 : ndarray, shape (H, W), uint16
        Interpolation table indices matching ``map1``.
    size : tuple of int
        ``(width, height)`` of both the raw and the rectified image.
    key : tuple
        :meth:`CameraModel.key` of the model the maps were built from.

    """

    map1: npt.NDArray[np.int16]
    map2: npt.NDArray[np.uint16]
    size: tuple[int, int]
    key: tuple[object, ...]


def check_rectifiable(model: CameraModel) -> None:
    """Raise :class:`RectifyError` unless ``model`` holds what rectification needs.

    Raises
    ------
    RectifyError
        If K is all zero (uncalibrated), P's 3x3 block is singular, or the distortion model is
        unknown or has a number of coefficients it does not take.

    """
    name = f'camera {model.camera_name!r}' if model.camera_name else 'camera'
    if not model.is_calibrated:
        msg = (f'{name} is uncalibrated (K is all zero); give it a calibration '
               '(camera_info YAML from `farm-stereo calibrate`) before rectifying')
        raise RectifyError(msg)
    if model.camera_matrix[0, 0] <= 0.0 or model.camera_matrix[1, 1] <= 0.0:
        msg = (f'{name} K must have positive focal lengths K[0,0] and K[1,1], got '
               f'{model.camera_matrix[0, 0]} and {model.camera_matrix[1, 1]}')
        raise RectifyError(msg)
    if abs(float(np.linalg.det(model.projection[:, :3]))) < 1e-12:
        msg = (f'{name} P has a singular 3x3 block ({model.projection.ravel().tolist()}); '
               'expected the projection of the rectified image')
        raise RectifyError(msg)
    if abs(float(np.linalg.det(model.rectification))) < 1e-12:
        msg = (f'{name} R is singular ({model.rectification.ravel().tolist()}); expected a '
               'rotation (the identity for a camera that is not part of a stereo pair)')
        raise RectifyError(msg)
    model_name = model.distortion_model
    if model_name not in DISTORTION_MODELS:
        if model_name == '' and model.distortion.size == 0:
            return
        msg = (f'{name} distortion model {model_name!r} cannot be rectified; expected one of '
               f'{", ".join(DISTORTION_MODELS)}')
        raise RectifyError(msg)
    counts = DISTORTION_COEFFICIENT_COUNTS[model_name]
    if model.distortion.size not in counts:
        msg = (f'{name} distortion model {model_name!r} takes '
               f'{" or ".join(map(str, counts))} coefficients, got {model.distortion.size}')
        raise RectifyError(msg)


def undistort_points(points: npt.NDArray[np.float64], camera_matrix: npt.NDArray[np.float64],
                     distortion: npt.NDArray[np.float64],
                     rectification: npt.NDArray[np.float64] | None = None,
                     new_matrix: npt.NDArray[np.float64] | None = None,
                     ) -> npt.NDArray[np.float64]:
    """Run ``cv2.undistortPoints`` iterated to convergence, on OpenCV 4 and 5 alike.

    OpenCV's default runs a fixed five iterations, which leaves errors of a tenth of a pixel
    towards the corners under strong distortion; OpenCV 4 takes the criteria only through
    ``undistortPointsIter``, OpenCV 5 through ``undistortPoints`` itself.

    Parameters
    ----------
    points : ndarray, shape (N, 1, 2)
        Raw pixel coordinates.
    camera_matrix, distortion, rectification, new_matrix
        As ``cv2.undistortPoints`` takes them (K, D, R, P); ``None`` for R or P means the
        identity (and normalized output coordinates without P).

    Returns
    -------
    ndarray, shape (N, 1, 2), float64

    """
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    r = np.eye(3) if rectification is None else rectification
    p = np.eye(3) if new_matrix is None else new_matrix
    src = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    iterate = getattr(cv2, 'undistortPointsIter', None)
    if iterate is not None:
        out = iterate(src, camera_matrix, distortion, r, p, criteria)
    else:
        out = cv2.undistortPoints(src, camera_matrix, distortion, R=r, P=p, criteria=criteria)
    return np.asarray(out, dtype=np.float64).reshape(-1, 1, 2)


def _distortion(model: CameraModel) -> npt.NDArray[np.float64]:
    if model.distortion_model == 'equidistant':
        return np.resize(model.distortion, 4) if model.distortion.size else np.zeros(4)
    return model.distortion if model.distortion.size else np.zeros(5)


def build_rectify_maps(model: CameraModel) -> RectifyMaps:
    """Build the maps that undistort and rectify the raw images of ``model``.

    Parameters
    ----------
    model : CameraModel
        A calibrated camera.

    Returns
    -------
    RectifyMaps
        Maps for ``cv2.remap`` from the raw image to the rectified image of the same size.

    Raises
    ------
    RectifyError
        As :func:`check_rectifiable`.

    """
    check_rectifiable(model)
    size = model.size
    new_k = model.projection[:, :3]
    if model.distortion_model == 'equidistant':
        map1, map2 = cv2.fisheye.initUndistortRectifyMap(
            model.camera_matrix, _distortion(model), model.rectification, new_k, size,
            cv2.CV_16SC2)
    else:
        map1, map2 = cv2.initUndistortRectifyMap(
            model.camera_matrix, _distortion(model), model.rectification, new_k, size,
            cv2.CV_16SC2)
    return RectifyMaps(map1=np.asarray(map1, dtype=np.int16),
                       map2=np.asarray(map2, dtype=np.uint16), size=size, key=model.key())


def rectify_points(points_xy: npt.ArrayLike, model: CameraModel) -> npt.NDArray[np.float64]:
    """Map raw pixel coordinates to rectified pixel coordinates.

    Parameters
    ----------
    points_xy : array_like, shape (N, 2)
        Pixel coordinates (x right, y down) in the raw image.
    model : CameraModel
        A calibrated camera.

    Returns
    -------
    ndarray, shape (N, 2), float64
        The same points in the rectified image (``P`` applied to the undistorted, rotated rays).

    Raises
    ------
    RectifyError
        As :func:`check_rectifiable`, or if the points are not an (N, 2) array.

    """
    check_rectifiable(model)
    points = np.asarray(points_xy, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        msg = f'points must be an (N, 2) array of x, y, got shape {points.shape}'
        raise RectifyError(msg)
    if points.shape[0] == 0:
        return np.zeros((0, 2))
    src = points.reshape(-1, 1, 2)
    new_p = model.projection[:, :3]
    if model.distortion_model == 'equidistant':
        out = cv2.fisheye.undistortPoints(src, model.camera_matrix, _distortion(model),
                                          R=model.rectification, P=new_p)
    else:
        out = undistort_points(src, model.camera_matrix, _distortion(model),
                               model.rectification, new_p)
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)

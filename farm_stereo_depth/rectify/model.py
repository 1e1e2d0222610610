"""The calibration of one camera as ROS's CameraInfo holds it, without ROS.

A :class:`CameraModel` carries the same fields as ``sensor_msgs/CameraInfo`` and the camera_info
YAML files (image size, K, distortion model and coefficients, R, P), as numpy arrays. The ROS
layer builds one from a message with :meth:`CameraModel.from_flat`; the calibration layer writes
and reads it as YAML.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import RectifyError

__all__ = ['DISTORTION_COEFFICIENT_COUNTS', 'DISTORTION_MODELS', 'CameraModel']

#: Distortion models that can be rectified, as CameraInfo names them.
DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant')

#: Numbers of coefficients accepted per model (OpenCV's orders: k1 k2 p1 p2 [k3 [k4 k5 k6 ...]]
#: for plumb_bob and rational_polynomial, k1 k2 k3 k4 for equidistant).
DISTORTION_COEFFICIENT_COUNTS: dict[str, tuple[int, ...]] = {
    'plumb_bob': (0, 4, 5),
    'rational_polynomial': (0, 4, 5, 8, 12, 14),
    'equidistant': (0, 4),
}

_IDENTITY_TOLERANCE = 1e-9


def _matrix(name: str, values: Any, shape: tuple[int, ...]) -> npt.NDArray[np.float64]:
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        msg = f'camera {name} must be numbers, got {values!r}'
        raise RectifyError(msg) from error
    size = math.prod(shape)
    if array.size != size:
        msg = f'camera {name} must have {size} values ({"x".join(map(str, shape))}), ' \
              f'got {array.size}'
        raise RectifyError(msg)
    array = array.reshape(shape)
    if not np.all(np.isfinite(array)):
        msg = f'camera {name} must be finite, got {array.ravel().tolist()}'
        raise RectifyError(msg)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Size, intrinsics, distortion, rectification and projection of one camera.

    Attributes
    ----------
    width_px, height_px : int
        Size of the raw image in pixels.
    camera_matrix : ndarray, shape (3, 3), float64
        K of the raw (distorted) image, in pixels. All zero means uncalibrated.
    distortion_model : str
        ``'plumb_bob'``, ``'rational_polynomial'`` or ``'equidistant'`` (any string is held;
        only these can be rectified).
    distortion : ndarray, shape (n,), float64
        Distortion coefficients D in OpenCV's order.
    rectification : ndarray, shape (3, 3), float64
        R, the rotation from the raw camera frame to the rectified frame.
    projection : ndarray, shape (3, 4), float64
        P, the projection of the rectified image; for the right camera of a pair
        ``P[0, 3] = -fx * baseline_m``.
    camera_name : str
        Name written in YAML files (``camera_name``).

    Raises
    ------
    RectifyError
        If the size is not positive or a matrix has the wrong number of values or a value that
        is not finite.

    """

    width_px: int
    height_px: int
    camera_matrix: npt.NDArray[np.float64]
    distortion_model: str
    distortion: npt.NDArray[np.float64]
    rectification: npt.NDArray[np.float64]
    projection: npt.NDArray[np.float64]
    camera_name: str = ''

    def __post_init__(self) -> None:
        for name in ('width_px', 'height_px'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                msg = f'camera {name} must be a positive integer, got {value!r}'
                raise RectifyError(msg)
            object.__setattr__(self, name, int(value))
        distortion = np.array(self.distortion, dtype=np.float64).ravel()
        object.__setattr__(self, 'camera_matrix', _matrix('K', self.camera_matrix, (3, 3)))
        object.__setattr__(self, 'distortion', _matrix('D', distortion, (distortion.size,)))
        object.__setattr__(self, 'rectification', _matrix('R', self.rectification, (3, 3)))
        object.__setattr__(self, 'projection', _matrix('P', self.projection, (3, 4)))
        if not isinstance(self.distortion_model, str):
            msg = f'camera distortion_model must be a string, got {self.distortion_model!r}'
            raise RectifyError(msg)

    @classmethod
    def from_flat(cls, width_px: int, height_px: int, k: Sequence[float], d: Sequence[float],
                  r: Sequence[float], p: Sequence[float], distortion_model: str = 'plumb_bob',
                  camera_name: str = '') -> CameraModel:
        """Build a model from CameraInfo's flat, row-major fields (``k``, ``d``, ``r``, ``p``)."""
        return cls(width_px=width_px, height_px=height_px, camera_matrix=np.asarray(k),
                   distortion_model=distortion_model, distortion=np.asarray(d),
                   rectification=np.asarray(r), projection=np.asarray(p),
                   camera_name=camera_name)

    @classmethod
    def uncalibrated(cls, width_px: int, height_px: int, camera_name: str = '') -> CameraModel:
        """Model of a camera without calibration: K, R and P all zero, no distortion."""
        return cls(width_px=width_px, height_px=height_px, camera_matrix=np.zeros((3, 3)),
                   distortion_model='', distortion=np.zeros(0), rectification=np.zeros((3, 3)),
                   projection=np.zeros((3, 4)), camera_name=camera_name)

    @property
    def size(self) -> tuple[int, int]:
        """Image size as OpenCV takes it: ``(width, height)`` in pixels."""
        return self.width_px, self.height_px

    @property
    def is_calibrated(self) -> bool:
        """Whether K holds a calibration (ROS's convention: K all zero means uncalibrated)."""
        return bool(np.any(self.camera_matrix != 0.0))

    @property
    def is_identity_mapping(self) -> bool:
        """Whether rectification would leave every pixel where it is.

        True only when there is no distortion, R is the identity and the left 3x3 block of P
        equals K. All-zero distortion alone is not enough: R may still rotate the image.
        """
        return (not np.any(self.distortion != 0.0)
                and np.allclose(self.rectification, np.eye(3), rtol=0.0,
                                atol=_IDENTITY_TOLERANCE)
                and np.allclose(self.projection[:, :3], self.camera_matrix, rtol=0.0,
                                atol=_IDENTITY_TOLERANCE))

    @property
    def fx_px(self) -> float:
        """Focal length along x of the rectified image, ``P[0, 0]``."""
        return float(self.projection[0, 0])

    @property
    def fy_px(self) -> float:
        """Focal length along y of the rectified image, ``P[1, 1]``."""
        return float(self.projection[1, 1])

    @property
    def cx_px(self) -> float:
        """Principal point x of the rectified image, ``P[0, 2]``."""
        return float(self.projection[0, 2])

    @property
    def cy_px(self) -> float:
        """Principal point y of the rectified image, ``P[1, 2]``."""
        return float(self.projection[1, 2])

    @property
    def baseline_m(self) -> float:
        """Baseline in metres carried by P of a right camera, ``-P[0, 3] / P[0, 0]``.

        NaN when ``P[0, 0]`` is zero; 0 for a left camera.
        """
        if self.projection[0, 0] == 0.0:
            return math.nan
        return float(-self.projection[0, 3] / self.projection[0, 0]) + 0.0  # no -0.0

    def key(self) -> tuple[object, ...]:
        """Return a hashable value that changes whenever anything the pixel mapping uses does."""
        return (self.width_px, self.height_px, self.distortion_model,
                self.camera_matrix.tobytes(), self.distortion.tobytes(),
                self.rectification.tobytes(), self.projection.tobytes())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented
        return self.key() == other.key() and self.camera_name == other.camera_name

    def __hash__(self) -> int:
        return hash((self.key(), self.camera_name))

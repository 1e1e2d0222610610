"""Undistortion and rectification of raw stereo images from their camera models, without ROS.

Build a :class:`CameraModel` from a CameraInfo (:meth:`CameraModel.from_flat`) or a camera_info
YAML file, then let a :class:`StereoRectifier` rectify each raw pair: its maps are built once
and rebuilt only when a camera model changes. Uncalibrated cameras (K all zero) raise
:class:`RectifyError`.
"""

from .errors import RectifyError
from .maps import RectifyMaps, build_rectify_maps, check_rectifiable, rectify_points
from .mode import RECTIFY_MODES, rectify_enabled
from .model import DISTORTION_MODELS, CameraModel
from .rectifier import (
    INTERPOLATIONS,
    RectifiedGeometry,
    Rectifier,
    StereoRectifier,
    rectified_geometry,
)

__all__ = [
    'DISTORTION_MODELS',
    'INTERPOLATIONS',
    'RECTIFY_MODES',
    'CameraModel',
    'RectifiedGeometry',
    'RectifyError',
    'RectifyMaps',
    'Rectifier',
    'StereoRectifier',
    'build_rectify_maps',
    'check_rectifiable',
    'rectified_geometry',
    'rectify_enabled',
    'rectify_points',
]

"""Calibration of the stereo rig from chessboard views, without ROS.

Load view pairs (:func:`load_view_pairs`), calibrate (:func:`calibrate_rig`: sub-pixel corners,
OpenCV's stereo calibration and rectification), check the pictures (:func:`corner_mosaic`,
:func:`rectified_pair_picture`) and write ``left.yaml`` and ``right.yaml``
(:func:`write_camera_info_yaml`) in ROS's camera_info format. :mod:`.render` draws chessboard
views from a known pair, the ground truth of the tests.
"""

from .board import Chessboard, parse_board
from .camera_info_yaml import (
    camera_model_from_yaml_dict,
    camera_model_to_yaml_dict,
    camera_model_to_yaml_text,
    read_camera_info_yaml,
    resolve_camera_info_url,
    write_camera_info_yaml,
)
from .detect import detect_chessboard
from .errors import RigCalibrationError
from .pictures import corner_mosaic, rectified_pair_picture
from .rig import DetectedPair, RigCalibration, calibrate_rig, detect_pairs
from .stereo import DEFAULT_MIN_VIEWS, StereoCalibration, calibrate_stereo
from .views import ViewPair, load_view_pairs

__all__ = [
    'DEFAULT_MIN_VIEWS',
    'Chessboard',
    'DetectedPair',
    'RigCalibration',
    'RigCalibrationError',
    'StereoCalibration',
    'ViewPair',
    'calibrate_rig',
    'calibrate_stereo',
    'camera_model_from_yaml_dict',
    'camera_model_to_yaml_dict',
    'camera_model_to_yaml_text',
    'corner_mosaic',
    'detect_chessboard',
    'detect_pairs',
    'load_view_pairs',
    'parse_board',
    'read_camera_info_yaml',
    'rectified_pair_picture',
    'resolve_camera_info_url',
    'write_camera_info_yaml',
]

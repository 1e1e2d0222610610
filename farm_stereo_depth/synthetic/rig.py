"""The stereo rig of the synthetic scenes: a parallel, rectified pair on the tractor's front.

World frame: x right (east), y forward along the start of the track, z up, in metres. The rig
stands on the track, at ``height_m`` above the ground, heading along the track and pitched down
by ``pitch_deg``. Both cameras share one orientation; the right camera is offset by
``baseline_m`` along the camera x axis, so the pair is rectified by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..pipeline.calibration import Calibration
from .errors import SyntheticError

__all__ = ['CameraPose', 'RigSpec', 'camera_info_dict', 'default_rig']


@dataclass(frozen=True)
class RigSpec:
    """Intrinsics and mounting of the simulated stereo rig.

    Attributes
    ----------
    width_px, height_px : int
        Image size.
    fx_px, fy_px, cx_px, cy_px : float
        Pinhole intrinsics of both rectified cameras (pixel centres at integers).
    baseline_m : float
        Distance between the optical centres, along the camera x axis.
    height_m : float
        Height of the optical centres above the ground under the rig.
    pitch_deg : float
        Downward pitch of the optical axes, relative to the ground under the rig.
    max_range_m : float
        Ground truth beyond this depth is NaN (the surface is still rendered).

    Raises
    ------
    SyntheticError
        If a value is out of its range.

    """

    width_px: int = 640
    height_px: int = 480
    fx_px: float = 700.0
    fy_px: float = 700.0
    cx_px: float = 319.5
    cy_px: float = 239.5
    baseline_m: float = 0.12
    height_m: float = 1.3
    pitch_deg: float = 12.0
    max_range_m: float = 60.0

    def __post_init__(self) -> None:
        for name, size_low, size_high in (('width_px', 64, 4096), ('height_px', 48, 4096)):
            size = getattr(self, name)
            if (isinstance(size, bool) or not isinstance(size, int)
                    or not size_low <= size <= size_high):
                msg = f'rig {name} must be an integer in [{size_low}, {size_high}], got {size!r}'
                raise SyntheticError(msg)
        limits: dict[str, tuple[float, float]] = {
            'fx_px': (50.0, 10000.0), 'fy_px': (50.0, 10000.0),
            'cx_px': (0.0, float(self.width_px)), 'cy_px': (0.0, float(self.height_px)),
            'baseline_m': (0.01, 2.0), 'height_m': (0.3, 5.0), 'pitch_deg': (0.0, 45.0),
            'max_range_m': (2.0, 1000.0)}
        for name, (low, high) in limits.items():
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or not low <= value <= high):
                msg = f'rig {name} must be a number in [{low}, {high}], got {value!r}'
                raise SyntheticError(msg)

    def calibration(self) -> Calibration:
        """Return the pipeline's calibration of this rig."""
        return Calibration(fx_px=float(self.fx_px), fy_px=float(self.fy_px),
                           cx_px=float(self.cx_px), cy_px=float(self.cy_px),
                           baseline_m=float(self.baseline_m))

    def camera_matrix(self) -> NDArray[np.float64]:
        """Return the 3x3 intrinsic matrix K."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px],
                         [0.0, 0.0, 1.0]])


def default_rig() -> RigSpec:
    """Return the rig of the paper's class: 640x480, f 700 px, B 0.12 m, 1.3 m up, 12 deg down."""
    return RigSpec()


@dataclass(frozen=True)
class CameraPose:
    """Where the left camera is and how it is turned.

    Attributes
    ----------
    centre_m : ndarray, shape (3,)
        Optical centre of the left camera in the world frame.
    rotation : ndarray, shape (3, 3)
        Camera-to-world rotation; its columns are the camera x (right), y (down) and z
        (optical axis) axes in the world frame.

    """

    centre_m: NDArray[np.float64]
    rotation: NDArray[np.float64]

    @staticmethod
    def looking(centre_m: NDArray[np.float64], heading_rad: float,
                pitch_down_rad: float) -> CameraPose:
        """Make a pose heading ``heading_rad`` from +y towards +x, pitched down, without roll."""
        forward = np.array([math.sin(heading_rad), math.cos(heading_rad), 0.0])
        right = np.array([math.cos(heading_rad), -math.sin(heading_rad), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        axis = math.cos(pitch_down_rad) * forward - math.sin(pitch_down_rad) * up
        down = -(math.cos(pitch_down_rad) * up + math.sin(pitch_down_rad) * forward)
        return CameraPose(np.asarray(centre_m, np.float64), np.stack([right, down, axis], 1))

    def right_camera(self, baseline_m: float) -> CameraPose:
        """Return the pose of the right camera of a parallel rig."""
        return CameraPose(self.centre_m + baseline_m * self.rotation[:, 0], self.rotation)

    def ray_directions(self, rig: RigSpec) -> NDArray[np.float32]:
        """World directions of the pixel rays, shape (H, W, 3), scaled to unit optical depth.

        A point at depth ``Z`` (along the optical axis) on the ray of pixel (x, y) is
        ``centre_m + Z * d[y, x]``.
        """
        xs = (np.arange(rig.width_px, dtype=np.float64) - rig.cx_px) / rig.fx_px
        ys = (np.arange(rig.height_px, dtype=np.float64) - rig.cy_px) / rig.fy_px
        cam = np.empty((rig.height_px, rig.width_px, 3))
        cam[..., 0] = xs[None, :]
        cam[..., 1] = ys[:, None]
        cam[..., 2] = 1.0
        return (cam @ self.rotation.T).astype(np.float32)


def camera_info_dict(rig: RigSpec, *, right: bool, camera_name: str) -> dict[str, Any]:
    """Make the ROS camera_info YAML dictionary (camera_calibration_parsers layout) of a camera.

    The pair is rectified: no distortion, identity rectification, and for the right camera
    ``P[3] = -fx * B``.
    """
    k = rig.camera_matrix()
    p = np.zeros((3, 4))
    p[:, :3] = k
    if right:
        p[0, 3] = -rig.fx_px * rig.baseline_m
    return {
        'image_width': int(rig.width_px),
        'image_height': int(rig.height_px),
        'camera_name': camera_name,
        'camera_matrix': {'rows': 3, 'cols': 3, 'data': [float(v) for v in k.ravel()]},
        'distortion_model': 'plumb_bob',
        'distortion_coefficients': {'rows': 1, 'cols': 5, 'data': [0.0] * 5},
        'rectification_matrix': {'rows': 3, 'cols': 3,
                                 'data': [float(v) for v in np.eye(3).ravel()]},
        'projection_matrix': {'rows': 3, 'cols': 4, 'data': [float(v) for v in p.ravel()]},
    }

"""The capture bridge's settings, read from its ROS parameters and checked in one place."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, NamedTuple

from .errors import CaptureError
from .sources import parse_device

__all__ = ['ENCODINGS', 'BridgeConfig', 'ParamDecl', 'param_decls']

#: Encodings the bridge publishes.
ENCODINGS = ('rgb8', 'bgr8', 'mono8')


class ParamDecl(NamedTuple):
    """A ROS parameter of the bridge: name, default, description, numeric range."""

    name: str
    default: Any
    doc: str
    low: float | None = None
    high: float | None = None


def param_decls() -> tuple[ParamDecl, ...]:
    """Return the parameters of the bridge, in declaration order."""
    return (
        ParamDecl('devices', ['/dev/video0', '/dev/video1'],
                  'video sources: left and right (two entries), or one side-by-side source; '
                  'each a V4L2 index (0), a device path (/dev/video0) or a video file'),
        ParamDecl('side_by_side', False,
                  'the one source in devices holds left and right side by side: split it'),
        ParamDecl('width', 640, "frame width requested of each camera, px (0: the driver's; "
                  'a side-by-side source is asked for twice this)', 0, 8192),
        ParamDecl('height', 480, 'frame height requested of each camera, px (0: the '
                  "driver's)", 0, 8192),
        ParamDecl('fps', 25.0, 'frame rate requested of the cameras, Hz; video files are '
                  'played at this rate', 0.1, 240.0),
        ParamDecl('fourcc', '', 'pixel format requested of the cameras, such as MJPG or YUYV '
                  "(empty: the driver's)"),
        ParamDecl('encoding', 'rgb8', f'encoding of the published images: '
                  f'{", ".join(ENCODINGS)}'),
        ParamDecl('left_frame_id', 'left_camera_optical_frame', 'frame_id of the left images'),
        ParamDecl('right_frame_id', 'right_camera_optical_frame',
                  'frame_id of the right images'),
        ParamDecl('left_camera_info_url', '', 'calibration of the left camera: camera_info '
                  'YAML as a path, file:// or package:// URL (empty: uncalibrated, K all zero)'),
        ParamDecl('right_camera_info_url', '', 'calibration of the right camera, as '
                  'left_camera_info_url'),
        ParamDecl('loop_files', True, 'play video files again from the start at their end'),
        ParamDecl('max_grab_skew_s', 0.05, 'drop a pair whose two grabs are further apart, s '
                  '(0: keep every pair)', 0.0, 10.0),
        ParamDecl('reopen_initial_delay_s', 0.5, 'first wait before reopening a lost source, '
                  's; doubled after each failure', 0.01, 60.0),
        ParamDecl('reopen_max_delay_s', 5.0, 'longest wait between reopen attempts, s',
                  0.01, 600.0),
        ParamDecl('qos_depth', 5, 'history depth of the publishers (reliable)', 1, 100),
        ParamDecl('diagnostics_period_s', 1.0, 'period of /diagnostics, s', 0.05, 60.0),
        ParamDecl('hardware_id', 'DH-CG300', 'hardware_id of the diagnostics'),
    )


@dataclass(frozen=True)
class BridgeConfig:
    """Checked settings of the bridge (the parameters of :func:`param_decls`)."""

    devices: tuple[int | str, ...]
    side_by_side: bool
    width: int
    height: int
    fps: float
    fourcc: str
    encoding: str
    left_frame_id: str
    right_frame_id: str
    left_camera_info_url: str
    right_camera_info_url: str
    loop_files: bool
    max_grab_skew_s: float
    reopen_initial_delay_s: float
    reopen_max_delay_s: float
    qos_depth: int
    diagnostics_period_s: float
    hardware_id: str

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> BridgeConfig:
        """Check parameter values and build the settings.

        Raises
        ------
        CaptureError
            If the device list does not fit the mode, a number is out of range, or the
            encoding or fourcc is not allowed.

        """
        raw_devices = values['devices']
        if isinstance(raw_devices, str) or not all(isinstance(d, str) for d in raw_devices):
            msg = f'devices must be a list of strings, got {raw_devices!r}'
            raise CaptureError(msg)
        devices = tuple(parse_device(d) for d in raw_devices)
        wanted = 1 if values['side_by_side'] else 2
        if len(devices) != wanted:
            mode = 'side_by_side: true takes one device' if wanted == 1 else \
                'two devices are needed, left and right (or side_by_side: true with one)'
            msg = f'devices has {len(devices)} entries; {mode}'
            raise CaptureError(msg)
        for decl in param_decls():
            value = values[decl.name]
            if decl.low is not None and decl.high is not None and not (
                    isinstance(value, (int, float)) and math.isfinite(value)
                    and decl.low <= value <= decl.high):
                msg = f'{decl.name} must be in [{decl.low:g}, {decl.high:g}], got {value!r}'
                raise CaptureError(msg)
        if values['encoding'] not in ENCODINGS:
            msg = f'encoding must be one of {", ".join(ENCODINGS)}, got {values["encoding"]!r}'
            raise CaptureError(msg)
        fourcc = str(values['fourcc'])
        if fourcc and len(fourcc) != 4:
            msg = f'fourcc must be 4 characters (such as MJPG) or empty, got {fourcc!r}'
            raise CaptureError(msg)
        if values['reopen_max_delay_s'] < values['reopen_initial_delay_s']:
            msg = (f'reopen_max_delay_s ({values["reopen_max_delay_s"]}) must not be below '
                   f'reopen_initial_delay_s ({values["reopen_initial_delay_s"]})')
            raise CaptureError(msg)
        fields = {decl.name: values[decl.name] for decl in param_decls()}
        fields['devices'] = devices
        fields['fourcc'] = fourcc
        return cls(**fields)

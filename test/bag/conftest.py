"""Fixtures of the bag tests: small stereo bags with exact ground truth, written into tmp_path.

Every pair shows a fronto-parallel textured plane: the right image is the left one shifted by a
known disparity, so the depth of every pixel is ``fx * B / d`` exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

FX_PX = 200.0
BASELINE_M = 0.12
WIDTH_PX = 192
HEIGHT_PX = 144
START_NS = 1_700_000_000_000_000_000


def textured_pair(disparity_px: int, *, seed: int, width: int = WIDTH_PX,
                  height: int = HEIGHT_PX) -> tuple[np.ndarray, np.ndarray]:
    """Left and right RGB images of a plane at disparity ``disparity_px``."""
    import cv2

    rng = np.random.default_rng(seed)
    texture = rng.integers(0, 256, (height, width + 2 * disparity_px + 8, 3), dtype=np.uint8)
    texture = cv2.GaussianBlur(texture, (0, 0), 1.2)
    left = np.ascontiguousarray(texture[:, disparity_px + 4:disparity_px + 4 + width])
    right = np.ascontiguousarray(texture[:, 2 * disparity_px + 4:2 * disparity_px + 4 + width])
    return left, right


def camera_info(side: str, stamp_ns: int, *, width: int = WIDTH_PX,
                height: int = HEIGHT_PX) -> Any:
    """Return a rectified CameraInfo of the test rig."""
    from sensor_msgs.msg import CameraInfo

    info = CameraInfo()
    info.header.stamp.sec, info.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    info.header.frame_id = f'{side}_camera_optical_frame'
    info.width, info.height = width, height
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    info.k = [FX_PX, 0.0, cx, 0.0, FX_PX, cy, 0.0, 0.0, 1.0]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    tx = -FX_PX * BASELINE_M if side == 'right' else 0.0
    info.p = [FX_PX, 0.0, cx, tx, 0.0, FX_PX, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    info.distortion_model = 'plumb_bob'
    info.d = [0.0] * 5
    return info


def write_stereo_bag(path: Path, *, storage: str = 'mcap', transport: str = 'compressed',
                     frames: int = 4, disparities_px: tuple[int, ...] = (8, 12),
                     rate_hz: float = 10.0, with_gt: bool = True, gt_as: str = 'png_mm',
                     namespace: str = '', drop_right: tuple[int, ...] = (),
                     skip_topics: tuple[str, ...] = ()) -> list[int]:
    """Write a stereo bag with rosbags' Writer; return the stamps of the pairs.

    Pair ``i`` shows the plane at ``disparities_px[i % len(disparities_px)]``.
    """
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from farm_stereo_depth.ros.image_codec import array_to_compressed_msg, array_to_image_msg

    typestore = get_typestore(Stores.ROS2_JAZZY)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    suffix = '/compressed' if transport == 'compressed' else ''
    image_type = ('sensor_msgs/msg/CompressedImage' if transport == 'compressed'
                  else 'sensor_msgs/msg/Image')
    gt_type = 'sensor_msgs/msg/CompressedImage' if gt_as == 'png_mm' else 'sensor_msgs/msg/Image'
    gt_topic = f'{namespace}/left/depth_gt' + ('/compressed' if gt_as == 'png_mm' else '')
    # Camera infos first in each frame, as a driver publishes them with (or before) the image.
    topics = {
        'left_info': (f'{namespace}/left/camera_info', 'sensor_msgs/msg/CameraInfo'),
        'right_info': (f'{namespace}/right/camera_info', 'sensor_msgs/msg/CameraInfo'),
        'left': (f'{namespace}/left/image_rect{suffix}', image_type),
        'right': (f'{namespace}/right/image_rect{suffix}', image_type),
    }
    if with_gt:
        topics['gt'] = (gt_topic, gt_type)
    stamps = []
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {key: writer.add_connection(topic, msgtype, typestore=typestore)
                       for key, (topic, msgtype) in topics.items() if key not in skip_topics}
        for index in range(frames):
            stamp_ns = START_NS + round(index * 1e9 / rate_hz)
            stamps.append(stamp_ns)
            disparity = disparities_px[index % len(disparities_px)]
            left, right = textured_pair(disparity, seed=index)
            infos = {side: camera_info(side, stamp_ns) for side in ('left', 'right')}
            messages: dict[str, Any] = {'left_info': infos['left'], 'right_info': infos['right']}
            for side, image in (('left', left), ('right', right)):
                header = infos[side].header
                if transport == 'compressed':
                    messages[side] = array_to_compressed_msg(image, 'rgb8', header, codec='png')
                else:
                    messages[side] = array_to_image_msg(image, 'rgb8', header)
            depth_m = np.full(left.shape[:2], FX_PX * BASELINE_M / disparity, np.float32)
            if gt_as == 'png_mm':
                msg = array_to_compressed_msg(np.rint(depth_m * 1000).astype(np.uint16),
                                              'mono16', infos['left'].header, codec='png')
                msg.format = '16UC1; png compressed mono16'
            else:
                msg = array_to_image_msg(depth_m, '32FC1', infos['left'].header)
            messages['gt'] = msg
            for key, connection in connections.items():
                if key == 'right' and index in drop_right:
                    continue
                writer.write(connection, stamp_ns, serialize_message(messages[key]))
    return stamps


@pytest.fixture
def stereo_bag(tmp_path: Path) -> Callable[..., Path]:
    """Make a stereo bag in tmp_path: ``stereo_bag(name, **write_stereo_bag options)``."""

    def make(name: str = 'input', **options: Any) -> Path:
        path = tmp_path / name
        write_stereo_bag(path, **options)
        return path

    return make


@pytest.fixture
def small_params() -> Any:
    """Pipeline parameters for the small test images (fewer feature points)."""
    from farm_stereo_depth.pipeline import PipelineParams

    return PipelineParams(target_feature_count=1500, max_disparity_px=32.0)


@pytest.fixture
def rig() -> Any:
    """Constants and helpers of the test rig, for tests that build their own data."""
    from types import SimpleNamespace

    return SimpleNamespace(fx_px=FX_PX, baseline_m=BASELINE_M, width_px=WIDTH_PX,
                           height_px=HEIGHT_PX, start_ns=START_NS, textured_pair=textured_pair,
                           camera_info=camera_info, write_stereo_bag=write_stereo_bag)


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Return the environment of ROS subprocesses: this session's domain, loopback only."""
    import os

    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    return env

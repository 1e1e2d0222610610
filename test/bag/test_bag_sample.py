"""The sample bag in bags/ and the script that makes it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from farm_stereo_depth.bag.accuracy import gt_depth_from_message
from farm_stereo_depth.bag.make_sample import (
    MAX_SAMPLE_BYTES,
    SampleSpec,
    bag_digest,
    depth_to_mm,
    make_sample,
)
from farm_stereo_depth.bag.reader import BagReader

SAMPLE = Path(__file__).resolve().parents[2] / 'bags' / 'farm_drive'
TYPES = {'/left/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
         '/right/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
         '/left/camera_info': 'sensor_msgs/msg/CameraInfo',
         '/right/camera_info': 'sensor_msgs/msg/CameraInfo',
         '/left/depth_gt/compressed': 'sensor_msgs/msg/CompressedImage'}


def test_sample_bag_is_what_the_issue_asks_for():
    assert SAMPLE.is_dir(), 'make it with: python -m farm_stereo_depth.bag.make_sample'
    size = sum(f.stat().st_size for f in SAMPLE.iterdir())
    assert size <= MAX_SAMPLE_BYTES
    metadata = yaml.safe_load((SAMPLE / 'metadata.yaml').read_text())
    metadata = metadata['rosbag2_bagfile_information']
    assert metadata['storage_identifier'] == 'mcap' and metadata['version'] == 9
    settings = dict(item.split('=') for item in
                    metadata['custom_data']['farm_stereo_depth.sample'].split())
    assert len(set(settings['roads'].split(','))) >= 2
    assert len(set(settings['weathers'].split(','))) >= 2
    drive_m = (int(settings['frames']) - 1) * float(settings['speed_mps']) / float(
        settings['rate_hz'])
    segments = len(settings['roads'].split(','))
    assert drive_m > (segments - 1) * float(settings['segment_length_m'])  # reaches the last
    with BagReader(SAMPLE) as bag:
        assert {name: topic.msgtype for name, topic in bag.topics.items()} == TYPES
        counts = {topic.message_count for topic in bag.topics.values()}
        assert len(counts) == 1
        frames = counts.pop()
        assert bag.duration_ns >= 10_000_000_000
        assert (frames - 1) / (bag.duration_ns / 1e9) >= 10.0 - 1e-9


def test_sample_ground_truth_is_metric_depth():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CompressedImage

    with BagReader(SAMPLE) as bag:
        message = next(bag.messages(['/left/depth_gt/compressed']))
    msg = deserialize_message(message.data, CompressedImage)
    assert msg.format == '16UC1; png compressed mono16'
    depth = gt_depth_from_message(msg, 'sensor_msgs/msg/CompressedImage')
    assert depth.shape == (480, 640)
    bottom = depth[-1]
    assert np.isfinite(bottom).all() and 1.0 < float(np.median(bottom)) < 5.0
    assert np.isnan(depth[0]).mean() > 0.5 or float(np.nanmedian(depth[0])) > 20.0


def test_depth_to_mm_rounds_and_marks_unknown():
    mm = depth_to_mm(np.array([[2.2149, np.nan, -1.0, 100.0]], np.float32))
    assert mm.dtype == np.uint16
    assert mm.tolist() == [[2210, 0, 0, 65530]]


@pytest.mark.parametrize('frames', [1])
def test_make_sample_is_deterministic(tmp_path, frames):
    spec = SampleSpec(frames=frames)
    first = make_sample(tmp_path / 'a' / 'farm_drive', spec)
    second = make_sample(tmp_path / 'b' / 'farm_drive', spec)
    assert bag_digest(first) == bag_digest(second)
    assert sorted(p.name for p in (tmp_path / 'a').iterdir()) == ['farm_drive']
    with BagReader(first) as bag:
        assert {topic.message_count for topic in bag.topics.values()} == {frames}

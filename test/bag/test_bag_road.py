"""``bag process`` runs the road stage: road topics, road columns, the same with workers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from farm_stereo_depth.bag.frames import read_frames_csv
from farm_stereo_depth.bag.make_sample import SampleSpec, make_sample
from farm_stereo_depth.bag.msgtypes import header_stamp_ns
from farm_stereo_depth.bag.process import ProcessOptions, process_bag
from farm_stereo_depth.bag.reader import BagReader


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    """Five frames of the sample drive (straight, sunny), rendered into a bag."""
    path = tmp_path_factory.mktemp('drive') / 'drive'
    make_sample(path, SampleSpec(frames=5, roads=('straight',), weathers=('sunny',),
                                 segment_length_m=20.0))
    return path


def test_process_records_the_road_topics(drive, tmp_path):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from rclpy.serialization import deserialize_message

    summary = process_bag(drive, tmp_path / 'out', ProcessOptions(progress=False))
    assert summary.processed == 5
    for topic in ('/road/pose', '/road/grid', '/road/obstacles', '/road/markers'):
        assert summary.written[topic] == 5, topic
    assert summary.written['/diagnostics'] == 10
    stamps = {}
    with BagReader(summary.bag) as reader:
        for message in reader.messages(['/depth', '/road/pose', '/road/grid']):
            stamps.setdefault(message.topic, []).append(header_stamp_ns(message.data))
            if message.topic == '/road/pose':
                pose = deserialize_message(message.data, PoseStamped)
                assert pose.header.frame_id == 'left_camera_optical_frame'
                p = pose.pose.position
                assert math.sqrt(p.x ** 2 + p.y ** 2 + p.z ** 2) == pytest.approx(1.3, abs=0.1)
            if message.topic == '/road/grid':
                grid = deserialize_message(message.data, OccupancyGrid)
                assert grid.header.frame_id == 'road'
                assert (np.asarray(grid.data, np.int8) == 0).sum() > 1000
    assert stamps['/road/pose'] == stamps['/depth'] == stamps['/road/grid']
    rows = read_frames_csv(summary.frames_csv)
    for row in rows:
        assert row['road_fit'] == '1'
        assert float(row['pitch_deg']) == pytest.approx(12.0, abs=1.0)
        assert float(row['camera_height_m']) == pytest.approx(1.3, abs=0.1)
        assert float(row['time_road_ms']) > 0


def test_road_runs_in_order_on_the_written_depth_with_workers(drive, tmp_path):
    # With two pipeline workers the road stage still sees the pairs in order, with their
    # stamps (its smoothing needs them), their images and their matches (it checks its
    # obstacles against both): running it again on the written depth and matches and the
    # input images, in order, gives the same figures.
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CompressedImage, Image, PointCloud2

    from farm_stereo_depth.bag.make_sample import TOPIC_LEFT, TOPIC_RIGHT
    from farm_stereo_depth.bag.road import road_record
    from farm_stereo_depth.pipeline import Calibration
    from farm_stereo_depth.road import RoadEstimator
    from farm_stereo_depth.ros.image_codec import compressed_msg_to_rgb8, image_msg_to_array
    from farm_stereo_depth.ros.point_cloud import read_cloud

    images: dict[tuple[str, int], np.ndarray] = {}
    with BagReader(drive) as reader:
        for message in reader.messages([TOPIC_LEFT, TOPIC_RIGHT]):
            images[message.topic, header_stamp_ns(message.data)] = compressed_msg_to_rgb8(
                deserialize_message(message.data, CompressedImage))

    summary = process_bag(drive, tmp_path / 'two', ProcessOptions(progress=False, report=False,
                                                                  workers=2))
    calibration = Calibration(fx_px=700.0, fy_px=700.0, cx_px=319.5, cy_px=239.5,
                              baseline_m=0.12)
    estimator = RoadEstimator()
    again = []
    dismissed = found_blind = 0
    with BagReader(summary.bag) as reader:
        clouds = {header_stamp_ns(m.data): read_cloud(deserialize_message(m.data, PointCloud2))
                  for m in reader.messages(['/points2'])}
        for message in reader.messages(['/depth']):
            depth = image_msg_to_array(deserialize_message(message.data, Image))
            stamp = header_stamp_ns(message.data)
            cloud = clouds[stamp]
            z = np.asarray(cloud['z'], np.float64)
            left_xy = np.stack([700.0 * cloud['x'] / z + 319.5, 700.0 * cloud['y'] / z + 239.5],
                               axis=1)
            result = estimator.update(depth, calibration, stamp_ns=stamp, images=(
                images[TOPIC_LEFT, stamp], images[TOPIC_RIGHT, stamp]), matches=(left_xy, z))
            again.append(road_record(result))
            blind = RoadEstimator().update(depth, calibration)
            dismissed += result.dismissed
            found_blind += len(blind.obstacles)
    rows = read_frames_csv(summary.frames_csv)
    assert len(rows) == len(again) == 5
    for row, record in zip(rows, again, strict=True):
        assert float(row['pitch_deg']) == pytest.approx(record.pitch_deg, abs=1e-4)
        assert float(row['camera_height_m']) == pytest.approx(record.camera_height_m, abs=1e-5)
        assert int(row['obstacles']) == record.obstacles
    # The sample drive has no obstacle: the images dismiss what the depth alone stands up.
    found = sum(int(row['obstacles']) for row in rows)
    print(f'obstacles: {found_blind} on the depth alone, {found} checked, {dismissed} dismissed')
    assert found < found_blind and dismissed > 0


def test_road_off_writes_no_road_topic(drive, tmp_path):
    from farm_stereo_depth.road import RoadParams

    summary = process_bag(drive, tmp_path / 'out', ProcessOptions(
        progress=False, report=False, road_params=RoadParams(road=False)))
    assert not any('road' in topic for topic in summary.written)
    assert 'pitch_deg' not in read_frames_csv(summary.frames_csv)[0]

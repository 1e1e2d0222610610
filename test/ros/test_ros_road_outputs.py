"""The road stage's messages and diagnostic task, as real message objects."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from farm_stereo_depth.pipeline import Calibration
from farm_stereo_depth.road import RoadEstimator
from farm_stereo_depth.ros.diagnostics import OK, WARN, to_diagnostic_array
from farm_stereo_depth.ros.point_cloud import read_cloud
from farm_stereo_depth.ros.road_outputs import (
    build_road_outputs,
    quaternion_xyzw,
    road_report,
    road_summary_of,
)

HEADER = SimpleNamespace(stamp=SimpleNamespace(sec=1700000000, nanosec=123456789),
                         frame_id='stereo_left_optical_frame')
CALIBRATION = Calibration(fx_px=700.0, fy_px=700.0, cx_px=319.5, cy_px=239.5, baseline_m=0.12)
PITCH = math.radians(12.0)


def _road_depth() -> np.ndarray:
    """Depth of a flat road 1.3 m below the camera pitched 12 degrees down, a wall 6 m away."""
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    y = (v - CALIBRATION.cy_px) / CALIBRATION.fy_px
    # Height below the camera of a ray of unit optical depth: y cos(p) + sin(p).
    down = y * math.cos(PITCH) + math.sin(PITCH)
    depth = np.where(down > 0, 1.3 / np.where(down > 0, down, 1.0), np.nan)
    depth[depth > 40] = np.nan
    patch = np.zeros_like(depth, bool)
    patch[150:300, 300:340] = True
    depth[patch & (depth > 6.0)] = 6.0
    return depth.astype(np.float32)


@pytest.fixture(scope='module')
def result():
    return RoadEstimator().update(_road_depth(), CALIBRATION)


def _stamp(msg):
    return (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1700000000, 123456789)


def test_the_scene_gives_a_road_and_one_obstacle(result):
    assert result.fit_ok
    assert result.pose.pitch_deg == pytest.approx(12.0, abs=0.05)
    assert len(result.obstacles) == 1


def test_pose_is_the_road_frame_in_the_optical_frame(result):
    from geometry_msgs.msg import PoseStamped

    pose = build_road_outputs(result, HEADER, road_frame='road').pose
    assert isinstance(pose, PoseStamped) and _stamp(pose)
    assert pose.header.frame_id == 'stereo_left_optical_frame'
    p = pose.pose.position
    # The road is 1.3 m below the camera along the road's normal (up = -y, tilted by pitch).
    assert (p.x, p.y, p.z) == pytest.approx((0.0, 1.3 * math.cos(PITCH),
                                             1.3 * math.sin(PITCH)), abs=0.005)
    q = pose.pose.orientation
    x, y, z, w = q.x, q.y, q.z, q.w
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    _, expected = result.pose.frame()
    assert np.allclose(rotation, expected, atol=1e-9)
    # The road frame's x is the optical axis on the road, its z points up (camera -y).
    assert rotation[:, 0] == pytest.approx([0.0, -math.sin(PITCH), math.cos(PITCH)], abs=1e-3)
    assert rotation[:, 2] == pytest.approx([0.0, -math.cos(PITCH), -math.sin(PITCH)],
                                           abs=1e-3)


def test_quaternion_round_trips_every_kind_of_rotation():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x, y, z, w = q
        m = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        back = np.array(quaternion_xyzw(m))
        assert np.allclose(back, q if q[3] >= 0 else -q, atol=1e-9)


def test_grid_is_an_occupancy_grid_in_the_road_frame(result):
    from nav_msgs.msg import OccupancyGrid

    grid = build_road_outputs(result, HEADER, road_frame='stereo_road').grid
    assert isinstance(grid, OccupancyGrid) and _stamp(grid)
    assert grid.header.frame_id == 'stereo_road'
    info = grid.info
    assert info.resolution == pytest.approx(0.1)
    assert (info.width, info.height) == (200, 200)
    assert (info.origin.position.x, info.origin.position.y) == pytest.approx((0.0, -10.0))
    assert info.origin.orientation.w == 1.0
    data = np.asarray(grid.data, np.int8).reshape(info.height, info.width)
    assert set(np.unique(data)) == {-1, 0, 100}
    np.testing.assert_array_equal(data, result.grid.cells)
    # Row i, column j covers left -10 + 0.1 i, forward 0.1 j: the road at 4 m ahead is free,
    # the wall at 6 m is an obstacle.
    assert data[100, 40] == 0
    assert (data[95:105, 58:62] == 100).any()


def test_obstacle_cloud_fields_and_points(result):
    cloud = build_road_outputs(result, HEADER, road_frame='road').obstacles
    assert _stamp(cloud) and cloud.header.frame_id == 'stereo_left_optical_frame'
    assert [f.name for f in cloud.fields] == ['x', 'y', 'z', 'height', 'id']
    assert cloud.point_step == 20 and cloud.height == 1 and not cloud.is_bigendian
    points = read_cloud(cloud)
    assert points.size == result.obstacle_points.points_m.shape[0] > 50
    assert (points['id'] == 1).all()
    assert np.median(points['z']) == pytest.approx(6.0, abs=0.05)
    assert points['height'].max() == pytest.approx(result.obstacles[0].height_m, abs=1e-5)
    assert (points['height'] > 0.1).all()


def test_markers_clear_then_draw(result):
    from visualization_msgs.msg import Marker

    markers = build_road_outputs(result, HEADER, road_frame='road').markers
    kinds = [m.type for m in markers.markers]
    assert markers.markers[0].action == Marker.DELETEALL
    assert kinds.count(Marker.CUBE) == 1 and kinds.count(Marker.TEXT_VIEW_FACING) == 1
    assert Marker.LINE_STRIP in kinds
    for m in markers.markers:
        assert _stamp(m) and m.header.frame_id == 'stereo_left_optical_frame'
    box = next(m for m in markers.markers if m.type == Marker.CUBE)
    assert box.scale.z == pytest.approx(result.obstacles[0].height_m)
    assert box.pose.position.z == pytest.approx(6.1, abs=0.3)


def test_lost_fit_publishes_no_pose_and_an_unknown_grid():
    lost = RoadEstimator().update(np.full((480, 640), np.nan, np.float32), CALIBRATION)
    outputs = build_road_outputs(lost, HEADER, road_frame='road')
    assert outputs.pose is None
    assert set(np.asarray(outputs.grid.data, np.int8)) == {-1}
    assert outputs.obstacles.width == 0
    assert len(outputs.markers.markers) == 1


def test_diagnostic_task(result):
    report = road_report(road_summary_of(result))
    assert report.level == OK and 'pitch 12.0 deg' in report.message
    assert report.value('Obstacles') == '1'
    assert report.value('Obstacles dismissed as ground by the images') == '0'
    assert report.value('Fit') == 'ok'
    dismissed = road_report(road_summary_of(dataclasses.replace(result, dismissed=3)))
    assert dismissed.value('Obstacles dismissed as ground by the images') == '3'
    for key in ('Pitch (deg)', 'Roll (deg)', 'Camera height (m)', 'Slope ahead (deg)',
                'Fit inliers'):
        assert report.value(key) not in (None, 'nan')
    lost = RoadEstimator().update(np.full((480, 640), np.nan, np.float32), CALIBRATION)
    warn = road_report(road_summary_of(lost))
    assert warn.level == WARN and warn.message.startswith('road fit lost: ')
    assert warn.value('Fit') == 'lost'
    assert road_report(None).level == OK
    array = to_diagnostic_array([report, warn], node_name='stereo_depth_node',
                                hardware_id='rig')
    assert array.status[0].name == 'stereo_depth_node: road'
    assert array.status[1].level == bytes([WARN])

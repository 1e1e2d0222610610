"""Calibrate -> rectify -> depth, and calibrate -> capture bridge -> stereo_depth_node.

Chessboard views of a known, distorted rig are recorded into two video files and calibrated
with ``farm-stereo calibrate``; a textured ground plane seen by the same raw cameras is recorded
into two more. The depth recovered from the rectified road frames is checked against the plane.
"""

import argparse
import importlib.util
import os
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from farm_stereo_depth.calibration import Chessboard, read_camera_info_yaml
from farm_stereo_depth.calibration.render import (
    BoardPose,
    PlaneRenderer,
    default_rig,
    image_texture,
    random_board_poses,
    render_stereo_views,
)
from farm_stereo_depth.cli import calibrate
from farm_stereo_depth.rectify import StereoRectifier

BOARD = Chessboard(cols=9, rows=6, square_m=0.03)
ROAD_TILT_DEG = -65.0
ROAD_ORIGIN_M = (0.0, 0.5, 2.0)
WAIT_S = 120.0  # an upper bound for a slow, shared machine; never a timing assertion


def write_video(path, frames, fps=5.0):
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (width, height))
    assert writer.isOpened()
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
    writer.release()


def gravel_texture(seed=0, size=1400):
    rng = np.random.default_rng(seed)
    texture = np.zeros((size, size), np.float32)
    for cells, weight in ((8, 0.6), (32, 0.8), (128, 1.0), (350, 0.8), (700, 0.5)):
        noise = rng.random((cells, cells)).astype(np.float32)
        texture += weight * cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC)
    texture -= texture.min()
    return (texture / texture.max() * 255).astype(np.uint8)


def road_pose():
    rotation, _ = cv2.Rodrigues(np.array([np.radians(ROAD_TILT_DEG), 0.0, 0.0]))
    return BoardPose(rotation, np.array(ROAD_ORIGIN_M))


def true_rectified_depth_m(left_model, shape):
    """Depth of the road plane at every pixel of the rectified left image."""
    pose = road_pose()
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    p = left_model.projection
    rays = np.stack([(xs - p[0, 2]) / p[0, 0], (ys - p[1, 2]) / p[1, 1], np.ones_like(xs)], -1)
    rays_left = rays @ left_model.rectification  # R1^T, row-wise
    normal = pose.rotation[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = float(normal @ pose.translation_m) / (rays_left @ normal)
    return np.where(depth > 0, depth, np.nan)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """Calibration and road videos of the rig, and the calibration made from them."""
    root = tmp_path_factory.mktemp('rig')
    rig = default_rig()
    poses = random_board_poses(rig, BOARD, 10, seed=5)
    views = render_stereo_views(rig, BOARD, poses, seed=5)
    write_video(root / 'calibration_left.avi', [left for left, _ in views])
    write_video(root / 'calibration_right.avi', [right for _, right in views])
    texture = image_texture(gravel_texture(), metres_per_texel=0.003, origin_m=(-2.1, -2.1))
    pose = road_pose()
    rng = np.random.default_rng(1)
    road = {}
    for side, camera, side_pose in (('left', rig.left, pose), ('right', rig.right,
                                                              pose.in_right(rig))):
        image = PlaneRenderer(camera, supersample=2).render(texture, side_pose)
        road[side] = [np.clip(image + rng.normal(0, 1.0, image.shape), 0, 255).astype(np.uint8)
                      for _ in range(3)]
        write_video(root / f'road_{side}.avi', road[side])
    parser = argparse.ArgumentParser(prog='farm-stereo')
    calibrate.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['calibrate', '--left', str(root / 'calibration_left.avi'),
                              '--right', str(root / 'calibration_right.avi'), '--board', '9x6',
                              '--square-m', '0.03', '--out', str(root / 'calibration')])
    assert args.func(args) == 0
    return rig, root, road


def test_calibration_from_recorded_video_is_within_one_percent(recorded):
    rig, root, _ = recorded
    left = read_camera_info_yaml(root / 'calibration' / 'left.yaml')
    right = read_camera_info_yaml(root / 'calibration' / 'right.yaml')
    assert left.camera_matrix[0, 0] == pytest.approx(rig.left.camera_matrix[0, 0], rel=0.01)
    assert right.camera_matrix[0, 0] == pytest.approx(rig.right.camera_matrix[0, 0], rel=0.01)
    assert right.baseline_m == pytest.approx(rig.baseline_m, rel=0.01)


def test_rectified_road_frames_give_the_depth_of_the_road(recorded):
    from farm_stereo_depth.pipeline import Calibration, compute_depth

    _, root, road = recorded
    left_model = read_camera_info_yaml(root / 'calibration' / 'left.yaml')
    right_model = read_camera_info_yaml(root / 'calibration' / 'right.yaml')
    capture_left = cv2.VideoCapture(str(root / 'road_left.avi'))
    capture_right = cv2.VideoCapture(str(root / 'road_right.avi'))
    ok_left, left_raw = capture_left.read()
    ok_right, right_raw = capture_right.read()
    capture_left.release()
    capture_right.release()
    assert ok_left and ok_right
    left, right, geometry = StereoRectifier().rectify_pair(
        cv2.cvtColor(left_raw, cv2.COLOR_BGR2RGB), cv2.cvtColor(right_raw, cv2.COLOR_BGR2RGB),
        left_model, right_model)
    calibration = Calibration(fx_px=geometry.fx_px, fy_px=geometry.fy_px, cx_px=geometry.cx_px,
                              cy_px=geometry.cy_px, baseline_m=geometry.baseline_m)
    result = compute_depth(left, right, calibration)
    truth = true_rectified_depth_m(left_model, left.shape[:2])
    matches = result.matches
    assert matches.count > 500
    columns = np.clip(np.rint(matches.left_xy[:, 0]).astype(int), 0, left.shape[1] - 1)
    rows = np.clip(np.rint(matches.left_xy[:, 1]).astype(int), 0, left.shape[0] - 1)
    error = matches.depth_m / truth[rows, columns] - 1.0
    assert abs(float(np.median(error))) < 0.02
    assert np.mean(np.abs(error) < 0.05) > 0.9
    # The same frames unrectified: the lens bends the rows apart and far fewer matches hold.
    raw = compute_depth(cv2.cvtColor(left_raw, cv2.COLOR_BGR2RGB),
                        cv2.cvtColor(right_raw, cv2.COLOR_BGR2RGB), calibration)
    assert raw.matches.count < 0.8 * matches.count


class NodeProcess:
    def __init__(self, module, ros_args, cwd):
        self.process = subprocess.Popen(
            [sys.executable, '-m', module, '--ros-args', *ros_args], env=os.environ.copy(),
            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode, self.process.stdout.read()


def stamp_ns(message):
    return message.header.stamp.sec * 10 ** 9 + message.header.stamp.nanosec


@pytest.fixture(scope='module')
def ros_chain(recorded):
    """Run the bridge on the road videos with the calibration, stereo_depth_node behind it."""
    if importlib.util.find_spec('farm_stereo_depth.ros.stereo_depth_node') is None:
        pytest.skip('farm_stereo_depth.ros.stereo_depth_node is not there yet')
    rclpy = pytest.importorskip('rclpy')
    from rcl_interfaces.srv import ListParameters
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    _, root, _ = recorded
    bridge = NodeProcess('farm_stereo_depth.ros.capture_bridge_node', [
        '-p', "devices:=['road_left.avi', 'road_right.avi']", '-p', 'fps:=2.0',
        '-p', f'left_camera_info_url:={(root / "calibration" / "left.yaml").as_uri()}',
        '-p', f'right_camera_info_url:={(root / "calibration" / "right.yaml").as_uri()}',
        '-p', 'max_grab_skew_s:=0.0'], cwd=root)
    node = NodeProcess('farm_stereo_depth.ros.stereo_depth_node', [
        '-r', 'left/image_rect:=left/image_raw', '-r', 'right/image_rect:=right/image_raw',
        '-p', 'rectify:=true'], cwd=root)
    context = rclpy.Context()
    rclpy.init(context=context)
    listener = rclpy.create_node('end_to_end_listener', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    got = {'depth': [], 'left': []}
    listener.create_subscription(Image, 'depth', got['depth'].append, qos_profile_sensor_data)
    listener.create_subscription(Image, 'left/image_raw', got['left'].append,
                                 qos_profile_sensor_data)
    parameter_names = None
    try:
        deadline = time.monotonic() + WAIT_S
        def paired_depths():
            left_stamps = {stamp_ns(m) for m in got['left']}
            return [m for m in got['depth'] if stamp_ns(m) in left_stamps]

        while time.monotonic() < deadline and len(paired_depths()) < 2:
            executor.spin_once(timeout_sec=0.1)
        client = listener.create_client(ListParameters, '/stereo_depth_node/list_parameters')
        if client.wait_for_service(timeout_sec=10.0):
            future = client.call_async(ListParameters.Request())
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            if future.done():
                parameter_names = set(future.result().result.names)
    finally:
        bridge_exit = bridge.stop()
        node_exit = node.stop()
        executor.shutdown()
        listener.destroy_node()
        rclpy.try_shutdown(context=context)
    return got, parameter_names, bridge_exit, node_exit


def test_bridge_feeds_the_depth_node_end_to_end(ros_chain):
    got, _, (bridge_code, bridge_log), (node_code, node_log) = ros_chain
    assert bridge_code == 0, bridge_log
    assert node_code == 0, node_log
    assert len(got['depth']) >= 2, node_log
    left_stamps = {stamp_ns(m) for m in got['left']}
    # Every depth image carries the stamp of a left image of the bridge (those published
    # before the listener connected are not known to it).
    seen = [m for m in got['depth'] if stamp_ns(m) >= min(left_stamps)]
    assert len(seen) >= 2
    for depth in seen:
        assert (depth.width, depth.height, depth.encoding) == (640, 480, '32FC1')
        assert depth.header.frame_id == 'left_camera_optical_frame'
        assert stamp_ns(depth) in left_stamps


def test_depth_node_rectifies_the_raw_road(ros_chain, recorded):
    got, parameter_names, _, _ = ros_chain
    if parameter_names is None or 'rectify' not in parameter_names:
        pytest.skip('stereo_depth_node has no rectify parameter yet (farm_stereo_depth.rectify '
                    'is not wired in)')
    _, root, _ = recorded
    left_model = read_camera_info_yaml(root / 'calibration' / 'left.yaml')
    truth = true_rectified_depth_m(left_model, (480, 640))
    depth = np.frombuffer(bytes(got['depth'][-1].data), np.float32).reshape(480, 640)
    valid = np.isfinite(depth) & np.isfinite(truth)
    assert valid.mean() > 0.1
    assert abs(float(np.median(depth[valid] / truth[valid] - 1.0))) < 0.03

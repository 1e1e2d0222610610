"""stereo_depth_node in its own process, fed synthetic pairs over real rclpy.

One node process serves the tests of this module in order (calibration, outputs, bad messages,
sync, parameters, shutdown); another one runs the compressed transport, camera_info files and
simulated time. Every wait is bounded; the processes are killed in a finally.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.time import Time
import yaml

from farm_stereo_depth.ros.camera_info import camera_info_to_yaml_dict
from farm_stereo_depth.ros.image_codec import array_to_image_msg, image_msg_to_array
from farm_stereo_depth.ros.point_cloud import read_cloud
from farm_stereo_depth.ros.stereo_feed import StereoFeeder, camera_info_pair, flat_scene

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'stereo_depth.yaml'
NODE = 'stereo_depth_node'
START_TIMEOUT_S = 40.0
OUTPUT_TIMEOUT_S = 15.0


def start_node(namespace, hardware_id, log_path, *params):
    cmd = [sys.executable, '-m', 'farm_stereo_depth.ros.stereo_depth_node', '--ros-args',
           '-r', f'__ns:={namespace}', '--params-file', str(CONFIG),
           '-p', f'hardware_id:={hardware_id}', '-p', 'diagnostics_period_s:=0.25']
    for param in params:
        cmd += ['-p', param]
    log = open(log_path, 'w')  # closed by stop_node or the fixture
    proc = subprocess.Popen(cmd, env=os.environ.copy(), stdout=log, stderr=subprocess.STDOUT)
    proc.log_file = log
    return proc


def stop_node(proc, sig=signal.SIGINT, timeout_s=15.0):
    """Stop the node with ``sig``; return its exit code (killed if it hangs: None)."""
    try:
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                return proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
                return None
        return proc.returncode
    finally:
        proc.log_file.close()


class Probe:
    """Feeds the node under test and records what it publishes (all in this thread)."""

    def __init__(self, namespace, hardware_id, *, compressed=False, reliable=True):
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, PointCloud2
        from stereo_msgs.msg import DisparityImage

        self.namespace, self.hardware_id = namespace, hardware_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.feeder = StereoFeeder(f'feeder_{uuid.uuid4().hex[:8]}', namespace,
                                   compressed=compressed, reliable=reliable,
                                   context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.feeder)
        self.received = {'depth': [], 'points2': [], 'disparity': [], 'matches': []}
        self.diagnostics = []
        node = self.feeder
        for key, kind, topic in (('depth', Image, 'depth'), ('points2', PointCloud2, 'points2'),
                                 ('disparity', DisparityImage, 'disparity')):
            node.create_subscription(kind, f'{namespace}/{topic}',
                                     lambda m, k=key: self.received[k].append(m), 10)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        self.image_type = Image

    def _on_diagnostics(self, msg):
        if msg.status and msg.status[0].hardware_id == self.hardware_id:
            self.diagnostics.append(msg)

    def subscribe_matches(self):
        self.feeder.create_subscription(
            self.image_type, f'{self.namespace}/{NODE}/matches/image',
            lambda m: self.received['matches'].append(m), 10)

    def spin_until(self, predicate, timeout_s=OUTPUT_TIMEOUT_S):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def status(self, task):
        """Return the latest diagnostic status of ``task`` as (level, message, values) or None."""
        for msg in reversed(self.diagnostics):
            for status in msg.status:
                if status.name == f'{NODE}: {task}':
                    return (status.level[0], status.message,
                            {kv.key: kv.value for kv in status.values})
        return None

    def wait_status(self, task, predicate, timeout_s=OUTPUT_TIMEOUT_S):
        def check():
            status = self.status(task)
            return status is not None and predicate(*status)
        found = self.spin_until(check, timeout_s)
        return found, self.status(task)

    def fresh_status(self, task):
        """Wait for diagnostics published from now on, and return the status of ``task``."""
        self.spin_for(0.3)
        self.diagnostics.clear()
        assert self.spin_until(lambda: self.status(task) is not None), f'no {task} status'
        return self.status(task)

    def with_stamp(self, key, stamp_ns):
        return [m for m in self.received[key]
                if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp_ns]

    def wait_outputs(self, stamp_ns, keys=('depth', 'points2', 'disparity'),
                     timeout_s=OUTPUT_TIMEOUT_S):
        self.spin_until(lambda: all(self.with_stamp(k, stamp_ns) for k in keys), timeout_s)
        return {k: self.with_stamp(k, stamp_ns) for k in keys}

    def _service(self, srv_type, name, request):
        client = self.feeder.create_client(srv_type, f'{self.namespace}/{NODE}/{name}')
        try:
            assert self.spin_until(client.service_is_ready, 15.0), f'{name} not available'
            future = client.call_async(request)
            assert self.spin_until(future.done, 15.0), f'{name} did not answer'
            return future.result()
        finally:
            self.feeder.destroy_client(client)

    def set_parameters(self, **values):
        from rcl_interfaces.srv import SetParameters

        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return self._service(SetParameters, 'set_parameters', request).results

    def get_parameters(self, *names):
        from rcl_interfaces.srv import GetParameters

        request = GetParameters.Request(names=list(names))
        values = self._service(GetParameters, 'get_parameters', request).values
        return [parameter_value_to_python(v) for v in values]

    def now_ns(self):
        return self.feeder.get_clock().now().nanoseconds

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.feeder.destroy_node()
        rclpy.try_shutdown(context=self.context)


SCENE = flat_scene(320, 240, disparity_px=12, seed=11)
INFOS = camera_info_pair(SCENE, frame_id='stereo_left_optical_frame')
FRAME = 'stereo_left_optical_frame'


def _pair(probe, stamp_ns, *, right_stamp_ns=None, left=None, right=None):
    left_msg = left if left is not None else probe.feeder.image_msg(SCENE.left_rgb, stamp_ns,
                                                                    FRAME)
    right_msg = right if right is not None else probe.feeder.image_msg(
        SCENE.right_rgb, stamp_ns if right_stamp_ns is None else right_stamp_ns, FRAME)
    probe.feeder.publish_pair(left_msg, right_msg)


@pytest.fixture(scope='module')
def running(tmp_path_factory):
    """Start a node process and a probe connected to it."""
    namespace = f'/t{uuid.uuid4().hex[:8]}'
    hardware_id = f'rig_{uuid.uuid4().hex[:8]}'
    log_path = tmp_path_factory.mktemp('node') / 'node.log'
    proc = start_node(namespace, hardware_id, log_path, 'expected_rate_hz:=0.0',
                      'stale_timeout_s:=60.0')
    probe = None
    try:
        probe = Probe(namespace, hardware_id)
        assert probe.spin_until(probe.feeder.connected, START_TIMEOUT_S), \
            f'node did not subscribe: {log_path.read_text()}'
        yield proc, probe, log_path
    finally:
        if probe is not None:
            probe.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.log_file.close()


def test_missing_calibration_is_an_error_and_the_pair_is_rejected(running):
    _, probe, _ = running
    found, status = probe.wait_status('calibration', lambda level, *_: level == 2)
    assert found, status
    assert 'no CameraInfo received yet' in status[1]
    _pair(probe, probe.now_ns())
    found, status = probe.wait_status(
        'input', lambda lv, msg, values: values.get('Pairs rejected (calibration)') == '1')
    assert found, status
    assert 'camera_info' in status[2]['Last error']


def _send_infos_until_calibrated(probe):
    def calibrated():
        probe.feeder.publish_infos(INFOS, probe.now_ns())
        status = probe.status('calibration')
        return (status is not None and status[0] == 0
                and f'baseline {SCENE.baseline_m:g} m' in status[1])
    assert probe.spin_until(calibrated), probe.status('calibration')


def test_outputs_with_stamps_frames_encodings_and_ground_truth(running):
    _, probe, _ = running
    _send_infos_until_calibrated(probe)
    assert 'from camera_info' in probe.status('calibration')[1]
    stamp_ns = probe.now_ns()
    _pair(probe, stamp_ns)
    got = probe.wait_outputs(stamp_ns)
    assert all(got.values()), {k: len(v) for k, v in got.items()}
    depth, cloud_msg, disparity = got['depth'][0], got['points2'][0], got['disparity'][0]
    for msg in (depth, cloud_msg, disparity, disparity.image):
        assert msg.header.frame_id == FRAME
    assert (depth.encoding, depth.width, depth.height) == ('32FC1', 320, 240)
    depth_m = image_msg_to_array(depth)
    assert np.nanmedian(depth_m) == pytest.approx(SCENE.depth_m, rel=0.01)
    assert np.isnan(depth_m).any() or np.isfinite(depth_m).all()
    assert [(f.name, f.offset, f.datatype) for f in cloud_msg.fields] == [
        ('x', 0, 7), ('y', 4, 7), ('z', 8, 7), ('rgb', 12, 7), ('confidence', 16, 7)]
    assert cloud_msg.point_step == 20 and cloud_msg.height == 1 and cloud_msg.width > 100
    cloud = read_cloud(cloud_msg)
    # The depth at the matched points agrees with the ground truth fx * B / d.
    assert np.median(np.abs(cloud['z'] - SCENE.depth_m)) / SCENE.depth_m < 0.01
    assert np.all((cloud['confidence'] >= 0) & (cloud['confidence'] <= 1))
    assert disparity.f == pytest.approx(SCENE.fx_px)
    assert disparity.t == pytest.approx(SCENE.baseline_m)
    assert disparity.image.encoding == '32FC1'
    assert np.nanmedian(image_msg_to_array(disparity.image)) == pytest.approx(12.0, abs=0.1)
    assert disparity.valid_window.width > 0 and disparity.valid_window.height > 0
    found, status = probe.wait_status('depth', lambda lv, msg, v: int(v.get('Matches', 0)) > 100)
    assert found, status
    found, status = probe.wait_status('output', lambda lv, msg, v: int(v['Pairs processed']) >= 1)
    assert found, status
    processing = probe.status('processing')[2]
    assert float(processing['Latency p95 (ms)']) > 0
    assert 'Stage matching mean (ms)' in processing


def test_row_padding_and_bgr8_are_handled(running):
    _, probe, _ = running
    stamp_ns = probe.now_ns()
    msgs = []
    for image in (SCENE.left_rgb, SCENE.right_rgb):
        msg = array_to_image_msg(np.ascontiguousarray(image[:, :, ::-1]), 'bgr8')
        rows = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)
        padded = np.concatenate([rows, np.zeros((msg.height, 16), np.uint8)], axis=1)
        msg.step += 16
        msg.data = padded.tobytes()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        msg.header.frame_id = FRAME
        msgs.append(msg)
    _pair(probe, stamp_ns, left=msgs[0], right=msgs[1])
    got = probe.wait_outputs(stamp_ns, keys=('depth',))
    assert got['depth'], 'no depth for the padded bgr8 pair'
    assert np.nanmedian(image_msg_to_array(got['depth'][0])) == pytest.approx(SCENE.depth_m,
                                                                               rel=0.01)


def _raw_msg(stamp_ns, *, encoding='rgb8', width=320, height=240, step=None, length=None):
    msg = array_to_image_msg(SCENE.left_rgb, 'rgb8')
    msg.encoding, msg.width, msg.height = encoding, width, height
    msg.step = width * 3 if step is None else step
    msg.data = bytes(msg.step * height if length is None else length)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.header.frame_id = FRAME
    return msg


@pytest.mark.parametrize(('kind', 'cause'), [
    ('bayer', "image encoding 'bayer_rggb8' cannot be used"),
    ('float', "image encoding '32FC1' cannot be used"),
    ('short', 'bytes, expected step * height'),
    ('sizes', 'left and right images differ in size'),
])
def test_bad_messages_leave_the_node_alive_and_named(running, kind, cause):
    proc, probe, log_path = running
    stamp_ns = probe.now_ns()
    good_right = probe.feeder.image_msg(SCENE.right_rgb, stamp_ns, FRAME)
    if kind == 'bayer':
        left = _raw_msg(stamp_ns, encoding='bayer_rggb8', step=320)
    elif kind == 'float':
        left = _raw_msg(stamp_ns, encoding='32FC1', step=320 * 4)
    elif kind == 'short':
        left = _raw_msg(stamp_ns, length=320 * 3 * 240 - 100)
    else:
        small = np.ascontiguousarray(SCENE.left_rgb[:200, :300])
        left = probe.feeder.image_msg(small, stamp_ns, FRAME)
    _pair(probe, stamp_ns, left=left, right=good_right)
    found, status = probe.wait_status('input', lambda lv, msg, v: cause in v['Last error'])
    assert found, (status, log_path.read_text())
    # Still alive: the next good pair gives outputs.
    stamp_ns = probe.now_ns()
    _pair(probe, stamp_ns)
    assert probe.wait_outputs(stamp_ns, keys=('depth',))['depth']
    assert proc.poll() is None


def test_exact_sync_refuses_jitter_and_approximate_sync_pairs_it(running):
    _, probe, _ = running
    before = probe.fresh_status('input')[2]
    stamps = []
    for _ in range(3):
        stamp_ns = probe.now_ns()
        stamps.append(stamp_ns)
        _pair(probe, stamp_ns, right_stamp_ns=stamp_ns + 3_000_000)
        probe.spin_for(0.1)

    def arrived(level, message, values):
        return all(int(values[f'{side} images received']) >= int(before[f'{side} images '
                                                                         'received']) + 3
                   for side in ('Left', 'Right'))
    found, status = probe.wait_status('input', arrived)
    assert found, status
    assert status[2]['Pairs received'] == before['Pairs received']
    assert not any(probe.with_stamp('depth', s) for s in stamps)

    results = probe.set_parameters(approximate_sync=True,
                                   approximate_sync_tolerance_seconds=0.005)
    assert all(r.successful for r in results), [r.reason for r in results]
    # The images that waited under the old rule are dropped and counted as unmatched.
    unmatched = int(before['Left images unmatched']) + int(before['Right images unmatched'])
    found, status = probe.wait_status(
        'input', lambda lv, msg, v: int(v['Left images unmatched'])
        + int(v['Right images unmatched']) == unmatched + 6)
    assert found, status
    stamp_ns = probe.now_ns()
    _pair(probe, stamp_ns, right_stamp_ns=stamp_ns + 3_000_000)
    assert probe.wait_outputs(stamp_ns, keys=('depth', 'points2'))['depth']
    stamp_ns = probe.now_ns()
    _pair(probe, stamp_ns, right_stamp_ns=stamp_ns + 8_000_000)  # beyond the tolerance
    probe.spin_for(1.0)
    assert not probe.with_stamp('depth', stamp_ns)
    (result,) = probe.set_parameters(approximate_sync=False)
    assert result.successful, result.reason


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('method', 'magic', 'must be one of improved'),
    ('min_disparity_px', 500.0, 'must be below max_disparity_px'),
    ('energy_radius_px', 1e6, 'out of range'),
    ('queue_size', 'five', 'Wrong parameter type'),
    ('target_feature_count', 10.5, 'Wrong parameter type'),
    ('matches_image', 'sometimes', 'must be one of auto'),
    ('image_transport', 'compressed', 'read-only'),
    ('left_camera_info_file', '/nonexistent/left.yaml', 'must be set together'),
])
def test_bad_parameter_changes_are_refused_with_a_reason(running, name, value, reason):
    _, probe, _ = running
    (before,) = probe.get_parameters(name)
    (result,) = probe.set_parameters(**{name: value})
    assert not result.successful
    assert reason in result.reason
    assert probe.get_parameters(name) == [before]


def test_runtime_changes_take_effect_on_the_next_pair(running):
    _, probe, _ = running
    probe.subscribe_matches()
    results = probe.set_parameters(method='paper', publish_points=False, min_matches=100000)
    assert all(r.successful for r in results), [r.reason for r in results]
    assert probe.get_parameters('method') == ['paper']
    stamp_ns = probe.now_ns()
    _pair(probe, stamp_ns)
    assert probe.wait_outputs(stamp_ns, keys=('depth', 'disparity'))['depth']
    found, status = probe.wait_status('depth', lambda lv, msg, v: v.get('Method') == 'paper')
    assert found, status
    assert status[0] == 1 and 'fewer than 100000' in status[1]
    assert probe.spin_until(lambda: probe.received['matches'], 5.0)
    picture = probe.received['matches'][-1]
    assert (picture.encoding, picture.width, picture.height) == ('rgb8', 640, 240)
    probe.spin_for(0.5)
    assert not probe.with_stamp('points2', stamp_ns)
    results = probe.set_parameters(method='improved', publish_points=True, min_matches=50)
    assert all(r.successful for r in results)


def test_a_camera_info_change_takes_effect_on_the_next_pair(running):
    _, probe, _ = running
    wider = flat_scene(320, 240, disparity_px=12, baseline_m=0.24, seed=11)
    infos = camera_info_pair(wider, frame_id=FRAME)

    def arrived():
        probe.feeder.publish_infos(infos, probe.now_ns())
        status = probe.status('calibration')
        return status is not None and 'baseline 0.24 m' in status[1]
    assert probe.spin_until(arrived), probe.status('calibration')
    stamp_ns = probe.now_ns()
    _pair(probe, stamp_ns)
    (depth,) = probe.wait_outputs(stamp_ns, keys=('depth',))['depth']
    assert np.nanmedian(image_msg_to_array(depth)) == pytest.approx(2 * SCENE.depth_m, rel=0.01)
    _send_infos_until_calibrated(probe)


def test_shutdown_is_clean(running):
    proc, probe, log_path = running
    probe.close()
    code = stop_node(proc, signal.SIGINT)
    log = log_path.read_text()
    assert code == 0, log
    assert 'Traceback' not in log, log


def test_compressed_transport_files_and_sim_time(tmp_path):
    """PNG images from a best-effort publisher, camera_info files, use_sim_time, stale, SIGTERM."""
    namespace = f'/c{uuid.uuid4().hex[:8]}'
    hardware_id = f'rig_{uuid.uuid4().hex[:8]}'
    files = []
    for side, info in zip(('left', 'right'), INFOS, strict=True):
        path = tmp_path / f'{side}.yaml'
        path.write_text(yaml.safe_dump(camera_info_to_yaml_dict(info, camera_name=side)))
        files.append(path)
    proc = start_node(namespace, hardware_id, tmp_path / 'node.log',
                      'image_transport:=compressed', 'calibration_source:=file',
                      f'left_camera_info_file:={files[0]}',
                      f'right_camera_info_file:={files[1]}', 'use_sim_time:=true',
                      'stale_timeout_s:=1.0', 'expected_rate_hz:=0.0')
    probe = None
    try:
        from rosgraph_msgs.msg import Clock

        probe = Probe(namespace, hardware_id, compressed=True, reliable=False)
        assert probe.spin_until(
            lambda: all(p.get_subscription_count() for p in probe.feeder.image_pubs),
            START_TIMEOUT_S), (tmp_path / 'node.log').read_text()
        sim_stamp_ns = 100 * 10**9  # long ago on the wall clock, now on the simulated one
        # Best effort: a sample may be lost (right after discovery above all), so a pair that
        # gives no output within a few seconds is sent again with the next stamp.
        outputs = []
        for attempt in range(8):
            stamp_ns = sim_stamp_ns + attempt * 100_000_000
            probe.clock_pub.publish(Clock(clock=Time(
                nanoseconds=stamp_ns + 10_000_000).to_msg()))
            probe.spin_for(0.05)
            _pair(probe, stamp_ns)
            got = probe.wait_outputs(stamp_ns, keys=('depth', 'points2'), timeout_s=4.0)
            if got['depth']:
                outputs.append(got['depth'][0])
            if len(outputs) == 3:
                break
        assert len(outputs) == 3, (tmp_path / 'node.log').read_text()
        assert np.nanmedian(image_msg_to_array(outputs[-1])) == pytest.approx(SCENE.depth_m,
                                                                               rel=0.01)
        found, status = probe.wait_status('calibration', lambda lv, msg, v: 'from file' in msg)
        assert found, status
        found, status = probe.wait_status(
            'output', lambda lv, msg, v: int(v['Pairs processed']) >= 3)
        assert found, status
        # Stamps compared with now() on the simulated clock: not late.
        assert float(status[2]['Stamp age at publish max (s)']) < 1.0
        assert 'after their stamps' not in status[1]
        # No pair for longer than stale_timeout_s: ERROR.
        found, status = probe.wait_status('input', lambda lv, msg, v: lv == 2, timeout_s=10.0)
        assert found, status
        assert 'no stereo pair for' in status[1]
        probe.close()
        probe = None
        log = (tmp_path / 'node.log').read_text()
        assert stop_node(proc, signal.SIGTERM) == 0, log
        assert 'Traceback' not in log, log
    finally:
        if probe is not None:
            probe.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.log_file.close()


@pytest.mark.parametrize(('param', 'reason'), [
    ('min_disparity_px:=200.0', 'must be below max_disparity_px'),
    ('queue_size:=abc', "expecting type 'INTEGER'"),
    ('method:=magic', 'must be one of improved'),
])
def test_a_bad_start_up_configuration_exits_with_one_line(param, reason):
    result = subprocess.run(
        [sys.executable, '-m', 'farm_stereo_depth.ros.stereo_depth_node', '--ros-args',
         '-r', f'__ns:=/bad{uuid.uuid4().hex[:8]}', '-p', param],
        env=os.environ.copy(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    output = (result.stdout + result.stderr).strip()
    assert 'Traceback' not in output
    assert len(output.splitlines()) == 1 and reason in output, output

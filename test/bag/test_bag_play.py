"""Replay through rclpy: the recorded bytes, the recorded QoS, /clock; and into the node."""

from __future__ import annotations

from collections.abc import Iterator
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from farm_stereo_depth.bag.errors import BagError
from farm_stereo_depth.bag.player import BagPlayer, PlayOptions, playback_qos
from farm_stereo_depth.bag.reader import BagReader
from farm_stereo_depth.bag.writer import BagWriter, qos_profile

WAIT_S = 20.0


@pytest.fixture
def ros() -> Iterator[tuple[object, object]]:
    """Give an rclpy context of its own and an executor spinning in a thread."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    thread = threading.Thread(target=executor.spin, daemon=False)
    thread.start()
    try:
        yield context, executor
    finally:
        executor.shutdown(timeout_sec=5.0)
        thread.join(timeout=10.0)
        rclpy.try_shutdown(context=context)


def _node(context, name):
    import rclpy

    return rclpy.create_node(name, context=context)


def _wait(condition, timeout_s=WAIT_S):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def _collect(node, topics):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from farm_stereo_depth.bag.msgtypes import message_class

    got = {topic: [] for topic in topics}
    lock = threading.Lock()
    for topic, msgtype in topics.items():
        def store(data, topic=topic):
            with lock:
                got[topic].append(data)
        node.create_subscription(message_class(msgtype), topic, store,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE),
                                 raw=True)
    return got


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_play_publishes_the_recorded_bytes_in_order(ros, stereo_bag, storage):
    context, executor = ros
    path = stereo_bag(frames=3, storage=storage)
    with BagReader(path) as bag:
        recorded = {}
        for message in bag.messages():
            recorded.setdefault(message.topic, []).append(message.data)
        types = {name: info.msgtype for name, info in bag.topics.items()}
    listener = _node(context, 'listener')
    got = _collect(listener, types)
    executor.add_node(listener)
    player_node = _node(context, 'player')
    with BagPlayer(player_node, path, PlayOptions(rate=4.0, wait_for_subscribers_s=WAIT_S)) as p:
        summary = p.run()
    assert summary.total == 15 and not summary.without_subscribers
    assert _wait(lambda: all(len(got[t]) == len(recorded[t]) for t in recorded))
    assert got == recorded


def test_play_selected_topics_and_names_unknown_ones(ros, stereo_bag):
    context, _ = ros
    path = stereo_bag(frames=2)
    node = _node(context, 'player')
    with BagPlayer(node, path, PlayOptions(rate=10.0, topics=('left/camera_info',))) as p:
        summary = p.run()
    assert summary.published == {'/left/camera_info': 2}
    later = PlayOptions(rate=10.0, topics=('/left/camera_info',), start_offset_s=0.05)
    with BagPlayer(node, path, later) as p:
        assert p.run().published == {'/left/camera_info': 1}  # the frame at 0.1 s only
    with pytest.raises(BagError, match='/nope'):
        BagPlayer(node, path, PlayOptions(topics=('/nope',)))


def test_play_offers_the_recorded_qos(ros, tmp_path):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import CameraInfo

    path = tmp_path / 'qos'
    with BagWriter(path) as writer:
        writer.add_topic('/best_effort', 'sensor_msgs/msg/CameraInfo',
                         [qos_profile(reliable=False, depth=7)])
        writer.add_topic('/latched', 'sensor_msgs/msg/CameraInfo',
                         [qos_profile(transient_local=True)])
        writer.add_topic('/plain', 'sensor_msgs/msg/CameraInfo', [])
        for topic in ('/best_effort', '/latched', '/plain'):
            writer.write(topic, serialize_message(CameraInfo()), 1)
    context, _ = ros
    node = _node(context, 'player')
    with BagPlayer(node, path):
        profiles = {t: node.get_publishers_info_by_topic(t)[0].qos_profile
                    for t in ('/best_effort', '/latched', '/plain')}
    assert profiles['/best_effort'].reliability == ReliabilityPolicy.BEST_EFFORT
    assert profiles['/latched'].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert profiles['/plain'].reliability == ReliabilityPolicy.RELIABLE


def test_playback_qos_rules():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    assert playback_qos([]).reliability == ReliabilityPolicy.RELIABLE
    assert playback_qos([]).depth == 10
    assert playback_qos([qos_profile(depth=7), qos_profile(depth=3)]).depth == 7
    mixed = playback_qos([qos_profile(), qos_profile(reliable=False, transient_local=True)])
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert mixed.durability == DurabilityPolicy.VOLATILE
    with pytest.raises(BagError, match='rate'):
        PlayOptions(rate=0.0)


def test_play_publishes_clock_within_the_bag_time(ros, stereo_bag, rig):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    context, executor = ros
    path = stereo_bag(frames=3)
    listener = _node(context, 'clock_listener')
    clocks = []
    listener.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    executor.add_node(listener)
    node = _node(context, 'player')
    options = PlayOptions(rate=2.0, clock_hz=50.0, topics=('/left/camera_info',))
    with BagPlayer(node, path, options) as player:
        assert _wait(lambda: node.count_subscribers('/clock') > 0)
        time.sleep(0.3)
        player.run()
    assert _wait(lambda: len(clocks) >= 5)
    assert min(clocks) >= rig.start_ns and max(clocks) <= rig.start_ns + 200_000_000
    assert clocks == sorted(clocks)


def test_play_into_the_node_gives_the_known_depth(stereo_bag, rig, ros, ros_env):
    """Play (a subprocess) into stereo_depth_node (a subprocess); read the depth back here."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image

    from farm_stereo_depth.ros.image_codec import image_msg_to_array

    path = stereo_bag(frames=4, disparities_px=(10,), with_gt=False)
    context, executor = ros
    listener = _node(context, 'depth_listener')
    depths = []
    listener.create_subscription(Image, '/depth', depths.append,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                                 raw=True)
    executor.add_node(listener)
    node = subprocess.Popen(
        [sys.executable, '-m', 'farm_stereo_depth.ros.stereo_depth_node', '--ros-args', '-p',
         'image_transport:=compressed', '-p', 'target_feature_count:=1500', '-p',
         'max_disparity_px:=32.0'],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    player = None
    try:
        assert _wait(lambda: listener.count_publishers('/depth') > 0, 60.0), 'node did not start'
        player = subprocess.run(
            [sys.executable, '-m', 'farm_stereo_depth.cli.main', 'bag', 'play', str(path),
             '--rate', '0.5', '--wait-for-subscribers', str(WAIT_S), '--topics',
             '/left/image_rect/compressed', '/right/image_rect/compressed',
             '/left/camera_info', '/right/camera_info'],
            env=ros_env, capture_output=True, text=True, timeout=60)
        assert player.returncode == 0, player.stderr
        assert 'published 16 messages' in player.stdout
        assert _wait(lambda: len(depths) >= 3, 15.0)
    finally:
        node.terminate()
        try:
            node.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            node.kill()
            node.communicate(timeout=5)
    truth = rig.fx_px * rig.baseline_m / 10
    for data in depths:
        depth = image_msg_to_array(deserialize_message(bytes(data), Image))
        assert depth.shape == (rig.height_px, rig.width_px)
        assert float(np.nanmedian(depth)) == pytest.approx(truth, rel=0.01)


def test_cli_play_stops_cleanly_on_ctrl_c(stereo_bag, ros, ros_env):
    import signal

    context, _ = ros
    watcher = _node(context, 'watcher')
    path = stereo_bag(frames=2)
    player = subprocess.Popen(
        [sys.executable, '-m', 'farm_stereo_depth.cli.main', 'bag', 'play', str(path), '--loop',
         '--rate', '5'], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # Interrupt once it plays (its publishers are up), not while Python starts.
        assert _wait(lambda: watcher.count_publishers('/left/camera_info') > 0, 60.0)
        player.send_signal(signal.SIGINT)
        out, err = player.communicate(timeout=20)
    finally:
        if player.poll() is None:
            player.kill()
            player.communicate(timeout=5)
    assert player.returncode == 130, err
    assert 'Traceback' not in err

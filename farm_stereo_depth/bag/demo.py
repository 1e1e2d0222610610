"""The demo, ``make demo``: the node in its own process, the sample bag replayed into it.

:func:`run_demo` starts ``stereo_depth_node`` as a subprocess (``--params-file
config/stereo_depth.yaml``, compressed images, ``use_sim_time``), replays the sample bag's images
and camera infos into it over ROS 2 with :class:`~.player.BagPlayer` (and ``/clock``), records
what the node publishes with :class:`~.recorder.BagRecorder` into ``<out>/bag``, then measures
each output against the bag's ground truth and writes ``<out>/frames.csv``,
``<out>/report.png`` and the node's log, ``<out>/node.log``.

Per output pair: matches (the points of ``points2``), latency (from the publication of the left
image to the arrival of its depth, on this process's steady clock), and accuracy against ground
truth (see :mod:`.accuracy`; match pixels come from projecting ``points2`` with the left
camera_info). Feature points and uniformity are the node's own values from ``/diagnostics``
(published once a second, for the pair it last processed; they fill the rows they belong to).
The road (pitch, roll, height, slope ahead, obstacles, the grid in the report) comes from the
node's ``road/*`` topics when it publishes them, and else from the road stage run here on the
depth the node published.

The run fails when the node publishes no depth, or when the median matching accuracy or the
median depth error of the matches is far from what the sample gives (see :class:`DemoOptions`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..pipeline.warmup import LOADING
from .accuracy import depth_accuracy, gt_depth_from_message
from .errors import BagError
from .frames import FrameRecord, dense_line, summarize, write_frames_csv
from .inputs import InputTopics, resolve_input_topics
from .msgtypes import (
    CAMERA_INFO,
    DIAGNOSTIC_ARRAY,
    DISPARITY_IMAGE,
    IMAGE,
    MARKER_ARRAY,
    OCCUPANCY_GRID,
    POINT_CLOUD2,
    POSE_STAMPED,
    header_stamp_ns,
    message_class,
)
from .reader import BagMessage, BagReader
from .report import Snapshot, pick_snapshot_indices, write_report
from .road import road_record, road_record_from_messages
from .writer import BagWriter

__all__ = ['DemoOptions', 'DemoSummary', 'default_config_file', 'default_sample_bag',
           'run_demo']

_PACKAGE = 'farm_stereo_depth'
_RECORDED = {'/depth': IMAGE, '/depth/camera_info': CAMERA_INFO, '/points2': POINT_CLOUD2,
             '/disparity': DISPARITY_IMAGE, '/diagnostics': DIAGNOSTIC_ARRAY,
             '/road/pose': POSE_STAMPED, '/road/grid': OCCUPANCY_GRID,
             '/road/obstacles': POINT_CLOUD2, '/road/markers': MARKER_ARRAY}
#: Recorded when the node publishes them; the demo does not wait for their publishers.
_OPTIONAL = frozenset({'/diagnostics', '/road/pose', '/road/grid', '/road/obstacles',
                       '/road/markers'})


def _source_root() -> Path:
    return Path(__file__).resolve().parents[2]


def _share_dir() -> Path | None:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(_PACKAGE))
    except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        return None


def default_config_file() -> Path | None:
    """``config/stereo_depth.yaml`` of the source tree, else of the installed package."""
    source = _source_root() / 'config' / 'stereo_depth.yaml'
    if source.is_file():
        return source
    share = _share_dir()
    if share is not None and (share / 'config' / 'stereo_depth.yaml').is_file():
        return share / 'config' / 'stereo_depth.yaml'
    return None


def default_sample_bag() -> Path:
    """``bags/farm_drive`` of the source tree, else of the installed package's share folder."""
    source = _source_root() / 'bags' / 'farm_drive'
    if source.is_dir():
        return source
    share = _share_dir()
    if share is not None and (share / 'bags' / 'farm_drive').is_dir():
        return share / 'bags' / 'farm_drive'
    return source


@dataclass(frozen=True)
class DemoOptions:
    """How to run the demo.

    Attributes
    ----------
    bag : Path
        The bag to replay (images, camera infos and ground truth).
    out_dir : Path
        Where the recorded bag, frames.csv, report.png and node.log go (replaced).
    rate : float
        Replay speed.
    params_file : Path or None
        The node's parameters file; ``config/stereo_depth.yaml`` when None.
    method : str or None
        Overrides the parameter file's matching method.
    startup_timeout_s : float
        Longest wait for the node to subscribe and advertise.
    kernel_wait_s : float
        Longest wait, after that, for the node's compiled kernels (it loads them after its
        first pair or 3 s; until then it runs on numpy, with the interpolated dense map); past
        it the replay starts anyway and the summary says so.
    drain_s : float
        After the replay (or its last output), how long the node's diagnostics must have said
        that it holds no pair before the recording ends, when they do not account for every
        pair played; a node silent for five times this long (no output, no diagnostics) ends
        it too.
    min_match_accuracy_percent : float
        Least median matching accuracy that passes.
    max_depth_error_percent : float
        Largest median |depth error| of the matches that passes.
    min_processed_percent : float
        Least share of the published pairs that the node must process to pass.
    sim_time : bool
        Run the node with ``use_sim_time`` and replay ``/clock``.

    """

    bag: Path = field(default_factory=default_sample_bag)
    out_dir: Path = Path('out') / 'demo'
    rate: float = 1.0
    params_file: Path | None = None
    method: str | None = None
    startup_timeout_s: float = 60.0
    kernel_wait_s: float = 120.0
    drain_s: float = 3.0
    min_match_accuracy_percent: float = 80.0
    max_depth_error_percent: float = 8.0
    min_processed_percent: float = 95.0
    sim_time: bool = True


@dataclass
class DemoSummary:
    """What the demo saw."""

    options: DemoOptions
    domain_id: str = ''
    pairs_in: int = 0
    published: dict[str, int] = field(default_factory=dict)
    recorded: dict[str, int] = field(default_factory=dict)
    records: list[FrameRecord] = field(default_factory=list)
    output_rate_hz: float = math.nan
    input_rate_hz: float = math.nan
    node_counts: dict[str, str] = field(default_factory=dict)
    node_uniformity_percent: list[float] = field(default_factory=list)
    kernels: str = ''
    road_source: str = ''
    wall_s: float = 0.0
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether the demo passed."""
        return not self.failures

    def _behind_lines(self) -> list[str]:
        """Return a note when the node processed slower than the replay published."""
        if not (self.output_rate_hz < 0.95 * self.input_rate_hz):
            return []
        return [f'  note: the node fell behind the replay ({self.output_rate_hz:.1f} Hz out of '
                f'{self.input_rate_hz:.1f} Hz in): pairs waited for its worker '
                f'(max_pending_pairs {_REPLAY_PENDING_PAIRS}), which the latency includes']

    def lines(self) -> list[str]:
        """Return the summary as it is printed."""
        stats = summarize(self.records)
        out_dir = self.options.out_dir
        node = self.node_counts
        # The node's median over its last pairs (every pair of the sample bag), as bag process
        # reports it; before that value existed, the median of the last pair of each report.
        uniformity = _number(node.get('Uniformity median (%)'))
        if not math.isfinite(uniformity) and self.node_uniformity_percent:
            uniformity = float(np.median(self.node_uniformity_percent))
        rate = (f'{self.output_rate_hz:.1f} Hz' if math.isfinite(self.output_rate_hz)
                else 'none (fewer than two outputs)')
        lines = [
            f'demo: {_shown(self.options.bag)} replayed at {self.options.rate:g}x into '
            f'stereo_depth_node (ROS_DOMAIN_ID {self.domain_id}), {self.wall_s:.0f} s',
            f'  pairs in: {self.pairs_in} published; node received '
            f'{node.get("Pairs received", "?")}, processed {node.get("Pairs processed", "?")}, '
            f'dropped for newer {node.get("Pairs dropped", "?")}, rejected '
            f'{node.get("Pairs rejected", "?")}',
            f'  pairs out: {self.recorded.get("/depth", 0)} depth, '
            f'{self.recorded.get("/points2", 0)} points2, '
            f'{self.recorded.get("/disparity", 0)} disparity, '
            f'{self.recorded.get("/diagnostics", 0)} diagnostics; output rate {rate}',
            *self._behind_lines(),
            f'  compiled kernels: {self.kernels or "unknown (no diagnostics)"}',
            f'  latency (publish to depth): median {stats["latency_median_ms"]:.0f} ms, '
            f'95% {stats["latency_p95_ms"]:.0f} ms',
            f'  latency in the node (receipt to publish, its diagnostics): median '
            f'{_number(node.get("Latency p50 (ms)")):.0f} ms, 95% '
            f'{_number(node.get("Latency p95 (ms)")):.0f} ms',
            f'  matches median {stats["matches_median"]:.0f}; uniformity of the left feature '
            f'points median {uniformity:.1f}% (node diagnostics)',
        ]
        if stats['gt_pairs']:
            lines.append(
                f'  accuracy on {stats["gt_pairs"]:.0f} pairs: matching accuracy median '
                f'{stats["match_accuracy_median_percent"]:.1f}% (disparity within 1 px of '
                f'truth), |depth error| of matches median '
                f'{stats["depth_abs_error_median_percent"]:.2f}%, of the dense map '
                f'{stats["dense_abs_error_median_percent"]:.2f}%')
            lines.append(dense_line(stats))
        lines += _road_lines(self.records, self.road_source)
        written = [f'{out_dir / name}{suffix}' for name, suffix in (
            ('bag', ' (MCAP)'), ('frames.csv', ''), ('report.png', ''), ('node.log', ''))
            if (out_dir / name).exists()]
        lines.append(f'  wrote {", ".join(written) or "nothing"}')
        lines += [f'  FAILED: {failure}' for failure in self.failures]
        if not self.failures:
            lines.append('  passed')
        return lines


def _road_lines(records: list[FrameRecord], source: str) -> list[str]:
    roads = [r.road for r in records if r.road is not None]
    if not roads:
        return []
    found = [r for r in roads if r.fit_ok]

    def median(name: str) -> float:
        values = [getattr(r, name) for r in found if math.isfinite(getattr(r, name))]
        return float(np.median(values)) if values else math.nan

    with_obstacles = sum(1 for r in found if r.obstacles)
    return [f'  road ({source}): found in {len(found)} of {len(roads)} pairs; median pitch '
            f'{median("pitch_deg"):.2f} deg, roll {median("roll_deg"):.2f} deg, camera height '
            f'{median("camera_height_m"):.3f} m, slope ahead {median("slope_ahead_deg"):.1f} '
            f'deg; obstacles in {with_obstacles} pairs']


def _shown(path: Path) -> str:
    """Return a path as the user would type it: relative to the working folder if inside."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _prepare(out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        msg = f'--out {out_dir} exists and is not a folder'
        raise BagError(msg)
    for name in ('bag', 'frames.csv', 'report.png', 'node.log'):
        path = out_dir / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)


def _environment() -> tuple[dict[str, str], str]:
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if not env.get('ROS_DOMAIN_ID'):
        env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
    env['PYTHONUNBUFFERED'] = '1'
    return env, env['ROS_DOMAIN_ID']


#: Pairs that may wait for the node's worker during the demo's replay: a machine that runs
#: the pipeline slower than the bag's rate works through a backlog instead of dropping pairs
#: (the sample bag at 7 Hz of processing leaves about 30 waiting at its end).
_REPLAY_PENDING_PAIRS = 64


def _node_command(options: DemoOptions, config: Path | None) -> list[str]:
    command = [sys.executable, '-m', 'farm_stereo_depth.ros.stereo_depth_node', '--ros-args']
    if config is not None:
        command += ['--params-file', str(config)]
    # A replay wants every pair: they may wait for the worker (the tractor's setting,
    # max_pending_pairs 1, lets the newest win instead), so that a busy moment or a slow
    # machine does not cost pairs; the summary says when the node fell behind.
    command += ['-p', 'image_transport:=compressed', '-p',
                f'use_sim_time:={"true" if options.sim_time else "false"}',
                '-p', 'expected_rate_hz:=0.0', '-p', 'output_qos_depth:=10',
                '-p', f'max_pending_pairs:={_REPLAY_PENDING_PAIRS}']
    if options.method:
        command += ['-p', f'method:={options.method}']
    return command


def _tail(path: Path, lines: int = 5) -> str:
    try:
        text = path.read_text(encoding='utf-8', errors='replace').strip().splitlines()
    except OSError:
        return ''
    return ' | '.join(text[-lines:])


class _Events:
    """Steady times of publications and arrivals, filled from two threads."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.published_s: dict[int, float] = {}
        self.arrivals: list[tuple[float, str, int, bytes | None]] = []

    def on_publish(self, left_topic: str) -> Callable[[BagMessage, float], None]:
        def record(message: BagMessage, steady_s: float) -> None:
            if message.topic == left_topic:
                with self.lock:
                    self.published_s[header_stamp_ns(message.data)] = steady_s
        return record

    def on_message(self, topic: str, data: bytes, log_ns: int, steady_s: float) -> None:
        keep = data if topic == '/diagnostics' else None
        with self.lock:
            self.arrivals.append((steady_s, topic, log_ns, keep))

    def node_values(self, task: str, after_s: float = -math.inf) -> dict[str, str] | None:
        """Return the node's latest values of ``task`` among diagnostics after ``after_s``."""
        with self.lock:
            latest = next((a for a in reversed(self.arrivals)
                           if a[1] == '/diagnostics' and a[3] is not None), None)
        if latest is None or latest[0] <= after_s:
            return None
        values = _diagnostic_values(latest[3], task)
        return values or None

    def last_arrival_s(self) -> float | None:
        """Steady time of the last message recorded, diagnostics included."""
        with self.lock:
            return self.arrivals[-1][0] if self.arrivals else None

    def last_output_s(self) -> float | None:
        """Steady time of the last depth, points or disparity message (not diagnostics)."""
        with self.lock:
            for steady_s, topic, _, _ in reversed(self.arrivals):
                if topic != '/diagnostics':
                    return steady_s
        return None


def run_demo(options: DemoOptions | None = None, *,
             log: Callable[[str], None] | None = None) -> DemoSummary:
    """Run the demo (see the module docstring).

    The node and this process use the large-images Fast DDS profile (:mod:`..ros.dds_profile`)
    unless the environment names a profile already: without it the full-size depth and
    disparity images go over UDP in fragments, and a lost fragment holds back the reliable
    topics behind it for hundreds of ms.

    Raises
    ------
    BagError
        If the bag cannot be read or lacks images, camera infos or ground truth, or the node
        does not come up; the node is stopped in every case.

    """
    from ..ros.dds_profile import PROFILE_ENV, use_large_images_profile

    saved_profile = os.environ.get(PROFILE_ENV)
    with tempfile.TemporaryDirectory(prefix='farm_stereo_demo_') as tmp:
        use_large_images_profile(os.environ, Path(tmp) / 'fastdds_large_images.xml')
        try:
            return _run_demo(options, log=log)
        finally:
            if saved_profile is None:
                os.environ.pop(PROFILE_ENV, None)
            else:
                os.environ[PROFILE_ENV] = saved_profile


def _run_demo(options: DemoOptions | None, *,
              log: Callable[[str], None] | None) -> DemoSummary:
    options = options if options is not None else DemoOptions()
    say = log if log is not None else (lambda line: None)
    started = time.monotonic()
    bag = Path(options.bag)
    with BagReader(bag) as reader:
        topics = resolve_input_topics(reader, require_depth_gt=True)
    out_dir = Path(options.out_dir)
    _prepare(out_dir)
    config = options.params_file if options.params_file is not None else default_config_file()
    env, domain_id = _environment()
    summary = DemoSummary(options=options, domain_id=domain_id)
    events = _Events()
    os.environ['ROS_DOMAIN_ID'] = domain_id
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', env['ROS_AUTOMATIC_DISCOVERY_RANGE'])

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from .player import BagPlayer, PlayOptions
    from .recorder import BagRecorder

    log_file = (out_dir / 'node.log').open('w', encoding='utf-8')
    node_process = subprocess.Popen(_node_command(options, config), env=env, stdout=log_file,
                                    stderr=subprocess.STDOUT)
    say(f'started stereo_depth_node (pid {node_process.pid}, ROS_DOMAIN_ID {domain_id})')
    rclpy.init()
    executor = SingleThreadedExecutor()
    spinner: threading.Thread | None = None
    writer = BagWriter(out_dir / 'bag', compression='zstd')
    player = recorder = None
    nodes = []
    try:
        writer.open()
        record_node = rclpy.create_node('farm_stereo_demo_recorder')
        play_node = rclpy.create_node('farm_stereo_demo_player')
        nodes = [record_node, play_node]
        recorder = BagRecorder(record_node, writer, _RECORDED, on_message=events.on_message)
        executor.add_node(record_node)
        spinner = threading.Thread(target=executor.spin, name='demo_recorder', daemon=False)
        spinner.start()
        play_topics = (topics.left, topics.right, topics.left_info, topics.right_info)
        player = BagPlayer(play_node, bag, PlayOptions(
            rate=options.rate, topics=play_topics,
            clock_hz=40.0 if options.sim_time else None),
            on_publish=events.on_publish(topics.left))
        _wait_for_node(player, recorder, events, node_process, options, out_dir)
        waited_s = _wait_for_kernels(events, node_process, options, out_dir)
        say(f'node is up{waited_s}; replaying {bag.name} at {options.rate:g}x')
        played = player.run()
        summary.published = played.published
        summary.pairs_in = played.published.get(topics.left, 0)
        if summary.pairs_in > 1 and played.wall_s > 0:
            summary.input_rate_hz = (summary.pairs_in - 1) / played.wall_s
        say(f'replay done: {played.total} messages in {played.wall_s:.1f} s; waiting for the '
            f'last outputs')
        _drain(events, options, node_process, summary.pairs_in)
    except RuntimeError:
        # A Ctrl-C shuts the context down (rclpy's handler) under whatever this process does
        # with it then: creating a node or a publisher fails with an RCLError.
        if rclpy.ok():
            raise
        raise ExternalShutdownException() from None
    finally:
        _stop_node(node_process)
        log_file.close()
        executor.shutdown(timeout_sec=5.0)
        if spinner is not None:
            spinner.join(timeout=10.0)
        if recorder is not None:
            recorder.close()
            summary.recorded = dict(recorder.counts)
        if player is not None:
            player.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        writer.close()
    say('analysing the outputs against ground truth')
    _analyse(summary, topics, events, out_dir)
    summary.wall_s = time.monotonic() - started
    return summary


def _raise_if_exited(process: subprocess.Popen[bytes], out_dir: Path) -> None:
    """Raise a BagError, with the end of its log, if the node exited before the replay."""
    if process.poll() is not None:
        msg = (f'stereo_depth_node exited with code {process.returncode} before the replay '
               f'(see {out_dir / "node.log"}: {_tail(out_dir / "node.log")})')
        raise BagError(msg)


def _wait_for_node(player: Any, recorder: Any, events: _Events,
                   process: subprocess.Popen[bytes], options: DemoOptions,
                   out_dir: Path) -> None:
    """Wait until each side sees the other.

    The node's diagnostics must say that its image subscriptions have matched the player, so
    that no pair of the replay's start is published unheard.
    """
    deadline = time.monotonic() + options.startup_timeout_s
    while True:
        _raise_if_exited(process, out_dir)
        waiting = [t for t, n in player.subscriber_counts().items() if n == 0]
        silent = [t for t, n in recorder.publisher_counts().items()
                  if n == 0 and t not in _OPTIONAL]
        unheard = _unmatched_inputs(events.node_values('input'))
        if not waiting and not silent and not unheard:
            return
        if time.monotonic() > deadline:
            msg = (f'stereo_depth_node did not come up within {options.startup_timeout_s:g} s '
                   f'(no subscriber on {", ".join(waiting) or "-"}; no publisher on '
                   f'{", ".join(silent) or "-"}; the node has not matched the '
                   f'{" and ".join(unheard) or "-"} image publisher); see {out_dir / "node.log"}')
            raise BagError(msg)
        time.sleep(0.1)


def _wait_for_kernels(events: _Events, process: subprocess.Popen[bytes],
                      options: DemoOptions, out_dir: Path) -> str:
    """Wait while the node's diagnostics say its compiled kernels load; say how long.

    A replay is judged pair by pair: its first pairs should not run on numpy (with the
    interpolated dense map, and slower) only because they came while the kernels loaded.
    """
    start = time.monotonic()
    while True:
        _raise_if_exited(process, out_dir)
        values = events.node_values('processing') or {}
        kernels = values.get('Kernels', '')
        waited = time.monotonic() - start
        if kernels and not kernels.startswith(LOADING):
            return f', kernels ready after {waited:.1f} s' if waited >= 0.1 else ''
        if waited > options.kernel_wait_s:
            return (f'; its compiled kernels still load after {waited:.0f} s, so the first '
                    f'pairs run on numpy')
        time.sleep(0.1)


def _unmatched_inputs(values: dict[str, str] | None) -> list[str]:
    """Return the sides whose image publisher the node's input diagnostics do not count yet."""
    if values is None:
        return ['left', 'right']
    return [side.lower() for side in ('Left', 'Right')
            if not _number(values.get(f'{side} image publishers matched')) >= 1]


def _accounted(values: dict[str, str] | None) -> float:
    """Pairs the node's output diagnostics account for: processed, dropped or failed."""
    if values is None:
        return 0.0
    total = sum(_number(values.get(key)) for key in
                ('Pairs processed', 'Pairs dropped', 'Pairs failed'))
    return total if math.isfinite(total) else 0.0


def _holds_none(events: _Events, after_s: float) -> bool:
    """Whether the node's latest diagnostics after ``after_s`` say it holds no pair.

    That is every pair it received is processed, dropped, failed or rejected: none waits or is
    in progress.
    """
    output = events.node_values('output', after_s=after_s)
    received = events.node_values('input', after_s=after_s)
    if output is None or received is None:
        return False
    return (_accounted(output) + _number(received.get('Pairs rejected'))
            >= _number(received.get('Pairs received')))


_SILENT_DRAINS = 5


def _drain(events: _Events, options: DemoOptions, process: subprocess.Popen[bytes],
           pairs_in: int) -> None:
    """Wait for the last outputs.

    That is until the node's diagnostics, published after its last output, account for every
    pair played; or until for ``drain_s`` they said that the node holds no pair (the others did
    not reach it); or until the node was silent for ``_SILENT_DRAINS`` times that. A node that
    is only slow (a slow machine, a long pair) is waited for: the summary judges what it made.
    """
    ended = time.monotonic()
    cap_s = 10 * options.drain_s + 10.0
    while process.poll() is None:
        now = time.monotonic()
        last = events.last_output_s()
        since = last if last is not None and last > ended else ended
        if _accounted(events.node_values('output', after_s=since)) >= pairs_in:
            return
        if now - since >= options.drain_s and _holds_none(events, since + options.drain_s):
            return
        heard = max(since, events.last_arrival_s() or since)
        if now - heard >= _SILENT_DRAINS * options.drain_s or now - ended > cap_s:
            return
        time.sleep(0.1)


def _stop_node(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is not None:
        return
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=15.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=5.0)


# -- analysis ----------------------------------------------------------------------------------

def _diagnostic_values(data: bytes, task: str) -> dict[str, str]:
    from rclpy.serialization import deserialize_message

    array = deserialize_message(data, message_class(DIAGNOSTIC_ARRAY))
    values: dict[str, str] = {}
    for status in array.status:
        if str(status.name).endswith(f': {task}'):
            values.update({str(kv.key): str(kv.value) for kv in status.values})
    return values


def _number(text: str | None) -> float:
    try:
        return float(text) if text is not None else math.nan
    except ValueError:
        return math.nan


def _analyse(summary: DemoSummary, topics: InputTopics, events: _Events, out_dir: Path) -> None:
    from rclpy.serialization import deserialize_message

    from ..ros.camera_info import calibration_from_camera_info
    from ..ros.image_codec import compressed_msg_to_rgb8, image_msg_to_array, to_rgb8
    from ..ros.point_cloud import read_cloud

    image_class = message_class(IMAGE)
    cloud_class = message_class(POINT_CLOUD2)
    info_class = message_class(CAMERA_INFO)

    # The input: ground truth by stamp, and one pair of camera infos.
    gt: dict[int, bytes] = {}
    infos: list[Any] = [None, None]
    pair_index: dict[int, int] = {}  # the number of each input pair, by its left stamp
    assert topics.depth_gt is not None and topics.depth_gt_type is not None
    with BagReader(summary.options.bag) as reader:
        for message in reader.messages([topics.depth_gt, topics.left_info, topics.right_info,
                                        topics.left]):
            if message.topic == topics.left:
                pair_index.setdefault(header_stamp_ns(message.data), len(pair_index))
            elif message.topic == topics.depth_gt:
                gt[header_stamp_ns(message.data)] = message.data
            elif infos[0] is None and message.topic == topics.left_info:
                infos[0] = deserialize_message(message.data, info_class)
            elif infos[1] is None and message.topic == topics.right_info:
                infos[1] = deserialize_message(message.data, info_class)
    calibration = calibration_from_camera_info(infos[0], infos[1])

    # The output: clouds, road poses and grids by stamp, then each depth in stamp order.
    clouds: dict[int, Any] = {}
    poses: dict[int, Any] = {}
    grids: dict[int, bytes] = {}
    depths: list[tuple[int, bytes]] = []
    with BagReader(out_dir / 'bag') as reader:
        wanted = [t for t in ('/depth', '/points2', '/road/pose', '/road/grid')
                  if t in reader.topics]
        for message in reader.messages(wanted):
            stamp = header_stamp_ns(message.data)
            if message.topic == '/points2':
                clouds[stamp] = read_cloud(deserialize_message(message.data, cloud_class))
            elif message.topic == '/road/pose':
                poses[stamp] = deserialize_message(message.data, message_class(POSE_STAMPED))
            elif message.topic == '/road/grid':
                grids[stamp] = message.data
            else:
                depths.append((stamp, message.data))
    depths.sort()
    # The road from the node's own topics when it publishes them; else the road stage is run
    # here on the depth it published, in order.
    road_run = None
    if grids:
        summary.road_source = "the node's road topics"
    else:
        from ..road import RoadEstimator

        road_run = RoadEstimator()
        summary.road_source = 'computed here from the recorded depth'
    road_values = _road_diagnostics(out_dir) if grids else {}
    with events.lock:
        arrivals = list(events.arrivals)
        published = dict(events.published_s)
    arrival_s = {stamp: s for s, topic, stamp, _ in arrivals if topic == '/depth'}
    shots = set(pick_snapshot_indices(len(depths)))
    snapshots = []
    records: list[FrameRecord] = []
    for index, (stamp, data) in enumerate(depths):
        depth = image_msg_to_array(deserialize_message(data, image_class)).astype(np.float32)
        valid = np.isfinite(depth)
        record = FrameRecord(index=pair_index.get(stamp, index), stamp_ns=stamp)
        record.depth_valid_percent = 100.0 * float(valid.mean())
        record.median_depth_m = float(np.median(depth[valid])) if valid.any() else math.nan
        if stamp in published and stamp in arrival_s:
            record.latency_ms = 1e3 * (arrival_s[stamp] - published[stamp])
        cloud = clouds.get(stamp)
        gt_depth = None
        if stamp in gt:
            gt_msg = deserialize_message(gt[stamp], message_class(topics.depth_gt_type))
            gt_depth = gt_depth_from_message(gt_msg, topics.depth_gt_type)
        if cloud is not None:
            xyz = np.stack([cloud['x'], cloud['y'], cloud['z']], axis=1).astype(np.float64)
            xyz = xyz[np.isfinite(xyz).all(axis=1) & (xyz[:, 2] > 0)]
            record.matches = int(xyz.shape[0])
            if gt_depth is not None:
                left_xy = np.stack([calibration.fx_px * xyz[:, 0] / xyz[:, 2] + calibration.cx_px,
                                    calibration.fy_px * xyz[:, 1] / xyz[:, 2] + calibration.cy_px],
                                   axis=1)
                record.accuracy = depth_accuracy(
                    left_xy, xyz[:, 2], depth, gt_depth,
                    focal_baseline_px_m=calibration.focal_baseline_px_m)
        grid_cells = None
        if road_run is not None:
            result = road_run.update(depth, calibration, stamp_ns=stamp)
            record.road = road_record(result)
            grid_cells = result.grid.cells
        else:
            record.road = road_record_from_messages(poses.get(stamp), road_values.get(stamp))
            if stamp in grids:
                grid_cells = _grid_cells(deserialize_message(grids[stamp],
                                                             message_class(OCCUPANCY_GRID)))
        if index in shots:
            snapshots.append(Snapshot(record.index, stamp, None, depth[::2, ::2],
                                      gt_depth[::2, ::2] if gt_depth is not None else None,
                                      grid_cells))
        records.append(record)
    _attach_diagnostics(summary, records, arrivals)
    _attach_left_images(summary, topics, snapshots, compressed_msg_to_rgb8, to_rgb8)
    summary.records = records
    depth_times = sorted(arrival_s.values())
    if len(depth_times) > 1 and depth_times[-1] > depth_times[0]:
        summary.output_rate_hz = (len(depth_times) - 1) / (depth_times[-1] - depth_times[0])
    _judge(summary)
    write_frames_csv(out_dir / 'frames.csv', records)
    if records:
        lines = summary.lines()[1:7]
        write_report(out_dir / 'report.png', records, snapshots,
                     title=f'farm_stereo_depth demo: {Path(summary.options.bag).name} through '
                           f'stereo_depth_node', lines=[line.strip() for line in lines])


def _road_diagnostics(out_dir: Path) -> dict[int, dict[str, str]]:
    """Read the values of the node's ``road`` task, by the stamp of the pair they came after."""
    from rclpy.serialization import deserialize_message

    values: dict[int, dict[str, str]] = {}
    cls = message_class(DIAGNOSTIC_ARRAY)
    with BagReader(out_dir / 'bag') as reader:
        last: int | None = None
        for message in reader.messages([t for t in ('/road/grid', '/diagnostics')
                                        if t in reader.topics]):
            if message.topic == '/road/grid':
                last = header_stamp_ns(message.data)
                continue
            array = deserialize_message(message.data, cls)
            for status in array.status:
                if str(status.name).endswith(': road') and last is not None:
                    values[last] = {str(kv.key): str(kv.value) for kv in status.values}
    return values


def _grid_cells(grid: Any) -> NDArray[np.int8]:
    return np.asarray(grid.data, np.int8).reshape(int(grid.info.height), int(grid.info.width))


def _attach_diagnostics(summary: DemoSummary, records: list[FrameRecord],
                        arrivals: list[tuple[float, str, int, bytes | None]]) -> None:
    """Give the node's feature and uniformity values to the pair they were reported for."""
    by_stamp = {r.stamp_ns: r for r in records}
    last_depth: int | None = None
    for _, topic, stamp, data in sorted(arrivals, key=lambda a: a[0]):
        if topic == '/depth':
            last_depth = stamp
            continue
        if topic != '/diagnostics' or data is None:
            continue
        depth_values = _diagnostic_values(data, 'depth')
        for task in ('input', 'output', 'processing', 'depth'):
            summary.node_counts.update(_diagnostic_values(data, task))
        summary.kernels = summary.node_counts.get('Kernels', summary.kernels)
        uniformity = _number(depth_values.get('Uniformity (%)'))
        if math.isfinite(uniformity):
            summary.node_uniformity_percent.append(uniformity)
        record = by_stamp.get(last_depth) if last_depth is not None else None
        matches = _number(depth_values.get('Matches'))
        if record is not None and record.matches is not None and matches == record.matches:
            record.uniformity_left_percent = uniformity
            record.left_features = int(_number(depth_values.get('Feature points left')))
            record.right_features = int(_number(depth_values.get('Feature points right')))
            record.initial_matches = int(_number(depth_values.get('Initial matches')))


def _attach_left_images(summary: DemoSummary, topics: InputTopics, snapshots: list[Snapshot],
                        decode_compressed: Any, decode_raw: Any) -> None:
    from rclpy.serialization import deserialize_message

    wanted = {s.stamp_ns: i for i, s in enumerate(snapshots)}
    if not wanted:
        return
    cls = message_class(topics.left_type)
    with BagReader(summary.options.bag) as reader:
        for message in reader.messages([topics.left]):
            stamp = header_stamp_ns(message.data)
            if stamp in wanted:
                msg = deserialize_message(message.data, cls)
                rgb = (decode_compressed(msg) if topics.left_type.endswith('CompressedImage')
                       else decode_raw(msg))
                i = wanted[stamp]
                shot = snapshots[i]
                snapshots[i] = Snapshot(shot.index, shot.stamp_ns, rgb[::2, ::2], shot.depth_m,
                                        shot.gt_depth_m, shot.grid)


def _judge(summary: DemoSummary) -> None:
    options = summary.options
    stats = summarize(summary.records)
    if not summary.records:
        summary.failures.append(f'the node published no depth image (see '
                                f'{options.out_dir / "node.log"})')
        return
    processed = _number(summary.node_counts.get('Pairs processed'))
    if summary.pairs_in and not (100.0 * processed / summary.pairs_in
                                 >= options.min_processed_percent):
        summary.failures.append(
            f'the node processed {processed:.0f} of {summary.pairs_in} pairs published, fewer '
            f'than {options.min_processed_percent:g}% (see {options.out_dir / "node.log"})')
    if not stats['gt_pairs']:
        summary.failures.append('no output pair had ground truth to compare with')
        return
    accuracy = stats['match_accuracy_median_percent']
    if not accuracy >= options.min_match_accuracy_percent:
        summary.failures.append(f'median matching accuracy {accuracy:.1f}% is below '
                                f'{options.min_match_accuracy_percent:g}%')
    error = stats['depth_abs_error_median_percent']
    if not error <= options.max_depth_error_percent:
        summary.failures.append(f'median |depth error| of the matches {error:.2f}% is above '
                                f'{options.max_depth_error_percent:g}%')

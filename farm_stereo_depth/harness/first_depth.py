"""A node's first seconds: how soon the first depth comes, and what the kernels' loading costs.

Starts the node's console script as ``ros2 run`` does and, from the moment it is started,
publishes 640x480 pairs with their CameraInfo at ``rate_hz`` for ``duration_s``. Reports:

- the time from the start of the process to the first depth received, and to the moment the
  probe's depth subscription saw the node's publisher (the node up, and the two processes'
  DDS discovery done: with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` that often waits for the
  probe's next participant announcement, up to Fast DDS's 3 s period);
- when the compiled kernels took over (the node's log line), and how;
- pairs published, received and processed by the node, and the depth images received.

``--cold`` gives the node an empty numba cache, as a new install whose kernels were not
compiled at install time (a wheel, a copy to another CPU): the node then answers on the numpy
references while it compiles in the background.

``python -m farm_stereo_depth.harness.first_depth [--cold]`` prints the figures the README's
"Compiled kernels" quotes.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os
from pathlib import Path
import random
import re
import signal
import sys
import tempfile
import time
import uuid

__all__ = ['main', 'run_first_depth']

_FRAME = 'stereo_left_optical_frame'


def run_first_depth(*, cold: bool, rate_hz: float = 10.0, duration_s: float = 20.0,
                    width: int = 640, height: int = 480) -> dict[str, float | str]:
    """Start a node, feed it from its first moment; return the figures (see the module)."""
    from .node_probe import NodeProbe, start_node, stop_node
    from .stereo_feed import camera_info_pair, flat_scene

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
    scene = flat_scene(width, height, disparity_px=20, fx_px=700.0 * width / 640.0, seed=4)
    infos = camera_info_pair(scene, _FRAME)
    namespace = f'/first{uuid.uuid4().hex[:8]}'
    hardware_id = f'first_{uuid.uuid4().hex[:8]}'
    with tempfile.TemporaryDirectory(prefix='first_depth_') as tmp:
        env = dict(os.environ)
        if cold:
            env['NUMBA_CACHE_DIR'] = str(Path(tmp) / 'numba')
        start = time.monotonic()
        node = start_node(namespace, Path(tmp) / 'node.log', [
            f'hardware_id:={hardware_id}', 'expected_rate_hz:=0.0',
            'diagnostics_period_s:=0.5'], env=env)
        probe = NodeProbe(namespace, hardware_id)
        probe.feeder.pair_infos = infos
        first_depth_s = float('nan')
        seen_s = float('nan')
        depth_topic = f'{namespace}/depth'
        sent = 0
        try:
            period = 1.0 / rate_hz
            next_s = time.monotonic()
            while time.monotonic() - start < duration_s:
                now = time.monotonic()
                if now >= next_s:
                    stamp = probe.now_ns()
                    probe.feeder.publish_pair(
                        probe.feeder.image_msg(scene.left_rgb, stamp, _FRAME),
                        probe.feeder.image_msg(scene.right_rgb, stamp, _FRAME))
                    sent += 1
                    next_s += period
                probe.spin_for(max(0.0, min(next_s - time.monotonic(), 0.02)))
                if seen_s != seen_s and probe.feeder.count_publishers(depth_topic):
                    seen_s = time.monotonic() - start
                if first_depth_s != first_depth_s and probe.output_counts['depth']:
                    first_depth_s = time.monotonic() - start
            probe.spin_for(2.0)
            counts = probe.status('output')
            inputs = probe.status('input')
        finally:
            probe.close()
            code = stop_node(node, signal.SIGINT, timeout_s=20.0)
        log = node.log_path.read_text(errors='replace')
    swapped = re.search(r'compiled kernels in use: (.*?); (\d+) pairs ran on numpy', log)
    return {
        'kernel cache': 'empty (cold)' if cold else 'as installed',
        'discovery range': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET'),
        "node's depth publisher seen after start (s)": seen_s,
        'first depth after start (s)': first_depth_s,
        'kernels': swapped.group(1) if swapped else 'not in use yet (still loading)',
        'pairs on numpy before the kernels': float(swapped.group(2)) if swapped else
        float('nan'),
        'pairs published': float(sent),
        'pairs received by the node': float(inputs[2]['Pairs received']) if inputs else
        float('nan'),
        'pairs processed': float(counts[2]['Pairs processed']) if counts else float('nan'),
        'depth received': float(probe.output_counts['depth']),
        'node exit code': float(code) if code is not None else float('nan'),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Print the figures of one start."""
    parser = argparse.ArgumentParser(prog='python -m farm_stereo_depth.harness.first_depth',
                                     description="A node's first seconds after it starts.")
    parser.add_argument('--cold', action='store_true', help='an empty kernel cache')
    parser.add_argument('--rate', type=float, default=10.0, help='pairs per second (10)')
    parser.add_argument('--duration', type=float, default=20.0, help='seconds of feeding (20)')
    args = parser.parse_args(argv)
    figures = run_first_depth(cold=args.cold, rate_hz=args.rate, duration_s=args.duration)
    width = max(len(k) for k in figures)
    for key, value in figures.items():
        text = f'{value:.2f}' if isinstance(value, float) else value
        print(f'{key:<{width}}  {text}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

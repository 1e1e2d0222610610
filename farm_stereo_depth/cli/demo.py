"""``farm-stereo demo``: the sample bag replayed into stereo_depth_node, recorded and measured."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
from typing import Any

__all__ = ['register', 'run']


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'expected a positive number, got {text}')
    return value


def register(subparsers: Any) -> None:
    """Add ``demo`` to the ``farm-stereo`` parser."""
    parser = subparsers.add_parser(
        'demo', help='replay the sample bag into stereo_depth_node and measure what comes out',
        description='Start stereo_depth_node as its own process, replay the sample bag '
                    '(bags/farm_drive) into it over ROS 2, record what it publishes into '
                    'OUT/bag (MCAP), write OUT/frames.csv and OUT/report.png, and print pairs '
                    'in and out, output rate, latency, uniformity, matches and depth accuracy '
                    "against the bag's ground truth. Exits 1 if the node published nothing or "
                    'the accuracy is far off. Uses ROS_DOMAIN_ID if set, else a random one.')
    parser.add_argument('--out', type=Path, default=Path('out') / 'demo',
                        help='output folder, replaced (default: out/demo)')
    parser.add_argument('--bag', type=Path, default=None,
                        help='bag to replay (default: the sample bags/farm_drive)')
    parser.add_argument('--rate', type=_positive_float, default=1.0,
                        help='replay speed (default: 1)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help="the node's parameters (default: config/stereo_depth.yaml)")
    parser.add_argument('--method', default=None,
                        help='matching method of the node (improved, paper, sift, sgbm)')
    parser.add_argument('--wall-time', action='store_true',
                        help="run the node on wall time instead of the bag's /clock")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo; return 0 when it passed, 1 otherwise."""
    from rclpy.executors import ExternalShutdownException

    from ..bag.demo import DemoOptions, default_sample_bag, run_demo
    from ..bag.errors import BagError

    bag = args.bag if args.bag is not None else default_sample_bag()
    if args.params_file is not None and not args.params_file.is_file():
        print(f'farm-stereo demo: error: {args.params_file}: no such parameters file',
              file=sys.stderr)
        return 1
    options = DemoOptions(bag=bag, out_dir=args.out, rate=args.rate,
                          params_file=args.params_file, method=args.method,
                          sim_time=not args.wall_time)
    try:
        summary = run_demo(options, log=lambda line: print(f'demo: {line}', file=sys.stderr))
    except BagError as exc:
        print(f'farm-stereo demo: error: {exc}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        print('farm-stereo demo: interrupted; the node was stopped', file=sys.stderr)
        return 130
    print('\n'.join(summary.lines()))
    return 0 if summary.ok else 1

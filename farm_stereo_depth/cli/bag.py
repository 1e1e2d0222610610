"""``farm-stereo bag``: rosbag2 bags without ``ros2 bag``: info, play, process, from-images."""

from __future__ import annotations

import argparse
import datetime
import math
from pathlib import Path
import sys
from typing import Any

__all__ = ['register', 'run']

_PROG = 'farm-stereo bag'


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'expected a positive number, got {text}')
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f'expected zero or a positive number, got {text}')
    return value


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number, got {text!r}') from None
    if not 1 <= value <= 64:
        raise argparse.ArgumentTypeError(f'expected 1 to 64 workers, got {value}')
    return value


def register(subparsers: Any) -> None:
    """Add ``bag`` and its subcommands to the ``farm-stereo`` parser."""
    parser = subparsers.add_parser(
        'bag', help='rosbag2 bags without ros2 bag: info, play, process, from-images',
        description='Read, replay, process and make rosbag2 bags (MCAP or sqlite3) with the '
                    'rosbags library, without ros2 bag.')
    commands = parser.add_subparsers(dest='bag_command', required=True, metavar='SUBCOMMAND')

    info = commands.add_parser('info', help='topics, types, counts and duration of a bag',
                               description='Print the topics, types, message counts, rates, '
                                           'QoS and duration of a bag.')
    info.add_argument('bag', type=Path, help='bag directory, or an .mcap or .db3 file')
    info.set_defaults(func=run)

    play = commands.add_parser(
        'play', help='publish a bag through rclpy with its recorded timing',
        description='Publish the messages of a bag as their recorded bytes, with their recorded '
                    'timing scaled by --rate and the QoS the bag recorded (reliable by '
                    'default). Ctrl-C stops.')
    play.add_argument('bag', type=Path, help='bag directory, or an .mcap or .db3 file')
    play.add_argument('--rate', type=_positive_float, default=1.0,
                      help='playback speed, 1 = as recorded (default: 1)')
    play.add_argument('--loop', action='store_true', help='play again from the start, forever')
    play.add_argument('--topics', nargs='+', metavar='TOPIC',
                      help='publish only these topics (default: all)')
    play.add_argument('--clock', type=_positive_float, nargs='?', const=40.0, default=None,
                      metavar='HZ', help='publish /clock (rosgraph_msgs/Clock) at HZ '
                                         '(default when given: 40 Hz) for use_sim_time nodes')
    play.add_argument('--start-offset', type=_non_negative_float, default=0.0, metavar='S',
                      help='start S seconds into the bag (default: 0)')
    play.add_argument('--wait-for-subscribers', type=_non_negative_float, default=0.0,
                      metavar='S', help='wait up to S seconds for a subscriber on every topic '
                                        'before playing (default: 0)')
    play.set_defaults(func=run)

    process = commands.add_parser(
        'process', help='run the pipeline on every pair of a bag: output bag, frames.csv, report',
        description='Pair the left and right images (raw or compressed) of a bag by stamp, run '
                    'the pipeline and the road stage on each pair as fast as the machine allows '
                    'and write OUT/bag (MCAP: depth, points2, disparity, road/pose, road/grid, '
                    'road/obstacles, road/markers, /diagnostics), OUT/frames.csv and '
                    'OUT/report.png. Accuracy is measured when the bag has ground-truth depth '
                    '(left/depth_gt).')
    process.add_argument('bag', type=Path, help='input bag directory, or an .mcap or .db3 file')
    process.add_argument('--out', type=Path, required=True, help='output folder')
    process.add_argument('--method', help='matching method (improved, paper, sift, sgbm)')
    process.add_argument('--params', type=Path, metavar='FILE.yaml',
                         help='pipeline and road stage parameters: a flat YAML mapping or a '
                              'ROS 2 parameters file such as config/stereo_depth.yaml '
                              '(road: false turns the road stage off)')
    process.add_argument('--road-frame', default='road', metavar='FRAME',
                         help='frame_id of road/grid (default: road)')
    process.add_argument('--workers', type=_workers, default=1,
                         help='processes running the pipeline (default: 1)')
    process.add_argument('--sync-tolerance', type=_non_negative_float, default=0.0, metavar='S',
                         help='pair stamps that differ by at most S seconds (default: 0, '
                              'exact stamps)')
    process.add_argument('--namespace', default='',
                         help='namespace of the input topics (default: found in the bag)')
    process.add_argument('--depth-gt-topic', default=None, metavar='TOPIC',
                         help='ground-truth depth topic, raw or /compressed; named here, it '
                              'must be in the bag (default: left/depth_gt, used when there)')
    process.add_argument('--no-ground-truth', action='store_true',
                         help='do not measure accuracy even if the bag has ground truth')
    process.add_argument('--overwrite', action='store_true',
                         help='replace an earlier result in OUT')
    process.add_argument('--no-report', action='store_true', help='do not draw report.png')
    process.add_argument('--compression', choices=('zstd', 'none'), default='zstd',
                         help='chunk compression of the output MCAP (default: zstd, as ros2 bag '
                              'record with the zstd_fast preset)')
    process.set_defaults(func=run)

    images = commands.add_parser(
        'from-images', help='turn folders of left/right images into a bag',
        description='Write a bag of left/right image pairs (files pair by name, or by the last '
                    'number in the name) with CameraInfo from camera_info YAML files, stamped '
                    'at --rate.')
    images.add_argument('left_dir', type=Path, help='folder of rectified left images')
    images.add_argument('right_dir', type=Path, help='folder of rectified right images')
    images.add_argument('--left-info', type=Path, required=True, metavar='left.yaml',
                        help='camera_info YAML of the rectified left camera')
    images.add_argument('--right-info', type=Path, required=True, metavar='right.yaml',
                        help='camera_info YAML of the rectified right camera')
    images.add_argument('--rate', type=_positive_float, required=True, metavar='HZ',
                        help='frame rate of the pairs')
    images.add_argument('--out', type=Path, required=True, metavar='BAG',
                        help='bag directory to create')
    images.add_argument('--transport', choices=('compressed', 'raw'), default='compressed',
                        help='CompressedImage on .../image_rect/compressed (default) or Image '
                             'on .../image_rect')
    images.add_argument('--start-time', type=_non_negative_float, default=None, metavar='S',
                        help='stamp of the first pair, s since the epoch (default: a fixed '
                             '1700000000, so that a folder always makes the same bag)')
    images.add_argument('--namespace', default='', help='prefix of every topic')
    images.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default: mcap)')
    images.set_defaults(func=run)


def _error(command: str, message: str) -> int:
    print(f'{_PROG} {command}: error: {message}', file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    """Run ``farm-stereo bag <subcommand>``; return the exit code."""
    from ..bag.errors import BagError

    command = args.bag_command
    handlers = {'info': _info, 'play': _play, 'process': _process,
                'from-images': _from_images}
    try:
        return handlers[command](args)
    except BagError as exc:
        return _error(command, str(exc))


def _stamp_text(stamp_ns: int) -> str:
    when = datetime.datetime.fromtimestamp(stamp_ns / 1e9, tz=datetime.timezone.utc)
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return f'{sec}.{nsec:09d} ({when:%Y-%m-%d %H:%M:%S} UTC)'


def _qos_text(offered: Any) -> str:
    if not offered:
        return 'QoS not recorded'
    first = offered[0]
    return (f'{first.reliability.name.lower()}, {first.durability.name.lower()}, '
            f'depth {first.depth}' + (f' (+{len(offered) - 1} more)' if len(offered) > 1 else ''))


def _info(args: argparse.Namespace) -> int:
    from ..bag.reader import BagReader

    with BagReader(args.bag) as bag:
        size = sum(f.stat().st_size for f in bag.files)
        duration_s = bag.duration_ns / 1e9
        lines = [
            f'path:       {bag.path}',
            f'storage:    {bag.storage} ({len(bag.files)} file(s), {size / 1e6:.1f} MB)',
            f'duration:   {duration_s:.3f} s',
        ]
        if bag.message_count:
            lines += [f'start:      {_stamp_text(bag.start_ns)}',
                      f'end:        {_stamp_text(bag.end_ns)}']
        lines.append(f'messages:   {bag.message_count}')
        if bag.ros_distro and bag.ros_distro != 'rosbags':  # rosbags writes its own name there
            lines.append(f'ros distro: {bag.ros_distro}')
        if bag.damaged:
            lines.append(f'damaged:    {bag.damaged}; counts are of the messages before the '
                         f'fault')
        damaged = bag.damaged
        lines.append(f'topics:     {len(bag.topics)}')
        width = max((len(t) for t in bag.topics), default=0)
        type_width = max((len(t.msgtype) for t in bag.topics.values()), default=0)
        for name in sorted(bag.topics):
            topic = bag.topics[name]
            rate = (f'{(topic.message_count - 1) / duration_s:6.2f} Hz'
                    if duration_s > 0 and topic.message_count > 1 else '     - Hz')
            lines.append(f'  {name:<{width}}  {topic.msgtype:<{type_width}}  '
                         f'{topic.message_count:6d} msgs  {rate}  {_qos_text(topic.offered_qos)}')
    print('\n'.join(lines))
    if damaged:
        return _error('info', f'{args.bag} is damaged: {damaged}')
    return 0


def _play(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from ..bag.player import BagPlayer, PlayOptions
    from ..ros.dds_profile import use_in_this_process

    use_in_this_process()  # full-size images reach every subscriber (README: stock ROS 2)
    options = PlayOptions(rate=args.rate, loop=args.loop,
                          topics=tuple(args.topics) if args.topics else None,
                          clock_hz=args.clock, start_offset_s=args.start_offset,
                          wait_for_subscribers_s=args.wait_for_subscribers)
    rclpy.init()
    node = None
    player = None
    try:
        node = rclpy.create_node('farm_stereo_bag_player')
        player = BagPlayer(node, args.bag, options)
        summary = player.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        print('bag play: interrupted', file=sys.stderr)
        return 130
    except RuntimeError:
        # A Ctrl-C shuts the context down (rclpy's handler) under whatever this process does
        # with it then: creating the node or a publisher fails with an RCLError.
        if rclpy.ok():
            raise
        print('bag play: interrupted', file=sys.stderr)
        return 130
    finally:
        if player is not None:
            player.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    counts = ', '.join(f'{t} {n}' for t, n in summary.published.items())
    print(f'bag play: published {summary.total} messages in {summary.wall_s:.1f} s '
          f'({summary.loops} pass(es)): {counts}')
    return 0


def _process(args: argparse.Namespace) -> int:
    from ..bag.inputs import load_pipeline_params, load_road_params
    from ..bag.process import ProcessOptions, process_bag

    if args.no_ground_truth and args.depth_gt_topic is not None:
        return _error('process', '--depth-gt-topic and --no-ground-truth contradict each other')
    # A ROS parameters file holds the node's parameters too: they are expected there, and
    # not used here without a word (unknown keys are refused).
    params, _ = load_pipeline_params(args.params, method=args.method)
    road_params = load_road_params(args.params)
    gt_topic = args.depth_gt_topic if args.depth_gt_topic is not None else 'left/depth_gt'
    options = ProcessOptions(
        params=params, workers=args.workers, sync_tolerance_s=args.sync_tolerance,
        namespace=args.namespace, depth_gt_topic=None if args.no_ground_truth else gt_topic,
        require_depth_gt=args.depth_gt_topic is not None, overwrite=args.overwrite,
        report=not args.no_report, compression=args.compression, road_params=road_params,
        road_frame=args.road_frame)
    summary = process_bag(args.bag, args.out, options)
    print('\n'.join(summary.lines()))
    if summary.interrupted:
        return 143 if summary.interrupted_by == 'SIGTERM' else 130  # 128 + the signal
    if summary.fault:
        return _error('process', summary.fault)
    return 0


def _from_images(args: argparse.Namespace) -> int:
    from ..bag.from_images import DEFAULT_START_S, images_to_bag

    summary = images_to_bag(
        args.left_dir, args.right_dir, left_info=args.left_info, right_info=args.right_info,
        rate_hz=args.rate, out=args.out, transport=args.transport,
        start_s=DEFAULT_START_S if args.start_time is None else args.start_time,
        namespace=args.namespace, storage=args.storage)
    print(f'bag from-images: wrote {summary.bag}: {summary.pairs} pairs of '
          f'{summary.width_px}x{summary.height_px} px ({summary.transport}), '
          f'{summary.duration_s:.1f} s')
    return 0

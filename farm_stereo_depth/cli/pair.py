"""``farm-stereo pair``: depth of one rectified image pair, without ROS.

Writes into the output directory: matches.csv, depth.npy, depth.png, matches.png, features.png
and summary.json, and the road stage's road.json (pose, profile, ramp, obstacles) and road.png
(the obstacles on the left image, the grid from above) unless the parameters turn it off
(``road: false``). Everything is computed before anything is written, so a failure leaves no
partial output.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any

__all__ = ['register', 'run']


def register(subparsers: Any) -> None:
    """Add the ``pair`` subcommand."""
    parser = subparsers.add_parser(
        'pair', help='depth of one rectified pair to files',
        description='Run the depth pipeline and the road stage on one rectified left/right '
                    'pair and write matches.csv, depth.npy, depth.png, matches.png, '
                    'features.png, summary.json, road.json and road.png.')
    parser.add_argument('left', help='left image (PNG, JPEG, ...)')
    parser.add_argument('right', help='right image')
    parser.add_argument('--fx', type=float, required=True, help='focal length x, px')
    parser.add_argument('--fy', type=float, default=None, help='focal length y, px (default fx)')
    parser.add_argument('--cx', type=float, required=True, help='principal point x, px')
    parser.add_argument('--cy', type=float, required=True, help='principal point y, px')
    parser.add_argument('--baseline-m', type=float, required=True, help='baseline, m')
    add_pipeline_arguments(parser)
    parser.add_argument('--repeat', type=int, default=1, metavar='N',
                        help='run the pipeline N times and report the median time of each '
                             'stage (default 1)')
    parser.add_argument('--out', required=True, help='output directory')
    parser.set_defaults(func=run)


def add_pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options every command that runs the pipeline shares."""
    from farm_stereo_depth.pipeline.params import METHODS

    parser.add_argument('--method', choices=METHODS, default=None,
                        help='matching method (default: improved, or the params file)')
    parser.add_argument('--params', default=None, metavar='FILE.yaml',
                        help='pipeline (and road stage) parameters: a mapping or a ROS 2 '
                             'parameters file')
    parser.add_argument('--min-depth-m', type=float, default=None, help='nearest depth kept, m')
    parser.add_argument('--max-depth-m', type=float, default=None, help='farthest depth kept, m')


def pipeline_params_from_args(args: argparse.Namespace) -> Any:
    """Pipeline parameters from ``--params``, then ``--method`` and the depth range on top."""
    from farm_stereo_depth.params_file import load_pipeline_params
    from farm_stereo_depth.pipeline import PipelineParams

    params = PipelineParams.for_method(args.method) if args.method else PipelineParams()
    if args.params:
        # The node's parameters of a ROS parameters file are expected there and not used here;
        # unknown keys are refused.
        params, _ = load_pipeline_params(args.params, base=params)
    changes: dict[str, Any] = {}
    if args.method:
        changes['method'] = args.method
    if args.min_depth_m is not None:
        changes['min_depth_m'] = args.min_depth_m
    if args.max_depth_m is not None:
        changes['max_depth_m'] = args.max_depth_m
    return params.with_changes(**changes) if changes else params


def _read_rgb(path: str) -> Any:
    import cv2

    if not Path(path).is_file():
        msg = f'no such image file: {path}'
        raise FileNotFoundError(msg)
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        msg = f'cannot read {path} as an image'
        raise ValueError(msg)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def run(args: argparse.Namespace) -> int:
    """Run the pipeline on one pair and write its outputs; return the exit code."""
    import json
    import math
    import time

    import cv2
    import numpy as np

    from farm_stereo_depth.hints import baseline_hint, swapped_sides_hint
    from farm_stereo_depth.params_file import load_road_params
    from farm_stereo_depth.pipeline import Calibration, PipelineError, StereoPipeline
    from farm_stereo_depth.pipeline.warmup import warm_up
    from farm_stereo_depth.road import RoadError, estimate_road
    from farm_stereo_depth.road.export import road_dict
    from farm_stereo_depth.road.pictures import road_picture
    from farm_stereo_depth.visualization import colorize_depth, draw_features, draw_matches

    if args.repeat < 1:
        print(f'farm-stereo pair: error: --repeat must be at least 1, got {args.repeat}',
              file=sys.stderr)
        return 2
    try:
        calibration = Calibration(fx_px=args.fx, fy_px=args.fy if args.fy is not None else args.fx,
                                  cx_px=args.cx, cy_px=args.cy, baseline_m=args.baseline_m)
        params = pipeline_params_from_args(args)
        road_params = load_road_params(args.params)
        left = _read_rgb(args.left)
        right = _read_rgb(args.right)
        for hint in (baseline_hint(args.baseline_m),):
            if hint:
                print(f'farm-stereo pair: warning: {hint}', file=sys.stderr)
        # The kernels are loaded (or compiled, on a first run) before the timed runs.
        warmup_ms = 1e3 * warm_up(params)
        with StereoPipeline(params) as pipeline:
            runs = [pipeline.process(left, right, calibration) for _ in range(args.repeat)]
            result = runs[0]
            swapped = swapped_sides_hint(result, lambda: pipeline.process(
                right, left, calibration))
        road = None
        road_ms = math.nan
        if road_params.road:
            road_times = []
            for _ in range(args.repeat):
                started = time.perf_counter()
                road = estimate_road(result.depth_m, calibration, road_params,
                                     images=(left, right), matches=(
                                         result.matches.left_xy, result.matches.depth_m))
                road_times.append(1e3 * (time.perf_counter() - started))
            road_ms = float(np.median(road_times))
    except (PipelineError, RoadError, OSError, ValueError) as error:
        print(f'farm-stereo pair: error: {error}', file=sys.stderr)
        return 2
    if swapped:
        print(f'farm-stereo pair: warning: {swapped}', file=sys.stderr)
    timings_ms = {stage: float(np.median([r.timings_ms.get(stage, np.nan) for r in runs]))
                  for stage in result.timings_ms}

    m = result.matches
    rows = ['xl,yl,xr,yr,disparity_px,depth_m,confidence']
    for i in range(m.count):
        rows.append(f'{m.left_xy[i, 0]:.0f},{m.left_xy[i, 1]:.0f},{m.right_xy[i, 0]:.3f},'
                    f'{m.right_xy[i, 1]:.0f},{m.disparity_px[i]:.3f},{m.depth_m[i]:.4f},'
                    f'{m.confidence[i]:.3f}')
    summary = {
        'method': result.method,
        'parameters': params.to_dict(),
        'calibration': {'fx_px': calibration.fx_px, 'fy_px': calibration.fy_px,
                        'cx_px': calibration.cx_px, 'cy_px': calibration.cy_px,
                        'baseline_m': calibration.baseline_m},
        'image_size': list(result.image_size),
        'features_left': int(result.left_points.shape[0]),
        'features_right': int(result.right_points.shape[0]),
        'canny_high_threshold': result.canny_high_threshold,
        'initial_matches': result.initial_match_count,
        'matches': m.count,
        'energy_kept_ratio': result.energy_kept_ratio,
        'uniformity_percent': {'left': result.uniformity_left.percent,
                               'right': result.uniformity_right.percent},
        'block_counts': {'left': result.uniformity_left.block_counts.tolist(),
                         'right': result.uniformity_right.block_counts.tolist()},
        'dense_density': float(np.isfinite(result.depth_m).mean()),
        'warmup_ms': warmup_ms,
        'runs': args.repeat,
        'timings_ms': timings_ms,
        'road_ms': road_ms if math.isfinite(road_ms) else None,
    }

    def png(image: Any) -> bytes:
        ok, data = cv2.imencode('.png', cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        if not ok:
            raise ValueError('PNG encoding failed')
        return bytes(data.tobytes())

    files: dict[str, bytes] = {
        'matches.csv': ('\n'.join(rows) + '\n').encode(),
        'depth.png': png(colorize_depth(result.depth_m)),
        'matches.png': png(draw_matches(left, right, m)),
        'features.png': png(draw_features(left, result.left_points, result.uniformity_left)),
        'summary.json': (json.dumps(summary, indent=2, allow_nan=True) + '\n').encode(),
    }
    if road is not None:
        road_json = {'parameters': road_params.to_dict(), **road_dict(road)}
        files['road.json'] = (json.dumps(road_json, indent=2, allow_nan=False) + '\n').encode()
        files['road.png'] = png(road_picture(left, road))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        np.save(out / 'depth.npy', result.depth_m)
        for name, data in files.items():
            (out / name).write_bytes(data)
    except OSError as error:
        print(f'farm-stereo pair: error: cannot write to {out}: {error}', file=sys.stderr)
        return 2
    road_line = ''
    if road is not None and road.pose is not None:
        road_line = (f'; road: pitch {road.pose.pitch_deg:.2f} deg, roll '
                     f'{road.pose.roll_deg:.2f} deg, height {road.pose.camera_height_m:.3f} m, '
                     f'{len(road.obstacles)} obstacles, {road_ms:.1f} ms')
    elif road is not None:
        road_line = f'; road fit lost: {road.lost_reason}'
    timed = f'median of {args.repeat} runs ' if args.repeat > 1 else ''
    print(f'{result.method}: {m.count} matches from {result.left_points.shape[0]} left points, '
          f'uniformity {result.uniformity_left.percent:.1f}%, {timed}'
          f'{timings_ms["total"]:.1f} ms (kernel warm-up {warmup_ms:.0f} ms before, not '
          f'counted){road_line}; wrote {out}')
    return 0

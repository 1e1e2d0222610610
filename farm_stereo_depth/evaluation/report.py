"""Writing an evaluation: results.md (the paper's tables) and results.json (every record)."""

from __future__ import annotations

from collections.abc import Sequence
import json
import math
from pathlib import Path
import platform
from typing import Any

import numpy as np

from .errors import EvaluationError
from .metrics import ACCURACY_THRESHOLDS_PX, error_by_distance
from .road import road_markdown, road_targets, summarize_road
from .runner import EvaluationRun, MethodRecord
from .suite import OBSTACLE_SCENE_TYPES
from .tables import (
    PAPER_FIGURES,
    Summary,
    as_json,
    by_condition,
    dense_targets,
    summarize,
    targets,
    weather_order,
)

__all__ = ['DISTANCE_EDGES_M', 'markdown_report', 'write_report']

#: Bins of true depth for the error-against-distance table and figure.
DISTANCE_EDGES_M = (1.0, 2.5, 4.0, 6.0, 8.0, 10.0, 15.0, 20.0, 30.0, 60.0)


def _pct(share: float, digits: int = 2) -> str:
    return f'{100.0 * share:.{digits}f}' if math.isfinite(share) else 'n/a'


def _num(value: float, digits: int = 0) -> str:
    return f'{value:.{digits}f}' if math.isfinite(value) else 'n/a'


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return [*lines, '']


def _table2(summaries: Sequence[Summary]) -> list[str]:
    header = ['method', 'pairs', 'features L', 'features R', 'uniformity L %',
              'uniformity R %', 'matched-point uniformity %', 'time ms', 'initial matches',
              'matches', 'acc 0.5 px %', 'acc 1 px %', 'acc 2 px %', 'depth within 2 % (<=10 m)']
    rows = [[s.method, str(s.scenes), _num(s.features_left), _num(s.features_right),
             _num(s.uniformity_left, 1), _num(s.uniformity_right, 1),
             _num(s.match_uniformity, 1), _num(s.time_ms), _num(s.initial_matches),
             _num(s.matches), *(_pct(s.accuracy.get(t, math.nan)) for t in
                                ACCURACY_THRESHOLDS_PX), _pct(s.depth_within_2pct)]
            for s in summaries]
    return _table(header, rows)


def _dense(summaries: Sequence[Summary]) -> list[str]:
    header = ['method', 'road: density %', 'road: > 1 px %', 'road: > 2 px %',
              'road: median depth error %', 'all: density %', 'all: > 1 px %', 'all: > 2 px %']
    rows = [[s.method, _pct(s.dense_road_density, 1), _pct(s.dense_road_bad_1px),
             _pct(s.dense_road_bad_2px), _pct(s.dense_road_median_relative),
             _pct(s.dense_all_density, 1), _pct(s.dense_all_bad_1px),
             _pct(s.dense_all_bad_2px)] for s in summaries]
    return _table(header, rows)


def _dense_every(summaries: Sequence[Summary]) -> list[str]:
    header = ['method', 'all: density %', 'all: > 1 px %', 'all: > 2 px %',
              'non-occluded: density %', 'non-occluded: > 1 px %', 'non-occluded: > 2 px %',
              'near discontinuities: density %', 'near disc.: > 1 px %', 'near disc.: > 2 px %']
    rows = [[s.method, _pct(s.dense_gt_density, 1), _pct(s.dense_gt_bad_1px),
             _pct(s.dense_gt_bad_2px), _pct(s.dense_visible_density, 1),
             _pct(s.dense_visible_bad_1px), _pct(s.dense_visible_bad_2px),
             _pct(s.dense_edges_density, 1), _pct(s.dense_edges_bad_1px),
             _pct(s.dense_edges_bad_2px)] for s in summaries]
    return _table(header, rows)


_DENSE_EVERY_TEXT = (
    'Dense maps over every pixel with ground truth (all), over those the right camera sees '
    "too (non-occluded, by the scene's occlusion mask), and over those within 10 px of a "
    'depth discontinuity (a disparity step of more than 1 px between 4-neighbours). Density: '
    'share of those pixels the map fills; > 1 px, > 2 px: share of the filled ones off by '
    'more:')


def _obstacle_rows(summaries: Sequence[Summary]) -> list[str]:
    header = ['method', 'matches within 1 px %', 'within 1 px, 1 px of position %',
              'on obstacles: within 1 px %',
              'near discontinuities: within 1 px %', 'kept matches on occluded pixels %',
              'obstacle pixels: density %', 'obstacle pixels: > 1 px %',
              'obstacle pixels: > 2 px %']
    rows = [[s.method, _pct(s.accuracy.get(1.0, math.nan)), _pct(s.placed_accuracy),
             _pct(s.obstacle_accuracy),
             _pct(s.edge_accuracy), _pct(s.matches_occluded), _pct(s.dense_obstacles_density, 1),
             _pct(s.dense_obstacles_bad_1px), _pct(s.dense_obstacles_bad_2px)]
            for s in summaries]
    return _table(header, rows)


def _by_type(records: Sequence[MethodRecord], methods: Sequence[str]) -> list[str]:
    header = ['scene type', 'pairs']
    for method in methods:
        header += [f'{method} non-occl. density / > 1 px %', f'{method} near disc. > 2 px %']
    tables = {m: by_condition(records, m, lambda r: r.scene_type) for m in methods}
    rows = []
    for name, _, _ in OBSTACLE_SCENE_TYPES:
        if name not in tables[methods[0]]:
            continue
        row = [name, str(tables[methods[0]][name].scenes)]
        for method in methods:
            s = tables[method][name]
            row += [f'{_pct(s.dense_visible_density, 1)} / {_pct(s.dense_visible_bad_1px)}',
                    _pct(s.dense_edges_bad_2px)]
        rows.append(row)
    return _table(header, rows)


def _table3(records: Sequence[MethodRecord], methods: Sequence[str]) -> list[str]:
    scene = records[0].scene
    first = {r.method: r for r in records if r.scene == scene}
    lines = [f"Ten marked road points of `{scene}` (the paper's Table 3 used one pair): true "
             'depth, recovered depth (the dense map at the point, else the median of the '
             'matches within 6 px) and the error.', '']
    header = ['point', 'x, y px', 'measured m']
    for method in methods:
        header += [f'{method} m', f'{method} error %']
    rows = []
    reference = first[methods[0]].points
    for k, point in enumerate(reference):
        row = [str(k + 1), f'{point.x_px}, {point.y_px}', f'{point.measured_m:.3f}']
        for method in methods:
            p = first[method].points[k]
            row += [_num(p.recovered_m, 3), _num(p.error_percent, 2)]
        rows.append(row)
    lines += _table(header, rows)
    return lines


def _by(records: Sequence[MethodRecord], methods: Sequence[str], key: str,
        order: Sequence[str]) -> list[str]:
    header = [key]
    for method in methods:
        header += [f'{method} acc 1 px %', f'{method} matches', f'{method} U_L %',
                   f'{method} ms']
    tables = {m: by_condition(records, m, lambda r: str(getattr(r, key))) for m in methods}
    rows = []
    for name in order:
        row = [name]
        for method in methods:
            s = tables[method].get(name)
            if s is None:
                row += ['', '', '', '']
            else:
                row += [_pct(s.accuracy.get(1.0, math.nan)), _num(s.matches),
                        _num(s.uniformity_left, 1), _num(s.time_ms)]
        rows.append(row)
    return _table(header, rows)


def _table4(records: Sequence[MethodRecord], methods: Sequence[str]) -> list[str]:
    scenes: dict[str, dict[str, MethodRecord]] = {}
    for r in records:
        scenes.setdefault(r.scene, {})[r.method] = r
    header = ['scene', 'road', 'weather'] + [f'{m}: features L/R, U L/R %' for m in methods]
    rows = []
    for name, per in scenes.items():
        any_record = next(iter(per.values()))
        row = [name, any_record.road, any_record.weather]
        for method in methods:
            found = per.get(method)
            row.append('' if found is None else
                       f'{found.features_left}/{found.features_right}, '
                       f'{_num(found.uniformity_left, 1)}/{_num(found.uniformity_right, 1)}')
        rows.append(row)
    return _table(header, rows)


def _distance(run: EvaluationRun) -> list[str]:
    header = ['true depth m'] + [f'{m}: median / p95 depth error % (n)' for m in run.methods]
    bins = {m: error_by_distance(run.distance_truth_m[m], run.distance_depth_m[m],
                                 DISTANCE_EDGES_M) for m in run.methods}
    rows = []
    for k in range(len(DISTANCE_EDGES_M) - 1):
        row = [f'{DISTANCE_EDGES_M[k]:g}-{DISTANCE_EDGES_M[k + 1]:g}']
        for method in run.methods:
            b = bins[method][k]
            row.append(f'{_num(b.median_percent, 2)} / {_num(b.p95_percent, 1)} ({b.count})')
        rows.append(row)
    return _table(header, rows)


def markdown_report(run: EvaluationRun, *, title: str = 'Evaluation on the synthetic suite',
                    figures: Sequence[str] = ()) -> str:
    """Render the results as markdown: targets, Tables 2-5, dense maps, watery, distance."""
    paper = [r for r in run.records if r.group == 'paper']
    watery = [r for r in run.records if r.group == 'watery']
    obstacles = [r for r in run.records if r.group == 'obstacles']
    scene_count = len({r.scene for r in run.records})
    lines = [f'# {title}', '',
             f"{scene_count} rendered pairs ({len({r.scene for r in paper})} in the paper's mix "
             f'of road shapes and weathers, {len({r.scene for r in watery})} watery, '
             f'{len({r.scene for r in obstacles})} with obstacles), methods '
             f'{", ".join(run.methods)}; {run.elapsed_s:.0f} s in all, of which '
             f'{run.render_s:.0f} s rendering and {run.warmup_s:.1f} s loading the compiled '
             'kernels before the first timed run. Accuracy: share of kept matches whose disparity '
             'is within 0.5 / 1 / 2 px of the ground truth at the left point (matches on the '
             "sky count as wrong). Averages are over pairs. Times are the pipeline's own, on "
             'this machine.', '']
    if paper and 'improved' in run.methods:
        lines += ['## Targets for `improved`', '']
        lines += _table(['target', 'wanted', 'measured', 'holds'],
                        [[t.name, t.wanted, t.measured, 'yes' if t.holds else 'NO']
                         for t in targets(run)])
    checks = dense_targets(run) if 'improved' in run.methods else []
    if checks:
        lines += ['## Dense-depth targets for `improved`', '']
        lines += _table(['target', 'wanted', 'measured', 'holds'],
                        [[t.name, t.wanted, t.measured, 'yes' if t.holds else 'NO']
                         for t in checks])
    groups = [('paper', paper), ('watery', watery), ('obstacles', obstacles)]
    headings = {'paper': "Table 2: all methods over the paper's mix",
                'watery': 'Watery scenes (puddles in the ruts), on their own',
                'obstacles': ('Obstacle scenes (people, fence posts, hay bales, trailers, tree '
                              'trunks 2-25 m ahead, in and beside the track), on their own')}
    for name, rows in groups:
        if not rows:
            continue
        summaries = [summarize(rows, m) for m in run.methods]
        lines += [f'## {headings[name]}', '']
        lines += _table2(summaries)
        lines += ['Dense maps, over the road surface in view and over every pixel with ground '
                  'truth, both counting only what the right camera sees too (left of the '
                  'disparity and occluded points no stereo method can recover):', '']
        lines += _dense(summaries)
        lines += [_DENSE_EVERY_TEXT, '']
        lines += _dense_every(summaries)
        if name == 'obstacles':
            lines += ['Matches and dense maps on the obstacles: the share of matches within '
                      '1 px (all, on obstacle pixels, within 10 px of a discontinuity), the '
                      'share of kept matches whose left point the right camera cannot see '
                      '(occluded: wrong whatever their disparity), and the dense map over the '
                      "obstacles' own pixels:", '']
            lines += _obstacle_rows(summaries)
            lines += ['By scene type (non-occluded density / pixels off by > 1 px, and within '
                      '10 px of a discontinuity the share off by > 2 px):', '']
            lines += _by_type(rows, run.methods)
    if paper:
        lines += ['## Table 3: depth at ten marked road points', '']
        lines += _table3(paper, run.methods)
        summaries = [summarize(paper, m) for m in run.methods]
        lines += ['Over every pair of the mix: the median absolute error at the marked points, '
                  'and the share recovered within 2 % (depth error: |Z - Z_true| / Z_true):',
                  '']
        lines += _table(['method', 'median abs. error %', 'share within 2 %'],
                        [[s.method, _num(s.point_abs_error_percent, 2),
                          _pct(s.points_within_2pct, 1)] for s in summaries])
        lines += ['## Table 5: averages by road shape and by weather', '']
        roads = [r for r in ('straight', 'curve', 'ramp') if any(x.road == r for x in paper)]
        lines += _by(paper, run.methods, 'road', roads)
        lines += _by(paper, run.methods, 'weather', weather_order({r.weather for r in paper}))
    lines += road_markdown(run.road_records)
    lines += ['## Matched-point depth error against distance', '']
    lines += _distance(run)
    lines += ['## Table 4: features and uniformity by scene', '']
    lines += _table4(run.records, run.methods)
    lines += ["## The paper's figures, for comparison", '',
              f'Improved SIFT: {PAPER_FIGURES["improved_accuracy_percent"]} % accuracy, '
              f'{PAPER_FIGURES["improved_matches"]} matches from '
              f'{PAPER_FIGURES["improved_left_points"]} left points, '
              f'{PAPER_FIGURES["improved_time_s"]} s per pair (MATLAB, Core i5), uniformity '
              f'{PAPER_FIGURES["improved_uniformity_percent"]} %. Conventional SIFT: '
              f'{PAPER_FIGURES["sift_accuracy_percent"]} %, {PAPER_FIGURES["sift_time_s"]} s, '
              f'uniformity {PAPER_FIGURES["sift_uniformity_percent"]} %. Over 60 field pairs: '
              'uniformity 50-70 %, accuracy above 88 %, 5.0-6.5 s.', '']
    if figures:
        lines += ['## Figures', '']
        lines += [f'![{Path(f).stem}]({f})' for f in figures]
        lines += ['']
    return '\n'.join(lines)


def _json(run: EvaluationRun) -> dict[str, Any]:
    groups = {g: [r for r in run.records if r.group == g]
              for g in ('paper', 'watery', 'obstacles')}
    return {
        'methods': list(run.methods),
        'scenes': len({r.scene for r in run.records}),
        'elapsed_s': run.elapsed_s,
        'render_s': run.render_s,
        'warmup_s': run.warmup_s,
        'machine': {'python': platform.python_version(), 'numpy': np.__version__,
                    'processor': platform.machine()},
        'targets': as_json(targets(run)),
        'dense_targets': as_json(dense_targets(run)) if 'improved' in run.methods else [],
        'summary': {g: {m: as_json(summarize(rows, m)) for m in run.methods}
                    for g, rows in groups.items() if rows},
        'by_road': {m: as_json(by_condition(groups['paper'], m, lambda r: r.road))
                    for m in run.methods},
        'by_weather': {m: as_json(by_condition(groups['paper'], m, lambda r: r.weather))
                       for m in run.methods},
        'by_scene_type': {m: as_json(by_condition(groups['obstacles'], m,
                                                  lambda r: r.scene_type))
                          for m in run.methods},
        'paper_figures': PAPER_FIGURES,
        'records': as_json(run.records),
        'road': {'targets': as_json(road_targets(run.road_records)),
                 'summary': {source: as_json(summarize_road(run.road_records, source))
                             for source in dict.fromkeys(r.source for r in run.road_records)},
                 'records': as_json(run.road_records)},
    }


def write_report(run: EvaluationRun, out_dir: Path, *, figures: Sequence[str] = ()) -> list[Path]:
    """Write results.md and results.json into ``out_dir``; return their paths."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        md = out_dir / 'results.md'
        md.write_text(markdown_report(run, figures=figures))
        js = out_dir / 'results.json'
        js.write_text(json.dumps(_json(run), indent=1, allow_nan=False))
    except OSError as error:
        msg = f'cannot write the results into {out_dir}: {error}'
        raise EvaluationError(msg) from None
    return [md, js]

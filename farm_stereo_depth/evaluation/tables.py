"""The paper's tables from the per-scene records: plain rows, rendered by :mod:`.report`.

Averages are over scenes (each pair counts once), as the paper averages over its pairs; the
matched-point depth share is pooled over matches (each match counts once), since the target is
stated per match.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from .metrics import PointError
from .runner import EvaluationRun, MethodRecord
from .suite import PAPER_WEATHERS

__all__ = ['DENSE_TARGETS', 'PAPER_FIGURES', 'TARGETS', 'Summary', 'Target', 'as_json',
           'by_condition', 'dense_targets', 'summarize', 'targets', 'weather_order']

#: The paper's reported figures (Yao et al.), for comparison.
PAPER_FIGURES = {
    'improved_accuracy_percent': 96.48, 'sift_accuracy_percent': 93.38,
    'improved_matches': 825, 'improved_left_points': 3995, 'improved_time_s': 5.6,
    'sift_time_s': 13.2, 'improved_uniformity_percent': 61.48,
    'sift_uniformity_percent': 49.47,
}


def _mean(values: Iterable[float]) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


@dataclass(frozen=True)
class Summary:
    """Averages of one method over a set of scenes (one row of Table 2 or 5).

    Shares are 0..1. ``point_abs_error_percent`` is the median |error| at the marked road
    points (Table 3); ``points_within_2pct`` the share of them recovered within 2 % (points
    not recovered count as not within). ``dense_gt_*`` are over every pixel with ground truth,
    ``dense_visible_*`` over those the right camera sees too (the occlusion mask),
    ``dense_edges_*`` over those within 10 px of a depth discontinuity, ``dense_obstacles_*``
    over the obstacles' pixels; ``matches_occluded`` is the share of kept matches on occluded
    pixels, ``obstacle_accuracy`` and ``edge_accuracy`` the share within 1 px of the matches on
    obstacles and near discontinuities (each averaged over the pairs that have some), and
    ``placed_accuracy`` the share within 1 px of the truth found within 1 px of the match's
    point (beside the strict figure, for the corners on outlines).
    """

    method: str
    scenes: int
    features_left: float
    features_right: float
    uniformity_left: float
    uniformity_right: float
    match_uniformity: float
    time_ms: float
    initial_matches: float
    matches: float
    accuracy: dict[float, float]
    depth_within_2pct: float
    dense_road_density: float
    dense_road_bad_1px: float
    dense_road_bad_2px: float
    dense_road_median_relative: float
    dense_all_density: float
    dense_all_bad_1px: float
    dense_all_bad_2px: float
    point_abs_error_percent: float
    points_within_2pct: float
    dense_gt_density: float
    dense_gt_bad_1px: float
    dense_gt_bad_2px: float
    dense_visible_density: float
    dense_visible_bad_1px: float
    dense_visible_bad_2px: float
    dense_edges_density: float
    dense_edges_bad_1px: float
    dense_edges_bad_2px: float
    dense_obstacles_density: float
    dense_obstacles_bad_1px: float
    dense_obstacles_bad_2px: float
    matches_occluded: float
    obstacle_accuracy: float
    edge_accuracy: float
    placed_accuracy: float = math.nan


def summarize(records: Sequence[MethodRecord], method: str) -> Summary:
    """Average ``method``'s records (all given records of that method)."""
    rows = [r for r in records if r.method == method]
    thresholds = sorted({t for r in rows for t in r.accuracy})
    counted = sum(r.depth_counted for r in rows if math.isfinite(r.depth_within_2pct))
    pooled = (sum(r.depth_within_2pct * r.depth_counted for r in rows
                  if math.isfinite(r.depth_within_2pct)) / counted if counted else math.nan)
    points: list[PointError] = [p for r in rows for p in r.points]
    errors = [abs(p.error_percent) for p in points if math.isfinite(p.error_percent)]
    return Summary(
        method=method, scenes=len(rows),
        features_left=_mean(r.features_left for r in rows),
        features_right=_mean(r.features_right for r in rows),
        uniformity_left=_mean(r.uniformity_left for r in rows),
        uniformity_right=_mean(r.uniformity_right for r in rows),
        match_uniformity=_mean(r.match_uniformity for r in rows),
        time_ms=_mean(r.time_ms for r in rows),
        initial_matches=_mean(r.initial_matches for r in rows),
        matches=_mean(r.matches for r in rows),
        accuracy={t: _mean(r.accuracy.get(t, math.nan) for r in rows) for t in thresholds},
        depth_within_2pct=pooled,
        dense_road_density=_mean(r.dense_road.density for r in rows),
        dense_road_bad_1px=_mean(r.dense_road.bad_1px for r in rows),
        dense_road_bad_2px=_mean(r.dense_road.bad_2px for r in rows),
        dense_road_median_relative=_mean(r.dense_road.median_relative_depth_error
                                         for r in rows),
        dense_all_density=_mean(r.dense_all.density for r in rows),
        dense_all_bad_1px=_mean(r.dense_all.bad_1px for r in rows),
        dense_all_bad_2px=_mean(r.dense_all.bad_2px for r in rows),
        point_abs_error_percent=float(np.median(errors)) if errors else math.nan,
        points_within_2pct=(sum(e <= 2.0 for e in errors) / len(points) if points
                            else math.nan),
        dense_gt_density=_mean(r.dense_gt.density for r in rows),
        dense_gt_bad_1px=_mean(r.dense_gt.bad_1px for r in rows),
        dense_gt_bad_2px=_mean(r.dense_gt.bad_2px for r in rows),
        dense_visible_density=_mean(r.dense_visible.density for r in rows),
        dense_visible_bad_1px=_mean(r.dense_visible.bad_1px for r in rows),
        dense_visible_bad_2px=_mean(r.dense_visible.bad_2px for r in rows),
        dense_edges_density=_mean(r.dense_edges.density for r in rows),
        dense_edges_bad_1px=_mean(r.dense_edges.bad_1px for r in rows),
        dense_edges_bad_2px=_mean(r.dense_edges.bad_2px for r in rows),
        dense_obstacles_density=_mean(r.dense_obstacles.density for r in rows),
        dense_obstacles_bad_1px=_mean(r.dense_obstacles.bad_1px for r in rows),
        dense_obstacles_bad_2px=_mean(r.dense_obstacles.bad_2px for r in rows),
        matches_occluded=_mean(r.sparse.occluded_share for r in rows),
        obstacle_accuracy=_mean(r.sparse.obstacle_within_1px for r in rows),
        edge_accuracy=_mean(r.sparse.near_edges_within_1px for r in rows),
        placed_accuracy=_mean(r.sparse.placed_within_1px for r in rows),
    )


def by_condition(records: Sequence[MethodRecord], method: str,
                 key: Callable[[MethodRecord], str]) -> dict[str, Summary]:
    """Averages of ``method`` per value of ``key`` (e.g. road shape or weather)."""
    groups: dict[str, list[MethodRecord]] = {}
    for record in records:
        if record.method == method:
            groups.setdefault(key(record), []).append(record)
    return {name: summarize(rows, method) for name, rows in groups.items()}


@dataclass(frozen=True)
class Target:
    """One of the issue's targets for ``improved``: what was measured and whether it holds."""

    name: str
    wanted: str
    measured: str
    holds: bool


TARGETS = (
    'accuracy within 1 px, suite average', 'accuracy within 1 px, worst condition',
    'matches per pair', 'matched-point depth within 2 % (up to 10 m)',
    'dense map: pixels off by > 1 px (road)', 'dense map: density over the road',
)


def targets(run: EvaluationRun, method: str = 'improved') -> list[Target]:
    """Check the issue's targets for ``method`` on the paper group of the run."""
    paper = [r for r in run.records if r.group == 'paper']
    if not any(r.method == method for r in paper):
        return []
    overall = summarize(paper, method)
    cells = by_condition(paper, method, lambda r: f'{r.road} / {r.weather}')
    worst_name, worst = min(cells.items(), key=lambda item: _nan_high(item[1].accuracy[1.0]))
    acc = overall.accuracy[1.0]
    return [
        Target(TARGETS[0], '>= 98 %', _pct(acc), acc >= 0.98),
        Target(TARGETS[1], '>= 95 %', f'{_pct(worst.accuracy[1.0])} ({worst_name})',
               worst.accuracy[1.0] >= 0.95),
        Target(TARGETS[2], '>= 1500', f'{overall.matches:.0f}', overall.matches >= 1500),
        Target(TARGETS[3], '>= 95 %', _pct(overall.depth_within_2pct),
               overall.depth_within_2pct >= 0.95),
        Target(TARGETS[4], '<= 3 %', _pct(overall.dense_road_bad_1px),
               overall.dense_road_bad_1px <= 0.03),
        Target(TARGETS[5], '>= 85 %', _pct(overall.dense_road_density),
               overall.dense_road_density >= 0.85),
    ]


DENSE_TARGETS = (
    'farm roads: depth known on all pixels with ground truth',
    'farm roads: pixels off by > 1 px',
    'obstacle scenes: depth known on non-occluded pixels',
    'obstacle scenes: non-occluded pixels off by > 1 px',
    'obstacle scenes: within 10 px of a discontinuity, off by > 2 px',
    'obstacle scenes: ahead of sgbm on density and bad pixels (non-occluded)',
    'obstacle scenes: matches within 1 px',
    'obstacle scenes: kept matches on occluded pixels',
)


def dense_targets(run: EvaluationRun, method: str = 'improved') -> list[Target]:
    """Check the dense-depth targets for ``method`` on farm roads and on obstacle scenes.

    Farm roads are the paper and watery groups; targets whose group the run lacks are left out.
    """
    out: list[Target] = []
    roads = [r for r in run.records if r.group in ('paper', 'watery')]
    if any(r.method == method for r in roads):
        s = summarize(roads, method)
        out += [Target(DENSE_TARGETS[0], '>= 95 %', _pct(s.dense_gt_density),
                       s.dense_gt_density >= 0.95),
                Target(DENSE_TARGETS[1], '<= 1 %', _pct(s.dense_gt_bad_1px),
                       s.dense_gt_bad_1px <= 0.01)]
    scenes = [r for r in run.records if r.group == 'obstacles']
    if any(r.method == method for r in scenes):
        s = summarize(scenes, method)
        out += [Target(DENSE_TARGETS[2], '>= 92 %', _pct(s.dense_visible_density),
                       s.dense_visible_density >= 0.92),
                Target(DENSE_TARGETS[3], '<= 3 %', _pct(s.dense_visible_bad_1px),
                       s.dense_visible_bad_1px <= 0.03),
                Target(DENSE_TARGETS[4], '<= 8 %', _pct(s.dense_edges_bad_2px),
                       s.dense_edges_bad_2px <= 0.08)]
        if method != 'sgbm' and any(r.method == 'sgbm' for r in scenes):
            g = summarize(scenes, 'sgbm')
            ahead = (s.dense_visible_density > g.dense_visible_density
                     and s.dense_visible_bad_1px < g.dense_visible_bad_1px)
            out.append(Target(
                DENSE_TARGETS[5], 'both',
                f'{_pct(s.dense_visible_density)} / {_pct(s.dense_visible_bad_1px)} against '
                f'{_pct(g.dense_visible_density)} / {_pct(g.dense_visible_bad_1px)}', ahead))
        accuracy = s.accuracy.get(1.0, math.nan)
        out += [Target(DENSE_TARGETS[6], '>= 98 %',
                       f'{_pct(accuracy)} ({_pct(s.placed_accuracy)} with 1 px of position)',
                       accuracy >= 0.98),
                Target(DENSE_TARGETS[7], 'none (<= 0.1 %)', _pct(s.matches_occluded),
                       s.matches_occluded <= 0.001)]
    return out


def _nan_high(value: float) -> float:
    return value if math.isfinite(value) else math.inf


def _pct(share: float) -> str:
    return f'{100.0 * share:.2f} %' if math.isfinite(share) else 'n/a'


def weather_order(names: Iterable[str]) -> list[str]:
    """Weathers in the paper's order, then the others."""
    order = [*PAPER_WEATHERS, 'watery']
    return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


def as_json(value: Any) -> Any:
    """Plain JSON types of dataclasses, dicts with float keys, numpy scalars; NaN as None."""
    if hasattr(value, '__dataclass_fields__'):
        return {name: as_json(getattr(value, name)) for name in value.__dataclass_fields__}
    if isinstance(value, dict):
        return {str(k): as_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [as_json(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value

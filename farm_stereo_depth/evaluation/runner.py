"""Running every method over the suite: render each scene once, judge every method on it.

Only the pair being evaluated is held in memory; what is kept per scene and method is a small
:class:`MethodRecord`, plus a sample of matched-point depths for the error-against-distance
figure (farm roads only, so that obstacle scenes leave it as it was), for one scene what the
figures of matches, uniformity and depth maps need, and for the first scene of each obstacle
scene type what its depth-and-error figure needs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
import math
import time

import numpy as np
from numpy.typing import NDArray

from ..pipeline import METHODS, PipelineParams, PipelineResult, StereoPipeline
from ..pipeline.warmup import warm_up
from ..road import RoadParams
from ..synthetic import NEAR_DISCONTINUITY_PX, StereoScene, near_mask, render_scene
from .errors import EvaluationError
from .metrics import (
    DenseErrors,
    PointError,
    block_uniformity,
    both_views,
    dense_errors,
    depth_accuracy,
    matching_accuracy,
    point_errors,
    sample_at,
)
from .road import RoadRecord, judge_road
from .suite import SuiteScene

__all__ = ['EvaluationRun', 'FigureMethod', 'FigureScene', 'MethodRecord', 'ObstacleFigure',
           'SparseRegions', 'evaluate']

_DISTANCE_SAMPLE = 1500
_FIGURE_MATCH_LINES = 400


@dataclass(frozen=True)
class SparseRegions:
    """Where a method's kept matches lie, and how right they are there.

    Attributes
    ----------
    occluded : int
        Matches whose left point is on an occluded pixel (the right camera cannot see it: the
        match must be wrong, and should have been rejected).
    occluded_share : float
        Their share of the matches (NaN without matches).
    on_obstacles : int
        Matches on obstacle pixels.
    obstacle_within_1px : float
        Share of those within 1 px of the truth (NaN without any).
    near_edges : int
        Matches within 10 px of a depth discontinuity.
    near_edges_within_1px : float
        Share of those within 1 px (NaN without any).
    placed_within_1px : float
        Share of the judged matches within 1 px of the truth at their point or at a point up to
        :data:`PLACE_TOLERANCE_PX` away in x and y: right but for where the feature sits, as
        a corner on an object's outline sits up to a pixel over the background or the sky
        beside it (NaN without matches). Reported beside the strict figure, not instead.

    """

    occluded: int
    occluded_share: float
    on_obstacles: int
    obstacle_within_1px: float
    near_edges: int
    near_edges_within_1px: float
    placed_within_1px: float = math.nan


#: How far a match may sit from the point whose truth it has, for ``placed_within_1px``, px.
PLACE_TOLERANCE_PX = 1.0


@dataclass(frozen=True)
class MethodRecord:
    """What one method did on one scene (every figure of Tables 2-5 and the dense tables).

    ``dense_road`` and ``dense_all`` count only pixels that both views see (as they always
    have, by :func:`both_views`); ``dense_gt``, ``dense_visible`` and ``dense_edges`` judge
    every pixel with ground truth, the pixels the scene's occlusion mask leaves, and those
    within 10 px of a discontinuity; ``dense_obstacles`` the obstacles' pixels.
    """

    scene: str
    group: str
    road: str
    weather: str
    method: str
    features_left: int
    features_right: int
    uniformity_left: float
    uniformity_right: float
    match_uniformity: float
    time_ms: float
    initial_matches: int
    matches: int
    judged: int
    accuracy: dict[float, float]
    depth_within_2pct: float
    depth_counted: int
    dense_road: DenseErrors
    dense_all: DenseErrors
    points: list[PointError]
    render_ms: float
    dense_gt: DenseErrors
    dense_visible: DenseErrors
    dense_edges: DenseErrors
    dense_obstacles: DenseErrors
    sparse: SparseRegions
    scene_type: str = ''


@dataclass(frozen=True)
class FigureMethod:
    """One method's result on the figure scene."""

    left_xy: NDArray[np.float32]
    right_xy: NDArray[np.float32]
    correct: NDArray[np.bool_]
    block_counts: NDArray[np.int64]
    depth_m: NDArray[np.float32]


@dataclass
class FigureScene:
    """The scene the figures show, with every method's result on it."""

    name: str
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    depth_gt_m: NDArray[np.float32]
    max_range_m: float
    methods: dict[str, FigureMethod] = field(default_factory=dict)


@dataclass
class ObstacleFigure:
    """An obstacle scene and every method's disparity map on it, for its figure."""

    name: str
    scene_type: str
    left: NDArray[np.uint8]
    depth_gt_m: NDArray[np.float32]
    disparity_gt_px: NDArray[np.float32]
    occlusion_mask: NDArray[np.bool_]
    near_edges: NDArray[np.bool_]
    max_range_m: float
    disparity_px: dict[str, NDArray[np.float32]] = field(default_factory=dict)
    depth_m: dict[str, NDArray[np.float32]] = field(default_factory=dict)
    records: dict[str, MethodRecord] = field(default_factory=dict)


@dataclass
class EvaluationRun:
    """Everything an evaluation produced."""

    methods: tuple[str, ...]
    records: list[MethodRecord]
    distance_truth_m: dict[str, NDArray[np.float32]]
    distance_depth_m: dict[str, NDArray[np.float32]]
    figure: FigureScene | None
    elapsed_s: float
    render_s: float
    warmup_s: float = 0.0
    obstacle_figures: list[ObstacleFigure] = field(default_factory=list)
    road_records: list[RoadRecord] = field(default_factory=list)


def _judge(scene: StereoScene, suite_scene: SuiteScene, method: str,
           result: PipelineResult, render_ms: float) -> MethodRecord:
    matches = result.matches
    width, height = result.image_size
    accuracy = matching_accuracy(matches.left_xy, matches.disparity_px, scene.disparity_any_px)
    truth_depth = sample_at(scene.depth_gt_m, matches.left_xy)
    within, counted = depth_accuracy(matches.depth_m, truth_depth)
    match_uniformity, _ = block_uniformity(matches.left_xy, width=width, height=height)
    visible = both_views(scene.depth_gt_m, scene.disparity_gt_px, scene.right_depth_gt_m)
    edges = near_mask(scene.discontinuity_mask, NEAR_DISCONTINUITY_PX)
    obstacles = scene.obstacle_ids >= 0
    return MethodRecord(
        scene=suite_scene.name, group=suite_scene.group, road=scene.road,
        weather=scene.weather, method=method, features_left=int(result.left_points.shape[0]),
        features_right=int(result.right_points.shape[0]),
        uniformity_left=float(result.uniformity_left.percent),
        uniformity_right=float(result.uniformity_right.percent),
        match_uniformity=match_uniformity, time_ms=float(result.timings_ms.get('total', math.nan)),
        initial_matches=int(result.initial_match_count), matches=matches.count,
        judged=accuracy.judged, accuracy=accuracy.within, depth_within_2pct=within,
        depth_counted=counted,
        dense_road=dense_errors(result.disparity_px, scene.disparity_gt_px,
                                scene.road_mask & visible),
        dense_all=dense_errors(result.disparity_px, scene.disparity_gt_px, visible),
        points=point_errors(scene.marked_points, result.depth_m, matches.left_xy,
                            matches.depth_m),
        render_ms=render_ms,
        dense_gt=dense_errors(result.disparity_px, scene.disparity_gt_px),
        dense_visible=dense_errors(result.disparity_px, scene.disparity_gt_px,
                                   ~scene.occlusion_mask),
        dense_edges=dense_errors(result.disparity_px, scene.disparity_gt_px, edges),
        dense_obstacles=dense_errors(result.disparity_px, scene.disparity_gt_px, obstacles),
        sparse=_sparse_regions(scene, matches.left_xy, matches.disparity_px, edges),
        scene_type=suite_scene.scene_type)


def _sparse_regions(scene: StereoScene, left_xy: NDArray[np.float32],
                    disparity_px: NDArray[np.float32],
                    edges: NDArray[np.bool_]) -> SparseRegions:
    height, width = scene.depth_gt_m.shape
    xy = np.asarray(left_xy, np.float64).reshape(-1, 2)
    cols = np.clip(np.rint(xy[:, 0]).astype(int), 0, width - 1)
    rows = np.clip(np.rint(xy[:, 1]).astype(int), 0, height - 1)
    occluded = scene.occlusion_mask[rows, cols]
    disparity = np.asarray(disparity_px, np.float64)
    truth = sample_at(scene.disparity_any_px, xy)
    with np.errstate(invalid='ignore'):
        right = np.abs(disparity - truth) <= 1.0
    on_obstacles = scene.obstacle_ids[rows, cols] >= 0
    near = edges[rows, cols]
    judged = np.isfinite(truth) & np.isfinite(disparity)
    nearest = np.full(xy.shape[0], np.inf)
    for dx in (-PLACE_TOLERANCE_PX, 0.0, PLACE_TOLERANCE_PX):
        for dy in (-PLACE_TOLERANCE_PX, 0.0, PLACE_TOLERANCE_PX):
            beside = sample_at(scene.disparity_any_px, xy + np.array([dx, dy]))
            with np.errstate(invalid='ignore'):
                nearest = np.fmin(nearest, np.abs(disparity - beside))

    def share(flags: NDArray[np.bool_]) -> float:
        return float(np.mean(flags)) if flags.size else math.nan

    return SparseRegions(occluded=int(occluded.sum()), occluded_share=share(occluded),
                         on_obstacles=int(on_obstacles.sum()),
                         obstacle_within_1px=share(right[on_obstacles]),
                         near_edges=int(near.sum()), near_edges_within_1px=share(right[near]),
                         placed_within_1px=share(nearest[judged] <= 1.0))


def _figure_method(scene: StereoScene, result: PipelineResult,
                   rng: np.random.Generator) -> FigureMethod:
    matches = result.matches
    truth = sample_at(scene.disparity_any_px, matches.left_xy)
    with np.errstate(invalid='ignore'):
        correct = np.abs(matches.disparity_px - truth) <= 1.0
    pick = np.arange(matches.count)
    if pick.size > _FIGURE_MATCH_LINES:
        pick = np.sort(rng.choice(pick, _FIGURE_MATCH_LINES, replace=False))
    _, counts = block_uniformity(result.left_points, width=result.image_size[0],
                                 height=result.image_size[1])
    return FigureMethod(left_xy=matches.left_xy[pick], right_xy=matches.right_xy[pick],
                        correct=np.asarray(correct[pick], bool), block_counts=counts,
                        depth_m=result.depth_m)


def evaluate(scenes: Sequence[SuiteScene], methods: Sequence[str] = METHODS, *,
             params: Mapping[str, PipelineParams] | None = None, figure_scene: int = 0,
             obstacle_figures: bool = True,
             progress: Callable[[int, int, str], None] | None = None,
             road: RoadParams | None = None) -> EvaluationRun:
    """Render every scene once and run every method on it.

    Parameters
    ----------
    scenes : sequence of SuiteScene
        The suite.
    methods : sequence of str
        Methods of :data:`METHODS`, in the order of the tables.
    params : mapping of method to PipelineParams, optional
        Parameters per method (default: the defaults with ``method`` set).
    figure_scene : int
        Index of the scene the figures show (-1: none).
    obstacle_figures : bool
        Keep the first scene of each obstacle scene type for its figure.
    progress : callable (done, total, scene name), optional
        Called after each scene.
    road : RoadParams, optional
        The road stage's parameters: it runs on the exact depth and on every method's dense
        depth of each scene (see :mod:`.road`), unless they say ``road: false``.

    Raises
    ------
    EvaluationError
        If a method is unknown or there is no scene.

    """
    methods = tuple(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        msg = f'unknown method(s) {unknown or methods}: choose from {", ".join(METHODS)}'
        raise EvaluationError(msg)
    if not scenes:
        raise EvaluationError('the suite has no scene')
    chosen = dict(params or {})
    pipelines = {}
    for method in methods:
        p = chosen.get(method, PipelineParams.for_method(method)).with_changes(method=method)
        pipelines[method] = p
    start = time.perf_counter()
    # Kernels compiled or loaded before the first timed run, so that no pair's time has them.
    warmup_s = sum(warm_up(p) for p in pipelines.values())
    render_s = 0.0
    records: list[MethodRecord] = []
    truths: dict[str, list[NDArray[np.float32]]] = {m: [] for m in methods}
    depths: dict[str, list[NDArray[np.float32]]] = {m: [] for m in methods}
    figure: FigureScene | None = None
    shown: list[ObstacleFigure] = []
    rng = np.random.default_rng(0)
    road_params = road if road is not None else RoadParams()
    road_records: list[RoadRecord] = []
    for index, suite_scene in enumerate(scenes):
        mark = time.perf_counter()
        scene = render_scene(suite_scene.spec)
        render_ms = 1e3 * (time.perf_counter() - mark)
        render_s += render_ms / 1e3
        if index == figure_scene:
            figure = FigureScene(name=suite_scene.name, left=scene.left, right=scene.right,
                                 depth_gt_m=scene.depth_gt_m,
                                 max_range_m=scene.spec.rig.max_range_m)
        depth_maps: dict[str, NDArray[np.float32]] = {'exact': scene.depth_gt_m}
        sparse_matches: dict[str, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}
        keep: ObstacleFigure | None = None
        if (obstacle_figures and suite_scene.scene_type
                and suite_scene.scene_type not in {f.scene_type for f in shown}):
            keep = ObstacleFigure(
                name=suite_scene.name, scene_type=suite_scene.scene_type, left=scene.left,
                depth_gt_m=scene.depth_gt_m, disparity_gt_px=scene.disparity_gt_px,
                occlusion_mask=scene.occlusion_mask,
                near_edges=near_mask(scene.discontinuity_mask, NEAR_DISCONTINUITY_PX),
                max_range_m=scene.spec.rig.max_range_m)
            shown.append(keep)
        for method in methods:
            # A fresh pipeline per scene: the scenes are not frames of one drive.
            result = StereoPipeline(pipelines[method]).process(scene.left, scene.right,
                                                               scene.calibration)
            records.append(_judge(scene, suite_scene, method, result, render_ms))
            depth_maps[method] = result.depth_m
            sparse_matches[method] = (result.matches.left_xy, result.matches.depth_m)
            if keep is not None:
                keep.disparity_px[method] = result.disparity_px
                keep.depth_m[method] = result.depth_m
                keep.records[method] = records[-1]
            matches = result.matches
            if suite_scene.group != 'obstacles':
                truth = sample_at(scene.depth_gt_m, matches.left_xy).astype(np.float32)
                pick = np.flatnonzero(np.isfinite(truth))
                if pick.size > _DISTANCE_SAMPLE:
                    pick = np.sort(rng.choice(pick, _DISTANCE_SAMPLE, replace=False))
                truths[method].append(truth[pick])
                depths[method].append(matches.depth_m[pick])
            if figure is not None and index == figure_scene:
                figure.methods[method] = _figure_method(scene, result, rng)
        if road_params.road:
            road_records += judge_road(suite_scene.spec, scene=suite_scene.name,
                                       group=suite_scene.group, road=scene.road,
                                       weather=scene.weather, depths=depth_maps,
                                       calibration=scene.calibration, params=road_params,
                                       obstacles=scene.obstacles,
                                       obstacle_ids=scene.obstacle_ids,
                                       images=(scene.left, scene.right),
                                       matches=sparse_matches)
        if progress is not None:
            progress(index + 1, len(scenes), suite_scene.name)
    empty = np.zeros(0, np.float32)
    return EvaluationRun(
        methods=methods, records=records,
        distance_truth_m={m: np.concatenate([empty, *truths[m]]) for m in methods},
        distance_depth_m={m: np.concatenate([empty, *depths[m]]) for m in methods},
        figure=figure, elapsed_s=time.perf_counter() - start, render_s=render_s,
        warmup_s=warmup_s, obstacle_figures=shown, road_records=road_records)

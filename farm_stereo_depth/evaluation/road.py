"""The road stage judged on the synthetic suite: the rig's pose, the ramps, the obstacles.

Each scene's road stage runs on the exact depth (``source = 'exact'``: the stage alone) and on
the dense depth of each method (the stage as a user gets it), with a fresh estimator per scene
(the scenes are not frames of one drive). The truth is the scene's own (:mod:`.road_truth`):

- the pose against the rig's mounting: 1.3 m above the track's elevation, 12 degrees down, no
  roll. The road is not a plane (ruts 5-8.5 cm deep, a ridge 5-17 cm high, verges): the road
  stage measures the mean plane of the surface in the corridor ahead, which lies up to a few
  centimetres above the elevation the rig is mounted from, and tilts with the road's own
  asymmetries. The error of the stage on the exact depth shows how much of the error is that;
  the error against the exact-depth fit shows what the stereo depth adds.
- the ramp's knee (where the grades before and after meet) and the grade after it, on ramp
  scenes whose grade after the knee is steady within the range;
- detection, on the scenes with obstacles: every obstacle at least ``obstacle_min_height_m``
  tall, within :data:`DETECT_RANGE_M` and with :data:`DETECT_MIN_PIXELS` visible pixels must
  be found (a found obstacle is the scene's obstacle that most of its depth points see, when
  at least :data:`MATCH_SHARE` of them do), at its footprint centre within
  ``max(0.25 m, 3 % of its distance)``;
- false detections: every obstacle found in a scene without obstacles, and, in the scenes with
  some, every one whose points do not see an obstacle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..pipeline.calibration import Calibration
from ..road import RoadEstimator, RoadParams, RoadResult
from ..synthetic import SceneSpec
from .road_truth import RoadTruth, road_truth

if TYPE_CHECKING:
    from .tables import Target

__all__ = ['ROAD_TARGETS', 'RoadRecord', 'RoadSummary', 'judge_road', 'road_markdown',
           'road_targets', 'summarize_road']

#: The issue's targets.
POSE_PITCH_DEG = 0.5
POSE_ROLL_DEG = 0.5
POSE_HEIGHT_M = 0.03
KNEE_M = 0.5
GRADE_DEG = 1.0
FALSE_PER_100 = 1.0
RECALL = 0.98
#: The obstacles detection is judged on: this near, this many visible pixels.
DETECT_RANGE_M = 15.0
DETECT_MIN_PIXELS = 200
#: A found obstacle is a scene's obstacle when this share of its points see it.
MATCH_SHARE = 0.3
ROAD_TARGETS = ('road pose: pitch and roll within 0.5 deg, height within 3 cm',
                'ramps: knee within 0.5 m, grade after it within 1 deg',
                'obstacles >= 0.25 m, within 15 m, >= 200 px: detected',
                'detected obstacles placed within max(0.25 m, 3 % of the distance)',
                'false detections per 100 frames without obstacles')


@dataclass(frozen=True)
class RoadRecord:
    """The road stage on one scene, from one depth source.

    Errors are measured minus true; NaN where not known (the fit lost, no ramp).
    """

    scene: str
    group: str
    road: str
    weather: str
    source: str
    fit_ok: bool
    pitch_error_deg: float
    roll_error_deg: float
    height_error_m: float
    pitch_vs_exact_deg: float
    roll_vs_exact_deg: float
    height_vs_exact_m: float
    has_ramp: bool
    knee_true_m: float
    knee_error_m: float
    grade_true_deg: float
    grade_error_deg: float
    obstacles: int
    scene_obstacles: int
    time_ms: float
    judged: int = 0
    detected: int = 0
    placed: int = 0
    false_detections: int = 0
    position_errors: tuple[tuple[float, float], ...] = ()


def _pose_errors(result: RoadResult, truth: RoadTruth) -> tuple[float, float, float]:
    pose = result.frame_pose
    if pose is None:
        return math.nan, math.nan, math.nan
    return (pose.pitch_deg - truth.pitch_deg, pose.roll_deg - truth.roll_deg,
            pose.camera_height_m - truth.camera_height_m)


def judge_road(spec: SceneSpec, *, scene: str, group: str, road: str, weather: str,
               depths: dict[str, NDArray[np.float32]], calibration: Calibration,
               params: RoadParams | None = None, obstacles: Sequence[Any] = (),
               obstacle_ids: NDArray[np.integer] | None = None,
               images: tuple[NDArray[Any], NDArray[Any]] | None = None,
               matches: dict[str, tuple[NDArray[Any], NDArray[Any]]] | None = None
               ) -> list[RoadRecord]:
    """Run the road stage on each depth map of one scene and judge it against the truth.

    Parameters
    ----------
    spec : SceneSpec
        The scene (its truth comes from it).
    scene, group, road, weather : str
        Its name and conditions, for the tables.
    depths : dict of str to ndarray
        Depth maps by source; ``'exact'``, when given, is the reference of the others' pose.
    calibration : Calibration
        Of the rig.
    params : RoadParams, optional
        The road stage's parameters (defaults when None).
    obstacles : sequence of ObstacleTruth
        The scene's obstacles (none: every obstacle found is a false detection).
    obstacle_ids : ndarray of int, shape (H, W), optional
        The obstacle each left pixel sees (-1: none), to tell which one a found one is.
    images : (ndarray, ndarray), optional
        The scene's left and right images, which the stage checks its obstacles against
        (on every source, the exact depth included).
    matches : dict of str to (ndarray, ndarray), optional
        Each method's sparse matches (left points, depths) by source: the stage needs its
        images' word to be stronger on an obstacle that none of them confirms.

    """
    params = params if params is not None else RoadParams()
    truth = road_truth(spec, range_m=params.road_max_range_m)
    results = {source: RoadEstimator(params).update(depth, calibration, images=images,
                                                    matches=(matches or {}).get(source))
               for source, depth in depths.items()}
    exact = results.get('exact')
    reference = _pose_errors(exact, truth) if exact is not None else (math.nan,) * 3
    records = []
    for source, result in results.items():
        pitch, roll, height = _pose_errors(result, truth)
        profile = result.profile
        ramp = truth.has_ramp and truth.ramp_complete
        knee_error = grade_error = math.nan
        if ramp and profile is not None:
            found = profile.knee_distance_m if profile.has_knee else math.nan
            knee_error = found - truth.knee_distance_m
            grade_error = profile.ramp_grade_deg - truth.grade_after_deg
        detection = _detection(result, obstacles, obstacle_ids, params)
        records.append(RoadRecord(
            scene=scene, group=group, road=road, weather=weather, source=source,
            fit_ok=result.fit_ok, pitch_error_deg=pitch, roll_error_deg=roll,
            height_error_m=height, pitch_vs_exact_deg=pitch - reference[0],
            roll_vs_exact_deg=roll - reference[1], height_vs_exact_m=height - reference[2],
            has_ramp=ramp, knee_true_m=truth.knee_distance_m if ramp else math.nan,
            knee_error_m=knee_error,
            grade_true_deg=truth.grade_after_deg if ramp else math.nan,
            grade_error_deg=grade_error, obstacles=len(result.obstacles),
            scene_obstacles=len(obstacles),
            time_ms=float(result.timings_ms.get('total', math.nan)), **detection))
    return records


def _detection(result: RoadResult, obstacles: Sequence[Any],
               obstacle_ids: NDArray[np.integer] | None, params: RoadParams) -> dict[str, Any]:
    """Match the found obstacles to the scene's (see the module docstring)."""
    if not obstacles or obstacle_ids is None:
        return {'false_detections': len(result.obstacles)}
    points = result.obstacle_points
    seen = obstacle_ids[points.pixel_xy[:, 1], points.pixel_xy[:, 0]].astype(np.int64)
    best: dict[int, tuple[int, Any]] = {}  # scene obstacle id: (points on it, found one)
    false = 0
    for found in result.obstacles:
        ids = seen[points.obstacle_id == found.id]
        on = ids[ids >= 0]
        if ids.size == 0 or on.size < MATCH_SHARE * ids.size:
            false += 1
            continue
        values, counts = np.unique(on, return_counts=True)
        k = int(np.argmax(counts))
        target = int(values[k])
        if target not in best or counts[k] > best[target][0]:
            best[target] = (int(counts[k]), found)
    judged = [o for o in obstacles if o.height_m >= params.obstacle_min_height_m
              and o.distance_m <= DETECT_RANGE_M and o.visible_pixels >= DETECT_MIN_PIXELS]
    errors = []
    for o in judged:
        if o.id in best:
            found = best[o.id][1]
            error = math.hypot(-found.left_m - o.x_m, found.forward_m - o.y_m)
            errors.append((error, max(0.25, 0.03 * o.distance_m)))
    return {'judged': len(judged), 'detected': len(errors),
            'placed': sum(e <= t for e, t in errors), 'false_detections': false,
            'position_errors': tuple(errors)}


@dataclass(frozen=True)
class RoadSummary:
    """The road stage over a set of scenes, from one source.

    ``pose_*``: over straight and curved roads (every weather); ``*_max`` the largest error
    in absolute value, ``*_within`` the share of scenes within the target (a lost fit counts
    as not within). ``ramp_*``: over the ramps with a steady grade after the knee (a knee not
    found counts as not within).
    """

    source: str
    scenes: int
    lost: int
    pose_scenes: int
    pitch_max_deg: float
    roll_max_deg: float
    height_max_m: float
    height_mean_m: float
    pose_within: float
    pitch_vs_exact_max_deg: float
    roll_vs_exact_max_deg: float
    height_vs_exact_max_m: float
    ramp_scenes: int
    knee_max_m: float
    knee_within: float
    grade_max_deg: float
    grade_within: float
    clear_frames: int
    false_detections: int
    time_median_ms: float
    judged: int = 0
    detected: int = 0
    placed: int = 0
    position_max_m: float = math.nan
    obstacle_frames: int = 0
    false_on_obstacle_frames: int = 0

    @property
    def recall(self) -> float:
        """Share of the judged obstacles that were found."""
        return self.detected / self.judged if self.judged else math.nan

    @property
    def placed_share(self) -> float:
        """Share of the found judged obstacles placed within the tolerance."""
        return self.placed / self.detected if self.detected else math.nan

    @property
    def false_per_100(self) -> float:
        """False detections per 100 frames without obstacles."""
        return 100.0 * self.false_detections / self.clear_frames if self.clear_frames \
            else math.nan


def _abs_max(values: Sequence[float]) -> float:
    finite = [abs(v) for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def summarize_road(records: Sequence[RoadRecord], source: str) -> RoadSummary:
    """Summarize ``source``'s records."""
    rows = [r for r in records if r.source == source]
    pose = [r for r in rows if r.road in ('straight', 'curve')]
    within = [r.fit_ok and abs(r.pitch_error_deg) <= POSE_PITCH_DEG
              and abs(r.roll_error_deg) <= POSE_ROLL_DEG
              and abs(r.height_error_m) <= POSE_HEIGHT_M for r in pose]
    ramps = [r for r in rows if r.has_ramp]
    heights = [r.height_error_m for r in pose if math.isfinite(r.height_error_m)]
    clear = [r for r in rows if r.scene_obstacles == 0]
    busy = [r for r in rows if r.scene_obstacles > 0]
    errors = [e for r in busy for e, _ in r.position_errors]
    times = [r.time_ms for r in rows if math.isfinite(r.time_ms)]
    return RoadSummary(
        source=source, scenes=len(rows), lost=sum(not r.fit_ok for r in rows),
        pose_scenes=len(pose), pitch_max_deg=_abs_max([r.pitch_error_deg for r in pose]),
        roll_max_deg=_abs_max([r.roll_error_deg for r in pose]),
        height_max_m=_abs_max([r.height_error_m for r in pose]),
        height_mean_m=float(np.mean(heights)) if heights else math.nan,
        pose_within=sum(within) / len(within) if within else math.nan,
        pitch_vs_exact_max_deg=_abs_max([r.pitch_vs_exact_deg for r in pose]),
        roll_vs_exact_max_deg=_abs_max([r.roll_vs_exact_deg for r in pose]),
        height_vs_exact_max_m=_abs_max([r.height_vs_exact_m for r in pose]),
        ramp_scenes=len(ramps), knee_max_m=_abs_max([r.knee_error_m for r in ramps]),
        knee_within=(sum(abs(r.knee_error_m) <= KNEE_M for r in ramps
                         if math.isfinite(r.knee_error_m)) / len(ramps)) if ramps else math.nan,
        grade_max_deg=_abs_max([r.grade_error_deg for r in ramps]),
        grade_within=(sum(abs(r.grade_error_deg) <= GRADE_DEG for r in ramps
                          if math.isfinite(r.grade_error_deg)) / len(ramps))
        if ramps else math.nan,
        clear_frames=len(clear), false_detections=sum(r.obstacles for r in clear),
        time_median_ms=float(np.median(times)) if times else math.nan,
        judged=sum(r.judged for r in busy), detected=sum(r.detected for r in busy),
        placed=sum(r.placed for r in busy), position_max_m=max(errors, default=math.nan),
        obstacle_frames=len(busy),
        false_on_obstacle_frames=sum(r.false_detections for r in busy))


def road_targets(records: Sequence[RoadRecord], source: str = 'improved') -> list[Target]:
    """Check the issue's road targets for ``source``."""
    from .tables import Target  # tables imports the runner, which imports this module

    if not any(r.source == source for r in records):
        return []
    s = summarize_road(records, source)
    return [
        Target(ROAD_TARGETS[0], 'every straight and curved scene',
               f'{_pct(s.pose_within)} of {s.pose_scenes} (max {s.pitch_max_deg:.2f} / '
               f'{s.roll_max_deg:.2f} deg, {100 * s.height_max_m:.1f} cm)',
               s.pose_within == 1.0),
        Target(ROAD_TARGETS[1], 'every ramp',
               f'knee {_pct(s.knee_within)}, grade {_pct(s.grade_within)} of {s.ramp_scenes} '
               f'(max {s.knee_max_m:.2f} m, {s.grade_max_deg:.2f} deg)',
               s.knee_within == 1.0 and s.grade_within == 1.0),
        Target(ROAD_TARGETS[2], '>= 98 %', f'{_pct(s.recall)} ({s.detected} of {s.judged} in '
               f'{s.obstacle_frames} frames)', s.judged > 0 and s.recall >= RECALL),
        Target(ROAD_TARGETS[3], 'every one', f'{_pct(s.placed_share)} ({s.placed} of '
               f'{s.detected}; largest error {s.position_max_m:.2f} m)',
               s.detected > 0 and s.placed == s.detected),
        Target(ROAD_TARGETS[4], '<= 1', f'{s.false_per_100:.1f} ({s.false_detections} in '
               f'{s.clear_frames} frames)', s.false_per_100 <= FALSE_PER_100),
    ]


def _pct(share: float) -> str:
    return f'{100.0 * share:.0f} %' if math.isfinite(share) else 'n/a'


def _num(value: float, scale: float = 1.0, digits: int = 2) -> str:
    return f'{scale * value:.{digits}f}' if math.isfinite(value) else 'n/a'


def road_markdown(records: Sequence[RoadRecord]) -> list[str]:
    """Write the road section of results.md: the targets, then a summary per depth source."""
    if not records:
        return []
    sources = list(dict.fromkeys(r.source for r in records))
    lines = ['## The road stage: pose, ramps, obstacles', '',
             "The road stage on the exact depth (the stage alone) and on each method's dense "
             "depth. Pose errors against the rig's mounting (1.3 m above the track's "
             'elevation, 12 deg down, no roll) over the straight and curved scenes; "vs exact" '
             'against the stage on the exact depth, which is what the stereo depth adds. Ramps: '
             'knee and grade after it, on the ramp scenes. Obstacles: those at least 0.25 m '
             'tall, within 15 m, with 200 visible pixels, found and placed (footprint centre); '
             'false detections: obstacles found in the scenes without any (per 100 frames), '
             'and found on no obstacle in the scenes with some.', '']
    if any(r.source == 'improved' for r in records):
        lines += ['Targets (`improved`):', '']
        lines += ['| target | wanted | measured | holds |', '|---|---|---|---|']
        lines += [f'| {t.name} | {t.wanted} | {t.measured} | {"yes" if t.holds else "NO"} |'
                  for t in road_targets(records)]
        lines.append('')
    header = ['source', 'fit lost', 'pitch max deg', 'roll max deg', 'height max cm',
              'height mean cm', 'pose within targets', 'vs exact: pitch / roll deg, height cm',
              'knee max m', 'knee within 0.5 m', 'grade max deg', 'grade within 1 deg',
              'obstacles found', 'placed', 'largest position error m',
              'false detections per 100 frames', 'false in obstacle scenes', 'time median ms']
    lines += ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    for source in sources:
        s = summarize_road(records, source)
        vs = ('' if source == 'exact' else
              f'{_num(s.pitch_vs_exact_max_deg)} / {_num(s.roll_vs_exact_max_deg)}, '
              f'{_num(s.height_vs_exact_max_m, 100, 1)}')
        lines.append('| ' + ' | '.join([
            source, f'{s.lost} of {s.scenes}', _num(s.pitch_max_deg), _num(s.roll_max_deg),
            _num(s.height_max_m, 100, 1), _num(s.height_mean_m, 100, 1), _pct(s.pose_within),
            vs, _num(s.knee_max_m), _pct(s.knee_within), _num(s.grade_max_deg),
            _pct(s.grade_within), f'{s.detected} of {s.judged}', f'{s.placed}',
            _num(s.position_max_m), f'{_num(s.false_per_100, 1, 1)} ({s.false_detections})',
            f'{s.false_on_obstacle_frames} in {s.obstacle_frames}',
            _num(s.time_median_ms, 1, 1)]) + ' |')
    lines.append('')
    return lines

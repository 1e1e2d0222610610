"""The road stage as one stateful object: a depth map and a calibration in, a RoadResult out.

Per frame (the CPU time of each step is that of 30 renderer frames of the interpolate map on
the project's 2-core VM, the lower figure with it lightly loaded, the higher at a load of 4;
the whole stage took 7 to 15 ms of CPU there, and 0.11 to 0.16 of the pipeline's time on one
thread):

1. The depth map as 3-D points, every fourth pixel of every fourth row (:mod:`.points`,
   0.6-1 ms).
2. The road plane under the rig: RANSAC over the points up to ``road_fit_range_m``, then a
   least-squares fit to the points of the corridor ahead (``road_corridor_half_width_m`` either
   side) within ``road_inlier_m`` of the plane, up to three rounds (:mod:`.plane`), and its
   level moved to the median height of those points (0.8-1.3 ms, with the corridor's moments
   0.7-1.1 ms). The fit is lost when too few of the corridor's points lie on the plane, or no
   plausible plane is found.
3. The longitudinal profile in the corridor, from the first whole bin of distance past the
   image's bottom edge, and a ramp's knee (:mod:`.profile`, 1.1-1.8 ms). When a knee
   is found, the plane is fitted again to the road before the vertical curve, so that a ramp
   starting inside the fitting range does not tilt the pose, and the profile measured again.
4. Obstacles: faces standing above the profile (:mod:`.obstacles`: the pass over every second
   pixel 1.8-3 ms, the faces 0.7-1.2 ms, measuring them 0.3-0.4 ms).
5. The occupancy grid (:mod:`.grid`, 0.6-1.1 ms).
6. Smoothing of the pose and the profile over frames (:mod:`.smoothing`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..pipeline.calibration import Calibration
from .errors import RoadInputError
from .evidence import confirming_matches, face_evidence, profile_ahead, side_columns
from .grid import occupancy_grid
from .obstacles import (
    AZIMUTH_BIN_PX,
    FaceTest,
    PassBuffers,
    PointPass,
    PolarGrid,
    describe_obstacle,
    find_obstacle_cells,
    measure_obstacles,
    point_pass,
    profile_height,
)
from .params import RoadParams
from .plane import Plane, corridor_moments, fit_plane, plausible
from .points import RaysCache, depth_points
from .profile import ProfileBins, ProfileFit, bin_levels, fit_profile
from .result import (
    UNKNOWN,
    Obstacle,
    ObstaclePoints,
    RoadGrid,
    RoadPose,
    RoadProfile,
    RoadResult,
)
from .smoothing import RoadSmoother

__all__ = ['RoadEstimator', 'estimate_road']

#: Half width of the band of RANSAC's score, m (the least-squares rounds use road_inlier_m).
RANSAC_BAND_M = 0.08
#: Fewest corridor points near the rig for a fit.
MIN_CORRIDOR_POINTS = 50
#: The plane is fitted again before a knee only with this much road before the curve, m.
MIN_ROAD_BEFORE_KNEE_M = 2.0
#: Points nearer than this (forward) are not obstacles: the bonnet, the camera's own mount.
MIN_OBSTACLE_FORWARD_M = 0.3
_LS_ROUNDS = 3
#: A round that moves the plane less than this ends the rounds (0.1 mm, 0.001 deg).
_SETTLED_M = 1e-4
_SETTLED_COS = math.cos(math.radians(0.001))
#: Points this much beyond the fitting range are candidates too (the plane's tilt moves them).
_CANDIDATE_MARGIN_M = 0.3
#: The polar grid reaches this much beyond the image's widest azimuth.
_AZIMUTH_MARGIN = 0.05


@dataclass(frozen=True)
class _Fit:
    plane: Plane
    inliers: int
    share: float


class RoadEstimator:
    """The road stage, with what it carries from frame to frame.

    It keeps the last good plane (RANSAC tries it first), the smoothed pose and profile, and
    the ray slopes of the sampled pixels. A frame whose fit is lost restarts the smoothing.

    Parameters
    ----------
    params : RoadParams, optional
        Defaults: :class:`RoadParams`'s.
    seed : int
        Seed of RANSAC's draws: the same frames give the same results.

    """

    def __init__(self, params: RoadParams | None = None, *, seed: int = 0) -> None:
        self.params = params if params is not None else RoadParams()
        self._rng = np.random.default_rng(seed)
        self._seed = seed
        self._rays = RaysCache()
        self._buffers = PassBuffers()
        self._smoother = RoadSmoother(self.params.road_smoothing_s)
        self._last_plane: Plane | None = None
        self._tracked = 0
        self._bins = ProfileBins(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64))

    def reset(self) -> None:
        """Forget the past frames (the next one starts afresh)."""
        self._smoother = RoadSmoother(self.params.road_smoothing_s)
        self._last_plane = None
        self._tracked = 0
        self._rng = np.random.default_rng(self._seed)

    def update(self, depth_m: NDArray[np.floating], calibration: Calibration, *,
               stamp_ns: int | None = None,
               images: tuple[NDArray[Any], NDArray[Any]] | None = None,
               matches: tuple[NDArray[Any], NDArray[Any]] | None = None) -> RoadResult:
        """Run the road stage on one depth map.

        Parameters
        ----------
        depth_m : ndarray of float32, shape (H, W)
            Depth along the left optical axis, metres, NaN where unknown (the pipeline's
            ``depth_m``).
        calibration : Calibration
            Of the left camera.
        stamp_ns : int, optional
            The frame's stamp; without one the frame is not smoothed with the others.
        images : (ndarray, ndarray), optional
            The rectified left and right images the depth map was made from (RGB or grey,
            of its size): each obstacle is checked against them (:mod:`.evidence`,
            ``obstacle_image_check``). Without them the obstacles are not checked.
        matches : (ndarray, ndarray), optional
            The sparse matches the depth map was made with: left points (M, 2) and depths (M,),
            m. An obstacle none of them confirms needs ``obstacle_unconfirmed_margin`` of the
            images' word (with the images only).

        Raises
        ------
        RoadInputError
            If the depth map is not 2-D, its principal point lies outside it, the images are
            not of its size, or the matches' points and depths do not agree.

        """
        p = self.params
        start = time.perf_counter()
        timings: dict[str, float] = {}

        def lap(name: str, mark: float) -> float:
            now = time.perf_counter()
            timings[name] = timings.get(name, 0.0) + 1e3 * (now - mark)
            return now

        depth = np.asarray(depth_m)
        if depth.ndim == 2 and not (0 <= calibration.cx_px <= depth.shape[1]
                                    and 0 <= calibration.cy_px <= depth.shape[0]):
            msg = (f'the principal point ({calibration.cx_px:g}, {calibration.cy_px:g}) lies '
                   f'outside the {depth.shape[1]}x{depth.shape[0]} depth map: wrong calibration '
                   f'for it?')
            raise RoadInputError(msg)
        if images is not None:
            for side, image in zip(('left', 'right'), images, strict=True):
                if np.shape(image)[:2] != depth.shape[:2]:
                    msg = (f'the {side} image is {np.shape(image)}, the depth map '
                           f'{depth.shape}: the road stage needs the pair it was made from')
                    raise RoadInputError(msg)
        if matches is not None:
            shapes = (np.shape(matches[0]), np.shape(matches[1]))
            if len(shapes[0]) != 2 or shapes[0][1] != 2 or shapes[1] != (shapes[0][0],):
                msg = (f'the matches need left points (M, 2) and depths (M,), got '
                       f'{shapes[0]} and {shapes[1]}')
                raise RoadInputError(msg)
        mark = time.perf_counter()
        # The plane and the profile are statistics of many points: every second sample does.
        points = depth_points(depth, calibration, stride_px=2 * p.road_sample_stride_px,
                              max_depth_m=1.25 * p.road_max_range_m + 2.0, cache=self._rays)
        mark = lap('points', mark)
        xyz = points.points_m
        fit, reason = self._fit(xyz, max_forward_m=p.road_fit_range_m)
        mark = lap('plane', mark)
        if fit is None:
            return self._lost(reason, depth.shape, points.stride_px, timings, start)
        profile, nearest = self._profile(xyz, fit.plane)
        if profile is not None and profile.has_knee:
            # The ramp begins inside the fitting range: fit the plane to the road before it.
            before = profile.knee_m - 0.5 * profile.curve_length_m
            if before - nearest >= MIN_ROAD_BEFORE_KNEE_M and before < p.road_fit_range_m:
                refit, _ = self._fit(xyz, max_forward_m=before, start=fit.plane)
                if refit is not None:
                    fit = _Fit(refit.plane, fit.inliers, fit.share)
                    profile, _ = self._profile(xyz, fit.plane)
        origin, rotation = fit.plane.frame()
        mark = lap('profile', mark)
        self._last_plane = fit.plane
        obstacles, obstacle_points = self._obstacles(depth, origin, rotation, profile,
                                                     calibration)
        mark = lap('obstacles', mark)
        dismissed = 0
        if images is not None and p.obstacle_image_check and obstacles:
            kept, obstacle_points = self._check_faces(obstacles, obstacle_points, depth,
                                                      images, calibration, origin, rotation,
                                                      p.road_sample_stride_px, matches,
                                                      profile)
            dismissed = len(obstacles) - len(kept)
            obstacles = kept
            mark = lap('evidence', mark)
        obstacle_xy = obstacle_points.road_m[:, :2].astype(np.float64)
        grid = occupancy_grid(depth, calibration, origin_m=origin, rotation=rotation,
                              profile=_profile_tuple(profile), obstacle_xy_m=obstacle_xy,
                              obstacle_px=obstacle_points.pixel_xy,
                              stride_px=p.road_sample_stride_px, range_m=p.road_max_range_m,
                              width_m=p.road_grid_width_m, cell_m=p.road_grid_cell_m,
                              min_height_m=p.obstacle_min_height_m)
        mark = lap('grid', mark)
        smooth_plane, smooth_profile = self._smoother.update(fit.plane, profile, stamp_ns)
        self._tracked += 1
        frame_pose = _pose(fit.plane, fit)
        pose = _pose(smooth_plane, fit)
        measured = self._profile_result(smooth_profile) if smooth_profile is not None else None
        lap('smoothing', mark)
        timings['total'] = 1e3 * (time.perf_counter() - start)
        return RoadResult(fit_ok=True, lost_reason='', pose=pose, frame_pose=frame_pose,
                          profile=measured, obstacles=tuple(obstacles),
                          obstacle_points=obstacle_points, grid=grid,
                          frames_tracked=self._tracked, stride_px=points.stride_px,
                          dismissed=dismissed, timings_ms=timings)

    # Steps ---------------------------------------------------------------------------------

    def _fit(self, xyz: NDArray[np.float32], *, max_forward_m: float,
             start: Plane | None = None) -> tuple[_Fit | None, str]:
        """Fit the plane of the corridor ahead, up to ``max_forward_m``; or say why not."""
        p = self.params
        max_tilt = math.radians(p.road_max_tilt_deg)
        margin = _CANDIDATE_MARGIN_M
        near = xyz[xyz[:, 2] <= max_forward_m + margin]
        plane = start
        if plane is None:
            if near.shape[0] < MIN_CORRIDOR_POINTS:
                return None, (f'{near.shape[0]} depth points within {max_forward_m:g} m, '
                              f'fewer than {MIN_CORRIDOR_POINTS}')
            found = fit_plane(near, inlier_m=RANSAC_BAND_M, max_tilt_rad=max_tilt,
                              rng=self._rng, prior=self._last_plane, refine=False)
            if found is None:
                return None, 'no plane that could be the road under the rig'
            plane = found.plane
        half = p.road_corridor_half_width_m
        inliers, share = 0, math.nan
        for _ in range(_LS_ROUNDS):
            total, inliers, sums, products = corridor_moments(
                near, plane, max_forward_m=max_forward_m, half_width_m=half,
                band_m=p.road_inlier_m)
            if total < MIN_CORRIDOR_POINTS:
                return None, (f'{total} depth points in the corridor ahead, fewer than '
                              f'{MIN_CORRIDOR_POINTS}')
            share = inliers / total
            refit = Plane.from_moments(inliers, sums, products)
            if refit is None or not plausible(refit, max_tilt):
                return None, 'the corridor ahead is not a plausible road plane'
            settled = (abs(refit.offset_m - plane.offset_m) < _SETTLED_M
                       and float(refit.normal @ plane.normal) > _SETTLED_COS)
            plane = refit
            if settled:  # the inliers of the next round would be these
                break
        if share < p.road_min_inlier_share:
            return None, (f"{100 * share:.0f}% of the corridor's points on the road plane, "
                          f'fewer than {100 * p.road_min_inlier_share:.0f}%')
        # The level: the median height of the corridor's road, not its mean. Half the road
        # surface lies above the plane and half below: with ruts below and a grassy ridge
        # above, the level of the surface between them, whatever the ridge's height.
        forward, left, up = _road_coordinates(near, plane)
        on_road = ((forward > 0) & (forward <= max_forward_m) & (np.abs(left) <= half)
                   & (np.abs(up) <= np.float32(p.road_inlier_m)))
        if on_road.any():
            plane = Plane(normal=plane.normal,
                          offset_m=plane.offset_m - _quantile(up[on_road], 0.5))
        return _Fit(plane, inliers, share), ''

    def _profile(self, xyz: NDArray[np.float32],
                 plane: Plane) -> tuple[ProfileFit | None, float]:
        """Fit the profile of the corridor's points; return it and the nearest point ahead."""
        p = self.params
        forward, left, up = _road_coordinates(xyz, plane)
        corridor = np.abs(left) <= np.float32(p.road_corridor_half_width_m)
        ahead = forward[corridor]
        positive = ahead[ahead > 0]
        nearest = _quantile(positive, 0.01) if positive.size else 0.0
        # The bin the image's bottom edge cuts sees only what stands highest in it (the
        # ridge's top comes into view nearer than the ruts): the bins begin after it.
        edge = p.road_profile_bin_m * math.ceil(nearest / p.road_profile_bin_m)
        kept = ahead >= np.float32(edge)
        self._bins = bin_levels(ahead[kept], up[corridor][kept], start_m=0.0,
                                stop_m=p.road_max_range_m, bin_m=p.road_profile_bin_m,
                                band_m=p.road_inlier_m)
        return fit_profile(self._bins, min_grade_change_rad=math.radians(
            p.road_knee_min_grade_deg)), nearest

    def _profile_result(self, fit: ProfileFit) -> RoadProfile:
        centre, _, level, count = self._bins
        measured = count > 0
        last = float(centre[measured][-1]) if measured.any() else float(centre[-1])
        return RoadProfile(
            distance_m=centre, height_m=level,
            slope_deg=np.degrees(np.arctan(fit.grade(centre))), points=count,
            knee_distance_m=fit.knee_m,
            knee_length_m=fit.curve_length_m if fit.has_knee else math.nan,
            grade_before_deg=math.degrees(math.atan(fit.grade_before)),
            grade_after_deg=math.degrees(math.atan(fit.grade_after)),
            slope_ahead_deg=float(np.degrees(np.arctan(fit.grade(np.array([last])))[0])),
            residual_m=fit.residual_m)

    def _obstacles(self, depth: NDArray[np.floating], origin: NDArray[np.float64],
                   rotation: NDArray[np.float64], profile: ProfileFit | None,
                   calibration: Calibration) -> tuple[list[Obstacle], ObstaclePoints]:
        p = self.params
        width = depth.shape[1]
        widest = max(calibration.cx_px, width - calibration.cx_px) / calibration.fx_px
        grid = PolarGrid(focal_baseline_px_m=calibration.focal_baseline_px_m,
                         disparity_bin_px=p.obstacle_disparity_bin_px,
                         tan_bin=AZIMUTH_BIN_PX / calibration.fx_px,
                         max_tan=widest * (1.0 + _AZIMUTH_MARGIN), max_range_m=p.road_max_range_m)
        spec = PointPass(fx_px=calibration.fx_px, fy_px=calibration.fy_px,
                         cx_px=calibration.cx_px, cy_px=calibration.cy_px,
                         stride_px=p.road_sample_stride_px, origin_m=origin, rotation=rotation,
                         profile=_profile_tuple(profile), min_forward_m=MIN_OBSTACLE_FORWARD_M,
                         max_range_m=p.road_max_range_m, half_width_m=0.5 * p.road_grid_width_m,
                         clearance_m=p.obstacle_max_height_m, grid=grid,
                         min_kept_m=0.5 * p.obstacle_min_height_m)
        points = point_pass(depth, spec, self._buffers)
        cells = find_obstacle_cells(points, grid=grid, test=FaceTest(
            min_height_m=p.obstacle_min_height_m, max_base_m=p.obstacle_max_base_m,
            min_face_px=p.obstacle_min_face_px, fy_px=calibration.fy_px))
        found, members = measure_obstacles(cells, points, stride_px=p.road_sample_stride_px,
                                           focal_px=calibration.fx_px,
                                           min_pixels=p.obstacle_min_pixels)
        x, y = points.forward_m[members], points.left_m[members]
        h = points.height_m[members]
        up = h + profile_height(x, _profile_tuple(profile))
        road = np.stack([x, y, up], axis=1).astype(np.float32)
        optical = (road.astype(np.float64) @ rotation.T + origin).astype(np.float32)
        pixels = np.stack([points.u_px[members], points.v_px[members]], axis=1)
        return found, ObstaclePoints(points_m=optical, road_m=road, height_m=h,
                                     obstacle_id=cells.point_label[members],
                                     pixel_xy=pixels.astype(np.int32))

    def _check_faces(self, obstacles: list[Obstacle], points: ObstaclePoints,
                     depth: NDArray[np.floating], images: tuple[NDArray[Any], NDArray[Any]],
                     calibration: Calibration, origin: NDArray[np.float64],
                     rotation: NDArray[np.float64], stride_px: int,
                     matches: tuple[NDArray[Any], NDArray[Any]] | None,
                     profile: ProfileFit | None) -> tuple[list[Obstacle], ObstaclePoints]:
        """Drop the obstacles the images explain as the ground and peel the sides they deny.

        The rest are numbered 1, 2, ... by distance.
        """
        left, right = images
        far_grade = profile.grade_after if profile is not None else 0.0
        profile_m = profile_ahead((self._bins.centre_m, self._bins.level_m), far_grade,
                                  reach_m=self.params.road_max_range_m)
        margin = self.params.obstacle_image_margin
        confirmed = (confirming_matches(matches, points, depth, calibration, stride_px)
                     if matches is not None else None)
        survivors: list[tuple[Obstacle, NDArray[np.intp]]] = []
        for obstacle in obstacles:
            members = np.flatnonzero(points.obstacle_id == obstacle.id)
            evidence = face_evidence(left, right, depth, points.pixel_xy[members], stride_px,
                                     calibration, origin, rotation, profile_m)
            needed = margin
            if confirmed is not None and confirmed[obstacle.id] == 0:
                needed = max(margin, self.params.obstacle_unconfirmed_margin)
            if evidence.is_ground(needed):
                continue
            if self.params.obstacle_side_check:
                obstacle, members = self._peel_sides(obstacle, members, points, images, depth,
                                                     calibration, stride_px)
            survivors.append((obstacle, members))
        survivors.sort(key=lambda item: item[0].distance_m)
        kept = [replace(obstacle, id=number) for number, (obstacle, _) in
                enumerate(survivors, start=1)]
        members = np.concatenate([np.zeros(0, np.intp), *(m for _, m in survivors)])
        new_id = np.repeat(np.arange(1, len(survivors) + 1, dtype=np.int32),
                           [m.size for _, m in survivors])
        return kept, ObstaclePoints(
            points_m=points.points_m[members], road_m=points.road_m[members],
            height_m=points.height_m[members], obstacle_id=new_id,
            pixel_xy=points.pixel_xy[members])

    def _peel_sides(self, obstacle: Obstacle, members: NDArray[np.intp],
                    points: ObstaclePoints, images: tuple[NDArray[Any], NDArray[Any]],
                    depth: NDArray[np.floating], calibration: Calibration,
                    stride_px: int) -> tuple[Obstacle, NDArray[np.intp]]:
        """Return the obstacle without the side columns the images deny, measured again.

        Unchanged when nothing is peeled, or too little (``obstacle_min_pixels``) would stay.
        """
        keep = side_columns(images[0], images[1], depth, points.pixel_xy[members], stride_px,
                            calibration, self.params.obstacle_side_margin)
        if keep.all() or keep.sum() * stride_px ** 2 < self.params.obstacle_min_pixels:
            return obstacle, members
        members = members[keep]
        road = points.road_m[members]
        pixels = points.pixel_xy[members]
        return describe_obstacle(road[:, 0], road[:, 1], points.height_m[members],
                                 pixels[:, 0], pixels[:, 1], stride_px=stride_px,
                                 focal_px=calibration.fx_px), members

    def _lost(self, reason: str, shape: tuple[int, ...], stride_px: int,
              timings: dict[str, float], start: float) -> RoadResult:
        p = self.params
        self._smoother.reset()
        self._last_plane = None
        self._tracked = 0
        columns = max(int(math.ceil(p.road_max_range_m / p.road_grid_cell_m)), 1)
        rows = max(int(math.ceil(p.road_grid_width_m / p.road_grid_cell_m)), 1)
        grid = RoadGrid(cells=np.full((rows, columns), UNKNOWN, np.int8),
                        cell_m=p.road_grid_cell_m, origin_forward_m=0.0,
                        origin_left_m=-0.5 * rows * p.road_grid_cell_m)
        timings['total'] = 1e3 * (time.perf_counter() - start)
        return RoadResult(fit_ok=False, lost_reason=reason, pose=None, frame_pose=None,
                          profile=None, obstacles=(), obstacle_points=ObstaclePoints.empty(),
                          grid=grid, frames_tracked=0,
                          stride_px=stride_px, timings_ms=timings)


def _road_coordinates(points: NDArray[np.floating], plane: Plane) -> tuple[
        NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Forward, left and up coordinates (float32) of ``points`` (N, 3) in ``plane``'s frame."""
    origin, rotation = plane.frame()
    p = np.asarray(points, np.float32)
    o, r = origin.astype(np.float32), rotation.astype(np.float32)
    dx, dy, dz = p[:, 0] - o[0], p[:, 1] - o[1], p[:, 2] - o[2]
    return (dx * r[0, 0] + dy * r[1, 0] + dz * r[2, 0], dx * r[0, 1] + dy * r[1, 1]
            + dz * r[2, 1], dx * r[0, 2] + dy * r[1, 2] + dz * r[2, 2])


def _quantile(values: NDArray[np.floating], share: float) -> float:
    """Return numpy's default (linear) quantile of ``values`` (not empty), from a partition.

    np.median and np.percentile took 0.4-0.6 ms on the 15000 float32 heights of a frame,
    a partition 0.05 ms.
    """
    last = values.shape[0] - 1
    spot = share * last
    below = int(math.floor(spot))
    above = min(below + 1, last)
    part = np.partition(values, [below, above])
    low, high = float(part[below]), float(part[above])
    return float(low + (spot - below) * (high - low))


def _profile_tuple(profile: ProfileFit | None) -> tuple[float, float, float, float, float]:
    if profile is None:
        return (0.0, 0.0, 0.0, math.nan, 0.0)
    length = profile.curve_length_m if profile.has_knee else 0.0
    return (profile.level_m, profile.grade_before, profile.grade_after, profile.knee_m, length)


def _pose(plane: Plane, fit: _Fit) -> RoadPose:
    return RoadPose(normal=plane.normal, camera_height_m=plane.offset_m,
                    pitch_deg=math.degrees(plane.pitch_rad), roll_deg=math.degrees(plane.roll_rad),
                    inliers=fit.inliers, inlier_share=fit.share)


def estimate_road(depth_m: NDArray[np.floating], calibration: Calibration,
                  params: RoadParams | None = None, *,
                  images: tuple[NDArray[Any], NDArray[Any]] | None = None,
                  matches: tuple[NDArray[Any], NDArray[Any]] | None = None) -> RoadResult:
    """Run the road stage once on a depth map (see :meth:`RoadEstimator.update`)."""
    return RoadEstimator(params).update(depth_m, calibration, images=images, matches=matches)

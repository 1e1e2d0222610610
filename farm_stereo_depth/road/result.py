"""What the road stage returns for one depth map: pose, profile, obstacles, occupancy grid.

Frames. The left optical frame is REP 103's (x right, y down, z forward). The road frame has its
origin on the road below the left camera (the foot of the perpendicular from the camera to the
road plane), x forward (the optical axis projected on the road), y left and z up: a point ``p``
of the optical frame is ``rotation.T @ (p - origin_m)`` in it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from .plane import Plane

__all__ = ['FREE', 'OBSTACLE', 'UNKNOWN', 'Obstacle', 'ObstaclePoints', 'RoadGrid', 'RoadPose',
           'RoadProfile', 'RoadResult']

#: Occupancy grid values, as nav_msgs/OccupancyGrid and Nav2's costmaps read them.
FREE, OBSTACLE, UNKNOWN = 0, 100, -1


@dataclass(frozen=True)
class RoadPose:
    """The road plane under the rig and the camera's pose on it.

    Attributes
    ----------
    normal : ndarray of float64, shape (3,)
        Unit normal of the road in the left optical frame, pointing up.
    camera_height_m : float
        Height of the left camera's optical centre above the road.
    pitch_deg : float
        Downward pitch of the optical axis against the road (positive: looking down).
    roll_deg : float
        Roll of the camera about its optical axis against the road (positive: the image's
        right side down; REP 103's positive rotation about the forward axis).
    inliers : int
        Depth points the plane was fitted to (sampled, see ``RoadResult.stride_px``).
    inlier_share : float
        Their share of the candidate points near the rig, 0..1.

    """

    normal: NDArray[np.float64]
    camera_height_m: float
    pitch_deg: float
    roll_deg: float
    inliers: int
    inlier_share: float

    def frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Origin (3,) and rotation (3, 3) of the road frame in the optical frame."""
        return Plane(normal=self.normal, offset_m=self.camera_height_m).frame()


@dataclass(frozen=True)
class RoadProfile:
    """The longitudinal profile ahead, in the road frame.

    Slopes and grades are angles of the road against the road plane under the rig (positive:
    rising ahead).

    Attributes
    ----------
    distance_m : ndarray of float64, shape (B,)
        Forward distance of each bin's centre.
    height_m : ndarray of float64, shape (B,)
        Measured level of the road in each bin, above the road plane; NaN where unseen.
    slope_deg : ndarray of float64, shape (B,)
        Slope of the fitted profile at each bin.
    points : ndarray of int64, shape (B,)
        Depth points each bin's level was measured on.
    knee_distance_m : float
        Forward distance of the ramp's knee (where the grades before and after meet); NaN when
        the grade does not change.
    knee_length_m : float
        Length of the vertical curve around the knee (0: a sharp knee); NaN without a knee.
    grade_before_deg, grade_after_deg : float
        Slope of the road before and after the knee (equal without a knee).
    slope_ahead_deg : float
        Slope of the fitted profile at the farthest distance measured.
    residual_m : float
        RMS distance of the measured levels from the fitted profile.

    """

    distance_m: NDArray[np.float64]
    height_m: NDArray[np.float64]
    slope_deg: NDArray[np.float64]
    points: NDArray[np.int64]
    knee_distance_m: float
    knee_length_m: float
    grade_before_deg: float
    grade_after_deg: float
    slope_ahead_deg: float
    residual_m: float

    @property
    def has_knee(self) -> bool:
        """Whether a ramp's knee was found."""
        return math.isfinite(self.knee_distance_m)

    @property
    def ramp_grade_deg(self) -> float:
        """The change of slope at the knee: the ramp's grade against the road under the rig."""
        return self.grade_after_deg - self.grade_before_deg if self.has_knee else 0.0


@dataclass(frozen=True)
class Obstacle:
    """One obstacle standing on the road.

    Positions are on the road, in the road frame: ``forward_m`` along x, ``left_m`` along y
    (positive left).

    Attributes
    ----------
    id : int
        1, 2, ... in the order of distance.
    forward_m, left_m : float
        Centre of what is seen of it on the road: its face, and what it carries behind (the
        top of a bale or a trailer seen from above).
    width_m : float
        Its extent across the road (along y).
    height_m : float
        Height of its top above the road.
    distance_m : float
        Distance on the road from the road frame's origin to its near side (the tenth
        percentile of its points' distances, which the depth's noise does not pull in).
    pixels : int
        Depth pixels of the left image behind it.
    bbox_px : (int, int, int, int)
        Its box in the left image: x min, y min, x max, y max (inclusive).

    """

    id: int
    forward_m: float
    left_m: float
    width_m: float
    height_m: float
    distance_m: float
    pixels: int
    bbox_px: tuple[int, int, int, int]


@dataclass(frozen=True)
class ObstaclePoints:
    """The depth points on the obstacles' faces (sampled, see ``RoadResult.stride_px``).

    Attributes
    ----------
    points_m : ndarray of float32, shape (N, 3)
        In the left optical frame.
    road_m : ndarray of float32, shape (N, 3)
        In the road frame (forward, left, up).
    height_m : ndarray of float32, shape (N,)
        Height above the road (its profile) under each point.
    obstacle_id : ndarray of int32, shape (N,)
        The :attr:`Obstacle.id` each point belongs to.
    pixel_xy : ndarray of int32, shape (N, 2)
        Its pixel (x, y) in the left image.

    """

    points_m: NDArray[np.float32]
    road_m: NDArray[np.float32]
    height_m: NDArray[np.float32]
    obstacle_id: NDArray[np.int32]
    pixel_xy: NDArray[np.int32]

    @staticmethod
    def empty() -> ObstaclePoints:
        """No point."""
        return ObstaclePoints(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32),
                              np.zeros(0, np.float32), np.zeros(0, np.int32),
                              np.zeros((0, 2), np.int32))


@dataclass(frozen=True)
class RoadGrid:
    """An occupancy grid on the road, in the road frame.

    Cell ``cells[i, j]`` covers forward ``origin_forward_m + j * cell_m`` to one cell more, and
    left ``origin_left_m + i * cell_m`` to one cell more: rows go left, columns forward, so
    that the array is the row-major data of a nav_msgs/OccupancyGrid whose origin is the
    cell (0, 0)'s corner.

    Attributes
    ----------
    cells : ndarray of int8, shape (rows, columns)
        :data:`FREE` (road seen, nothing on it), :data:`OBSTACLE`, :data:`UNKNOWN`.
    cell_m : float
    origin_forward_m, origin_left_m : float

    """

    cells: NDArray[np.int8]
    cell_m: float
    origin_forward_m: float
    origin_left_m: float


@dataclass(frozen=True)
class RoadResult:
    """Everything the road stage found in one depth map.

    Attributes
    ----------
    fit_ok : bool
        Whether this frame's depth gave a road plane; when not, ``pose`` and ``profile`` are
        None, there are no obstacles and the grid is unknown, and ``lost_reason`` says why.
    lost_reason : str
        Empty when the fit is good.
    pose : RoadPose or None
        Smoothed over the frames since the last loss of the fit.
    frame_pose : RoadPose or None
        This frame's own fit (what the obstacles and the grid are measured from).
    profile : RoadProfile or None
        Smoothed as the pose.
    obstacles : tuple of Obstacle
    obstacle_points : ObstaclePoints
        The depth points of the obstacles' faces.
    grid : RoadGrid
    frames_tracked : int
        Consecutive frames with a good fit, this one included (0 when lost).
    stride_px : int
        The depth map's sampling step.
    dismissed : int
        Obstacles the images explained as the ground, with the stronger margin where no sparse
        match confirmed them (see :mod:`.evidence`), not reported.
    timings_ms : dict of str to float
        Time of each step, and ``total``.

    """

    fit_ok: bool
    lost_reason: str
    pose: RoadPose | None
    frame_pose: RoadPose | None
    profile: RoadProfile | None
    obstacles: tuple[Obstacle, ...]
    obstacle_points: ObstaclePoints
    grid: RoadGrid
    frames_tracked: int
    stride_px: int
    dismissed: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)

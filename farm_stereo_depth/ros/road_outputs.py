"""The road stage's messages and its diagnostic task: pure functions of a RoadResult.

The node publishes them, and offline bag processing writes them, so both give the same bytes.
``header`` is the left image's: its stamp goes into every message, its frame_id (the left
optical frame) into all but the grid, which is in the road frame named by the ``road_frame``
parameter.

- ``road/pose``: geometry_msgs/PoseStamped, the road frame (origin on the road below the left
  camera, x forward, y left, z up) in the left optical frame: the transform a TF broadcaster
  publishes to place the grid, from the optical frame (parent) to ``road_frame`` (child).
  Not published while the fit is lost (``RoadOutputs.pose`` is None).
- ``road/grid``: nav_msgs/OccupancyGrid in ``road_frame``: 0 free road, 100 obstacle, -1
  unknown, rows going left and columns going forward from the origin corner, as Nav2's
  costmaps read it. All unknown while the fit is lost.
- ``road/obstacles``: sensor_msgs/PointCloud2 of the depth points on the obstacles, left
  optical frame: ``x``, ``y``, ``z``, ``height`` (above the road, m), ``id`` (the obstacle's,
  uint32); 20 bytes a point, little-endian, height 1.
- ``road/markers``: visualization_msgs/MarkerArray for rviz, left optical frame: a DELETEALL,
  then a box and a label per obstacle standing upright on the road, and the road's profile
  ahead as a line (the knee as a sphere).

:func:`road_report` makes the diagnostic task ``road``.
"""

from __future__ import annotations

import array
from dataclasses import dataclass
import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .diagnostics import OK, WARN, TaskReport
from .image_codec import copy_header

if TYPE_CHECKING:
    from ..road import RoadResult

__all__ = [
    'OBSTACLE_CLOUD_DTYPE',
    'RoadOutputs',
    'RoadSummary',
    'build_road_outputs',
    'quaternion_xyzw',
    'road_report',
    'road_summary_of',
]

#: The structured dtype of one point of ``road/obstacles``.
OBSTACLE_CLOUD_DTYPE = np.dtype({'names': ['x', 'y', 'z', 'height', 'id'],
                                 'formats': ['<f4', '<f4', '<f4', '<f4', '<u4'],
                                 'offsets': [0, 4, 8, 12, 16], 'itemsize': 20})
_FLOAT32, _UINT32 = 7, 6
#: Depth of a marker's box along the road (the face seen says nothing of it), m.
_BOX_DEPTH_M = 0.3
_OBSTACLE_RGBA = (1.0, 0.25, 0.1, 0.7)
_PROFILE_RGBA = (0.1, 0.8, 0.2, 1.0)
_TEXT_HEIGHT_M = 0.3


class RoadOutputs(NamedTuple):
    """The four messages of one road result (``pose`` None while the fit is lost)."""

    pose: Any
    grid: Any
    obstacles: Any
    markers: Any


def quaternion_xyzw(rotation: NDArray[np.floating]) -> tuple[float, float, float, float]:
    """Return the unit quaternion (x, y, z, w) of a 3x3 rotation matrix, with w >= 0."""
    m = np.asarray(rotation, np.float64)
    trace = float(m[0, 0] + m[1, 1] + m[2, 2])
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (float(m[2, 1] - m[1, 2]) / s, float(m[0, 2] - m[2, 0]) / s,
             float(m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + float(m[i, i] - m[j, j] - m[k, k]), 1e-300))
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = float(m[j, i] + m[i, j]) / s
        v[k] = float(m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], float(m[k, j] - m[j, k]) / s)
    norm = math.sqrt(sum(c * c for c in q))
    x, y, z, w = (c / norm for c in q)
    return (x, y, z, w) if w >= 0 else (-x, -y, -z, -w)


def _stamped(header: Any, frame_id: str | None = None) -> Any:
    out = copy_header(header)
    if frame_id is not None:
        out.frame_id = frame_id
    return out


def _pose(result: RoadResult, header: Any) -> Any:
    from geometry_msgs.msg import PoseStamped

    if not result.fit_ok or result.pose is None:
        return None
    origin, rotation = result.pose.frame()
    msg = PoseStamped()
    msg.header = _stamped(header)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in origin)
    q = quaternion_xyzw(rotation)
    msg.pose.orientation.x, msg.pose.orientation.y = q[0], q[1]
    msg.pose.orientation.z, msg.pose.orientation.w = q[2], q[3]
    return msg


def _grid(result: RoadResult, header: Any, road_frame: str) -> Any:
    from nav_msgs.msg import OccupancyGrid

    grid = result.grid
    msg = OccupancyGrid()
    msg.header = _stamped(header, road_frame)
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(grid.cell_m)
    rows, columns = grid.cells.shape
    msg.info.width = int(columns)
    msg.info.height = int(rows)
    msg.info.origin.position.x = float(grid.origin_forward_m)
    msg.info.origin.position.y = float(grid.origin_left_m)
    msg.info.origin.orientation.w = 1.0
    data = array.array('b')
    data.frombytes(np.ascontiguousarray(grid.cells, np.int8).tobytes())
    msg.data = data
    return msg


def _obstacle_cloud(result: RoadResult, header: Any) -> Any:
    from sensor_msgs.msg import PointCloud2, PointField

    points = result.obstacle_points
    count = int(points.points_m.shape[0])
    cloud = np.empty(count, OBSTACLE_CLOUD_DTYPE)
    cloud['x'] = points.points_m[:, 0]
    cloud['y'] = points.points_m[:, 1]
    cloud['z'] = points.points_m[:, 2]
    cloud['height'] = points.height_m
    cloud['id'] = points.obstacle_id.astype(np.uint32)
    msg = PointCloud2()
    msg.header = _stamped(header)
    msg.height = 1
    msg.width = count
    fields: dict[str, Any] = dict(OBSTACLE_CLOUD_DTYPE.fields or {})
    msg.fields = [PointField(name=name, offset=int(fields[name][1]),
                             datatype=_UINT32 if name == 'id' else _FLOAT32, count=1)
                  for name in OBSTACLE_CLOUD_DTYPE.names or ()]
    msg.is_bigendian = False
    msg.point_step = OBSTACLE_CLOUD_DTYPE.itemsize
    msg.row_step = OBSTACLE_CLOUD_DTYPE.itemsize * count
    msg.is_dense = True
    data = array.array('B')
    data.frombytes(cloud.tobytes())
    msg.data = data
    return msg


def _markers(result: RoadResult, header: Any) -> Any:
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    stamp_header = _stamped(header)
    out = MarkerArray()
    clear = Marker()
    clear.header = stamp_header
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    if not result.fit_ok or result.pose is None:
        return out
    origin, rotation = result.frame_pose.frame() if result.frame_pose else result.pose.frame()
    q = quaternion_xyzw(rotation)

    def at(road_xyz: tuple[float, float, float]) -> tuple[float, float, float]:
        p = origin + rotation @ np.asarray(road_xyz, np.float64)
        return float(p[0]), float(p[1]), float(p[2])

    def marker(ns: str, ident: int, kind: int, rgba: tuple[float, float, float, float]) -> Any:
        m = Marker()
        m.header = stamp_header
        m.ns, m.id, m.type, m.action = ns, ident, kind, Marker.ADD
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        m.pose.orientation.x, m.pose.orientation.y = q[0], q[1]
        m.pose.orientation.z, m.pose.orientation.w = q[2], q[3]
        return m

    profile = result.profile
    for obstacle in result.obstacles:
        base = 0.0
        if profile is not None:
            base = float(np.interp(obstacle.forward_m, profile.distance_m,
                                   np.nan_to_num(profile.height_m, nan=0.0)))
        box = marker('road_obstacles', obstacle.id, Marker.CUBE, _OBSTACLE_RGBA)
        box.pose.position.x, box.pose.position.y, box.pose.position.z = at(
            (obstacle.forward_m + 0.5 * _BOX_DEPTH_M, obstacle.left_m,
             base + 0.5 * obstacle.height_m))
        box.scale.x = _BOX_DEPTH_M
        box.scale.y = max(obstacle.width_m, 0.05)
        box.scale.z = max(obstacle.height_m, 0.05)
        out.markers.append(box)
        text = marker('road_obstacle_labels', obstacle.id, Marker.TEXT_VIEW_FACING,
                      (1.0, 1.0, 1.0, 1.0))
        text.pose.position.x, text.pose.position.y, text.pose.position.z = at(
            (obstacle.forward_m, obstacle.left_m, base + obstacle.height_m + 0.3))
        text.scale.z = _TEXT_HEIGHT_M
        text.text = (f'{obstacle.id}: {obstacle.height_m:.2f} m high, '
                     f'{obstacle.distance_m:.1f} m')
        out.markers.append(text)
    if profile is not None:
        line = marker('road_profile', 0, Marker.LINE_STRIP, _PROFILE_RGBA)
        line.pose.orientation.x = line.pose.orientation.y = line.pose.orientation.z = 0.0
        line.pose.orientation.w = 1.0
        line.scale.x = 0.05
        for distance, height in zip(profile.distance_m, profile.height_m, strict=True):
            if math.isfinite(float(height)):
                x, y, z = at((float(distance), 0.0, float(height)))
                line.points.append(Point(x=x, y=y, z=z))
        if len(line.points) >= 2:
            out.markers.append(line)
        if profile.has_knee:
            knee = marker('road_knee', 0, Marker.SPHERE, (1.0, 0.9, 0.1, 1.0))
            height = float(np.interp(profile.knee_distance_m, profile.distance_m,
                                     np.nan_to_num(profile.height_m, nan=0.0)))
            knee.pose.position.x, knee.pose.position.y, knee.pose.position.z = at(
                (profile.knee_distance_m, 0.0, height))
            knee.scale.x = knee.scale.y = knee.scale.z = 0.3
            out.markers.append(knee)
    return out


def build_road_outputs(result: RoadResult, header: Any, *, road_frame: str) -> RoadOutputs:
    """Build road/pose, road/grid, road/obstacles and road/markers of one road result.

    Parameters
    ----------
    result : RoadResult
        What the road stage found for the pair.
    header : std_msgs/Header or any object with ``stamp.sec``, ``stamp.nanosec``, ``frame_id``
        The left image's header.
    road_frame : str
        frame_id of the grid (the node's ``road_frame`` parameter).

    """
    return RoadOutputs(pose=_pose(result, header), grid=_grid(result, header, road_frame),
                       obstacles=_obstacle_cloud(result, header),
                       markers=_markers(result, header))


@dataclass(frozen=True)
class RoadSummary:
    """What the diagnostics keep of one road result."""

    fit_ok: bool
    lost_reason: str
    pitch_deg: float
    roll_deg: float
    camera_height_m: float
    slope_ahead_deg: float
    knee_distance_m: float
    ramp_grade_deg: float
    obstacles: int
    nearest_obstacle_m: float
    inliers: int
    inlier_share: float
    frames_tracked: int
    time_ms: float
    dismissed: int = 0


def road_summary_of(result: RoadResult) -> RoadSummary:
    """Keep what the diagnostics need of a RoadResult."""
    nan = math.nan
    pose, profile = result.pose, result.profile
    return RoadSummary(
        fit_ok=bool(result.fit_ok), lost_reason=str(result.lost_reason),
        pitch_deg=pose.pitch_deg if pose else nan, roll_deg=pose.roll_deg if pose else nan,
        camera_height_m=pose.camera_height_m if pose else nan,
        slope_ahead_deg=profile.slope_ahead_deg if profile else nan,
        knee_distance_m=profile.knee_distance_m if profile else nan,
        ramp_grade_deg=profile.ramp_grade_deg if profile else nan,
        obstacles=len(result.obstacles),
        nearest_obstacle_m=min((o.distance_m for o in result.obstacles), default=nan),
        inliers=pose.inliers if pose else 0, inlier_share=pose.inlier_share if pose else nan,
        frames_tracked=int(result.frames_tracked),
        time_ms=float(result.timings_ms.get('total', nan)), dismissed=int(result.dismissed))


def road_report(summary: RoadSummary | None) -> TaskReport:
    """Judge the diagnostic task ``road``: the pose, the slope ahead, the obstacles, the fit.

    WARN while the fit is lost (with the reason); OK otherwise, or before the first pair.
    """
    report = TaskReport('road')
    if summary is None:
        report.merge_summary(OK, 'no pair processed yet')
        return report
    if summary.fit_ok:
        message = (f'pitch {summary.pitch_deg:.1f} deg, roll {summary.roll_deg:.1f} deg, '
                   f'height {summary.camera_height_m:.2f} m, {summary.obstacles} obstacles')
        report.merge_summary(OK, message)
    else:
        report.merge_summary(WARN, f'road fit lost: {summary.lost_reason}')
    report.add('Fit', 'ok' if summary.fit_ok else 'lost')
    report.add('Pitch (deg)', summary.pitch_deg)
    report.add('Roll (deg)', summary.roll_deg)
    report.add('Camera height (m)', summary.camera_height_m)
    report.add('Slope ahead (deg)', summary.slope_ahead_deg)
    report.add('Knee distance (m)', summary.knee_distance_m)
    report.add('Ramp grade (deg)', summary.ramp_grade_deg)
    report.add('Obstacles', summary.obstacles)
    report.add('Nearest obstacle (m)', summary.nearest_obstacle_m)
    report.add('Obstacles dismissed as ground by the images', summary.dismissed)
    report.add('Fit inliers', summary.inliers)
    report.add('Fit inlier share', summary.inlier_share)
    report.add('Frames tracked', summary.frames_tracked)
    report.add('Road stage time (ms)', summary.time_ms)
    report.add('Lost reason', summary.lost_reason or 'none')
    return report

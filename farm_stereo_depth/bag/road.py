"""The road stage over a bag: its messages, its columns of ``frames.csv``, its report's grid.

:class:`RoadRun` runs the road stage on each pair's depth map in the order of the pairs (the
smoothing needs them in order, so it runs in the process that writes, whatever the number of
pipeline workers) and builds the node's road messages with
:func:`~farm_stereo_depth.ros.road_outputs.build_road_outputs`. :func:`road_record_from_messages`
reads the same figures back from recorded road messages (what ``make demo`` records from the
node).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .msgtypes import MARKER_ARRAY, OCCUPANCY_GRID, POINT_CLOUD2, POSE_STAMPED

__all__ = ['ROAD_COLUMNS', 'ROAD_TOPICS', 'RoadRecord', 'RoadRun', 'road_record',
           'road_record_from_messages']

#: The road topics (relative to the input namespace) and their types.
ROAD_TOPICS = (('road/pose', POSE_STAMPED), ('road/grid', OCCUPANCY_GRID),
               ('road/obstacles', POINT_CLOUD2), ('road/markers', MARKER_ARRAY))
#: The road columns of ``frames.csv``.
ROAD_COLUMNS = ('road_fit', 'pitch_deg', 'roll_deg', 'camera_height_m', 'slope_ahead_deg',
                'knee_distance_m', 'ramp_grade_deg', 'obstacles', 'nearest_obstacle_m')


@dataclass
class RoadRecord:
    """The road figures of one pair (NaN: not known)."""

    fit_ok: bool
    pitch_deg: float = math.nan
    roll_deg: float = math.nan
    camera_height_m: float = math.nan
    slope_ahead_deg: float = math.nan
    knee_distance_m: float = math.nan
    ramp_grade_deg: float = math.nan
    obstacles: int | None = None
    nearest_obstacle_m: float = math.nan

    def row(self) -> list[object]:
        """Return the values of :data:`ROAD_COLUMNS`, in order."""
        return [self.fit_ok, self.pitch_deg, self.roll_deg, self.camera_height_m,
                self.slope_ahead_deg, self.knee_distance_m, self.ramp_grade_deg,
                self.obstacles, self.nearest_obstacle_m]


def road_record(result: Any) -> RoadRecord:
    """Keep the figures of a :class:`~farm_stereo_depth.road.RoadResult`."""
    from ..ros.road_outputs import road_summary_of

    s = road_summary_of(result)
    return RoadRecord(fit_ok=s.fit_ok, pitch_deg=s.pitch_deg, roll_deg=s.roll_deg,
                      camera_height_m=s.camera_height_m, slope_ahead_deg=s.slope_ahead_deg,
                      knee_distance_m=s.knee_distance_m, ramp_grade_deg=s.ramp_grade_deg,
                      obstacles=s.obstacles, nearest_obstacle_m=s.nearest_obstacle_m)


def _number(text: str | None) -> float:
    try:
        return float(text) if text is not None else math.nan
    except ValueError:
        return math.nan


def road_record_from_messages(pose: Any | None, diagnostics: dict[str, str] | None,
                              obstacles: int | None = None) -> RoadRecord:
    """Read the figures back from recorded road messages: road/pose, the ``road`` task.

    The pose gives pitch, roll and height (no pose: the fit was lost); the diagnostics, when
    there are some for the pair, the slope ahead, the knee and the obstacles.
    """
    record = RoadRecord(fit_ok=pose is not None, obstacles=obstacles)
    if pose is not None:
        q = pose.pose.orientation
        p = pose.pose.position
        rotation = _matrix(float(q.x), float(q.y), float(q.z), float(q.w))
        normal = rotation[:, 2]  # the road frame's z in the optical frame
        record.pitch_deg = math.degrees(math.atan2(-normal[2], math.hypot(normal[0],
                                                                            normal[1])))
        record.roll_deg = math.degrees(math.atan2(-normal[0], -normal[1]))
        record.camera_height_m = math.sqrt(float(p.x) ** 2 + float(p.y) ** 2 + float(p.z) ** 2)
    if diagnostics:
        record.slope_ahead_deg = _number(diagnostics.get('Slope ahead (deg)'))
        record.knee_distance_m = _number(diagnostics.get('Knee distance (m)'))
        record.ramp_grade_deg = _number(diagnostics.get('Ramp grade (deg)'))
        count = _number(diagnostics.get('Obstacles'))
        if record.obstacles is None and math.isfinite(count):
            record.obstacles = int(count)
        record.nearest_obstacle_m = _number(diagnostics.get('Nearest obstacle (m)'))
    return record


def _matrix(x: float, y: float, z: float, w: float) -> NDArray[np.float64]:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class RoadPair:
    """What the road stage gave for one pair of a bag."""

    record: RoadRecord
    outputs: dict[str, bytes]
    grid: NDArray[np.int8]
    time_ms: float


class RoadRun:
    """The road stage over the pairs of a bag, in order.

    Parameters
    ----------
    params : RoadParams, optional
        The road stage's parameters.
    road_frame : str
        frame_id of road/grid.
    node_name : str
        Name in the diagnostics status (``'<node_name>: road'``).

    """

    def __init__(self, params: Any = None, *, road_frame: str = 'road',
                 node_name: str = 'bag_process') -> None:
        from ..road import RoadEstimator

        self.estimator = RoadEstimator(params)
        self.road_frame = road_frame
        self.node_name = node_name

    def run(self, depth_m: NDArray[np.float32], calibration: Any, *, stamp_ns: int,
            header: Any, images: tuple[Any, Any] | None = None,
            matches: tuple[Any, Any] | None = None) -> RoadPair:
        """Run the road stage on one pair's depth map (and its images); serialize its messages."""
        from rclpy.serialization import serialize_message

        from ..ros.diagnostics import to_diagnostic_array
        from ..ros.road_outputs import build_road_outputs, road_report, road_summary_of

        result = self.estimator.update(depth_m, calibration, stamp_ns=stamp_ns, images=images,
                                       matches=matches)
        messages = build_road_outputs(result, header, road_frame=self.road_frame)
        outputs = {f'road/{name}': serialize_message(message)
                   for name, message in messages._asdict().items() if message is not None}
        report = road_report(road_summary_of(result))
        outputs['road_diagnostics'] = serialize_message(to_diagnostic_array(
            [report], node_name=self.node_name, hardware_id=str(header.frame_id),
            stamp=header.stamp))
        return RoadPair(record=road_record(result), outputs=outputs,
                        grid=result.grid.cells.copy(),
                        time_ms=float(result.timings_ms.get('total', math.nan)))

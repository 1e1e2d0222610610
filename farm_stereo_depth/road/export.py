"""A road result as plain data: what ``road.json`` holds, in the terms of the issue's users.

Positions on the ground are given from the point on the road below the left camera, with
``x_m`` lateral (positive to the right, as the image's x and the synthetic scenes' world x) and
``y_m`` forward; the road frame of the ROS messages has x forward and y left instead. Unknown
values are ``null``.
"""

from __future__ import annotations

import math
from typing import Any

from .result import FREE, OBSTACLE, UNKNOWN, RoadResult

__all__ = ['road_dict']


def _number(value: float, digits: int = 4) -> float | None:
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def road_dict(result: RoadResult) -> dict[str, Any]:
    """Describe ``result`` as a JSON-ready dictionary (see the module docstring)."""
    pose, profile = result.pose, result.profile
    obstacles = [{'id': o.id, 'x_m': _number(-o.left_m, 3), 'y_m': _number(o.forward_m, 3),
                  'width_m': _number(o.width_m, 3), 'height_m': _number(o.height_m, 3),
                  'distance_m': _number(o.distance_m, 3), 'pixels': int(o.pixels),
                  'bbox_px': list(o.bbox_px)} for o in result.obstacles]
    cells = result.grid.cells
    out: dict[str, Any] = {
        'fit_ok': bool(result.fit_ok),
        'lost_reason': result.lost_reason,
        'pitch_deg': _number(pose.pitch_deg) if pose else None,
        'roll_deg': _number(pose.roll_deg) if pose else None,
        'camera_height_m': _number(pose.camera_height_m) if pose else None,
        'fit_inliers': pose.inliers if pose else 0,
        'fit_inlier_share': _number(pose.inlier_share, 3) if pose else None,
        'profile': [] if profile is None else [
            {'distance_m': _number(d, 2), 'slope_deg': _number(s, 3),
             'height_m': _number(h, 3), 'points': int(n)}
            for d, s, h, n in zip(profile.distance_m, profile.slope_deg, profile.height_m,
                                  profile.points, strict=True)],
        'ramp': None if profile is None or not profile.has_knee else {
            'knee_distance_m': _number(profile.knee_distance_m, 2),
            'knee_length_m': _number(profile.knee_length_m, 2),
            'grade_before_deg': _number(profile.grade_before_deg, 3),
            'grade_after_deg': _number(profile.grade_after_deg, 3),
            'grade_deg': _number(profile.ramp_grade_deg, 3)},
        'slope_ahead_deg': _number(profile.slope_ahead_deg, 3) if profile else None,
        'obstacles': obstacles,
        'obstacles_dismissed': int(result.dismissed),
        'grid': {'cell_m': result.grid.cell_m, 'rows_left': int(cells.shape[0]),
                 'columns_forward': int(cells.shape[1]),
                 'origin_forward_m': result.grid.origin_forward_m,
                 'origin_left_m': result.grid.origin_left_m,
                 'free_cells': int((cells == FREE).sum()),
                 'obstacle_cells': int((cells == OBSTACLE).sum()),
                 'unknown_cells': int((cells == UNKNOWN).sum())},
        'frame': ('ground positions from the road below the left camera: x_m lateral '
                  '(positive right), y_m forward; slopes against the road under the rig'),
        'timings_ms': {k: _number(v, 3) for k, v in result.timings_ms.items()},
    }
    return out

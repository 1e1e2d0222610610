"""The track: a centreline that bends on curves and an elevation whose slope changes on ramps.

The track is a sequence of segments (:meth:`SceneSpec.segments`). A curve segment turns the
heading by 15-26 degrees (curvature rising and falling smoothly inside the segment); a ramp
segment raises (or lowers) the grade to 6-12 % and back. The centreline is tabulated as a
function of the world y coordinate (forward), which stays monotonic because the heading is kept
within +-40 degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from .sampling import lookup
from .spec import SceneSpec

__all__ = ['Track', 'TrackPose']

_DS_M = 0.25          # tabulation step along the track
_BEHIND_M = 20.0      # track tabulated behind the start
_AHEAD_M = 320.0      # and ahead of the last segment (the view reaches ~250 m)
_MAX_HEADING_RAD = math.radians(40.0)


@dataclass(frozen=True)
class TrackPose:
    """Where the tractor stands on the track.

    Attributes
    ----------
    x_m, y_m, z_m : float
        Centreline point under the rig (z is the ground elevation).
    heading_rad : float
        Direction of travel, from +y towards +x.
    grade : float
        Slope of the ground under the tractor (rise over run), averaged over its wheelbase.

    """

    x_m: float
    y_m: float
    z_m: float
    heading_rad: float
    grade: float


def _bump(s: NDArray[np.float64], start: float, length: float) -> NDArray[np.float64]:
    """Return a plateau of 1 inside a segment: up over 15-35 %, flat to 65 %, down by 85 %."""
    t = (s - start) / length
    up = np.clip((t - 0.15) / 0.2, 0.0, 1.0)
    down = np.clip((0.85 - t) / 0.2, 0.0, 1.0)
    return np.asarray(np.minimum(up * up * (3 - 2 * up), down * down * (3 - 2 * down)),
                      np.float64)


class Track:
    """Centreline, heading and elevation of the track of a scene, tabulated.

    Parameters
    ----------
    spec : SceneSpec
        Its segments, segment length and seed shape the track.

    """

    def __init__(self, spec: SceneSpec) -> None:
        segments = spec.segments()
        length = spec.segment_length_m
        self.length_m = length * len(segments)
        s = np.arange(-_BEHIND_M, self.length_m + _AHEAD_M + _DS_M, _DS_M)
        curvature = np.zeros_like(s)
        grade = np.zeros_like(s)
        heading_end = 0.0
        for index, (road, _weather) in enumerate(segments):
            rng = np.random.default_rng([spec.seed, 11, index])
            start = index * length
            shape = _bump(s, start, length)
            if road == 'curve':
                turn = min(rng.uniform(0.26, 0.45), length / 40.0)
                sign = 1.0 if rng.random() < 0.5 else -1.0
                if abs(heading_end + sign * turn) > _MAX_HEADING_RAD:
                    sign = -sign
                heading_end += sign * turn
                curvature += sign * turn / (0.5 * length) * shape
            elif road == 'ramp':
                magnitude = rng.uniform(0.06, 0.12)
                sign = 1.0 if rng.random() < 0.7 else -1.0
                grade += sign * magnitude * shape
            rng.random()  # keep one draw per segment whatever the shape
        heading = _integrate(curvature, _DS_M)
        x = _integrate(np.sin(heading), _DS_M)
        y = _integrate(np.cos(heading), _DS_M)
        z = _integrate(grade, _DS_M)
        at0 = int(round(_BEHIND_M / _DS_M))
        x, y, z = x - x[at0], y - y[at0], z - z[at0]
        self._s, self._x, self._y, self._z = s, x, y, z
        self._heading, self._grade = heading, grade
        # Tables against world y, for the terrain.
        self.y_start_m = float(y[0])
        self.dy_m = _DS_M
        self._ys = np.arange(y[0], y[-1], _DS_M)
        self.centre_x = np.interp(self._ys, y, x).astype(np.float64)
        self.elevation = np.interp(self._ys, y, z).astype(np.float64)
        self.heading = np.interp(self._ys, y, heading).astype(np.float64)
        self.along = np.interp(self._ys, y, s).astype(np.float64)
        table = self.centre_x.astype(np.float32)
        self._centre_table = np.ascontiguousarray(np.stack([table, table]))

    @property
    def s_start_m(self) -> float:
        """First tabulated distance along the track (behind the start)."""
        return float(self._s[0])

    @property
    def s_end_m(self) -> float:
        """Last tabulated distance along the track."""
        return float(self._s[-1])

    @property
    def y_end_m(self) -> float:
        """Last tabulated world y."""
        return float(self._ys[-1])

    def pose(self, position_m: float) -> TrackPose:
        """Return the centreline point ``position_m`` along the track, its heading and grade."""
        s = self._s
        grade = float(np.mean(np.interp(position_m + np.linspace(-1.25, 1.25, 11), s,
                                        self._grade)))
        return TrackPose(x_m=float(np.interp(position_m, s, self._x)),
                         y_m=float(np.interp(position_m, s, self._y)),
                         z_m=float(np.interp(position_m, s, self._z)),
                         heading_rad=float(np.interp(position_m, s, self._heading)),
                         grade=grade)

    def centre_x_at(self, y_m: NDArray[np.float32]) -> NDArray[np.float32]:
        """Centreline x at world ``y_m`` (any shape, float32)."""
        col = (y_m - np.float32(self.y_start_m)) * np.float32(1.0 / self.dy_m)
        return lookup(self._centre_table, col, np.zeros_like(col))

    def along_at(self, y_m: NDArray[np.float32]) -> NDArray[np.float32]:
        """Distance along the track of the cross-section through world ``y_m``."""
        return np.asarray(np.interp(y_m, self._ys, self.along), np.float32)

    def rows(self, y_m: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Centreline x, elevation, heading and distance along at world ``y_m`` (1-D)."""
        return {'centre_x': np.interp(y_m, self._ys, self.centre_x),
                'elevation': np.interp(y_m, self._ys, self.elevation),
                'heading': np.interp(y_m, self._ys, self.heading),
                'along': np.interp(y_m, self._ys, self.along)}


def _integrate(rate: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """Cumulative trapezoid integral, starting at 0."""
    out = np.zeros_like(rate)
    out[1:] = np.cumsum(0.5 * (rate[1:] + rate[:-1])) * step
    return out

"""The ground: a height field with the road's cross profile, and what covers it.

Across the track (lateral offset ``u`` from the centreline, positive to the right) the profile
has two wheel ruts, a grassy ridge between them, flat shoulders, raised verges, and beyond them a
field of grass or of crop rows. Along the track the ruts wander and deepen, the ridge and verges
vary, and in watery segments puddles fill the deep parts of the ruts with flat water. Everything
is tabulated once per world on a grid of (x - centre_x(y), y): 2 cm across and 0.5 m along, and
looked up bilinearly, so the height field used for the images is exactly the one of the ground
truth.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from .sampling import lookup, smooth_random_1d
from .spec import SceneSpec
from .track import Track

__all__ = ['Profile', 'Terrain']

_DV_M = 0.02          # table step across the track
_HALF_WIDTH_M = 12.0  # table half width; the field goes on unchanged beyond it
_DY_M = 0.5           # table step along world y
_A_STEP_M = 0.002
_A = np.arange(0.0, 13.0, _A_STEP_M)  # grid of |u| for the 1-D shapes of the profile


@dataclass(frozen=True)
class Profile:
    """Dimensions of the cross profile (metres), drawn from the seed.

    ``left_*`` and ``right_*`` are the two sides of the track. The road surface (what the road
    mask covers) reaches to ``left_edge_m`` / ``right_edge_m`` from the centreline.
    """

    half_track_m: float
    rut_half_width_m: float
    rut_depth_m: float
    ridge_height_m: float
    shoulder_m: tuple[float, float]
    verge_height_m: tuple[float, float]
    verge_width_m: tuple[float, float]
    field_level_m: tuple[float, float]
    crops: tuple[bool, bool]
    crop_height_m: tuple[float, float]
    crop_period_m: tuple[float, float]

    @staticmethod
    def draw(rng: np.random.Generator) -> Profile:
        """Random dimensions in the range of a farm track."""
        def pair(low: float, high: float) -> tuple[float, float]:
            return float(rng.uniform(low, high)), float(rng.uniform(low, high))
        return Profile(half_track_m=float(rng.uniform(0.76, 0.88)),
                       rut_half_width_m=float(rng.uniform(0.16, 0.22)),
                       rut_depth_m=float(rng.uniform(0.05, 0.085)),
                       ridge_height_m=float(rng.uniform(0.05, 0.10)),
                       shoulder_m=pair(0.15, 0.35), verge_height_m=pair(0.08, 0.17),
                       verge_width_m=pair(0.45, 0.8), field_level_m=pair(-0.05, 0.08),
                       crops=(bool(rng.random() < 0.5), bool(rng.random() < 0.5)),
                       crop_height_m=pair(0.15, 0.26), crop_period_m=pair(0.62, 0.8))

    def verge_start_m(self, side: int) -> float:
        """Offset where the verge starts to rise on side 0 (left) or 1 (right)."""
        return self.half_track_m + self.rut_half_width_m + self.shoulder_m[side]

    def verge_end_m(self, side: int) -> float:
        """Offset where the verge starts to fall to the field."""
        return self.verge_start_m(side) + 0.3 + self.verge_width_m[side]

    def edge_m(self, side: int) -> float:
        """Outer edge of the road surface (half-way down the verge's outer slope)."""
        return self.verge_end_m(side) + 0.15


def _table(shape: NDArray[np.float64], a: NDArray[np.float32]) -> NDArray[np.float32]:
    """Look up a 1-D shape tabulated on :data:`_A` at ``a`` (linear interpolation)."""
    table = np.ascontiguousarray(np.stack([shape, shape]), np.float32)
    return lookup(table, a * np.float32(1.0 / _A_STEP_M), np.zeros_like(a))


def _step(edge0: float | NDArray[np.float64], edge1: float | NDArray[np.float64],
          x: NDArray[np.float64]) -> NDArray[np.float64]:
    t = np.clip((x - edge0) / (np.asarray(edge1) - edge0), 0.0, 1.0)
    return np.asarray(t * t * (3.0 - 2.0 * t), np.float64)


class Terrain:
    """Height field and surface cover of the world.

    Parameters
    ----------
    spec : SceneSpec
        Seed, segments (watery ones get puddles).
    track : Track
        The centreline the profile follows.
    y_range_m : (float, float)
        World y covered by the tables; outside, the nearest row is repeated.

    Attributes
    ----------
    profile : Profile
    lipschitz : float
        Bound on the slope of the height field (metres per metre, any horizontal direction).
    relief_m : (float, float)
        Lowest and highest height relative to the track's elevation.

    """

    def __init__(self, spec: SceneSpec, track: Track, y_range_m: tuple[float, float]) -> None:
        rng = np.random.default_rng([spec.seed, 23])
        self.track = track
        self.profile = profile = Profile.draw(rng)
        y0 = math.floor(y_range_m[0] / _DY_M) * _DY_M
        rows = int(math.ceil((y_range_m[1] - y0) / _DY_M)) + 1
        ys = np.asarray(y0 + _DY_M * np.arange(rows), np.float64)
        cols = int(round(2 * _HALF_WIDTH_M / _DV_M)) + 1
        vs = np.asarray(-_HALF_WIDTH_M + _DV_M * np.arange(cols), np.float64)
        self._y0 = y0
        along = track.rows(ys)
        s = along['along']
        grid_rng = np.random.default_rng([spec.seed, 29])
        # Variations along the track are drawn over the whole track, whatever part is
        # tabulated, so that every frame of a drive sees the same world.
        s_grid = np.arange(track.s_start_m, track.s_end_m + _DY_M, _DY_M)

        def wander(correlation_m: float) -> NDArray[np.float32]:
            noise = smooth_random_1d(grid_rng, s_grid.size, _DY_M, correlation_m)
            return np.interp(s, s_grid, noise).astype(np.float32)[:, None]

        # Lateral offset perpendicular to the track, per table cell; each side on its own.
        u = (vs[None, :] * np.cos(along['heading'])[:, None]).astype(np.float32)
        centre_col = cols // 2
        sides = (slice(0, centre_col), slice(centre_col, cols))
        w, r = profile.half_track_m, profile.rut_half_width_m
        ridge = profile.ridge_height_m * np.clip(1.0 + 0.25 * wander(5.0), 0.3, 1.7)
        wet = self._wet_rows(spec, s).astype(np.float32)[:, None]
        height = np.empty_like(u)
        water = np.full_like(u, -1.0)
        cover = np.zeros((rows, cols, 4), np.float32)
        in_rut = np.empty_like(u)
        bump_u = self._bump_basis(grid_rng, vs, s)
        for side, columns in enumerate(sides):
            a = np.abs(u[:, columns])
            shapes = self._side_shapes(profile, side)
            height_side = ridge * _table(shapes['ridge'], a)
            # The rut wanders across and deepens along the track.
            depth = profile.rut_depth_m * np.clip(1.0 + 0.3 * wander(4.0), 0.4, 1.8)
            centre = w + 0.03 * wander(6.0)
            t = np.clip(np.abs(a - centre) * np.float32(1.0 / r), 0.0, 1.0)
            rut = np.cos(np.float32(0.5 * math.pi) * t) ** 2
            height_side -= depth * rut
            verge = profile.verge_height_m[side] * np.clip(1.0 + 0.25 * wander(6.0), 0.3, 1.7)
            height_side += verge * _table(shapes['verge'], a) + _table(shapes['field'], a)
            fill = np.clip(1.5 * wander(3.0) - 0.2, 0.0, 1.0) * 0.6 * wet
            level = np.broadcast_to(-depth * (1.0 - fill), a.shape)
            inside = (t < 1.0) & (fill > 0.0)
            water[:, columns] = np.where(inside, level, np.float32(-1.0))
            grass = _table(shapes['grass'], a)
            grass *= (ridge > 0.035) | (a > w)
            cover[:, columns, 0] = grass
            cover[:, columns, 1] = _table(shapes['crop'], a)
            cover[:, columns, 2] = _table(shapes['tilled'], a)
            in_rut[:, columns] = 1.0 - t
            bump_scale = _table(shapes['bumps'], a) * (1.0 - in_rut[:, columns])
            height[:, columns] = height_side + bump_u[:, columns] * bump_scale
        ground = np.maximum(height, water)
        cover[..., 3] = water > height + np.float32(0.0005)
        elevation = along['elevation'].astype(np.float32)[:, None]
        geometry = np.empty((rows, cols, 2), np.float32)
        geometry[..., 0] = ground + elevation
        geometry[..., 1] = elevation
        self._geometry = geometry
        self._cover = cover
        self._u = u
        self.relief_m = (float(ground.min()), float(ground.max()))
        slope_v = float(np.max(np.abs(np.diff(ground, axis=1)))) / _DV_M
        slope_y = float(np.max(np.abs(np.diff(geometry[..., 0], axis=0)))) / _DY_M
        tan_heading = math.tan(float(np.max(np.abs(along['heading']))))
        self.lipschitz = 1.05 * (slope_v * math.hypot(1.0, tan_heading) + slope_y) + 0.01
        self.grade_bound = 1.05 * float(np.max(np.abs(np.diff(elevation[:, 0])))) / _DY_M + 0.01

    @staticmethod
    def _side_shapes(profile: Profile, side: int) -> dict[str, NDArray[np.float64]]:
        """Shapes of one side of the profile against ``a = |u|``, on the grid of :data:`_A`."""
        a = _A
        w, r = profile.half_track_m, profile.rut_half_width_m
        start, end = profile.verge_start_m(side), profile.verge_end_m(side)
        field = _step(end, end + 0.3, a)
        shapes = {
            'ridge': 1.0 - _step(w - r - 0.24, w - r - 0.02, a),
            'verge': _step(start, start + 0.3, a) - field,
            'field': profile.field_level_m[side] * field,
            'grass': np.maximum(1.0 - _step(w - r - 0.2, w - r - 0.08, a),
                                _step(start + 0.02, start + 0.2, a)),
            'crop': np.zeros_like(a),
            'tilled': np.zeros_like(a),
            'bumps': 0.004 + 0.02 * _step(start, end + 0.3, a),
        }
        if profile.crops[side]:
            first = end + 0.5
            wave = 0.5 * (1.0 - np.cos(2.0 * math.pi * (a - first) / profile.crop_period_m[side]))
            rows_on = _step(first - 0.2, first + 0.2, a)
            shapes['field'] = shapes['field'] + profile.crop_height_m[side] * wave * rows_on
            shapes['crop'] = _step(0.45, 0.75, wave) * rows_on
            shapes['tilled'] = rows_on * (1.0 - shapes['crop'])
            shapes['grass'] = shapes['grass'] * (1.0 - rows_on)
        return shapes

    @staticmethod
    def _bump_basis(rng: np.random.Generator, v: NDArray[np.float64],
                    s: NDArray[np.float64]) -> NDArray[np.float32]:
        """Low, smooth undulations of about unit amplitude over (v, s), wavelengths 1.5-4 m."""
        total = np.zeros((s.size, v.size), np.float32)
        for wavelength, weight in ((4.0, 0.6), (1.6, 0.4)):
            kx, phase = rng.uniform(0.6, 1.0), rng.uniform(0, 2 * math.pi, 3)
            k = 2 * math.pi / wavelength
            cross = weight * np.sin(k * kx * v + phase[0])
            total += np.outer(np.sin(k * s + phase[1]), cross).astype(np.float32)
            diagonal_v, diagonal_s = k * 0.7 * v + phase[2], k * 0.7 * s
            total += (0.5 * weight * (np.outer(np.cos(diagonal_s), np.sin(diagonal_v))
                                      + np.outer(np.sin(diagonal_s), np.cos(diagonal_v)))
                      ).astype(np.float32)
        return total

    @staticmethod
    def _wet_rows(spec: SceneSpec, along_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """1 where the track is in a watery segment, blended over 2 m at the boundaries."""
        segments = spec.segments()
        length = spec.segment_length_m
        index = np.clip(np.floor(along_m / length), 0, len(segments) - 1).astype(int)
        wet = np.array([1.0 if weather == 'watery' else 0.0 for _, weather in segments])
        sharp = wet[index]
        kernel = np.ones(9) / 9.0
        return np.asarray(np.convolve(np.pad(sharp, 4, mode='edge'), kernel, 'valid'), np.float64)

    # Look-ups -----------------------------------------------------------------------------

    def _indices(self, x_m: NDArray[np.float32],
                 y_m: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        v = x_m - self.track.centre_x_at(y_m)
        col = (v + np.float32(_HALF_WIDTH_M)) * np.float32(1.0 / _DV_M)
        row = (y_m - np.float32(self._y0)) * np.float32(1.0 / _DY_M)
        return col, row

    def height(self, x_m: NDArray[np.float32], y_m: NDArray[np.float32]
               ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Ground height and track elevation (both m, world z) at world (x, y)."""
        col, row = self._indices(x_m, y_m)
        both = lookup(self._geometry, col, row)
        return both[..., 0], both[..., 1]

    def cover(self, x_m: NDArray[np.float32], y_m: NDArray[np.float32]) -> NDArray[np.float32]:
        """Surface cover at world (x, y): (..., 4) weights of grass, crop, tilled soil, water.

        What is left (1 - grass - crop - tilled) is the road's gravel and soil.
        """
        col, row = self._indices(x_m, y_m)
        return lookup(self._cover, col, row)

    def lateral(self, x_m: NDArray[np.float32], y_m: NDArray[np.float32]) -> NDArray[np.float32]:
        """Offset from the centreline, perpendicular to the track (m, positive right)."""
        col, row = self._indices(x_m, y_m)
        return lookup(self._u, col, row)

"""The parameters of the road stage: one frozen, self-validating dataclass.

As :class:`~farm_stereo_depth.pipeline.PipelineParams`, every field carries its description and
its range in ``dataclasses.field`` metadata, so that the node, the YAML file, the README and the
command line declare and check the same parameters (:func:`road_parameter_specs`). The names
all start with ``road_`` or ``obstacle_`` and do not clash with the pipeline's or the node's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from ..pipeline.errors import ParameterError
from ..pipeline.params import ParamSpec, check_value, param_field, specs_of
from .errors import RoadParameterError

__all__ = ['RoadParams', 'road_parameter_specs']


@dataclass(frozen=True)
class RoadParams:
    """Parameters of the road stage (road surface, profile, obstacles, grid).

    Raises
    ------
    RoadParameterError
        If a value is of the wrong type or out of its range, or two values contradict each
        other (a fitting range beyond the range of the stage, an obstacle height above the
        clearance).

    """

    road: bool = param_field(True, 'run the road stage: road surface, profile and obstacles')
    road_max_range_m: float = param_field(
        20.0, 'the profile, the obstacles and the grid reach this far ahead on the road, m',
        low=2.0, high=100.0)
    road_fit_range_m: float = param_field(
        10.0, 'the road plane under the rig is fitted to the points up to this far ahead, m',
        low=2.0, high=100.0)
    road_corridor_half_width_m: float = param_field(
        1.25, 'the plane and the profile are fitted to the road within this distance left and '
        "right of the camera (about half the vehicle's width), m", low=0.2, high=20.0)
    road_inlier_m: float = param_field(
        0.2, 'points within this height of the road plane are fitted as road (ruts and ridge '
        'included; obstacles and crops left out), m', low=0.01, high=2.0)
    road_min_inlier_share: float = param_field(
        0.3, "the fit is lost when fewer of the near corridor's points lie on the plane",
        low=0.0, high=1.0)
    road_max_tilt_deg: float = param_field(
        35.0, "largest angle between the road's normal and the camera's up axis; steeper "
        'planes (walls, the side of a trailer) are not the road, deg', low=1.0, high=89.0)
    road_profile_bin_m: float = param_field(
        1.0, 'the longitudinal profile is measured in bins of this length, m', low=0.1,
        high=10.0)
    road_knee_min_grade_deg: float = param_field(
        1.5, "a ramp's knee is reported when the grade changes by more than this, deg",
        low=0.1, high=45.0)
    road_smoothing_s: float = param_field(
        0.2, 'time constant of the smoothing of the pose and the profile over frames, s (0: '
        'none); a frame whose fit is lost restarts it', low=0.0, high=60.0)
    road_sample_stride_px: int = param_field(
        2, 'every this many pixels of every this many rows of the depth map are used',
        low=1, high=16)
    obstacle_min_height_m: float = param_field(
        0.25, 'obstacles stand more than this above the road (ruts, ridge and verges stay '
        'below), m', low=0.05, high=5.0)
    obstacle_max_height_m: float = param_field(
        3.0, 'points higher than this above the road (branches overhead, the sky) are not '
        'obstacles, m', low=0.1, high=50.0)
    obstacle_max_base_m: float = param_field(
        0.5, 'an obstacle reaches down to within this of the road (what floats higher, such as '
        'a branch overhead or a wrong depth near the horizon, is not one), m', low=0.0,
        high=50.0)
    obstacle_min_pixels: int = param_field(
        60, 'smallest obstacle, in depth pixels behind it', low=1, high=1000000)
    obstacle_disparity_bin_px: float = param_field(
        0.5, "an obstacle's face is sought among points whose disparities differ by less than "
        'this (ranges within Z^2 * this / (f B), at least 0.3 m), px', low=0.05, high=10.0)
    obstacle_min_face_px: float = param_field(
        15.0, "the points of an obstacle's face span at least this many rows of the depth map "
        '(and obstacle_min_height_m): a dense map smears one feature over the rows of its '
        "matching window, which far ahead stands up like a face (the support map's window is "
        '15 px; 0: off), px', low=0.0, high=200.0)
    obstacle_image_check: bool = param_field(
        True, "each obstacle's pixels are matched again from the rectified images, as a face "
        '(the depth map) and as the ground at levels from -0.2 to 0.8 m about the road; what '
        'matches as well as the ground is dropped (needs the images: the node, bag process, '
        'pair and eval pass them)')
    obstacle_image_margin: float = param_field(
        0.02, 'an obstacle is kept when its correlation as a face beats its best as the '
        'ground by more than this (normalised cross-correlation, 0..2)', low=0.0, high=2.0)
    obstacle_unconfirmed_margin: float = param_field(
        0.1, 'an obstacle on which no sparse match agrees with the depth map (within 1 px) is '
        'kept only when its face beats the ground by this much (needs the matches: the node, '
        'bag process, pair and eval pass them)', low=0.0, high=2.0)
    obstacle_side_check: bool = param_field(
        True, "an obstacle's sides are peeled, 4 image columns at a time from the outside in, "
        "while the images do not match them better at the depth map's disparities than at any "
        'farther away (a dense map spreads a near face over a plain background beside it; '
        'with obstacle_image_check)')
    obstacle_side_margin: float = param_field(
        0.05, "a side's columns stay when their correlation at the face beats their best at a "
        'farther disparity by more than this (normalised cross-correlation, 0..2)', low=0.0,
        high=2.0)
    road_grid_cell_m: float = param_field(0.1, 'cell size of the occupancy grid, m', low=0.02,
                                     high=5.0)
    road_grid_width_m: float = param_field(
        20.0, 'width of the occupancy grid across the road, centred on the camera, m',
        low=1.0, high=200.0)

    def __post_init__(self) -> None:
        try:
            for spec in road_parameter_specs():
                check_value(spec, getattr(self, spec.name))
        except ParameterError as error:
            raise RoadParameterError(str(error)) from None
        if self.road_fit_range_m > self.road_max_range_m:
            msg = (f'road_fit_range_m ({self.road_fit_range_m}) must not exceed '
                   f'road_max_range_m ({self.road_max_range_m})')
            raise RoadParameterError(msg)
        if self.obstacle_min_height_m >= self.obstacle_max_height_m:
            msg = (f'obstacle_min_height_m ({self.obstacle_min_height_m}) must be below '
                   f'obstacle_max_height_m ({self.obstacle_max_height_m})')
            raise RoadParameterError(msg)
        cells = (self.road_max_range_m / self.road_grid_cell_m) * (
            self.road_grid_width_m / self.road_grid_cell_m)
        if cells > _MAX_GRID_CELLS:
            msg = (f'the grid of {self.road_max_range_m:g} m x {self.road_grid_width_m:g} m in '
                   f'cells of {self.road_grid_cell_m:g} m would have {cells:.0f} cells, more '
                   f'than {_MAX_GRID_CELLS}: make road_grid_cell_m larger')
            raise RoadParameterError(msg)

    def with_changes(self, **changes: Any) -> RoadParams:
        """Return a copy with ``changes`` applied and validated."""
        unknown = set(changes) - {spec.name for spec in road_parameter_specs()}
        if unknown:
            msg = f'unknown road parameter(s): {", ".join(sorted(unknown))}'
            raise RoadParameterError(msg)
        return replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> RoadParams:
        """Build parameters from a mapping, refusing unknown keys."""
        return cls().with_changes(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """All parameters as a plain dictionary."""
        return {spec.name: getattr(self, spec.name) for spec in road_parameter_specs()}


#: Largest occupancy grid accepted (4 million cells: 16 MB of int32 work arrays).
_MAX_GRID_CELLS = 4_000_000

def road_parameter_specs() -> tuple[ParamSpec, ...]:
    """Describe every road parameter: name, type, default, description, range."""
    return specs_of(RoadParams)

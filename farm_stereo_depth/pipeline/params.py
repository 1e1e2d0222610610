"""The parameters of the pipeline: one frozen, self-validating dataclass.

Every field carries its description and its allowed range in ``dataclasses.field`` metadata, so
that the command line, the YAML files and the ROS node declare and check the same parameters from
one place (:func:`parameter_specs`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
import math
from typing import Any, Protocol

from .errors import ParameterError

__all__ = ['DENSE_METHODS', 'METHODS', 'PAPER_FEATURE_COUNT', 'ParamSpec', 'PipelineParams',
           'check_value', 'param_field', 'parameter_specs', 'specs_of']

#: Feature points the paper gets on a 640x480 road image (3995 in its Table 1).
PAPER_FEATURE_COUNT = 4000
#: Matching methods, selectable by name.
METHODS = ('improved', 'paper', 'sift', 'sgbm')
DESCRIPTOR_NORMALIZATIONS = ('none', 'zero_mean', 'zero_mean_unit')
#: How the dense map is made from the matches (sgbm has its own).
DENSE_METHODS = ('support', 'interpolate')


def param_field(default: Any, doc: str, *, low: float | None = None,
                high: float | None = None, choices: tuple[str, ...] | None = None) -> Any:
    """Declare a parameter of a frozen parameters dataclass: its default, text and range."""
    return field(default=default, metadata={'doc': doc, 'low': low, 'high': high,
                                            'choices': choices})


_param = param_field  # the short name of the declarations below


@dataclass(frozen=True)
class ParamSpec:
    """Name, type, default, description and range of one pipeline parameter."""

    name: str
    type: type
    default: Any
    doc: str
    low: float | None
    high: float | None
    choices: tuple[str, ...] | None


@dataclass(frozen=True)
class PipelineParams:
    """Parameters of the depth pipeline; defaults are those of the ``improved`` method.

    Where the paper gives a value it is the default (Gaussian 9x9, sigma 1, low/high ratio 0.4,
    about 4000 feature points, +-1 row epipolar tolerance, 5x5 uniformity blocks). Where it gives
    none (energy radius and threshold) the default was chosen by measurement on the synthetic
    suite; the README says how. ``method='paper'`` runs steps 1-8 as printed and ignores the
    improvements (normalization, dense right search, sub-pixel, uniqueness, left-right check).
    """

    method: str = _param('improved', 'matching method', choices=METHODS)
    # Step 2: feature points.
    canny_auto: bool = _param(True, 'pick the Canny high threshold to reach target_feature_count')
    canny_high_threshold: float = _param(
        60.0, 'Canny high threshold on the mean image (used when canny_auto is false)',
        low=1.0, high=1000.0)
    canny_low_ratio: float = _param(0.4, 'Canny low/high threshold ratio (paper: 0.4)',
                                    low=0.05, high=1.0)
    gaussian_kernel_px: int = _param(9, 'Gaussian smoothing kernel size before Canny, odd '
                                     '(paper: 9)', low=1, high=31)
    gaussian_sigma_px: float = _param(1.0, 'Gaussian sigma in px (paper: 1)', low=0.1, high=10.0)
    target_feature_count: int = _param(
        6000, 'feature points wanted in the left image when canny_auto is true (paper: about '
        '4000; improved uses 6000 for the density of the dense map)', low=50, high=100000)
    feature_balance: bool = _param(
        True, 'improved: spread the Canny points evenly over the uniformity blocks (strongest '
        'edges first in each block)')
    feature_oversample: float = _param(
        3.0, 'improved, with feature_balance: Canny candidates per point kept', low=1.0,
        high=20.0)
    # Step 3: uniformity.
    uniformity_cols: int = _param(5, 'uniformity blocks across (paper: 5)', low=1, high=64)
    uniformity_rows: int = _param(5, 'uniformity blocks down (paper: 5)', low=1, high=64)
    # Step 4: descriptor.
    descriptor_normalization: str = _param(
        'zero_mean_unit', 'per-channel normalization of the 5x8 descriptor against gain and '
        'offset differences between the cameras (paper: none)',
        choices=DESCRIPTOR_NORMALIZATIONS)
    # Step 5: matching.
    min_disparity_px: float = _param(1.0, 'smallest disparity searched, px', low=0.0, high=1024.0)
    max_disparity_px: float = _param(
        64.0, 'largest disparity searched, px (64: depth >= 1.3 m at fx 700 px, B 0.12 m); '
        'left points nearer the left border than this are not matched by improved',
        low=1.0, high=1024.0)
    min_depth_m: float = _param(0.0, 'nearest depth kept, m (0: no limit; narrows the disparity '
                                'range)', low=0.0, high=1000.0)
    max_depth_m: float = _param(0.0, 'farthest depth kept, m (0: no limit; narrows the '
                                'disparity range)', low=0.0, high=10000.0)
    epipolar_tolerance_rows: int = _param(
        1, 'rows above and below the epipolar line searched by point-to-point matching '
        '(paper, sift; paper: 1)', low=0, high=5)
    dense_right_search: bool = _param(
        True, 'improved: search every right pixel of the row in the disparity range, not only '
        'right feature points')
    subpixel: bool = _param(True, 'improved: sub-pixel disparity by an equiangular fit through '
                            'the descriptor cost')
    subpixel_refine: bool = _param(
        True, 'improved: then refine each kept match by least squares on a window of the mean '
        'images (gain- and offset-normalized)')
    refine_half_width_px: int = _param(5, 'improved: refinement window half width, px',
                                       low=1, high=15)
    refine_half_height_px: int = _param(2, 'improved: refinement window half height, px',
                                        low=0, high=15)
    uniqueness_ratio: float = _param(
        10.0, 'improved: keep a match only when its cost is at least this percent below the '
        'second-best cost (outside +-1 px), as stereo_image_proc means it (0: off)', low=0.0,
        high=90.0)
    left_right_check: bool = _param(True, 'improved: keep a match only when the best left '
                                    'match of its right point is the same point')
    left_right_tolerance_px: float = _param(1.0, 'improved: allowed left-right disagreement, px',
                                            low=0.0, high=10.0)
    max_descriptor_cost: float = _param(
        0.0, 'improved: largest mean absolute descriptor difference kept (0: no limit)',
        low=0.0, high=255.0)
    sift_ratio: float = _param(0.8, 'sift: Lowe ratio test threshold', low=0.1, high=1.0)
    # Step 6: energy filter.
    energy_filter: bool = _param(True, 'apply the energy filter to the initial matches')
    energy_radius_px: float = _param(6.0, 'radius c of the energy filter neighbourhoods, px',
                                     low=1.0, high=200.0)
    energy_min_ratio: float = _param(0.9, 'keep a match when P >= this (P_min)',
                                     low=0.0, high=1.0)
    # SGBM.
    sgbm_block_size_px: int = _param(5, 'sgbm: block size, odd', low=1, high=21)
    sgbm_uniqueness_percent: int = _param(10, 'sgbm: uniqueness ratio in percent', low=0, high=100)
    # Step 8: dense map.
    dense_map: bool = _param(True, 'make a dense depth image from the matches (dense_method)')
    dense_method: str = _param(
        'support', 'dense map: support: every pixel matched near the plane of its support '
        'triangle (the matches), then a left-right check, small segments removed, smoothed, '
        'short gaps filled where the surface is continuous; interpolate: the disparities of the '
        'matches interpolated over their triangles (the paper)', choices=DENSE_METHODS)
    dense_max_distance_px: float = _param(
        48.0, 'dense map, interpolate: pixels farther than this from every match are unknown '
        '(NaN), px', low=1.0, high=1000.0)
    dense_max_edge_px: float = _param(
        160.0, 'dense map, interpolate: triangles with a longer edge are not interpolated (they '
        'bridge gaps where the surface may not be planar), px', low=1.0, high=10000.0)
    dense_downscale: int = _param(4, 'dense map: the triangles are drawn on a grid this many '
                                  'times coarser, then resized', low=1, high=8)
    support_band_px: int = _param(
        1, 'dense map, support: disparities tried on either side of the plane of the support '
        'triangle, px', low=0, high=16)
    support_prior_weight: float = _param(
        0.75, 'dense map, support: cost of each px away from that plane, in descriptor bits (of '
        '64; the penalty stops at 3 px)', low=0.0, high=64.0)
    support_left_right_tolerance_px: float = _param(
        1.0, "dense map, support: largest difference between a pixel's disparity and the best "
        'of its right pixel, px', low=0.0, high=10.0)
    support_unlike_ratio: float = _param(
        3.5, 'dense map, support: a pixel whose best candidate differs in more descriptor bits '
        "than this times the frame's median (at least 8 of 64) is left unknown, as where the "
        'right camera cannot see it (0: none left out)', low=0.0, high=64.0)
    support_speckle_px: int = _param(
        200, 'dense map, support: connected segments of fewer pixels are removed (0: none)',
        low=0, high=1000000)
    support_smooth_px: int = _param(
        4, 'dense map, support: radius of the edge-aware mean along rows and columns, px '
        '(0: none)', low=0, high=15)
    support_gap_px: int = _param(
        16, 'dense map, support: longest run of unknown pixels filled between two close '
        'disparities, along rows and columns, px (0: none)', low=0, high=1000)

    def __post_init__(self) -> None:
        for spec in parameter_specs():
            check_value(spec, getattr(self, spec.name))
        if self.canny_auto is False and self.canny_high_threshold <= 0:
            raise ParameterError('canny_high_threshold must be positive')
        if self.gaussian_kernel_px % 2 != 1:
            msg = f'gaussian_kernel_px must be odd, got {self.gaussian_kernel_px}'
            raise ParameterError(msg)
        if self.sgbm_block_size_px % 2 != 1:
            msg = f'sgbm_block_size_px must be odd, got {self.sgbm_block_size_px}'
            raise ParameterError(msg)
        if self.min_disparity_px >= self.max_disparity_px:
            msg = (f'min_disparity_px ({self.min_disparity_px}) must be below max_disparity_px '
                   f'({self.max_disparity_px})')
            raise ParameterError(msg)
        if self.min_depth_m > 0 and self.max_depth_m > 0 and self.min_depth_m >= self.max_depth_m:
            msg = (f'min_depth_m ({self.min_depth_m}) must be below max_depth_m '
                   f'({self.max_depth_m})')
            raise ParameterError(msg)

    @classmethod
    def for_method(cls, method: str) -> PipelineParams:
        """Defaults for ``method``: the paper's 4000 Canny points for every method but improved.

        ``improved`` wants 6000 points for the density of its dense map; ``paper`` is run as
        printed, its dense map interpolated (step 8 of the paper), and ``sift`` and ``sgbm``
        report the uniformity of the paper's feature points.
        """
        if method == 'improved':
            return cls(method=method)
        if method == 'paper':
            return cls(method=method, target_feature_count=PAPER_FEATURE_COUNT,
                       dense_method='interpolate')
        return cls(method=method, target_feature_count=PAPER_FEATURE_COUNT)

    def with_changes(self, **changes: Any) -> PipelineParams:
        """Return a copy with ``changes`` applied and validated."""
        unknown = set(changes) - {spec.name for spec in parameter_specs()}
        if unknown:
            msg = f'unknown pipeline parameter(s): {", ".join(sorted(unknown))}'
            raise ParameterError(msg)
        return replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> PipelineParams:
        """Build parameters from a mapping (a YAML file's contents), refusing unknown keys."""
        return cls().with_changes(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """All parameters as a plain dictionary."""
        return {spec.name: getattr(self, spec.name) for spec in parameter_specs()}

    @property
    def uniqueness_max_cost_ratio(self) -> float:
        """Largest best / second-best cost ratio kept (1: no uniqueness check)."""
        return 1.0 - self.uniqueness_ratio / 100.0

    def disparity_range_px(self, focal_baseline_px_m: float) -> tuple[float, float]:
        """Disparity range searched, from the disparity limits narrowed by the depth limits.

        Raises
        ------
        ParameterError
            If the depth limits leave no disparity in range.

        """
        low, high = self.min_disparity_px, self.max_disparity_px
        if self.max_depth_m > 0:
            low = max(low, focal_baseline_px_m / self.max_depth_m)
        if self.min_depth_m > 0:
            high = min(high, focal_baseline_px_m / self.min_depth_m)
        if not low < high:
            msg = (f'the depth range [{self.min_depth_m}, {self.max_depth_m}] m leaves no '
                   f'disparity inside [{self.min_disparity_px}, {self.max_disparity_px}] px')
            raise ParameterError(msg)
        return low, high


class _Range(Protocol):
    """What :func:`check_value` needs of a parameter's description."""

    @property
    def name(self) -> str: ...
    @property
    def type(self) -> type: ...
    @property
    def low(self) -> float | None: ...
    @property
    def high(self) -> float | None: ...
    @property
    def choices(self) -> tuple[str, ...] | None: ...


def check_value(spec: _Range, value: Any) -> None:
    """Check ``value`` against the type, choices and range of ``spec``.

    Shared by the pipeline's and the node's parameters. ``int`` is accepted for ``float``; bool
    is never taken for a number.

    Raises
    ------
    ParameterError
        Naming the parameter, what it must be and what it got.

    """
    expected = spec.type
    if expected is bool:
        ok = isinstance(value, bool)
    elif expected is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif expected is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    else:
        ok = isinstance(value, expected)
    if not ok:
        msg = (f'parameter {spec.name} must be of type {expected.__name__}, '
               f'got {type(value).__name__} ({value!r})')
        raise ParameterError(msg)
    if expected is float and not math.isfinite(value):
        msg = f'parameter {spec.name} must be finite, got {value}'
        raise ParameterError(msg)
    if spec.choices is not None and value not in spec.choices:
        msg = f'parameter {spec.name} must be one of {", ".join(spec.choices)}, got {value!r}'
        raise ParameterError(msg)
    if spec.low is not None and value < spec.low:
        msg = f'parameter {spec.name} must be >= {spec.low}, got {value}'
        raise ParameterError(msg)
    if spec.high is not None and value > spec.high:
        msg = f'parameter {spec.name} must be <= {spec.high}, got {value}'
        raise ParameterError(msg)


_TYPES = {'str': str, 'bool': bool, 'int': int, 'float': float}


def specs_of(cls: type) -> tuple[ParamSpec, ...]:
    """Describe every parameter of a dataclass declared with :func:`param_field`."""
    return tuple(ParamSpec(name=f.name, type=_TYPES[str(f.type)], default=f.default,
                           doc=f.metadata['doc'], low=f.metadata['low'],
                           high=f.metadata['high'], choices=f.metadata['choices'])
                 for f in fields(cls))


def parameter_specs() -> tuple[ParamSpec, ...]:
    """Describe every pipeline parameter: name, type, default, description, range."""
    return specs_of(PipelineParams)

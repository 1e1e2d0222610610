"""The pipeline as one call: a rectified pair and a calibration in, a :class:`PipelineResult` out.

Methods (``PipelineParams.method``):

``improved`` (default)
    The paper's structure (5-channel mean, Canny points, 5x8 descriptor, epipolar search, energy
    filter) made accurate: the descriptor is normalized against gain and offset, every right pixel
    of the row in the disparity range is searched, the disparity is refined to sub-pixel, and
    uniqueness and left-right checks reject ambiguous points. Each is a parameter.
``paper``
    Steps 1-8 as printed: right Canny points only, raw sum of absolute differences, integer
    disparity, the energy filter.
``sift``
    OpenCV SIFT with Lowe's ratio test under the same epipolar and disparity constraints.
``sgbm``
    OpenCV StereoSGBM; its disparity at the left Canny points counts as its matches.
"""

from __future__ import annotations

from collections.abc import Callable
import time
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from .calibration import Calibration
from .dense import dense_disparity
from .descriptor import box_maps, descriptors_at, normalize, valid_support
from .energy import energy
from .errors import ImageError
from .features import EdgePoints, auto_canny, canny_points, smooth
from .matching import match_dense, match_image, match_points
from .mean_image import Channels, as_rgb, five_channels
from .params import PipelineParams
from .refine import refine_disparity
from .result import Matches, PipelineResult
from .sgbm import sgbm_disparity
from .sift import sift_match
from .triangulation import depth_from_disparity, points_from_disparity
from .uniformity import uniformity

__all__ = ['MIN_IMAGE_SIZE_PX', 'StereoPipeline', 'compute_depth']

#: Smallest width and height the pipeline accepts.
MIN_IMAGE_SIZE_PX = 16

T = TypeVar('T')


class _Timer:
    """Stage timings in ms, in the order the stages ran."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._start = time.perf_counter()

    def run(self, stage: str, func: Callable[[], T]) -> T:
        start = time.perf_counter()
        value = func()
        self.ms[stage] = self.ms.get(stage, 0.0) + (time.perf_counter() - start) * 1e3
        return value

    def total(self) -> dict[str, float]:
        self.ms['total'] = (time.perf_counter() - self._start) * 1e3
        return self.ms


def _check_pair(left: NDArray[np.generic], right: NDArray[np.generic]) -> tuple[
        NDArray[np.uint8], NDArray[np.uint8]]:
    left_rgb, right_rgb = as_rgb(left), as_rgb(right)
    if left_rgb.shape != right_rgb.shape:
        msg = (f'left and right images differ in size: {left_rgb.shape[1]}x{left_rgb.shape[0]} '
               f'and {right_rgb.shape[1]}x{right_rgb.shape[0]}')
        raise ImageError(msg)
    height, width = left_rgb.shape[:2]
    if width < MIN_IMAGE_SIZE_PX or height < MIN_IMAGE_SIZE_PX:
        msg = f'images of {width}x{height} px are too small (at least {MIN_IMAGE_SIZE_PX} px)'
        raise ImageError(msg)
    return left_rgb, right_rgb


class StereoPipeline:
    """The depth pipeline with its parameters and what it carries from frame to frame.

    Between frames it keeps the Canny threshold found by the automatic mode, which warm-starts
    the next frame's search (usually one or two Canny runs instead of four or five).
    """

    def __init__(self, params: PipelineParams | None = None) -> None:
        self.params = params if params is not None else PipelineParams()
        self._last_threshold: float | None = None

    def process(self, left: NDArray[np.generic], right: NDArray[np.generic],
                calibration: Calibration) -> PipelineResult:
        """Run the pipeline on one rectified pair.

        Parameters
        ----------
        left, right : ndarray of uint8, shape (H, W, 3) RGB or (H, W) mono
            The rectified pair.
        calibration : Calibration
            Of the rectified left camera, with the baseline.

        Raises
        ------
        ImageError
            Images of different sizes, too small, or not uint8 mono/RGB.
        ParameterError
            A depth range that leaves no disparity.

        """
        params = self.params
        left_rgb, right_rgb = _check_pair(left, right)
        height, width = left_rgb.shape[:2]
        d_min, d_max = params.disparity_range_px(calibration.focal_baseline_px_m)
        timer = _Timer()
        ch_l = timer.run('mean_image', lambda: five_channels(left_rgb))
        ch_r = timer.run('mean_image', lambda: five_channels(right_rgb))
        pts_l, pts_r = timer.run('features', lambda: self._features(ch_l, ch_r))
        uni_l = timer.run('uniformity', lambda: uniformity(
            pts_l.xy, width=width, height=height, cols=params.uniformity_cols,
            rows=params.uniformity_rows))
        uni_r = timer.run('uniformity', lambda: uniformity(
            pts_r.xy, width=width, height=height, cols=params.uniformity_cols,
            rows=params.uniformity_rows))

        method = params.method
        if method in ('improved', 'paper'):
            initial = self._match_descriptors(ch_l, ch_r, pts_l, pts_r, d_min, d_max, timer)
        elif method == 'sift':
            initial = timer.run('matching', lambda: self._match_sift(ch_l, ch_r, d_min, d_max))
        else:
            initial = timer.run('matching', lambda: self._match_sgbm(
                ch_l, ch_r, pts_l, d_min, d_max))
        left_xy, disparity, cost, confidence, dense_sgbm = initial
        initial_count = int(disparity.shape[0])

        if params.energy_filter and method in ('improved', 'paper') and initial_count:
            right_xy = left_xy - np.stack([disparity, np.zeros_like(disparity)], axis=1)
            p = timer.run('energy_filter', lambda: energy(
                left_xy, right_xy, radius_px=params.energy_radius_px))
            kept = p >= params.energy_min_ratio
            left_xy, disparity, cost = left_xy[kept], disparity[kept], cost[kept]
            confidence = confidence[kept] * p[kept].astype(np.float32)
        kept_ratio = disparity.shape[0] / initial_count if initial_count else float('nan')
        if method == 'improved' and params.subpixel and params.subpixel_refine:
            disparity = timer.run('subpixel_refine', lambda: refine_disparity(
                ch_l.mean, ch_r.mean, left_xy, disparity,
                half_width_px=params.refine_half_width_px,
                half_height_px=params.refine_half_height_px))

        matches = timer.run('triangulation', lambda: _matches(
            left_xy, disparity, cost, confidence, calibration))
        if dense_sgbm is not None:
            dense = dense_sgbm
        elif params.dense_map:
            dense = timer.run('dense_map', lambda: dense_disparity(
                matches.left_xy, matches.disparity_px, width=width, height=height,
                max_distance_px=params.dense_max_distance_px, downscale=params.dense_downscale))
        else:
            dense = np.full((height, width), np.nan, np.float32)
        depth = timer.run('dense_map', lambda: depth_from_disparity(dense, calibration))
        return PipelineResult(
            method=method, image_size=(width, height), left_points=pts_l.xy,
            right_points=pts_r.xy, initial_match_count=initial_count, matches=matches,
            energy_kept_ratio=float(kept_ratio), uniformity_left=uni_l, uniformity_right=uni_r,
            depth_m=depth, disparity_px=dense, canny_high_threshold=pts_l.high_threshold,
            timings_ms=timer.total())

    # Step 2, for both images: the right image uses the left image's threshold.
    def _features(self, ch_l: Channels, ch_r: Channels) -> tuple[EdgePoints, EdgePoints]:
        p = self.params
        kernel, sigma = p.gaussian_kernel_px, p.gaussian_sigma_px
        smooth_l = smooth(ch_l.mean_u8, kernel_px=kernel, sigma_px=sigma)
        smooth_r = smooth(ch_r.mean_u8, kernel_px=kernel, sigma_px=sigma)
        if p.canny_auto:
            left = auto_canny(smooth_l, target_count=p.target_feature_count,
                              low_ratio=p.canny_low_ratio, start_threshold=self._last_threshold)
            self._last_threshold = left.high_threshold
        else:
            left = canny_points(smooth_l, high_threshold=p.canny_high_threshold,
                                low_ratio=p.canny_low_ratio)
        right = canny_points(smooth_r, high_threshold=left.high_threshold,
                             low_ratio=p.canny_low_ratio)
        return left, right

    def _match_descriptors(self, ch_l: Channels, ch_r: Channels, pts_l: EdgePoints,
                           pts_r: EdgePoints, d_min: float, d_max: float,
                           timer: _Timer) -> _Initial:
        p = self.params
        height, width = ch_l.mean.shape
        lxy = pts_l.xy[valid_support(pts_l.xy[:, 0], pts_l.xy[:, 1], width=width, height=height)]
        maps_l = timer.run('descriptor', lambda: box_maps(ch_l.stack))
        maps_r = timer.run('descriptor', lambda: box_maps(ch_r.stack))
        improved = p.method == 'improved'
        if improved and p.dense_right_search:
            image_l = timer.run('descriptor', lambda: match_image(box_maps(ch_l.mean), maps_l))
            image_r = timer.run('descriptor', lambda: match_image(box_maps(ch_r.mean), maps_r))
            found = timer.run('matching', lambda: match_dense(
                lxy, image_l, image_r, min_disparity_px=d_min, max_disparity_px=d_max,
                subpixel=p.subpixel, normalization=p.descriptor_normalization,
                left_right_tolerance_px=p.left_right_tolerance_px if p.left_right_check
                else None))
            keep = np.ones(found.left_index.shape[0], bool)
            if p.uniqueness_ratio < 1.0:
                keep &= found.ratio <= p.uniqueness_ratio
            if p.max_descriptor_cost > 0:
                keep &= found.cost <= p.max_descriptor_cost
            idx = found.left_index[keep]
            ratio = found.ratio[keep]
            confidence = np.clip(1.0 - ratio, 0.0, 1.0).astype(np.float32)
            return (lxy[idx].astype(np.float32), found.disparity_px[keep], found.cost[keep],
                    confidence, None)
        # The paper's matcher, or the improved one restricted to right feature points.
        rxy = pts_r.xy[valid_support(pts_r.xy[:, 0], pts_r.xy[:, 1], width=width, height=height)]

        def describe(maps: object, xy: NDArray[np.int32]) -> NDArray[np.float32]:
            desc = descriptors_at(maps, xy[:, 0], xy[:, 1])  # type: ignore[arg-type]
            normalized = improved and p.descriptor_normalization != 'none'
            return normalize(desc) if normalized else desc

        desc_l = timer.run('descriptor', lambda: describe(maps_l, lxy))
        desc_r = timer.run('descriptor', lambda: describe(maps_r, rxy))
        li, ri, cost = timer.run('matching', lambda: match_points(
            lxy, desc_l, rxy, desc_r, min_disparity_px=d_min, max_disparity_px=d_max,
            tolerance_rows=p.epipolar_tolerance_rows, height=height, width=width))
        disparity = (lxy[li, 0] - rxy[ri, 0]).astype(np.float32)
        return (lxy[li].astype(np.float32), disparity, cost / 40.0,
                np.ones(li.shape[0], np.float32), None)

    def _match_sift(self, ch_l: Channels, ch_r: Channels, d_min: float,
                    d_max: float) -> _Initial:
        p = self.params
        grey_l = np.asarray(cv2.cvtColor(np.ascontiguousarray(ch_l.stack[:, :, :3]),
                                         cv2.COLOR_RGB2GRAY), np.uint8)
        grey_r = np.asarray(cv2.cvtColor(np.ascontiguousarray(ch_r.stack[:, :, :3]),
                                         cv2.COLOR_RGB2GRAY), np.uint8)
        found = sift_match(grey_l, grey_r, min_disparity_px=d_min, max_disparity_px=d_max,
                           tolerance_rows=p.epipolar_tolerance_rows, ratio=p.sift_ratio)
        lxy = found.left_keypoints_xy[found.left_index]
        rxy = found.right_keypoints_xy[found.right_index]
        disparity = (lxy[:, 0] - rxy[:, 0]).astype(np.float32)
        confidence = np.clip(1.0 - found.ratio, 0.0, 1.0).astype(np.float32)
        return lxy.astype(np.float32), disparity, found.distance, confidence, None

    def _match_sgbm(self, ch_l: Channels, ch_r: Channels, pts_l: EdgePoints, d_min: float,
                    d_max: float) -> _Initial:
        p = self.params
        dense = sgbm_disparity(ch_l.mean_u8, ch_r.mean_u8, min_disparity_px=d_min,
                               max_disparity_px=d_max, block_size_px=p.sgbm_block_size_px,
                               uniqueness_percent=p.sgbm_uniqueness_percent)
        at_points = dense[pts_l.xy[:, 1], pts_l.xy[:, 0]]
        valid = np.isfinite(at_points) & (at_points >= d_min)
        lxy = pts_l.xy[valid].astype(np.float32)
        disparity = at_points[valid].astype(np.float32)
        count = disparity.shape[0]
        return lxy, disparity, np.zeros(count, np.float32), np.ones(count, np.float32), dense


_Initial = tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32],
                 NDArray[np.float32], 'NDArray[np.float32] | None']


def _matches(left_xy: NDArray[np.float32], disparity: NDArray[np.float32],
             cost: NDArray[np.float32], confidence: NDArray[np.float32],
             calibration: Calibration) -> Matches:
    if disparity.shape[0] == 0:
        return Matches.empty()
    right_xy = left_xy.copy()
    right_xy[:, 0] -= disparity
    return Matches(left_xy=left_xy.astype(np.float32), right_xy=right_xy.astype(np.float32),
                   disparity_px=disparity.astype(np.float32),
                   depth_m=depth_from_disparity(disparity, calibration),
                   points_m=points_from_disparity(left_xy, disparity, calibration),
                   confidence=np.clip(confidence, 0.0, 1.0).astype(np.float32),
                   cost=cost.astype(np.float32))


def compute_depth(left: NDArray[np.generic], right: NDArray[np.generic],
                  calibration: Calibration,
                  params: PipelineParams | None = None) -> PipelineResult:
    """Run the pipeline once on a rectified pair (see :meth:`StereoPipeline.process`)."""
    return StereoPipeline(params).process(left, right, calibration)

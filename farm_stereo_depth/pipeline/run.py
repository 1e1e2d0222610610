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

Speed. The loops over points and pixels run as compiled kernels (:mod:`.kernels`), which
release the interpreter lock. With ``threads=2`` (the default) the steps that do not depend on
each other run side by side (:mod:`.parallel`): the two images' channels and smoothing; the
left image's Canny points next to both images' coarse maps, the left image's inverse norms going
to whichever thread is free first; the matching of half the left points on each thread; the
energy filter and the dense map's triangulation next to the sub-pixel refinement of every
initial match (the kept ones are taken afterwards) and the right image's points, which only the
counts and the uniformity need. The support dense stage adds each image's descriptors next to
its channels, matches every other row on each thread, and cleans the map up next to the right
image's points. The result does not depend on the thread count. On this
project's 2-core VM, four farm scenes, median total per 640x480 pair: 13-14 ms with two
threads and about 21 ms with one; 34 ms with two threads on numpy alone
(``FARM_STEREO_DEPTH_JIT=0``); the first version took 135-149 ms. Every module says what it
does for speed and what that was measured to cost or save.
"""

from __future__ import annotations

from collections.abc import Callable
import threading
import time
from types import TracebackType
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from .balance import balance_points
from .boxbits import box_bits
from .calibration import Calibration
from .cleanup import Both, clean
from .dense import DensePlan, far_from, interpolate, plan_dense
from .descriptor import valid_support
from .energy import energy
from .errors import ImageError
from .features import EdgePoints, Gradients, auto_canny, canny_points, gradients, smooth
from .fine import FineImage, fine_descriptors, fine_image
from .kernels import jit as kernel_jit
from .matching import DenseMatches, MatchImage, match_dense, match_image, match_points, with_norms
from .mean_image import Channels, as_rgb, five_channels
from .parallel import Handoff, Shared, SideBySide
from .params import PipelineParams
from .principal_offset import cut_pair, uncut_result
from .refine import refine_disparity
from .result import Matches, PipelineResult, Uniformity
from .sgbm import sgbm_disparity
from .sift import sift_match
from .support import (
    SupportPlan,
    SupportPrior,
    match_support,
    plan_support,
    reject_unlike,
    support_prior,
)
from .triangulation import depth_from_disparity, points_from_disparity
from .uniformity import uniformity
from .workspace import Workspace

__all__ = ['MIN_IMAGE_SIZE_PX', 'StereoPipeline', 'compute_depth']

#: Smallest width and height the pipeline accepts.
MIN_IMAGE_SIZE_PX = 16

T = TypeVar('T')


class _Timer:
    """Stage timings in ms, in the order the stages ran; safe to use from two threads.

    A stage's time is the sum of its steps' times, in whichever thread they ran: with the two
    images side by side, stages overlap and their sum exceeds ``total`` (the frame's wall time).
    """

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._start = time.perf_counter()
        self._lock = threading.Lock()

    def run(self, stage: str, func: Callable[[], T]) -> T:
        start = time.perf_counter()
        value = func()
        elapsed = (time.perf_counter() - start) * 1e3
        with self._lock:
            self.ms[stage] = self.ms.get(stage, 0.0) + elapsed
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
    the next frame's search (usually one or two Canny runs instead of four or five), and its
    scratch buffers (:class:`.workspace.Workspace`), so that a frame of the same size needs no
    fresh memory. Nothing of a result lives in those buffers.

    Parameters
    ----------
    params : PipelineParams, optional
        Defaults: the ``improved`` method.
    threads : int
        1 or 2: with 2, the steps of the two images that do not depend on each other run side
        by side on a worker thread (:mod:`.parallel`); the result is the same.

    A pipeline processes one frame at a time. Use it as a context manager, or call
    :meth:`close`, to end its worker thread when done with it.
    """

    def __init__(self, params: PipelineParams | None = None, *, threads: int = 2) -> None:
        self.params = params if params is not None else PipelineParams()
        self._last_threshold: float | None = None
        self._workspace = Workspace()
        self._side_by_side = SideBySide(threads)

    def close(self) -> None:
        """End the worker thread; the pipeline stays usable (it starts a new one if needed)."""
        self._side_by_side.close()

    def __enter__(self) -> StereoPipeline:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()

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
        timer = _Timer()
        # Principal points apart in x: the whole pixels are cut off, the rest is an offset
        # of at most half a pixel that the disparities found are corrected by.
        left_rgb, right_rgb, inner, cut = cut_pair(left_rgb, right_rgb, calibration,
                                                   min_width_px=MIN_IMAGE_SIZE_PX)
        result = self._process(left_rgb, right_rgb, inner, timer)
        if cut is None:
            return result
        return uncut_result(result, cut, cols=params.uniformity_cols, rows=params.uniformity_rows)

    def _process(self, left_rgb: NDArray[np.uint8], right_rgb: NDArray[np.uint8],
                 calibration: Calibration, timer: _Timer) -> PipelineResult:
        params = self.params
        self._side_by_side.new_frame()
        height, width = left_rgb.shape[:2]
        offset_px = calibration.disparity_offset_px  # |offset| <= 0.5 px here
        true_min, true_max = params.disparity_range_px(calibration.focal_baseline_px_m)
        # The matchers work on the measured shift x_l - x_r (true disparity + offset).
        d_min, d_max = true_min + offset_px, true_max + offset_px
        both = self._side_by_side.both
        method = params.method
        dense_search = method == 'improved' and params.dense_right_search
        # The two images side by side: channels and smoothing; then the left Canny points
        # (their threshold is the right image's) next to both images' matcher views; then the
        # improved matcher, which needs only the left points, next to the right points.
        # While the compiled kernels load (deferred: the pipeline runs on numpy), the support
        # stage's per-pixel search would take seconds a pair; the interpolated map stands in.
        supported = (params.dense_map and params.dense_method == 'support'
                     and method != 'sgbm' and not kernel_jit.deferred())

        def prepare(rgb: NDArray[np.uint8], name: str) -> tuple[_Prepared, _Bits]:
            prep = self._prepare(rgb, name, timer)
            if not supported:
                return prep, None

            return prep, timer.run('dense_map', lambda: box_bits(
                prep[0].mean_u8, workspace=self._workspace, name=name, texture=name == 'left'))

        (prep_l, bits_l), (prep_r, bits_r) = both(lambda: prepare(left_rgb, 'left'),
                                                  lambda: prepare(right_rgb, 'right'))
        ch_l, ch_r = prep_l[0], prep_r[0]

        def view(prep: _Prepared, name: str, norms: bool = True) -> MatchImage | None:
            if not dense_search:
                return None
            return timer.run('descriptor', lambda: match_image(
                prep[0], max_disparity_px=d_max, workspace=self._workspace, name=name,
                norms=norms))

        # The left image's inverse norms need its maps, made on the other thread: whichever
        # thread is free first once they are there computes them (the two threads' shares of
        # this step change with the scene: Canny's threshold search may take one try or four).
        maps_l: Handoff[MatchImage | None] = self._side_by_side.handoff()

        def norms_of_left() -> MatchImage | None:
            made = maps_l.get()
            return None if made is None else timer.run('descriptor', lambda: with_norms(
                made, ch_l, workspace=self._workspace, name='left'))

        left_norms: Shared[MatchImage | None] = self._side_by_side.shared(norms_of_left)

        def left_points_and_norms() -> tuple[EdgePoints, MatchImage | None]:
            points = timer.run('features', lambda: self._left_points(prep_l))
            return points, left_norms()

        def views() -> tuple[MatchImage | None, MatchImage | None]:
            maps_l.make(lambda: view(prep_l, 'left', norms=False))
            image = view(prep_r, 'right')
            return image, left_norms()

        if self._side_by_side.threads > 1:
            (pts_l, image_l), (image_r, _) = both(left_points_and_norms, views)
        else:
            pts_l = timer.run('features', lambda: self._left_points(prep_l))
            image_l, image_r = view(prep_l, 'left'), view(prep_r, 'right')

        def right_points() -> EdgePoints:
            return timer.run('features', lambda: self._right_points(prep_r, pts_l))

        pts_r: EdgePoints | None = None
        if image_l is not None and image_r is not None:
            # The improved matcher needs no right points: they are found later, next to the
            # refinement, which leaves the other thread time for them.
            initial = self._match_dense(pts_l, image_l, image_r, d_min, d_max, timer)
        else:
            pts_r = right_points()
            if method in ('improved', 'paper'):
                initial = self._match_descriptors(ch_l, ch_r, pts_l, pts_r, d_min, d_max, timer)
            elif method == 'sift':
                initial = timer.run('matching', lambda: self._match_sift(ch_l, ch_r, d_min,
                                                                         d_max))
            else:
                initial = timer.run('matching', lambda: self._match_sgbm(
                    ch_l, ch_r, pts_l, d_min, d_max))
        left_xy, disparity, cost, confidence, dense_sgbm = initial
        initial_count = int(disparity.shape[0])

        filtered = params.energy_filter and method in ('improved', 'paper') and initial_count > 0
        refined = method == 'improved' and params.subpixel and params.subpixel_refine

        def refine(xy: NDArray[np.float32], d: NDArray[np.float32]) -> NDArray[np.float32]:
            # The exact channel sums: 5 x the mean images, and the refinement ignores scale.
            return timer.run('subpixel_refine', lambda: refine_disparity(
                ch_l.sum_u16, ch_r.sum_u16, xy, d, half_width_px=params.refine_half_width_px,
                half_height_px=params.refine_half_height_px))

        planned = dense_sgbm is None and params.dense_map
        interpolated = planned and not supported

        # With two threads, the distance limit of the dense map (which needs where the kept
        # matches are, as the triangulation does) is found on the other thread meanwhile.
        filtered_matches: Handoff[_Filtered] = self._side_by_side.handoff()
        far_mask: Handoff[NDArray[np.bool_] | None] = self._side_by_side.handoff()

        def energy_filter() -> _Filtered:
            p = None
            kept = np.ones(initial_count, bool)
            if filtered:
                right_xy = left_xy - np.stack([disparity, np.zeros_like(disparity)], axis=1)
                p = timer.run('energy_filter', lambda: energy(
                    left_xy, right_xy, radius_px=params.energy_radius_px))
                kept = p >= params.energy_min_ratio
            return p, kept, left_xy[kept]

        def filter_and_plan(
                far: Callable[[], NDArray[np.bool_]] | None = None) -> tuple[
                    NDArray[np.float64] | None, NDArray[np.bool_],
                    DensePlan | SupportPlan | None]:
            p, kept, xy = filtered_matches.make(energy_filter)
            # The triangulation needs only where the kept matches are, not their refined
            # disparities (the support points are chosen by their first ones).
            plan: DensePlan | SupportPlan | None = None
            if interpolated:
                plan = timer.run('dense_map', lambda: plan_dense(
                    xy, width=width, height=height,
                    max_distance_px=params.dense_max_distance_px,
                    downscale=params.dense_downscale, max_edge_px=params.dense_max_edge_px,
                    far=far))
            elif planned:
                plan = timer.run('dense_map', lambda: plan_support(
                    xy, disparity[kept], width=width, height=height,
                    downscale=params.dense_downscale))
            return p, kept, plan

        def far_of(xy: NDArray[np.float32]) -> NDArray[np.bool_]:
            return timer.run('dense_map', lambda: far_from(
                xy, width=width, height=height, max_distance_px=params.dense_max_distance_px))

        def find_far() -> NDArray[np.bool_] | None:
            made = filtered_matches.get()
            return far_of(made[2]) if interpolated and made is not None else None

        def found_far() -> NDArray[np.bool_]:
            mask = far_mask.get()
            if mask is not None:
                return mask
            # The other thread failed (its error follows): find it here.
            made = filtered_matches.get()
            assert made is not None  # made on this thread before the triangulation
            return far_of(made[2])

        def found_right() -> EdgePoints:
            if pts_r is not None:
                return pts_r
            if right_candidates is not None:
                candidates = right_candidates
                return timer.run('features', lambda: self._right_balanced(prep_r, candidates))
            return right_points()

        right_candidates: EdgePoints | None = None

        def far_refine_and_right() -> NDArray[np.float32]:
            nonlocal right_candidates
            far_mask.make(find_far)  # as soon as the energy filter is done
            refined_all = refine(left_xy, disparity)
            if pts_r is None:
                right_candidates = timer.run('features', lambda: self._right_candidates(
                    prep_r, pts_l))
            return refined_all

        if refined and self._side_by_side.threads > 1:
            # Each match is refined on its own: all of them on the worker, next to the energy
            # filter and the triangulation, and the kept ones taken afterwards; the worker also
            # finds the dense map's distance limit and the right image's Canny points.
            (p, kept, plan), refined_all = self._side_by_side.both(
                lambda: filter_and_plan(found_far), far_refine_and_right)
            new_disparity = refined_all[kept]
        else:
            p, kept, plan = filter_and_plan()
            new_disparity = (refine(left_xy[kept], disparity[kept]) if refined
                             else disparity[kept])
        left_xy, cost, disparity = left_xy[kept], cost[kept], new_disparity
        confidence = confidence[kept] * p[kept].astype(np.float32) if p is not None \
            else confidence[kept]
        kept_ratio = disparity.shape[0] / initial_count if initial_count else float('nan')

        matches = timer.run('triangulation', lambda: _matches(
            left_xy, disparity, offset_px, cost, confidence, calibration))

        # The support stage matches every other row on each thread; the first thread then
        # cleans the map up while the other finds the right image's points.
        support = (SupportMatch(params, plan, matches, bits_l, bits_r, d_min, d_max, timer,
                                offset_px=offset_px, threads=self._side_by_side.threads,
                                both=self._side_by_side.both)
                   if isinstance(plan, SupportPlan) and bits_l is not None
                   and bits_r is not None else None)
        second_half: Handoff[bool] = Handoff()

        def dense_and_depth() -> tuple[NDArray[np.float32], NDArray[np.float32]]:
            # The dense map in true disparity, as the matches.
            if dense_sgbm is not None:
                dense = dense_sgbm - np.float32(offset_px) if offset_px else dense_sgbm
            elif support is not None:
                support.rows(0)
                second_half.get()  # None if it failed: its error follows from the other thread
                dense = support.cleaned()
            elif isinstance(plan, DensePlan):
                dense_plan = plan
                dense = timer.run('dense_map', lambda: interpolate(dense_plan,
                                                                   matches.disparity_px))
            else:
                dense = np.full((height, width), np.nan, np.float32)
            return dense, timer.run('dense_map', lambda: depth_from_disparity(dense,
                                                                             calibration))

        def right_and_uniformity() -> tuple[EdgePoints, Uniformity, Uniformity]:
            # The right image's points, which only the counts and the uniformity need, next to
            # the dense map.
            if support is not None and self._side_by_side.threads > 1:
                second_half.make(lambda: support.rows(1))
            right = found_right()

            def of(xy: NDArray[np.int32]) -> Uniformity:
                return timer.run('uniformity', lambda: uniformity(
                    xy, width=width, height=height, cols=params.uniformity_cols,
                    rows=params.uniformity_rows))

            return right, of(pts_l.xy), of(right.xy)

        if support is not None and self._side_by_side.threads < 2:
            second_half.make(lambda: support.rows(1))
        (dense, depth), (pts_r, uni_l, uni_r) = self._side_by_side.both(dense_and_depth,
                                                                        right_and_uniformity)
        return PipelineResult(
            method=method, image_size=(width, height), left_points=pts_l.xy,
            right_points=pts_r.xy, initial_match_count=initial_count, matches=matches,
            energy_kept_ratio=float(kept_ratio), uniformity_left=uni_l, uniformity_right=uni_r,
            depth_m=depth, disparity_px=dense, canny_high_threshold=pts_l.high_threshold,
            timings_ms=timer.total())

    # Steps 1 and 2 for one image: channels, then the smoothed mean and its derivatives.
    def _prepare(self, rgb: NDArray[np.uint8], name: str, timer: _Timer) -> _Prepared:
        p = self.params
        channels = timer.run('mean_image', lambda: five_channels(
            rgb, workspace=self._workspace, name=name))

        def smoothed() -> tuple[NDArray[np.uint8], Gradients]:
            image = smooth(channels.mean_u8, kernel_px=p.gaussian_kernel_px,
                           sigma_px=p.gaussian_sigma_px)
            # Sobel once per image, shared by every Canny run.
            return image, gradients(image)

        image, derivatives = timer.run('features', smoothed)
        return channels, image, derivatives

    # Step 2: the left image's points; the right image then uses the left image's threshold.
    def _left_points(self, prep: _Prepared) -> EdgePoints:
        p = self.params
        _, smooth_l, grad_l = prep
        balance = p.method == 'improved' and p.feature_balance
        wanted = p.target_feature_count
        if p.canny_auto:
            count = int(round(wanted * p.feature_oversample)) if balance else wanted
            left = auto_canny(smooth_l, target_count=count, low_ratio=p.canny_low_ratio,
                              start_threshold=self._last_threshold,
                              tolerance=0.15 if balance else 0.05, derivatives=grad_l)
            self._last_threshold = left.high_threshold
        else:
            left = canny_points(smooth_l, high_threshold=p.canny_high_threshold,
                                low_ratio=p.canny_low_ratio, derivatives=grad_l)
        if balance:
            left = balance_points(left, smooth_l, target_count=wanted, cols=p.uniformity_cols,
                                  rows=p.uniformity_rows)
        return left

    def _right_points(self, prep: _Prepared, left: EdgePoints) -> EdgePoints:
        return self._right_balanced(prep, self._right_candidates(prep, left))

    def _right_candidates(self, prep: _Prepared, left: EdgePoints) -> EdgePoints:
        _, smooth_r, grad_r = prep
        return canny_points(smooth_r, high_threshold=left.high_threshold,
                            low_ratio=self.params.canny_low_ratio, derivatives=grad_r)

    def _right_balanced(self, prep: _Prepared, right: EdgePoints) -> EdgePoints:
        p = self.params
        if p.method == 'improved' and p.feature_balance:
            right = balance_points(right, prep[1], target_count=p.target_feature_count,
                                   cols=p.uniformity_cols, rows=p.uniformity_rows)
        return right

    # Step 5, the improved matcher: every left point searches its whole row in the right image.
    def _match_dense(self, pts_l: EdgePoints, image_l: MatchImage, image_r: MatchImage,
                     d_min: float, d_max: float, timer: _Timer) -> _Initial:
        p = self.params
        width, height = image_l.width, image_l.coarse.height
        lxy = pts_l.xy[valid_support(pts_l.xy[:, 0], pts_l.xy[:, 1], width=width, height=height)]

        def search(points: NDArray[np.int32]) -> DenseMatches:
            return timer.run('matching', lambda: match_dense(
                points, image_l, image_r, min_disparity_px=d_min, max_disparity_px=d_max,
                subpixel=p.subpixel, normalization=p.descriptor_normalization,
                left_right_tolerance_px=p.left_right_tolerance_px if p.left_right_check
                else None, fine_subpixel=not (p.subpixel and p.subpixel_refine),
                max_ratio=p.uniqueness_max_cost_ratio, max_cost=p.max_descriptor_cost))

        if self._side_by_side.threads < 2:
            found = search(lxy)
        else:
            # Each point is matched on its own: half of them on each thread.
            split = lxy.shape[0] // 2
            first, second = self._side_by_side.both(lambda: search(lxy[:split]),
                                                    lambda: search(lxy[split:]))
            found = DenseMatches.joined(first, second, split)
        keep = np.ones(found.left_index.shape[0], bool)
        if p.uniqueness_ratio > 0.0:
            keep &= found.ratio <= p.uniqueness_max_cost_ratio
        if p.max_descriptor_cost > 0:
            keep &= found.cost <= p.max_descriptor_cost
        idx = found.left_index[keep]
        confidence = np.clip(1.0 - found.ratio[keep], 0.0, 1.0).astype(np.float32)
        return (lxy[idx].astype(np.float32), found.disparity_px[keep], found.cost[keep],
                confidence, None)

    def _match_descriptors(self, ch_l: Channels, ch_r: Channels, pts_l: EdgePoints,
                           pts_r: EdgePoints, d_min: float, d_max: float,
                           timer: _Timer) -> _Initial:
        p = self.params
        height, width = ch_l.mean_u8.shape
        lxy = pts_l.xy[valid_support(pts_l.xy[:, 0], pts_l.xy[:, 1], width=width, height=height)]
        improved = p.method == 'improved'
        # The paper's matcher, or the improved one restricted to right feature points.
        rxy = pts_r.xy[valid_support(pts_r.xy[:, 0], pts_r.xy[:, 1], width=width, height=height)]
        normalization = p.descriptor_normalization if improved else 'none'
        sums_l, sums_r = fine_image(ch_l.stack), fine_image(ch_r.stack)

        def describe(sums: FineImage, xy: NDArray[np.int32]) -> NDArray[np.float32]:
            desc = fine_descriptors(sums, xy[:, 0].astype(np.int64), xy[:, 1].astype(np.int64),
                                    normalization)
            return np.ascontiguousarray(np.moveaxis(desc, -1, 0))

        desc_l = timer.run('descriptor', lambda: describe(sums_l, lxy))
        desc_r = timer.run('descriptor', lambda: describe(sums_r, rxy))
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


class SupportMatch:
    """The support stage of one frame: its prior, its rows on each thread, then the cleanup."""

    def __init__(self, params: PipelineParams, plan: SupportPlan, matches: Matches,
                 bits_l: tuple[NDArray[np.uint64], NDArray[np.bool_] | None],
                 bits_r: tuple[NDArray[np.uint64], NDArray[np.bool_] | None], d_min: float,
                 d_max: float, timer: _Timer, *, offset_px: float = 0.0, threads: int,
                 both: Both | None = None) -> None:
        # The search runs on the measured shift x_l - x_r (``d_min``..``d_max``), which is the
        # true disparity plus ``offset_px``; the prior and the map returned are converted.
        self._offset_px = np.float32(offset_px)
        self._params = params
        self._both = both
        self._timer = timer
        self._bits = (bits_l[0], bits_r[0])
        assert bits_l[1] is not None
        self._textured = bits_l[1]
        self._range = (int(np.ceil(d_min)), int(np.floor(d_max)))
        self._threads = threads
        # The closures name what they need, not ``self``: a cycle through ``self`` would keep
        # each frame's maps (about 3 MB) until the cyclic garbage collector ran, and the
        # node's memory grew by 30-100 MB before it did.
        prior = self._prior = Handoff[SupportPrior]()
        support_disparity = matches.disparity_px + self._offset_px
        self._prior_claim = Shared(lambda: prior.make(lambda: timer.run(
            'dense_map', lambda: support_prior(plan, support_disparity))))
        self.disparity = np.full((plan.height, plan.width), np.nan, np.float32)
        self.cost_bits = np.empty((plan.height, plan.width), np.uint8)

    def rows(self, part: int) -> bool:
        """Match the rows of ``part`` (0 or 1: every other row; with one thread, 0 is all)."""
        if self._threads < 2 and part == 1:
            return True
        self._prior_claim()
        prior = self._prior.get()
        if prior is None:
            return False
        p = self._params
        height = self.disparity.shape[0]
        rows = (part, height, 2) if self._threads > 1 else (0, height, 1)
        self._timer.run('dense_map', lambda: match_support(
            self._bits[0], self._bits[1], prior, self._textured, d_low_px=self._range[0],
            d_high_px=self._range[1], band_px=p.support_band_px,
            prior_weight=p.support_prior_weight,
            left_right_tolerance_px=p.support_left_right_tolerance_px,
            cost_bits=self.cost_bits, rows=rows, out=self.disparity))
        return True

    def cleaned(self) -> NDArray[np.float32]:
        """Return the matched map without its small segments, smoothed, short gaps filled.

        The map is in true disparity, as the matches.
        """
        p = self._params
        self._timer.run('dense_map', lambda: reject_unlike(
            self.disparity, self.cost_bits, ratio=p.support_unlike_ratio))
        cleaned = self._timer.run('dense_map', lambda: clean(
            self.disparity, speckle_px=p.support_speckle_px, smooth_px=p.support_smooth_px,
            gap_px=p.support_gap_px, both=self._both))
        if self._offset_px:
            cleaned -= self._offset_px
        return cleaned


#: One image's descriptors for the support stage, and the left one's textured pixels.
_Bits = tuple[NDArray[np.uint64], NDArray[np.bool_] | None] | None
_Initial = tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32],
                 NDArray[np.float32], 'NDArray[np.float32] | None']
#: The energy filter's P (None when it is off), which initial matches it kept, and where.
_Filtered = tuple['NDArray[np.float64] | None', NDArray[np.bool_], NDArray[np.float32]]
#: One image after steps 1 and 2a: its channels, smoothed mean and Sobel derivatives.
_Prepared = tuple[Channels, NDArray[np.uint8], Gradients]


def _matches(left_xy: NDArray[np.float32], shift: NDArray[np.float32], offset_px: float,
             cost: NDArray[np.float32], confidence: NDArray[np.float32],
             calibration: Calibration) -> Matches:
    """Make the kept matches of their measured shifts ``x_l - x_r`` (disparity + offset)."""
    if shift.shape[0] == 0:
        return Matches.empty()
    right_xy = left_xy.copy()
    right_xy[:, 0] -= shift
    disparity = (shift - np.float32(offset_px)).astype(np.float32)
    return Matches(left_xy=left_xy.astype(np.float32), right_xy=right_xy.astype(np.float32),
                   disparity_px=disparity,
                   depth_m=depth_from_disparity(disparity, calibration),
                   points_m=points_from_disparity(left_xy, disparity, calibration),
                   confidence=np.clip(confidence, 0.0, 1.0).astype(np.float32),
                   cost=cost.astype(np.float32))


def compute_depth(left: NDArray[np.generic], right: NDArray[np.generic],
                  calibration: Calibration,
                  params: PipelineParams | None = None) -> PipelineResult:
    """Run the pipeline once on a rectified pair (see :meth:`StereoPipeline.process`)."""
    with StereoPipeline(params) as pipeline:
        return pipeline.process(left, right, calibration)

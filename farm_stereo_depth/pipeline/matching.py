"""Step 5: matching along the epipolar line (the image row of a rectified pair).

Two matchers share the descriptor of step 4:

* :func:`match_points` is the paper's: each left feature point takes, among the right feature
  points on its row (+- a tolerance) with a disparity in range, the one with the smallest sum of
  absolute descriptor differences.
* :func:`match_dense` is the improved one: each left feature point searches every right pixel of
  its row in the disparity range. A coarse pass (:mod:`.coarse`) scores every candidate by the
  zero-mean normalized correlation of the 8 box means of the mean image; the best
  :data:`FINALISTS` local minima of that cost then get the full 40-value descriptor cost
  (:mod:`.fine`), normalized against gain and offset. The best is refined to sub-pixel
  disparity and its cost ratio to the runner-up is returned for the uniqueness check;
  optionally, the left-right check searches the left row for the right pixel's own best match,
  which must come back to the point.

Choices made for speed, each measured with every other setting at its default: match counts
and shares within 1 px of the truth, summed over six rendered farm scenes (straight, curve and
ramp roads; sunny, partly cloudy, cloudy and watery weather), and on two slanted-plane pairs:

* Two finalists: 15873 matches at 91.8% (one: 15823 at 91.4%; three: 15706 at 91.8%; four:
  15695 at 91.7%); the planes stay at 100.0% with each.
* The left-right check takes the right pixel's best left match by the coarse cost alone (the
  lowest of its row, one ``argmin``), not by the fine cost of its own finalists: 15873 at
  91.8%, against 15449 at 91.7% (two finalists) and 15357 at 91.7% (three); without the check
  15064 at 91.2%. It saves the backward fine pass.
* When the least-squares refinement (:mod:`.refine`) follows, the sub-pixel fit uses the coarse
  costs on either side of the best finalist (already computed) instead of fine costs there,
  and skips the walk to a neighbouring fine minimum: 15873 at 91.8% against 15262 at 90.5%, the
  median error after refinement unchanged (0.04 px on the planes, 0.11 to 0.25 px on the
  scenes), and two to three fine descriptors less per point. Without the refinement the fine
  fit stays: on a shifted texture it has half the 95th-percentile error of the coarse fit
  (0.24 against 0.41 px).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .coarse import CoarseImage, backward_best, coarse_image, forward_search
from .coarse import with_norms as coarse_with_norms
from .descriptor import PAD_PX
from .fine import FineImage, fine_costs, fine_descriptors, fine_image
from .kernels.match import NORMALIZATIONS, match_points_kernel
from .mean_image import Channels
from .workspace import Workspace

__all__ = ['FINALISTS', 'DenseMatches', 'MatchImage', 'match_dense', 'match_image',
           'match_points', 'subpixel_offset', 'with_norms']

#: Local minima of the coarse cost carried into the fine pass.
FINALISTS = 2


@dataclass(frozen=True)
class MatchImage:
    """What the improved matcher needs of one image: coarse maps and the five channels."""

    coarse: CoarseImage
    sums: FineImage

    @property
    def width(self) -> int:
        """Image width in px."""
        return self.sums.width


@dataclass(frozen=True)
class DenseMatches:
    """Matches of :func:`match_dense`, indexed by left point.

    ``disparity_px`` is sub-pixel when asked; ``ratio`` is best / second-best fine cost (0 when
    there was no runner-up); ``cost`` the mean absolute (normalized) descriptor difference.
    """

    left_index: NDArray[np.int64]
    disparity_px: NDArray[np.float32]
    cost: NDArray[np.float32]
    ratio: NDArray[np.float32]

    @staticmethod
    def joined(first: DenseMatches, second: DenseMatches, offset: int) -> DenseMatches:
        """Join the matches of two runs, the second's on left points numbered from ``offset``."""
        return DenseMatches(
            left_index=np.concatenate([first.left_index, second.left_index + offset]),
            disparity_px=np.concatenate([first.disparity_px, second.disparity_px]),
            cost=np.concatenate([first.cost, second.cost]),
            ratio=np.concatenate([first.ratio, second.ratio]))


def match_image(channels: Channels, *, max_disparity_px: float, workspace: Workspace,
                name: str, norms: bool = True) -> MatchImage:
    """Precompute the matcher's view of an image; its arrays are ``workspace`` buffers.

    ``norms=False``: without the compiled matcher's inverse norms, which
    :func:`with_norms` then adds.
    """
    guard = int(np.floor(max_disparity_px)) + 1
    return MatchImage(
        coarse=coarse_image(channels.mean_u8, guard=guard, workspace=workspace, name=name,
                            norms=norms),
        sums=fine_image(channels.stack))


def with_norms(image: MatchImage, channels: Channels, *, workspace: Workspace,
               name: str) -> MatchImage:
    """``image`` (made with ``norms=False`` from ``channels``) with its inverse norms."""
    return replace(image, coarse=coarse_with_norms(image.coarse, channels.mean_u8,
                                                   workspace=workspace, name=name))


def subpixel_offset(c_minus: NDArray[np.float32], c0: NDArray[np.float32],
                    c_plus: NDArray[np.float32]) -> NDArray[np.float32]:
    """Offset in [-0.5, 0.5] of a cost minimum by equiangular (V) line fitting.

    ``c_minus``, ``c0``, ``c_plus`` are the costs one step below, at and one step above the
    integer minimum; a positive offset moves toward ``c_plus``.
    """
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        denominator = 2.0 * (np.maximum(c_minus, c_plus) - c0)
        offset = np.where(denominator > 0, (c_minus - c_plus) / denominator, 0.0)
    offset = np.where(np.isfinite(offset), offset, 0.0)
    return np.clip(offset, -0.5, 0.5).astype(np.float32)


def match_dense(left_xy: NDArray[np.int32], left: MatchImage, right: MatchImage, *,
                min_disparity_px: float, max_disparity_px: float, subpixel: bool,
                normalization: str, left_right_tolerance_px: float | None,
                fine_subpixel: bool = True, max_ratio: float = 1.0,
                max_cost: float = 0.0) -> DenseMatches:
    """Match left points by searching every right pixel of their row (the improved matcher).

    Parameters
    ----------
    left_xy : ndarray of int32, shape (N, 2)
        Left points, each with a full 5x5 neighbourhood.
    left, right : MatchImage
        The two images, precomputed by :func:`match_image` with at least ``max_disparity_px``.
    min_disparity_px, max_disparity_px : float
        Disparity range searched (integer steps inside it).
    subpixel : bool
        Refine the disparity by equiangular line fitting of the cost.
    fine_subpixel : bool
        Fit (and first walk to the fine minimum next to the best finalist) on the fine cost of
        the two neighbouring disparities; False fits the coarse costs, which are already known,
        and is meant for when a finer refinement follows (see the module notes).
    max_ratio, max_cost : float
        Matches with a best / second-best cost ratio above ``max_ratio`` (when below 1), or a
        cost above ``max_cost`` (when above 0), are dropped before the left-right check, which
        then has fewer points to check; the caller may apply the same limits again.
    normalization : str
        Of the 40-value descriptor: 'none', 'zero_mean' or 'zero_mean_unit'.
    left_right_tolerance_px : float or None
        Run the left-right check with this tolerance (at least 1 px); None skips it.

    """
    d_low = int(np.ceil(min_disparity_px))
    d_high = int(np.floor(max_disparity_px))
    n = left_xy.shape[0]
    if n == 0 or d_high - d_low + 1 < 3:
        z = np.zeros(0, np.float32)
        return DenseMatches(np.zeros(0, np.int64), z, z.copy(), z.copy())
    # A point whose search the left border of the right image cut short may have its true match
    # outside the image, and the best of what is left is then wrong but can look unique: like
    # SGBM, match only points whose whole disparity range is inside the right image. They are
    # left out before the search, not after it.
    searched = np.nonzero(left_xy[:, 0].astype(np.int64) - d_high - 1 >= PAD_PX)[0]
    n = searched.shape[0]
    if n == 0:
        z = np.zeros(0, np.float32)
        return DenseMatches(np.zeros(0, np.int64), z, z.copy(), z.copy())
    xs = left_xy[searched, 0].astype(np.int64)
    ys = left_xy[searched, 1].astype(np.int64)
    if kernels.enabled():
        return _match_compiled(searched, xs, ys, left, right, d_low=d_low, d_high=d_high,
                               subpixel=subpixel, normalization=normalization,
                               left_right_tolerance_px=left_right_tolerance_px,
                               fine_subpixel=fine_subpixel, max_ratio=max_ratio,
                               max_cost=max_cost)
    src = fine_descriptors(left.sums, xs, ys, normalization)
    search = forward_search(left.coarse, right.coarse, xs, ys, d_low=d_low, d_high=d_high,
                            count=FINALISTS)
    cand_d, ok = search.finalists, search.valid
    rows = np.arange(n)

    def fine(d: NDArray[np.int64]) -> NDArray[np.float32]:
        return fine_costs(src, right.sums, xs[:, None] - d, np.broadcast_to(ys[:, None], d.shape),
                          normalization)

    cand_cost = fine(cand_d)
    cand_cost[~ok] = np.inf
    order = np.argsort(cand_cost, axis=1)
    best_d = cand_d[rows, order[:, 0]]
    best_cost = cand_cost[rows, order[:, 0]]
    second_cost = cand_cost[rows, order[:, 1]] if cand_d.shape[1] > 1 else np.full(n, np.inf)
    if fine_subpixel:
        # Walk to the fine minimum next to the coarse one, then fit through its neighbours.
        side = fine(best_d[:, None] + np.array([-1, 1]))
        step = np.where(side[:, 0] < np.minimum(best_cost, side[:, 1]), -1,
                        np.where(side[:, 1] < best_cost, 1, 0))
        moved = step != 0
        c_minus, c_plus = side[:, 0].copy(), side[:, 1].copy()
        if moved.any():
            centre_d = best_d[moved] + step[moved]
            src_moved = np.ascontiguousarray(src[:, :, moved])
            far_x = (xs[moved] - centre_d - step[moved])[:, None]
            far = fine_costs(src_moved, right.sums, far_x, ys[moved][:, None],
                             normalization)[:, 0]
            old = best_cost[moved]
            new_cost = np.where(step[moved] < 0, side[moved, 0], side[moved, 1])
            c_minus[moved] = np.where(step[moved] < 0, far, old)
            c_plus[moved] = np.where(step[moved] < 0, old, far)
            best_cost[moved] = new_cost
            best_d[moved] = centre_d
        c_fit = best_cost
    else:
        c_minus, c_plus = search.cost_at(best_d - 1), search.cost_at(best_d + 1)
        c_fit = search.cost_at(best_d)
    disparity = best_d.astype(np.float32)
    if subpixel:
        disparity += subpixel_offset(c_minus, c_fit, c_plus)
    with np.errstate(invalid='ignore', divide='ignore'):
        ratio = np.where(np.isfinite(second_cost),
                         best_cost / np.maximum(second_cost, 1e-6), 0.0).astype(np.float32)
    ratio = np.minimum(ratio, 1.0)
    # A minimum at the end of the range cannot be told from one beyond it.
    keep = (np.isfinite(best_cost) & np.isfinite(c_minus) & np.isfinite(c_plus)
            & (best_d > d_low) & (best_d < d_high))
    if max_ratio < 1.0:
        keep &= ratio <= max_ratio
    if max_cost > 0.0:
        keep &= best_cost <= max_cost
    if left_right_tolerance_px is not None:
        index = np.nonzero(keep)[0]
        if index.size:
            rx = np.rint(xs[index] - disparity[index]).astype(np.int64)
            back_d = backward_best(left.coarse, right.coarse, rx, ys[index], d_low=d_low,
                                   d_high=d_high)
            back_ok = (back_d >= 0) & (np.abs(rx + back_d - xs[index])
                                       <= max(1.0, left_right_tolerance_px))
            keep[index[~back_ok]] = False
    index = np.nonzero(keep)[0]
    return DenseMatches(left_index=searched[index], disparity_px=disparity[index],
                        cost=best_cost[index].astype(np.float32), ratio=ratio[index])


def _match_compiled(searched: NDArray[np.int64], xs: NDArray[np.int64], ys: NDArray[np.int64],
                    left: MatchImage, right: MatchImage, *, d_low: int, d_high: int,
                    subpixel: bool, normalization: str, left_right_tolerance_px: float | None,
                    fine_subpixel: bool, max_ratio: float, max_cost: float) -> DenseMatches:
    """:func:`match_dense` by the compiled kernel (:mod:`.kernels.match`): the same matches."""
    n = xs.shape[0]
    keep = np.zeros(n, np.bool_)
    disparity = np.empty(n, np.float32)
    cost = np.empty(n, np.float32)
    ratio = np.empty(n, np.float32)
    lc, rc = left.coarse, right.coarse
    if (lc.guard, lc.width) != (rc.guard, rc.width) or not np.array_equal(lc.offsets,
                                                                        rc.offsets):
        msg = 'the two images of a pair must have the same size and search range'
        raise ValueError(msg)
    if lc.inv_norm is None or rc.inv_norm is None:
        msg = 'the match images were made without the compiled kernels'
        raise ValueError(msg)
    match_points_kernel(
        xs, ys, lc.maps, rc.maps, lc.inv_norm, rc.inv_norm, lc.offsets, lc.guard, lc.width,
        _rows(left.sums.stack), _rows(right.sums.stack), d_low, d_high,
        NORMALIZATIONS[normalization], subpixel, fine_subpixel, float(max_ratio),
        float(max_cost),
        -1.0 if left_right_tolerance_px is None else float(left_right_tolerance_px),
        keep, disparity, cost, ratio)
    index = np.nonzero(keep)[0]
    return DenseMatches(left_index=searched[index], disparity_px=disparity[index],
                        cost=cost[index], ratio=ratio[index])


def _rows(stack: NDArray[np.uint8]) -> NDArray[np.uint8]:
    height, width, channels = stack.shape
    return np.ascontiguousarray(stack).reshape(height, width * channels)


def match_points(left_xy: NDArray[np.int32], left_desc: NDArray[np.float32],
                 right_xy: NDArray[np.int32], right_desc: NDArray[np.float32], *,
                 min_disparity_px: float, max_disparity_px: float, tolerance_rows: int,
                 height: int, width: int) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                                   NDArray[np.float32]]:
    """Match each left point to the closest right feature point by descriptor (the paper's).

    Returns left indices, right indices and costs (sum of absolute differences over the 40
    values) of the initial matches, one per left point that has a candidate.
    """
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32))
    if left_xy.shape[0] == 0 or right_xy.shape[0] == 0:
        return empty
    d_low = int(np.ceil(min_disparity_px))
    d_high = int(np.floor(max_disparity_px))
    index_map = np.full((height + 2 * tolerance_rows, width + d_high + 1), -1, np.int64)
    index_map[right_xy[:, 1] + tolerance_rows, right_xy[:, 0] + d_high] = np.arange(
        right_xy.shape[0])
    rows = np.arange(-tolerance_rows, tolerance_rows + 1)
    disparities = np.arange(d_low, d_high + 1)
    ly = left_xy[:, 1].astype(np.int64)
    lx = left_xy[:, 0].astype(np.int64)
    cand_rows = ly[:, None, None] + rows[None, :, None] + tolerance_rows
    cand_cols = np.clip(lx[:, None, None] - disparities[None, None, :] + d_high, 0,
                        index_map.shape[1] - 1)
    candidates = index_map[cand_rows, cand_cols]
    found = candidates >= 0
    left_i = np.nonzero(found)[0]
    right_i = candidates[found]
    if left_i.size == 0:
        return empty
    flat_l = left_desc.reshape(left_desc.shape[0], -1)
    flat_r = right_desc.reshape(right_desc.shape[0], -1)
    costs = np.abs(flat_l[left_i] - flat_r[right_i]).sum(axis=1, dtype=np.float32)
    order = np.lexsort((costs, left_i))
    left_i, right_i, costs = left_i[order], right_i[order], costs[order]
    first = np.ones(left_i.size, bool)
    first[1:] = left_i[1:] != left_i[:-1]
    return left_i[first], right_i[first], costs[first]

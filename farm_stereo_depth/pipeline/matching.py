"""Step 5: matching along the epipolar line (the image row of a rectified pair).

Two matchers share the descriptor of step 4:

* :func:`match_points` is the paper's: each left feature point takes, among the right feature
  points on its row (+- a tolerance) with a disparity in range, the one with the smallest sum of
  absolute descriptor differences.
* :func:`match_dense` is the improved one: each left feature point searches every right pixel of
  its row in the disparity range. A coarse pass scores every candidate with the 8 box means of
  the mean image (zero-mean, unit-norm, scored by their dot product: one batched matrix product
  for all candidates); the three best local minima of that score then get the full 40-value
  descriptor cost, normalized against gain and offset. The best is refined to sub-pixel disparity
  and its cost ratio to the runner-up is returned for the uniqueness check; optionally, the
  left-right check searches the left row for the right pixel's own best match, which must come
  back to the point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .descriptor import PAD_PX, BoxMaps, dense_descriptors, descriptors_at, normalize

__all__ = ['DenseMatches', 'MatchImage', 'match_dense', 'match_image', 'match_points']

#: Local minima of the coarse cost carried into the fine pass.
_FINALISTS = 3


@dataclass(frozen=True)
class MatchImage:
    """What the improved matcher needs of one image.

    Attributes
    ----------
    coarse : ndarray of float32, shape (H * W, 8)
        Box means of the mean image at every pixel, row-major (the coarse descriptor).
    coarse_inv_norm : ndarray of float32, shape (H * W,)
        1 / the norm of each coarse descriptor once its mean is removed (0 for flat ones).
    fine : BoxMaps
        Box maps of the five channels, for the 40-value descriptor.

    """

    coarse: NDArray[np.float32]
    coarse_inv_norm: NDArray[np.float32]
    fine: BoxMaps

    @property
    def width(self) -> int:
        """Image width in px."""
        return self.fine.width

    def coarse_unit_at(self, xs: NDArray[np.int64], ys: NDArray[np.int64]) -> NDArray[np.float32]:
        """Zero-mean, unit-norm coarse descriptors at integer points, shape (N, 8)."""
        flat = ys * self.width + xs
        vectors = self.coarse.take(flat, axis=0)
        vectors = vectors - vectors.mean(axis=1, keepdims=True)
        return np.asarray(vectors * self.coarse_inv_norm.take(flat)[:, None], np.float32)

    def fine_at(self, xs: NDArray[np.int64], ys: NDArray[np.int64],
                normalization: str) -> NDArray[np.float32]:
        """40-value descriptors at integer points, shape xs.shape + (8, 5), normalized."""
        desc = descriptors_at(self.fine, xs, ys)
        if normalization == 'zero_mean_unit':
            return normalize(desc)
        if normalization == 'zero_mean':
            return np.asarray(desc - desc.mean(axis=-2, keepdims=True), np.float32)
        return desc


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


def match_image(mean_maps: BoxMaps, channel_maps: BoxMaps) -> MatchImage:
    """Precompute the matcher's view of an image from its box maps."""
    vectors = dense_descriptors(mean_maps).reshape(-1, 8)
    total = vectors @ _ONES
    squares = np.einsum('ij,ij->i', vectors, vectors)
    centred_sq = np.maximum(squares - total * total / 8.0, 0.0)
    # A flat neighbourhood has no direction: its coarse score is 0 against everything.
    inv_norm = np.where(centred_sq > 1e-6, 1.0 / np.sqrt(np.maximum(centred_sq, 1e-12)), 0.0)
    return MatchImage(coarse=vectors, coarse_inv_norm=inv_norm.astype(np.float32),
                      fine=channel_maps)


_ONES = np.ones(8, np.float32)


def _finalists(costs: NDArray[np.float32], count: int) -> NDArray[np.int64]:
    """Column indices of the ``count`` lowest local minima of each row, best first."""
    minima = costs.copy()
    inner = (costs[:, 1:-1] <= costs[:, :-2]) & (costs[:, 1:-1] <= costs[:, 2:])
    minima[:, 1:-1][~inner] = np.inf
    minima[:, 0][costs[:, 0] > costs[:, 1]] = np.inf
    minima[:, -1][costs[:, -1] > costs[:, -2]] = np.inf
    count = min(count, costs.shape[1])
    part = np.argpartition(minima, count - 1, axis=1)[:, :count]
    order = np.argsort(np.take_along_axis(minima, part, axis=1), axis=1)
    return np.take_along_axis(part, order, axis=1)


def _fine_costs(src_desc: NDArray[np.float32], dst: MatchImage, xs: NDArray[np.int64],
                ys: NDArray[np.int64], normalization: str) -> NDArray[np.float32]:
    """Mean absolute descriptor difference; src (N, 8, C), xs and ys (N, K)."""
    inside = (xs >= PAD_PX) & (xs < dst.width - PAD_PX)
    dst_desc = dst.fine_at(np.clip(xs, PAD_PX, dst.width - PAD_PX - 1), ys, normalization)
    costs = np.abs(dst_desc - src_desc[:, None]).mean(axis=(-2, -1), dtype=np.float32)
    costs[~inside] = np.inf
    return np.asarray(costs, np.float32)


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


def _coarse_finalists(src_xy: NDArray[np.int64], src_unit: NDArray[np.float32],
                      dst: MatchImage, disparities: NDArray[np.int64],
                      sign: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Disparities (N, F) of the best coarse local minima along each point's row, and validity.

    The destination column is ``src x - sign * d`` for each d of ``disparities``.
    """
    xs, ys = src_xy[:, 0], src_xy[:, 1]
    n, m = xs.shape[0], disparities.shape[0]
    dst_x = xs[:, None] - sign * disparities[None, :]
    valid = (dst_x >= PAD_PX) & (dst_x < dst.width - PAD_PX)
    flat = np.where(valid, ys[:, None] * dst.width + dst_x, 0).ravel()
    gathered = dst.coarse.take(flat, axis=0).reshape(n, m, 8)
    score = (gathered @ src_unit[:, :, None])[:, :, 0] * dst.coarse_inv_norm.take(flat).reshape(
        n, m)
    costs = 1.0 - score
    costs[~valid] = np.inf
    finalists = _finalists(costs, _FINALISTS)
    ok = np.isfinite(np.take_along_axis(costs, finalists, axis=1))
    return disparities[finalists], ok


def match_dense(left_xy: NDArray[np.int32], left: MatchImage, right: MatchImage, *,
                min_disparity_px: float, max_disparity_px: float, subpixel: bool,
                normalization: str, left_right_tolerance_px: float | None) -> DenseMatches:
    """Match left points by searching every right pixel of their row (the improved matcher).

    Parameters
    ----------
    left_xy : ndarray of int32, shape (N, 2)
        Left points, each with a full 5x5 neighbourhood.
    left, right : MatchImage
        The two images, precomputed by :func:`match_image`.
    min_disparity_px, max_disparity_px : float
        Disparity range searched (integer steps inside it).
    subpixel : bool
        Refine the disparity by equiangular line fitting of the fine cost.
    normalization : str
        Of the 40-value descriptor: 'none', 'zero_mean' or 'zero_mean_unit'.
    left_right_tolerance_px : float or None
        Run the left-right check with this tolerance (at least 1 px); None skips it.

    """
    d_low = int(np.ceil(min_disparity_px))
    d_high = int(np.floor(max_disparity_px))
    disparities = np.arange(d_low, d_high + 1, dtype=np.int64)
    n = left_xy.shape[0]
    if n == 0 or disparities.size < 3:
        z = np.zeros(0, np.float32)
        return DenseMatches(np.zeros(0, np.int64), z, z.copy(), z.copy())
    xy = left_xy.astype(np.int64)
    xs, ys = xy[:, 0], xy[:, 1]
    src_desc = left.fine_at(xs, ys, normalization)
    cand_d, ok = _coarse_finalists(xy, left.coarse_unit_at(xs, ys), right, disparities, 1)
    rows = np.arange(n)

    def fine(d: NDArray[np.int64]) -> NDArray[np.float32]:
        return _fine_costs(src_desc, right, xs[:, None] - d, np.broadcast_to(ys[:, None], d.shape),
                           normalization)

    cand_cost = fine(cand_d)
    cand_cost[~ok] = np.inf
    order = np.argsort(cand_cost, axis=1)
    best_d = cand_d[rows, order[:, 0]]
    best_cost = cand_cost[rows, order[:, 0]]
    second_cost = cand_cost[rows, order[:, 1]] if cand_d.shape[1] > 1 else np.full(n, np.inf)
    # Walk to the fine minimum next to the coarse one, then fit through its neighbours.
    side = fine(best_d[:, None] + np.array([-1, 1]))
    step = np.where(side[:, 0] < np.minimum(best_cost, side[:, 1]), -1,
                    np.where(side[:, 1] < best_cost, 1, 0))
    moved = step != 0
    c_minus, c_plus = side[:, 0].copy(), side[:, 1].copy()
    if moved.any():
        centre_d = best_d[moved] + step[moved]
        far = _fine_costs(src_desc[moved], right, (xs[moved] - centre_d - step[moved])[:, None],
                          ys[moved][:, None], normalization)[:, 0]
        old = best_cost[moved]
        new_cost = np.where(step[moved] < 0, side[moved, 0], side[moved, 1])
        c_minus[moved] = np.where(step[moved] < 0, far, old)
        c_plus[moved] = np.where(step[moved] < 0, old, far)
        best_cost[moved] = new_cost
        best_d[moved] = centre_d
    disparity = best_d.astype(np.float32)
    if subpixel:
        disparity += subpixel_offset(c_minus, best_cost, c_plus)
    with np.errstate(invalid='ignore', divide='ignore'):
        ratio = np.where(np.isfinite(second_cost),
                         best_cost / np.maximum(second_cost, 1e-6), 0.0).astype(np.float32)
    ratio = np.minimum(ratio, 1.0)
    # A minimum at the end of the range cannot be told from one beyond it.
    keep = (np.isfinite(best_cost) & np.isfinite(c_minus) & np.isfinite(c_plus)
            & (best_d > d_low) & (best_d < d_high))
    if left_right_tolerance_px is not None:
        keep &= _left_right_ok(xy, disparity, disparities, left, right, keep,
                               max(1.0, left_right_tolerance_px), normalization)
    index = np.nonzero(keep)[0]
    return DenseMatches(left_index=index, disparity_px=disparity[index],
                        cost=best_cost[index].astype(np.float32), ratio=ratio[index])


def _left_right_ok(left_xy: NDArray[np.int64], disparity: NDArray[np.float32],
                   disparities: NDArray[np.int64], left: MatchImage, right: MatchImage,
                   keep: NDArray[np.bool_], tolerance_px: float,
                   normalization: str) -> NDArray[np.bool_]:
    """Whether the best left match of each matched right pixel lies within tolerance."""
    ok = np.zeros(left_xy.shape[0], bool)
    index = np.nonzero(keep)[0]
    if index.size == 0:
        return ok
    rx = np.rint(left_xy[index, 0] - disparity[index]).astype(np.int64)
    ry = left_xy[index, 1]
    right_xy = np.stack([rx, ry], axis=1)
    cand_d, valid = _coarse_finalists(right_xy, right.coarse_unit_at(rx, ry), left, disparities,
                                      -1)
    costs = _fine_costs(right.fine_at(rx, ry, normalization), left, rx[:, None] + cand_d,
                        np.broadcast_to(ry[:, None], cand_d.shape), normalization)
    costs[~valid] = np.inf
    back_x = rx + cand_d[np.arange(index.size), np.argmin(costs, axis=1)]
    ok[index] = np.abs(back_x - left_xy[index, 0]) <= tolerance_px
    return ok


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

"""Accuracy measures against the renderer's ground truth, each with a known answer.

* :func:`matching_accuracy`: share of matches whose disparity is within 0.5, 1 and 2 px of the
  true disparity at the left point.
* :func:`depth_accuracy`: share of matches, up to 10 m, whose depth is within 2 % of the truth.
* :func:`dense_errors`: bad-pixel rates (> 1 px, > 2 px), density over a region and the median
  relative depth error of a dense disparity map.
* :func:`point_errors`: Table 3, the recovered depth at marked road points.
* :func:`block_uniformity`: the paper's uniformity of a point set over a grid of blocks.
* :func:`error_by_distance`: matched-point depth error in distance bins.
* :func:`both_views`: the left pixels whose surface the right camera sees too (what a stereo
  method can recover at all).

Everything is plain numpy; an empty input gives NaN (never 0) where a share is undefined.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from .errors import EvaluationError

__all__ = ['ACCURACY_THRESHOLDS_PX', 'DenseErrors', 'DistanceBin', 'MatchAccuracy',
           'PointError', 'block_uniformity', 'both_views', 'dense_errors', 'depth_accuracy',
           'error_by_distance', 'matching_accuracy', 'point_errors', 'sample_at']

#: Disparity tolerances of the matching accuracy, px.
ACCURACY_THRESHOLDS_PX = (0.5, 1.0, 2.0)

FloatArray = NDArray[np.float32]


def _share(flags: NDArray[np.bool_]) -> float:
    return float(np.mean(flags)) if flags.size else math.nan


def sample_at(image: NDArray[np.floating],
              xy: NDArray[np.floating] | NDArray[np.integer]) -> NDArray[np.float64]:
    """Values of ``image`` at points ``xy`` (M, 2) (x right, y down, pixel centres at integers).

    Bilinear where the four neighbours are finite, else the nearest pixel; NaN outside.
    """
    height, width = image.shape
    points = np.asarray(xy, np.float64).reshape(-1, 2)
    x, y = points[:, 0], points[:, 1]
    out = np.full(points.shape[0], np.nan)
    inside = (x >= -0.5) & (x <= width - 0.5) & (y >= -0.5) & (y <= height - 0.5)
    if not np.any(inside):
        return out
    xi, yi = x[inside], y[inside]
    x0 = np.clip(np.floor(xi).astype(int), 0, width - 1)
    y0 = np.clip(np.floor(yi).astype(int), 0, height - 1)
    x1, y1 = np.minimum(x0 + 1, width - 1), np.minimum(y0 + 1, height - 1)
    fx, fy = np.clip(xi - x0, 0.0, 1.0), np.clip(yi - y0, 0.0, 1.0)
    values = image.astype(np.float64)
    bilinear = ((1 - fy) * ((1 - fx) * values[y0, x0] + fx * values[y0, x1])
                + fy * ((1 - fx) * values[y1, x0] + fx * values[y1, x1]))
    nearest = values[np.clip(np.rint(yi).astype(int), 0, height - 1),
                     np.clip(np.rint(xi).astype(int), 0, width - 1)]
    out[inside] = np.where(np.isfinite(bilinear), bilinear, nearest)
    return out


def both_views(depth_m: NDArray[np.floating], disparity_px: NDArray[np.floating],
               right_depth_m: NDArray[np.floating], *, margin_px: int = 2,
               tolerance: float = 0.02) -> NDArray[np.bool_]:
    """Left pixels whose surface point is in the right image and not hidden there.

    Parameters
    ----------
    depth_m, disparity_px : ndarray, shape (H, W)
        Ground truth of the left image (NaN: none).
    right_depth_m : ndarray, shape (H, W)
        The right camera's own depth.
    margin_px : int
        The point must lie this far inside the right image.
    tolerance : float
        Relative depth difference beyond which the right camera sees something else (the
        point is occluded there).

    """
    depth = np.asarray(depth_m, np.float64)
    height, width = depth.shape
    x_right = np.arange(width)[None, :] - np.asarray(disparity_px, np.float64)
    with np.errstate(invalid='ignore'):
        inside = np.isfinite(x_right) & (x_right >= margin_px) & (x_right <= width - 1 - margin_px)
    cols = np.clip(np.rint(np.nan_to_num(x_right, nan=0.0)).astype(int), 0, width - 1)
    rows = np.repeat(np.arange(height)[:, None], width, axis=1)
    seen = np.asarray(right_depth_m, np.float64)[rows, cols]
    with np.errstate(invalid='ignore'):
        return np.asarray(inside & (np.abs(seen - depth) <= tolerance * depth), bool)


@dataclass(frozen=True)
class MatchAccuracy:
    """How many matches are right, at each tolerance.

    Attributes
    ----------
    count : int
        Matches given.
    judged : int
        Matches with a ground truth at their left point.
    within : dict of float to float
        Tolerance (px) -> share of the judged matches within it (NaN without any).

    """

    count: int
    judged: int
    within: dict[float, float]


def matching_accuracy(left_xy: NDArray[np.floating], disparity_px: NDArray[np.floating],
                      truth_px: NDArray[np.floating], *,
                      thresholds_px: Sequence[float] = ACCURACY_THRESHOLDS_PX
                      ) -> MatchAccuracy:
    """Share of matches whose disparity is within each tolerance of the truth at the left point.

    Parameters
    ----------
    left_xy : ndarray, shape (M, 2)
        Left points of the matches.
    disparity_px : ndarray, shape (M,)
        Their disparities.
    truth_px : ndarray, shape (H, W)
        True disparity of the left image (NaN: unknown; those matches are not judged). Use the
        renderer's ``disparity_any_px`` so that matches on the sky (truth 0) count as wrong.
    thresholds_px : sequence of float
        Tolerances.

    Raises
    ------
    EvaluationError
        If the shapes do not agree.

    """
    xy = np.asarray(left_xy).reshape(-1, 2)
    disparity = np.asarray(disparity_px, np.float64).ravel()
    if xy.shape[0] != disparity.shape[0]:
        msg = (f'matching_accuracy needs one disparity per left point, got {xy.shape[0]} '
               f'points and {disparity.shape[0]} disparities')
        raise EvaluationError(msg)
    truth = sample_at(np.asarray(truth_px), xy)
    judged = np.isfinite(truth) & np.isfinite(disparity)
    error = np.abs(disparity[judged] - truth[judged])
    return MatchAccuracy(count=int(disparity.shape[0]), judged=int(judged.sum()),
                         within={float(t): _share(error <= t) for t in thresholds_px})


def depth_accuracy(depth_m: NDArray[np.floating], truth_m: NDArray[np.floating], *,
                   tolerance: float = 0.02, max_depth_m: float = 10.0) -> tuple[float, int]:
    """Share of matches up to ``max_depth_m`` whose depth is within ``tolerance`` of the truth.

    Parameters
    ----------
    depth_m : ndarray, shape (M,)
        Depths of the matches.
    truth_m : ndarray, shape (M,)
        True depths at their left points (NaN: unknown, not counted).
    tolerance : float
        Relative tolerance (0.02: 2 %).
    max_depth_m : float
        Only matches whose true depth is at most this count.

    Returns
    -------
    (share, count)
        The share (NaN without any match in range) and how many matches were in range.

    """
    depth = np.asarray(depth_m, np.float64).ravel()
    truth = np.asarray(truth_m, np.float64).ravel()
    if depth.shape != truth.shape:
        msg = f'depth_accuracy needs as many truths as depths, got {truth.size} and {depth.size}'
        raise EvaluationError(msg)
    with np.errstate(invalid='ignore'):
        counted = np.isfinite(truth) & (truth > 0) & (truth <= max_depth_m)
    relative = np.abs(depth[counted] - truth[counted]) / truth[counted]
    with np.errstate(invalid='ignore'):
        return _share(relative <= tolerance), int(counted.sum())


@dataclass(frozen=True)
class DenseErrors:
    """Quality of a dense disparity map over a region.

    Attributes
    ----------
    density : float
        Share of the region's pixels (with ground truth) that the map fills.
    bad_1px, bad_2px : float
        Share of the filled pixels with ground truth that are off by more than 1 / 2 px.
    median_relative_depth_error : float
        Median of ``|Z - Z_true| / Z_true`` over the filled pixels.
    pixels : int
        Region pixels with ground truth.

    """

    density: float
    bad_1px: float
    bad_2px: float
    median_relative_depth_error: float
    pixels: int


def dense_errors(disparity_px: NDArray[np.floating], truth_px: NDArray[np.floating],
                 region: NDArray[np.bool_] | None = None) -> DenseErrors:
    """Bad-pixel rates, density and median relative depth error of a dense disparity map.

    Parameters
    ----------
    disparity_px : ndarray, shape (H, W)
        The map (NaN: unknown).
    truth_px : ndarray, shape (H, W)
        True disparity (NaN: no surface in range; such pixels are left out).
    region : ndarray of bool, shape (H, W), optional
        Pixels to judge (all by default), e.g. the road surface in view.

    """
    disparity = np.asarray(disparity_px, np.float64)
    truth = np.asarray(truth_px, np.float64)
    if disparity.shape != truth.shape:
        msg = f'dense_errors: map {disparity.shape} and truth {truth.shape} differ in shape'
        raise EvaluationError(msg)
    where = np.isfinite(truth) & (truth > 0)
    if region is not None:
        if region.shape != truth.shape:
            msg = f'dense_errors: region {region.shape} and truth {truth.shape} differ'
            raise EvaluationError(msg)
        where &= region
    filled = where & np.isfinite(disparity) & (disparity > 0)
    error = np.abs(disparity[filled] - truth[filled])
    relative = np.abs(truth[filled] / disparity[filled] - 1.0)
    return DenseErrors(density=_share(filled[where]), bad_1px=_share(error > 1.0),
                       bad_2px=_share(error > 2.0),
                       median_relative_depth_error=(float(np.median(relative)) if relative.size
                                                    else math.nan),
                       pixels=int(where.sum()))


@dataclass(frozen=True)
class PointError:
    """One row of Table 3.

    Attributes
    ----------
    x_px, y_px : int
        The marked pixel of the left image.
    measured_m : float
        Its true depth.
    recovered_m : float
        The method's depth there (NaN: none).
    error_percent : float
        ``100 * (recovered - measured) / measured``.
    source : str
        ``'dense'`` (the dense map at the pixel), ``'matches'`` (median of the matches within
        the radius) or ``'none'``.

    """

    x_px: int
    y_px: int
    measured_m: float
    recovered_m: float
    error_percent: float
    source: str


def point_errors(points: Sequence[tuple[int, int, float]], depth_map_m: NDArray[np.floating],
                 match_xy: NDArray[np.floating], match_depth_m: NDArray[np.floating], *,
                 radius_px: float = 6.0) -> list[PointError]:
    """Recovered depth at marked points: the dense map there, else the nearby matches.

    Parameters
    ----------
    points : sequence of (x_px, y_px, depth_m)
        Marked left pixels and their true depths.
    depth_map_m : ndarray, shape (H, W)
        The method's dense depth (NaN: unknown).
    match_xy : ndarray, shape (M, 2)
        Left points of its matches.
    match_depth_m : ndarray, shape (M,)
        Their depths.
    radius_px : float
        How far a match may be from the point to stand in for the dense map.

    """
    xy = np.asarray(match_xy, np.float64).reshape(-1, 2)
    depths = np.asarray(match_depth_m, np.float64).ravel()
    rows = []
    for x, y, measured in points:
        value = float(depth_map_m[y, x])
        source = 'dense'
        if not math.isfinite(value):
            near = np.hypot(xy[:, 0] - x, xy[:, 1] - y) <= radius_px
            near &= np.isfinite(depths)
            value = float(np.median(depths[near])) if np.any(near) else math.nan
            source = 'matches' if np.any(near) else 'none'
        error = 100.0 * (value - measured) / measured if math.isfinite(value) else math.nan
        rows.append(PointError(int(x), int(y), float(measured), value, error, source))
    return rows


def block_uniformity(xy: NDArray[np.floating] | NDArray[np.integer], *, width: int,
                     height: int, cols: int = 5, rows: int = 5
                     ) -> tuple[float, NDArray[np.int64]]:
    """Uniformity ``100 * (1 - sum_i |N_i - T/k| / T)`` of points over ``rows x cols`` blocks.

    Returns
    -------
    (percent, counts)
        NaN percent without points; counts (rows, cols) row-major from the top-left block.

    """
    points = np.asarray(xy, np.float64).reshape(-1, 2)
    inside = ((points[:, 0] >= -0.5) & (points[:, 0] < width - 0.5)
              & (points[:, 1] >= -0.5) & (points[:, 1] < height - 0.5))
    points = points[inside]
    col = np.clip(((points[:, 0] + 0.5) * cols / width).astype(int), 0, cols - 1)
    row = np.clip(((points[:, 1] + 0.5) * rows / height).astype(int), 0, rows - 1)
    counts = np.zeros((rows, cols), np.int64)
    np.add.at(counts, (row, col), 1)
    total = int(counts.sum())
    if total == 0:
        return math.nan, counts
    k = rows * cols
    return 100.0 * (1.0 - float(np.abs(counts - total / k).sum()) / total), counts


@dataclass(frozen=True)
class DistanceBin:
    """Matched-point depth error in one range of true depth."""

    low_m: float
    high_m: float
    count: int
    median_percent: float
    p95_percent: float


def error_by_distance(truth_m: NDArray[np.floating], depth_m: NDArray[np.floating],
                      edges_m: Sequence[float]) -> list[DistanceBin]:
    """Median and 95th percentile of ``|Z - Z_true| / Z_true`` (in %) per bin of true depth."""
    truth = np.asarray(truth_m, np.float64).ravel()
    depth = np.asarray(depth_m, np.float64).ravel()
    good = np.isfinite(truth) & np.isfinite(depth) & (truth > 0)
    truth, depth = truth[good], depth[good]
    relative = 100.0 * np.abs(depth - truth) / truth
    bins = []
    for low, high in zip(edges_m[:-1], edges_m[1:], strict=True):
        inside = (truth >= low) & (truth < high)
        values = relative[inside]
        bins.append(DistanceBin(float(low), float(high), int(values.size),
                                float(np.median(values)) if values.size else math.nan,
                                float(np.percentile(values, 95)) if values.size else math.nan))
    return bins

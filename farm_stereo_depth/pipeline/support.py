"""Step 8, the default dense stage: every pixel matched near the surface its support points span.

The kept matches are the support points (as in ELAS: Geiger, Roser and Urtasun, "Efficient
Large-Scale Stereo Matching", ACCV 2010). Each pixel is then matched on its own, but only at a few
disparities: those of a narrow band around the prior, the plane of the support triangle it lies
in, and, where that triangle spans a depth edge, those between (or at) its corners' disparities.
Its cost is the Hamming distance of the binary descriptors of :mod:`.boxbits`, unchanged by a
gain and an offset between the cameras, plus a penalty that grows with the distance from the
prior. What follows makes unsupported pixels NaN rather than wrong (:mod:`.cleanup` then
removes small segments, smooths and fills short gaps where the surface is continuous):

* The support points are the matches, one per 2x2 px cell (as the interpolated map takes them),
  that at least two others within 20 px agree with (their disparities within 1 px plus 0.15 px
  per px of distance): a single wrong match, such as a tree-line point matched 60 px off, would
  otherwise tilt every triangle around it.
* They are triangulated, and the triangles'
  planes are rasterized on the map's coarse grid (``dense_downscale``) together with the number
  of the triangle at each node; the prior of a pixel is the bilinear resize of that grid (the
  plane itself inside a triangle), its corners are those of its node's triangle. Nodes outside
  the support's hull take the prior of the nearest covered node of their row, or of the nearest
  covered row, and are searched in a wider band (+-4 px); left of the support, where the
  matcher could not search the whole range, over all of what the right image leaves (a near
  post at the left border has no support point; this found it, at ~20% more candidates).
* A triangle whose corners differ by more than 2 px spans a depth edge or a strongly slanted
  surface: its pixels also try every disparity between its lowest and highest corner (+-1 px),
  or, when they differ by more than 24 px, each corner's disparity +-1 px. So the pixels of a post
  in front of a field see the post's disparity and the field's, whatever the plane between them.
* The best disparity must be the right image's best too (left-right check, on the costs already
  computed: for each right pixel the least energy any left pixel reached through it).
* Sub-pixel disparity: a parabola through the Hamming costs at the best disparity and its two
  neighbours.

Measured on twelve rendered farm scenes (straight, curve, ramp; sunny, partly cloudy, cloudy,
watery), with the cleanup: see the README's Results. Speed: see :mod:`.kernels.support`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .boxbits import hamming
from .dense import _first_per_cell, rasterize_triangles, triangulate, upsample
from .kernels.support import (
    ENERGY_SCALE,
    KEY_BITS,
    NO_KEY,
    UNMATCHED_BITS,
    consistent_support,
    extend_prior,
    match_rows,
    triangle_corners,
)
from .neighbours import pairs_within

__all__ = ['SupportPlan', 'SupportPrior', 'consistent', 'match_support', 'plan_support',
           'reject_unlike', 'support_prior']

#: Support points agree with others within this distance, px.
SUPPORT_RADIUS_PX = 20.0
#: ... when their disparities differ by at most this ...
SUPPORT_TOLERANCE_PX = 1.0
#: ... plus this per px of distance (a road's disparity changes by ~0.1 px per row).
SUPPORT_SLOPE = 0.15
#: ... and a support point needs this many that agree with it.
SUPPORT_NEEDED = 2
#: Triangles whose corners differ by more than this also search between them, px.
SPAN_MIN_PX = 2.0
#: Up to this difference every disparity between the corners is tried; beyond, each corner's.
SPAN_FULL_PX = 24.0
#: Triangles steeper than this (px of disparity per px) may span a depth edge.
STEEP_GRADIENT = 0.0
#: The prior's penalty stops growing this far from it, px.
PRIOR_CAP_PX = 3.0
#: Half-width of the band searched at pixels outside the support's hull, px.
BAND_EXTENDED_PX = 4
#: Pixels nearer the image's left or right border than this are not matched, nor matched to
#: right pixels nearer it, px. 0: every pixel whose match lies inside the right image. A window
#: that runs past the border sees the border repeated (:mod:`.boxbits`), in both images alike,
#: and the narrow band around the prior does the rest: on the 84 pairs of the suite, matching
#: them (instead of keeping the window's reach, 7 px, away) raised the share of pixels known
#: from 93.7% to 95.6% on the farm roads and from 95.7% to 97.4% of the pixels both cameras
#: see in the obstacle scenes, while the share off by more than 1 px went from 1.04% to 1.06%
#: and from 2.12% to 2.14%.
MARGIN_PX = 0


def consistent(xy: NDArray[np.floating], disparity_px: NDArray[np.floating], *,
               radius_px: float = SUPPORT_RADIUS_PX, tolerance_px: float = SUPPORT_TOLERANCE_PX,
               slope: float = SUPPORT_SLOPE, needed: int = SUPPORT_NEEDED) -> NDArray[np.bool_]:
    """Tell which matches (M, 2) have ``needed`` others that agree with them.

    Match j agrees with match i when it lies within ``radius_px`` of it and their disparities
    differ by at most ``tolerance_px + slope * distance``.
    """
    points = np.ascontiguousarray(xy, np.float64).reshape(-1, 2)
    values = np.ascontiguousarray(disparity_px, np.float64).ravel()
    keep = np.zeros(points.shape[0], bool)
    if points.shape[0] == 0:
        return keep
    if kernels.enabled():
        consistent_support(points, values, float(radius_px), float(tolerance_px), float(slope),
                           int(needed), keep)
        return keep
    pairs = pairs_within(points, radius_px)
    delta = points[pairs[:, 0]] - points[pairs[:, 1]]
    distance_sq = delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1]
    # The pairs are within the radius already; the disparities must agree too.
    agree = (np.abs(values[pairs[:, 0]] - values[pairs[:, 1]])
             <= tolerance_px + slope * np.sqrt(distance_sq))
    count = (np.bincount(pairs[agree, 0], minlength=points.shape[0])
             + np.bincount(pairs[agree, 1], minlength=points.shape[0]))
    return np.asarray(count >= needed, bool)


@dataclass(frozen=True)
class SupportPlan:
    """Where the support points are and how they are triangulated (not their final disparities).

    Made by :func:`plan_support` from the kept matches' positions and first disparities, so
    that it can run while the disparities are still being refined; :func:`support_prior` then
    takes the refined ones.

    Attributes
    ----------
    width, height, step : int
        Image size and the coarse grid's step (``dense_downscale``).
    index : ndarray of int64, shape (K,)
        Which of the matches are the support points.
    grid_xy : ndarray of float64, shape (K, 2)
        Their positions on the coarse grid.
    simplices : ndarray of int64, shape (T, 3)
        Their Delaunay triangles (indices into ``index``).

    """

    width: int
    height: int
    step: int
    index: NDArray[np.int64]
    grid_xy: NDArray[np.float64]
    simplices: NDArray[np.int64]


def plan_support(xy: NDArray[np.floating], disparity_px: NDArray[np.floating], *, width: int,
                 height: int, downscale: int) -> SupportPlan:
    """Pick the support points among the matches at ``xy`` (M, 2) and triangulate them."""
    step = max(1, int(downscale))
    points = np.ascontiguousarray(xy, np.float64).reshape(-1, 2)
    values = np.asarray(disparity_px, np.float64).ravel()
    # One point per 2x2 px cell (neighbouring Canny pixels of one edge only add slivers), then
    # those that others agree with.
    thinned = _first_per_cell(points, width=width) if points.shape[0] else np.zeros(0, np.int64)
    first = thinned[consistent(points[thinned], values[thinned])]
    chosen = points[first]
    simplices = (triangulate(chosen, width=width, height=height) if chosen.shape[0] >= 3
                 else np.zeros((0, 3), np.int64))
    return SupportPlan(width, height, step, np.asarray(first, np.int64),
                       (chosen + 0.5) / step - 0.5, simplices)


@dataclass(frozen=True)
class SupportPrior:
    """The disparity each pixel is expected near, and the corners of its support triangle.

    Attributes
    ----------
    disparity_px : ndarray of float32, shape (H, W)
        The prior; NaN everywhere when there is no support triangle.
    corners : ndarray of float32, shape (Hc, Wc, 3)
        Disparities of the corners of each grid node's triangle, ascending.
    extended : ndarray of bool, shape (Hc, Wc)
        Nodes outside every triangle, which took a covered node's prior.
    step : int
        Grid node (i, j) holds pixels ``j * step .. j * step + step - 1`` down, likewise across.

    """

    disparity_px: NDArray[np.float32]
    corners: NDArray[np.float32]
    extended: NDArray[np.bool_]
    step: int


def support_prior(plan: SupportPlan, disparity_px: NDArray[np.floating]) -> SupportPrior:
    """Make the prior of a :class:`SupportPlan` with the matches' disparities (M,)."""
    step, width, height = plan.step, plan.width, plan.height
    grid_w, grid_h = -(-width // step), -(-height // step)
    values = np.asarray(disparity_px, np.float64)[plan.index]
    triangle = np.full((grid_h, grid_w), -1, np.int32)
    coarse = rasterize_triangles(plan.grid_xy, values, plan.simplices, width=grid_w,
                                 height=grid_h, index=triangle)
    corners = np.full((grid_h, grid_w, 3), np.nan, np.float32)
    if plan.simplices.shape[0] and kernels.enabled():
        triangle_corners(plan.grid_xy, values, plan.simplices, float(step), STEEP_GRADIENT,
                         triangle, corners)
    elif plan.simplices.shape[0]:
        per_triangle = np.sort(values[plan.simplices], axis=1).astype(np.float32)
        # A triangle on a plane that is not steep needs no search between its corners: its
        # plane is right there. Only the steep ones may bridge a depth edge.
        gentle = _gradient_px(plan.grid_xy[plan.simplices] * step, values[plan.simplices]) \
            <= STEEP_GRADIENT
        per_triangle[gentle] = per_triangle[gentle, :1]
        covered = triangle >= 0
        corners[covered] = per_triangle[triangle[covered]]
    extended = np.zeros((grid_h, grid_w), bool)
    if kernels.enabled():
        extend_prior(coarse, corners, extended)
    else:
        _extend_numpy(coarse, corners, extended)
    prior = np.empty((height, width), np.float32)
    upsample(coarse, step, prior)
    return SupportPrior(prior, corners, extended, step)


def _gradient_px(corners_xy: NDArray[np.float64],
                 values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Steepness (px of disparity per px) of each triangle's plane: corners (T, 3, 2), (T, 3)."""
    e1 = corners_xy[:, 1] - corners_xy[:, 0]
    e2 = corners_xy[:, 2] - corners_xy[:, 0]
    dv1 = values[:, 1] - values[:, 0]
    dv2 = values[:, 2] - values[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        gx = (dv1 * e2[:, 1] - dv2 * e1[:, 1]) / det
        gy = (e1[:, 0] * dv2 - e2[:, 0] * dv1) / det
        steep = np.hypot(gx, gy)
    return np.where(np.isfinite(steep), steep, np.inf)


def _extend_numpy(prior: NDArray[np.float32], corners: NDArray[np.float32],
                  extended: NDArray[np.bool_]) -> None:
    """:func:`.kernels.support.extend_prior` in numpy."""
    covered = ~np.isnan(prior)
    rows = np.flatnonzero(covered.any(axis=1))
    if rows.size == 0:
        return
    cols = np.arange(prior.shape[1])
    for row in rows:
        r = int(row)
        where = np.flatnonzero(covered[r])
        source = np.clip(cols, where[0], where[-1])
        fill = ~covered[r] & (source != cols)
        prior[r, fill] = prior[r, source[fill]]
        corners[r, fill] = corners[r, source[fill]]
        extended[r, fill] = True
    source_row = int(rows[0])
    for r in range(prior.shape[0]):
        if covered[r].any():
            source_row = r
            continue
        prior[r] = prior[source_row]
        corners[r] = corners[source_row]
        extended[r] = True


def match_support(left_bits: NDArray[np.uint64], right_bits: NDArray[np.uint64],
                  prior: SupportPrior, textured: NDArray[np.bool_], *, d_low_px: int,
                  d_high_px: int, band_px: int,
                  prior_weight: float, left_right_tolerance_px: float,
                  cost_bits: NDArray[np.uint8] | None = None,
                  rows: tuple[int, int, int] | None = None,
                  out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
    """Disparity (H, W) float32 of every pixel, matched near its prior; NaN where unmatched.

    Parameters
    ----------
    left_bits, right_bits : ndarray of uint64, shape (H, W)
        The descriptors of :func:`.boxbits.box_bits`.
    prior : SupportPrior
        From :func:`support_prior`.
    textured : ndarray of bool, shape (H, W)
        The left pixels with texture enough to be matched (:func:`.boxbits.textured`).
    d_low_px, d_high_px : int
        The disparity range searched (integers; the sub-pixel fit may go 0.5 px beyond).
    band_px : int
        Half-width of the band around the prior.
    prior_weight : float
        Penalty per px from the prior, in descriptor bits (of 64; capped at
        :data:`PRIOR_CAP_PX` px).
    left_right_tolerance_px : float
        Largest difference between a pixel's disparity and its right pixel's best.
    cost_bits : ndarray of uint8, shape (H, W), optional
        Where to write each matched pixel's Hamming distance to its best candidate
        (:data:`.kernels.support.UNMATCHED_BITS` elsewhere), for :func:`reject_unlike`.
    rows : (int, int, int), optional
        Only rows ``range(*rows)`` (into ``out``, which then holds the others): every other
        row on each of the pipeline's threads. Every row is matched on its own.
    out : ndarray of float32, shape (H, W), optional
        Where to write.

    Notes
    -----
    Energies are integers (:data:`.kernels.support.ENERGY_SCALE` per bit, the penalty rounded
    to the same unit), so the compiled and numpy versions choose the same disparities.

    """
    height, width = prior.disparity_px.shape
    if left_bits.shape != (height, width) or right_bits.shape != (height, width) \
            or not (left_bits.flags.c_contiguous and right_bits.flags.c_contiguous):
        msg = (f"match_support needs C-contiguous descriptors of the prior's shape "
               f'{(height, width)}, got {left_bits.shape} and {right_bits.shape}')
        raise ValueError(msg)
    y0, y1, stride = rows if rows is not None else (0, height, 1)
    if out is None:
        out = np.full((height, width), np.nan, np.float32)
    if cost_bits is None:
        cost_bits = np.empty((height, width), np.uint8)
    if kernels.enabled():
        match_rows(left_bits.reshape(-1), right_bits.reshape(-1), prior.disparity_px,
                   np.ascontiguousarray(textured, np.bool_), prior.corners, prior.extended,
                   prior.step, int(d_low_px), int(d_high_px), int(band_px), BAND_EXTENDED_PX,
                   float(prior_weight), PRIOR_CAP_PX, SPAN_MIN_PX, SPAN_FULL_PX, MARGIN_PX,
                   float(left_right_tolerance_px), y0, y1, stride, out, cost_bits)
        return out
    ys = np.arange(y0, y1, stride, dtype=np.int64)
    out[ys], cost_bits[ys] = _match_numpy(
        left_bits, right_bits, prior, textured, ys, d_low=int(d_low_px), d_high=int(d_high_px),
        band=int(band_px), weight=float(prior_weight), tolerance=float(left_right_tolerance_px))
    return out


def _candidates(prior: SupportPrior, ys: NDArray[np.int64], band: int, d_low: int,
                d_high: int) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Read the prior of rows ``ys`` and make their candidate ranges.

    For the pixels ``MARGIN_PX .. W - MARGIN_PX - 1``: the prior (R, N) and the lows and highs
    (R, N, 4) of the ranges (one with low > high is empty).
    """
    rows, cols = prior.extended.shape
    width = prior.disparity_px.shape[1]
    xs = np.arange(MARGIN_PX, width - MARGIN_PX)
    mu = prior.disparity_px[ys][:, xs].astype(np.float64)
    node_r = np.minimum(ys // prior.step, rows - 1)[:, None]
    node_c = np.minimum(xs // prior.step, cols - 1)[None, :]
    corners = prior.corners[node_r, node_c].astype(np.float64)
    outside = prior.extended[node_r, node_c]
    r = np.where(outside, BAND_EXTENDED_PX, band)
    lows = np.ones(mu.shape + (4,), np.int64)
    highs = np.zeros(mu.shape + (4,), np.int64)  # empty ranges unless set below
    with np.errstate(invalid='ignore'):
        finite = np.nan_to_num(mu)
        lows[..., 0] = np.floor(finite).astype(np.int64) - r
        highs[..., 0] = np.ceil(finite).astype(np.int64) + r
        span = corners[..., 2] - corners[..., 0]
        full = (span > SPAN_MIN_PX) & (span <= SPAN_FULL_PX)
        each = span > SPAN_FULL_PX
    # Left of the support, where the matches could not search their whole range: all of it.
    border = outside & (xs - MARGIN_PX < d_high)[None, :]
    lows[..., 0] = np.where(border, d_low, lows[..., 0])
    highs[..., 0] = np.where(border, d_high, highs[..., 0])
    # The band and a span between the corners make one range (the prior lies between them).
    with np.errstate(invalid='ignore'):
        span_low = np.floor(np.nan_to_num(corners[..., 0])).astype(np.int64) - 1
        span_high = np.ceil(np.nan_to_num(corners[..., 2])).astype(np.int64) + 1
        lows[..., 0] = np.where(full, np.minimum(lows[..., 0], span_low), lows[..., 0])
        highs[..., 0] = np.where(full, np.maximum(highs[..., 0], span_high), highs[..., 0])
        for k in range(3):
            at = np.floor(np.nan_to_num(corners[..., k]) + 0.5).astype(np.int64)
            lows[..., 1 + k] = np.where(each, at - 1, lows[..., 1 + k])
            highs[..., 1 + k] = np.where(each, at + 1, highs[..., 1 + k])
    return mu, lows, highs


def _match_numpy(left_bits: NDArray[np.uint64], right_bits: NDArray[np.uint64],
                 prior: SupportPrior, textured: NDArray[np.bool_], ys: NDArray[np.int64], *,
                 d_low: int, d_high: int, band: int, weight: float,
                 tolerance: float) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:
    """Rows ``ys`` of :func:`match_support` in numpy (the map and the cost bits).

    A loop over disparities, not pixels.
    """
    width = prior.disparity_px.shape[1]
    out = np.full((ys.size, width), np.nan, np.float32)
    bits_out = np.full((ys.size, width), UNMATCHED_BITS, np.uint8)
    xs = np.arange(MARGIN_PX, width - MARGIN_PX)
    if xs.size == 0 or ys.size == 0:
        return out, bits_out
    mu, lows, highs = _candidates(prior, ys, band, d_low, d_high)
    active = ~np.isnan(mu) & textured[ys][:, xs]
    high_ok = np.minimum(d_high, xs - MARGIN_PX)[None, :]
    left = left_bits[ys][:, xs]
    right = right_bits[ys]
    scale = ENERGY_SCALE
    weight16 = int(np.floor(weight * scale + 0.5))
    cap16 = int(np.floor(PRIOR_CAP_PX * scale + 0.5))
    mu16 = np.floor(np.nan_to_num(mu) * scale + 0.5).astype(np.int64)
    best = np.full(mu.shape, NO_KEY, np.int64)
    right_best = np.full((ys.size, width), NO_KEY, np.int64)
    for d in range(max(d_low, 0), d_high + 1):
        wanted = (((lows <= d) & (highs >= d)).any(axis=2) & active & (d >= d_low)
                  & (d <= high_ok))
        if not wanted.any():
            continue
        far = np.minimum(np.abs(d * scale - mu16), cap16)
        energy = (hamming(left, right[:, xs - d]) * scale + ((weight16 * far + 8) >> 4))
        key = np.where(wanted, (energy << KEY_BITS) | d, NO_KEY)
        np.minimum(best, key, out=best)
        # Left pixel x reaches right pixel x - d: one shifted minimum per disparity.
        np.minimum(right_best[:, xs - d], key, out=key)
        right_best[:, xs - d] = key
    mask = (1 << KEY_BITS) - 1
    matched = best != NO_KEY
    chosen = np.where(matched, best & mask, 0)
    back = np.take_along_axis(right_best, np.clip(xs[None, :] - chosen, 0, width - 1), axis=1)
    kept = matched & (np.abs((back & mask) - chosen) <= tolerance)
    best_bits = hamming(left, np.take_along_axis(right, np.clip(xs[None, :] - chosen, 0,
                                                                 width - 1), axis=1))
    fit = kept & (xs[None, :] - chosen - 1 >= MARGIN_PX) & (chosen >= 1)
    columns = np.clip(xs[None, :] - chosen, 1, width - 2)
    c_minus = hamming(left, np.take_along_axis(right, columns + 1, axis=1)).astype(np.float64)
    c_zero = best_bits.astype(np.float64)
    c_plus = hamming(left, np.take_along_axis(right, columns - 1, axis=1)).astype(np.float64)
    curvature = c_minus - 2.0 * c_zero + c_plus
    bent = fit & (curvature > 0.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        shift = np.clip(0.5 * (c_minus - c_plus) / curvature, -0.5, 0.5)
    offset = np.where(bent, shift, 0.0)
    out[:, xs] = np.where(kept, chosen + offset, np.nan).astype(np.float32)
    bits_out[:, xs] = np.where(kept, best_bits, UNMATCHED_BITS).astype(np.uint8)
    return out, bits_out


#: The least limit of :func:`reject_unlike`, in descriptor bits: a frame of near-perfect
#: matches (a median of 1-2 bits) keeps its ordinary noise.
UNLIKE_FLOOR_BITS = 8


def reject_unlike(disparity_px: NDArray[np.float32], cost_bits: NDArray[np.uint8], *,
                  ratio: float) -> float:
    """Set to NaN, in place, the pixels whose best candidate looks unlike them; return the limit.

    The limit is ``ratio`` times the frame's median distance of its matched pixels to their
    best candidates (at least :data:`UNLIKE_FLOOR_BITS`): relative to the frame, so that the
    cameras' noise, blur and exposure, which raise every distance, do not remove the right
    matches with the wrong. ``ratio`` 0 removes nothing (and returns NaN).

    Why: where the right camera cannot see a pixel (a gap between a person's legs, the ground
    behind a post), the band around the prior offers only wrong candidates, and their best,
    consistent with the right pixels' best, passed the left-right check. Unrelated windows
    differ in about 32 of the 64 bits; the right match of a rendered farm scene in 3-4 (its
    99th percentile 11-16).

    On the 84 pairs of the suite (mean over pairs: farm roads known / off by more than 1 px;
    obstacle scenes, pixels both cameras see, known / off by more than 1 px; off by more than
    2 px within 10 px of a discontinuity): off 95.6 / 1.06, 97.4 / 2.14, 8.27; ratio 5: 95.6 /
    1.05, 97.2 / 2.10, 8.10; 4: 95.5 / 1.00, 97.0 / 2.05, 7.92; 3.5 (the default): 95.3 /
    0.93, 96.7 / 1.98, 7.83; 3: 95.0 / 0.85, 96.4 / 1.89, 7.54. A smooth trade of known pixels
    for right ones; 3.5 keeps both farm-road targets (95% known, 1% off) with some margin.
    """
    if ratio <= 0:
        return float('nan')
    # The median of the sampled matched pixels from their histogram: np.median's value (the
    # mean of the two middle ones for an even count), without its sort (1 ms of 1.9).
    counts = np.bincount(cost_bits[::2, ::2].ravel(), minlength=UNMATCHED_BITS + 1)
    counts[UNMATCHED_BITS] = 0
    size = int(counts.sum())
    if size == 0:
        return float('nan')
    below = np.cumsum(counts)
    lower, upper = np.searchsorted(below, [(size - 1) // 2, size // 2], side='right')
    limit = max(float(ratio) * 0.5 * float(lower + upper), float(UNLIKE_FLOOR_BITS))
    np.copyto(disparity_px, np.float32(np.nan),
              where=(cost_bits > limit) & (cost_bits != UNMATCHED_BITS))
    return limit

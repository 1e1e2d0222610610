"""The images' word on each obstacle: it must match better as a face than as the ground.

Far ahead, a dense map can stand the ground up as a face. On the suite's farm roads nearly
every false obstacle of the ``support`` map is such a piece of ground, 7-19 m ahead: its
depth 10-50% too near and flattened over 10-60 rows (90% of them hold no sparse match, whose
disparities are right, so nothing held the map there). The obstacle test sees only depth, and
a flattened patch of ground is a face to it.

So each obstacle is matched once more, straight from the rectified images, under two kinds of
hypotheses for its pixels:

- the face: the disparities of the depth map (what the obstacle test saw);
- the ground: the disparities of the road's measured profile raised or lowered by each level
  of :data:`GROUND_LEVELS_M` (ruts below the road, verges, crops and banks above it), each
  pixel's ray cut with that surface (:func:`ground_cut_depth`: exactly, segment by segment of
  the profile, which past its last bin goes on at the fitted far grade, :func:`profile_ahead`).

The score of a hypothesis is the normalised cross-correlation of the left pixels with the
right image sampled (linearly, along the rows) at those disparities, over all the obstacle's
pixels at once: the cameras' gain and offset drop out, and hundreds of pixels outweigh the
noise of any one. Both images are first high-passed (grey less its Gaussian blur of
:data:`BLUR_SIGMA_PX`): shading and the coarse texture, which match under any shift of a
pixel or so, would otherwise lift the ground's score as much as the face's.

An obstacle whose best ground scores within ``margin`` of its face is the ground and is
dropped; one whose pixels mostly see no ground (above the horizon of every level) is kept, as
the ground cannot explain it.

With the sparse matches, an obstacle on which none agrees with the depth map needs the
stronger margin ``obstacle_unconfirmed_margin`` (0.1): far ahead the matches are right where
the dense map goes wrong, and 90% of the false obstacles held none. On the same pairs as
below that took the false obstacles from 22 to 11 in the farm pairs and from 6 to 5 in the
obstacle pairs (18 -> 13 and 4 -> 2), and found as many obstacles.

Measured on the 84 pairs of the suite with the ``support`` map (and on 84 pairs of other seeds
in brackets), at the margin of 0.02, without the matches: false obstacles in the 66 farm pairs
147 -> 23 (125 -> 18), in the 18 obstacle pairs 37 -> 6 (32 -> 4), obstacles detected 24 -> 24
of 28 (24 -> 23 of 29); on the exact depth none is lost (28 of 28, 28 of 29 as without the
check). On the plain grey images the false obstacles came to 18 (15), but one obstacle of the
exact depth was lost: a low bale 11 m ahead, whose smooth hay matched the ground at 0.3 m
within 0.013. Ground at the road's own level only (no raising or lowering) left 36 of the 147;
levels from -0.2 to 0.4 m left 23; a free grade of +-0.2 for the ground removed the false
obstacles but also 20 of 49 true ones (a steep enough slope fits a face to within the disparity
noise far ahead).

The cut was first found by iterating from the plane (the ray's depth at the surface's height
there, the profile's height at that distance, three times). On a ramp that runs away: far
ahead the rays graze the rising road, and each round moved the cut further from it (on one
ramp pair, ground 0.1 m above the profile came out at 3.0 px of disparity where the truth is
5.7 px). So no level explained the ramp's verges 12-19 m ahead, where the map stands them up
by 0.3-0.7 px, and those were all 11 false obstacles left in the 66 farm pairs. With the exact
cut, and the profile going on at its fitted grade past its last bin (a ramp still climbs
there; level, the rays far up it passed over it), the false obstacles in the 66 farm pairs
went from 11 to 0 (13 -> 0 on the other seeds; the cut alone: 11 -> 2, 13 -> 1), in the
obstacle pairs 5 -> 5 (2 -> 2), with as many obstacles found (24 of 28, 23 of 29) and none
lost on the exact depth; on SGBM's map 29 -> 2 in the farm pairs.

An obstacle the images keep is then peeled at its sides (:func:`side_columns`,
``obstacle_side_check``): a dense map spreads a thin face over a plain background beside it
(fence posts 8-11 cm wide and trunks came out 0.9-1.3 m wide, against the hazy tree line), so
that most of the obstacle found was background and it counted as missed. Each group of
:data:`SIDE_GROUP_PX` columns from either side inwards must match better at the map's
disparities than at every disparity farther away (by ``obstacle_side_margin``, 0.05), or it
goes; the obstacle is measured again from what stays. On the suite's 18 obstacle pairs with the
``support`` map (other seeds in brackets) that found 26 of 28 obstacles instead of 24 (25 of 29
instead of 23), placed 11 instead of 9 (6 instead of 7), and left 3 false obstacles instead of
5 (0 instead of 2); none appeared in the 66 farm pairs. Its cost is on the exact depth, where
it peels 3% of the obstacles' points (placing 22 of 28 instead of 24; 24 of 29 as before on the
other seeds), nine tenths of them on left sides: there the background just beside the outline
is hidden from the right camera, and the high-pass carries it into the outline's pixels. A
blur from inside the outline only lost the plain sides instead; a stricter rule on the left
side lost the halos there.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ..pipeline import kernels
from ..pipeline.calibration import Calibration
from .kernels import face_scores_kernel, ground_cut_kernel, shift_scores_kernel

__all__ = ['BLUR_SIGMA_PX', 'GROUND_LEVELS_M', 'MAX_PIXELS', 'SIDE_GROUP_PX', 'FaceEvidence',
           'confirming_matches', 'face_evidence', 'grey_u8', 'ground_cut_depth',
           'ground_disparity', 'profile_ahead', 'side_columns', 'texture_image']

#: The high pass: grey less its Gaussian blur of this sigma, px, over 3 sigma either side.
BLUR_SIGMA_PX = 2.0
_BLUR_RADIUS_PX = 6
#: Levels of the ground hypotheses about the road's measured profile, m.
GROUND_LEVELS_M = np.round(np.arange(-0.2, 0.8 + 1e-9, 0.05), 2)
#: An obstacle's pixels are thinned to at most this many (evenly, in their order).
MAX_PIXELS = 512
#: Fewest pixels seeing both the face and the ground for a judgement (fewer: kept).
MIN_PIXELS = 30
#: An obstacle's sides are judged in groups of this many image columns, px ...
SIDE_GROUP_PX = 4
#: ... each against every disparity from the rig's offset to its face's less this, px ...
FARTHER_GAP_PX = 1.0
#: ... in steps of this, px.
FARTHER_STEP_PX = 0.5
#: A side group with fewer pixels than this is too small to hold the face: it is peeled.
MIN_SIDE_PIXELS = 12
#: A ground level is scored only when it sees this share of the pixels (the rest lies above
#: its horizon or off the right image).
MIN_SEEN_SHARE = 0.9


@dataclass(frozen=True)
class FaceEvidence:
    """The scores of one obstacle's pixels.

    Attributes
    ----------
    face : float
        Correlation under the depth map's disparities (NaN: too few pixels see the ground).
    ground : float
        The best correlation under the ground's (NaN: no level seen by enough pixels).
    level_m : float
        The ground level that scored best.
    pixels : int
        Pixels scored.

    """

    face: float
    ground: float
    level_m: float
    pixels: int

    def is_ground(self, margin: float) -> bool:
        """Whether the ground explains the images within ``margin`` of the face."""
        return bool(np.isfinite(self.ground) and np.isfinite(self.face)
                    and self.face - self.ground <= margin)


def grey_u8(image: NDArray[Any]) -> NDArray[np.uint8]:
    """Return the image in grey, uint8 (RGB as OpenCV weighs it; RGBA without its alpha)."""
    array = np.asarray(image)
    if array.ndim == 3:
        array = cv2.cvtColor(np.ascontiguousarray(array[:, :, :3]), cv2.COLOR_RGB2GRAY)
    return np.asarray(array, np.uint8)


def texture_image(image: NDArray[np.uint8] | NDArray[np.floating]) -> NDArray[np.float32]:
    """Return the image as float32 grey (as :func:`grey_u8`), less its Gaussian blur."""
    array = np.asarray(image)
    grey = np.asarray(grey_u8(array) if array.ndim == 3 else array, np.float32)
    size = 2 * _BLUR_RADIUS_PX + 1
    return np.asarray(grey - cv2.GaussianBlur(grey, (size, size), BLUR_SIGMA_PX), np.float32)


def ground_disparity(calibration: Calibration, origin_m: NDArray[np.float64],
                     rotation: NDArray[np.float64], profile_m: tuple[NDArray[np.float64],
                                                                     NDArray[np.float64]],
                     u_px: NDArray[Any], v_px: NDArray[Any],
                     levels_m: NDArray[np.floating]) -> NDArray[np.float64]:
    """Disparity of each pixel's ray cut with the profile raised by each level.

    Parameters
    ----------
    calibration : Calibration
        Of the rectified left camera.
    origin_m, rotation : ndarray
        The road frame in the optical frame (:meth:`Plane.frame`).
    profile_m : (ndarray, ndarray)
        Forward distances and measured heights of the profile's bins (NaN: unseen); with fewer
        than two seen, the road plane.
    u_px, v_px : ndarray, shape (N,)
        The pixels.
    levels_m : ndarray, shape (L,)
        Heights of the surfaces above the profile.

    Returns
    -------
    ndarray of float64, shape (L, N)
        NaN where the ray does not reach the surface ahead.

    """
    along = _rays_along(calibration, rotation, u_px, v_px)
    if kernels.enabled():
        depth = np.empty((len(levels_m), len(u_px)))
        ground_cut_kernel(along, rotation.T @ origin_m, *_seen_bins(profile_m),
                          np.ascontiguousarray(levels_m, np.float64), depth)
    else:
        depth = ground_cut_depth(along, rotation.T @ origin_m, profile_m, levels_m)
    with np.errstate(divide='ignore', invalid='ignore'):
        disparity: NDArray[np.float64] = (calibration.focal_baseline_px_m / depth
                                          + calibration.disparity_offset_px)
    return disparity


def _rays_along(calibration: Calibration, rotation: NDArray[np.float64], u_px: NDArray[Any],
                v_px: NDArray[Any]) -> NDArray[np.float64]:
    """Return each pixel's ray in the road frame: forward, left and up per metre of depth."""
    ray = np.stack([(np.asarray(u_px, np.float64) - calibration.cx_px) / calibration.fx_px,
                    (np.asarray(v_px, np.float64) - calibration.cy_px) / calibration.fy_px,
                    np.ones(len(u_px))], axis=1)
    return np.ascontiguousarray(ray @ rotation)


def _seen_bins(profile_m: tuple[NDArray[np.float64], NDArray[np.float64]]) -> tuple[
        NDArray[np.float64], NDArray[np.float64]]:
    """Return the distances and heights of the profile's seen bins; none with fewer than two.

    With none, the ground is the road plane (the kernels and :func:`ground_cut_depth` alike).
    """
    distance, height = (np.asarray(a, np.float64) for a in profile_m)
    seen = np.isfinite(height)
    if seen.sum() < 2:
        return np.zeros(0), np.zeros(0)
    return np.ascontiguousarray(distance[seen]), np.ascontiguousarray(height[seen])


def profile_ahead(profile_m: tuple[NDArray[np.float64], NDArray[np.float64]],
                  far_grade: float, *, reach_m: float) -> tuple[NDArray[np.float64],
                                                               NDArray[np.float64]]:
    """Return the profile's seen bins and one more, ``reach_m`` past the last on ``far_grade``.

    Past the last bin with a level, the ground goes on as the fitted profile does (a ramp
    still climbing), not level: far up a ramp the rays would otherwise pass over it. With
    fewer than two bins seen it stays the plane.
    """
    distance, height = (np.asarray(a, np.float64) for a in profile_m)
    seen = np.isfinite(height)
    if seen.sum() < 2 or not math.isfinite(far_grade):
        return distance, height
    last = np.flatnonzero(seen)[-1]
    end = distance[last] + reach_m
    return (np.append(distance[:last + 1], end),
            np.append(height[:last + 1], height[last] + far_grade * reach_m))


def ground_cut_depth(along: NDArray[np.float64], base: NDArray[np.float64],
                     profile_m: tuple[NDArray[np.float64], NDArray[np.float64]],
                     levels_m: NDArray[np.floating]) -> NDArray[np.float64]:
    """Depth at which each ray first meets the profile raised by each level.

    Along a ray, its height above the raised profile is piecewise linear in the depth, with a
    corner where the ray passes over each bin's centre (the profile is linear between them and
    level beyond the first and the last). So the first cut is found exactly, segment by
    segment: no iteration, which on a ramp, where the rays far ahead graze the rising road,
    would run away from the cut rather than settle on it.

    Parameters
    ----------
    along : ndarray, shape (N, 3)
        Each ray's forward, left and up in the road frame per metre of depth.
    base : ndarray, shape (3,)
        ``rotation.T @ origin``: the camera stands at ``-base`` in the road frame.
    profile_m : (ndarray, ndarray)
        The profile's bins: forward distances and heights (NaN: unseen); with fewer than two
        seen, the road plane.
    levels_m : ndarray, shape (L,)
        Heights of the surfaces above the profile.

    Returns
    -------
    ndarray of float64, shape (L, N)
        NaN where the ray does not meet the surface ahead (it passes above it, or the
        camera is under it).

    """
    distance, height = _seen_bins(profile_m)
    forward, up = along[:, 0:1], along[:, 2:3]
    with np.errstate(divide='ignore', invalid='ignore'):
        corners = np.where(forward > 0, (distance[None, :] + base[0]) / forward, 0.0)
    depth_at = np.concatenate([np.zeros((along.shape[0], 1)), np.maximum(corners, 0.0)], 1)
    ground = (np.interp(depth_at * forward - base[0], distance, height)
              if distance.size else np.zeros_like(depth_at))
    levels = np.asarray(levels_m, np.float64)[:, None, None]
    above = (depth_at * up - base[2]) - ground - levels  # (L, N, K + 1)
    under = above <= 0.0
    first = np.argmax(under, axis=2)  # the first corner under the surface
    met = under.any(axis=2)
    inside = np.full(first.shape, np.nan)
    if depth_at.shape[1] > 1:  # the cut between that corner and the one before
        j = np.maximum(first, 1)[..., None]
        t = np.broadcast_to(depth_at, above.shape)
        t0, t1 = (np.take_along_axis(t, i, 2)[..., 0] for i in (j - 1, j))
        g0, g1 = (np.take_along_axis(above, i, 2)[..., 0] for i in (j - 1, j))
        with np.errstate(divide='ignore', invalid='ignore'):
            inside = t0 + g0 * (t1 - t0) / (g0 - g1)
    with np.errstate(divide='ignore', invalid='ignore'):  # beyond the last, the level profile
        beyond = np.where(up[:, 0] < 0, depth_at[:, -1] + above[..., -1] / -up[:, 0], np.nan)
    depth = np.where(met, inside, beyond)
    depth[met & (first == 0)] = np.nan  # the camera under the surface
    depth[~((depth > 0) & (depth < np.inf))] = np.nan
    return np.asarray(depth, np.float64)


def _sample_rows(grey: NDArray[np.float32], x: NDArray[np.float64], rows: NDArray[np.intp],
                 valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Linear samples of ``grey`` at columns ``x`` (any shape, last axis as ``rows``).

    NaN where not ``valid`` or off ``grey``.
    """
    width = grey.shape[1]
    with np.errstate(invalid='ignore'):
        left = np.floor(x)
        inside = valid & np.isfinite(x) & (left >= 0) & (left <= width - 2)
    column = np.where(inside, left, 0).astype(np.intp)
    share = np.where(inside, x - left, 0.0)
    rows_b = np.broadcast_to(rows, x.shape)
    value = (1.0 - share) * grey[rows_b, column] + share * grey[rows_b, column + 1]
    return np.where(inside, value, np.nan)


def _correlation(left: NDArray[np.float64], right: NDArray[np.float64]) -> NDArray[np.float64]:
    """Normalised cross-correlation of ``left`` (N,) with each row of ``right`` (L, N).

    Over the pixels each row sees (finite); NaN for a row that sees fewer than
    :data:`MIN_SEEN_SHARE` of them.
    """
    seen = np.isfinite(right)
    count = seen.sum(axis=1)
    a = np.where(seen, left[None, :], 0.0)
    b = np.where(seen, right, 0.0)
    with np.errstate(divide='ignore', invalid='ignore'):
        a = a - a.sum(axis=1, keepdims=True) / count[:, None]
        b = b - b.sum(axis=1, keepdims=True) / count[:, None]
        a, b = np.where(seen, a, 0.0), np.where(seen, b, 0.0)
        score = (a * b).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1) + 1e-9)
    return np.where(count >= MIN_SEEN_SHARE * left.shape[0], score, np.nan)


#: Rows and columns of margin around a crop for its blur, so that a crop's blur inside equals
#: the whole image's.
_BLUR_PAD_PX = _BLUR_RADIUS_PX + 1


def _texture_crop(image: NDArray[Any], rows: tuple[int, int],
                  columns: tuple[int, int]) -> tuple[NDArray[np.float32], int, int]:
    """:func:`texture_image` of a crop of ``image`` (its values equal the whole image's).

    Returns the crop's texture and its first row and column in the image.
    """
    height, width = np.shape(image)[:2]
    top, left = max(rows[0] - _BLUR_PAD_PX, 0), max(columns[0] - _BLUR_PAD_PX, 0)
    bottom = min(rows[1] + _BLUR_PAD_PX, height)
    right = min(columns[1] + _BLUR_PAD_PX, width)
    return texture_image(np.asarray(image)[top:bottom, left:right]), top, left


def _textured_pixels(left_image: NDArray[Any], right_image: NDArray[Any], xs: NDArray[np.int64],
                     ys: NDArray[np.int64], face: NDArray[np.float64], width: int, *,
                     right_from: int) -> _Pixels:
    """Return the pixels with their left texture and the right texture from ``right_from`` on.

    Only the crops around the pixels' rows are high-passed (:func:`_texture_crop`).
    """
    rows = (int(ys.min()), int(ys.max()) + 1)
    left_tex, top, first = _texture_crop(left_image, rows, (int(xs.min()), int(xs.max()) + 1))
    right_tex, top_r, first_r = _texture_crop(right_image, rows, (right_from, int(xs.max()) + 2))
    return _Pixels(xs, ys, (ys - top_r).astype(np.intp), face,
                   left_tex[ys - top, xs - first].astype(np.float64), right_tex, first_r, width)


def _pixels_of(pixel_xy: NDArray[np.integer], stride_px: int,
               shape: tuple[int, ...]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Return the pixels (columns, rows) of samples, each the ``stride_px`` square it starts."""
    step = max(int(stride_px), 1)
    dy, dx = np.divmod(np.arange(step * step), step)
    xs = (np.asarray(pixel_xy[:, 0:1], np.int64) + dx[None, :]).ravel()
    ys = (np.asarray(pixel_xy[:, 1:2], np.int64) + dy[None, :]).ravel()
    inside = (xs < shape[1]) & (ys < shape[0])
    return xs[inside], ys[inside]


def face_evidence(left_image: NDArray[Any], right_image: NDArray[Any],
                  depth_m: NDArray[np.floating], pixel_xy: NDArray[np.integer],
                  stride_px: int, calibration: Calibration, origin_m: NDArray[np.float64],
                  rotation: NDArray[np.float64],
                  profile_m: tuple[NDArray[np.float64], NDArray[np.float64]],
                  levels_m: NDArray[np.floating] = GROUND_LEVELS_M) -> FaceEvidence:
    """Score one obstacle as a face and as the ground (see the module's docstring).

    Parameters
    ----------
    left_image, right_image : ndarray, shape (H, W) or (H, W, 3)
        The rectified pair the depth map was made from (RGB or grey). Only the crops around
        the obstacle's pixels are high-passed (:func:`texture_image`).
    depth_m : ndarray, shape (H, W)
        The depth map.
    pixel_xy : ndarray of int, shape (N, 2)
        The obstacle's sampled pixels; each stands for the ``stride_px`` square it starts.
    stride_px : int
        The depth map's sampling step of ``pixel_xy``.
    calibration : Calibration
        Of the rectified left camera.
    origin_m, rotation : ndarray
        The road frame.
    profile_m : (ndarray, ndarray)
        The profile's bins: forward distances and measured heights.
    levels_m : ndarray
        The ground levels tried.

    """
    width = depth_m.shape[1]
    xs, ys = _pixels_of(pixel_xy, stride_px, depth_m.shape)
    if xs.size > MAX_PIXELS:
        pick = np.linspace(0, xs.size - 1, MAX_PIXELS).astype(np.intp)
        xs, ys = xs[pick], ys[pick]
    depth = np.asarray(depth_m[ys, xs], np.float64)
    with np.errstate(divide='ignore', invalid='ignore'):
        face = calibration.focal_baseline_px_m / depth + calibration.disparity_offset_px
    levels = np.asarray(levels_m, np.float64)
    road = ground_disparity(calibration, origin_m, rotation, profile_m, xs, ys, np.zeros(1))[0]
    usable = np.isfinite(face) & (depth > 0) & np.isfinite(road)
    if usable.sum() < MIN_PIXELS:
        return FaceEvidence(np.nan, np.nan, np.nan, int(usable.sum()))
    # The right image from its first column on: every ground level samples inside.
    pixels = _textured_pixels(left_image, right_image, xs[usable], ys[usable], face[usable],
                              width, right_from=0)
    if kernels.enabled():
        scores = _scores_compiled(pixels, calibration, origin_m, rotation, profile_m, levels)
    else:
        scores = face_scores_numpy(pixels, calibration, origin_m, rotation, profile_m, levels)
    face_score, ground_scores = scores[0], scores[1:]
    if not np.isfinite(ground_scores).any():
        return FaceEvidence(float(face_score), np.nan, np.nan, int(pixels.xs.size))
    best = int(np.nanargmax(ground_scores))
    return FaceEvidence(float(face_score), float(ground_scores[best]), float(levels[best]),
                        int(pixels.xs.size))


def side_columns(left_image: NDArray[Any], right_image: NDArray[Any],
                 depth_m: NDArray[np.floating], pixel_xy: NDArray[np.integer], stride_px: int,
                 calibration: Calibration, margin: float) -> NDArray[np.bool_]:
    """Which of an obstacle's points to keep once the sides the images deny are peeled.

    A dense map spreads a near face over the background beside it, the more so where that
    background is plain (a post against the hazy tree line comes out a metre wide). So the
    obstacle's pixels are taken in groups of :data:`SIDE_GROUP_PX` image columns, from each
    side inwards, and each group is matched from the images as in :func:`face_evidence`: at
    the depth map's disparities, and at each disparity farther away than its face (from the
    rig's offset up to :data:`FARTHER_GAP_PX` short of the face, every
    :data:`FARTHER_STEP_PX`). A group whose face does not beat its best farther disparity by
    more than ``margin`` (or that holds fewer than :data:`MIN_SIDE_PIXELS` pixels) is
    peeled; the first group that does stops the peeling on that side. Inside, the obstacle
    is kept as it is, plain parts included; and if no group holds the face, nothing is peeled.

    Parameters
    ----------
    left_image, right_image, depth_m, stride_px, calibration
        As for :func:`face_evidence`.
    pixel_xy : ndarray of int, shape (N, 2)
        The obstacle's sampled pixels.
    margin : float
        Correlation (0..2) by which the face must beat the farther disparities.

    Returns
    -------
    ndarray of bool, shape (N,)

    """
    width = depth_m.shape[1]
    xs, ys = _pixels_of(pixel_xy, stride_px, depth_m.shape)
    with np.errstate(divide='ignore', invalid='ignore'):
        face = (calibration.focal_baseline_px_m / np.asarray(depth_m[ys, xs], np.float64)
                + calibration.disparity_offset_px)
    usable = np.isfinite(face)
    keep = np.ones(pixel_xy.shape[0], bool)
    if not usable.any():
        return keep
    xs, face = xs[usable], face[usable]
    # The right image from the nearest face's match on (every hypothesis is the face or
    # farther).
    nearest = max(int(np.floor(xs.min() - face.max())) - 1, 0)
    pixels = _textured_pixels(left_image, right_image, xs, ys[usable], face, width,
                              right_from=nearest)
    group = xs // SIDE_GROUP_PX
    order = np.argsort(group, kind='stable')
    groups, starts = np.unique(group[order], return_index=True)
    ends = np.append(starts[1:], order.size)
    scores_of = _shift_scores_compiled if kernels.enabled() else shift_scores_numpy

    def holds_face(index: int) -> bool:
        members = order[starts[index]:ends[index]]
        if members.size < MIN_SIDE_PIXELS:
            return False
        farther = np.arange(calibration.disparity_offset_px + 0.5 * FARTHER_STEP_PX,
                            float(np.median(face[members])) - FARTHER_GAP_PX, FARTHER_STEP_PX)
        scores = scores_of(pixels.take(members), farther)
        if not np.isfinite(scores[0]):
            return False
        others = scores[1:][np.isfinite(scores[1:])]
        return not (others.size and scores[0] - others.max() <= margin)

    count = groups.size
    low = next((i for i in range(count) if holds_face(i)), None)
    if low is None:
        return keep
    high = next(i for i in range(count - 1, -1, -1) if i == low or holds_face(i))
    columns = pixel_xy[:, 0] // SIDE_GROUP_PX
    return np.asarray((columns >= groups[low]) & (columns <= groups[high]), bool)


def shift_scores_numpy(pixels: _Pixels, shifts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the correlations at the face's disparities (first) and at each uniform shift."""
    x = pixels.xs.astype(np.float64)
    x_right = np.concatenate([(x - pixels.face)[None, :], x[None, :] - shifts[:, None]])
    right = _sample_rows(pixels.right, x_right - pixels.first, pixels.rows,
                         valid=(x_right >= 0) & (x_right <= pixels.width - 1))
    return _correlation(pixels.left, right)


def _shift_scores_compiled(pixels: _Pixels, shifts: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`shift_scores_numpy` by :func:`.kernels.shift_scores_kernel`."""
    scores = np.empty(shifts.shape[0] + 1)
    shift_scores_kernel(np.ascontiguousarray(pixels.left, np.float64), pixels.right,
                        np.ascontiguousarray(pixels.xs, np.int64),
                        np.ascontiguousarray(pixels.rows, np.int64),
                        np.ascontiguousarray(pixels.face, np.float64),
                        np.ascontiguousarray(shifts, np.float64),
                        np.array([float(pixels.width), float(pixels.first), MIN_SEEN_SHARE]),
                        scores)
    return scores


@dataclass(frozen=True)
class _Pixels:
    """An obstacle's scored pixels and what their scores are made of.

    ``xs``, ``ys``: image columns and rows; ``rows``: rows of ``right`` (a crop of the right
    texture whose first column is the image's ``first``); ``face``: the depth map's
    disparities; ``left``: the left texture at the pixels; ``width``: the image's.
    """

    xs: NDArray[np.int64]
    ys: NDArray[np.int64]
    rows: NDArray[np.intp]
    face: NDArray[np.float64]
    left: NDArray[np.float64]
    right: NDArray[np.float32]
    first: int
    width: int

    def take(self, index: NDArray[np.intp]) -> _Pixels:
        """Return these pixels at ``index`` (the same texture crop)."""
        return _Pixels(self.xs[index], self.ys[index], self.rows[index], self.face[index],
                       self.left[index], self.right, self.first, self.width)


def face_scores_numpy(pixels: _Pixels, calibration: Calibration, origin_m: NDArray[np.float64],
                      rotation: NDArray[np.float64],
                      profile_m: tuple[NDArray[np.float64], NDArray[np.float64]],
                      levels: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the correlations of the face (first) and of each ground level (the reference)."""
    ground = ground_disparity(calibration, origin_m, rotation, profile_m, pixels.xs,
                              pixels.ys, levels)
    x_right = np.concatenate([(pixels.xs - pixels.face)[None, :], pixels.xs - ground])
    right = _sample_rows(pixels.right, x_right - pixels.first, pixels.rows,
                         valid=(x_right >= 0) & (x_right <= pixels.width - 1))
    return _correlation(pixels.left, right)


def _scores_compiled(pixels: _Pixels, calibration: Calibration, origin_m: NDArray[np.float64],
                     rotation: NDArray[np.float64],
                     profile_m: tuple[NDArray[np.float64], NDArray[np.float64]],
                     levels: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`face_scores_numpy` by :func:`.kernels.face_scores_kernel`."""
    along = _rays_along(calibration, rotation, pixels.xs, pixels.ys)
    base = rotation.T @ origin_m
    distance, height = _seen_bins(profile_m)
    c = np.array([calibration.focal_baseline_px_m, calibration.disparity_offset_px,
                  float(pixels.width), float(pixels.first), MIN_SEEN_SHARE])
    scores = np.empty(levels.shape[0] + 1)
    face_scores_kernel(np.ascontiguousarray(pixels.left, np.float64), pixels.right,
                       np.ascontiguousarray(pixels.xs, np.int64),
                       np.ascontiguousarray(pixels.rows, np.int64),
                       np.ascontiguousarray(pixels.face, np.float64), along, base,
                       distance, height, np.ascontiguousarray(levels, np.float64), c, scores)
    return scores


def confirming_matches(matches: tuple[NDArray[Any], NDArray[Any]], points: Any,
                       depth_m: NDArray[np.floating], calibration: Calibration,
                       stride_px: int) -> NDArray[np.int64]:
    """Count, per obstacle id, the sparse matches on it that agree with the depth map.

    A match is on an obstacle when its pixel's sample (``stride_px`` squares, as the obstacle
    points are sampled) is one of the obstacle's points, and agrees when its disparity is
    within 1 px of the depth map's there.

    Parameters
    ----------
    matches : (ndarray, ndarray)
        Left points (M, 2) and depths (M,), m.
    points : ObstaclePoints
        The obstacles' points.
    depth_m : ndarray, shape (H, W)
        The depth map.
    calibration : Calibration
        Of the rectified left camera.
    stride_px : int
        The sampling step of the obstacle points.

    Returns
    -------
    ndarray of int64, shape (max id + 1,)

    """
    height, width = depth_m.shape
    step = max(int(stride_px), 1)
    ids = np.asarray(points.obstacle_id, np.int64)
    size = int(ids.max(initial=0)) + 1
    xy = np.asarray(matches[0], np.float64).reshape(-1, 2)
    match_depth = np.asarray(matches[1], np.float64).ravel()
    if ids.size == 0 or xy.shape[0] == 0:
        return np.zeros(size, np.int64)
    # The obstacles' samples by their cell index, sorted: each match's cell is looked up.
    pixel = np.asarray(points.pixel_xy, np.int64)
    columns = -(-width // step)
    sample = (pixel[:, 1] // step) * columns + pixel[:, 0] // step
    order = np.argsort(sample, kind='stable')
    sample, owners = sample[order], ids[order]
    cols = np.clip(np.rint(xy[:, 0]).astype(np.int64), 0, width - 1)
    rows = np.clip(np.rint(xy[:, 1]).astype(np.int64), 0, height - 1)
    cell = (rows // step) * columns + cols // step
    at = np.minimum(np.searchsorted(sample, cell), sample.size - 1)
    on = sample[at] == cell
    map_depth = np.asarray(depth_m[rows[on], cols[on]], np.float64)
    with np.errstate(divide='ignore', invalid='ignore'):
        gap = np.abs(calibration.focal_baseline_px_m / match_depth[on]
                     - calibration.focal_baseline_px_m / map_depth)
    owner = owners[at[on]][gap <= 1.0]
    return np.bincount(owner, minlength=size).astype(np.int64)

"""The coarse pass of the improved matcher: normalized correlation of 8 box means.

The coarse descriptor of a pixel is the 8 box means v1 .. v8 of the 5x5 neighbourhood (the
layout of step 4) in the mean image alone. Two pixels are compared by the cosine of their
descriptors once each has its mean removed (zero-mean normalized correlation), which ignores a
gain and an offset between the cameras; the cost is ``1 - cosine`` (0 for a perfect match, 2 for
an inverted one). Every candidate of a point's row in the disparity range is scored, and the best
local minima go on to the fine pass (:mod:`.fine`).

How it is computed, and why (640x480, ~5000 points, disparities 1..64, this project's 2-core
VM, median of several runs; "in the pipeline" means with the caches as a frame leaves them):

* :class:`CoarseImage` is just the three box-mean maps (2x2, 3x2, 2x3) of the mean image, one
  ``cv2.boxFilter`` each into one reused buffer (~0.6 ms an image). The 8 values of a pixel are
  8 fixed offsets into it. An earlier layout interleaved the 8 values of every pixel with
  ``cv2.merge`` and kept a dense map of inverse norms: ~3.3 ms an image (~5 ms in the
  pipeline), for candidates of which only a fraction are ever read.
* Candidates of one point are consecutive pixels of one row, so for each of the 8 offsets they
  are one contiguous run of M floats. A strided view over the buffer has such a run at every
  position, and one fancy index copies the 8 runs of all N points, (N, 8, M), in ~1 ms.
* Scores and norms come from that copy: one batched product ``(N, 2, 8) @ (N, 8, M)`` gives
  ``u . v`` and ``sum v`` (the point's own descriptor ``u`` is zero-mean and unit, so
  ``u . (v - mean v) = u . v``), one einsum ``sum v^2``. The maps hold the mean image minus
  128: ``sum v^2 - (sum v)^2 / 8`` then loses 10x less to float32 rounding at near-flat pixels
  (largest cost error against float64 0.011 instead of 0.106), and the correlation ignores the
  shift. Plain 2-D products against a vector are avoided on purpose: they go to OpenBLAS,
  whose threads made a 0.4 ms product take 15 ms while the two cores were busy.
* The finalists are the lowest local minima of each row of costs: the first is the row's
  ``argmin`` (the minimum is a local minimum), the next ones ``argmin`` of the costs with the
  other columns masked by one ``np.where`` against the lower neighbour (~0.7 ms for 2500 x 64;
  ``argpartition`` + ``argsort`` with boolean-index masking took ~2.5 ms).

The input is the 8-bit mean image (the one Canny sees). On the plane pairs and six farm scenes
it matched the float mean image within 0.6% of the match count and 0.1 point of accuracy
(farm scenes: 14245 against 14335 matches, 75.6% against 75.4% within 1 px, with the first
version's defaults), and it saves the float image.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from . import kernels
from .descriptor import BOXES, PAD_PX
from .kernels.match import FLAT_NORM_SQ, inverse_norms
from .workspace import Workspace

__all__ = ['CoarseImage', 'ForwardSearch', 'backward_best', 'coarse_image',
           'forward_search', 'with_norms']



@dataclass(frozen=True)
class CoarseImage:
    """The three box-mean maps of a mean image, laid out for window reads.

    Attributes
    ----------
    maps : ndarray of float32, shape (guard + 3 * H * W + guard,)
        The 2x2, 3x2 and 2x3 box means (top-left anchored) one after the other, row-major,
        between zero guard bands.
    width, height : int
        Image size in px.
    guard : int
        Zero values before and after the maps.
    offsets : ndarray of int64, shape (8,)
        Where box v(k+1) of pixel (x, y) is: ``maps[guard + y * W + x + offsets[k]]``.
    inv_norm : ndarray of float32, shape (guard + H * W + guard,), or None
        ``1 / |v - mean v|`` of every pixel's descriptor v at ``guard + y * W + x`` (0 where
        flat), for the compiled matcher (:mod:`.kernels.match`); None when it is not in use.

    """

    maps: NDArray[np.float32]
    width: int
    height: int
    guard: int
    offsets: NDArray[np.int64]
    inv_norm: NDArray[np.float32] | None = None

    def vectors_at(self, xs: NDArray[np.int64], ys: NDArray[np.int64]) -> NDArray[np.float32]:
        """Coarse descriptors (N, 8) at pixels with a full neighbourhood."""
        base = self.guard + ys * self.width + xs
        return np.asarray(self.maps[base[:, None] + self.offsets[None, :]], np.float32)

    def unit_at(self, xs: NDArray[np.int64], ys: NDArray[np.int64]) -> NDArray[np.float32]:
        """Zero-mean, unit-norm descriptors (N, 8) at pixels with a full neighbourhood.

        A flat neighbourhood (no direction) gives zeros.
        """
        vectors = self.vectors_at(xs, ys)
        vectors -= vectors.mean(axis=1, keepdims=True)
        squared = np.einsum('ij,ij->i', vectors, vectors)
        inv = np.where(squared > FLAT_NORM_SQ, 1.0 / np.sqrt(np.maximum(squared, 1e-30)), 0.0)
        vectors *= inv.astype(np.float32)[:, None]
        return vectors

    def windows(self, xs: NDArray[np.int64], ys: NDArray[np.int64],
                length: int) -> NDArray[np.float32]:
        """Descriptors (N, 8, length) of ``length`` pixels from each (x, y) on along its row.

        A copy; pixels past the row's ends hold neighbouring rows' values (mask them).
        """
        view = as_strided(self.maps, shape=(self.maps.shape[0] - length + 1, length),
                          strides=(self.maps.strides[0], self.maps.strides[0]),
                          writeable=False)
        base = self.guard + ys * self.width + xs
        return np.asarray(view[base[:, None] + self.offsets[None, :]], np.float32)


def coarse_image(mean_u8: NDArray[np.uint8], *, guard: int, workspace: Workspace,
                 name: str, norms: bool = True) -> CoarseImage:
    """Box-mean maps of a mean image (H, W) uint8; ``guard``: the largest disparity searched.

    The array lives in ``workspace`` under ``name``: it is valid until the next call with the
    same name. ``norms=False`` leaves out the inverse norms of the compiled matcher, for
    :func:`with_norms` to add (on another thread).
    """
    height, width = mean_u8.shape
    size = height * width
    guard = guard + width + 2 * PAD_PX
    maps = workspace.array(f'{name}.coarse_maps', (guard + 3 * size + guard,), np.float32,
                           zero=True)
    offsets = np.array([_MAP_INDEX[(w, h)] * size + dy * width + dx for dx, dy, w, h in BOXES],
                       np.int64)
    # Centred on 0: the squared norms below subtract two sums of squares, and smaller values
    # lose less to float32 rounding (10x less error at near-flat pixels than on 0..255). The
    # correlation ignores the shift.
    centred = workspace.array(f'{name}.coarse_input', (height, width), np.float32)
    np.subtract(mean_u8, np.float32(128.0), out=centred, dtype=np.float32)
    for (w, h), m in _MAP_INDEX.items():
        start = guard + m * size
        out = maps[start:start + size].reshape(height, width)
        cv2.boxFilter(centred, cv2.CV_32F, (w, h), dst=out, anchor=(0, 0), normalize=True,
                      borderType=cv2.BORDER_REPLICATE)
    image = CoarseImage(maps=maps, width=width, height=height, guard=guard, offsets=offsets)
    return with_norms(image, mean_u8, workspace=workspace, name=name) if norms else image


def with_norms(image: CoarseImage, mean_u8: NDArray[np.uint8], *, workspace: Workspace,
               name: str) -> CoarseImage:
    """``image`` with the inverse norms the compiled matcher needs (as it is without it)."""
    if not kernels.enabled():
        return image
    size = image.width * image.height
    inv_norm = workspace.array(f'{name}.coarse_inv_norm', (image.guard + size + image.guard,),
                               np.float32, zero=True)
    inverse_norms(mean_u8, image.guard, inv_norm)
    return replace(image, inv_norm=inv_norm)


#: Which of the three maps holds the boxes of each size (w, h): 2x2, 3x2, 2x3.
_MAP_INDEX = {(2, 2): 0, (3, 2): 1, (2, 3): 2}


def _costs(image: CoarseImage, xs: NDArray[np.int64], ys: NDArray[np.int64],
           units: NDArray[np.float32], length: int) -> NDArray[np.float32]:
    """``1 - cosine`` of unit descriptors (N, 8) against ``length`` pixels from each (x, y)."""
    gathered = image.windows(xs, ys, length)                       # (N, 8, M)
    lhs = np.empty((units.shape[0], 2, 8), np.float32)
    lhs[:, 0] = units
    lhs[:, 1] = 1.0
    dot_sum = np.matmul(lhs, gathered)                             # (N, 2, M): u . v, sum v
    squares = np.einsum('nkm,nkm->nm', gathered, gathered)         # (N, M): sum v^2
    # Centred squared norm of each candidate: sum v^2 - (sum v)^2 / 8.
    total = dot_sum[:, 1]
    total *= total
    total *= np.float32(1.0 / len(BOXES))
    squares -= total
    flat = squares <= FLAT_NORM_SQ
    np.maximum(squares, FLAT_NORM_SQ, out=squares)
    np.sqrt(squares, out=squares)
    costs = np.divide(dot_sum[:, 0], squares, out=squares)
    np.putmask(costs, flat, np.float32(0.0))  # a flat candidate has no direction: score 0
    np.subtract(1.0, costs, out=costs)
    return np.asarray(costs, np.float32)


def _lowest_minima(costs: NDArray[np.float32], count: int) -> NDArray[np.int64]:
    """Columns of the ``count`` lowest local minima of each row of ``costs``, best first.

    A column is a local minimum when its cost is not above either neighbour (an end column
    needs only its one neighbour). A row with fewer minima (a short search range at the image
    border, or a single valley) is filled up with its lowest other columns at least 2 apart
    from those chosen, so the best still meets a runner-up for the uniqueness check; a row with
    no such column left gets columns of infinite cost.
    """
    n, m = costs.shape
    inf = np.float32(np.inf)
    rows = np.arange(n)
    count = min(count, m)
    found = np.empty((n, count), np.int64)
    # The lowest local minimum is the row's minimum (its first occurrence, as argmin finds).
    found[:, 0] = np.argmin(costs, axis=1)
    missing = np.zeros((n, count), bool)
    if count > 1:
        # Local minima: not above the lower neighbour (an end column has one neighbour).
        lower = np.empty_like(costs)
        if m >= 3:
            np.minimum(costs[:, :-2], costs[:, 2:], out=lower[:, 1:-1])
        if m >= 2:
            lower[:, 0] = costs[:, 1]
            lower[:, -1] = costs[:, -2]
        else:
            lower[:] = inf
        minima = np.where(costs <= lower, costs, inf)
        for k in range(1, count):
            minima[rows, found[:, k - 1]] = inf
            found[:, k] = np.argmin(minima, axis=1)
            missing[:, k] = ~np.isfinite(minima[rows, found[:, k]])
    missing |= ~np.isfinite(costs[rows[:, None], found])
    short = missing.any(axis=1)
    if short.any():
        found[short] = _fill_up(costs[short], found[short], missing[short])
    return found


def _fill_up(costs: NDArray[np.float32], found: NDArray[np.int64],
             missing: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Replace the ``missing`` finalists by the lowest columns not next to a finalist kept."""
    found = found.copy()
    free = costs.copy()
    columns = np.arange(costs.shape[1])[None, :]
    for k in range(found.shape[1]):
        near = np.abs(columns - found[:, k:k + 1]) <= 1
        free[near & ~missing[:, k:k + 1]] = np.inf
    for k in range(found.shape[1]):
        best = np.argmin(free, axis=1)
        found[missing[:, k], k] = best[missing[:, k]]
        near = np.abs(columns - best[:, None]) <= 1
        free[near & missing[:, k:k + 1]] = np.inf
    return found


@dataclass(frozen=True)
class ForwardSearch:
    """The coarse costs of every candidate of each left point, and the finalists among them.

    Attributes
    ----------
    costs : ndarray of float32, shape (N, M)
        ``1 - cosine``; column j is disparity ``d_high - j``; infinite outside the right image.
    d_high : int
        Disparity of column 0.
    finalists : ndarray of int64, shape (N, F)
        Disparities of the lowest local minima, best first.
    valid : ndarray of bool, shape (N, F)
        Whether each finalist has a finite cost.

    """

    costs: NDArray[np.float32]
    d_high: int
    finalists: NDArray[np.int64]
    valid: NDArray[np.bool_]

    def cost_at(self, disparity: NDArray[np.int64]) -> NDArray[np.float32]:
        """Coarse cost of each row's candidate at ``disparity`` (N,); inf outside the range."""
        column = self.d_high - disparity
        inside = (column >= 0) & (column < self.costs.shape[1])
        rows = np.arange(self.costs.shape[0])
        found = self.costs[rows, np.clip(column, 0, self.costs.shape[1] - 1)]
        return np.where(inside, found, np.float32(np.inf)).astype(np.float32)


def forward_search(left: CoarseImage, right: CoarseImage, xs: NDArray[np.int64],
                   ys: NDArray[np.int64], *, d_low: int, d_high: int,
                   count: int) -> ForwardSearch:
    """Score every candidate of each left point and pick ``count`` finalists.

    Left pixel (x, y) is compared with right pixels (x - d, y) for d in ``d_low .. d_high``;
    candidates without a full neighbourhood in the right image are excluded (infinite cost).
    The right image's guard must be at least ``d_high + 1``.
    """
    length = d_high - d_low + 1
    units = left.unit_at(xs, ys)
    # Window column j is the right pixel x - d_high + j, so disparity d_high - j.
    first_x = xs - d_high
    costs = _costs(right, first_x, ys, units, length)
    # The right pixel needs x - d >= PAD_PX, that is j >= PAD_PX - first_x (the improved
    # matcher searches only points whose whole range is inside: then nothing is masked).
    if first_x.size and int(first_x.min()) < PAD_PX:
        outside = np.arange(length)[None, :] < (PAD_PX - first_x)[:, None]
        np.putmask(costs, outside, np.float32(np.inf))
    columns = _lowest_minima(costs, count)
    valid = np.isfinite(np.take_along_axis(costs, columns, axis=1))
    return ForwardSearch(costs=costs, d_high=d_high, finalists=d_high - columns, valid=valid)


def backward_best(left: CoarseImage, right: CoarseImage, right_xs: NDArray[np.int64],
                  ys: NDArray[np.int64], *, d_low: int, d_high: int) -> NDArray[np.int64]:
    """Disparity of the best coarse left match of each right pixel, for the left-right check.

    Right pixel (x, y) is compared with left pixels (x + d, y) for d in ``d_low .. d_high``;
    the left image's guard must be at least ``d_high + 1``. Returns -1 where no candidate lies
    inside the image.
    """
    length = d_high - d_low + 1
    units = right.unit_at(right_xs, ys)
    # Window column j is the left pixel x + d_low + j, so disparity d_low + j.
    first_x = right_xs + d_low
    costs = _costs(left, first_x, ys, units, length)
    # The left pixel needs x + d <= W - 1 - PAD_PX.
    outside = np.arange(length)[None, :] > (left.width - 1 - PAD_PX - first_x)[:, None]
    np.putmask(costs, outside, np.float32(np.inf))
    best = np.argmin(costs, axis=1)
    found = np.isfinite(costs[np.arange(costs.shape[0]), best])
    return np.where(found, d_low + best, -1)

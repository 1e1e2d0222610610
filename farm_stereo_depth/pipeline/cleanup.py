"""The dense stage's cleanup: small segments removed, disparity smoothed, short gaps filled.

What the matcher of :mod:`.support` leaves still holds isolated wrong pixels (repeated texture,
reflections on water, the far field's fine crop rows) and, where it is right, the noise of its
integer search and sub-pixel fit. Four steps; each of the first three was judged by turning it
off, the others on (12 rendered farm and 12 obstacle scenes, pixels both cameras see: share
known / share off by more than 1 px; with all on: farm 96.7% / 0.60%, obstacles 93.9% / 2.97%):

* :func:`remove_speckles` (``support_speckle_px``): connected segments of at most that many
  pixels, whose 4-neighbours differ by at most 1 px, are removed (what OpenCV's
  ``filterSpeckles`` does on disparity in 1/16 px, as stereo_image_proc uses it). Without it:
  97.9% / 1.47% and 96.7% / 4.87%.
* :func:`smooth_disparity` (``support_smooth_px``): each value becomes the mean of the values
  within the radius along its row, then its column, that differ from it by at most 1.5 px (so
  never across a depth edge). The integer search and the parabola leave errors of up to
  ~0.5 px, independent from pixel to pixel, that a mean of 9 x 9 removes. Without it:
  96.6% / 3.93% and 93.5% / 6.88%.
* :func:`fill_gaps` (``support_gap_px``): a run of unknown pixels along a row, then a column, of
  at most that length, between two known pixels whose disparities differ by at most 1 px,
  becomes the line between them. A gap between a near and a far surface (an occluded band, a
  depth edge) stays unknown. Without it: 94.2% / 0.46% and 89.9% / 2.32%: 2.5 and 4 points of
  density for 0.14 and 0.65 point of bad pixels.
* :func:`cut_occluded`: beside the edge of a nearer surface, a band as wide as the disparity
  jump is hidden from the right camera; what the matching or the filling put there from the
  near side is removed, so nothing is ever filled into an occlusion from the foreground side.

The compiled loops are in :mod:`.kernels.cleanup`; the numpy versions here are the reference.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from . import kernels
from .kernels.cleanup import (
    cut_occlusions,
    fill_lines,
    smooth_columns,
    smooth_rows,
    speckle_fixed,
    speckle_seam,
    speckle_unknown,
)

__all__ = ['FILL_TOLERANCE_PX', 'SMOOTH_TOLERANCE_PX', 'clean', 'cut_occluded', 'fill_gaps',
           'remove_speckles', 'smooth_disparity']

#: Runs two callables, maybe side by side, and returns their results (``SideBySide.both``).
Both = Callable[[Callable[[], Any], Callable[[], Any]], tuple[Any, Any]]

#: Neighbours that differ by more than this are not averaged, px.
SMOOTH_TOLERANCE_PX = 1.5
#: A gap is filled only between values that differ by at most this, px.
FILL_TOLERANCE_PX = 1.0
#: Segments are connected where 4-neighbours differ by at most this, px.
SPECKLE_STEP_PX = 1.0
#: A rise along a row of more than this (plus OCCLUSION_SLOPE per px of distance) is the
#: edge of a nearer surface, px.
OCCLUSION_JUMP_PX = 2.0
#: ... so that a slanted surface seen across a gap is no edge (px of disparity per px).
OCCLUSION_SLOPE = 0.2
#: The nearer surface's disparity is the highest known this far past its edge, px.
OCCLUSION_REACH_PX = 6


def remove_speckles(disparity_px: NDArray[np.float32], *, max_size_px: int,
                    both: Both | None = None) -> None:
    """Set to NaN, in place, the connected segments of at most ``max_size_px`` pixels.

    Segments are 4-connected where neighbours differ by at most :data:`SPECKLE_STEP_PX`, the
    disparities taken in 1/16 px: OpenCV's ``filterSpeckles`` on those int16 values, as
    stereo_image_proc uses it (~3.8 ms at 640x480; a compiled union-find of the same
    segments took longer). With ``both`` (and the compiled kernels) it runs on the top and the
    bottom half at once, and :func:`.kernels.cleanup.speckle_seam` puts back what a half alone
    judged wrongly at the seam: the same map as one ``filterSpeckles`` over the whole.
    """
    if max_size_px <= 0:
        return
    step = int(round(16 * SPECKLE_STEP_PX))
    if kernels.enabled():
        # The same conversions in one pass each (the numpy ones took 2 of the step's 6 ms).
        fixed = np.empty(disparity_px.shape, np.int16)
        seam = disparity_px.shape[0] // 2
        if both is None or seam == 0:
            speckle_fixed(disparity_px, fixed)
            cv2.filterSpeckles(fixed, -1, int(max_size_px), step)
            speckle_unknown(fixed, disparity_px)
            return
        original = np.empty_like(fixed)
        halves = (np.s_[:seam], np.s_[seam:])

        def filtered(rows: slice) -> None:
            speckle_fixed(disparity_px[rows], fixed[rows])
            original[rows] = fixed[rows]
            cv2.filterSpeckles(fixed[rows], -1, int(max_size_px), step)  # a view: in place

        both(lambda: filtered(halves[0]), lambda: filtered(halves[1]))
        speckle_seam(original, fixed, seam, int(max_size_px), step)
        both(lambda: speckle_unknown(fixed[halves[0]], disparity_px[halves[0]]),
             lambda: speckle_unknown(fixed[halves[1]], disparity_px[halves[1]]))
        return
    unknown = np.isnan(disparity_px)
    # -1 marks the unknown pixels (disparities are >= 0).
    values = np.where(unknown, np.float32(-1.0), disparity_px * np.float32(16.0) + np.float32(
        0.5))
    fixed = np.floor(values, out=values).astype(np.int16)
    cv2.filterSpeckles(fixed, -1, int(max_size_px), step)
    np.copyto(disparity_px, np.float32(np.nan), where=fixed < 0)


def smooth_disparity(disparity_px: NDArray[np.float32], *, radius_px: int,
                     tolerance_px: float = SMOOTH_TOLERANCE_PX) -> NDArray[np.float32]:
    """Return the edge-aware mean (H, W) float32 of the module docstring; NaN stays NaN."""
    if radius_px <= 0:
        return disparity_px.copy()
    height = disparity_px.shape[0]
    rows = np.empty_like(disparity_px)
    out = np.empty_like(disparity_px)
    if kernels.enabled():
        smooth_rows(disparity_px, int(radius_px), float(tolerance_px), 0, height, rows)
        smooth_columns(rows, int(radius_px), float(tolerance_px), 0, height, out)
        return out
    rows[:] = _smooth_numpy(disparity_px, radius_px, tolerance_px)
    out[:] = _smooth_numpy(rows.T, radius_px, tolerance_px).T
    return out


def _smooth_numpy(lines: NDArray[np.float32], radius: int,
                  tolerance: float) -> NDArray[np.float32]:
    """One pass of :func:`smooth_disparity` along the last axis, in float32 as the kernels."""
    total = np.zeros(lines.shape, np.float32)
    count = np.zeros(lines.shape, np.float32)
    length = lines.shape[1]
    tol = np.float32(tolerance)
    with np.errstate(invalid='ignore'):
        for shift in range(-radius, radius + 1):
            lo, hi = max(0, -shift), min(length, length - shift)
            if lo >= hi:
                continue
            centre = lines[:, lo:hi]
            value = lines[:, lo + shift:hi + shift]
            near = np.abs(value - centre) <= tol
            total[:, lo:hi] += np.where(near, value, np.float32(0.0))
            count[:, lo:hi] += near
        return np.where(count > 0, total / np.maximum(count, 1), np.float32(np.nan)).astype(
            np.float32)


def fill_gaps(disparity_px: NDArray[np.float32], *, max_gap_px: int,
              tolerance_px: float = FILL_TOLERANCE_PX) -> None:
    """Fill, in place, the short gaps between close values: along rows, then columns."""
    if max_gap_px <= 0:
        return
    _fill_pass(disparity_px, max_gap_px, tolerance_px)
    columns = np.ascontiguousarray(disparity_px.T)
    _fill_pass(columns, max_gap_px, tolerance_px)
    disparity_px[:] = columns.T


def _fill_pass(lines: NDArray[np.float32], max_gap: int, tolerance: float) -> None:
    if kernels.enabled():
        fill_lines(lines, int(max_gap), float(tolerance), 0, lines.shape[0])
        return
    count, length = lines.shape
    known = ~np.isnan(lines)
    line, position = np.nonzero(known)  # row-major: each line's known values in order
    if line.size < 2:
        return
    same = line[1:] == line[:-1]
    gap = position[1:] - position[:-1] - 1
    a = lines[line[:-1], position[:-1]].astype(np.float64)
    b = lines[line[1:], position[1:]].astype(np.float64)
    fill = same & (gap > 0) & (gap <= max_gap) & (np.abs(a - b) <= tolerance)
    for k in np.flatnonzero(fill):
        start, end = position[k], position[k + 1]
        t = (np.arange(start + 1, end) - start) / (end - start)
        lines[line[k], start + 1:end] = (a[k] + t * (b[k] - a[k])).astype(np.float32)


def cut_occluded(disparity_px: NDArray[np.float32], *, jump_px: float = OCCLUSION_JUMP_PX,
                 slope: float = OCCLUSION_SLOPE, reach_px: int = OCCLUSION_REACH_PX) -> None:
    """Set to NaN, in place, the pixels the right camera cannot see beside a nearer surface.

    See :func:`.kernels.cleanup.cut_occlusions`: a band as wide as the disparity jump, left of
    each rise of more than ``jump_px`` along a row, belongs to the far surface and is hidden
    in the right image; what the matching or the filling put there came from the near side.
    """
    if kernels.enabled():
        cut_occlusions(disparity_px, float(jump_px), float(slope), int(reach_px), 0,
                       disparity_px.shape[0])
        return
    width = disparity_px.shape[1]
    for y in range(disparity_px.shape[0]):
        # The kernel's walk along the row, on the known pixels only, in plain floats.
        row = disparity_px[y]
        known = np.flatnonzero(~np.isnan(row))
        if known.size < 2:
            continue
        values = row[known].tolist()
        where = known.tolist()
        before = -1
        k = 0
        cut_to = -1
        while k < len(where):
            x = where[k]
            if x < cut_to:  # inside a band cut already: the kernel skipped it
                k += 1
                continue
            if before >= 0:
                a, b = values[before], values[k]
                if b - a > jump_px + slope * (x - where[before]):
                    window = row[x:min(x + reach_px, width)]
                    top = max(b, float(np.nanmax(window)))
                    end = min(where[before] + 1 + int(np.ceil(top - a)), width)
                    if end > x:
                        band = row[x:end]
                        band[band > a + jump_px] = np.nan
                        cut_to = end
                        k += 1
                        continue
            before = k
            k += 1




def clean(disparity_px: NDArray[np.float32], *, speckle_px: int, smooth_px: int, gap_px: int,
          both: Both | None = None) -> NDArray[np.float32]:
    """All four steps on a matched map (H, W), which the speckles are removed from in place.

    With ``both`` (and the compiled kernels), each pass after the speckles works on half of
    its lines on each side: the pipeline's two threads. The result is the same either way.
    """
    remove_speckles(disparity_px, max_size_px=speckle_px, both=both)
    if both is None or not kernels.enabled():
        out = smooth_disparity(disparity_px, radius_px=smooth_px)
        fill_gaps(out, max_gap_px=gap_px)
        cut_occluded(out)
        return out
    height, width = disparity_px.shape

    def halves(func: Callable[[int, int], None], count: int) -> None:
        middle = count // 2
        both(lambda: func(0, middle), lambda: func(middle, count))

    source = disparity_px
    if smooth_px > 0:
        rows = np.empty_like(disparity_px)
        out = np.empty_like(disparity_px)
        tolerance = SMOOTH_TOLERANCE_PX
        halves(lambda a, b: smooth_rows(disparity_px, smooth_px, tolerance, a, b, rows), height)
        halves(lambda a, b: smooth_columns(rows, smooth_px, tolerance, a, b, out), height)
        source = out
    else:
        source = disparity_px.copy()
    if gap_px > 0:
        halves(lambda a, b: fill_lines(source, gap_px, FILL_TOLERANCE_PX, a, b), height)
        columns = np.ascontiguousarray(source.T)
        halves(lambda a, b: fill_lines(columns, gap_px, FILL_TOLERANCE_PX, a, b), width)
        source[:] = columns.T
    halves(lambda a, b: cut_occlusions(source, OCCLUSION_JUMP_PX, OCCLUSION_SLOPE,
                                       OCCLUSION_REACH_PX, a, b), height)
    return source

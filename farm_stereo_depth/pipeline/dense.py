"""Step 8: the dense depth map, interpolated from the sparse matches.

Disparity (not depth) is interpolated linearly over the Delaunay triangulation of the matched
left points: on a plane, disparity is an affine function of the image coordinates, so the
interpolation is exact there. Triangles are rasterized directly (each one's affine disparity
evaluated at the grid nodes inside it), on a grid ``downscale`` times coarser than the image and
then resized. Pixels outside the convex hull of the matches, or farther than ``max_distance_px``
from every match, are NaN: unknown, not invented.

Speed (640x480, ~5000 matches, this project's 2-core VM):

* The triangulation is OpenCV's incremental Delaunay (``cv2.Subdiv2D``), ~5 ms for 5000 points
  where scipy's Qhull took ~18 ms. Its triangles come back as corner coordinates, which are the
  inserted float32 points bit for bit, so they are mapped back to point indices by their bit
  patterns: sorted and searched in numpy (0.7 ms for 5258 triangles of 2650 points), looked up
  in a hash table by the compiled kernel (0.04 ms). Qhull remains the fallback should a corner
  not be found. The insertion itself (~2.5 ms for those 2650 points) is now most of the
  dense map's time; inserting in Hilbert-curve order took ~30% less, but changed 1-3% of the
  triangles (ties between cocircular pixel positions), so the order is kept.
* Matches are triangulated one per 2x2 px cell (the first of each): neighbouring Canny pixels of
  one edge only add sliver triangles. On six farm scenes at ``downscale`` 4 this kept the known
  share of the image within 0.1 point and the share off by more than 1 px within 0.5 point
  (better on four of six), and halved the triangulation and rasterization time. Every match
  still counts for the distance limit.
* The default ``downscale`` is 4 (it was 2): the interpolation is exact on planes at any grid,
  and on the farm scenes the known share fell by 1 point while the share off by more than 1 px
  fell by 0.1 to 0.3 point; the rasterization has a quarter of the nodes.
* The rasterizer walks scanlines: for each triangle and grid row it crosses, the span between
  its edges, then the nodes of that span, each evaluated on the triangle's plane. Only nodes
  inside triangles are touched (the bounding-box version tested about twice as many, each
  with three barycentric coordinates in float64), ~4x faster. With the compiled kernels
  (:mod:`.kernels.raster`) the same scanlines and the same arithmetic, node for node, run as
  loops: 0.26 ms where numpy took 2.1 ms (5258 triangles on the 160 x 120 grid), the same map
  bit for bit.
* The distance limit is a chamfer distance transform on 2x2 px cells (see :func:`far_from`),
  ~0.45 ms, of which OpenCV's transform is ~0.35 ms (a compiled two-pass chamfer was no
  faster, and OpenCV's own differs from it in the last bits).
* The thinning to one point per cell and the long-edge filter are compiled loops too (0.01 and
  0.03 ms, where ``np.unique`` took 0.08 ms and the numpy filter 0.66 ms).
* The work is split in two: :func:`plan_dense` needs only where the matches are (the
  triangulation, the long-edge filter, the distance limit), :func:`interpolate` their
  disparities, so that the pipeline plans while the disparities are still being refined.

In all, :func:`plan_dense` and :func:`interpolate` together take ~3.7-3.9 ms with the
compiled kernels and ~7.4-8.1 ms with numpy alone (4000-4300 matches of rendered farm scenes,
the least of 60 runs; 3.0 against 5.9 ms for 2900 matches), where the first version took
~40 ms (~3700 matches) to ~60 ms (~5000 matches), with the same map on planes and on farm
scenes the same known share (+-1 point) and the same share within 1 px (+-0.5 point).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from . import kernels
from .kernels.raster import (
    corner_indices,
    first_per_cell,
    mark_support,
    rasterize_kernel,
    short_triangles,
)

__all__ = ['DensePlan', 'dense_disparity', 'far_from', 'interpolate',
           'plan_dense', 'rasterize_triangles', 'triangulate', 'upsample']

#: Slack in grid units when deciding whether a node lies on a triangle's edge.
_EDGE_EPS = 1e-6
#: Matches are triangulated one per cell of this many px.
_CELL_PX = 2
#: The distance limit is measured on cells of this many px.
_SUPPORT_CELL_PX = 2


def triangulate(points: NDArray[np.floating], *, width: int, height: int) -> NDArray[np.int64]:
    """Delaunay triangles (T, 3) of point indices; ``points`` (M, 2) inside width x height.

    Duplicate points are triangulated once; collinear points give no triangle.
    """
    xy = np.ascontiguousarray(points, np.float32)
    if xy.shape[0] < 3:
        return np.zeros((0, 3), np.int64)
    # OpenCV starts from a triangle around the rectangle; unless it is far away, some thin
    # triangles along the convex hull are lost (0.4% of the hull of 400 random points with
    # the image's own rectangle, none with 100 times it).
    span = 100 * max(width, height)
    subdiv = cv2.Subdiv2D((-span, -span, 2 * span + width, 2 * span + height))
    subdiv.insert(cast(Any, xy))  # an (M, 2) float32 array is a point list to OpenCV
    corners = np.asarray(subdiv.getTriangleList(), np.float32).reshape(-1, 3, 2)
    if corners.shape[0] == 0:
        return np.zeros((0, 3), np.int64)
    # A float32 point's two bit patterns are one int64 key.
    index = _key_indices(xy.view(np.int64).ravel(),
                         np.ascontiguousarray(corners).view(np.int64).reshape(-1))
    if index is None:
        # Rare (a corner OpenCV moved); scipy.spatial is imported only then (0.4 s).
        from scipy.spatial import Delaunay, QhullError

        try:
            return np.asarray(Delaunay(xy.astype(np.float64)).simplices, np.int64)
        except QhullError:
            return np.zeros((0, 3), np.int64)
    return index.reshape(-1, 3)


def _key_indices(keys: NDArray[np.int64],
                 wanted: NDArray[np.int64]) -> NDArray[np.int64] | None:
    """Index of the first of ``keys`` equal to each of ``wanted``; None if one is missing."""
    if kernels.enabled():
        out = np.empty(wanted.shape[0], np.int64)
        return out if corner_indices(keys, wanted, out) else None
    order = np.argsort(keys, kind='stable')
    sorted_keys = keys[order]
    at = np.clip(np.searchsorted(sorted_keys, wanted), 0, sorted_keys.size - 1)
    if not np.array_equal(sorted_keys[at], wanted):
        return None
    return order[at].astype(np.int64)


def rasterize_triangles(vertices: NDArray[np.float64], values: NDArray[np.float64],
                        simplices: NDArray[np.integer], *, width: int, height: int,
                        index: NDArray[np.int32] | None = None) -> NDArray[np.float32]:
    """Linear interpolation of ``values`` over triangles, at the integer nodes of a grid.

    Parameters
    ----------
    vertices : ndarray, shape (M, 2)
        x, y of the points in grid coordinates.
    values : ndarray, shape (M,)
        Value at each point.
    simplices : ndarray of int, shape (T, 3)
        Triangles as indices into ``vertices``.
    width, height : int
        Size of the grid.
    index : ndarray of int32, shape (height, width), optional
        Receives the row of ``simplices`` of the triangle each node took its value from;
        nodes outside every triangle are left as they are.

    Returns
    -------
    ndarray of float32, shape (height, width)
        Interpolated values; NaN at nodes outside every triangle.

    Notes
    -----
    A node on an edge shared by two triangles gets the value of the later one (the two agree
    up to rounding). With the compiled kernels this runs :func:`_rasterize_compiled`, else
    :func:`_rasterize_numpy`: the same values.

    """
    if index is not None and index.shape != (height, width):
        msg = f'index must be of shape {(height, width)}, got {index.shape}'
        raise ValueError(msg)
    if kernels.enabled():
        return _rasterize_compiled(vertices, values, simplices, width=width, height=height,
                                   index=index)
    return _rasterize_numpy(vertices, values, simplices, width=width, height=height,
                            index=index)


def _rasterize_compiled(vertices: NDArray[np.float64], values: NDArray[np.float64],
                        simplices: NDArray[np.integer], *, width: int, height: int,
                        index: NDArray[np.int32] | None = None) -> NDArray[np.float32]:
    """:func:`rasterize_triangles` by the compiled scanline loop (:mod:`.kernels.raster`)."""
    out = np.full((height, width), np.nan, np.float32)
    if simplices.shape[0] == 0:
        return out
    count = vertices.shape[0]
    if simplices.min() < -count or simplices.max() >= count:
        msg = f'triangle corner index out of range for {count} vertices'
        raise IndexError(msg)
    rasterize_kernel(np.ascontiguousarray(vertices, np.float64),
                     np.ascontiguousarray(values, np.float64),
                     np.ascontiguousarray(simplices, np.int64), _EDGE_EPS, out,
                     index if index is not None else _NO_INDEX)
    return out


#: What the compiled rasterizer takes for "no index wanted".
_NO_INDEX = np.zeros((0, 0), np.int32)


def _rasterize_numpy(vertices: NDArray[np.float64], values: NDArray[np.float64],
                     simplices: NDArray[np.integer], *, width: int, height: int,
                     index: NDArray[np.int32] | None = None) -> NDArray[np.float32]:
    """:func:`rasterize_triangles` in numpy: arrays of scanlines, of spans, then of nodes."""
    out = np.full((height, width), np.nan, np.float32)
    if simplices.shape[0] == 0:
        return out
    corners = np.asarray(vertices, np.float64)[simplices]           # (T, 3, 2)
    vals = np.asarray(values, np.float64)[simplices]               # (T, 3)
    x, y = corners[:, :, 0], corners[:, :, 1]
    e1x, e1y = x[:, 1] - x[:, 0], y[:, 1] - y[:, 0]
    e2x, e2y = x[:, 2] - x[:, 0], y[:, 2] - y[:, 0]
    det = e1x * e2y - e1y * e2x
    usable = np.abs(det) > 1e-12
    number = np.flatnonzero(usable)
    if not usable.all():
        x, y, vals = x[usable], y[usable], vals[usable]
        e1x, e1y, e2x, e2y, det = (a[usable] for a in (e1x, e1y, e2x, e2y, det))
    # The plane of each triangle: value = v0 + gx (x - x0) + gy (y - y0).
    dv1, dv2 = vals[:, 1] - vals[:, 0], vals[:, 2] - vals[:, 0]
    grad_x = (dv1 * e2y - dv2 * e1y) / det
    grad_y = (e1x * dv2 - e2x * dv1) / det
    offset = vals[:, 0] - grad_x * x[:, 0] - grad_y * y[:, 0]
    # Scanlines: every grid row each triangle crosses.
    row_lo = np.clip(np.ceil(y.min(axis=1) - _EDGE_EPS), 0, height).astype(np.int64)
    row_hi = np.clip(np.floor(y.max(axis=1) + _EDGE_EPS), -1, height - 1).astype(np.int64)
    rows_per = np.maximum(row_hi - row_lo + 1, 0)
    tri = np.repeat(np.arange(rows_per.shape[0]), rows_per)
    if tri.size == 0:
        return out
    row = np.arange(tri.size) - np.repeat(np.cumsum(rows_per) - rows_per, rows_per) + row_lo[tri]
    # Span of each scanline: the extreme crossings of the triangle's three edges.
    left = np.full(tri.size, np.inf)
    right = np.full(tri.size, -np.inf)
    fy = row.astype(np.float64)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        xa, ya, xb, yb = x[tri, a], y[tri, a], x[tri, b], y[tri, b]
        low, high = np.minimum(ya, yb), np.maximum(ya, yb)
        crosses = (fy >= low - _EDGE_EPS) & (fy <= high + _EDGE_EPS)
        dy = yb - ya
        flat = np.abs(dy) < 1e-12
        with np.errstate(invalid='ignore', divide='ignore'):
            t = np.clip((fy - ya) / np.where(flat, 1.0, dy), 0.0, 1.0)
        at = xa + t * (xb - xa)
        # A horizontal edge on the scanline contributes both of its ends.
        at_low = np.where(flat, np.minimum(xa, xb), at)
        at_high = np.where(flat, np.maximum(xa, xb), at)
        left = np.where(crosses, np.minimum(left, at_low), left)
        right = np.where(crosses, np.maximum(right, at_high), right)
    col_lo = np.clip(np.ceil(left - _EDGE_EPS), 0, width).astype(np.int64)
    col_hi = np.clip(np.floor(right + _EDGE_EPS), -1, width - 1).astype(np.int64)
    length = np.maximum(col_hi - col_lo + 1, 0)
    span = np.repeat(np.arange(length.shape[0]), length)
    if span.size == 0:
        return out
    col = np.arange(span.size) - np.repeat(np.cumsum(length) - length, length) + col_lo[span]
    node_row = row[span]
    node_tri = tri[span]
    value = offset[node_tri] + grad_x[node_tri] * col + grad_y[node_tri] * node_row
    out.reshape(-1)[node_row * width + col] = value
    if index is not None:
        index.reshape(-1)[node_row * width + col] = number[node_tri]
    return out


@dataclass(frozen=True)
class DensePlan:
    """All of a dense map that depends on where the matches are, not on their disparities.

    Made by :func:`plan_dense` from the match positions, so that the triangulation can run
    while the disparities are still being refined; :func:`interpolate` then fills it in.
    """

    width: int
    height: int
    downscale: int
    vertices: NDArray[np.int64]
    grid_xy: NDArray[np.float64]
    simplices: NDArray[np.int64]
    far: NDArray[np.bool_] | None


def plan_dense(xy: NDArray[np.floating], *, width: int, height: int, max_distance_px: float,
               downscale: int, max_edge_px: float | None = None,
               far: Callable[[], NDArray[np.bool_]] | None = None) -> DensePlan:
    """Triangulate the matches at ``xy`` (M, 2) and find the pixels too far from all of them.

    Triangles with an edge longer than ``max_edge_px`` (default: three times ``max_distance_px``)
    are not interpolated: they bridge gaps where the surface may not be planar (a tree line
    behind the road, a ridge between ruts), and would spread the far side's disparity into the
    near. ``far``, when given, returns :func:`far_from` of the same points, computed elsewhere
    (another thread); it is called once the triangulation is done.
    """
    step = max(1, int(downscale))
    none = DensePlan(width, height, step, np.zeros(0, np.int64), np.zeros((0, 2)),
                     np.zeros((0, 3), np.int64), None)
    if xy.shape[0] < 3:
        return none
    all_points = np.ascontiguousarray(xy, np.float64)
    first = _first_per_cell(all_points, width=width)
    points = all_points[first]
    simplices = triangulate(points, width=width, height=height)
    if simplices.shape[0] == 0:
        return none  # all points on a line: no area to interpolate over
    limit = 3.0 * max_distance_px if max_edge_px is None else max_edge_px
    # Grid node (i, j) sits at the centre of its step x step block of full-resolution pixels.
    short = _short_triangles(points, simplices, float(limit))
    mask = far() if far is not None else far_from(all_points, width=width, height=height,
                                                  max_distance_px=max_distance_px)
    return DensePlan(width, height, step, first, (points + 0.5) / step - 0.5, short, mask)


def _first_per_cell(points: NDArray[np.float64], *, width: int) -> NDArray[np.int64]:
    """Find the first of ``points`` (M, 2) in each cell of ``_CELL_PX`` px: indices, in order."""
    stride = width // _CELL_PX + 2
    if kernels.enabled():
        out = np.empty(points.shape[0], np.int64)
        kept = first_per_cell(points, _CELL_PX, stride, out)
        return out[:kept]
    cell = np.floor(points / _CELL_PX).astype(np.int64)
    _, first = np.unique(cell[:, 1] * stride + cell[:, 0], return_index=True)
    first.sort()
    return np.asarray(first, np.int64)


def _short_triangles(points: NDArray[np.float64], simplices: NDArray[np.int64],
                     limit: float) -> NDArray[np.int64]:
    """Keep the triangles (T, 3) of ``simplices`` with no edge longer than ``limit``."""
    if kernels.enabled():
        out = np.empty_like(simplices)
        kept = short_triangles(points, np.ascontiguousarray(simplices), limit, out)
        return out[:kept]
    corners = points[simplices]
    edges = corners - np.roll(corners, 1, axis=1)
    longest = np.sqrt((edges * edges).sum(axis=2)).max(axis=1)
    return np.asarray(simplices[longest <= limit], np.int64)


def interpolate(plan: DensePlan, disparity_px: NDArray[np.floating]) -> NDArray[np.float32]:
    """Dense disparity (H, W) float32 of the planned matches with these disparities (M,)."""
    width, height, step = plan.width, plan.height, plan.downscale
    if plan.far is None:
        return np.full((height, width), np.nan, np.float32)
    out = np.empty((height, width), np.float32)  # every pixel is written below
    values = np.asarray(disparity_px, np.float64)[plan.vertices]
    grid_w, grid_h = -(-width // step), -(-height // step)
    # (Rasterizing two halves of the triangles on two threads gained nothing with the numpy
    # rasterizer: it is many small numpy steps, and the threads mostly waited for each other.)
    coarse = rasterize_triangles(plan.grid_xy, values, plan.simplices, width=grid_w,
                                 height=grid_h)
    # NaN spreads through the resize only to pixels next to the hull edge: they stay unknown.
    upsample(coarse, step, out)
    np.copyto(out, np.float32(np.nan), where=plan.far)
    return out


def upsample(coarse: NDArray[np.float32], step: int, out: NDArray[np.float32]) -> None:
    """Bilinear resize of a grid (node (i, j) at the centre of its step x step block) into ``out``.

    ``out`` (H, W) may be smaller than the grid times ``step`` (a last, partial block).
    """
    height, width = out.shape
    grid_h, grid_w = coarse.shape
    if step > 1 and (grid_w * step, grid_h * step) == (width, height):
        cv2.resize(coarse, (width, height), dst=out, interpolation=cv2.INTER_LINEAR)
    elif step > 1:
        full = cv2.resize(coarse, (grid_w * step, grid_h * step), interpolation=cv2.INTER_LINEAR)
        out[:, :] = full[:height, :width]
    else:
        out[:, :] = coarse


def dense_disparity(xy: NDArray[np.floating], disparity_px: NDArray[np.floating], *, width: int,
                    height: int, max_distance_px: float, downscale: int,
                    max_edge_px: float | None = None) -> NDArray[np.float32]:
    """Dense disparity (H, W) float32 from sparse disparities at ``xy`` (M, 2); NaN unknown.

    :func:`plan_dense` then :func:`interpolate`; see there.
    """
    plan = plan_dense(xy, width=width, height=height, max_distance_px=max_distance_px,
                      downscale=downscale, max_edge_px=max_edge_px)
    return interpolate(plan, disparity_px)


def far_from(points: NDArray[np.floating], *, width: int, height: int,
             max_distance_px: float) -> NDArray[np.bool_]:
    """Pixels (H, W) farther than ``max_distance_px`` from every point, by a chamfer distance.

    The distance transform runs on a grid of 2x2 px cells (a cell is near when a point lies in
    it) and is scaled back: ~3x faster than at full resolution and as close to the exact
    Euclidean answer (0.52% of the pixels of a farm scene on the other side of the limit,
    against 0.53% for the full-resolution 3x3 chamfer).
    """
    xy = np.ascontiguousarray(points, np.float64)
    cells_w, cells_h = -(-width // _SUPPORT_CELL_PX), -(-height // _SUPPORT_CELL_PX)
    support = np.full((cells_h, cells_w), 255, np.uint8)
    if kernels.enabled():
        mark_support(xy, width, height, _SUPPORT_CELL_PX, support)
    else:
        ix = np.clip(np.rint(xy[:, 0]).astype(np.int64), 0, width - 1) // _SUPPORT_CELL_PX
        iy = np.clip(np.rint(xy[:, 1]).astype(np.int64), 0, height - 1) // _SUPPORT_CELL_PX
        support[iy, ix] = 0
    distance = cv2.distanceTransform(support, cv2.DIST_L2, 3)
    far = (distance > max_distance_px / _SUPPORT_CELL_PX).astype(np.uint8)
    full = cv2.resize(far, (cells_w * _SUPPORT_CELL_PX, cells_h * _SUPPORT_CELL_PX),
                      interpolation=cv2.INTER_NEAREST)
    return np.asarray(full[:height, :width]).view(np.bool_)  # 0 or 1: a valid bool view

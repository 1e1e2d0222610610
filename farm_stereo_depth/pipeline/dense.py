"""Step 8: the dense depth map, interpolated from the sparse matches.

Disparity (not depth) is interpolated linearly over the Delaunay triangulation of the matched
left points: on a plane, disparity is an affine function of the image coordinates, so the
interpolation is exact there. Triangles are rasterized directly (each one's affine disparity
evaluated at the grid nodes inside it), on a grid ``downscale`` times coarser than the image and
then resized. Pixels outside the convex hull of the matches, or farther than ``max_distance_px``
from every match, are NaN: unknown, not invented.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError

__all__ = ['dense_disparity', 'rasterize_triangles']

_INSIDE_EPS = 1e-9


def rasterize_triangles(vertices: NDArray[np.float64], values: NDArray[np.float64],
                        simplices: NDArray[np.int32], *, width: int,
                        height: int) -> NDArray[np.float32]:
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

    Returns
    -------
    ndarray of float32, shape (height, width)
        Interpolated values; NaN at nodes outside every triangle.

    """
    out = np.full((height, width), np.nan, np.float32)
    corners = vertices[simplices]                       # (T, 3, 2)
    vals = values[simplices]                            # (T, 3)
    x0, y0 = corners[:, 0, 0], corners[:, 0, 1]
    e1 = corners[:, 1] - corners[:, 0]
    e2 = corners[:, 2] - corners[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    usable = np.abs(det) > 1e-12
    corners, vals, x0, y0, e1, e2, det = (a[usable] for a in (corners, vals, x0, y0, e1, e2, det))
    x_lo = np.clip(np.ceil(corners[:, :, 0].min(axis=1)), 0, width).astype(np.int64)
    x_hi = np.clip(np.floor(corners[:, :, 0].max(axis=1)), -1, width - 1).astype(np.int64)
    y_lo = np.clip(np.ceil(corners[:, :, 1].min(axis=1)), 0, height).astype(np.int64)
    y_hi = np.clip(np.floor(corners[:, :, 1].max(axis=1)), -1, height - 1).astype(np.int64)
    box_w = np.maximum(x_hi - x_lo + 1, 0)
    box_h = np.maximum(y_hi - y_lo + 1, 0)
    counts = box_w * box_h
    total = int(counts.sum())
    if total == 0:
        return out
    tri = np.repeat(np.arange(counts.shape[0]), counts)
    local = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    gx = x_lo[tri] + local % box_w[tri]
    gy = y_lo[tri] + local // box_w[tri]
    # Barycentric coordinates of each node in its triangle.
    dx = gx - x0[tri]
    dy = gy - y0[tri]
    inv = 1.0 / det[tri]
    b1 = (dx * e2[tri, 1] - dy * e2[tri, 0]) * inv
    b2 = (e1[tri, 0] * dy - e1[tri, 1] * dx) * inv
    b0 = 1.0 - b1 - b2
    inside = (b0 >= -_INSIDE_EPS) & (b1 >= -_INSIDE_EPS) & (b2 >= -_INSIDE_EPS)
    t = tri[inside]
    value = (b0[inside] * vals[t, 0] + b1[inside] * vals[t, 1] + b2[inside] * vals[t, 2])
    out[gy[inside], gx[inside]] = value
    return out


def dense_disparity(xy: NDArray[np.floating], disparity_px: NDArray[np.floating], *, width: int,
                    height: int, max_distance_px: float, downscale: int) -> NDArray[np.float32]:
    """Dense disparity (H, W) float32 from sparse disparities at ``xy`` (M, 2); NaN unknown."""
    out = np.full((height, width), np.nan, np.float32)
    if xy.shape[0] < 3:
        return out
    points = np.asarray(xy, np.float64)
    try:
        simplices = Delaunay(points).simplices
    except QhullError:
        return out  # all points on a line: no area to interpolate over
    step = max(1, int(downscale))
    grid_w, grid_h = -(-width // step), -(-height // step)
    # Grid node (i, j) sits at the centre of its step x step block of full-resolution pixels.
    grid_xy = (points + 0.5) / step - 0.5
    coarse = rasterize_triangles(grid_xy, np.asarray(disparity_px, np.float64), simplices,
                                 width=grid_w, height=grid_h)
    if step > 1:
        # NaN spreads through the resize only to pixels next to the hull edge: they stay unknown.
        full = cv2.resize(coarse, (grid_w * step, grid_h * step), interpolation=cv2.INTER_LINEAR)
        out[:, :] = full[:height, :width]
    else:
        out[:, :] = coarse
    support = np.full((height, width), 255, np.uint8)
    ix = np.clip(np.rint(points[:, 0]).astype(np.int64), 0, width - 1)
    iy = np.clip(np.rint(points[:, 1]).astype(np.int64), 0, height - 1)
    support[iy, ix] = 0
    distance = cv2.distanceTransform(support, cv2.DIST_L2, 3)
    out[distance > max_distance_px] = np.nan
    return out

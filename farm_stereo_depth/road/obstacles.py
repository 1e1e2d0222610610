"""Obstacles: connected regions whose faces stand more than a height above the road.

Height alone does not tell an obstacle from the crops or a high verge: both can stand 25-30 cm
above the road beside it. What they lack is a face: an obstacle rises by its height at one
place on the ground, where the crops and the verge rise over tens of centimetres across and,
seen from the road, over metres along the line of sight. So the test is Labayrade's vertical
segment, made noise-aware. In each column of the image, consecutive points whose ranges fall in
one bin of a polar grid on the road form a run (twice: with the bins, and with the bins moved
by half a bin, so that a face on a boundary of one is inside a bin of the other). A run is part
of a face when its points span at least ``FACE_SHARE`` of ``obstacle_min_height_m`` and its top
stands above that height. The range bins grow with the square of the range as the stereo
depth's uncertainty does (``Z^2 * obstacle_disparity_bin_px / (f B)``, at least 0.3 m), so that
a face at 15 m, whose depth wavers by tens of centimetres, stays in one bin, while the ground,
whose range grows from row to row, leaves it. Requiring the run to be contiguous in the image
keeps apart what only shares a range: a wrong depth near the horizon and the road at that
range far below it in the image. A face must also span ``obstacle_min_face_px`` rows (15, the
support map's matching window): a window smears one feature over as many rows, and on the
crop rows 15-19 m ahead such smears stood up as faces (on the 66 farm pairs of the suite this
rule took the false detections on the support map from 193 to 145, and found as many of the
obstacles: 24 of 28 against 23).

The cells of the polar grid that hold face points, joined where they touch or up to two empty
cells apart across the view (a hole in the depth map), are the obstacles; one whose faces do
not reach down to within ``obstacle_max_base_m`` of the road anywhere floats (a branch
overhead, a wrong depth) and is none. Each then takes what it carries behind its face, as high
as half its height: the top of a bale or a trailer. Its position is the middle of what is seen
of it on the road.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ..pipeline import kernels
from .kernels import point_pass_kernel
from .result import Obstacle

__all__ = ['FACE_SHARE', 'FaceTest', 'ObstacleCells', 'PassBuffers', 'PointPass', 'PolarGrid',
           'RoadPoints', 'describe_obstacle', 'find_obstacle_cells', 'measure_obstacles',
           'point_pass',
           'point_pass_numpy', 'profile_height']

#: Shortest range bin, m.
MIN_RANGE_BIN_M = 0.3
#: Width of an azimuth bin, in pixels of the image (at its focal length).
AZIMUTH_BIN_PX = 8.0
#: Share of obstacle_min_height_m that a face's points must span: all of it, as the obstacle
#: stands that much above the road. (The crops' rows rise 15-26 cm from trough to crest and
#: stand up to 34 cm above the road; at 0.85 of the height, some of their runs passed on the
#: exact depth of the suite.) The sampled rows miss a little of a face's top and foot (two
#: rows of 2 px are 4 cm at 15 m), so a face is found from about 5 cm above the height.
FACE_SHARE = 1.0
#: Rows without depth that a run may step over, in samples.
MAX_RUN_GAP = 3
#: An obstacle's distance is this percentile of its points' ranges: its near side, but not
#: the nearest of its noisy points (at 15 m, 0.1 px of disparity noise is 0.27 m).
NEAR_PERCENTILE = 10.0
#: Cells of the polar grid an obstacle may grow over behind its face (its top).
GROW_STEPS = 8


@dataclass(frozen=True)
class PolarGrid:
    """Cells by azimuth and range on the road, the range bins growing with the range.

    Ranges below ``switch_m`` are binned every :data:`MIN_RANGE_BIN_M`; beyond it, every
    ``disparity_bin_px`` of disparity ``focal_baseline / range``. Azimuths are binned by their
    tangent ``left / forward``, every ``tan_bin`` from ``-max_tan`` (as the image's columns
    are, every ``tan_bin * f`` pixels).
    """

    focal_baseline_px_m: float
    disparity_bin_px: float
    tan_bin: float
    max_tan: float
    max_range_m: float

    @property
    def switch_m(self) -> float:
        """Range from which the bins are equal in disparity, m."""
        knee = math.sqrt(MIN_RANGE_BIN_M * self.focal_baseline_px_m / self.disparity_bin_px)
        return MIN_RANGE_BIN_M * math.ceil(knee / MIN_RANGE_BIN_M)

    @property
    def shape(self) -> tuple[int, int]:
        """(range bins, azimuth bins)."""
        return (int(self.range_bin(np.array([self.max_range_m]))[0]) + 1,
                int(math.ceil(2.0 * self.max_tan / self.tan_bin)))

    def range_bin(self, range_m: NDArray[np.floating], *,
                  shifted: bool = False) -> NDArray[np.int64]:
        """Range bin of each range (>= 0); ``shifted``: of the bins moved by half a bin.

        A face straddling a boundary of one set of bins lies inside a bin of the other.
        """
        r = np.maximum(np.asarray(range_m, np.float64), 1e-6)
        half = 0.5 if shifted else 0.0
        switch = self.switch_m
        near = np.floor(r / MIN_RANGE_BIN_M + half)
        first = round(switch / MIN_RANGE_BIN_M)
        far = first + np.floor((self.focal_baseline_px_m / switch
                                - self.focal_baseline_px_m / r) / self.disparity_bin_px + half)
        return np.where(r < switch, near, far).astype(np.int64)

    def azimuth_bin(self, tan_azimuth: NDArray[np.floating]) -> NDArray[np.int64]:
        """Azimuth bin of each azimuth's tangent (0 at -max_tan), clipped to the grid."""
        a = np.floor((np.asarray(tan_azimuth, np.float64) + self.max_tan)
                     / self.tan_bin).astype(np.int64)
        return np.clip(a, 0, self.shape[1] - 1)


@dataclass(frozen=True)
class FaceTest:
    """What makes a run of points a face (see the module docstring).

    A face spans at least ``min_height_m`` and at least ``min_face_px`` rows of the image at
    its range (``min_face_px * range / fy_px``): a shorter one cannot be told from the smear
    of a matching window that tall.
    """

    min_height_m: float
    max_base_m: float
    min_face_px: float = 0.0
    fy_px: float = 1.0


@dataclass(frozen=True)
class PointPass:
    """Everything the pass over the depth map needs besides the map (see :func:`point_pass`).

    Attributes
    ----------
    fx_px, fy_px, cx_px, cy_px : float
        The left camera's intrinsics.
    stride_px : int
        Every ``stride_px``-th pixel of every ``stride_px``-th row is used.
    origin_m, rotation : ndarray
        The road frame in the optical frame (road = ``rotation.T @ (p - origin_m)``).
    profile : (float, float, float, float, float)
        The road's height ahead, ``level + before * x + (after - before) * ramp(x; knee,
        length)`` (:class:`.profile.ProfileFit`; knee NaN: one grade).
    min_forward_m, max_range_m, half_width_m, clearance_m : float
        Points nearer than ``min_forward_m`` ahead, farther than ``max_range_m`` on the road,
        more than ``half_width_m`` to a side or higher than ``clearance_m`` above the road are
        left out.
    grid : PolarGrid
    min_kept_m : float
        Only the points higher than this above the road are returned (the faces' points that
        make an obstacle); every point counts for the runs' tops and bottoms.
    max_gap_rows : int
        Rows without depth a run may step over (in samples).

    """

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    stride_px: int
    origin_m: NDArray[np.float64]
    rotation: NDArray[np.float64]
    profile: tuple[float, float, float, float, float]
    min_forward_m: float
    max_range_m: float
    half_width_m: float
    clearance_m: float
    grid: PolarGrid
    min_kept_m: float = 0.0
    max_gap_rows: int = MAX_RUN_GAP

    def constants(self) -> NDArray[np.float64]:
        """Return the scalars as one float64 array, in the order the compiled kernel reads them."""
        g = self.grid
        return np.array([
            self.fx_px, self.fy_px, self.cx_px, self.cy_px, float(self.stride_px),
            *self.origin_m, *self.rotation.T.reshape(-1), *self.profile, self.min_forward_m,
            self.max_range_m, self.half_width_m, self.clearance_m, g.focal_baseline_px_m,
            g.disparity_bin_px, g.switch_m, float(g.shape[0]), float(g.shape[1]),
            g.max_tan, g.tan_bin, float(self.max_gap_rows), MIN_RANGE_BIN_M,
            self.min_kept_m, self.max_depth_m], np.float64)

    @property
    def max_depth_m(self) -> float:
        """Depth beyond which no point can be within the range and the clearance."""
        camera = float(np.linalg.norm(self.origin_m))
        return math.hypot(self.max_range_m, self.clearance_m + camera) + 0.01


@dataclass(frozen=True)
class RoadPoints:
    """The points :func:`point_pass` keeps (above ``min_kept_m``), column by column, top down.

    Attributes
    ----------
    u_px, v_px : ndarray of int32, shape (N,)
        Pixel of each point.
    forward_m, left_m, height_m : ndarray of float32, shape (N,)
        Road-frame position, and height above the road profile.
    cell : ndarray of int32, shape (N,)
        Flat index of its polar-grid cell (range bin * azimuth bins + azimuth bin).
    run, run_shifted : ndarray of int32, shape (N,)
        Its run: consecutive points of one column in one range bin, of the range bins and of
        the bins moved by half a bin.
    run_top_m, run_bottom_m : ndarray of float32, shape (runs,)
        Highest and lowest height of each run; ``run`` and ``run_shifted`` number the runs of
        both sets together.

    """

    u_px: NDArray[np.int32]
    v_px: NDArray[np.int32]
    forward_m: NDArray[np.float32]
    left_m: NDArray[np.float32]
    height_m: NDArray[np.float32]
    cell: NDArray[np.int32]
    run: NDArray[np.int32]
    run_shifted: NDArray[np.int32]
    run_top_m: NDArray[np.float32]
    run_bottom_m: NDArray[np.float32]


def profile_height(x: NDArray[np.floating], profile: tuple[float, float, float, float,
                                                          float]) -> NDArray[np.float32]:
    """Return the road's height at forward distances ``x`` (the profile tuple of a PointPass)."""
    level, before, after, knee, length = profile
    z = np.float32(level) + np.float32(before) * x
    if math.isfinite(knee):
        start = np.float32(knee - 0.5 * length)
        if length > 0:
            t = np.clip(x - start, np.float32(0.0), np.float32(length))
            ramp = t * t / np.float32(2.0 * length) + np.maximum(
                x - start - np.float32(length), np.float32(0.0))
        else:
            ramp = np.maximum(x - np.float32(knee), np.float32(0.0))
        z = z + np.float32(after - before) * ramp
    return np.asarray(z, np.float32)


def point_pass_numpy(depth_m: NDArray[np.float32], spec: PointPass) -> RoadPoints:
    """Sample, back-project and place the depth map's points on the road (numpy reference).

    Each sampled pixel with a positive, finite depth becomes a point in the road frame, with
    its height above the profile, its polar-grid cell and its run; the points outside the
    limits of ``spec`` are left out.
    """
    s = spec.stride_px
    # Column-major: each column from the top down, as the runs walk it.
    sampled = np.ascontiguousarray(np.asarray(depth_m, np.float32)[::s, ::s].T)
    with np.errstate(invalid='ignore'):
        valid = (sampled > 0) & np.isfinite(sampled)
    cols, rows = np.nonzero(valid)
    z_opt = sampled[cols, rows]
    u = (cols * s).astype(np.int32)
    v = (rows * s).astype(np.int32)
    px = (u.astype(np.float32) - np.float32(spec.cx_px)) * np.float32(1.0 / spec.fx_px) * z_opt
    py = (v.astype(np.float32) - np.float32(spec.cy_px)) * np.float32(1.0 / spec.fy_px) * z_opt
    o = spec.origin_m.astype(np.float32)
    r = spec.rotation.astype(np.float32)
    dx, dy, dz = px - o[0], py - o[1], z_opt - o[2]
    x = dx * r[0, 0] + dy * r[1, 0] + dz * r[2, 0]
    y = dx * r[0, 1] + dy * r[1, 1] + dz * r[2, 1]
    zr = dx * r[0, 2] + dy * r[1, 2] + dz * r[2, 2]
    h = zr - profile_height(x, spec.profile)
    with np.errstate(invalid='ignore', divide='ignore'):
        rng = np.sqrt(x * x + y * y)
        keep = ((x > np.float32(spec.min_forward_m)) & (rng <= np.float32(spec.max_range_m))
                & (np.abs(y) <= np.float32(spec.half_width_m))
                & (h <= np.float32(spec.clearance_m)))
    u, v, x, y, h, rng = u[keep], v[keep], x[keep], y[keep], h[keep], rng[keep]
    g = spec.grid
    r_bin = g.range_bin(rng)
    a_bin = g.azimuth_bin(y / x)
    cell = (r_bin * g.shape[1] + a_bin).astype(np.int32)
    n = u.shape[0]
    if n == 0:
        empty = np.zeros(0, np.float32)
        none = np.zeros(0, np.int32)
        return RoadPoints(u, v, x, y, h, cell, none, none.copy(), empty, empty.copy())
    step = np.diff(v)
    nearby = (u[1:] == u[:-1]) & (step <= (spec.max_gap_rows + 1) * s)
    runs = []
    for bins in (r_bin, g.range_bin(rng, shifted=True)):
        link = nearby & (bins[1:] == bins[:-1])
        runs.append(np.concatenate([[0], np.cumsum(~link)]).astype(np.int32))
    run, shifted = runs[0], runs[1] + (int(runs[0][-1]) + 1)
    count = int(shifted[-1]) + 1
    top = np.full(count, -np.inf, np.float32)
    bottom = np.full(count, np.inf, np.float32)
    for numbers in (run, shifted):
        np.maximum.at(top, numbers, h)
        np.minimum.at(bottom, numbers, h)
    high = h > np.float32(spec.min_kept_m)
    return RoadPoints(u_px=u[high], v_px=v[high], forward_m=x[high], left_m=y[high],
                      height_m=h[high], cell=cell[high], run=run[high],
                      run_shifted=shifted[high], run_top_m=top, run_bottom_m=bottom)


class PassBuffers:
    """The compiled pass's output arrays, kept from frame to frame.

    Fresh arrays for every frame cost their page faults: a third of the pass's time on a
    640x480 map.
    """

    def __init__(self) -> None:
        self._size = -1
        self._arrays: tuple[NDArray[Any], ...] = ()

    def arrays(self, size: int) -> tuple[NDArray[Any], ...]:
        """Return the eight per-point and two per-run arrays for ``size`` samples."""
        if size != self._size:
            ints = [np.empty(size, np.int32) for _ in range(5)]
            floats = [np.empty(size, np.float32) for _ in range(3)]
            self._arrays = (ints[0], ints[1], floats[0], floats[1], floats[2], ints[2],
                            ints[3], ints[4], np.empty(2 * size, np.float32),
                            np.empty(2 * size, np.float32))
            self._size = size
        return self._arrays


def point_pass(depth_m: NDArray[np.floating], spec: PointPass,
               buffers: PassBuffers | None = None) -> RoadPoints:
    """:func:`point_pass_numpy`, by the compiled kernel when the kernels are on."""
    depth = np.ascontiguousarray(depth_m, np.float32)
    if not kernels.enabled():
        return point_pass_numpy(depth, spec)
    s = spec.stride_px
    size = -(-depth.shape[0] // s) * -(-depth.shape[1] // s)
    u, v, x, y, h, cell, run, shifted, top, bottom = (buffers or PassBuffers()).arrays(size)
    n, runs, runs_shifted = point_pass_kernel(depth, spec.constants(), u, v, x, y, h, cell, run,
                                              shifted, top, bottom)
    # The kernel numbers the shifted runs from ``size``: close the gap as the reference does.
    return RoadPoints(u_px=u[:n].copy(), v_px=v[:n].copy(), forward_m=x[:n].copy(),
                      left_m=y[:n].copy(), height_m=h[:n].copy(), cell=cell[:n].copy(),
                      run=run[:n].copy(), run_shifted=shifted[:n] - (size - runs),
                      run_top_m=np.concatenate([top[:runs], top[size:size + runs_shifted]]),
                      run_bottom_m=np.concatenate([bottom[:runs],
                                                   bottom[size:size + runs_shifted]]))


@dataclass(frozen=True)
class ObstacleCells:
    """The obstacles of one frame: which points belong to which.

    Attributes
    ----------
    grid : PolarGrid
    labels : ndarray of int32, shape grid.shape
        0 for no obstacle, else the obstacle's number (1, 2, ...).
    count : int
        Obstacles found.
    point_label : ndarray of int32, shape (N,)
        Obstacle number of each point that stands on a face (0: none). Numbers of obstacles
        that float (none of their faces reaches down to ``max_base_m``) are not used.

    """

    grid: PolarGrid
    labels: NDArray[np.int32]
    count: int
    point_label: NDArray[np.int32]


def find_obstacle_cells(points: RoadPoints, *, grid: PolarGrid,
                        test: FaceTest) -> ObstacleCells:
    """Find the face runs, the cells that hold them, and join the cells into obstacles."""
    rows, cols = grid.shape
    n = points.u_px.shape[0]
    empty = ObstacleCells(grid=grid, labels=np.zeros((rows, cols), np.int32), count=0,
                          point_label=np.zeros(n, np.int32))
    if n == 0:
        return empty
    top, bottom = points.run_top_m, points.run_bottom_m
    span = top - bottom
    face_run = (top > test.min_height_m) & (span >= FACE_SHARE * test.min_height_m)
    # A run lies in one range bin: its points' range tells how tall the rows it needs are.
    least = np.float32(test.min_face_px / test.fy_px) * points.forward_m
    on_run = face_run[points.run] & (span[points.run] >= least)
    on_shifted = face_run[points.run_shifted] & (span[points.run_shifted] >= least)
    # The points of a face that stand above the road (its foot on the ground is not the
    # obstacle), and their cells.
    on_face = (on_run | on_shifted) & (points.height_m > np.float32(0.5 * test.min_height_m))
    if not on_face.any():
        return empty
    # How low each face point's face reaches: an obstacle must reach the road somewhere.
    floor = np.minimum(np.where(on_run, bottom[points.run], np.inf),
                       np.where(on_shifted, bottom[points.run_shifted], np.inf))
    cell = points.cell[on_face]
    mask = np.zeros(rows * cols, np.uint8)
    mask[cell] = 1
    # Cells up to two empty cells apart across the view are one obstacle: a hole in the depth
    # map, or a low face whose noisy columns fall short of the height, leaves such gaps.
    # (Along the range the bins already follow the depth's noise; joining there would join
    # the posts of a fence one behind the other.)
    joined = cv2.dilate(mask.reshape(rows, cols), np.ones((1, 3), np.uint8))
    count, labels = cv2.connectedComponents(joined, connectivity=8, ltype=cv2.CV_32S)
    label_image: NDArray[np.int32] = np.where(mask.reshape(rows, cols) > 0,
                                              np.asarray(labels, np.int32), 0).astype(np.int32)
    point_label = np.zeros(n, np.int32)
    point_label[on_face] = label_image.reshape(-1)[cell]
    lowest = np.full(int(count), np.inf, np.float32)
    np.minimum.at(lowest, point_label[on_face], floor[on_face].astype(np.float32))
    # The obstacles that do not reach down to the road float: they are none.
    floating = lowest > np.float32(test.max_base_m)
    floating[0] = False
    label_image = np.where(floating[label_image], 0, label_image).astype(np.int32)
    point_label[floating[point_label]] = 0
    label_image, point_label = _grow(label_image, point_label, points, int(count), test)
    return ObstacleCells(grid=grid, labels=label_image, count=int(count) - 1,
                         point_label=point_label)


def _grow(labels: NDArray[np.int32], point_label: NDArray[np.int32], points: RoadPoints,
          count: int, test: FaceTest) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """Extend each obstacle over what it carries behind its face: a bale's or a trailer's top.

    An obstacle takes, one cell of the polar grid at a time (:data:`GROW_STEPS` at most), the
    neighbouring cells whose points stand at least half as high as it does (and above
    ``min_height_m``): the top of a hay bale or of a trailer seen from above its face, which
    has no face of its own, but not the crops or the verge beside a tree trunk.
    """
    rows, cols = labels.shape
    if count <= 1:
        return labels, point_label
    labelled = point_label > 0
    tops = np.zeros(count, np.float32)
    np.maximum.at(tops, point_label[labelled], points.height_m[labelled])
    # Each cell's highest point, and the height an obstacle must see in a cell to take it.
    cell_top = np.full(rows * cols, -np.inf, np.float32)
    np.maximum.at(cell_top, points.cell, points.height_m)
    cell_top = cell_top.reshape(rows, cols)
    needed = np.maximum(np.float32(test.min_height_m), np.float32(0.5) * tops)
    needed[0] = np.inf
    kernel = np.ones((3, 3), np.uint8)
    grown = labels.copy()
    for _ in range(GROW_STEPS):
        # The largest neighbouring number: where two obstacles meet, one of them.
        reach = cv2.dilate(grown.astype(np.float32), kernel).astype(np.int32)
        take = (grown == 0) & (reach > 0) & (cell_top >= needed[reach])
        if not take.any():
            break
        grown[take] = reach[take]
    # The points of the cells taken that stand high enough join their obstacle.
    of_cell = grown.reshape(-1)[points.cell]
    joins = ~labelled & (of_cell > 0) & (points.height_m >= needed[of_cell])
    out = point_label.copy()
    out[joins] = of_cell[joins]
    return grown, out


def _quantiles(values: NDArray[np.float64], shares: tuple[float, ...]) -> tuple[float, ...]:
    """Quantiles as numpy's default (linear) ones, from one sort (np.percentile sorts anew)."""
    ordered = np.sort(values)
    last = ordered.shape[0] - 1
    out = []
    for share in shares:
        spot = share * last
        below = int(math.floor(spot))
        above = min(below + 1, last)
        out.append(float(ordered[below] + (spot - below) * (ordered[above] - ordered[below])))
    return tuple(out)


def describe_obstacle(forward_m: NDArray[np.floating], left_m: NDArray[np.floating],
                      height_m: NDArray[np.floating], u_px: NDArray[np.integer],
                      v_px: NDArray[np.integer], *, stride_px: int,
                      focal_px: float) -> Obstacle:
    """Describe one obstacle from its face points (sampled every ``stride_px``); its id is 0.

    Its position is the middle of its points on the road (2nd to 98th percentiles), its width
    their extent across it (and the ``stride_px`` columns the widest point stands for), its
    distance the :data:`NEAR_PERCENTILE` th percentile of their ranges.
    """
    x = np.asarray(forward_m, np.float64)
    y = np.asarray(left_m, np.float64)
    ranges = np.sqrt(x * x + y * y)
    low, high = _quantiles(y, (0.02, 0.98))
    near, far = _quantiles(x, (0.02, 0.98))
    closest, middle = _quantiles(ranges, (0.01 * NEAR_PERCENTILE, 0.5))
    # A point stands for stride_px columns: the face is that much wider than its points.
    footprint = stride_px * middle / focal_px
    u, v = np.asarray(u_px), np.asarray(v_px)
    return Obstacle(
        id=0, forward_m=0.5 * (near + far), left_m=0.5 * (low + high),
        width_m=high - low + footprint, height_m=float(np.max(height_m)), distance_m=closest,
        pixels=int(x.size) * stride_px * stride_px,
        bbox_px=(int(u.min()), int(v.min()), int(u.max()) + stride_px - 1,
                 int(v.max()) + stride_px - 1))


def measure_obstacles(cells: ObstacleCells, points: RoadPoints, *, stride_px: int,
                      focal_px: float,
                      min_pixels: int) -> tuple[list[Obstacle], NDArray[np.bool_]]:
    """Describe each obstacle from its face points; drop those with fewer than ``min_pixels``.

    Returns the obstacles, numbered by distance from 1, and which points belong to a kept one;
    ``cells.point_label`` is renumbered to the kept obstacles' numbers.
    """
    label = cells.point_label
    kept_points = np.zeros(label.shape[0], bool)
    found: list[tuple[float, Obstacle, NDArray[np.intp]]] = []
    if cells.count == 0:
        return [], kept_points
    labelled = np.flatnonzero(label > 0)
    order = labelled[np.argsort(label[labelled], kind='stable')]
    bounds = np.searchsorted(label[order], np.arange(1, cells.count + 2))
    for number in range(1, cells.count + 1):
        members = order[bounds[number - 1]:bounds[number]]
        pixels = int(members.size) * stride_px * stride_px
        if pixels < min_pixels:
            continue
        obstacle = describe_obstacle(points.forward_m[members], points.left_m[members],
                                     points.height_m[members], points.u_px[members],
                                     points.v_px[members], stride_px=stride_px,
                                     focal_px=focal_px)
        found.append((obstacle.distance_m, obstacle, members))
    found.sort(key=lambda item: item[0])
    obstacles = []
    for index, (_, obstacle, members) in enumerate(found):
        obstacles.append(replace(obstacle, id=index + 1))
        kept_points[members] = True
        label[members] = index + 1
    return obstacles, kept_points

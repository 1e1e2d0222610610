"""The road stage's compiled kernels, each beside its numpy reference.

The pass over the depth map (:func:`point_pass_kernel`, see
:func:`.obstacles.point_pass_numpy`): one loop over the sampled pixels, column by column and
each from the top down, does what the numpy reference does in some thirty passes over arrays
of 50000 points: back-projection into the road frame, the height above the profile, the
limits, the polar-grid cell, the runs and each run's top and bottom. The arithmetic is the
reference's, in the same float32 and float64 steps, so that the two agree point for point
(the tests compare them). The others: the free cells of the grid, the corridor's moments, the
profile's bin levels, and the scores of an obstacle's pixels as a face and as the ground
(:func:`face_scores_kernel`: one loop per hypothesis, summing the correlation's terms, where
the reference builds arrays of levels x pixels).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..pipeline.kernels.jit import compiled

__all__ = ['bin_levels_kernel', 'corridor_moments_kernel', 'face_scores_kernel',
           'free_cells_kernel', 'ground_cut_kernel', 'point_pass_kernel', 'shift_scores_kernel']


@compiled
def point_pass_kernel(depth: NDArray[np.float32], c: NDArray[np.float64],
                      u_out: NDArray[np.int32], v_out: NDArray[np.int32],
                      x_out: NDArray[np.float32], y_out: NDArray[np.float32],
                      h_out: NDArray[np.float32], cell_out: NDArray[np.int32],
                      run_out: NDArray[np.int32], shifted_out: NDArray[np.int32],
                      top_out: NDArray[np.float32],
                      bottom_out: NDArray[np.float32]) -> tuple[int, int, int]:
    """Fill the outputs; return the points kept and the runs of both sets of range bins.

    Every point within the limits counts for the runs; only those above ``min_kept_m`` are
    written out.

    The per-point outputs have room for every sampled pixel (``size``), the run outputs for
    twice that: the runs of the bins from 0, those of the shifted bins from ``size`` (and
    ``shifted_out`` numbers them so). ``c`` holds :meth:`.obstacles.PointPass.constants`.
    """
    fx, fy, cx, cy = c[0], c[1], c[2], c[3]
    s = int(c[4])
    ox, oy, oz = np.float32(c[5]), np.float32(c[6]), np.float32(c[7])
    r00, r10, r20 = np.float32(c[8]), np.float32(c[9]), np.float32(c[10])
    r01, r11, r21 = np.float32(c[11]), np.float32(c[12]), np.float32(c[13])
    r02, r12, r22 = np.float32(c[14]), np.float32(c[15]), np.float32(c[16])
    level, before = np.float32(c[17]), np.float32(c[18])
    change = np.float32(c[19] - c[18])
    knee, length = c[20], c[21]
    min_forward, max_range = np.float32(c[22]), np.float32(c[23])
    half_width, clearance = np.float32(c[24]), np.float32(c[25])
    fb, d_bin, switch = c[26], c[27], c[28]
    az_bins = int(c[30])
    max_tan, tan_bin = c[31], c[32]
    max_step = (int(c[33]) + 1) * s
    r_min = c[34]
    min_kept = np.float32(c[35])
    max_depth = np.float32(c[36])
    first_far = round(switch / r_min)
    fb_switch = fb / switch
    has_knee = math.isfinite(knee)
    start = np.float32(knee - 0.5 * length) if has_knee else np.float32(0.0)
    length32 = np.float32(length) if has_knee else np.float32(0.0)
    twice = np.float32(2.0 * length) if has_knee else np.float32(1.0)
    knee32 = np.float32(knee) if has_knee else np.float32(0.0)
    inv_fx = np.float32(1.0 / fx)
    inv_fy = np.float32(1.0 / fy)
    cx32, cy32 = np.float32(cx), np.float32(cy)
    height, width = depth.shape
    size = u_out.shape[0]
    n = 0
    runs = 0
    runs_shifted = 0
    prev_u = -1
    prev_v = 0
    prev_bin = -1
    prev_shifted = -1
    for col in range(0, width, s):
        for row in range(0, height, s):
            z_opt = depth[row, col]
            if not (z_opt > 0 and z_opt <= max_depth):
                continue
            px = (np.float32(col) - cx32) * inv_fx * z_opt
            py = (np.float32(row) - cy32) * inv_fy * z_opt
            dx, dy, dz = px - ox, py - oy, z_opt - oz
            x = dx * r00 + dy * r10 + dz * r20
            y = dx * r01 + dy * r11 + dz * r21
            zr = dx * r02 + dy * r12 + dz * r22
            road = level + before * x
            if has_knee:
                if length > 0:
                    t = min(max(x - start, np.float32(0.0)), length32)
                    ramp = t * t / twice + max(x - start - length32, np.float32(0.0))
                else:
                    ramp = max(x - knee32, np.float32(0.0))
                road = road + change * ramp
            h = zr - road
            rng = np.float32(math.sqrt(x * x + y * y))
            if not (x > min_forward and rng <= max_range and abs(y) <= half_width
                    and h <= clearance):
                continue
            r = max(float(rng), 1e-6)
            if r < switch:
                r_bin = int(math.floor(r / r_min))
                r_shifted = int(math.floor(r / r_min + 0.5))
            else:
                far = (fb_switch - fb / r) / d_bin
                r_bin = first_far + int(math.floor(far))
                r_shifted = first_far + int(math.floor(far + 0.5))
            a_bin = int(math.floor((float(y / x) + max_tan) / tan_bin))
            a_bin = min(max(a_bin, 0), az_bins - 1)
            nearby = col == prev_u and row - prev_v <= max_step
            if not (nearby and r_bin == prev_bin):
                top_out[runs] = -np.inf
                bottom_out[runs] = np.inf
                runs += 1
            if not (nearby and r_shifted == prev_shifted):
                top_out[size + runs_shifted] = -np.inf
                bottom_out[size + runs_shifted] = np.inf
                runs_shifted += 1
            run = runs - 1
            top_out[run] = max(top_out[run], h)
            bottom_out[run] = min(bottom_out[run], h)
            other = size + runs_shifted - 1
            top_out[other] = max(top_out[other], h)
            bottom_out[other] = min(bottom_out[other], h)
            prev_u, prev_v, prev_bin, prev_shifted = col, row, r_bin, r_shifted
            if not h > min_kept:
                continue
            u_out[n] = col
            v_out[n] = row
            x_out[n] = x
            y_out[n] = y
            h_out[n] = h
            cell_out[n] = r_bin * az_bins + a_bin
            run_out[n] = run
            shifted_out[n] = other
            n += 1
    return n, runs, runs_shifted


@compiled
def _road_height(x: float, level: float, before: float, after: float, knee: float,
                 length: float) -> float:
    """Return the profile's height at ``x`` (as :func:`.grid._road_height`)."""
    z = level + before * x
    if math.isfinite(knee):
        if length > 0:
            start = knee - 0.5 * length
            t = min(max(x - start, 0.0), length)
            ramp = t * t / (2.0 * length) + max(x - start - length, 0.0)
        else:
            ramp = max(x - knee, 0.0)
        z = z + (after - before) * ramp
    return z


@compiled
def free_cells_kernel(depth: NDArray[np.float32], on_obstacle: NDArray[np.bool_],
                      stride: int, c: NDArray[np.float64], cells: NDArray[np.int8]) -> None:
    """:func:`.grid.free_cells_numpy` as one loop over the cells."""
    fx, fy, cx, cy, min_height, cell, left0 = c[0], c[1], c[2], c[3], c[4], c[5], c[6]
    o0, o1, o2 = c[7], c[8], c[9]
    x0, x1, x2, y0, y1, y2, z0, z1, z2 = (c[10], c[11], c[12], c[13], c[14], c[15], c[16],
                                          c[17], c[18])
    level, before, after, knee, length = c[19], c[20], c[21], c[22], c[23]
    rows, columns = cells.shape
    height, width = depth.shape
    for j in range(columns):
        forward = (j + 0.5) * cell
        up = _road_height(forward, level, before, after, knee, length)
        a0 = o0 + forward * x0 + up * z0
        a1 = o1 + forward * x1 + up * z1
        a2 = o2 + forward * x2 + up * z2
        for i in range(rows):
            left = left0 + (i + 0.5) * cell
            p0 = a0 + left * y0
            p1 = a1 + left * y1
            z = a2 + left * y2
            if not z > 0:
                continue
            u = math.floor(fx * p0 / z + cx + 0.5)
            v = math.floor(fy * p1 / z + cy + 0.5)
            if not (u >= 0 and u < width and v >= 0 and v < height):
                continue
            pu, pv = int(u), int(v)
            observed = float(depth[pv, pu])
            if not observed > 0 or on_obstacle[pv // stride, pu // stride]:
                continue
            px = (pu - cx) / fx * observed - o0
            py = (pv - cy) / fy * observed - o1
            pz = observed - o2
            road_x = px * x0 + py * x1 + pz * x2
            road_z = px * z0 + py * z1 + pz * z2
            rise = road_z - _road_height(road_x, level, before, after, knee, length)
            if abs(rise) < min_height:
                cells[i, j] = 0


@compiled
def corridor_moments_kernel(points: NDArray[np.floating], c: NDArray[np.float64],
                            out: NDArray[np.float64]) -> None:
    """:func:`.plane.corridor_moments_numpy` in one pass; ``out``: total, inliers, 3 + 6 sums.

    ``c``: the road frame's origin (3), its rotation's columns (9), then max_forward_m,
    half_width_m and band_m.
    """
    o0, o1, o2 = c[0], c[1], c[2]
    max_forward, half, band = c[12], c[13], c[14]
    out[:] = 0.0
    for i in range(points.shape[0]):
        px, py, pz = float(points[i, 0]), float(points[i, 1]), float(points[i, 2])
        q0, q1, q2 = px - o0, py - o1, pz - o2
        forward = q0 * c[3] + q1 * c[4] + q2 * c[5]
        left = q0 * c[6] + q1 * c[7] + q2 * c[8]
        if not (forward > 0 and forward <= max_forward and abs(left) <= half):
            continue
        out[0] += 1.0
        up = q0 * c[9] + q1 * c[10] + q2 * c[11]
        if abs(up) > band:
            continue
        out[1] += 1.0
        out[2] += px
        out[3] += py
        out[4] += pz
        out[5] += px * px
        out[6] += px * py
        out[7] += px * pz
        out[8] += py * py
        out[9] += py * pz
        out[10] += pz * pz


@compiled
def _last_slope(known_x: NDArray[np.float64], known_z: NDArray[np.float64], known: int,
                last: int) -> float:
    """Fit the grade of the last ``last`` known levels (as :func:`.profile._slope`)."""
    first = max(known - last, 0)
    m = known - first
    if m < 2:
        return 0.0
    sum_x = 0.0
    sum_z = 0.0
    for i in range(first, known):
        sum_x += known_x[i]
        sum_z += known_z[i]
    mean_x = sum_x / m
    mean_z = sum_z / m
    spread = 0.0
    for i in range(first, known):
        spread += (known_x[i] - mean_x) ** 2
    if not spread > 0:
        return 0.0
    total = 0.0
    for i in range(first, known):
        total += (known_x[i] - mean_x) * (known_z[i] - mean_z)
    return total / spread


@compiled
def bin_levels_kernel(x: NDArray[np.float64], z: NDArray[np.float64], start: float,
                      bin_m: float, band: float, min_points: int, predict_bins: int,
                      centre: NDArray[np.float64], position: NDArray[np.float64],
                      level: NDArray[np.float64], count: NDArray[np.int64]) -> None:
    """:func:`.profile.bin_levels` (numpy path) in one function; fills the last four arrays.

    The points are bucketed by bin in their own order, as the reference's stable sort puts
    them, so that every sum is taken in the same order.
    """
    count_bins = centre.shape[0]
    n = x.shape[0]
    bounds = np.zeros(count_bins + 1, np.int64)
    of_point = np.full(n, -1, np.int64)
    for i in range(n):
        if not (math.isfinite(x[i]) and math.isfinite(z[i])):
            continue
        b = math.floor((x[i] - start) / bin_m)
        if b >= 0 and b < count_bins:
            of_point[i] = b
            bounds[b + 1] += 1
    for b in range(count_bins):
        bounds[b + 1] += bounds[b]
    total = bounds[count_bins]
    if total == 0:
        return
    fill = bounds[:count_bins].copy()
    heights = np.empty(total, np.float64)
    forward = np.empty(total, np.float64)
    for i in range(n):
        b = of_point[i]
        if b >= 0:
            heights[fill[b]] = z[i]
            forward[fill[b]] = x[i]
            fill[b] += 1
    known_x = np.empty(count_bins, np.float64)
    known_z = np.empty(count_bins, np.float64)
    kept_z = np.empty(total, np.float64)
    known = 0
    for b in range(count_bins):
        lo, hi = int(bounds[b]), int(bounds[b + 1])
        if hi - lo < min_points:
            continue
        if known == 0:
            predicted = 0.0
        else:
            slope = _last_slope(known_x, known_z, known, predict_bins)
            predicted = known_z[known - 1] + slope * (centre[b] - known_x[known - 1])
        kept = 0
        sum_x = 0.0
        for i in range(lo, hi):
            if heights[i] >= predicted - band and heights[i] <= predicted + band:
                kept_z[kept] = heights[i]
                sum_x += forward[i]
                kept += 1
        if kept < min_points:
            continue
        level[b] = np.median(kept_z[:kept])
        position[b] = sum_x / kept
        count[b] = kept
        known_x[known] = position[b]
        known_z[known] = level[b]
        known += 1


@compiled
def _interp(x: float, xp: NDArray[np.float64], fp: NDArray[np.float64]) -> float:
    """np.interp of one value (``xp`` increasing, at least two)."""
    if x != x:
        return math.nan
    last = xp.shape[0] - 1
    if x <= xp[0]:
        return float(fp[0])
    if x >= xp[last]:
        return float(fp[last])
    low, high = 0, last
    while high - low > 1:
        middle = (low + high) // 2
        if xp[middle] <= x:
            low = middle
        else:
            high = middle
    slope = (fp[high] - fp[low]) / (xp[high] - xp[low])
    return float(slope * (x - xp[low]) + fp[low])


@compiled
def _ground_cut(forward: float, up: float, base_x: float, base_z: float, level: float,
                distance: NDArray[np.float64], height: NDArray[np.float64],
                use_profile: bool) -> float:
    """Depth of a ray's first cut with the raised profile (see :func:`.evidence.ground_cut_depth`).

    ``forward``, ``up``: the ray's per metre of depth; NaN where there is none.
    """
    t0 = 0.0
    ground = _interp(-base_x, distance, height) if use_profile else 0.0
    g0 = -base_z - ground - level
    if g0 <= 0.0:
        return math.nan  # the camera under the surface
    if use_profile and forward > 0.0:
        for k in range(distance.shape[0]):
            t1 = (distance[k] + base_x) / forward
            if t1 <= t0:
                continue
            g1 = float(t1 * up - base_z - height[k] - level)
            if g1 <= 0.0:
                return float(t0 + g0 * (t1 - t0) / (g0 - g1))
            t0, g0 = t1, g1
    if up < 0.0:
        return t0 + g0 / -up
    return math.nan


@compiled
def ground_cut_kernel(along: NDArray[np.float64], base: NDArray[np.float64],
                      distance: NDArray[np.float64], height: NDArray[np.float64],
                      levels: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Fill ``out`` (L, N) as :func:`.evidence.ground_cut_depth` does (the profile's seen bins)."""
    use_profile = distance.shape[0] >= 2
    for k in range(levels.shape[0]):
        for i in range(along.shape[0]):
            depth = _ground_cut(along[i, 0], along[i, 2], base[0], base[2], levels[k],
                                distance, height, use_profile)
            out[k, i] = depth if depth > 0 and depth < math.inf else math.nan


@compiled
def _score_disparities(left: NDArray[np.float64], right: NDArray[np.float32],
                       xs: NDArray[np.int64], rows: NDArray[np.int64],
                       disparity: NDArray[np.float64], width: float, first: float,
                       share: float, scores: NDArray[np.float64]) -> None:
    """Correlate the left texture with the right sampled at each row of ``disparity`` (K, N).

    A pixel counts where its disparity is finite and its match falls inside the image and the
    crop; ``scores[k]`` is NaN when fewer than ``share`` of the pixels count.
    """
    n = xs.shape[0]
    crop_width = right.shape[1]
    for k in range(disparity.shape[0]):
        count = 0
        sa = sb = saa = sbb = sab = 0.0
        for i in range(n):
            x = xs[i] - disparity[k, i]
            if not (x >= 0.0 and x <= width - 1):
                continue
            xc = x - first
            column = math.floor(xc)
            if column < 0 or column > crop_width - 2:
                continue
            t = xc - column
            j = int(column)
            b = (1.0 - t) * right[rows[i], j] + t * right[rows[i], j + 1]
            a = left[i]
            count += 1
            sa += a
            sb += b
            saa += a * a
            sbb += b * b
            sab += a * b
        if count < share * n or count == 0:
            scores[k] = math.nan
            continue
        va = saa - sa * sa / count
        vb = sbb - sb * sb / count
        scores[k] = (sab - sa * sb / count) / math.sqrt(va * vb + 1e-9)


@compiled
def face_scores_kernel(left: NDArray[np.float64], right: NDArray[np.float32],
                       xs: NDArray[np.int64], rows: NDArray[np.int64],
                       face: NDArray[np.float64], along: NDArray[np.float64],
                       base: NDArray[np.float64], distance: NDArray[np.float64],
                       height: NDArray[np.float64], levels: NDArray[np.float64],
                       c: NDArray[np.float64], scores: NDArray[np.float64]) -> None:
    """Score the face and each ground level (see :func:`.evidence.face_scores_numpy`).

    ``left``: the left texture at the pixels; ``right``: the right texture's crop, whose rows
    ``rows`` are the pixels' and whose first column is ``c[3]`` of the image; ``xs``: the
    pixels' image columns; ``along``: each pixel's ray per metre of depth in the road frame;
    ``base``: the camera in it (``rotation.T @ origin``); ``distance``, ``height``: the
    profile's seen bins. ``c``: focal_baseline, disparity offset, image width, crop's first
    column, share seen. ``scores[0]`` is the face's, ``scores[1 + k]`` level k's (NaN
    when fewer than the share of the pixels see it).
    """
    n = xs.shape[0]
    focal_baseline, offset = c[0], c[1]
    use_profile = distance.shape[0] >= 2
    disparity = np.empty((levels.shape[0] + 1, n))
    disparity[0] = face
    for k in range(levels.shape[0]):
        for i in range(n):
            depth = _ground_cut(along[i, 0], along[i, 2], base[0], base[2], levels[k],
                                distance, height, use_profile)
            ok = depth > 0 and depth < math.inf
            disparity[k + 1, i] = focal_baseline / depth + offset if ok else math.nan
    _score_disparities(left, right, xs, rows, disparity, c[2], c[3], c[4], scores)


@compiled
def shift_scores_kernel(left: NDArray[np.float64], right: NDArray[np.float32],
                        xs: NDArray[np.int64], rows: NDArray[np.int64],
                        face: NDArray[np.float64], shifts: NDArray[np.float64],
                        c: NDArray[np.float64], scores: NDArray[np.float64]) -> None:
    """Score pixels at their face disparities and at each uniform shift.

    See :func:`.evidence.shift_scores_numpy`. ``left``, ``right``, ``xs``, ``rows``, ``face``
    as for :func:`face_scores_kernel`; ``c``: image width, crop's first column, share seen.
    ``scores[0]`` is the face's, ``scores[1 + k]`` that of disparity ``shifts[k]`` for all.
    """
    n = xs.shape[0]
    disparity = np.empty((shifts.shape[0] + 1, n))
    disparity[0] = face
    for k in range(shifts.shape[0]):
        disparity[k + 1] = shifts[k]
    _score_disparities(left, right, xs, rows, disparity, c[0], c[1], c[2], scores)

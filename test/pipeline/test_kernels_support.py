"""The support stage's compiled kernels against their numpy references.

(:mod:`.pipeline.boxbits`, :mod:`.pipeline.support`, :mod:`.pipeline.cleanup`.)
"""

import numpy as np
import pytest

from farm_stereo_depth.pipeline import cleanup, kernels, support
from farm_stereo_depth.pipeline.boxbits import PAIRS, box_bits, hamming, textured
from farm_stereo_depth.pipeline.dense import _rasterize_compiled, _rasterize_numpy, triangulate
from farm_stereo_depth.pipeline.kernels import jit
from farm_stereo_depth.pipeline.kernels.support import UNMATCHED_BITS

from .conftest import texture

needs_kernels = pytest.mark.skipif(not kernels.enabled(), reason='compiled kernels are off')


def _numpy(monkeypatch, func, *args, **kwargs):
    """``func`` run with the kernels off (the numpy reference)."""
    with monkeypatch.context() as patch:
        patch.setattr(jit, '_AVAILABLE', False)
        assert not kernels.enabled()
        return func(*args, **kwargs)


def _image(seed, width, height):
    tex = texture(seed, size=max(width, height) + 8)[:height, :width].mean(axis=2)
    return np.clip(np.rint(tex), 0, 255).astype(np.uint8)


@needs_kernels
@pytest.mark.parametrize(('width', 'height'), [(640, 480), (23, 17), (3, 5), (1, 1), (161, 9)])
def test_compiled_box_bits_equal_numpy(monkeypatch, width, height):
    for image in (_image(width, width, height),
                  np.random.default_rng(height).integers(0, 256, (height, width), np.uint8),
                  np.full((height, width), 200, np.uint8)):
        compiled, enough = box_bits(image, texture=True)
        assert compiled.shape == (height, width) and compiled.dtype == np.uint64
        reference, reference_enough = _numpy(monkeypatch, box_bits, image, texture=True)
        assert np.array_equal(compiled, reference)
        assert np.array_equal(enough, reference_enough)
        assert np.array_equal(enough, textured(image))


def test_texture_marks_flat_windows():
    image = _image(4, 120, 90)
    image[:, :40] = 128                      # flat
    image[:, 40:60] = 128 + (np.arange(90) % 2)[:, None]  # a barely visible ripple
    enough = textured(image)
    assert not enough[:, :25].any()
    assert enough[:, 70:].all()


def test_box_bits_ignore_gain_and_offset_and_see_shifts():
    image = _image(3, 120, 90) // 2
    bits = box_bits(image)[0]
    # 2 I + 10 keeps every comparison of sums exactly: the words do not change.
    assert np.array_equal(box_bits(image * 2 + 10)[0], bits)
    assert len(PAIRS) == 64 and len(set(map(tuple, PAIRS))) == 64
    # The same texture shifted by 5 px: the right pixel 5 px to the left is the match.
    shifted = np.ascontiguousarray(np.roll(image, -5, axis=1))
    right = box_bits(shifted)[0]
    inner = (slice(10, 80), slice(20, 100))
    same = hamming(bits[inner], right[10:80, 15:95])
    other = hamming(bits[inner], right[10:80, 16:96])
    assert same.max() == 0
    assert np.median(other) > 10


@needs_kernels
def test_compiled_consistency_equals_numpy(monkeypatch):
    rng = np.random.default_rng(4)
    xy = np.rint(rng.uniform([0, 0], [640, 480], (3000, 2)))
    disparity = 10.0 + 0.05 * xy[:, 1] + rng.normal(0.0, 0.4, xy.shape[0])
    disparity[::37] += rng.uniform(5.0, 40.0, disparity[::37].shape)
    compiled = support.consistent(xy, disparity)
    assert np.array_equal(compiled, _numpy(monkeypatch, support.consistent, xy, disparity))
    assert compiled.mean() > 0.8
    assert compiled[::37].mean() < 0.2
    for few in (xy[:0], xy[:1], xy[:3]):
        assert np.array_equal(support.consistent(few, disparity[:few.shape[0]]),
                              _numpy(monkeypatch, support.consistent, few,
                                     disparity[:few.shape[0]]))


def test_consistency_drops_an_isolated_wrong_match():
    xy = np.array([[100.0, 100.0], [110.0, 100.0], [100.0, 110.0], [105.0, 105.0],
                   [300.0, 300.0]])
    disparity = np.array([20.0, 20.5, 21.0, 60.0, 20.0])
    assert support.consistent(xy, disparity).tolist() == [True, True, True, False, False]


@needs_kernels
def test_compiled_rasterizer_index_equals_numpy():
    rng = np.random.default_rng(2)
    xy = rng.uniform([-3, -3], [163, 123], (900, 2))
    simplices = triangulate(xy, width=160, height=120)
    values = rng.uniform(1.0, 60.0, xy.shape[0])
    index = np.full((120, 160), -1, np.int32)
    reference = np.full((120, 160), -1, np.int32)
    compiled = _rasterize_compiled(xy, values, simplices, width=160, height=120, index=index)
    numpy = _rasterize_numpy(xy, values, simplices, width=160, height=120, index=reference)
    assert np.array_equal(index, reference)
    assert np.array_equal(np.isnan(compiled), index < 0)
    assert np.array_equal(compiled, numpy, equal_nan=True) or np.allclose(
        compiled, numpy, equal_nan=True, atol=1e-5)
    # Each node holds the value of the plane of the triangle it names.
    ys, xs = np.nonzero(index >= 0)
    t = simplices[index[ys, xs]]
    corners, corner_values = xy[t], values[t]
    a = np.stack([corners[:, :, 0], corners[:, :, 1], np.ones_like(corner_values)], axis=2)
    plane = np.linalg.solve(a, corner_values[:, :, None])[:, :, 0]
    expected = plane[:, 0] * xs + plane[:, 1] * ys + plane[:, 2]
    np.testing.assert_allclose(compiled[ys, xs], expected, atol=1e-3)


def _plan_and_prior(seed, width=160, height=120, downscale=4):
    rng = np.random.default_rng(seed)
    xy = np.rint(rng.uniform([20, 10], [width - 10, height - 20], (400, 2)))
    disparity = 8.0 + 0.1 * xy[:, 1] + rng.normal(0.0, 0.3, xy.shape[0])
    # A near block: a depth edge inside the support.
    block = (xy[:, 0] > 60) & (xy[:, 0] < 100)
    disparity[block] += 15.0
    plan = support.plan_support(xy, disparity, width=width, height=height,
                                downscale=downscale)
    return plan, disparity


@needs_kernels
@pytest.mark.parametrize('downscale', [1, 3, 4])
def test_compiled_prior_equals_numpy(monkeypatch, downscale):
    plan, disparity = _plan_and_prior(1, downscale=downscale)
    compiled = support.support_prior(plan, disparity)
    reference = _numpy(monkeypatch, support.support_prior, plan, disparity)
    assert np.array_equal(compiled.extended, reference.extended)
    assert np.array_equal(compiled.corners, reference.corners, equal_nan=True)
    assert np.allclose(compiled.disparity_px, reference.disparity_px, atol=1e-5)
    assert compiled.extended.any() and not compiled.extended.all()
    assert np.isfinite(compiled.disparity_px).all()
    assert np.isfinite(compiled.corners).all()
    assert (np.diff(compiled.corners, axis=2) >= 0).all()


def test_prior_extension_on_known_grids(monkeypatch):
    nan = np.nan
    prior = np.array([[nan, nan, nan, nan], [nan, 2.0, 3.0, nan], [nan, nan, nan, nan],
                      [nan, 5.0, nan, nan]], np.float32)
    corners = np.repeat(prior[:, :, None], 3, axis=2)
    for use_kernels in (True, False):
        p, c, e = prior.copy(), corners.copy(), np.zeros(prior.shape, bool)
        if use_kernels and kernels.enabled():
            support.extend_prior(p, c, e)
        else:
            _numpy(monkeypatch, support._extend_numpy, p, c, e)
        assert p.tolist() == [[2, 2, 3, 3], [2, 2, 3, 3], [2, 2, 3, 3], [5, 5, 5, 5]]
        assert np.array_equal(c[:, :, 1], p)
        assert e.tolist() == [[True] * 4, [True, False, False, True], [True] * 4,
                              [True, False, True, True]]


def _match_case(seed, width=160, height=120):
    image = _image(seed, width + 40, height)
    shift = 0.045 * np.arange(height)[:, None] + 6.0  # a slanted plane, 6 .. 11 px
    xs = np.arange(width)[None, :] + shift
    left = image[:, :width]
    rows = np.arange(height)[:, None]
    x0 = np.floor(xs).astype(int)
    t = xs - x0
    right_f = (1 - t) * image[rows, x0] + t * image[rows, x0 + 1]
    right = np.clip(np.rint(right_f * 1.05 + 3), 0, 255).astype(np.uint8)
    # Right pixel xr sees the left texture at xr + d: the left image shows the texture at
    # x, so the right image is the texture at x + shift.
    plan, disparity = _plan_and_prior(seed, width, height)
    return left, right, plan, disparity


@needs_kernels
@pytest.mark.parametrize(('band', 'weight', 'rows'), [(1, 0.75, None), (2, 3.0, (1, 120, 2)),
                                                      (0, 0.0, (0, 120, 3))])
def test_compiled_matching_equals_numpy(monkeypatch, band, weight, rows):
    left, right, plan, disparity = _match_case(5)
    prior = support.support_prior(plan, disparity)
    bits_l, bits_r = box_bits(left)[0], box_bits(right)[0]
    kwargs = dict(d_low_px=1, d_high_px=40, band_px=band, prior_weight=weight,
                  left_right_tolerance_px=1.0, rows=rows)
    flat = textured(left)
    flat[40:60, 40:80] = False  # some pixels not matched
    costs = np.full(flat.shape, 7, np.uint8), np.full(flat.shape, 7, np.uint8)
    compiled = support.match_support(bits_l, bits_r, prior, flat, cost_bits=costs[0],
                                     **kwargs)
    reference = _numpy(monkeypatch, support.match_support, bits_l, bits_r, prior, flat,
                       cost_bits=costs[1], **kwargs)
    ys = np.arange(*rows) if rows is not None else np.arange(flat.shape[0])
    assert np.array_equal(costs[0][ys], costs[1][ys])
    assert np.array_equal(costs[0][ys] == UNMATCHED_BITS, np.isnan(compiled[ys]))
    assert np.isnan(compiled[40:60, 40:80]).all()
    assert np.array_equal(np.isnan(compiled), np.isnan(reference))
    known = ~np.isnan(compiled)
    assert known.mean() > 0.2
    np.testing.assert_allclose(compiled[known], reference[known], atol=1e-6)


def test_a_pixel_whose_best_candidate_looks_unlike_it_stays_unknown():
    # Every pixel 10 px apart in the two images, the support on that plane; then what the
    # right camera shows of a band is another texture: no candidate there looks alike.
    width, height = 160, 120
    image = _image(7, width + 10, height)
    left, right = image[:, :width].copy(), image[:, 10:width + 10].copy()
    right[30:70, 40:100] = _image(99, 60, 40)
    rng = np.random.default_rng(3)
    xy = np.rint(rng.uniform([20, 10], [width - 10, height - 10], (300, 2)))
    plan = support.plan_support(xy, np.full(300, 10.0), width=width, height=height,
                                downscale=4)
    prior = support.support_prior(plan, np.full(300, 10.0))
    bits_l, bits_r = box_bits(left)[0], box_bits(right)[0]
    flat = textured(left)
    costs = np.empty(flat.shape, np.uint8)
    matched = support.match_support(bits_l, bits_r, prior, flat, d_low_px=1, d_high_px=40,
                                    band_px=1, prior_weight=0.75,
                                    left_right_tolerance_px=1.0, cost_bits=costs)
    inside = (slice(40, 60), slice(60, 100))  # left pixels whose right pixel is in the band
    outside = np.zeros(flat.shape, bool)  # away from the band, and from the borders, where
    outside[:, 20:150] = True             # one window sees the border repeated and the
    outside[20:80, 30:120] = False        # other does not
    outside &= np.isfinite(matched)
    assert np.isfinite(matched[inside]).mean() > 0.5  # their best passed the checks
    kept = matched.copy()
    limit = support.reject_unlike(kept, costs, ratio=3.5)
    assert limit == support.UNLIKE_FLOOR_BITS  # the right matches differ in ~0 bits here
    assert np.isfinite(kept[inside]).mean() < 0.05
    assert np.isfinite(kept[outside]).all()
    np.testing.assert_array_equal(kept[outside], matched[outside])
    # Off, nothing goes.
    again = matched.copy()
    assert np.isnan(support.reject_unlike(again, costs, ratio=0.0))
    assert np.array_equal(again, matched, equal_nan=True)


@needs_kernels
def test_compiled_smoothing_and_filling_equal_numpy(monkeypatch):
    rng = np.random.default_rng(7)
    disparity = (20.0 + 0.05 * np.arange(120)[:, None] + rng.normal(0, 0.3, (120, 160))
                 ).astype(np.float32)
    disparity[:, 80:] += 10.0
    disparity[rng.random(disparity.shape) < 0.2] = np.nan
    disparity[30:40, 20:60] = np.nan
    for radius in (1, 3):
        compiled = cleanup.smooth_disparity(disparity, radius_px=radius)
        reference = _numpy(monkeypatch, cleanup.smooth_disparity, disparity, radius_px=radius)
        assert np.array_equal(np.isnan(compiled), np.isnan(disparity))
        np.testing.assert_allclose(compiled, reference, atol=1e-5)
    for gap in (1, 4, 16):
        _same_in_place(monkeypatch, cleanup.fill_gaps, disparity, max_gap_px=gap)


def _same_in_place(monkeypatch, func, disparity, **kwargs):
    """Run ``func`` in place on copies, compiled and on numpy; they must agree. The first."""
    compiled = disparity.copy()
    reference = disparity.copy()
    func(compiled, **kwargs)
    _numpy(monkeypatch, func, reference, **kwargs)
    assert np.array_equal(compiled, reference, equal_nan=True)
    return compiled


def test_filling_joins_close_values_and_never_a_depth_edge():
    nan = np.nan
    row = np.array([[5.0, nan, nan, 5.6, nan, 20.0, nan, nan, nan, nan, nan, 20.5]],
                   np.float32)
    filled = row.copy()
    cleanup.fill_gaps(filled, max_gap_px=4)
    np.testing.assert_allclose(filled[0, :4], [5.0, 5.2, 5.4, 5.6], atol=1e-6)
    assert np.isnan(filled[0, 4])  # 5.6 and 20: a depth edge (an occluded band)
    assert np.isnan(filled[0, 6:11]).all()  # 5 px: longer than the longest gap filled


def test_smoothing_keeps_a_step():
    step = np.where(np.arange(40)[None, :] < 20, 10.0, 30.0).repeat(30, axis=0)
    step = step.astype(np.float32)
    out = cleanup.smooth_disparity(step, radius_px=3)
    assert np.array_equal(out, step)


def test_speckles_go_and_segments_stay():
    disparity = np.full((60, 80), 20.0, np.float32)
    disparity[10:14, 10:14] = 40.0        # 16 px of another depth: a speckle
    disparity[30:50, 40:60] = 35.0        # 400 px: a segment
    disparity[5, 70] = np.nan
    cleanup.remove_speckles(disparity, max_size_px=100)
    assert np.isnan(disparity[10:14, 10:14]).all()
    assert (disparity[30:50, 40:60] == 35.0).all()
    assert np.isnan(disparity).sum() == 17
    disparity[0:4, 0:4] = 50.0            # exactly 16 px: at most max_size_px goes
    cleanup.remove_speckles(disparity, max_size_px=16)
    assert np.isnan(disparity[0:4, 0:4]).all()


@needs_kernels
def test_compiled_speckle_conversions_equal_numpy(monkeypatch):
    rng = np.random.default_rng(14)
    # Pieces at several depths, fine noise (values on both sides of a 1/16 px step), holes.
    disparity = (rng.integers(5, 60, (12, 16)).astype(np.float32).repeat(8, 0).repeat(8, 1)
                 + rng.normal(0, 0.6, (96, 128))).astype(np.float32)
    disparity[rng.random(disparity.shape) < 0.2] = np.nan
    disparity[0, :4] = [0.0, 1.0 / 32, 31.0 / 32, 1023.97]
    for size in (0, 5, 40):
        compiled = _same_in_place(monkeypatch, cleanup.remove_speckles, disparity,
                                  max_size_px=size)
        if size:
            assert np.isnan(compiled).sum() > np.isnan(disparity).sum()


def test_occluded_band_is_cut_beside_a_nearer_surface(monkeypatch):
    nan = np.nan
    # Far at 10 up to x = 4, unknown, then a near surface at 20 whose first pixels came out
    # lower: the band of 10 px right of x = 4 is hidden in the right image.
    row = np.array([[10, 10, 10, 10, 10, nan, nan, nan, nan, 17, 18, 19, 20, 20, 20, 20, 20,
                     20, 20, 20]], np.float32)
    for use_kernels in (True, False):
        cut = row.copy()
        if use_kernels and kernels.enabled():
            cleanup.cut_occluded(cut)
        else:
            _numpy(monkeypatch, cleanup.cut_occluded, cut)
        assert np.isnan(cut[0, 5:15]).all()
        assert (cut[0, 15:] == 20).all() and (cut[0, :5] == 10).all()
    # A slanted surface across a gap is no edge; a fall in disparity hides nothing.
    ramp = np.array([[10, 10.4, nan, nan, 11.6, 12, 12.4, 30, 30, 5, 5]], np.float32)
    cut = ramp.copy()
    cleanup.cut_occluded(cut)
    assert np.array_equal(cut[0, :7], ramp[0, :7], equal_nan=True)
    assert np.isnan(cut[0, 7:9]).all() and (cut[0, 9:] == 5).all()


@needs_kernels
def test_compiled_occlusion_cut_equals_numpy(monkeypatch):
    rng = np.random.default_rng(12)
    disparity = np.where(np.arange(300)[None, :] % 97 < 40, 35.0, 12.0).repeat(60, axis=0)
    disparity = (disparity + rng.normal(0, 0.3, disparity.shape)).astype(np.float32)
    disparity[rng.random(disparity.shape) < 0.25] = np.nan
    compiled = disparity.copy()
    reference = disparity.copy()
    cleanup.cut_occluded(compiled)
    _numpy(monkeypatch, cleanup.cut_occluded, reference)
    assert np.array_equal(compiled, reference, equal_nan=True)
    assert np.isnan(compiled).sum() > np.isnan(disparity).sum()


def test_cleanup_in_halves_equals_the_whole(monkeypatch):
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(13)
    disparity = (25.0 + 0.05 * np.arange(120)[:, None] + rng.normal(0, 0.3, (120, 160))
                 ).astype(np.float32)
    disparity[:, 90:] += 12.0
    disparity[rng.random(disparity.shape) < 0.2] = np.nan
    with ThreadPoolExecutor(1) as pool:
        def both(first, second):
            future = pool.submit(second)
            return first(), future.result()

        kwargs = dict(speckle_px=20, smooth_px=3, gap_px=8)
        halves = cleanup.clean(disparity.copy(), both=both, **kwargs)
        whole = cleanup.clean(disparity.copy(), **kwargs)
        reference = _numpy(monkeypatch, cleanup.clean, disparity.copy(), both=both, **kwargs)
    assert np.array_equal(halves, whole, equal_nan=True)
    np.testing.assert_allclose(halves, reference, atol=1e-5)
    assert np.array_equal(np.isnan(halves), np.isnan(reference))


@needs_kernels
def test_compiled_triangle_corners_equal_numpy_with_flat_triangles(monkeypatch):
    # Points on a flat patch (every triangle inside it is not steep: all corners its least
    # value) beside noisy ones, so that both kinds of triangle meet.
    rng = np.random.default_rng(3)
    xy = np.rint(rng.uniform([20, 10], [150, 100], (400, 2)))
    disparity = 8.0 + rng.normal(0.0, 0.3, xy.shape[0])
    flat = xy[:, 0] < 80
    disparity[flat] = 12.0
    plan = support.plan_support(xy, disparity, width=160, height=120, downscale=4)
    compiled = support.support_prior(plan, disparity)
    reference = _numpy(monkeypatch, support.support_prior, plan, disparity)
    assert np.array_equal(compiled.corners, reference.corners, equal_nan=True)
    spread = compiled.corners[..., 2] - compiled.corners[..., 0]
    assert (spread == 0).any() and (spread > 0).any()


def test_the_unlike_limit_is_the_median_of_the_sampled_matched_pixels():
    rng = np.random.default_rng(5)
    for _ in range(200):
        height, width = (int(n) for n in rng.integers(1, 30, 2))
        costs = rng.integers(0, 20, (height, width)).astype(np.uint8)
        costs[rng.random((height, width)) < rng.random()] = support.UNMATCHED_BITS
        sample = costs[::2, ::2][costs[::2, ::2] != support.UNMATCHED_BITS]
        limit = support.reject_unlike(np.ones((height, width), np.float32), costs, ratio=3.5)
        if sample.size == 0:
            assert np.isnan(limit)
        else:
            assert limit == max(3.5 * float(np.median(sample)), support.UNLIKE_FLOOR_BITS)


@needs_kernels
def test_speckles_on_two_halves_equal_the_whole_map():
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(21)
    with ThreadPoolExecutor(max_workers=1) as pool:
        def both(first, second):
            later = pool.submit(second)
            return first(), later.result()

        for trial in range(200):
            height, width = (int(n) for n in rng.integers(2, 70, 2))
            # Patches of a few depths (segments of all sizes, many across the middle row),
            # steps within and beyond the 1 px that joins neighbours, holes.
            patches = rng.integers(0, 5, (height // 4 + 1, width // 4 + 1)).astype(np.float32)
            disparity = (10.0 * patches.repeat(4, 0).repeat(4, 1)[:height, :width]
                         + rng.integers(0, 3, (height, width)) * 0.75).astype(np.float32)
            disparity[rng.random((height, width)) < 0.1] = np.nan
            size = int(rng.integers(1, 60))
            whole, halves = disparity.copy(), disparity.copy()
            cleanup.remove_speckles(whole, max_size_px=size)
            cleanup.remove_speckles(halves, max_size_px=size, both=both)
            assert np.array_equal(whole, halves, equal_nan=True), trial
    # A segment larger than a speckle only across the seam: each half alone holds 12 px of it.
    disparity = np.full((40, 30), 5.0, np.float32)
    disparity[:, 10] = np.nan
    disparity[17:23, 0:4] = 40.0  # 24 px, 12 above and 12 below row 20
    for run_both in (None, lambda a, b: (a(), b())):
        kept = disparity.copy()
        cleanup.remove_speckles(kept, max_size_px=20, both=run_both)
        assert (kept[17:23, 0:4] == 40.0).all()

"""The compiled refinement and energy kernels against their numpy references."""

import numpy as np
import pytest

from farm_stereo_depth.pipeline import kernels
from farm_stereo_depth.pipeline.energy import _energy_compiled, _energy_numpy, energy
from farm_stereo_depth.pipeline.mean_image import five_channels
from farm_stereo_depth.pipeline.refine import _refine_compiled, _refine_numpy, refine_disparity

needs_kernels = pytest.mark.skipif(not kernels.enabled(), reason='compiled kernels are off')

#: The numpy refinement sums in float32, the kernel in float64 (~6e-4 px apart on farm frames).
REFINE_ATOL = 2e-3


def _both_refinements(left, right, xy, start, **options):
    options = {'half_width_px': 5, 'half_height_px': 2, 'iterations': 3, 'max_step_px': 1.0,
               **options}
    compiled = _refine_compiled(left, right, xy, np.array(start, np.float32), **options)
    reference = _refine_numpy(left, right, xy, np.array(start, np.float32), **options)
    return compiled, reference


def _assert_same_refinement(compiled, reference, start):
    assert compiled.dtype == np.float32 and compiled.shape == reference.shape
    # The same matches are refined, to the same values up to float rounding.
    assert np.array_equal(compiled != start, reference != start)
    assert np.allclose(compiled, reference, atol=REFINE_ATOL, rtol=0.0)


@pytest.fixture
def plane_sums(plane_pair):
    pair = plane_pair(a=22.3, b=0.01, c=0.0, gain=1.05, offset=3.0, noise_sigma=1.0)
    return (five_channels(pair.left).sum_u16, five_channels(pair.right).sum_u16,
            pair.disparity_px)


def _matches(disparity, count=4000, seed=0, spread=0.6):
    rng = np.random.default_rng(seed)
    height, width = disparity.shape
    xy = np.stack([rng.integers(0, width, count), rng.integers(0, height, count)], axis=1)
    start = disparity[xy[:, 1], xy[:, 0]] + rng.uniform(-spread, spread, count)
    return xy, start.astype(np.float32)


@needs_kernels
@pytest.mark.parametrize('kind', ['uint16', 'uint8', 'float32', 'float64', 'strided'])
def test_refine_kernel_equals_numpy_on_a_textured_plane(plane_sums, kind):
    sum_l, sum_r, truth = plane_sums
    if kind == 'uint8':
        left, right = (np.rint(s / 5.0).astype(np.uint8) for s in (sum_l, sum_r))
    elif kind in ('float32', 'float64'):
        left, right = (np.multiply(s, 0.2, dtype=kind) for s in (sum_l, sum_r))
    elif kind == 'strided':
        # Views into wider arrays, as a crop of a frame would be.
        left, right = (np.pad(s, ((0, 0), (3, 5)))[:, 3:-5] for s in (sum_l, sum_r))
        assert not left.flags.c_contiguous
    else:
        left, right = sum_l, sum_r
    xy, start = _matches(truth)
    compiled, reference = _both_refinements(left, right, xy, start)
    _assert_same_refinement(compiled, reference, start)
    refined = compiled != start
    assert refined.sum() > 3000  # most matches are inside and textured
    assert np.median(np.abs(compiled[refined] - truth[xy[refined, 1], xy[refined, 0]])) < 0.05


@needs_kernels
@pytest.mark.parametrize('options', [
    {'half_width_px': 4, 'half_height_px': 2},     # the function's default window
    {'half_width_px': 0, 'half_height_px': 0},     # one pixel
    {'half_width_px': 7, 'half_height_px': 1},
    {'iterations': 0},
    {'iterations': 1},
    {'iterations': 8, 'max_step_px': 3.0},         # windows that may run away and back
    {'max_step_px': 0.2},                          # many moves rejected
    {'max_step_px': -1.0},                         # none kept
])
def test_refine_kernel_equals_numpy_with_other_settings(plane_sums, options):
    sum_l, sum_r, truth = plane_sums
    xy, start = _matches(truth, count=1500, seed=1, spread=1.5)
    compiled, reference = _both_refinements(sum_l, sum_r, xy, start, **options)
    _assert_same_refinement(compiled, reference, start)


@needs_kernels
def test_refine_kernel_at_the_borders(plane_sums):
    sum_l, sum_r, truth = plane_sums
    height, width = sum_l.shape
    # Every column near the left and right borders, and every row near the top and bottom.
    xs = np.concatenate([np.arange(0, 45), np.arange(width - 15, width), np.full(10, 300)])
    ys = np.concatenate([np.full(60, 100), np.arange(0, 5), np.arange(height - 5, height)])
    xy = np.stack([xs, ys], axis=1)
    start = (truth[ys, xs] + 0.3).astype(np.float32)
    compiled, reference = _both_refinements(sum_l, sum_r, xy, start)
    _assert_same_refinement(compiled, reference, start)
    # The documented rule: the window widened by max step + 2 px inside both images.
    margin = 5 + 1.0 + 2
    right_x = xs - start.astype(np.float64)
    inside = ((xs - margin >= 0) & (xs + margin < width) & (right_x - margin >= 0)
              & (right_x + margin < width) & (ys - 2 >= 0) & (ys + 2 < height))
    assert np.all(compiled[~inside] == start[~inside])
    assert np.all(compiled[inside] != start[inside])
    assert 0 < inside[:45].sum() < 45 and 0 < inside[45:60].sum() < 15
    assert 0 < inside[60:].sum() < 10
    # Disparities that put the right window just inside or past either border (x - d from 8
    # to 631 is inside; these are far from the truth), or that are not numbers.
    start = np.array([312.0, 312.5, 400.0, -311.5, -312.0, -1000.0, np.nan, np.inf], np.float32)
    xy = np.array([[320, 200]] * start.shape[0])
    compiled, reference = _both_refinements(sum_l, sum_r, xy, start)
    assert np.allclose(compiled, reference, atol=REFINE_ATOL, rtol=0.0, equal_nan=True)
    assert np.array_equal(compiled[[1, 2, 4, 5, 6, 7]], start[[1, 2, 4, 5, 6, 7]], equal_nan=True)


@needs_kernels
def test_refine_kernel_without_texture():
    rng = np.random.default_rng(2)
    flat = np.full((60, 80), 500, np.uint16)
    rows = np.repeat(rng.integers(0, 1000, (60, 1)), 80, axis=1).astype(np.uint16)  # no x texture
    textured = rng.integers(0, 1000, (60, 80)).astype(np.uint16)
    xy = np.array([[40, 30], [50, 20], [45, 40]])
    start = np.array([10.2, 12.7, 11.0], np.float32)
    for left, right in ((flat, flat), (rows, textured), (textured, flat), (flat, textured)):
        compiled, reference = _both_refinements(left, right, xy, start)
        _assert_same_refinement(compiled, reference, start)
    compiled, _ = _both_refinements(flat, textured, xy, start)
    assert np.array_equal(compiled, start)  # a flat left window has no gradient: no step


@needs_kernels
def test_refine_kernel_on_float_images_with_an_offset():
    # A piecewise linear texture, which linear interpolation along the row renders exactly.
    rng = np.random.default_rng(3)
    texture = rng.uniform(-1.0, 1.0, (40, 300)).cumsum(axis=1).astype(np.float32)
    left = np.ascontiguousarray(texture[:, 20:220] * 10.0)
    right = np.ascontiguousarray(texture[:, 40:240] * 12.0 + 70.0)
    xy = np.stack([np.arange(60, 180, 3), np.full(40, 20)], axis=1)
    start = np.full(40, 19.7, np.float32)   # left pixel x is right pixel x - 20
    compiled, reference = _both_refinements(left, right, xy, start)
    _assert_same_refinement(compiled, reference, start)
    assert np.median(np.abs(compiled - 20.0)) < 0.01


def test_refinement_of_no_matches_and_of_mismatched_images(plane_sums):
    sum_l, sum_r, _ = plane_sums
    empty = refine_disparity(sum_l, sum_r, np.zeros((0, 2), np.int32), np.zeros(0, np.float32))
    assert empty.shape == (0,) and empty.dtype == np.float32
    if kernels.enabled():
        assert _refine_compiled(sum_l, sum_r, np.zeros((0, 2)), np.zeros(0, np.float32),
                                half_width_px=5, half_height_px=2, iterations=3,
                                max_step_px=1.0).shape == (0,)
    with pytest.raises(ValueError, match='same size'):
        refine_disparity(sum_l, sum_r[:, 1:], np.array([[300, 200]]), np.array([20.0], np.float32))


def test_refinement_keeps_its_input(plane_sums):
    sum_l, sum_r, truth = plane_sums
    xy, start = _matches(truth, count=200, seed=4)
    before = start.copy()
    refined = refine_disparity(sum_l, sum_r, xy.astype(np.float32), start, half_width_px=5)
    assert np.array_equal(start, before)
    assert not np.array_equal(refined, start)


def _scene_points(count=7000, seed=0):
    """Make matches along edge-like curves of a 640x480 frame, with a few outliers."""
    rng = np.random.default_rng(seed)
    lines = 100
    starts = rng.uniform([0, 0], [640, 480], (lines, 2))
    angles = rng.uniform(0, 2 * np.pi, lines)
    per = count // lines
    t = rng.uniform(0, 120, (lines, per))
    left = starts[:, None, :] + t[..., None] * np.stack([np.cos(angles), np.sin(angles)], 1)[:,
                                                                                           None]
    left = np.unique(np.rint(left.reshape(-1, 2)), axis=0)  # feature points: pixels, once
    left = left[(left[:, 0] >= 0) & (left[:, 0] < 640) & (left[:, 1] >= 0) & (left[:, 1] < 480)]
    disparity = 5.0 + left[:, 1] / 10.0 + rng.normal(0, 0.3, left.shape[0])
    outliers = rng.random(left.shape[0]) < 0.1
    disparity[outliers] += rng.uniform(-30, 30, outliers.sum())
    right = left - np.stack([disparity, np.zeros_like(disparity)], axis=1)
    return left.astype(np.float32), right.astype(np.float32)


@needs_kernels
@pytest.mark.parametrize('radius', [6.0, 2.5, 15.0])
def test_energy_kernel_equals_the_trees_on_a_frame_of_matches(radius):
    left, right = _scene_points()
    assert left.shape[0] > 3000 and (right[:, 0] < 0).any()  # some right x are negative
    compiled = _energy_compiled(left, right, radius)
    reference = _energy_numpy(left, right, radius)
    assert np.array_equal(compiled, reference)
    assert 0.0 < compiled.min() < 0.9 and compiled.max() == 1.0


@needs_kernels
def test_energy_kernel_equals_the_trees_on_random_points():
    rng = np.random.default_rng(5)
    left = rng.uniform(-50, 700, (5000, 2))
    right = left + rng.normal(0, 2.0, left.shape) - [30.0, 0.0]
    for radius in (0.5, 6.0, 40.0):
        assert np.array_equal(_energy_compiled(left, right, radius),
                              _energy_numpy(left, right, radius))


@needs_kernels
def test_energy_kernel_counts_neighbours_at_exactly_the_radius():
    # Integer lattices: many pairs exactly 6 px apart (and 3-4-5 triangles at 5 and 10 px).
    ys, xs = np.mgrid[0:60:3, 0:90:2]
    left = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
    rng = np.random.default_rng(6)
    right = left - [20.0, 0.0] + rng.integers(-3, 4, left.shape)
    for radius in (5.0, 6.0, 10.0):
        compiled = _energy_compiled(left, right, radius)
        assert np.array_equal(compiled, _energy_numpy(left, right, radius))
    pair = np.array([[0.0, 0.0], [6.0, 0.0]])
    assert np.array_equal(_energy_compiled(pair, pair, 6.0), [1.0, 1.0])
    assert np.array_equal(_energy_compiled(pair, pair + [[0, 0], [0, 1e-6]], 6.0), [2 / 3, 2 / 3])


@needs_kernels
@pytest.mark.parametrize('case', ['one', 'same', 'duplicates', 'far', 'large', 'line', 'tiny'])
def test_energy_kernel_equals_the_trees_in_degenerate_cases(case):
    rng = np.random.default_rng(7)
    if case == 'one':
        left, right = np.array([[5.0, 5.0]]), np.array([[-1.0, 5.0]])
    elif case == 'same':
        left = np.full((50, 2), 3.0)
        right = rng.uniform(0, 10, (50, 2))
    elif case == 'duplicates':
        left = np.repeat(rng.integers(0, 30, (40, 2)), 3, axis=0).astype(np.float64)
        right = left - [8.0, 0.0] + rng.integers(0, 2, left.shape)
    elif case == 'far':  # a few points very far apart: the grid must not grow with the space
        left = rng.uniform(-1e9, 1e9, (300, 2))
        left[100:] = left[:200] + rng.uniform(-5, 5, (200, 2))
        right = left + rng.normal(0, 3, left.shape)
    elif case == 'large':  # large coordinates, small distances
        left = 1e7 + rng.uniform(0, 40, (400, 2))
        right = left - [1e7, 0.0]
    elif case == 'line':  # all on one row
        left = np.stack([rng.uniform(0, 640, 500), np.full(500, 240.0)], axis=1)
        right = left - [12.0, 0.0] + rng.normal(0, 1, left.shape)
    else:
        left = rng.uniform(0, 1e-6, (200, 2))
        right = left.copy()
    for radius in (0.0, 1e-7, 1.0, 6.0, -6.0, np.inf):
        compiled = _energy_compiled(left, right, radius)
        assert np.array_equal(compiled, _energy_numpy(left, right, radius)), radius


def test_energy_of_no_matches_and_of_points_that_are_not_numbers():
    empty = np.zeros((0, 2), np.float32)
    assert energy(empty, empty, radius_px=6.0).shape == (0,)
    if kernels.enabled():
        assert _energy_compiled(empty, empty, 6.0).shape == (0,)
    left = np.array([[1.0, 2.0], [3.0, 4.0]])
    for bad in (np.nan, np.inf):
        right = left.copy()
        right[1, 0] = bad
        with pytest.raises(ValueError, match='finite'):
            energy(left, right, radius_px=6.0)


def test_energy_is_one_for_a_match_moving_with_its_neighbours():
    left, right = _scene_points(count=600, seed=8)
    right = left - [10.0, 0.0]  # every neighbourhood moves together
    assert np.all(energy(left, right, radius_px=6.0) == 1.0)

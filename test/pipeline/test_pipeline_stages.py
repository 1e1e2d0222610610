"""Known-answer tests of each stage of the pipeline."""

import math

import numpy as np
import pytest

from farm_stereo_depth.pipeline import (
    Calibration,
    CalibrationError,
    ParameterError,
    PipelineParams,
)
from farm_stereo_depth.pipeline.dense import dense_disparity
from farm_stereo_depth.pipeline.descriptor import box_maps, descriptors_at, normalize
from farm_stereo_depth.pipeline.energy import energy
from farm_stereo_depth.pipeline.features import auto_canny, smooth
from farm_stereo_depth.pipeline.matching import subpixel_offset
from farm_stereo_depth.pipeline.mean_image import five_channels
from farm_stereo_depth.pipeline.triangulation import (
    depth_from_disparity,
    points_from_disparity,
    project,
)
from farm_stereo_depth.pipeline.uniformity import uniformity, uniformity_from_counts


def test_mean_image_of_a_constant_colour():
    rgb = np.empty((8, 10, 3), np.uint8)
    rgb[:] = (200, 100, 50)
    channels = five_channels(rgb)
    # HSV: V = max = 200, S = 255 * (200 - 50) / 200 = 191.25 -> 191 in OpenCV's 8-bit HSV.
    expected = (200 + 100 + 50 + 191 + 200) / 5
    assert channels.stack.shape == (8, 10, 5)
    assert np.allclose(channels.stack[0, 0], (200, 100, 50, 191, 200))
    assert np.allclose(channels.mean, expected, atol=1e-4)
    assert np.all(channels.mean_u8 == round(expected))


def test_mean_image_of_grey_has_zero_saturation():
    grey = np.full((4, 4, 3), 90, np.uint8)
    channels = five_channels(grey)
    assert np.allclose(channels.stack[..., 3], 0)
    assert np.allclose(channels.mean, 4 * 90 / 5)


def test_descriptor_of_a_hand_built_neighbourhood():
    # f(x, y) = 10 x + y, so a box mean is 10 * mean(x) + mean(y) of the box.
    ys, xs = np.mgrid[0:12, 0:12].astype(np.float32)
    image = 10 * xs + ys
    x, y = 6, 5
    maps = box_maps(image)
    desc = descriptors_at(maps, np.array([x]), np.array([y]))[0, :, 0]

    def box(x0, x1, y0, y1):
        return 10 * (x0 + x1) / 2 + (y0 + y1) / 2

    expected = [box(x - 2, x - 1, y - 2, y - 1), box(x - 1, x + 1, y - 2, y - 1),
                box(x + 1, x + 2, y - 2, y - 1), box(x + 1, x + 2, y - 1, y + 1),
                box(x + 1, x + 2, y + 1, y + 2), box(x - 1, x + 1, y + 1, y + 2),
                box(x - 2, x - 1, y + 1, y + 2), box(x - 2, x - 1, y - 1, y + 1)]
    assert np.allclose(desc, expected, atol=1e-4)


def test_descriptor_has_five_channels_of_eight_values():
    rng = np.random.default_rng(0)
    stack = rng.integers(0, 255, (20, 20, 5)).astype(np.uint8)
    desc = descriptors_at(box_maps(stack), np.array([5, 10]), np.array([5, 12]))
    assert desc.shape == (2, 8, 5)
    # v1 of channel 3 at (5, 5) is the mean of rows 3..4, columns 3..4.
    assert desc[0, 0, 3] == pytest.approx(stack[3:5, 3:5, 3].mean(), abs=1e-4)


def test_normalized_descriptor_ignores_gain_and_offset():
    rng = np.random.default_rng(1)
    desc = rng.uniform(20, 200, (6, 8, 5)).astype(np.float32)
    assert np.allclose(normalize(desc), normalize(1.05 * desc + 3.0), atol=1e-4)


def test_uniformity_of_even_counts_is_100_percent():
    assert uniformity_from_counts(np.full((5, 5), 7, np.int64)) == pytest.approx(100.0)


def test_uniformity_of_points_in_one_block_is_the_minimum():
    counts = np.zeros((5, 5), np.int64)
    counts[2, 3] = 100
    # sum |N_i - T/k| = (T - T/k) + (k - 1) T/k = 2 T (k - 1) / k, so U = 1 - 2 (k - 1) / k.
    assert uniformity_from_counts(counts) == pytest.approx(100.0 * (1 - 2 * 24 / 25))
    assert uniformity_from_counts(counts) == pytest.approx(-92.0)


def test_uniformity_counts_points_into_blocks():
    xy = np.array([[0, 0], [127, 95], [128, 96], [639, 479], [300, 200]])
    result = uniformity(xy, width=640, height=480)
    assert result.block_counts[0, 0] == 2
    assert result.block_counts[1, 1] == 1
    assert result.block_counts[4, 4] == 1
    assert result.block_counts[2, 2] == 1
    assert result.block_counts.sum() == 5


def test_uniformity_without_points_is_nan():
    assert math.isnan(uniformity(np.zeros((0, 2), np.int32), width=640, height=480).percent)


def test_energy_of_hand_built_matches():
    # Three matches moving together by 10 px, and one whose right point is 30 px off.
    left = np.array([[100, 100], [104, 100], [100, 104], [102, 102]], float)
    right = left - [10, 0]
    right[3] = [102 - 40, 102]
    p = energy(left, right, radius_px=8.0)
    # Match 0: M_l = all 4, M_r = {0, 1, 2}, common = 3 -> P = 3 / 3.5.
    assert p[0] == pytest.approx(3 / 3.5)
    # Match 3: M_l = all 4, M_r = {3}, common = {3} -> P = 1 / 2.5.
    assert p[3] == pytest.approx(1 / 2.5)


def test_energy_of_an_isolated_match_is_one():
    assert energy(np.array([[5.0, 5.0]]), np.array([[1.0, 5.0]]), radius_px=3.0)[0] == 1.0


def test_depth_is_focal_times_baseline_over_disparity():
    cal = Calibration(fx_px=700.0, fy_px=690.0, cx_px=320.0, cy_px=240.0, baseline_m=0.12)
    depth = depth_from_disparity(np.array([84.0, 8.4, 0.0, -1.0, np.nan]), cal)
    assert depth[0] == pytest.approx(1.0)
    assert depth[1] == pytest.approx(10.0)
    assert np.all(np.isnan(depth[2:]))


def test_points_project_back_to_their_pixels():
    cal = Calibration(fx_px=700.0, fy_px=690.0, cx_px=320.0, cy_px=240.0, baseline_m=0.12)
    xy = np.array([[10.0, 20.0], [320.0, 240.0], [600.5, 470.25]])
    points = points_from_disparity(xy, np.array([12.0, 30.0, 50.5]), cal)
    assert np.allclose(project(points, cal), xy, atol=1e-3)
    assert points[1, 0] == pytest.approx(0.0) and points[1, 1] == pytest.approx(0.0)


@pytest.mark.parametrize('shift', [-0.4, -0.25, 0.0, 0.1, 0.3])
def test_subpixel_offset_of_a_v_shaped_cost(shift):
    def cost(d):
        return abs(d - shift) * 2.0 + 1.0

    offset = subpixel_offset(np.float32([cost(-1)]), np.float32([cost(0)]), np.float32([cost(1)]))
    assert offset[0] == pytest.approx(shift, abs=1e-5)


@pytest.mark.parametrize('disparity', [20.0, 20.3, 20.5, 33.75])
def test_subpixel_disparity_on_a_texture_shifted_by_a_known_amount(plane_pair, disparity):
    from farm_stereo_depth.pipeline import compute_depth

    pair = plane_pair(a=disparity, b=0.0, c=0.0, gain=1.0, offset=0.0, noise_sigma=0.5)
    result = compute_depth(pair.left, pair.right, pair.calibration)
    error = result.matches.disparity_px - disparity
    assert result.matches.count > 1000
    assert abs(float(np.median(error))) < 0.1
    assert np.percentile(np.abs(error), 95) < 0.3


def test_auto_canny_reaches_its_target(plane_pair):
    pair = plane_pair()
    smoothed = smooth(five_channels(pair.left).mean_u8, kernel_px=9, sigma_px=1.0)
    for target in (1500, 4000):
        points = auto_canny(smoothed, target_count=target, low_ratio=0.4)
        assert abs(points.xy.shape[0] - target) <= 0.05 * target


def test_dense_map_is_exact_on_a_plane_and_unknown_outside_the_matches():
    rng = np.random.default_rng(3)
    xy = rng.uniform([20, 20], [300, 460], (400, 2))
    disparity = 10.0 + 0.05 * xy[:, 0] + 0.02 * xy[:, 1]
    dense = dense_disparity(xy, disparity, width=640, height=480, max_distance_px=40.0,
                            downscale=1)
    ys, xs = np.mgrid[0:480, 0:640]
    truth = 10.0 + 0.05 * xs + 0.02 * ys
    known = np.isfinite(dense)
    assert known[100:400, 50:280].all()
    assert np.allclose(dense[known], truth[known], atol=1e-3)
    assert not known[:, 360:].any()  # no match there: unknown, not extrapolated


def test_calibration_is_validated():
    Calibration(fx_px=700.0, fy_px=700.0, cx_px=320.0, cy_px=240.0, baseline_m=0.12)
    for bad in ({'baseline_m': 0.0}, {'baseline_m': -0.1}, {'fx_px': math.nan},
                {'fy_px': math.inf}, {'cx_px': -1.0}):
        values = dict(fx_px=700.0, fy_px=700.0, cx_px=320.0, cy_px=240.0, baseline_m=0.12)
        values.update(bad)
        with pytest.raises(CalibrationError):
            Calibration(**values)


def test_parameters_are_validated():
    with pytest.raises(ParameterError, match='method'):
        PipelineParams(method='orb')
    with pytest.raises(ParameterError, match='energy_min_ratio'):
        PipelineParams(energy_min_ratio=1.5)
    with pytest.raises(ParameterError, match='type'):
        PipelineParams().with_changes(max_disparity_px='far')
    with pytest.raises(ParameterError, match='odd'):
        PipelineParams(gaussian_kernel_px=8)
    with pytest.raises(ParameterError, match='unknown'):
        PipelineParams().with_changes(no_such_thing=1)
    with pytest.raises(ParameterError, match='no disparity'):
        PipelineParams(min_depth_m=200.0, max_depth_m=400.0).disparity_range_px(84.0)


@pytest.mark.parametrize('disparity', [25.0, 25.35, 31.8])
def test_refinement_recovers_a_fractional_shift_despite_gain_and_offset(plane_pair, disparity):
    from farm_stereo_depth.pipeline.refine import refine_disparity

    pair = plane_pair(a=disparity, b=0.0, c=0.0, gain=1.05, offset=3.0, noise_sigma=0.5)
    left_mean = five_channels(pair.left).mean
    right_mean = five_channels(pair.right).mean
    rng = np.random.default_rng(4)
    xy = np.stack([rng.integers(60, 620, 500), rng.integers(10, 470, 500)], axis=1)
    start = (disparity + rng.uniform(-0.5, 0.5, 500)).astype(np.float32)
    refined = refine_disparity(left_mean, right_mean, xy, start)
    error = np.abs(refined - disparity)
    assert np.median(error) < 0.05
    assert np.percentile(error, 95) < 0.15


def test_refinement_leaves_points_at_the_border_alone(plane_pair):
    from farm_stereo_depth.pipeline.refine import refine_disparity

    pair = plane_pair(a=30.0, b=0.0, c=0.0)
    mean_l, mean_r = five_channels(pair.left).mean, five_channels(pair.right).mean
    xy = np.array([[32, 100], [5, 100], [635, 100], [300, 0]])
    start = np.full(4, 29.6, np.float32)
    refined = refine_disparity(mean_l, mean_r, xy, start)
    assert np.all(refined == start)  # each window would leave one of the images

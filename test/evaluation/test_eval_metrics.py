"""Known answers for the evaluation's measures."""

import math

import numpy as np
import pytest

from farm_stereo_depth.evaluation import (
    EvaluationError,
    block_uniformity,
    both_views,
    dense_errors,
    depth_accuracy,
    error_by_distance,
    matching_accuracy,
    point_errors,
)
from farm_stereo_depth.evaluation.metrics import sample_at


def test_sample_at_bilinear_and_nearest():
    image = np.arange(12, dtype=np.float32).reshape(3, 4)   # value = 4 y + x
    xy = np.array([[1.5, 1.0], [0.0, 0.0], [3.0, 2.0], [2.25, 0.5], [9.0, 1.0]])
    np.testing.assert_allclose(sample_at(image, xy)[:4], [5.5, 0.0, 11.0, 4.25])
    assert math.isnan(sample_at(image, xy)[4])
    image[1, 2] = np.nan
    # A NaN neighbour: the nearest pixel instead.
    assert sample_at(image, np.array([[1.4, 1.2]]))[0] == 5.0


def test_matching_accuracy_known_answer():
    truth = np.full((10, 20), 8.0, np.float32)
    truth[0, :] = np.nan
    xy = np.array([[5, 5], [6, 5], [7, 5], [8, 5], [9, 0]], np.float32)
    disparity = np.array([8.2, 8.7, 9.5, 12.0, 8.0], np.float32)
    result = matching_accuracy(xy, disparity, truth)
    assert result.count == 5 and result.judged == 4
    assert result.within[0.5] == pytest.approx(0.25)
    assert result.within[1.0] == pytest.approx(0.5)
    assert result.within[2.0] == pytest.approx(0.75)


def test_matching_accuracy_sky_counts_as_wrong_and_empty_is_nan():
    truth = np.zeros((4, 4), np.float32)        # sky: disparity 0
    result = matching_accuracy(np.array([[1.0, 1.0]]), np.array([3.0]), truth)
    assert result.within[1.0] == 0.0
    empty = matching_accuracy(np.zeros((0, 2)), np.zeros(0), truth)
    assert empty.count == 0 and math.isnan(empty.within[1.0])
    with pytest.raises(EvaluationError, match='one disparity per left point'):
        matching_accuracy(np.zeros((2, 2)), np.zeros(3), truth)


def test_depth_accuracy_known_answer():
    truth = np.array([2.0, 5.0, 9.0, 12.0, np.nan])
    depth = np.array([2.03, 5.2, 9.1, 12.0, 3.0])
    share, counted = depth_accuracy(depth, truth)
    # 12 m is beyond 10 m and NaN is unknown: three counted, two within 2 %.
    assert counted == 3 and share == pytest.approx(2 / 3)
    share, counted = depth_accuracy(depth, truth, tolerance=0.05, max_depth_m=20.0)
    assert counted == 4 and share == pytest.approx(1.0)
    assert math.isnan(depth_accuracy(np.zeros(0), np.zeros(0))[0])


def test_dense_errors_known_answer():
    truth = np.full((4, 5), 10.0)
    truth[0, 0] = np.nan                      # no ground truth: left out
    disparity = np.full((4, 5), 10.2)
    disparity[1, :] = np.nan                  # 5 unknown pixels
    disparity[2, 0] = 11.5                    # off by 1.5 px
    disparity[2, 1] = 13.0                    # off by 3 px
    result = dense_errors(disparity, truth)
    assert result.pixels == 19
    assert result.density == pytest.approx(14 / 19)
    assert result.bad_1px == pytest.approx(2 / 14)
    assert result.bad_2px == pytest.approx(1 / 14)
    assert result.median_relative_depth_error == pytest.approx(1 - 10 / 10.2)
    region = np.zeros((4, 5), bool)
    region[3] = True
    only = dense_errors(disparity, truth, region)
    assert only.pixels == 5 and only.density == 1.0 and only.bad_1px == 0.0
    with pytest.raises(EvaluationError):
        dense_errors(disparity, truth[:3])


def test_point_errors_dense_then_matches():
    depth_map = np.full((20, 20), np.nan)
    depth_map[5, 5] = 4.2
    points = [(5, 5, 4.0), (12, 12, 6.0), (0, 19, 3.0)]
    match_xy = np.array([[13.0, 12.0], [12.0, 14.0], [30.0, 30.0]])
    match_depth = np.array([6.3, 6.1, 1.0])
    rows = point_errors(points, depth_map, match_xy, match_depth)
    assert rows[0].source == 'dense' and rows[0].error_percent == pytest.approx(5.0)
    assert rows[1].source == 'matches' and rows[1].recovered_m == pytest.approx(6.2)
    assert rows[2].source == 'none' and math.isnan(rows[2].error_percent)


def test_block_uniformity_known_answers():
    # One point per block: perfectly even.
    centres = [(64 + 128 * c, 48 + 96 * r) for r in range(5) for c in range(5)]
    percent, counts = block_uniformity(np.array(centres), width=640, height=480)
    assert percent == pytest.approx(100.0) and counts.sum() == 25
    # Everything in one block: 1 - (|T - T/k| + (k - 1) T/k) / T = 2/k - 1 = -92 %.
    percent, counts = block_uniformity(np.array([[10, 10]] * 50), width=640, height=480)
    assert percent == pytest.approx(100 * (2 / 25 - 1))
    assert counts[0, 0] == 50
    assert math.isnan(block_uniformity(np.zeros((0, 2)), width=640, height=480)[0])


def test_error_by_distance_bins():
    truth = np.array([1.5, 1.8, 3.0, 3.5, 30.0])
    depth = np.array([1.5, 1.89, 3.3, 3.5, 33.0])
    bins = error_by_distance(truth, depth, (1.0, 2.0, 4.0, 8.0))
    assert [b.count for b in bins] == [2, 2, 0]
    assert bins[0].median_percent == pytest.approx(2.5)
    assert bins[1].median_percent == pytest.approx(5.0)
    assert math.isnan(bins[2].median_percent)


def test_both_views_known_answer():
    depth = np.full((2, 10), 4.0)
    disparity = np.full((2, 10), 3.0)
    right_depth = np.full((2, 10), 4.0)
    right_depth[1, 4] = 2.0          # something nearer hides the point of left pixel (1, 7)
    depth[0, 9] = np.nan
    disparity[0, 9] = np.nan
    visible = both_views(depth, disparity, right_depth, margin_px=1)
    # Left x - 3 must be in [1, 8]: x in [4, 9] (x = 9 of row 0 has no surface).
    assert visible[0].tolist() == [False] * 4 + [True] * 5 + [False]
    assert visible[1].tolist() == [False] * 4 + [True] * 3 + [False] + [True] * 2


def test_a_corner_on_an_outline_is_right_with_a_pixel_of_position_not_strictly():
    # A post (disparity 10) against the sky (0): a corner of its outline matched at 10 but
    # located on the sky's last pixel beside it is wrong by the strict rule and right with 1 px
    # of position; a match at 5 on the post and one at 7 on the sky are wrong by both.
    from types import SimpleNamespace

    from farm_stereo_depth.evaluation.runner import _sparse_regions

    truth = np.zeros((40, 60), np.float32)
    truth[:, 30:36] = 10.0
    scene = SimpleNamespace(depth_gt_m=np.ones((40, 60), np.float32),
                            occlusion_mask=np.zeros((40, 60), bool),
                            disparity_any_px=truth, obstacle_ids=np.full((40, 60), -1))
    xy = np.array([[29.0, 20.0], [33.0, 20.0], [33.0, 10.0], [10.0, 10.0]], np.float32)
    disparity = np.array([10.0, 10.0, 5.0, 7.0], np.float32)
    regions = _sparse_regions(scene, xy, disparity, np.zeros((40, 60), bool))
    assert regions.placed_within_1px == pytest.approx(0.5)  # the corner and the post's match
    from farm_stereo_depth.evaluation.metrics import matching_accuracy
    strict = matching_accuracy(xy, disparity, truth)
    assert strict.within[1.0] == pytest.approx(0.25)  # only the match on the post

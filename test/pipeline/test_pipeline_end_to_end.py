"""The whole pipeline on rendered pairs with exact ground truth."""

import numpy as np
import pytest

from farm_stereo_depth.pipeline import (
    METHODS,
    ImageError,
    ParameterError,
    PipelineParams,
    StereoPipeline,
    compute_depth,
)


def _truth_at(pair, xy):
    return pair.disparity_px[np.rint(xy[:, 1]).astype(int), np.rint(xy[:, 0]).astype(int)]


def test_improved_is_accurate_on_a_slanted_plane_with_camera_differences(plane_pair):
    pair = plane_pair(a=40.0, b=0.02, c=0.03, gain=1.045, offset=2.5, noise_sigma=1.5)
    result = compute_depth(pair.left, pair.right, pair.calibration)
    m = result.matches
    truth = _truth_at(pair, m.left_xy)
    assert m.count >= 1500
    within_1px = np.abs(m.disparity_px - truth) <= 1.0
    assert within_1px.mean() >= 0.98
    true_depth = pair.calibration.focal_baseline_px_m / truth
    assert np.all(np.abs(m.depth_m - true_depth) <= 0.02 * true_depth)
    # The dense map agrees with the plane where it is known.
    known = np.isfinite(result.disparity_px)
    assert known.mean() > 0.3
    assert np.mean(np.abs(result.disparity_px[known] - pair.disparity_px[known]) > 1.0) < 0.01


def test_result_has_everything_the_interface_promises(plane_pair):
    pair = plane_pair()
    result = compute_depth(pair.left, pair.right, pair.calibration)
    m = result.matches
    assert result.image_size == (640, 480)
    assert result.left_points.dtype == np.int32 and result.left_points.shape[1] == 2
    assert result.right_points.shape[0] > 0
    for array in (m.disparity_px, m.depth_m, m.confidence, m.cost):
        assert array.shape == (m.count,) and array.dtype == np.float32
    assert m.points_m.shape == (m.count, 3)
    assert np.all((m.confidence >= 0) & (m.confidence <= 1))
    assert np.allclose(m.left_xy[:, 0] - m.right_xy[:, 0], m.disparity_px, atol=1e-4)
    assert result.depth_m.shape == (480, 640) and result.depth_m.dtype == np.float32
    assert result.uniformity_left.block_counts.shape == (5, 5)
    assert 0 < result.uniformity_left.percent <= 100
    assert 0 < result.energy_kept_ratio <= 1
    stages = ('mean_image', 'features', 'uniformity', 'descriptor', 'matching', 'energy_filter',
              'triangulation', 'dense_map', 'total')
    assert all(stage in result.timings_ms for stage in stages)


@pytest.mark.parametrize('method', METHODS)
def test_every_method_runs_and_mostly_finds_the_plane(plane_pair, method):
    pair = plane_pair(gain=1.03, offset=2.0)
    result = compute_depth(pair.left, pair.right, pair.calibration, PipelineParams(method=method))
    m = result.matches
    assert result.method == method
    assert m.count > 200
    accuracy = np.mean(np.abs(m.disparity_px - _truth_at(pair, m.left_xy)) <= 1.0)
    assert accuracy > 0.75


def test_improved_beats_the_paper_method(plane_pair):
    pair = plane_pair(gain=1.045, offset=3.0, noise_sigma=2.0)

    def accuracy(method):
        m = compute_depth(pair.left, pair.right, pair.calibration,
                          PipelineParams(method=method)).matches
        return np.mean(np.abs(m.disparity_px - _truth_at(pair, m.left_xy)) <= 1.0)

    assert accuracy('improved') > accuracy('paper') + 0.05


def test_mono_images_work(plane_pair):
    pair = plane_pair()
    left, right = pair.left.mean(axis=2).astype(np.uint8), pair.right.mean(axis=2).astype(np.uint8)
    result = compute_depth(left, right, pair.calibration)
    assert result.matches.count > 1000


def test_a_pipeline_keeps_its_canny_threshold_between_frames(plane_pair):
    pair = plane_pair()
    pipe = StereoPipeline()
    first = pipe.process(pair.left, pair.right, pair.calibration)
    second = pipe.process(pair.left, pair.right, pair.calibration)
    assert second.canny_high_threshold == pytest.approx(first.canny_high_threshold)


def test_bad_pairs_are_refused(plane_pair):
    pair = plane_pair()
    with pytest.raises(ImageError, match='differ in size'):
        compute_depth(pair.left, pair.right[:-1], pair.calibration)
    with pytest.raises(ImageError, match='uint8'):
        compute_depth(pair.left.astype(np.float32), pair.right, pair.calibration)
    with pytest.raises(ImageError, match='too small'):
        compute_depth(pair.left[:8, :8], pair.right[:8, :8], pair.calibration)
    with pytest.raises(ParameterError, match='depth range'):
        compute_depth(pair.left, pair.right, pair.calibration,
                      PipelineParams(min_depth_m=100.0, max_depth_m=200.0))


def test_a_blank_pair_gives_no_match_and_no_crash(plane_pair):
    pair = plane_pair()
    blank = np.full_like(pair.left, 128)
    result = compute_depth(blank, blank, pair.calibration)
    assert result.matches.count == 0
    assert np.isnan(result.depth_m).all()

"""The check of each obstacle against the images: ground stood up by the depth is dismissed."""

import math

import numpy as np
import pytest
import scipy.ndimage as ndi

from farm_stereo_depth.road import (
    RoadEstimator,
    RoadInputError,
    RoadParameterError,
    RoadParams,
    estimate_road,
)
from farm_stereo_depth.road.evidence import (
    FaceEvidence,
    ground_disparity,
    texture_image,
)
from farm_stereo_depth.synthetic import ObstacleSpec, SceneSpec, render_scene

from .conftest import CALIBRATION, Road, depth_map


@pytest.fixture(scope='module')
def farm_scene():
    return render_scene(SceneSpec(road='straight', weather='cloudy', seed=7))


@pytest.fixture(scope='module')
def obstacle_scene():
    return render_scene(SceneSpec(road='straight', weather='cloudy', seed=4, obstacles=5))


def _stand_up(depth, near_m, far_m):
    """Put the ground between near_m and far_m in the middle of the view at near_m: a wall."""
    depth = depth.copy()
    middle = slice(depth.shape[1] // 2 - 60, depth.shape[1] // 2 + 60)
    patch = depth[:, middle]
    patch[(patch > near_m) & (patch < far_m)] = near_m
    depth[:, middle] = patch
    return depth


def test_ground_stood_up_by_a_wrong_depth_is_dismissed_by_the_images(farm_scene):
    depth = _stand_up(farm_scene.depth_gt_m, 11.0, 17.0)
    blind = RoadEstimator().update(depth, farm_scene.calibration)
    assert len(blind.obstacles) == 1  # the depth alone sees a face 11 m ahead
    assert blind.obstacles[0].distance_m == pytest.approx(11.0, abs=0.5)
    checked = RoadEstimator().update(depth, farm_scene.calibration,
                                     images=(farm_scene.left, farm_scene.right))
    assert checked.obstacles == () and checked.dismissed == 1
    assert checked.obstacle_points.pixel_xy.shape == (0, 2)
    assert 'evidence' in checked.timings_ms
    # Off, the check leaves the face; on the exact depth there is nothing to dismiss.
    off = RoadEstimator(RoadParams(obstacle_image_check=False)).update(
        depth, farm_scene.calibration, images=(farm_scene.left, farm_scene.right))
    assert len(off.obstacles) == 1 and off.dismissed == 0
    exact = RoadEstimator().update(farm_scene.depth_gt_m, farm_scene.calibration,
                                   images=(farm_scene.left, farm_scene.right))
    assert exact.obstacles == () and exact.dismissed == 0


def test_real_obstacles_stand_the_check_and_are_numbered_afresh(obstacle_scene):
    scene = obstacle_scene
    blind = RoadEstimator().update(scene.depth_gt_m, scene.calibration)
    assert len(blind.obstacles) >= 3
    whole = RoadParams(obstacle_side_check=False)
    checked = RoadEstimator(whole).update(scene.depth_gt_m, scene.calibration,
                                          images=(scene.left, scene.right))
    assert checked.dismissed == 0
    assert [o.forward_m for o in checked.obstacles] == [o.forward_m for o in blind.obstacles]
    # Peeling their sides keeps every one of them where it stands.
    peeled = RoadEstimator().update(scene.depth_gt_m, scene.calibration,
                                    images=(scene.left, scene.right))
    assert len(peeled.obstacles) == len(blind.obstacles)
    for a, b in zip(peeled.obstacles, blind.obstacles, strict=True):
        assert math.hypot(a.forward_m - b.forward_m, a.left_m - b.left_m) < 0.25
    # Grey images are as good as RGB (the bag tools pass grey).
    grey = RoadEstimator(whole).update(
        scene.depth_gt_m, scene.calibration,
        images=tuple(np.asarray(img.mean(axis=2), np.uint8) for img in (scene.left, scene.right)))
    assert len(grey.obstacles) == len(blind.obstacles)
    # With a wall of ground among them, the wall goes and the others keep ids 1, 2, ...
    depth = _stand_up(scene.depth_gt_m, 11.0, 17.0)
    walled = RoadEstimator().update(depth, scene.calibration, images=(scene.left, scene.right))
    ids = [o.id for o in walled.obstacles]
    assert ids == list(range(1, len(ids) + 1))
    assert set(np.unique(walled.obstacle_points.obstacle_id)) <= set(ids)


def test_the_ground_hypothesis_is_the_road_itself_on_a_known_plane():
    road = Road(height_m=1.3, pitch_deg=12.0, roll_deg=2.0)
    depth = depth_map(road)
    result = estimate_road(depth, CALIBRATION)
    origin, rotation = result.frame_pose.frame()
    v, u = np.nonzero(np.isfinite(depth) & (depth < 30.0))
    pick = slice(None, None, 97)
    u, v = u[pick], v[pick]
    levels = np.array([0.0, 0.5])
    flat = (np.array([5.0, 15.0]), np.array([np.nan, np.nan]))  # no profile: the plane
    disparity = ground_disparity(CALIBRATION, origin, rotation, flat, u, v, levels)
    truth = CALIBRATION.focal_baseline_px_m / depth[v, u]
    np.testing.assert_allclose(disparity[0], truth, rtol=2e-3)
    assert (disparity[1] > disparity[0]).all()  # a raised ground is nearer


@pytest.mark.parametrize('grade_deg', [4.0, 8.0])
def test_the_ground_hypothesis_follows_a_ramp_to_the_end_of_its_profile(grade_deg):
    # Far up a ramp the rays graze the rising road: each must still meet it where it is (cut
    # segment by segment), not where an iteration from the plane would run off to.
    road = Road(height_m=1.3, pitch_deg=8.0, knee_m=8.0, grade_deg=grade_deg)
    depth = depth_map(road, max_m=40.0)
    plane = estimate_road(depth_map(Road(height_m=1.3, pitch_deg=8.0)), CALIBRATION)
    origin, rotation = plane.frame_pose.frame()
    centres = np.arange(0.0, 21.0)  # the knee is one of them: the profile is exact
    profile = (centres, road.ramp(centres))
    v, u = np.nonzero(np.isfinite(depth))
    forward = (np.stack([(u - CALIBRATION.cx_px) / CALIBRATION.fx_px * depth[v, u],
                         (v - CALIBRATION.cy_px) / CALIBRATION.fy_px * depth[v, u],
                         depth[v, u]], 1) - origin) @ rotation[:, 0]
    ahead = forward < 20.0
    u, v = u[ahead][::53], v[ahead][::53]
    assert forward[ahead].max() > 19.0
    disparity = ground_disparity(CALIBRATION, origin, rotation, profile, u, v,
                                 np.array([0.0, 0.3]))
    np.testing.assert_allclose(disparity[0], CALIBRATION.focal_baseline_px_m / depth[v, u],
                               rtol=1e-6)
    assert (disparity[1] > disparity[0]).all()  # a raised ramp is nearer
    # A level above the camera is met by no ray; rays above the far end meet the level
    # profile beyond it, or nothing.
    assert np.isnan(ground_disparity(CALIBRATION, origin, rotation, profile, u, v,
                                     np.array([5.0]))).all()


def test_the_profile_goes_on_at_its_fitted_grade_past_its_last_bin():
    from farm_stereo_depth.road.evidence import profile_ahead

    centres = np.arange(0.5, 20.0)
    levels = np.where(centres < 18.0, 0.1 * np.maximum(centres - 8.0, 0.0), np.nan)
    distance, height = profile_ahead((centres, levels), 0.1, reach_m=20.0)
    assert distance[-1] == pytest.approx(37.5) and height[-1] == pytest.approx(0.95 + 2.0)
    assert np.array_equal(distance[:-1], centres[:18])  # the unseen bins after the last go
    np.testing.assert_array_equal(height[:-1], levels[:18])
    unseen = np.full_like(centres, np.nan)  # no profile: the plane, unchanged
    assert np.isnan(profile_ahead((centres, unseen), 0.1, reach_m=20.0)[1]).all()


@pytest.mark.parametrize('forward_m', [9.0, 12.0])
def test_a_post_the_depth_spreads_over_the_plain_background_is_peeled_back(forward_m):
    # A dense map spreads a thin face over a plain background beside it: here 10 px either
    # side of a fence post 11 cm wide, against the hazy field behind it. The images match those
    # columns no better at the post's disparity than farther away, so they are peeled.
    post = ObstacleSpec('fence_post', forward_m=forward_m, lateral_m=2.5, height_m=1.3)
    scene = render_scene(SceneSpec(road='straight', weather='cloudy', seed=3,
                                   placed_obstacles=(post,)))
    truth = scene.obstacles[0]
    on_post = scene.obstacle_ids == 0
    depth = scene.depth_gt_m.copy()
    post_m = float(np.nanmedian(depth[on_post]))
    beside = ndi.binary_dilation(on_post, np.ones((1, 21), bool)) & ~on_post & (
        depth > post_m + 1.0)
    depth[beside] = post_m
    images = (scene.left, scene.right)

    def found(params):
        result = RoadEstimator(params).update(depth, scene.calibration, images=images)
        assert len(result.obstacles) == 1
        points = result.obstacle_points
        stride = params.road_sample_stride_px  # the obstacle points stand for stride^2 pixels
        assert points.pixel_xy.shape[0] * stride ** 2 == result.obstacles[0].pixels
        return result.obstacles[0]

    wide = found(RoadParams(obstacle_side_check=False))
    assert wide.width_m > 3 * truth.width_m
    peeled = found(RoadParams())
    # What stays is the post and the columns its outline reaches in the high-passed images
    # (3 sigma, 6 px) rounded to the groups of 4 columns: at most 0.2 m more.
    assert truth.width_m <= peeled.width_m + 0.03 and peeled.width_m < truth.width_m + 0.2
    assert peeled.width_m < 0.6 * wide.width_m
    assert math.hypot(-peeled.left_m - truth.x_m, peeled.forward_m - truth.y_m) < 0.15
    # On the exact depth, the post keeps its width.
    exact = RoadEstimator().update(scene.depth_gt_m, scene.calibration, images=images)
    assert len(exact.obstacles) == 1
    assert exact.obstacles[0].width_m == pytest.approx(truth.width_m, abs=0.05)


def test_texture_is_the_high_pass_of_grey():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    texture = texture_image(image)
    assert texture.shape == (60, 80) and texture.dtype == np.float32
    assert abs(float(texture.mean())) < 2.0  # shading gone
    flat = texture_image(np.full((40, 40), 120, np.uint8))
    np.testing.assert_allclose(flat, 0.0, atol=1e-4)


def test_evidence_judgement():
    assert FaceEvidence(0.95, 0.94, 0.1, 500).is_ground(0.02)
    assert not FaceEvidence(0.95, 0.90, 0.1, 500).is_ground(0.02)
    assert not FaceEvidence(np.nan, np.nan, np.nan, 10).is_ground(0.02)  # too few: kept
    assert not FaceEvidence(0.9, np.nan, np.nan, 500).is_ground(0.02)  # no ground seen: kept


@pytest.mark.parametrize('changes', [{'obstacle_image_margin': -0.1},
                                     {'obstacle_image_margin': 3.0},
                                     {'obstacle_image_margin': 'small'},
                                     {'obstacle_image_check': 'yes'},
                                     {'obstacle_unconfirmed_margin': -1.0},
                                     {'obstacle_side_margin': -0.1},
                                     {'obstacle_side_margin': 2.5},
                                     {'obstacle_side_check': 'no'}])
def test_bad_image_check_parameters_are_refused(changes):
    with pytest.raises(RoadParameterError):
        RoadParams().with_changes(**changes)


def test_images_of_another_size_are_refused(farm_scene):
    small = farm_scene.left[::2, ::2]
    with pytest.raises(RoadInputError, match='the left image is'):
        RoadEstimator().update(farm_scene.depth_gt_m, farm_scene.calibration,
                               images=(small, farm_scene.right))


def test_an_obstacle_no_match_confirms_needs_the_stronger_word_of_the_images(obstacle_scene):
    # With the matches the depth was made from, an obstacle that none of them confirms must
    # beat the ground by obstacle_unconfirmed_margin; one that some confirm, by the margin.
    from farm_stereo_depth.road.evidence import confirming_matches

    scene = obstacle_scene
    images = (scene.left, scene.right)
    strict = RoadParams(obstacle_unconfirmed_margin=2.0)  # nothing unconfirmed can pass
    base = RoadEstimator().update(scene.depth_gt_m, scene.calibration, images=images)
    assert len(base.obstacles) >= 3
    none = (np.zeros((0, 2), np.float32), np.zeros(0, np.float32))
    unconfirmed = RoadEstimator(strict).update(scene.depth_gt_m, scene.calibration,
                                               images=images, matches=none)
    assert unconfirmed.obstacles == () and unconfirmed.dismissed == len(base.obstacles)
    # One exact match on each obstacle's first point confirms it.
    first = [base.obstacle_points.pixel_xy[base.obstacle_points.obstacle_id == o.id][0]
             for o in base.obstacles]
    xy = np.array(first, np.float32)
    depth = scene.depth_gt_m[xy[:, 1].astype(int), xy[:, 0].astype(int)]
    counts = confirming_matches((xy, depth), base.obstacle_points, scene.depth_gt_m,
                                scene.calibration, 2)
    assert list(counts[1:]) == [1] * len(base.obstacles)
    confirmed = RoadEstimator(strict).update(scene.depth_gt_m, scene.calibration,
                                             images=images, matches=(xy, depth))
    assert len(confirmed.obstacles) == len(base.obstacles) and confirmed.dismissed == 0
    # A match whose depth disagrees with the map by more than a pixel confirms nothing.
    wrong = RoadEstimator(strict).update(scene.depth_gt_m, scene.calibration, images=images,
                                         matches=(xy, depth * 1.5))
    assert wrong.obstacles == ()


@pytest.mark.parametrize('matches', [
    (np.zeros((5, 2), np.float32), np.zeros(4, np.float32)),
    (np.zeros((5, 3), np.float32), np.zeros(5, np.float32)),
    (np.zeros(10, np.float32), np.zeros(5, np.float32))])
def test_matches_whose_points_and_depths_disagree_are_refused(farm_scene, matches):
    with pytest.raises(RoadInputError, match='the matches need left points'):
        RoadEstimator().update(farm_scene.depth_gt_m, farm_scene.calibration,
                               images=(farm_scene.left, farm_scene.right), matches=matches)

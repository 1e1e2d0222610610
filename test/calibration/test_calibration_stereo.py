"""Calibrating rendered chessboard views of a known, distorted pair back to that pair."""

import numpy as np
import pytest

from farm_stereo_depth.calibration import (
    Chessboard,
    RigCalibrationError,
    ViewPair,
    calibrate_rig,
    calibrate_stereo,
    detect_chessboard,
)
from farm_stereo_depth.calibration.render import (
    default_rig,
    random_board_poses,
    render_stereo_views,
    true_corners,
)
from farm_stereo_depth.rectify import StereoRectifier, rectify_points

BOARD = Chessboard(cols=9, rows=6, square_m=0.03)
CALIBRATION_VIEWS = 12
HELD_OUT_VIEWS = 3


@pytest.fixture(scope='module')
def scene():
    rig = default_rig()
    poses = random_board_poses(rig, BOARD, CALIBRATION_VIEWS + HELD_OUT_VIEWS, seed=3)
    views = render_stereo_views(rig, BOARD, poses, seed=3)
    pairs = [ViewPair(f'view{i:02d}', left, right) for i, (left, right) in enumerate(views)]
    return rig, poses, pairs


@pytest.fixture(scope='module')
def calibrated(scene):
    _, _, pairs = scene
    return calibrate_rig(pairs[:CALIBRATION_VIEWS], BOARD)


def test_corners_are_found_where_the_rig_projects_them(scene):
    rig, poses, pairs = scene
    errors = []
    for pose, pair in zip(poses, pairs, strict=True):
        left_true, right_true = true_corners(rig, BOARD, pose)
        for image, truth in ((pair.left, left_true), (pair.right, right_true)):
            found = detect_chessboard(image, BOARD)
            assert found is not None
            errors.append(np.linalg.norm(found - truth, axis=1))
    errors = np.concatenate(errors)
    assert np.sqrt(np.mean(errors ** 2)) < 0.15
    assert errors.max() < 0.6


def test_focal_lengths_and_baseline_within_one_percent(scene, calibrated):
    rig, _, _ = scene
    calibration = calibrated.calibration
    assert calibration.view_count == CALIBRATION_VIEWS
    for model, truth in ((calibration.left, rig.left), (calibration.right, rig.right)):
        for i in (0, 1):
            estimate = model.camera_matrix[i, i]
            assert estimate == pytest.approx(truth.camera_matrix[i, i], rel=0.01)
        # The principal point too, within a few pixels.
        assert np.abs(model.camera_matrix[:2, 2] - truth.camera_matrix[:2, 2]).max() < 4.0
    assert calibration.baseline_m == pytest.approx(rig.baseline_m, rel=0.01)
    assert calibration.right.baseline_m == pytest.approx(rig.baseline_m, rel=0.01)
    assert calibration.rms_px < 0.3
    assert calibration.left.distortion_model == 'plumb_bob'
    assert calibration.left.distortion[0] == pytest.approx(rig.left.distortion[0], abs=0.03)


def test_rotation_between_cameras_is_recovered(scene, calibrated):
    rig, _, _ = scene
    calibration = calibrated.calibration
    delta = calibration.rotation @ rig.rotation.T
    angle_deg = np.degrees(np.arccos(np.clip((np.trace(delta) - 1.0) / 2.0, -1.0, 1.0)))
    assert angle_deg < 0.1


def test_rectified_rows_agree_on_views_not_used_to_calibrate(scene, calibrated):
    rig, poses, _ = scene
    calibration = calibrated.calibration
    for pose in poses[CALIBRATION_VIEWS:]:
        left_true, right_true = true_corners(rig, BOARD, pose)
        left_rect = rectify_points(left_true, calibration.left)
        right_rect = rectify_points(right_true, calibration.right)
        assert np.abs(left_rect[:, 1] - right_rect[:, 1]).max() < 0.5
        # A parallel rig: every corner lies right of its match by a positive disparity.
        assert np.all(left_rect[:, 0] - right_rect[:, 0] > 0.0)


def test_rectified_images_show_the_corners_on_the_same_rows(scene, calibrated):
    _, _, pairs = scene
    calibration = calibrated.calibration
    rectifier = StereoRectifier()
    for pair in pairs[CALIBRATION_VIEWS:]:
        left, right, geometry = rectifier.rectify_pair(pair.left, pair.right, calibration.left,
                                                       calibration.right)
        found_left = detect_chessboard(left, BOARD)
        found_right = detect_chessboard(right, BOARD)
        assert found_left is not None and found_right is not None
        assert np.abs(found_left[:, 1] - found_right[:, 1]).max() < 0.5
        assert geometry.baseline_m == pytest.approx(calibration.baseline_m, rel=1e-6)
    assert rectifier.left.build_count == 1 and rectifier.right.build_count == 1


def test_self_check_of_the_rectified_rows_is_reported(calibrated):
    calibration = calibrated.calibration
    assert 0.0 < calibration.rectified_row_error_px < 0.2
    assert calibration.rectified_row_error_max_px < 0.6
    assert calibration.view_rms_px.shape == (CALIBRATION_VIEWS, 2)


def test_pairs_without_the_board_are_set_aside(scene):
    _, _, pairs = scene
    blank = np.full_like(pairs[0].left, 128)
    mixed = [*pairs[:8], ViewPair('blank', blank, blank), ViewPair('half', pairs[8].left, blank)]
    rig = calibrate_rig(mixed, BOARD)
    assert rig.calibration.view_count == 8
    assert {d.name: d.problem for d in rig.rejected} == {
        'blank': 'board not found in the left and right image',
        'half': 'board not found in the right image',
    }


def test_too_few_views_is_refused(scene):
    _, _, pairs = scene
    with pytest.raises(RigCalibrationError, match='too few usable views.*3 of 3'):
        calibrate_rig(pairs[:3], BOARD)


def test_a_board_never_found_is_named(scene):
    _, _, pairs = scene
    with pytest.raises(RigCalibrationError, match='5x4 board was not found in any of the 2'):
        calibrate_rig(pairs[:2], Chessboard(5, 4, 0.03))


def test_mismatched_view_counts_and_corner_counts_are_refused(scene):
    _, _, pairs = scene
    corners = [detect_chessboard(p.left, BOARD) for p in pairs[:6]]
    with pytest.raises(RigCalibrationError, match='as many views'):
        calibrate_stereo(corners, corners[:5], BOARD, (640, 480))
    with pytest.raises(RigCalibrationError, match='has 53 corners'):
        calibrate_stereo([c[:-1] for c in corners], corners, BOARD, (640, 480))
    with pytest.raises(RigCalibrationError, match='alpha'):
        calibrate_stereo(corners, corners, BOARD, (640, 480), alpha=2.0)


def test_swapped_cameras_are_refused(scene):
    _, _, pairs = scene
    swapped = [ViewPair(p.name, p.right, p.left) for p in pairs[:CALIBRATION_VIEWS]]
    with pytest.raises(RigCalibrationError, match='swapped'):
        calibrate_rig(swapped, BOARD)

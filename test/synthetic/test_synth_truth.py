"""The ground truth is exact: the right image warped by it gives the left image back."""

import cv2
import numpy as np
import pytest

from farm_stereo_depth.synthetic import StereoScene


def _warp(scene: StereoScene, shift_px: float = 0.0):
    """Right image (and right depth) resampled at x - d + shift on every left pixel."""
    disparity = scene.disparity_gt_px
    height, width = disparity.shape
    xs = np.arange(width, dtype=np.float32)[None, :] - disparity + np.float32(shift_px)
    xs = np.nan_to_num(xs, nan=-100.0).astype(np.float32)
    ys = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, axis=1)
    right = scene.right.astype(np.float32)
    warped = cv2.remap(right, xs, ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_CONSTANT)
    depth = cv2.remap(scene.right_depth_gt_m, xs, ys, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return warped, depth, xs


def _visible(scene: StereoScene, right_depth, xs):
    """Left pixels with a surface that the right camera sees too (not occluded, in frame)."""
    depth = scene.depth_gt_m
    with np.errstate(invalid='ignore'):
        return (np.isfinite(depth) & (xs > 3) & (xs < depth.shape[1] - 4)
                & (np.abs(right_depth - depth) < 0.02 * depth))


def _residual(scene: StereoScene, shift_px: float = 0.0) -> float:
    warped, right_depth, xs = _warp(scene, 0.0)
    visible = _visible(scene, right_depth, xs)
    if shift_px:
        warped, _, _ = _warp(scene, shift_px)
    error = np.abs(warped - scene.left.astype(np.float32)).mean(axis=2)
    return float(error[visible].mean())


@pytest.mark.parametrize('index', [0, 1, 2])
def test_right_warped_by_truth_matches_left(clean_scenes, index):
    scene = clean_scenes[index]
    residual = _residual(scene)
    assert residual < 1.0, f'{scene.spec.label()}: mean residual {residual:.3f} grey levels'


@pytest.mark.parametrize('index', [0, 1, 2])
def test_one_pixel_shift_is_clearly_worse(clean_scenes, index):
    scene = clean_scenes[index]
    exact = _residual(scene)
    for shift in (-1.0, 1.0):
        shifted = _residual(scene, shift)
        assert shifted > 2.5 * exact and shifted > 1.5, (
            f'{scene.spec.label()}: shift {shift} px gives {shifted:.2f}, exact {exact:.2f}')


@pytest.mark.parametrize('index', [0, 1, 2])
def test_right_depth_agrees_with_left(clean_scenes, index):
    scene = clean_scenes[index]
    _, right_depth, xs = _warp(scene)
    depth = scene.depth_gt_m
    inside = np.isfinite(depth) & (xs > 3) & (xs < depth.shape[1] - 4)
    with np.errstate(invalid='ignore'):
        agree = np.abs(right_depth - depth) < 0.005 * depth
    # Pixels that disagree are the occluded ones (seen by the left camera only) and depth edges.
    assert agree[inside].mean() > 0.99
    assert _visible(scene, right_depth, xs)[inside].mean() > 0.99


def test_truth_is_consistent(clean_scenes):
    for scene in clean_scenes:
        depth, disparity = scene.depth_gt_m, scene.disparity_gt_px
        assert depth.shape == (480, 640) and depth.dtype == np.float32
        assert disparity.dtype == np.float32
        assert np.array_equal(np.isnan(depth), np.isnan(disparity))
        finite = np.isfinite(depth)
        np.testing.assert_allclose(disparity[finite] * depth[finite],
                                   scene.calibration.focal_baseline_px_m, rtol=1e-5)
        assert np.nanmax(depth) <= scene.spec.rig.max_range_m
        assert np.nanmin(depth) > 1.5
        # Beyond the range the surface is still there for judging matches; the sky is 0.
        assert np.all(scene.disparity_any_px[finite] == disparity[finite])
        assert np.all(scene.disparity_any_px[~finite] < 1.5)


def test_points_lie_on_the_ground(clean_scenes):
    """Back-projected ground-truth pixels are on the world's height field (known answer)."""
    from farm_stereo_depth.synthetic.world import World

    scene = clean_scenes[2]
    world = World(scene.spec)
    pose = scene.left_pose
    rig = scene.spec.rig
    ys, xs = np.nonzero(scene.road_mask)
    pick = np.linspace(0, ys.size - 1, 2000).astype(int)
    ys, xs = ys[pick], xs[pick]
    z = scene.depth_gt_m[ys, xs].astype(np.float64)
    camera = np.stack([(xs - rig.cx_px) / rig.fx_px * z, (ys - rig.cy_px) / rig.fy_px * z, z], 1)
    points = camera @ pose.rotation.T + pose.centre_m
    ground, _ = world.terrain.height(points[:, 0].astype(np.float32),
                                     points[:, 1].astype(np.float32))
    assert np.max(np.abs(points[:, 2] - ground)) < 0.003


def test_flat_geometry_known_answer(clean_scenes):
    """On the straight road, the centre column's depth follows the camera height and pitch."""
    scene = clean_scenes[0]
    rig = scene.spec.rig
    pitch = np.radians(rig.pitch_deg)
    row = 440
    angle = pitch + np.arctan((row - rig.cy_px) / rig.fy_px)
    # The ground under the rig is the ridge top, within the ridge height (<= 0.17 m).
    for ground_m in (0.0, 0.17):
        expected = (rig.height_m - ground_m) / np.sin(angle) * np.cos(angle - pitch)
        if ground_m == 0.0:
            high = expected
        else:
            low = expected
    depth = float(scene.depth_gt_m[row, 320])
    assert low * 0.99 < depth < high * 1.01

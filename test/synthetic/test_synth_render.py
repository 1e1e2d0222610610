"""Rendered pairs: shapes, determinism, sensor effects, weathers, marks and masks."""

import cv2
import numpy as np

from farm_stereo_depth.synthetic import SceneSpec, render_scene


def test_shapes_and_types(noisy_scene):
    scene = noisy_scene
    for image in (scene.left, scene.right):
        assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    for array in (scene.depth_gt_m, scene.disparity_gt_px, scene.right_depth_gt_m):
        assert array.shape == (480, 640) and array.dtype == np.float32
    assert scene.road_mask.dtype == bool and scene.road_mask.shape == (480, 640)
    assert scene.calibration.baseline_m == scene.spec.rig.baseline_m
    assert set(scene.timings_ms) >= {'raycast', 'shade', 'total'}


def test_deterministic_by_seed(noisy_scene):
    again = render_scene(noisy_scene.spec)
    assert np.array_equal(again.left, noisy_scene.left)
    assert np.array_equal(again.right, noisy_scene.right)
    assert np.array_equal(again.depth_gt_m, noisy_scene.depth_gt_m, equal_nan=True)


def test_other_seed_other_scene(clean_scenes):
    scene = clean_scenes[0]
    other = render_scene(scene.spec.with_changes(seed=scene.spec.seed + 100))
    assert np.mean(np.abs(other.left.astype(float) - scene.left)) > 5.0


def test_sensor_gain_offset_and_noise(noisy_scene):
    scene = render_scene(noisy_scene.spec.with_changes(noise=False))
    left_noise = noisy_scene.left.astype(float) - scene.left
    assert 0.5 < np.std(left_noise) < 8.0
    # The right camera has a few percent more (or less) gain than the left; the blur takes
    # the same share of contrast from both, so the ratio of the two fits is the gain.
    slopes = []
    for clean, noisy in ((scene.left, noisy_scene.left), (scene.right, noisy_scene.right)):
        slopes.append(np.polyfit(clean.astype(float).ravel()[::7],
                                 noisy.astype(float).ravel()[::7], 1)[0])
    assert 0.02 < abs(slopes[1] / slopes[0] - 1.0) < 0.06
    assert not np.array_equal(noisy_scene.left, scene.left)


def test_sky_and_horizon(noisy_scene, watery_scene):
    # Trees close the view: the upper image is not sky.
    trees = noisy_scene
    top = trees.disparity_any_px[40:80]
    assert np.mean(top > 0) > 0.5
    # An open field: sky at the top, no ground truth there.
    open_field = watery_scene
    assert np.all(np.isnan(open_field.depth_gt_m[:20]))
    assert np.all(open_field.disparity_any_px[:20] == 0.0)


def test_road_mask_and_marked_points(clean_scenes):
    for scene in clean_scenes:
        assert 0.2 < scene.road_mask.mean() < 0.9
        points = scene.marked_points
        assert len(points) == 10
        depths = [p.depth_m for p in points]
        assert depths == sorted(depths)
        assert 1.0 <= depths[0] < 3.0 and 8.0 < depths[-1] <= 10.5
        for p in points:
            assert scene.road_mask[p.y_px, p.x_px]
            assert scene.depth_gt_m[p.y_px, p.x_px] == np.float32(p.depth_m)


def test_weather_contrast(clean_scenes):
    """Cloudy light is flat: the road's texture has less contrast than in the sun."""
    sunny = render_scene(SceneSpec(road='straight', weather='sunny', seed=9, noise=False))
    cloudy = render_scene(SceneSpec(road='straight', weather='cloudy', seed=9, noise=False))
    region = sunny.road_mask & cloudy.road_mask
    assert np.std(cloudy.left[region]) < 0.8 * np.std(sunny.left[region])


def test_puddles_are_dark_and_differ_between_views(watery_scene):
    scene = watery_scene
    puddles = scene.puddle_mask
    assert puddles.sum() > 500
    road = scene.road_mask & ~puddles
    grey = scene.left.mean(axis=2)
    # Near puddles (within 10 m) are darker than the road around them.
    near = puddles & (scene.depth_gt_m < 10)
    assert grey[near].mean() < grey[road & (scene.depth_gt_m < 10)].mean()
    # Their brightness differs a little between the views (the sky they mirror differs),
    # clearly more than the dry road's does, which matches to the rounding of grey levels.
    height, width = puddles.shape
    xs = np.arange(width, dtype=np.float32)[None, :] - scene.disparity_gt_px
    xs = np.nan_to_num(xs, nan=-100.0).astype(np.float32)
    ys = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, axis=1)
    warped = cv2.remap(scene.right.astype(np.float32), xs, ys, cv2.INTER_CUBIC)
    right_depth = cv2.remap(scene.right_depth_gt_m, xs, ys, cv2.INTER_NEAREST,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    with np.errstate(invalid='ignore'):
        visible = (xs > 3) & (np.abs(right_depth - scene.depth_gt_m) < 0.02 * scene.depth_gt_m)
    diff = np.abs(warped - scene.left).mean(axis=2)
    on_water = diff[visible & puddles].mean()
    dry = diff[visible & road].mean()
    assert on_water > 2.0 * dry and 0.8 < on_water < 6.0

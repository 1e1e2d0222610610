"""The road stage's compiled kernels against their numpy references, on the same inputs."""

import math

import numpy as np
import pytest

from farm_stereo_depth.pipeline import kernels
from farm_stereo_depth.road import RoadEstimator
import farm_stereo_depth.road.estimator as estimator_module
from farm_stereo_depth.road.grid import free_cells_numpy
from farm_stereo_depth.road.kernels import free_cells_kernel
from farm_stereo_depth.road.obstacles import point_pass, point_pass_numpy

from .conftest import CALIBRATION, Box, Road, depth_map, noisy

pytestmark = pytest.mark.skipif(not kernels.enabled(), reason='compiled kernels are off')

FIELDS = ('u_px', 'v_px', 'forward_m', 'left_m', 'height_m', 'cell', 'run', 'run_shifted',
          'run_top_m', 'run_bottom_m')


def _captured(monkeypatch, road, *, sigma_px=0.1):
    """Return the depth map and the PointPass that the estimator gives the point pass."""
    seen = {}
    original = estimator_module.point_pass

    def spy(depth, spec, *rest):
        seen['args'] = (depth, spec)
        return original(depth, spec, *rest)

    monkeypatch.setattr(estimator_module, 'point_pass', spy)
    depth = noisy(depth_map(road), sigma_px=sigma_px, holes=0.2, seed=5)
    RoadEstimator().update(depth, CALIBRATION)
    return seen['args']


@pytest.mark.parametrize('road', [
    Road(boxes=(Box(6.0, 0.0, 0.6, 0.6, 1.7), Box(12.0, 2.0, 1.0, 1.0, 0.8))),
    Road(knee_m=9.0, curve_m=4.0, grade_deg=6.0, roll_deg=2.0, boxes=(Box(15, -1, 1, 1, 1),)),
    Road(knee_m=7.0, curve_m=0.0, grade_deg=-3.0, ruts_m=0.06, ridge_m=0.2)])
def test_point_pass_is_the_reference_point_for_point(monkeypatch, road):
    depth, spec = _captured(monkeypatch, road)
    a = point_pass_numpy(np.ascontiguousarray(depth, np.float32), spec)
    b = point_pass(depth, spec)
    assert a.run_top_m.size > 5000  # the runs of every point
    assert (a.height_m > spec.min_kept_m).all()  # the points above half the height
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_free_cells_are_the_reference_cell_for_cell():
    depth = noisy(depth_map(Road(pitch_deg=11.0, roll_deg=1.0,
                                 boxes=(Box(8.0, 0.5, 1.0, 1.0, 1.0),))), sigma_px=0.1,
                  holes=0.2)
    p = math.radians(11.0)
    rotation = np.array([[0.0, -1.0, 0.0], [-math.sin(p), 0.0, -math.cos(p)],
                         [math.cos(p), 0.0, -math.sin(p)]])
    origin = np.array([0.0, 1.3 * math.cos(p), 1.3 * math.sin(p)])
    # A ramp's profile (level, grade before and after, knee, length) and a patch of obstacle.
    profile = (0.01, 0.0, 0.02, 9.0, 4.0)
    constants = np.array([CALIBRATION.fx_px, CALIBRATION.fy_px, CALIBRATION.cx_px,
                          CALIBRATION.cy_px, 0.25, 0.1, -10.0, *origin,
                          *rotation.T.reshape(-1), *profile])
    on_obstacle = np.zeros((depth.shape[0] // 2, depth.shape[1] // 2), np.bool_)
    on_obstacle[depth.shape[0] // 4:, : depth.shape[1] // 8] = True
    a = np.full((200, 200), -1, np.int8)
    b = a.copy()
    free_cells_numpy(np.ascontiguousarray(depth, np.float32), on_obstacle, 2, constants, a)
    free_cells_kernel(np.ascontiguousarray(depth, np.float32), on_obstacle, 2, constants, b)
    assert (a == 0).sum() > 5000
    assert np.array_equal(a, b)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_bin_levels_kernel_is_the_reference(monkeypatch, seed):
    import farm_stereo_depth.road.profile as profile

    rng = np.random.default_rng(seed)
    x = rng.uniform(1.0, 21.0, 8000)
    # A ramp from 8 m, noise, and some high points (an obstacle, crops) and low ones.
    z = 0.06 * np.maximum(x - 8.0, 0.0) + rng.normal(0.0, 0.02, x.size)
    z[:300] += rng.uniform(0.3, 1.5, 300)
    z[300:400] = np.nan
    args = dict(start_m=0.0, stop_m=20.0, bin_m=1.0, band_m=0.2)
    compiled = profile.bin_levels(x, z, **args)
    monkeypatch.setattr(profile.kernels, 'enabled', lambda: False)
    reference = profile.bin_levels(x, z, **args)
    assert (compiled.points > 0).sum() >= 18
    for a, b in zip(compiled, reference, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize(('road', 'profile'), [('curve', 'measured'), ('curve', 'plane'),
                                               ('ramp', 'measured')])
def test_face_scores_kernel_is_the_reference(monkeypatch, road, profile):
    # Every obstacle of an obstacle scene and a wall of ground, scored by the kernel and by
    # numpy: the same correlations (one pass of sums against two: to 1e-9); on a ramp, the
    # ground's rays cut the rising profile.
    from farm_stereo_depth.road import evidence
    from farm_stereo_depth.synthetic import SceneSpec, render_scene

    scene = render_scene(SceneSpec(road=road, weather='sunny', seed=11, obstacles=5))
    depth = scene.depth_gt_m.copy()
    middle = depth[:, 260:380]
    middle[(middle > 11.0) & (middle < 17.0)] = 11.0
    calls = []
    original = evidence._scores_compiled

    def both(pixels, calibration, origin, rotation, profile_m, levels):
        compiled = original(pixels, calibration, origin, rotation, profile_m, levels)
        reference = evidence.face_scores_numpy(pixels, calibration, origin, rotation,
                                               profile_m, levels)
        calls.append((compiled, reference))
        return compiled

    monkeypatch.setattr(evidence, '_scores_compiled', both)
    if profile == 'plane':  # no bin seen: the ground is the road plane
        from farm_stereo_depth.road import estimator
        monkeypatch.setattr(estimator, 'profile_ahead', lambda profile_m, grade, reach_m: (
            profile_m[0], np.full_like(profile_m[1], np.nan)))
    result = RoadEstimator().update(depth, scene.calibration, images=(scene.left, scene.right))
    assert len(calls) == len(result.obstacles) + result.dismissed >= 3
    for compiled, reference in calls:
        assert np.array_equal(np.isnan(compiled), np.isnan(reference))
        np.testing.assert_allclose(compiled, reference, rtol=1e-9, atol=1e-9, equal_nan=True)
        assert np.isfinite(reference).sum() > 5


def test_ground_cut_kernel_is_the_reference():
    # Rays of every direction of a 640x480 view cut with a ramp's profile (measured bins with
    # holes, a knee, a climb past the last bin) and the plane, at levels from below the road
    # to above the camera: the same depths, NaN where no cut, to 1e-9.
    from farm_stereo_depth.road import evidence
    from farm_stereo_depth.road.kernels import ground_cut_kernel

    rng = np.random.default_rng(5)
    u, v = rng.uniform(0, 640, 3000), rng.uniform(0, 480, 3000)
    pitch = np.radians(8.0)
    optical_in_road = np.array([[0.0, -np.sin(pitch), np.cos(pitch)], [-1.0, 0.0, 0.0],
                                [0.0, -np.cos(pitch), -np.sin(pitch)]])
    ray = np.stack([(u - 319.5) / 700.0, (v - 239.5) / 700.0, np.ones_like(u)], 1)
    along = np.ascontiguousarray(ray @ optical_in_road.T)
    base = np.array([0.0, 0.0, -1.3])  # the camera 1.3 m above the road frame's origin
    centres = np.arange(0.5, 20.0)
    levels_m = np.where(centres > 8.0, 0.08 * (centres - 8.0), 0.0) + rng.normal(0, 0.01, 20)
    levels_m[[2, 11, 17]] = np.nan
    profiles = [evidence.profile_ahead((centres, levels_m), 0.08, reach_m=20.0),
                (centres, np.full(20, np.nan))]
    levels = np.array([-0.2, 0.0, 0.35, 0.8, 2.0])
    for distance, height in profiles:
        reference = evidence.ground_cut_depth(along, base, (distance, height), levels)
        seen = np.isfinite(height)
        compiled = np.empty_like(reference)
        ground_cut_kernel(along, base, np.ascontiguousarray(distance[seen]),
                          np.ascontiguousarray(height[seen]), levels, compiled)
        assert np.array_equal(np.isnan(compiled), np.isnan(reference))
        np.testing.assert_allclose(compiled, reference, rtol=1e-9, equal_nan=True)
        assert 0.2 < np.isfinite(reference).mean() < 0.9  # rays above the road and below it


def test_shift_scores_kernel_is_the_reference(monkeypatch):
    # Every side group of every obstacle of an obstacle scene, scored by the kernel and by
    # numpy: the same correlations at the face and at each farther disparity (to 1e-9).
    from farm_stereo_depth.road import evidence
    from farm_stereo_depth.synthetic import SceneSpec, render_scene

    scene = render_scene(SceneSpec(road='curve', weather='cloudy', seed=12, obstacles=6))
    calls = []
    original = evidence._shift_scores_compiled

    def both(pixels, shifts):
        compiled = original(pixels, shifts)
        calls.append((compiled, evidence.shift_scores_numpy(pixels, shifts)))
        return compiled

    monkeypatch.setattr(evidence, '_shift_scores_compiled', both)
    result = RoadEstimator().update(scene.depth_gt_m, scene.calibration,
                                    images=(scene.left, scene.right))
    assert len(result.obstacles) >= 3 and len(calls) >= 2 * len(result.obstacles)
    for compiled, reference in calls:
        assert np.array_equal(np.isnan(compiled), np.isnan(reference))
        np.testing.assert_allclose(compiled, reference, rtol=1e-9, atol=1e-9, equal_nan=True)

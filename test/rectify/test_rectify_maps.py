"""Undistort-and-rectify maps and rectifiers, against known geometry."""

import cv2
import numpy as np
import pytest

from farm_stereo_depth.rectify import (
    CameraModel,
    Rectifier,
    RectifyError,
    StereoRectifier,
    build_rectify_maps,
    rectified_geometry,
    rectify_enabled,
    rectify_points,
)

K = np.array([[400.0, 0.0, 161.0], [0.0, 402.0, 118.5], [0.0, 0.0, 1.0]])
K_NEW = np.array([[390.0, 0.0, 160.0], [0.0, 390.0, 120.0], [0.0, 0.0, 1.0]])
D = np.array([-0.25, 0.07, 0.001, -0.0007, 0.0])
R_TILT, _ = cv2.Rodrigues(np.radians([1.5, -2.0, 0.8]))


def model(k=K, d=D, r=R_TILT, p_block=K_NEW, tx=0.0, size=(320, 240), name='cam',
          distortion_model='plumb_bob'):
    p = np.hstack([p_block, [[tx], [0.0], [0.0]]])
    return CameraModel(size[0], size[1], k, distortion_model, np.asarray(d), r, p, name)


def texture(seed=0, size=(240, 320)):
    rng = np.random.default_rng(seed)
    noise = rng.random((size[0] // 6, size[1] // 6)).astype(np.float32)
    return cv2.resize(noise * 255, (size[1], size[0]), interpolation=cv2.INTER_CUBIC).clip(
        0, 255).astype(np.uint8)


def float_maps(maps):
    map_x, map_y = cv2.convertMaps(maps.map1, maps.map2, cv2.CV_32FC1)
    return map_x, map_y


def test_maps_send_rectified_pixels_to_where_the_lens_shows_them():
    camera = model()
    map_x, map_y = float_maps(build_rectify_maps(camera))
    ys, xs = np.mgrid[0:240:17, 0:320:23].astype(np.float64)
    rect = np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)], axis=1)
    rays = rect @ np.linalg.inv(K_NEW).T @ R_TILT  # R^T applied to K_new^-1 p, row-wise
    raw, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    raw = raw.reshape(-1, 2)
    got = np.stack([map_x[ys.astype(int), xs.astype(int)].ravel(),
                    map_y[ys.astype(int), xs.astype(int)].ravel()], axis=1)
    inside = (raw[:, 0] > 0) & (raw[:, 0] < 319) & (raw[:, 1] > 0) & (raw[:, 1] < 239)
    # Fixed-point maps keep 1/32 px.
    assert np.abs(got[inside] - raw[inside]).max() < 1.0 / 32 + 1e-3


def test_rectify_points_inverts_the_maps():
    camera = model()
    map_x, map_y = float_maps(build_rectify_maps(camera))
    rect = np.array([[40.0, 30.0], [160.0, 120.0], [300.0, 200.0]])
    raw = np.stack([map_x[30, 40], map_y[30, 40]]), np.stack([map_x[120, 160], map_y[120, 160]])
    raw = np.array([*raw, [map_x[200, 300], map_y[200, 300]]])
    assert rectify_points(raw, camera) == pytest.approx(rect, abs=0.05)


def test_zero_distortion_with_a_rotation_is_still_rectified():
    # image_proc's pitfall: D all zero does not mean "already rectified" when R turns the view.
    camera = model(d=np.zeros(5), p_block=K)
    assert not camera.is_identity_mapping
    raw = texture()
    rectified = Rectifier().rectify(raw, camera)
    homography = K @ R_TILT @ np.linalg.inv(K)
    expected = cv2.warpPerspective(raw, homography, (320, 240), flags=cv2.INTER_LINEAR)
    inner = (slice(20, -20), slice(20, -20))
    difference = np.abs(rectified[inner].astype(float) - expected[inner].astype(float))
    assert difference.mean() < 1.0
    assert np.abs(rectified[inner].astype(float) - raw[inner].astype(float)).mean() > 10.0


def test_identity_model_leaves_the_image_as_it_is():
    camera = model(d=np.zeros(5), r=np.eye(3), p_block=K)
    assert camera.is_identity_mapping
    raw = texture(1)
    assert np.array_equal(Rectifier(interpolation='nearest').rectify(raw, camera), raw)
    colour = np.dstack([raw, raw // 2, 255 - raw])
    assert np.array_equal(Rectifier().rectify(colour, camera), colour)


def test_maps_are_built_once_and_again_only_when_the_model_changes():
    rectifier = Rectifier()
    raw = texture(2)
    first = rectifier.rectify(raw, model())
    rectifier.rectify(raw, model())  # an equal model from a new message
    assert rectifier.build_count == 1
    changed = rectifier.rectify(raw, model(d=D * 0.5))
    assert rectifier.build_count == 2
    assert not np.array_equal(first, changed)
    rectifier.rectify(raw, model(d=D * 0.5))
    assert rectifier.build_count == 2


def test_uncalibrated_camera_is_refused():
    uncalibrated = CameraModel.uncalibrated(320, 240, 'left')
    with pytest.raises(RectifyError, match="camera 'left' is uncalibrated \\(K is all zero\\)"):
        Rectifier().rectify(texture(), uncalibrated)
    with pytest.raises(RectifyError, match='uncalibrated'):
        rectify_points([[1.0, 2.0]], uncalibrated)


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'distortion_model': 'kannala'}, "distortion model 'kannala' cannot be rectified"),
    ({'d': np.zeros(3)}, "'plumb_bob' takes 0 or 4 or 5 coefficients, got 3"),
    ({'p_block': np.zeros((3, 3))}, 'P has a singular 3x3 block'),
    ({'r': np.zeros((3, 3))}, 'R is singular'),
])
def test_models_that_cannot_be_rectified_say_why(kwargs, message):
    with pytest.raises(RectifyError, match=message):
        build_rectify_maps(model(**kwargs))


def test_model_checks_shapes_and_values():
    with pytest.raises(RectifyError, match='K must have 9 values'):
        CameraModel.from_flat(320, 240, [1.0] * 8, [], np.eye(3).ravel(), [0.0] * 12)
    with pytest.raises(RectifyError, match='P must be finite'):
        CameraModel.from_flat(320, 240, K.ravel(), [], np.eye(3).ravel(), [np.nan] * 12)
    with pytest.raises(RectifyError, match='width_px must be a positive integer'):
        CameraModel.from_flat(0, 240, K.ravel(), [], np.eye(3).ravel(), [0.0] * 12)


def test_image_of_another_size_is_refused():
    with pytest.raises(RectifyError, match=r'does not fit the camera model of 320x240'):
        Rectifier().rectify(np.zeros((480, 640), np.uint8), model())


def test_equidistant_maps_keep_the_principal_point():
    camera = model(d=[0.05, -0.01, 0.002, 0.0], distortion_model='equidistant', r=np.eye(3),
                   p_block=K)
    map_x, map_y = float_maps(build_rectify_maps(camera))
    assert map_x[118, 161] == pytest.approx(161.0, abs=0.5)
    assert map_y[118, 161] == pytest.approx(118.0, abs=0.5)


def test_stereo_rectifier_gives_the_geometry_of_the_pair():
    left = model(name='left')
    right = model(r=R_TILT.T, tx=-390.0 * 0.12, name='right')
    rectifier = StereoRectifier()
    left_rect, right_rect, geometry = rectifier.rectify_pair(texture(3), texture(4), left, right)
    assert left_rect.shape == right_rect.shape == (240, 320)
    assert geometry.fx_px == 390.0 and geometry.cx_px == 160.0 and geometry.cy_px == 120.0
    assert geometry.baseline_m == pytest.approx(0.12)


@pytest.mark.parametrize(('right_kwargs', 'message'), [
    ({'tx': 0.0}, 'gives baseline 0'),
    ({'tx': 46.8}, 'expected -fx \\* baseline with a positive baseline'),
    ({'tx': -46.8, 'p_block': K_NEW + [[0, 0, 0], [0, 0, 2.0], [0, 0, 0]]}, 'differ in cy'),
])
def test_pairs_whose_projections_do_not_fit_are_refused(right_kwargs, message):
    with pytest.raises(RectifyError, match=message):
        rectified_geometry(model(), model(**right_kwargs))


@pytest.mark.parametrize(('mode', 'topics', 'expected'), [
    ('auto', ('left/image_raw', 'right/image_raw'), True),
    ('auto', ('/tractor/left/image_raw', '/tractor/right/image_raw'), True),
    ('auto', ('left/image_rect', 'right/image_rect'), False),
    ('auto', ('left/image_raw', 'right/image_rect'), False),
    ('true', ('left/image_rect', 'right/image_rect'), True),
    (False, ('left/image_raw', 'right/image_raw'), False),
    ('False', ('left/image_raw', 'right/image_raw'), False),
])
def test_rectify_mode(mode, topics, expected):
    assert rectify_enabled(mode, *topics) is expected


def test_bad_rectify_mode_names_the_choices():
    with pytest.raises(RectifyError, match='rectify must be one of true, false, auto'):
        rectify_enabled('sometimes', 'a', 'b')

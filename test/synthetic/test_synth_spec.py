"""Scene and rig descriptions validate themselves; camera_info and the track's shapes."""

import math

import numpy as np
import pytest

from farm_stereo_depth.synthetic import (
    ROADS,
    WEATHERS,
    RigSpec,
    SceneSpec,
    SyntheticError,
    default_rig,
)
from farm_stereo_depth.synthetic.rig import camera_info_dict
from farm_stereo_depth.synthetic.track import Track


def test_api_names():
    assert ROADS == ('straight', 'curve', 'ramp')
    assert WEATHERS == ('sunny', 'partly_cloudy', 'cloudy', 'watery')
    spec = SceneSpec(road='curve', weather='cloudy', seed=3)
    assert spec.noise is True and spec.position_m == 0.0
    assert spec.rig == default_rig()
    assert spec.label() == 'curve-cloudy-s3'


@pytest.mark.parametrize('changes, word', [
    ({'road': 'motorway'}, 'road'),
    ({'weather': 'snow'}, 'weather'),
    ({'seed': -1}, 'seed'),
    ({'seed': 1.5}, 'seed'),
    ({'noise': 'yes'}, 'noise'),
    ({'position_m': -2.0}, 'position_m'),
    ({'position_m': math.nan}, 'position_m'),
    ({'horizon': 'mountains'}, 'horizon'),
    ({'segment_length_m': 1.0}, 'segment_length_m'),
    ({'next_roads': ('curve', 'bridge')}, 'next_roads'),
    ({'next_roads': ('curve',), 'next_weathers': ('sunny', 'cloudy')}, 'next_weathers'),
    ({'rig': 'rig'}, 'rig'),
])
def test_bad_scene_refused(changes, word):
    with pytest.raises(SyntheticError, match=word):
        SceneSpec(**changes)


def test_with_changes_validates():
    spec = SceneSpec()
    assert spec.with_changes(road='ramp').road == 'ramp'
    with pytest.raises(SyntheticError, match='weather'):
        spec.with_changes(weather='fog')
    with pytest.raises(SyntheticError, match='unknown'):
        spec.with_changes(colour='red')


@pytest.mark.parametrize('changes', [{'width_px': 10}, {'fx_px': -1.0}, {'baseline_m': 0.0},
                                     {'pitch_deg': math.inf}, {'height_px': 480.0}])
def test_bad_rig_refused(changes):
    with pytest.raises(SyntheticError):
        RigSpec(**changes)


def test_segments_and_positions():
    spec = SceneSpec(road='straight', weather='sunny', segment_length_m=10.0,
                     next_roads=('curve', 'ramp'), next_weathers=('cloudy', 'watery'))
    assert spec.segments() == (('straight', 'sunny'), ('curve', 'cloudy'), ('ramp', 'watery'))
    assert [spec.road_at(p) for p in (0.0, 9.9, 10.0, 25.0, 99.0)] == [
        'straight', 'straight', 'curve', 'ramp', 'ramp']
    assert spec.weather_at(15.0) == 'cloudy'
    same = SceneSpec(next_roads=('curve',))
    assert same.segments()[1] == ('curve', 'sunny')


def test_camera_info_dicts():
    rig = default_rig()
    left = camera_info_dict(rig, right=False, camera_name='left')
    right = camera_info_dict(rig, right=True, camera_name='right')
    for info in (left, right):
        assert info['image_width'] == 640 and info['image_height'] == 480
        assert info['distortion_model'] == 'plumb_bob'
        assert info['camera_matrix']['data'] == [700.0, 0.0, 319.5, 0.0, 700.0, 239.5,
                                                 0.0, 0.0, 1.0]
        assert info['rectification_matrix']['data'] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
        assert info['projection_matrix']['rows'] == 3 and info['projection_matrix']['cols'] == 4
        assert info['distortion_coefficients']['data'] == [0.0] * 5
    assert left['projection_matrix']['data'][3] == 0.0
    p_right = right['projection_matrix']['data']
    assert p_right[3] == pytest.approx(-700.0 * 0.12)
    assert -p_right[3] / p_right[0] == pytest.approx(rig.baseline_m)
    calibration = rig.calibration()
    assert calibration.baseline_m == 0.12 and calibration.fx_px == 700.0


def test_road_shapes():
    ahead = np.array([0.0, 10.0, 30.0])
    straight = Track(SceneSpec(road='straight', seed=4)).rows(ahead)
    assert np.allclose(straight['centre_x'], 0.0) and np.allclose(straight['elevation'], 0.0)
    curve = Track(SceneSpec(road='curve', seed=4)).rows(ahead)
    assert abs(curve['centre_x'][2]) > 1.0 and np.allclose(curve['elevation'], 0.0)
    assert abs(curve['heading'][2]) > math.radians(10)
    ramp = Track(SceneSpec(road='ramp', seed=4)).rows(ahead)
    assert np.allclose(ramp['centre_x'], 0.0) and abs(ramp['elevation'][2]) > 0.5
    # The slope changes: level at the rig, 6-12 % further on.
    track = Track(SceneSpec(road='ramp', seed=4))
    assert abs(track.pose(0.0).grade) < 1e-6
    assert 0.06 <= abs(track.pose(20.0).grade) <= 0.12


def test_position_past_the_track_refused():
    assert SceneSpec(position_m=100.0).position_m == 100.0
    with pytest.raises(SyntheticError, match='past the end'):
        SceneSpec(position_m=101.0)
    assert SceneSpec(next_roads=('curve',), position_m=140.0).position_m == 140.0

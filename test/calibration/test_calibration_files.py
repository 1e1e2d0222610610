"""Boards, camera_info YAML files and the loading of view pairs."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from farm_stereo_depth.calibration import (
    Chessboard,
    RigCalibrationError,
    camera_model_from_yaml_dict,
    camera_model_to_yaml_dict,
    load_view_pairs,
    parse_board,
    read_camera_info_yaml,
    resolve_camera_info_url,
    write_camera_info_yaml,
)
from farm_stereo_depth.rectify import CameraModel

RIGHT = CameraModel.from_flat(
    640, 480, [701.5, 0.0, 320.25, 0.0, 702.0, 241.0, 0.0, 0.0, 1.0],
    [-0.28, 0.09, 0.0008, -0.0006, 0.0],
    [0.9999, 0.0, 0.0141, 0.0, 1.0, 0.0, -0.0141, 0.0, 0.9999],
    [690.0, 0.0, 318.0, -82.8, 0.0, 690.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    'plumb_bob', 'right')


def test_board_parsing_and_object_points():
    board = parse_board('9x6', 0.025)
    assert board == Chessboard(9, 6, 0.025)
    points = board.object_points()
    assert points.shape == (54, 3)
    # OpenCV's order: along a row first.
    assert points[1].tolist() == pytest.approx([0.025, 0.0, 0.0])
    assert points[9].tolist() == pytest.approx([0.0, 0.025, 0.0])
    assert points[-1].tolist() == pytest.approx([0.2, 0.125, 0.0])


@pytest.mark.parametrize('text', ['9', '9x', 'axb', '9x6x2', ''])
def test_bad_board_text_is_refused(text):
    with pytest.raises(RigCalibrationError, match='COLSxROWS'):
        parse_board(text, 0.03)


@pytest.mark.parametrize(('cols', 'rows', 'square_m'), [(1, 6, 0.03), (9, 6, 0.0),
                                                         (9, 6, float('nan'))])
def test_bad_boards_are_refused(cols, rows, square_m):
    with pytest.raises(RigCalibrationError):
        Chessboard(cols, rows, square_m)


def test_yaml_round_trip_keeps_every_value(tmp_path):
    path = write_camera_info_yaml(tmp_path / 'right.yaml', RIGHT)
    data = yaml.safe_load(path.read_text())
    assert list(data) == ['image_width', 'image_height', 'camera_name', 'camera_matrix',
                          'distortion_model', 'distortion_coefficients', 'rectification_matrix',
                          'projection_matrix']
    assert data['projection_matrix'] == {'rows': 3, 'cols': 4,
                                         'data': list(RIGHT.projection.ravel())}
    assert data['distortion_coefficients']['cols'] == 5
    back = read_camera_info_yaml(path)
    assert back == RIGHT
    assert back.baseline_m == pytest.approx(0.12)
    assert read_camera_info_yaml(path.as_uri()) == RIGHT
    assert camera_model_from_yaml_dict(camera_model_to_yaml_dict(RIGHT)) == RIGHT


def test_uncalibrated_model_round_trips(tmp_path):
    model = CameraModel.uncalibrated(320, 240, 'left')
    back = read_camera_info_yaml(write_camera_info_yaml(tmp_path / 'left.yaml', model))
    assert back == model and not back.is_calibrated


def test_urls_resolve_to_paths(tmp_path):
    assert resolve_camera_info_url('') is None
    assert resolve_camera_info_url(f'file://{tmp_path}/a b.yaml') == tmp_path / 'a b.yaml'
    assert resolve_camera_info_url(str(tmp_path / 'x.yaml')) == tmp_path / 'x.yaml'
    with pytest.raises(RigCalibrationError, match='scheme'):
        resolve_camera_info_url('http://example.invalid/left.yaml')


@pytest.mark.parametrize(('change', 'message'), [
    ({'image_width': 0}, 'image_width must be a positive integer'),
    ({'camera_matrix': {'rows': 3, 'cols': 3, 'data': [1.0] * 8}}, 'camera_matrix must be 3x3'),
    ({'projection_matrix': None}, 'projection_matrix must be a mapping'),
    ({'rectification_matrix': {'rows': 3, 'cols': 3, 'data': ['a'] * 9}}, 'list of numbers'),
])
def test_bad_yaml_is_refused_with_the_key(change, message):
    data = camera_model_to_yaml_dict(RIGHT)
    data.update(change)
    with pytest.raises(RigCalibrationError, match=message):
        camera_model_from_yaml_dict(data)


def test_missing_and_broken_files_are_named(tmp_path):
    with pytest.raises(RigCalibrationError, match='cannot read camera_info file'):
        read_camera_info_yaml(tmp_path / 'none.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('camera_matrix: [1, 2\n')
    with pytest.raises(RigCalibrationError, match='not valid YAML'):
        read_camera_info_yaml(broken)


def _write_views(folder: Path, names, size=(64, 48)):
    folder.mkdir()
    for index, name in enumerate(names):
        cv2.imwrite(str(folder / name), np.full((size[1], size[0]), index * 10, np.uint8))


def test_folders_pair_by_name_or_by_order(tmp_path):
    _write_views(tmp_path / 'l', ['a.png', 'b.png'])
    _write_views(tmp_path / 'r', ['b.png', 'a.png'])
    pairs = load_view_pairs(tmp_path / 'l', tmp_path / 'r')
    assert [p.name for p in pairs] == ['a.png', 'b.png']
    assert pairs[0].left[0, 0] == 0 and pairs[0].right[0, 0] == 10
    _write_views(tmp_path / 'r2', ['left_0.png', 'left_1.png'])
    assert [p.name for p in load_view_pairs(tmp_path / 'l', tmp_path / 'r2')] == [
        'a.png+left_0.png', 'b.png+left_1.png']


def test_views_of_different_sizes_are_refused(tmp_path):
    _write_views(tmp_path / 'l', ['a.png', 'b.png'])
    (tmp_path / 'r').mkdir()
    cv2.imwrite(str(tmp_path / 'r' / 'a.png'), np.zeros((48, 64), np.uint8))
    cv2.imwrite(str(tmp_path / 'r' / 'b.png'), np.zeros((50, 64), np.uint8))
    with pytest.raises(RigCalibrationError, match='different sizes: right b.png is 64x50'):
        load_view_pairs(tmp_path / 'l', tmp_path / 'r')


def test_unpairable_or_missing_views_are_refused(tmp_path):
    _write_views(tmp_path / 'l', ['a.png', 'b.png'])
    _write_views(tmp_path / 'r', ['c.png'])
    with pytest.raises(RigCalibrationError, match='cannot tell which images make a pair'):
        load_view_pairs(tmp_path / 'l', tmp_path / 'r')
    with pytest.raises(RigCalibrationError, match='does not exist'):
        load_view_pairs(tmp_path / 'l', tmp_path / 'nowhere')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(RigCalibrationError, match='no images'):
        load_view_pairs(tmp_path / 'l', tmp_path / 'empty')


def test_two_videos_give_frame_pairs(tmp_path):
    paths = []
    for side, offset in (('left', 0), ('right', 100)):
        path = tmp_path / f'{side}.avi'
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 10.0, (64, 48))
        assert writer.isOpened()
        for index in range(12):
            writer.write(np.full((48, 64, 3), offset + index * 10, np.uint8))
        writer.release()
        paths.append(path)
    pairs = load_view_pairs(*paths, max_video_frames=4)
    assert len(pairs) == 4
    assert pairs[0].left.shape == (48, 64, 3)
    # Evenly spread frames 0, 4, 7, 11, the same on both sides.
    assert [int(round(float(p.left.mean()) / 10)) for p in pairs] == [0, 4, 7, 11]
    assert [int(round((float(p.right.mean()) - 100) / 10)) for p in pairs] == [0, 4, 7, 11]

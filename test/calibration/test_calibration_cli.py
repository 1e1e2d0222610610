"""``farm-stereo calibrate`` on rendered views written as image files."""

import argparse

import cv2
import numpy as np
import pytest
import yaml

from farm_stereo_depth.calibration import Chessboard, read_camera_info_yaml
from farm_stereo_depth.calibration.render import (
    default_rig,
    random_board_poses,
    render_stereo_views,
)
from farm_stereo_depth.cli import calibrate

BOARD = Chessboard(cols=8, rows=5, square_m=0.035)


def run_calibrate(argv):
    parser = argparse.ArgumentParser(prog='farm-stereo')
    calibrate.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['calibrate', *argv])
    return args.func(args)


@pytest.fixture(scope='module')
def view_folders(tmp_path_factory):
    rig = default_rig()
    poses = random_board_poses(rig, BOARD, 9, seed=11)
    root = tmp_path_factory.mktemp('views')
    for side in ('left', 'right'):
        (root / side).mkdir()
    for index, (left, right) in enumerate(render_stereo_views(rig, BOARD, poses, seed=11)):
        cv2.imwrite(str(root / 'left' / f'v{index:02d}.png'), left)
        cv2.imwrite(str(root / 'right' / f'v{index:02d}.png'), cv2.cvtColor(right,
                                                                            cv2.COLOR_GRAY2BGR))
    return rig, root


def test_calibrate_writes_camera_info_and_pictures(view_folders, tmp_path, capsys):
    rig, root = view_folders
    out = tmp_path / 'out'
    code = run_calibrate(['--left', str(root / 'left'), '--right', str(root / 'right'),
                          '--board', '8x5', '--square-m', '0.035', '--out', str(out),
                          '--right-name', 'tractor_right'])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert printed.err == ''
    assert 'RMS reprojection error:' in printed.out
    assert 'baseline: 0.11' in printed.out
    assert 'focal length:' in printed.out
    assert sorted(p.name for p in out.iterdir()) == [
        'calibration.yaml', 'corners.png', 'left.yaml', 'rectified.png', 'right.yaml']
    left = read_camera_info_yaml(out / 'left.yaml')
    right = read_camera_info_yaml(out / 'right.yaml')
    assert right.camera_name == 'tractor_right' and left.camera_name == 'left'
    assert (left.width_px, left.height_px) == (640, 480)
    # Right P carries Tx = -fx * B.
    assert right.projection[0, 3] == pytest.approx(-right.projection[0, 0] * rig.baseline_m,
                                                   rel=0.01)
    assert left.projection[0, 3] == 0.0
    assert left.camera_matrix[0, 0] == pytest.approx(rig.left.camera_matrix[0, 0], rel=0.01)
    summary = yaml.safe_load((out / 'calibration.yaml').read_text())
    assert summary['views_used'] == 9
    assert summary['baseline_m'] == pytest.approx(rig.baseline_m, rel=0.01)
    assert summary['rectified_row_error_max_px'] < 0.6
    rectified = cv2.imread(str(out / 'rectified.png'))
    assert rectified.shape == (480, 1280, 3)
    corners = cv2.imread(str(out / 'corners.png'))
    assert corners.shape[1] == 4 * 320


@pytest.mark.parametrize(('argv', 'message'), [
    (['--board', '5x4'], 'board was not found in any of the 9 pair(s)'),
    (['--board', '8x5', '--min-views', '20'], 'too few usable views'),
    (['--board', 'eight'], 'board must be COLSxROWS'),
    (['--board', '8x5', '--square-m', '-1'], 'square size must be a positive number'),
])
def test_bad_input_is_one_line_and_writes_nothing(view_folders, tmp_path, capsys, argv, message):
    _, root = view_folders
    out = tmp_path / 'out'
    base = ['--left', str(root / 'left'), '--right', str(root / 'right'), '--square-m', '0.035',
            '--out', str(out)]
    code = run_calibrate(base + argv)
    printed = capsys.readouterr()
    assert code == 1
    assert printed.out == ''
    lines = printed.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('farm-stereo calibrate: error: ')
    assert message in lines[0]
    assert not out.exists()


def test_views_of_different_sizes_are_named(tmp_path, capsys):
    for side, height in (('left', 48), ('right', 40)):
        (tmp_path / side).mkdir()
        cv2.imwrite(str(tmp_path / side / 'a.png'), np.zeros((height, 64), np.uint8))
    code = run_calibrate(['--left', str(tmp_path / 'left'), '--right', str(tmp_path / 'right'),
                          '--board', '8x5', '--square-m', '0.035', '--out',
                          str(tmp_path / 'out')])
    assert code == 1
    assert 'views of different sizes: right a.png is 64x40' in capsys.readouterr().err

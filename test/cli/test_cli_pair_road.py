"""``farm-stereo pair`` writes the road stage's road.json and road.png."""

import json
from pathlib import Path
import subprocess
import sys

import cv2
import pytest

from farm_stereo_depth.synthetic import SceneSpec, render_scene


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'farm_stereo_depth.cli.main', *args],
                          capture_output=True, text=True, timeout=180)


@pytest.fixture(scope='module')
def rendered(tmp_path_factory):
    scene = render_scene(SceneSpec(road='ramp', weather='sunny', seed=7))
    folder = tmp_path_factory.mktemp('pair')
    for name, image in (('left.png', scene.left), ('right.png', scene.right)):
        cv2.imwrite(str(folder / name), image[:, :, ::-1])
    return scene, folder


def test_pair_writes_the_road(rendered):
    scene, folder = rendered
    cal = scene.calibration
    out = folder / 'out'
    done = _run('pair', str(folder / 'left.png'), str(folder / 'right.png'), '--fx',
                str(cal.fx_px), '--cx', str(cal.cx_px), '--cy', str(cal.cy_px), '--baseline-m',
                str(cal.baseline_m), '--out', str(out))
    assert done.returncode == 0, done.stderr
    assert 'road: pitch' in done.stdout
    road = json.loads((out / 'road.json').read_text())
    rig = scene.spec.rig
    assert road['fit_ok'] is True
    assert road['pitch_deg'] == pytest.approx(rig.pitch_deg, abs=1.0)
    assert road['roll_deg'] == pytest.approx(0.0, abs=1.0)
    assert road['camera_height_m'] == pytest.approx(rig.height_m, abs=0.1)
    assert road['profile'] and {'distance_m', 'slope_deg'} <= set(road['profile'][0])
    assert isinstance(road['obstacles'], list)
    for obstacle in road['obstacles']:
        assert {'x_m', 'y_m', 'width_m', 'height_m'} <= set(obstacle)
    assert road['parameters']['obstacle_min_height_m'] == 0.25
    assert road['parameters']['obstacle_image_check'] is True
    assert isinstance(road['obstacles_dismissed'], int) and road['obstacles_dismissed'] >= 0
    picture = cv2.imread(str(out / 'road.png'))
    assert picture.shape[0] == scene.left.shape[0] and picture.shape[1] > scene.left.shape[1]


def test_road_off_by_the_params_file(rendered, tmp_path):
    scene, folder = rendered
    cal = scene.calibration
    params = tmp_path / 'p.yaml'
    params.write_text('road: false\n')
    out = tmp_path / 'out'
    done = _run('pair', str(folder / 'left.png'), str(folder / 'right.png'), '--fx',
                str(cal.fx_px), '--cx', str(cal.cx_px), '--cy', str(cal.cy_px), '--baseline-m',
                str(cal.baseline_m), '--params', str(params), '--out', str(out))
    assert done.returncode == 0, done.stderr
    assert not (out / 'road.json').exists() and (out / 'summary.json').exists()


def test_a_bad_road_parameter_is_refused(rendered, tmp_path):
    _, folder = rendered
    params = tmp_path / 'p.yaml'
    params.write_text('obstacle_min_height_m: -1.0\n')
    out = tmp_path / 'out'
    done = _run('pair', str(folder / 'left.png'), str(folder / 'right.png'), '--fx', '700',
                '--cx', '319.5', '--cy', '239.5', '--baseline-m', '0.12', '--params',
                str(params), '--out', str(out))
    assert done.returncode == 2
    assert 'obstacle_min_height_m must be >= 0.05' in done.stderr
    assert not Path(out).exists()

"""The support dense stage end to end, on layered scenes with exact ground truth.

The scenes are textured planes drawn nearest in front into both images (``make_layered_pair``):
depth edges, occluded bands, thin structures, slanted surfaces, and a gain, an offset and noise
between the cameras.
"""

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from farm_stereo_depth.pipeline import ParameterError, PipelineParams, StereoPipeline

from .conftest import Layer


def _near_edges(disparity, radius_px):
    edges = np.zeros(disparity.shape, bool)
    across = np.abs(np.diff(disparity, axis=1)) > 1.0
    down = np.abs(np.diff(disparity, axis=0)) > 1.0
    edges[:, 1:] |= across
    edges[:, :-1] |= across
    edges[1:] |= down
    edges[:-1] |= down
    size = 2 * radius_px + 1
    return cv2.dilate(edges.astype(np.uint8), np.ones((size, size), np.uint8)) > 0


def _run(pair, **changes):
    with StereoPipeline(PipelineParams().with_changes(**changes)) as pipeline:
        return pipeline.process(pair.left, pair.right, pair.calibration)


STEP = [Layer(0, 0, 640, 480, 12.0, seed=1), Layer(320, 0, 640, 480, 30.0, seed=2)]


def test_a_step_edge_stays_sharp(layered_pair):
    pair = layered_pair(STEP)
    disparity = _run(pair).disparity_px
    truth = pair.disparity_px
    seen = ~pair.occluded
    known = np.isfinite(disparity)
    assert known[seen].mean() > 0.95
    error = np.abs(disparity - truth)
    near = _near_edges(truth, 10) & seen
    # Windows across the edge see both planes; those that differ from every candidate are
    # left unknown (support_unlike_ratio), not guessed: 80% of these pixels stay known.
    assert known[near].mean() > 0.78
    assert (error[near & known] > 2.0).mean() < 0.02
    assert (error[seen & known] > 1.0).mean() < 0.01
    # Row by row, the step is where it is: the background up to its occluded band (but for
    # the last 3 px), the plane in front from its edge on, only unknown pixels in between.
    rows = np.flatnonzero(known[:, 295] & known[:, 325])
    assert rows.size > 300
    xs = np.arange(280, 340)
    outside_band = (xs < 299) | (xs >= 320)
    for y in rows[::20]:
        line = disparity[y, 280:340]
        on_a_side = np.isnan(line) | (np.abs(line - np.where(xs < 320, 12.0, 30.0)) <= 1.0)
        assert on_a_side[outside_band].all(), (y, line)


def test_the_occluded_band_is_not_filled_from_the_foreground(layered_pair):
    pair = layered_pair(STEP)
    disparity = _run(pair).disparity_px
    band = pair.occluded.copy()
    band[:, :40] = False  # the left border, where the right image ends
    assert band[:, 302:320].all() and band.sum() == 18 * 480
    value = disparity[band]
    # Mostly unknown; where known, never the foreground's disparity spread into it.
    assert np.isnan(value).mean() > 0.85
    foreground_side = value > 21.0
    assert foreground_side.mean() < 0.08
    # The gap filling adds nothing there: without it, the band is the same or more known.
    unfilled = _run(pair, support_gap_px=0).disparity_px[band]
    assert np.isfinite(value).sum() <= np.isfinite(unfilled).sum() + 0.01 * band.sum()


def _random_layers(seed):
    rng = np.random.default_rng(seed)
    layers = [Layer(0, 0, 640, 480, 6.0, c=0.04, seed=10 + seed)]  # a slanted ground
    for k in range(7):
        width, height = rng.uniform(6, 200), rng.uniform(20, 300)  # posts to slabs
        x0, y0 = rng.uniform(-50, 640), rng.uniform(-50, 480)
        layers.append(Layer(x0, y0, x0 + width, y0 + height, rng.uniform(8.0, 50.0),
                            b=rng.uniform(-0.03, 0.03), c=rng.uniform(-0.03, 0.03),
                            seed=100 * seed + k))
    layers.sort(key=lambda layer: layer.a)
    return layers, rng


@pytest.mark.parametrize('seed', range(4))
def test_random_layered_scenes_under_other_lighting(layered_pair, seed):
    layers, rng = _random_layers(seed)
    pair = layered_pair(layers, gain=rng.uniform(0.85, 1.15), offset=rng.uniform(-10, 10),
                        noise_sigma=rng.uniform(0.5, 2.5), seed=seed)
    result = _run(pair)
    disparity, truth = result.disparity_px, pair.disparity_px
    seen = ~pair.occluded
    known = np.isfinite(disparity)
    error = np.abs(disparity - truth)
    near = _near_edges(truth, 10) & seen
    assert known[seen].mean() > 0.93
    assert (error[seen & known] > 1.0).mean() < 0.02
    assert (error[near & known] > 2.0).mean() < 0.10
    # Ahead of the interpolated map on both density and bad pixels.
    old = _run(pair, dense_method='interpolate').disparity_px
    old_known = np.isfinite(old)
    assert known[seen].mean() > old_known[seen].mean()
    assert (error[seen & known] > 1.0).mean() < (np.abs(old - truth)[seen & old_known]
                                                 > 1.0).mean()


def test_unsupported_pixels_stay_unknown(layered_pair):
    # A flat, textureless sky above a textured ground: no match up there, no depth invented.
    pair = layered_pair([Layer(0, 0, 640, 480, 10.0, c=0.05, seed=3)], noise_sigma=0.0)
    left, right = pair.left.copy(), pair.right.copy()
    left[:120], right[:120] = 180, 184
    result = StereoPipeline(PipelineParams()).process(left, right, pair.calibration)
    assert np.isnan(result.disparity_px[:100]).mean() > 0.97
    assert np.isfinite(result.disparity_px[200:]).mean() > 0.9


def test_interpolate_stays_available_and_differs(layered_pair):
    pair = layered_pair(STEP)
    support = _run(pair).disparity_px
    interpolated = _run(pair, dense_method='interpolate').disparity_px
    assert not np.array_equal(support, interpolated, equal_nan=True)
    assert np.isfinite(interpolated).mean() > 0.3


@pytest.mark.parametrize(('name', 'value', 'words'), [
    ('dense_method', 'elas', 'one of support, interpolate'),
    ('support_band_px', -1, '>= 0'),
    ('support_band_px', 17, '<= 16'),
    ('support_band_px', 1.5, 'of type int'),
    ('support_prior_weight', -0.5, '>= 0'),
    ('support_prior_weight', float('nan'), 'finite'),
    ('support_left_right_tolerance_px', 11.0, '<= 10'),
    ('support_unlike_ratio', -1.0, '>= 0'),
    ('support_unlike_ratio', 65.0, '<= 64'),
    ('support_speckle_px', -3, '>= 0'),
    ('support_smooth_px', 16, '<= 15'),
    ('support_gap_px', True, 'of type int'),
])
def test_bad_support_parameters_are_refused_with_the_reason(name, value, words):
    with pytest.raises(ParameterError, match=name) as caught:
        PipelineParams().with_changes(**{name: value})
    assert words in str(caught.value)


def test_support_stage_runs_without_the_compiled_kernels(tmp_path):
    # A separate process: the switch is read once, at import.
    here = os.path.dirname(__file__)
    script = (
        'import numpy as np\n'
        'from farm_stereo_depth.pipeline import PipelineParams, StereoPipeline, kernels\n'
        f'import sys; sys.path.insert(0, {here!r})\n'
        'from conftest import Layer, make_layered_pair\n'
        'assert not kernels.enabled()\n'
        'pair = make_layered_pair([Layer(0, 0, 200, 150, 8.0, seed=1),'
        ' Layer(100, 0, 200, 150, 18.0, seed=2)], width=200, height=150)\n'
        'params = PipelineParams(target_feature_count=1500, max_disparity_px=32.0)\n'
        'r = StereoPipeline(params, threads=1).process(pair.left, pair.right, pair.calibration)\n'
        'seen = ~pair.occluded\n'
        'known = np.isfinite(r.disparity_px)\n'
        'err = np.abs(r.disparity_px - pair.disparity_px)\n'
        'print(known[seen].mean(), (err[seen & known] > 1).mean())\n'
    )
    env = dict(os.environ, FARM_STEREO_DEPTH_JIT='0')
    done = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    density, bad = map(float, done.stdout.split())
    assert density > 0.8 and bad < 0.03


def test_while_the_kernels_load_the_interpolated_map_stands_in(layered_pair, monkeypatch):
    from farm_stereo_depth.pipeline.kernels import jit

    pair = layered_pair(STEP)
    interpolated = _run(pair, dense_method='interpolate').disparity_px
    monkeypatch.setattr(jit, '_AVAILABLE', True)
    monkeypatch.setattr(jit, '_deferred', True)
    assert jit.deferred()
    warming = _run(pair, dense_method='support').disparity_px
    known = np.isfinite(interpolated)
    assert np.array_equal(known, np.isfinite(warming))
    assert np.allclose(warming[known], interpolated[known], atol=1e-3)


def test_a_frame_leaves_no_map_to_the_garbage_collector(layered_pair):
    """Each frame's maps are freed when it ends, not when the cyclic collector runs."""
    import gc

    pair = layered_pair(STEP)
    with StereoPipeline(PipelineParams()) as pipeline:
        pipeline.process(pair.left, pair.right, pair.calibration)
        gc.collect()
        gc.disable()
        gc.set_debug(gc.DEBUG_SAVEALL)
        try:
            for _ in range(3):
                pipeline.process(pair.left, pair.right, pair.calibration)
            gc.collect()
            # Arrays are not tracked by the collector; what holds them (an object, a dict, a
            # closure's cell) is.
            held = []
            for o in gc.garbage:
                values = o if isinstance(o, dict) else getattr(o, '__dict__', None)
                if isinstance(values, dict):
                    held += list(values.values())
                elif type(o).__name__ == 'cell' and o.cell_contents is not None:
                    held.append(o.cell_contents)
            kept = [v for v in held if isinstance(v, np.ndarray) and v.nbytes > 100_000]
        finally:
            gc.set_debug(0)
            gc.garbage.clear()
            gc.enable()
    assert not kept, [(a.shape, a.dtype) for a in kept]

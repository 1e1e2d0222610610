"""Pairs of points within a radius (the numpy references' neighbour search), against a k-d tree."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from farm_stereo_depth.pipeline.neighbours import pairs_within


def _sorted(pairs: np.ndarray) -> np.ndarray:
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _tree_pairs(xy: np.ndarray, radius: float) -> np.ndarray:
    found = cKDTree(xy).query_pairs(radius, output_type='ndarray') if len(xy) else []
    return _sorted(np.asarray(found, np.int64).reshape(-1, 2))


@pytest.mark.parametrize('seed', range(12))
def test_the_pairs_are_those_of_a_k_d_tree(seed):
    rng = np.random.default_rng(seed)
    for _ in range(15):
        count = int(rng.integers(0, 800))
        # Image-sized spreads and tight clusters; whole pixels (ties at the radius, duplicates)
        # and fractions.
        xy = np.round(rng.random((count, 2)) * rng.choice([3.0, 40.0, 640.0]),
                      int(rng.choice([0, 1, 4])))
        radius = float(rng.choice([-1.0, 0.0, 1.0, 2.5, 6.0, 20.0, 5000.0, np.inf]))
        pairs = pairs_within(xy, radius)
        assert pairs.dtype == np.int64 and pairs.shape[1] == 2
        assert np.all(pairs[:, 0] < pairs[:, 1])
        np.testing.assert_array_equal(_sorted(pairs), _tree_pairs(xy, radius))


def test_far_apart_points_and_a_tiny_radius_use_little_memory():
    xy = np.array([[0.0, 0.0], [1e7, 1e7], [1e7, 1e7 + 0.5], [3.0, 1e7]])
    np.testing.assert_array_equal(pairs_within(xy, 1.0), [[1, 2]])
    np.testing.assert_array_equal(pairs_within(xy, 1e-12), np.zeros((0, 2), np.int64))


@pytest.mark.parametrize(('xy', 'radius', 'says'), [
    ([[0.0, np.nan], [1.0, 1.0]], 1.0, 'finite'),
    ([[0.0, np.inf], [1.0, 1.0]], 1.0, 'finite'),
    ([[0.0, 0.0], [1.0, 1.0]], np.nan, 'a number'),
])
def test_bad_input_is_refused_with_the_reason(xy, radius, says):
    with pytest.raises(ValueError, match=says):
        pairs_within(np.array(xy), radius)


# A node's first pairs run on the numpy references while the compiled kernels load: neither the
# node's import nor those pairs may import scipy.spatial (0.4 s of the node's start).
_FIRST_PAIRS = """
import sys
import farm_stereo_depth.ros.stereo_depth_node
from farm_stereo_depth.pipeline import kernels, StereoPipeline, PipelineParams
from farm_stereo_depth.pipeline.warmup import _pair, _road_depth
from farm_stereo_depth.road import RoadEstimator
kernels.defer()
left, right, calibration = _pair()
with StereoPipeline(PipelineParams()) as pipeline:
    result = pipeline.process(left, right, calibration)
assert result.matches.count > 0
depth, road_calibration = _road_depth()
RoadEstimator().update(depth, road_calibration)
print(sorted(m for m in sys.modules if m.startswith('scipy.spatial')) or 'none')
"""


def test_the_node_and_its_first_numpy_pairs_do_not_import_scipy_spatial():
    done = subprocess.run([sys.executable, '-c', _FIRST_PAIRS], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == 'none'

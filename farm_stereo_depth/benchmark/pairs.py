"""The pairs a benchmark runs on: rendered farm roads, or textured planes without the renderer.

Every pair has the exact disparity of its left image, so that accuracy is measured on the same
pairs as speed. The farm scenes cycle through road shapes and weathers (straight and sunny,
curve and partly cloudy, ramp and cloudy, straight and watery, ...) with one seed each, so the
same count gives the same pairs on every run.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..pipeline import Calibration
from .errors import BenchmarkError
from .plane import PLANE_CALIBRATION, plane_pair

__all__ = ['FARM_SCENES', 'BenchPair', 'bench_pairs', 'farm_pairs', 'plane_pairs']

#: (road, weather) of the farm pairs, in the order they are taken.
FARM_SCENES = (('straight', 'sunny'), ('curve', 'partly_cloudy'), ('ramp', 'cloudy'),
               ('straight', 'watery'), ('curve', 'sunny'), ('ramp', 'partly_cloudy'),
               ('straight', 'cloudy'), ('curve', 'watery'))


class BenchPair(NamedTuple):
    """One rectified pair with its ground truth."""

    name: str
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    disparity_gt_px: NDArray[np.float32]
    calibration: Calibration


def farm_pairs(count: int) -> list[BenchPair]:
    """``count`` rendered farm-road pairs (640x480 with the default rig).

    Raises
    ------
    ImportError
        If the renderer is not there.

    """
    from ..synthetic import SceneSpec, render_scene

    pairs = []
    for i in range(count):
        road, weather = FARM_SCENES[i % len(FARM_SCENES)]
        scene = render_scene(SceneSpec(road=road, weather=weather, seed=i))
        pairs.append(BenchPair(f'{road}-{weather}-{i}', scene.left, scene.right,
                               scene.disparity_gt_px, scene.calibration))
    return pairs


def plane_pairs(count: int) -> list[BenchPair]:
    """``count`` textured slanted planes, each with its own texture and slant."""
    pairs = []
    for i in range(count):
        left, right, truth = plane_pair(i, a=24.0 + 6.0 * (i % 4), b=0.01 * (i % 3),
                                        c=0.03 - 0.01 * (i % 2))
        pairs.append(BenchPair(f'plane-{i}', left, right, truth, PLANE_CALIBRATION))
    return pairs


def bench_pairs(count: int, *, source: str = 'auto') -> tuple[list[BenchPair], str]:
    """``count`` pairs and what they are: 'farm' or 'plane' ('auto': farm when it imports).

    Raises
    ------
    BenchmarkError
        If ``count`` is not positive, or ``source`` is 'farm' and the renderer is missing.

    """
    if count < 1:
        msg = f'the benchmark needs at least one pair, got {count}'
        raise BenchmarkError(msg)
    if source not in ('auto', 'farm', 'plane'):
        msg = f'pair source must be auto, farm or plane, got {source!r}'
        raise BenchmarkError(msg)
    if source in ('auto', 'farm'):
        try:
            return farm_pairs(count), 'farm'
        except ImportError as error:
            if source == 'farm':
                msg = f'the farm-road renderer cannot be imported: {error}'
                raise BenchmarkError(msg) from error
    return plane_pairs(count), 'plane'

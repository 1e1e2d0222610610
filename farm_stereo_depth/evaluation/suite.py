"""The scenes of the evaluation: a synthetic suite shaped like the paper's 60 field pairs.

The paper judged its method on 60 pairs: straight 30, curved 18, ramp 12, in sunny, partly
cloudy and cloudy weather (20 each). :func:`paper_suite` renders the same mix (each road shape
spread evenly over the three weathers) plus watery scenes, reported on their own.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..synthetic import SceneSpec

__all__ = ['PAPER_ROADS', 'PAPER_WEATHERS', 'SuiteScene', 'paper_suite', 'quick_suite']

#: Road shapes and how many pairs of each the paper had.
PAPER_ROADS = (('straight', 30), ('curve', 18), ('ramp', 12))
#: The paper's weathers (20 pairs each); watery scenes come on top.
PAPER_WEATHERS = ('sunny', 'partly_cloudy', 'cloudy')
_WATERY_PER_ROAD = 2
_SEED_BASE = 1000


@dataclass(frozen=True)
class SuiteScene:
    """One scene of the suite.

    Attributes
    ----------
    name : str
        Unique, e.g. ``straight-sunny-1003``.
    spec : SceneSpec
    group : str
        ``'paper'`` (the 60-pair mix) or ``'watery'``.

    """

    name: str
    spec: SceneSpec
    group: str

    @property
    def road(self) -> str:
        """Road shape."""
        return self.spec.road

    @property
    def weather(self) -> str:
        """Weather."""
        return self.spec.weather


def _scene(road: str, weather: str, seed: int, group: str) -> SuiteScene:
    return SuiteScene(name=f'{road}-{weather}-{seed}',
                      spec=SceneSpec(road=road, weather=weather, seed=seed), group=group)


def paper_suite(seed_base: int = _SEED_BASE) -> tuple[SuiteScene, ...]:
    """List the 60 pairs of the paper's mix, then two watery pairs per road shape (66 in all)."""
    scenes = []
    seed = seed_base
    for road, count in PAPER_ROADS:
        for k in range(count):
            scenes.append(_scene(road, PAPER_WEATHERS[k % len(PAPER_WEATHERS)], seed, 'paper'))
            seed += 1
    for road, _ in PAPER_ROADS:
        for _ in range(_WATERY_PER_ROAD):
            scenes.append(_scene(road, 'watery', seed, 'watery'))
            seed += 1
    return tuple(scenes)


def quick_suite(seed_base: int = _SEED_BASE) -> tuple[SuiteScene, ...]:
    """List four pairs: each road shape in one of the paper's weathers, and one watery pair."""
    return (_scene('straight', 'sunny', seed_base, 'paper'),
            _scene('curve', 'cloudy', seed_base + 1, 'paper'),
            _scene('ramp', 'partly_cloudy', seed_base + 2, 'paper'),
            _scene('straight', 'watery', seed_base + 3, 'watery'))

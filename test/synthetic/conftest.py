"""Renders shared by the synthetic-scene tests (each is rendered once per session)."""

import pytest

from farm_stereo_depth.synthetic import SceneSpec, StereoScene, render_scene

CLEAN_SPECS = (
    SceneSpec(road='straight', weather='sunny', seed=1, noise=False),
    SceneSpec(road='curve', weather='cloudy', seed=2, noise=False),
    SceneSpec(road='ramp', weather='partly_cloudy', seed=3, noise=False),
)


@pytest.fixture(scope='session')
def clean_scenes() -> list[StereoScene]:
    """Render the three road shapes without noise."""
    return [render_scene(spec) for spec in CLEAN_SPECS]


@pytest.fixture(scope='session')
def noisy_scene() -> StereoScene:
    """Render a scene with the sensor effects on."""
    return render_scene(SceneSpec(road='curve', weather='sunny', seed=5, horizon='trees'))


@pytest.fixture(scope='session')
def watery_scene() -> StereoScene:
    """Render a noise-free scene with puddles in the ruts."""
    return render_scene(SceneSpec(road='straight', weather='watery', seed=6, noise=False,
                                  horizon='open'))

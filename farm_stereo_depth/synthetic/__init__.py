"""Synthetic farm-road stereo scenes with exact ground truth.

A calibrated parallel rig on a tractor is ray-cast against a procedural world: a height field
with two wheel ruts, a grassy ridge, raised verges, grass or crop rows beside the road, and for
some scenes a hedge or distant trees. Textures live in world coordinates, so both cameras see the
same surface, and the ground truth (depth, disparity) is that of the very surface rendered.

Use :func:`render_scene` for one pair, :func:`render_drive` for consecutive frames along a
track, and :func:`write_scene` to save a pair with its ground truth and camera_info files.
"""

from .drive import render_drive
from .errors import SyntheticError
from .rig import RigSpec, default_rig
from .scene import MarkedPoint, StereoScene, render_scene
from .spec import HORIZONS, ROADS, WEATHERS, SceneSpec
from .writer import write_scene

__all__ = [
    'HORIZONS',
    'ROADS',
    'WEATHERS',
    'MarkedPoint',
    'RigSpec',
    'SceneSpec',
    'StereoScene',
    'SyntheticError',
    'default_rig',
    'render_drive',
    'render_scene',
    'write_scene',
]

"""A textured slanted plane seen by the rig, with exact disparity: the fallback bench pair.

Used when the farm-road renderer (:mod:`farm_stereo_depth.synthetic`) cannot be imported. The
texture is attached to the plane, parameterized by left image coordinates, so the right image is
the same texture seen through the exact disparity ``a + b (x - cx) + c (y - cy)``; the right
camera gets a gain and an offset, and both get noise.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from ..pipeline import Calibration

__all__ = ['PLANE_CALIBRATION', 'plane_pair']

#: The rig of the plane pairs: 640x480, f = 700 px, B = 0.12 m.
PLANE_CALIBRATION = Calibration(fx_px=700.0, fy_px=700.0, cx_px=319.5, cy_px=239.5,
                                baseline_m=0.12)


def _texture(rng: np.random.Generator, size: int) -> NDArray[np.float32]:
    """Multi-scale value noise, 3 channels, 15..235: a gravel-like surface."""
    tex = np.zeros((size, size, 3), np.float32)
    for cells, weight in ((8, 0.6), (32, 0.8), (128, 1.0), (350, 0.8), (700, 0.5)):
        noise = rng.random((cells, cells, 3)).astype(np.float32)
        tex += weight * cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC)
    tex -= tex.min()
    tex *= 220.0 / max(float(tex.max()), 1e-6)
    return tex + 15.0


def plane_pair(seed: int, *, a: float = 30.0, b: float = 0.02, c: float = 0.03,
               gain: float = 1.04, offset: float = 2.5, noise_sigma: float = 1.0,
               width: int = 640, height: int = 480) -> tuple[
                   NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float32]]:
    """Left and right RGB images (H, W, 3) uint8 and the exact left disparity (H, W) px."""
    rng = np.random.default_rng(seed)
    margin = 300
    tex = _texture(rng, max(width, height) + 2 * margin + 200)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    cx, cy = PLANE_CALIBRATION.cx_px, PLANE_CALIBRATION.cy_px
    left = np.asarray(cv2.remap(tex, xs + margin, ys + margin, cv2.INTER_CUBIC), np.float32)
    # Right pixel xr sees the left x solving xr = x - (a + b (x - cx) + c (y - cy)).
    xl = (xs + a - b * cx + c * (ys - cy)) / (1.0 - b)
    right = np.asarray(cv2.remap(tex, xl + margin, ys + margin, cv2.INTER_CUBIC), np.float32)
    right = right * gain + offset
    left = left + rng.normal(0.0, noise_sigma, left.shape).astype(np.float32)
    right = right + rng.normal(0.0, noise_sigma, right.shape).astype(np.float32)
    disparity = np.asarray(a + b * (xs - cx) + c * (ys - cy), np.float32)
    return (np.clip(np.rint(left), 0, 255).astype(np.uint8),
            np.clip(np.rint(right), 0, 255).astype(np.uint8), disparity)

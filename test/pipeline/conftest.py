"""Stereo pairs of a textured plane with exact disparity, for the pipeline's tests."""

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from farm_stereo_depth.pipeline import Calibration

CALIBRATION = Calibration(fx_px=700.0, fy_px=700.0, cx_px=319.5, cy_px=239.5, baseline_m=0.12)


@dataclass(frozen=True)
class PlanePair:
    left: np.ndarray
    right: np.ndarray
    disparity_px: np.ndarray  # exact disparity of every left pixel
    calibration: Calibration


def texture(seed: int, size: int = 1400) -> np.ndarray:
    """Multi-scale value noise, 3 colour channels, float32 0..255, a gravel-like surface."""
    rng = np.random.default_rng(seed)
    tex = np.zeros((size, size, 3), np.float32)
    for cells, weight in ((8, 0.6), (32, 0.8), (128, 1.0), (350, 0.8), (700, 0.5)):
        noise = rng.random((cells, cells, 3)).astype(np.float32)
        tex += weight * cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC)
    tex -= tex.min()
    tex *= 220.0 / tex.max()
    return tex + 15.0


def make_plane_pair(*, a: float = 40.0, b: float = 0.02, c: float = 0.03, gain: float = 1.04,
                    offset: float = 2.5, noise_sigma: float = 1.0, seed: int = 0,
                    width: int = 640, height: int = 480) -> PlanePair:
    """Render a plane whose left disparity is ``a + b*(x - cx) + c*(y - cy)`` px.

    The texture is attached to the plane (parameterized by left image coordinates), so the right
    image is the same texture seen through the exact disparity; the right camera gets a gain,
    an offset and both get noise.
    """
    tex = texture(seed)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    cx, cy = CALIBRATION.cx_px, CALIBRATION.cy_px
    # Texture coordinates: left pixel (x, y) sees texel (x + 300, y + 300).
    left = cv2.remap(tex, xs + 300.0, ys + 300.0, cv2.INTER_CUBIC)
    # Right pixel xr sees the left x solving xr = x - (a + b (x - cx) + c (y - cy)).
    xl = (xs + a - b * cx + c * (ys - cy)) / (1.0 - b)
    right = cv2.remap(tex, xl + 300.0, ys + 300.0, cv2.INTER_CUBIC)
    right = right * gain + offset
    rng = np.random.default_rng(seed + 1)
    left = left + rng.normal(0.0, noise_sigma, left.shape)
    right = right + rng.normal(0.0, noise_sigma, right.shape)
    disparity = (a + b * (xs - cx) + c * (ys - cy)).astype(np.float32)
    to_u8 = lambda im: np.clip(np.rint(im), 0, 255).astype(np.uint8)  # noqa: E731
    return PlanePair(to_u8(left), to_u8(right), disparity, CALIBRATION)


@pytest.fixture
def plane_pair() -> Callable[..., PlanePair]:
    return make_plane_pair

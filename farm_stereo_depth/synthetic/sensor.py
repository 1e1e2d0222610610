"""The cameras' own effects: optical blur, noise, and a small gain and offset between them."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['SensorModel', 'quantize']


@dataclass(frozen=True)
class SensorModel:
    """Blur, noise and the right camera's gain and offset, drawn per world from the seed.

    Attributes
    ----------
    blur_sigma_px : (float, float)
        Gaussian blur of the left and right camera.
    noise_sigma : float
        Standard deviation of the additive noise, grey levels.
    right_gain : float
        Right camera gain relative to the left (1 +- 2.5-5 %).
    right_offset : float
        Right camera offset, grey levels (+-1-3).

    """

    blur_sigma_px: tuple[float, float]
    noise_sigma: float
    right_gain: float
    right_offset: float

    @staticmethod
    def draw(rng: np.random.Generator) -> SensorModel:
        """Random sensor effects in the range of a pair of industrial CCD cameras."""
        sigma = float(rng.uniform(0.5, 0.8))
        gain = float(rng.uniform(0.025, 0.05)) * (1.0 if rng.random() < 0.5 else -1.0)
        offset = float(rng.uniform(1.0, 3.0)) * (1.0 if rng.random() < 0.5 else -1.0)
        return SensorModel(blur_sigma_px=(sigma, sigma + float(rng.uniform(-0.05, 0.05))),
                           noise_sigma=float(rng.uniform(1.5, 3.0)), right_gain=1.0 + gain,
                           right_offset=offset)

    def apply(self, grey: NDArray[np.float32], *, right: bool,
              rng: np.random.Generator) -> NDArray[np.uint8]:
        """Turn a noise-free image (H, W, 3) of grey levels into the camera's 8-bit image."""
        sigma = self.blur_sigma_px[1 if right else 0]
        image = np.asarray(cv2.GaussianBlur(grey, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                            borderType=cv2.BORDER_REFLECT), np.float32)
        if right:
            image = image * np.float32(self.right_gain) + np.float32(self.right_offset)
        image = image + np.asarray(rng.normal(0.0, self.noise_sigma, image.shape), np.float32)
        return quantize(image)


def quantize(grey: NDArray[np.float32]) -> NDArray[np.uint8]:
    """Round grey levels to 8 bits."""
    return np.clip(np.rint(grey), 0, 255).astype(np.uint8)

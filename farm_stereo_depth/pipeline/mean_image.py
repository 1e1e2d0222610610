"""Step 1: the inspected image, the mean of the R, G, B, S and V channels."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from .errors import ImageError

__all__ = ['Channels', 'as_rgb', 'five_channels']

_MEAN_WEIGHTS = np.full((1, 5), 0.2, np.float32)


@dataclass(frozen=True)
class Channels:
    """The five channels of an image and their mean, all on one 0..255 scale.

    Attributes
    ----------
    stack : ndarray of uint8, shape (H, W, 5)
        R, G, B, S, V (S and V from HSV, scaled to 0..255).
    mean : ndarray of float32, shape (H, W)
        ``(R + G + B + S + V) / 5``, the inspected image I_mean.
    mean_u8 : ndarray of uint8, shape (H, W)
        I_mean rounded to 8 bit, for the Canny detector.

    """

    stack: NDArray[np.uint8]
    mean: NDArray[np.float32]
    mean_u8: NDArray[np.uint8]


def as_rgb(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    """Return ``image`` as an HxWx3 uint8 RGB array.

    Accepts HxW (mono) or HxWx3 uint8. Raises :class:`ImageError` for anything else.
    """
    if not isinstance(image, np.ndarray):
        msg = f'an image must be a numpy array, got {type(image).__name__}'
        raise ImageError(msg)
    if image.dtype != np.uint8:
        msg = f'images must be uint8 (mono or RGB), got dtype {image.dtype}'
        raise ImageError(msg)
    if image.ndim == 2:
        return np.ascontiguousarray(np.repeat(image[:, :, None], 3, axis=2))
    if image.ndim == 3 and image.shape[2] == 3:
        return np.ascontiguousarray(image)
    msg = f'images must be HxW or HxWx3, got shape {image.shape}'
    raise ImageError(msg)


def five_channels(rgb: NDArray[np.uint8]) -> Channels:
    """Split an RGB image into R, G, B, S, V and their mean (step 1)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    red, green, blue = cv2.split(rgb)
    _, saturation, value = cv2.split(hsv)
    stack = np.asarray(cv2.merge([red, green, blue, saturation, value]), np.uint8)
    mean = np.asarray(cv2.transform(stack.astype(np.float32), _MEAN_WEIGHTS), np.float32)
    # convertScaleAbs rounds to nearest and saturates to 0..255.
    mean_u8 = np.asarray(cv2.convertScaleAbs(mean), np.uint8)
    return Channels(stack=stack, mean=mean, mean_u8=mean_u8)

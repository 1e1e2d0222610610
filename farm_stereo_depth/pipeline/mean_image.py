"""Step 1: the inspected image, the mean of the R, G, B, S and V channels.

Speed (640x480, this project's 2-core VM): the five channels are interleaved by one
``cv2.mixChannels`` into a reused buffer (~0.3 ms; ``cv2.merge`` of split planes made a fresh
array every frame). Their sum comes from a 5-wide box sum along the interleaved bytes (every
fifth value is a pixel's sum, picked by a nearest-neighbour resize), exact in uint16, ~0.6 ms;
the 8-bit mean is that sum times 0.2, rounded (a sum over 5 never ends in .5, so it equals the
float mean rounded, as before). The float mean (the sum times 0.2) is made only when asked for
(:attr:`Channels.mean`): the pipeline uses the 8-bit mean for Canny and the coarse pass and the
exact sum for the sub-pixel refinement (which ignores the scale; the float mean in its place gave
the same 15265 matches at 90.5% within 1 px on six farm scenes, the 8-bit mean 90.4%).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from . import kernels
from .errors import ImageError
from .kernels.channels import interleave_channels
from .workspace import Workspace

__all__ = ['Channels', 'as_rgb', 'five_channels']


@dataclass(frozen=True)
class Channels:
    """The five channels of an image and their mean, all on one 0..255 scale.

    Attributes
    ----------
    stack : ndarray of uint8, shape (H, W, 5)
        R, G, B, S, V (S and V from HSV, scaled to 0..255).
    mean_u8 : ndarray of uint8, shape (H, W)
        I_mean rounded to 8 bit, for the Canny detector and the coarse matching pass.
    sum_u16 : ndarray of uint16, shape (H, W)
        ``R + G + B + S + V``, exact: 5 I_mean.

    """

    stack: NDArray[np.uint8]
    mean_u8: NDArray[np.uint8]
    sum_u16: NDArray[np.uint16]

    @property
    def mean(self) -> NDArray[np.float32]:
        """``(R + G + B + S + V) / 5`` as float32, the inspected image I_mean (computed anew)."""
        return np.multiply(self.sum_u16, np.float32(0.2), dtype=np.float32)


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


def five_channels(rgb: NDArray[np.uint8], *, workspace: Workspace | None = None,
                  name: str = 'image') -> Channels:
    """Split an RGB image into R, G, B, S, V and their mean (step 1).

    With a ``workspace`` the arrays are its buffers under ``name`` (valid until the next call
    with that name); without one they are fresh.
    """
    height, width = rgb.shape[:2]

    def buffer(part: str, shape: tuple[int, ...], dtype: type = np.uint8) -> NDArray[Any]:
        if workspace is None:
            return np.empty(shape, dtype)
        return workspace.array(f'{name}.{part}', shape, dtype)

    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV, dst=buffer('hsv', (height, width, 3)))
    stack = buffer('stack', (height, width, 5))
    if kernels.enabled():
        total_u16 = buffer('sum', (height, width), np.uint16)
        mean = buffer('mean_u8', (height, width))
        interleave_channels(rgb, np.asarray(hsv, np.uint8), stack, total_u16, mean)
        return Channels(stack=stack, mean_u8=mean, sum_u16=total_u16)
    cv2.mixChannels([rgb, hsv], [stack], _TO_STACK)
    # Box sums of 5 consecutive bytes: at 5 x (x = 0 .. W-1) the five channels of pixel x.
    runs = cv2.boxFilter(stack.reshape(height, width * 5), cv2.CV_16U, (5, 1),
                         dst=buffer('runs', (height, width * 5), np.uint16), anchor=(0, 0),
                         normalize=False, borderType=cv2.BORDER_REPLICATE)
    total = cv2.resize(runs, (width, height), dst=buffer('sum', (height, width), np.uint16),
                       interpolation=cv2.INTER_NEAREST)
    # convertScaleAbs rounds to nearest and saturates to 0..255.
    mean_u8 = cv2.convertScaleAbs(total, dst=buffer('mean_u8', (height, width)), alpha=0.2)
    return Channels(stack=stack, mean_u8=np.asarray(mean_u8, np.uint8),
                    sum_u16=np.asarray(total, np.uint16))


#: mixChannels pairs: R, G, B of the RGB image, then S and V (channels 4, 5 of rgb + hsv).
_TO_STACK = [0, 0, 1, 1, 2, 2, 4, 3, 5, 4]

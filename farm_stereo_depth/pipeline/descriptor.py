"""Step 4: the 5x8 box-mean descriptor.

For each channel, eight box means of the 5x5 neighbourhood of the point (x right, y down), laid
out ``v1 v2 v3 / v8 . v4 / v7 v6 v5``: the four corners are 2x2, the top and bottom middles 3 wide
and 2 high, the left and right middles 2 wide and 3 high. With 5 channels (R, G, B, S, V) that is
a 40-value vector. There is no orientation and no scale: the rig is parallel.

Box means are read from box-filtered maps of the whole image, so a descriptor anywhere costs eight
look-ups per channel. ``normalize`` makes the descriptor invariant to a gain and an offset
difference between the cameras (subtract each channel's mean of its 8 values, divide by their
standard deviation). This module is the reference (the known-answer tests check it); the
pipeline computes the same values at its points only, much faster, in :mod:`.fine`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from .kernels.match import FLAT_STD, PAD_PX

__all__ = ['BOXES', 'PAD_PX', 'BoxMaps', 'box_maps', 'dense_descriptors', 'descriptors_at',
           'normalize', 'valid_support']

#: (dx, dy, width, height) of the top-left corner and size of v1 .. v8, relative to the point.
BOXES = (
    (-2, -2, 2, 2),  # v1, top left
    (-1, -2, 3, 2),  # v2, top middle
    (1, -2, 2, 2),   # v3, top right
    (1, -1, 2, 3),   # v4, right middle
    (1, 1, 2, 2),    # v5, bottom right
    (-1, 1, 3, 2),   # v6, bottom middle
    (-2, 1, 2, 2),   # v7, bottom left
    (-2, -1, 2, 3),  # v8, left middle
)


@dataclass(frozen=True)
class BoxMaps:
    """Box-mean maps of an image padded by :data:`PAD_PX`, one per box size.

    ``maps[(w, h)][y + PAD_PX, x + PAD_PX, c]`` is the mean of channel ``c`` over
    ``x .. x+w-1, y .. y+h-1``.
    """

    maps: dict[tuple[int, int], NDArray[np.float32]]
    height: int
    width: int


def box_maps(channels: NDArray[np.uint8] | NDArray[np.float32]) -> BoxMaps:
    """Box-filter ``channels`` (H, W) or (H, W, C) for every box size of the descriptor."""
    height, width = channels.shape[:2]
    padded = cv2.copyMakeBorder(channels, PAD_PX, PAD_PX, PAD_PX, PAD_PX, cv2.BORDER_REPLICATE)
    if padded.ndim == 2:
        padded = padded[:, :, None]
    maps: dict[tuple[int, int], NDArray[np.float32]] = {}
    for _, _, w, h in BOXES:
        if (w, h) not in maps:
            filtered = cv2.boxFilter(padded, cv2.CV_32F, (w, h), anchor=(0, 0),
                                     normalize=True, borderType=cv2.BORDER_REPLICATE)
            maps[(w, h)] = np.asarray(filtered, np.float32).reshape(padded.shape)
    return BoxMaps(maps=maps, height=height, width=width)


def valid_support(xs: NDArray[np.integer], ys: NDArray[np.integer], *, width: int,
                  height: int) -> NDArray[np.bool_]:
    """Tell where the 5x5 neighbourhood of (x, y) lies inside the image."""
    return ((xs >= PAD_PX) & (xs < width - PAD_PX) & (ys >= PAD_PX) & (ys < height - PAD_PX))


def descriptors_at(maps: BoxMaps, xs: NDArray[np.integer],
                   ys: NDArray[np.integer]) -> NDArray[np.float32]:
    """Descriptors at integer points; ``xs`` and ``ys`` of any common shape S.

    Returns
    -------
    ndarray of float32, shape S + (8, C)
        ``[..., k, c]`` is box mean ``v(k+1)`` of channel ``c``.

    """
    any_map = next(iter(maps.maps.values()))
    padded_width, channels = any_map.shape[1], any_map.shape[2]
    base = (np.asarray(ys, np.int64) + PAD_PX) * padded_width + (np.asarray(xs, np.int64) + PAD_PX)
    base = base.ravel()
    out = np.empty((base.shape[0], 8, channels), np.float32)
    for k, (dx, dy, w, h) in enumerate(BOXES):
        flat = maps.maps[(w, h)].reshape(-1, channels)
        out[:, k, :] = flat.take(base + (dy * padded_width + dx), axis=0)
    return out.reshape(np.shape(xs) + (8, channels))


def dense_descriptors(maps: BoxMaps, channel: int = 0) -> NDArray[np.float32]:
    """Descriptor values of one channel at every pixel, shape (H, W, 8)."""
    out = np.empty((maps.height, maps.width, 8), np.float32)
    for k, (dx, dy, w, h) in enumerate(BOXES):
        y0 = PAD_PX + dy
        x0 = PAD_PX + dx
        out[:, :, k] = maps.maps[(w, h)][y0:y0 + maps.height, x0:x0 + maps.width, channel]
    return out


def normalize(descriptors: NDArray[np.float32]) -> NDArray[np.float32]:
    """Normalize each channel's 8 values to zero mean and unit standard deviation.

    ``descriptors`` has shape S + (8, C). A flat channel (standard deviation under half a grey
    level) is divided by that floor instead, so noise is not blown up.
    """
    mean = descriptors.mean(axis=-2, keepdims=True)
    centred = descriptors - mean
    std = np.sqrt((centred * centred).mean(axis=-2, keepdims=True))
    return np.asarray(centred / np.maximum(std, FLAT_STD), np.float32)

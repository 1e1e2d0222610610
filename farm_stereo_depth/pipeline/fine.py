"""The fine pass of the improved matcher: the 40-value descriptor at a few points, fast.

The descriptor is that of step 4 (:mod:`.descriptor`): 8 box means of the 5x5 neighbourhood in
each of the 5 channels, normalized per channel against gain and offset, compared by the mean
absolute difference. The fine pass needs it only at the left points and at the two coarse
finalists of each (~3 N = 15000 descriptors for ~5000 points), so it is computed there and
nowhere else (times: 640x480, this project's 2-core VM):

* The 5x5 neighbourhoods (5 channels interleaved, 5 rows of 25 bytes) of all the points are
  copied by one fancy index of a strided view of the image; row sums, then column sums of those,
  are ``cv2.add`` calls on column ranges of that copy, each box written straight into its place
  of the (P, 40) uint16 sums (~1.5 ms for 10000 points). Dense uint16 box-sum maps of both
  images (five ``cv2.add`` over the (H, 5 W) planes, then a ``np.take`` of 40 values a point)
  took ~4 ms in the pipeline, and float box filters of the 5-channel images ~9 ms.
* Descriptors are laid out (8, 5, P), point last and in C order, so that the normalization over
  the 8 values and the cost over the 40 are sums of contiguous slabs. The transpose of the sums
  is ``cv2.transpose`` (numpy's product of a transposed view keeps the transposed layout, and
  every reduction then strides through memory: 4.8 ms instead of 1.9 ms for 10000 points).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from .descriptor import BOXES, PAD_PX
from .kernels.match import FLAT_STD

__all__ = ['FineImage', 'fine_costs', 'fine_descriptors', 'fine_image']

#: Channels of the descriptor (R, G, B, S, V).
CHANNELS = 5


@dataclass(frozen=True)
class FineImage:
    """What the fine pass reads of an image: its five channels, interleaved.

    Attributes
    ----------
    stack : ndarray of uint8, shape (H, W, 5)
        R, G, B, S, V (see :class:`.mean_image.Channels`).

    """

    stack: NDArray[np.uint8]

    @property
    def width(self) -> int:
        """Image width in px."""
        return int(self.stack.shape[1])

    @property
    def height(self) -> int:
        """Image height in px."""
        return int(self.stack.shape[0])


def fine_image(stack: NDArray[np.uint8]) -> FineImage:
    """Return the fine pass's view of a 5-channel image (H, W, 5) uint8 (nothing precomputed)."""
    return FineImage(stack=stack)


def _box_sums(stack: NDArray[np.uint8], xs: NDArray[np.int64],
              ys: NDArray[np.int64]) -> NDArray[np.uint16]:
    """Sum the 8 boxes x 5 channels of the 5x5 neighbourhoods at (xs, ys) (P,): (P, 40)."""
    height, width, channels = stack.shape
    row = 5 * channels                                  # one neighbourhood row: 5 px x 5 ch
    view = as_strided(stack, shape=(height - 4, width - 4, 5, row),
                      strides=(stack.strides[0], stack.strides[1], stack.strides[0], 1),
                      writeable=False)
    patches = view[ys - PAD_PX, xs - PAD_PX]           # (P, 5 rows, 25), a copy
    add = cv2.add
    u16 = cv2.CV_16U
    # Row sums: rows 0-1 (top boxes), 3-4 (bottom), 1-3 (the middle boxes).
    top = add(patches[:, 0], patches[:, 1], dtype=u16)
    bottom = add(patches[:, 3], patches[:, 4], dtype=u16)
    middle = add(add(patches[:, 1], patches[:, 2], dtype=u16), patches[:, 3], dtype=u16)

    out = np.empty((patches.shape[0], len(BOXES) * channels), np.uint16)
    for k, (dx, dy, w, _) in enumerate(BOXES):
        rows = top if dy == -2 else bottom if dy == 1 else middle
        first = channels * (dx + PAD_PX)

        def column(j: int, rows: NDArray[Any] = rows, first: int = first) -> NDArray[Any]:
            return rows[:, first + channels * j:first + channels * (j + 1)]

        # Column sums of the box, written straight into its place in ``out``.
        target = out[:, channels * k:channels * (k + 1)]
        if w == 2:
            add(column(0), column(1), dst=target)
        else:
            add(add(column(0), column(1)), column(2), dst=target)
    return out


def fine_descriptors(image: FineImage, xs: NDArray[np.int64], ys: NDArray[np.int64],
                     normalization: str) -> NDArray[np.float32]:
    """Descriptors at pixels with a full 5x5 neighbourhood, shape (8, 5) + xs.shape.

    ``[k, c, ...]`` is box mean v(k+1) of channel c, then normalized: 'zero_mean_unit' (zero
    mean and unit standard deviation over the 8 values of each channel, a flat channel divided
    by half a grey level instead), 'zero_mean', or 'none'.
    """
    shape = np.shape(xs)
    sums = _box_sums(image.stack, np.asarray(xs, np.int64).reshape(-1),
                     np.asarray(ys, np.int64).reshape(-1))
    # Point last, C order (numpy would keep the transposed layout, and every reduction over the
    # 8 boxes would then stride through memory: ~6x slower).
    desc = np.multiply(np.asarray(cv2.transpose(sums), np.uint16), _SCALE, dtype=np.float32)
    desc = desc.reshape(len(BOXES), CHANNELS, -1)
    if normalization != 'none':
        mean = desc.sum(axis=0)
        mean *= 1.0 / len(BOXES)
        desc -= mean
        if normalization == 'zero_mean_unit':
            var = np.einsum('kcp,kcp->cp', desc, desc)
            var *= 1.0 / len(BOXES)
            np.sqrt(var, out=var)
            np.maximum(var, FLAT_STD, out=var)
            desc /= var
    return desc.reshape((len(BOXES), CHANNELS) + shape)


#: 1 / area of each box, per row of the (40, P) sums.
_SCALE = np.repeat(np.array([1.0 / (w * h) for _, _, w, h in BOXES], np.float32),
                   CHANNELS)[:, None]


def fine_costs(src: NDArray[np.float32], image: FineImage, xs: NDArray[np.int64],
               ys: NDArray[np.int64], normalization: str) -> NDArray[np.float32]:
    """Mean absolute difference of descriptors ``src`` (8, 5, N) and those at (N, K) pixels.

    Returns (N, K) float32; a pixel without a full neighbourhood costs infinity.
    """
    inside = (xs >= PAD_PX) & (xs < image.width - PAD_PX)
    clipped = np.clip(xs, PAD_PX, image.width - PAD_PX - 1)
    dst = fine_descriptors(image, clipped.T, np.asarray(ys).T, normalization)  # (8, 5, K, N)
    dst -= src[:, :, None, :]
    np.abs(dst, out=dst)
    costs = dst.reshape(-1, dst.shape[2] * dst.shape[3]).sum(axis=0)
    costs *= 1.0 / (len(BOXES) * CHANNELS)
    result = np.ascontiguousarray(costs.reshape(dst.shape[2], dst.shape[3]).T)
    result[~inside] = np.inf
    return np.asarray(result, np.float32)

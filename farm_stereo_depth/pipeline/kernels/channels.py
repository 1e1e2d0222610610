"""Step 1 in one pass: the five channels interleaved, their exact sum and 8-bit mean.

The numpy version (:func:`..mean_image.five_channels`) makes the same three arrays with four
OpenCV calls, each a pass over the image; here one loop reads each pixel's R, G, B, S and V once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['interleave_channels']


@compiled
def interleave_channels(rgb: NDArray[np.uint8], hsv: NDArray[np.uint8],
                        stack: NDArray[np.uint8], total: NDArray[np.uint16],
                        mean: NDArray[np.uint8]) -> None:
    """Fill ``stack`` (H, W, 5) with R, G, B, S, V, ``total`` with their sum, ``mean`` rounded.

    ``rgb`` and ``hsv`` are (H, W, 3). The mean is the sum / 5 rounded to nearest (a sum over 5
    is never halfway between two integers).
    """
    height, width = total.shape
    for y in range(height):
        for x in range(width):
            r = rgb[y, x, 0]
            g = rgb[y, x, 1]
            b = rgb[y, x, 2]
            s = hsv[y, x, 1]
            v = hsv[y, x, 2]
            stack[y, x, 0] = r
            stack[y, x, 1] = g
            stack[y, x, 2] = b
            stack[y, x, 3] = s
            stack[y, x, 4] = v
            t = np.int32(r) + np.int32(g) + np.int32(b) + np.int32(s) + np.int32(v)
            total[y, x] = t
            mean[y, x] = (t + 2) // 5

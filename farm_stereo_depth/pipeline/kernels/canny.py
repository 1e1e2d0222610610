"""Canny's two halves as loops (see :class:`..features.CannyMaxima`).

OpenCV's ``Canny(dx, dy, low, high, L2gradient=True)`` suppresses non-maxima, then follows the
edges by hysteresis, for one pair of thresholds. The suppression depends on the thresholds only
through a first test (magnitude above ``low``) that does not change which pixels are maxima, so
a threshold search splits it: :func:`suppress` marks every maximum of the image once, and
:func:`hysteresis` then answers each pair of thresholds from those marks alone.

The rules are OpenCV's (4.x and 5.x): squared integer magnitudes ``dx*dx + dy*dy`` in int32
(which wraps at dx = dy = -32768, as OpenCV's does); the gradient's sector from ``|dy| << 15``
against ``|dx|`` times tan(22.5 deg) and tan(67.5 deg) in fixed point with 15 fractional bits
(int32 arithmetic, the wrap of the 67.5 deg bound at large ``|dx|`` included); a pixel is a
maximum when its magnitude is above the neighbour before it and not below the one after it
across a horizontal or vertical edge (``m > prev and m >= next``), and above both across a
diagonal one, the diagonal picked by the signs of dx and dy; pixels outside the image have
magnitude 0 and are never edges. Hysteresis keeps the maxima above ``low`` 8-connected, through
such maxima, to one above ``high``.

Speed (640x480 textured image, 2-core VM, min of 40 runs): :func:`suppress` ~0.27 ms (its
loop is branch-free selects, which the compiler vectorizes), :func:`hysteresis` ~0.28 ms for
19700 edges among 64000 maxima above ``low``, against ~1.0 to 1.3 ms for one ``cv2.Canny``.
The hysteresis queues every strong pixel first and then grows all the edges at once, breadth
first, with branch-free neighbour tests, so that successive steps do not wait on each other (a
depth-first walk from one strong pixel at a time took ~0.35 ms, ~0.5 ms with a branch per
neighbour). A visited maximum's mark m becomes ``-m - 2`` (restored before returning), and the
edges are read back in row-major order from a bitmap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['NOT_MAXIMUM', 'hysteresis', 'padded_stride', 'suppress']

#: The mark of a pixel that is not a maximum (or is outside the image).
NOT_MAXIMUM = -2147483648

#: tan(22.5 deg) with 15 fractional bits, rounded.
_TG22 = 13573
_SHIFT = 15
_INT32_MAX = 2147483647
_WRAP = 4294967296

_DE_BRUIJN = 0x03F79D71B4CB0A89
#: Bit index of each power of two 2**i, by ``(2**i * _DE_BRUIJN mod 2**64) >> 58``.
_BIT_INDEX = np.zeros(64, np.int64)
for _i in range(64):
    _BIT_INDEX[(((1 << _i) * _DE_BRUIJN) & (2**64 - 1)) >> 58] = _i
del _i


def padded_stride(width: int) -> int:
    """Row length of the marks of an image ``width`` px wide: W + 2, rounded up to 64."""
    return (width + 2 + 63) // 64 * 64


@compiled
def _magnitudes(dx: NDArray[np.int16], dy: NDArray[np.int16], out: NDArray[np.int32]) -> None:
    """Squared magnitudes of one row into ``out[1:-1]`` (int32, wrapping as OpenCV's)."""
    one = np.uint64(1)
    for i in range(dx.shape[0]):
        x = np.uint64(i)  # unsigned indices: no negative-index handling in the loops
        gx = np.int32(dx[x])
        gy = np.int32(dy[x])
        out[x + one] = gx * gx + gy * gy


@compiled
def _maxima_row(dx: NDArray[np.int16], dy: NDArray[np.int16], above: NDArray[np.int32],
                row: NDArray[np.int32], below: NDArray[np.int32],
                out: NDArray[np.int32]) -> None:
    """Write the marks of one row: its magnitude where a maximum, else :data:`NOT_MAXIMUM`.

    ``above``, ``row`` and ``below`` are the magnitudes of the row and its neighbours, padded
    by one 0 at each end.
    """
    one = np.uint64(1)
    two = np.uint64(2)
    for i in range(dx.shape[0]):
        x = np.uint64(i)
        m = np.int64(row[x + one])
        gx = np.int64(dx[x])
        gy = np.int64(dy[x])
        ax = abs(gx)
        ay = abs(gy) << _SHIFT
        tg22x = ax * _TG22
        tg67x = tg22x + (ax << (_SHIFT + 1))
        tg67x = tg67x - _WRAP if tg67x > _INT32_MAX else tg67x
        horizontal = (m > row[x]) & (m >= row[x + two])
        vertical = (m > above[x + one]) & (m >= below[x + one])
        falling = (m > above[x]) & (m > below[x + two])  # dx and dy of one sign
        rising = (m > above[x + two]) & (m > below[x])
        diagonal = rising if (gx ^ gy) < 0 else falling
        keep = horizontal if ay < tg22x else (vertical if ay > tg67x else diagonal)
        out[x] = m if keep & (m >= 0) else NOT_MAXIMUM


@compiled
def suppress(dx: NDArray[np.int16], dy: NDArray[np.int16], stride: int,
             marks: NDArray[np.int32]) -> None:
    """Canny's non-maximum suppression of an image.

    ``marks`` is the image padded by one pixel on each side, rows of ``stride`` values
    (:func:`padded_stride`), pixel (x, y) at ``(y + 1) * stride + x + 1``: the squared magnitude
    of each maximum, :data:`NOT_MAXIMUM` elsewhere, the padding included. The magnitude of a
    maximum is at least 0 (the wrapped magnitude of dx = dy = -32768 is never above a
    threshold, in OpenCV either).
    """
    height, width = dx.shape
    above = np.zeros(width + 2, np.int32)
    row = np.zeros(width + 2, np.int32)
    below = np.zeros(width + 2, np.int32)
    marks[:stride] = NOT_MAXIMUM
    marks[(height + 1) * stride:] = NOT_MAXIMUM
    if height > 0:
        _magnitudes(dx[0], dy[0], row)
    for y in range(height):
        if y + 1 < height:
            _magnitudes(dx[y + 1], dy[y + 1], below)
        else:
            below[:] = 0
        base = (y + 1) * stride
        marks[base] = NOT_MAXIMUM
        marks[base + width + 1:base + stride] = NOT_MAXIMUM
        _maxima_row(dx[y], dy[y], above, row, below, marks[base + 1:base + 1 + width])
        above, row, below = row, below, above


@compiled
def _visit(marks: NDArray[np.int32], q: np.uint64, low: int, queue: NDArray[np.uint64],
           tail: int) -> int:
    """Queue ``q`` if a maximum above ``low`` not visited yet, marked then; return the tail."""
    v = marks[q]
    weak = v > low
    marks[q] = -v - 2 if weak else v
    queue[tail] = q
    return tail + int(weak)


@compiled
def hysteresis(marks: NDArray[np.int32], stride: int, height: int, width: int, low: int,
               high: int, queue: NDArray[np.uint64],
               visited: NDArray[np.uint64]) -> NDArray[np.int32]:
    """Canny's hysteresis over the marks of :func:`suppress`: the edges' x, y, row-major.

    ``low <= high`` are OpenCV's integer thresholds of the squared magnitude. ``queue`` is
    scratch of H * W + 1 values; ``visited`` a bitmap of the marks, bit ``p % 64`` of word
    ``p // 64`` for the mark at ``p`` (``marks.size / 64`` words), all 0. The marks and the
    bitmap are as they were on return. A visited pixel's mark m becomes ``-m - 2``, below -1,
    so below ``low`` once that is raised to -1 (which changes nothing: no maximum is below 0).
    """
    low = max(low, -1)
    high = max(high, low)
    one = np.uint64(1)
    bit = np.uint64(63)
    tail = 0
    for y in range(height):
        base = (y + 1) * stride + 1
        for x in range(width):
            p = np.uint64(base + x)
            v = marks[p]
            if v > high:
                marks[p] = -v - 2
                queue[tail] = p
                tail += 1
    step = np.uint64(stride)  # one row down
    step_minus = np.uint64(stride - 1)
    step_plus = np.uint64(stride + 1)
    head = 0
    while head < tail:
        c = queue[head]
        head += 1
        visited[c >> np.uint64(6)] |= one << (c & bit)
        tail = _visit(marks, c - step_plus, low, queue, tail)
        tail = _visit(marks, c - step, low, queue, tail)
        tail = _visit(marks, c - step_minus, low, queue, tail)
        tail = _visit(marks, c - one, low, queue, tail)
        tail = _visit(marks, c + one, low, queue, tail)
        tail = _visit(marks, c + step_minus, low, queue, tail)
        tail = _visit(marks, c + step, low, queue, tail)
        tail = _visit(marks, c + step_plus, low, queue, tail)
    out = np.empty((tail, 2), np.int32)
    words = stride // 64
    zero = np.uint64(0)
    de_bruijn = np.uint64(_DE_BRUIJN)
    top_six = np.uint64(58)
    count = 0
    for y in range(height):
        first = (y + 1) * words
        for j in range(words):
            w = visited[first + j]
            if w == zero:
                continue
            visited[first + j] = zero
            while w != zero:
                lowest = w & (zero - w)
                x = j * 64 + _BIT_INDEX[(lowest * de_bruijn) >> top_six] - 1
                p = (y + 1) * stride + x + 1
                marks[p] = -marks[p] - 2
                out[count, 0] = x
                out[count, 1] = y
                count += 1
                w ^= lowest
    return out

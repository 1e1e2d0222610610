"""The dense stage's binary descriptor as loops across each row (see :mod:`..boxbits`).

Every bit compares two integer sums read from the padded 3x3 box sums (or a box sum, times 25,
with the sum of all 25 boxes), so the compiled and numpy versions give the same words bit for
bit. The loops run along a row with the bit fixed, over int16 values, which the compiler turns
into vector compares: sixteen bits make one uint16 per pixel, and the four of a pixel are joined
into its 64-bit word at the end of the row.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .jit import compiled

__all__ = ['BOX_PX', 'GRID', 'REACH_PX', 'WORDS', 'box_bits_kernel', 'box_sums_kernel',
           'pair_table', 'texture_kernel']

#: Side of each box, px.
BOX_PX = 3
#: Boxes per side of the grid around a pixel (odd: the pixel's own box is the centre).
GRID = 5
#: How far the grid reaches from its centre pixel, px (the window is 2 * REACH_PX + 1 wide).
REACH_PX = (GRID // 2) * BOX_PX + BOX_PX // 2
#: 64-bit words per descriptor.
WORDS = 1
#: Box index standing for the mean of all boxes of the grid.
MEAN = -1


def pair_table() -> NDArray[np.int64]:
    """List the descriptor's comparisons, one row per bit: (box a, box b); b = -1: the mean.

    Box ``k`` is grid column ``k % GRID``, row ``k // GRID``. Bits 0 .. 12: every other box (a
    checkerboard) against the mean of all 25; then each box against the box two to its right
    and two below it (30), four to its right and four below (10), and every third of the
    pairs of diagonal neighbours (11): 64 bits.
    """
    def box(i: int, j: int) -> int:
        return j * GRID + i

    def steps(*offsets: tuple[int, int]) -> list[tuple[int, int]]:
        found = []
        for di, dj in offsets:
            for j in range(GRID):
                for i in range(GRID):
                    if 0 <= i + di < GRID and 0 <= j + dj < GRID:
                        found.append((box(i, j), box(i + di, j + dj)))
        return found

    pairs = [(k, MEAN) for k in range(0, GRID * GRID, 2)]
    pairs += steps((2, 0), (0, 2)) + steps((4, 0), (0, 4)) + steps((1, 1), (-1, 1))[::3]
    table = np.asarray(pairs, np.int64)
    if table.shape[0] != 64 * WORDS:  # pragma: no cover - fixed by the constants above
        raise ValueError('the pair table does not fill the descriptor word')
    return table


@compiled
def box_sums_kernel(image: NDArray[np.uint8], pad: int, out: NDArray[np.int16]) -> None:
    """3x3 box sums of ``image`` (H, W) at every pixel, into ``out`` (H + 2 pad, W + 2 pad).

    ``out[y + pad, x + pad]`` is the sum over x-1..x+1, y-1..y+1 of the image with its border
    replicated, for every x, y from ``-pad`` to ``W - 1 + pad`` (``H - 1 + pad``): the sums of
    the replicated image, so a box reaching past the image repeats its edge.
    """
    height, width = image.shape
    out_h, out_w = out.shape
    # Horizontal 3-sums of every image row, at the padded columns.
    line = np.empty(out_w + 2, np.int16)
    across = np.empty((height, out_w), np.int16)
    for y in range(height):
        for i in range(out_w + 2):
            line[i] = image[y, min(max(i - pad - 1, 0), width - 1)]
        for ox in range(out_w):
            across[y, ox] = line[ox] + line[ox + 1] + line[ox + 2]
    for oy in range(out_h):
        r0 = across[min(max(oy - pad - 1, 0), height - 1)]
        r1 = across[min(max(oy - pad, 0), height - 1)]
        r2 = across[min(max(oy - pad + 1, 0), height - 1)]
        target = out[oy]
        for ox in range(out_w):
            target[ox] = r0[ox] + r1[ox] + r2[ox]


@compiled
def box_bits_kernel(sums: NDArray[np.int16], pad: int, table: NDArray[np.int64],
                    out: NDArray[np.uint64]) -> None:
    """Write the descriptor word (H, W) of every pixel from the padded box sums.

    ``sums`` is :func:`box_sums_kernel`'s output (int16: a 3x3 sum is at most 2295) with
    ``pad >= REACH_PX - 1``; ``table`` is :func:`pair_table`. Bit ``b`` is set when box a's
    sum is greater than box b's (times 25 against the sum of all 25 boxes when b is the
    mean: the same as being greater than that sum // 25, an int16 like the others).
    """
    height, width = out.shape
    boxes = GRID * GRID
    half = GRID // 2
    count = table.shape[0]
    padded = sums.shape[0]
    # Every padded row's sums of its 5 boxes across (int16: at most 5 * 2295), so that the
    # sum of all 25 boxes of a pixel is 5 additions, not 25.
    across = np.empty((padded, width), np.int16)
    for r in range(padded):
        line = sums[r]
        target = across[r]
        for x in range(width):
            target[x] = 0
        for i in range(GRID):
            start = pad + (i - half) * BOX_PX
            part = line[start:start + width]
            for x in range(width):
                target[x] += part[x]
    mean = np.empty(width, np.int16)
    total = np.empty(width, np.int32)
    # 16 bits per uint16 plane: the compares are of int16 values, and results of their width
    # keep the loops in vector code.
    planes = np.empty((4, width), np.uint16)
    dx = np.empty(boxes, np.int64)
    dy = np.empty(boxes, np.int64)
    for k in range(boxes):
        dx[k] = (k % GRID - half) * BOX_PX
        dy[k] = (k // GRID - half) * BOX_PX
    for y in range(height):
        total[:] = 0
        for j in range(GRID):
            part = across[y + pad + (j - half) * BOX_PX]
            for x in range(width):
                total[x] += np.int32(part[x])
        for x in range(width):
            mean[x] = np.int16(total[x] // boxes)
        planes[:] = 0
        for b in range(count):
            a = table[b, 0]
            # Slices, so that the loops index from 0 and compile to vector code (an index
            # that may be negative costs a wrap-around check per element).
            line_a = sums[y + pad + dy[a], pad + dx[a]:pad + dx[a] + width]
            target = planes[b // 16]
            bit = np.uint16(1 << (b % 16))
            if table[b, 1] < 0:
                line_c = mean
            else:
                c = table[b, 1]
                line_c = sums[y + pad + dy[c], pad + dx[c]:pad + dx[c] + width]
            # a > c exactly when c - a is negative (both at most 2295 in size: no
            # overflow): its sign, spread over 16 bits, masks the bit. In int16 throughout,
            # 16 pixels a vector instruction; the compare and select took 2.4 times as long.
            for x in range(width):
                difference = np.int16(line_c[x] - line_a[x])
                target[x] |= np.uint16(difference >> np.int16(15)) & bit
        words = out[y]
        for x in range(width):
            words[x] = (np.uint64(planes[0, x]) | (np.uint64(planes[1, x]) << np.uint64(16))
                        | (np.uint64(planes[2, x]) << np.uint64(32))
                        | (np.uint64(planes[3, x]) << np.uint64(48)))


@compiled
def texture_kernel(sums: NDArray[np.int16], pad: int, least: int,
                   out: NDArray[np.bool_]) -> None:
    """Mark the pixels (H, W) whose window holds at least ``least`` of box-sum steps.

    A pixel's step is ``|S(x+1, y) - S(x, y)| + |S(x, y+1) - S(x, y)|`` of the 3x3 box sums S
    (0 across the last column and row); its window's is the sum of the steps over the
    (2 REACH_PX + 1)^2 pixels around it, the border replicated. ``sums`` as for
    :func:`box_bits_kernel`. Sums of a row along the window, then of those down it.
    """
    height, width = out.shape
    reach = REACH_PX
    steps = np.zeros((height, width), np.int32)
    for y in range(height):
        row = sums[y + pad, pad:pad + width]
        below = sums[min(y + 1, height - 1) + pad, pad:pad + width]
        target = steps[y]
        for x in range(width - 1):
            target[x] = abs(np.int32(row[x + 1]) - np.int32(row[x]))
        if y < height - 1:
            for x in range(width):
                target[x] += abs(np.int32(below[x]) - np.int32(row[x]))
    across = np.empty((height, width), np.int32)
    for y in range(height):
        source = steps[y]
        target = across[y]
        total = 0
        for k in range(-reach, reach + 1):
            total += source[min(max(k, 0), width - 1)]
        for x in range(width):
            target[x] = total
            total += source[min(x + reach + 1, width - 1)] - source[max(x - reach, 0)]
    column = np.empty(width, np.int32)
    column[:] = 0
    for k in range(-reach, reach + 1):
        line = across[min(max(k, 0), height - 1)]
        for x in range(width):
            column[x] += line[x]
    for y in range(height):
        target = out[y]
        for x in range(width):
            target[x] = column[x] >= least
        add = across[min(y + reach + 1, height - 1)]
        drop = across[max(y - reach, 0)]
        for x in range(width):
            column[x] += add[x] - drop[x]

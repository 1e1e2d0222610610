"""Table look-ups and seeded value noise, both through OpenCV's remap.

Everything the renderer evaluates per ray (the terrain's height, its materials, the textures)
is a bilinear or bicubic look-up in a small table, which :func:`lookup` does for arrays of any
shape. :class:`ValueNoise` is a random lattice looked up with wrap-around, the building block of
the procedural textures: it is a deterministic function of world coordinates, so that both
cameras see the same surface.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['ValueNoise', 'lookup', 'smooth_random_1d', 'smoothstep']

_CUBIC_FROM_M = 0.03  # octaves of shorter wavelength are interpolated bilinearly
_LINEAR_SCALE = 1.28  # deviation of bicubic over bilinear interpolation of a random lattice
_ROW = 1024  # remap wants maps narrower than 32767 px: long arrays are folded into rows of this.


def lookup(table: NDArray[np.float32], col: NDArray[np.float32], row: NDArray[np.float32], *,
           cubic: bool = False, wrap: bool = False) -> NDArray[np.float32]:
    """Interpolate ``table`` at fractional (column, row) indices.

    Parameters
    ----------
    table : ndarray of float32, shape (rows, cols) or (rows, cols, channels)
        At most 4 channels.
    col, row : ndarray of float32, any shape (the same)
        Indices; outside the table the border is replicated (or wrapped with ``wrap``).
    cubic : bool
        Bicubic instead of bilinear interpolation.
    wrap : bool
        Wrap around the table's edges (periodic tables).

    Returns
    -------
    ndarray of float32
        Shape of ``col``, plus the channel axis when ``table`` has one.

    """
    shape = col.shape
    mx = np.ascontiguousarray(col, np.float32)
    my = np.ascontiguousarray(row, np.float32)
    size = mx.size
    if mx.ndim != 2 or mx.shape[1] >= 32767 or mx.shape[0] >= 32767:
        rows = max(1, math.ceil(size / _ROW))
        pad = rows * _ROW - size
        mx = np.concatenate([mx.ravel(), np.zeros(pad, np.float32)]).reshape(rows, _ROW)
        my = np.concatenate([my.ravel(), np.zeros(pad, np.float32)]).reshape(rows, _ROW)
    interpolation = cv2.INTER_CUBIC if cubic else cv2.INTER_LINEAR
    border = cv2.BORDER_WRAP if wrap else cv2.BORDER_REPLICATE
    out = np.asarray(cv2.remap(table, mx, my, interpolation, borderMode=border), np.float32)
    channels = out.shape[2:] if out.ndim == 3 else ()
    return out.reshape(-1, *channels)[:size].reshape(*shape, *channels)


def smoothstep(edge0: float, edge1: float, x: NDArray[np.float32]) -> NDArray[np.float32]:
    """0 below ``edge0``, 1 above ``edge1``, a C1 cubic between."""
    t = np.clip((x - np.float32(edge0)) * np.float32(1.0 / (edge1 - edge0)), 0.0, 1.0)
    return np.asarray(t * t * (3.0 - 2.0 * t), np.float32)


def smooth_random_1d(rng: np.random.Generator, count: int, spacing: float,
                     correlation: float) -> NDArray[np.float64]:
    """``count`` samples, ``spacing`` apart, of smooth zero-mean noise of unit deviation.

    ``correlation`` is the length (same unit as ``spacing``) over which the noise varies.
    """
    sigma = max(correlation / spacing, 0.5)
    pad = int(4 * sigma) + 1
    raw = rng.standard_normal(count + 2 * pad)
    kernel = np.exp(-0.5 * (np.arange(-pad, pad + 1) / sigma) ** 2)
    smooth = np.convolve(raw, kernel / kernel.sum(), mode='same')[pad:pad + count]
    std = float(np.std(smooth))
    return np.asarray((smooth - smooth.mean()) / (std if std > 0 else 1.0), np.float64)


class ValueNoise:
    """Smooth noise of zero mean on the plane: a random lattice, interpolated.

    Its standard deviation is about 1.15, bicubic (or, for fine octaves, scaled bilinear).

    One instance holds one lattice; :meth:`octave` looks it up at one wavelength, rotated and
    offset so that octaves of the same lattice are unrelated.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the lattice (so the noise is fixed by the seed).
    size : int
        Lattice cells along each side; the noise repeats every ``size`` wavelengths.

    """

    def __init__(self, rng: np.random.Generator, size: int = 1024) -> None:
        lattice = rng.random((size, size), dtype=np.float32) - np.float32(0.5)
        # Unit standard deviation after interpolation (bicubic smooths the lattice a little).
        self._lattice = np.asarray(lattice * np.float32(math.sqrt(12.0) * 1.35), np.float32)
        self._size = size
        self._offsets = rng.random((64, 2)) * size
        self._angles = rng.random(64) * math.pi

    def octave(self, x: NDArray[np.float32], y: NDArray[np.float32], wavelength: float, *,
               index: int = 0, stretch: float = 1.0) -> NDArray[np.float32]:
        """Noise at (x, y) with features ``wavelength`` apart.

        ``index`` (0-63) picks the rotation and offset of this octave. With ``stretch`` other
        than 1 the octave is not rotated and its features are ``stretch`` times longer along y.
        """
        angle = float(self._angles[index % 64]) if stretch == 1.0 else 0.0
        ca, sa = math.cos(angle), math.sin(angle)
        scale = 1.0 / wavelength
        col = (x * np.float32(ca * scale) + y * np.float32(sa * scale)
               + np.float32(self._offsets[index % 64, 0]))
        row = (y * np.float32(ca * scale / stretch) - x * np.float32(sa * scale / stretch)
               + np.float32(self._offsets[index % 64, 1]))
        if wavelength >= _CUBIC_FROM_M:
            return lookup(self._lattice, col, row, cubic=True, wrap=True)
        # Fine octaves span few pixels: bilinear is as good there, and faster; it smooths the
        # lattice more than bicubic does, which the scale makes up for.
        return lookup(self._lattice, col, row, wrap=True) * np.float32(_LINEAR_SCALE)

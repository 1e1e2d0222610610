"""Procedural surface colours in world coordinates: gravel, ruts, grass, crops, soil, foliage.

Every texture is a sum of value-noise octaves looked up at the world point, so that both cameras
see the same surface. Octaves finer than the pixel's footprint fade out (the footprint is the
world size of the sample spacing), which band-limits the images as a camera's optics would.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .sampling import ValueNoise

__all__ = ['Materials']

FloatArray = NDArray[np.float32]

_SOIL = np.array([0.40, 0.345, 0.28], np.float32)
_PEBBLE = np.array([0.56, 0.54, 0.50], np.float32)
_RUT = np.array([0.33, 0.28, 0.22], np.float32)
_GRASS = np.array([0.10, 0.19, 0.05], np.float32)
_DRY_GRASS = np.array([0.30, 0.27, 0.12], np.float32)
_CROP = np.array([0.07, 0.21, 0.04], np.float32)
_TILLED = np.array([0.27, 0.20, 0.14], np.float32)
_MUD = np.array([0.11, 0.095, 0.075], np.float32)
_FOLIAGE = np.array([0.06, 0.11, 0.04], np.float32)
_HEDGE = np.array([0.08, 0.15, 0.05], np.float32)


def _fade(wavelength: float, across: FloatArray, along: FloatArray,
          stretch: float = 1.0) -> FloatArray:
    """Weight of an octave: 1 when it spans 2+ sample footprints, 0 below 1.

    ``across`` and ``along`` are the world sizes of the sample spacing across and along the
    view (the ground is foreshortened along it); an octave stretched along the track is
    ``stretch`` times longer there.
    """
    footprint = np.maximum(across, along * np.float32(1.0 / stretch))
    return np.asarray(np.clip(np.float32(wavelength) / footprint - 1.0, 0.0, 1.0), np.float32)


class Materials:
    """The textures of one world.

    Parameters
    ----------
    rng : numpy.random.Generator
        Seeds the noise lattice.
    half_track_m, rut_half_width_m : float
        Where the ruts are, for their tread streaks.

    """

    def __init__(self, rng: np.random.Generator, half_track_m: float,
                 rut_half_width_m: float) -> None:
        self.noise = ValueNoise(rng)
        self._w = np.float32(half_track_m)
        self._r = np.float32(rut_half_width_m)

    def _sum(self, x: FloatArray, y: FloatArray, footprint: tuple[FloatArray, FloatArray],
             octaves: tuple[tuple[float, float, int], ...], stretch: float = 1.0) -> FloatArray:
        total = np.zeros_like(x)
        for wavelength, amplitude, index in octaves:
            weight = _fade(wavelength, *footprint, stretch) * np.float32(amplitude)
            if not np.any(weight > 0):
                continue
            total += weight * self.noise.octave(x, y, wavelength, index=index, stretch=stretch)
        return total

    def boundary_jitter(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Return a lateral offset (m) that makes the edges between covers ragged."""
        return np.float32(0.025) * self.noise.octave(x, y, 0.07, index=40)

    def ground(self, x: FloatArray, y: FloatArray, u: FloatArray, s: FloatArray,
               cover: FloatArray, footprint: tuple[FloatArray, FloatArray]) -> FloatArray:
        """Reflectance (K, N, 3) of the ground at K samples of each of N pixels.

        Parameters
        ----------
        x, y, u, s : ndarray, shape (K, N)
            World x and y, lateral offset ``u`` and distance along the track ``s`` of each
            sample.
        cover : ndarray, shape (N, 4)
            Grass, crop, tilled soil and water of each pixel (the rest is the road's gravel).
        footprint : (ndarray, ndarray)
            World size of the sample spacing across and along the view, (N,) each.

        Returns
        -------
        ndarray of float32, shape (K, N, 3)
            Each material is evaluated only where it covers the ground.

        """
        samples, n = x.shape
        weights = np.empty((n, 4), np.float32)
        weights[:, 1:4] = cover[:, :3]
        weights[:, 0] = np.clip(1.0 - cover[:, :3].sum(axis=1), 0.0, 1.0)
        weights *= 1.0 - cover[:, 3:4]
        out = np.empty((samples, n, 3), np.float32)
        out[:] = (cover[:, 3:4] * _MUD[None, :])[None]
        makers = (self._road, self._grass, self._crop, self._tilled)
        for k, make in enumerate(makers):
            idx = np.flatnonzero(weights[:, k] > 0.002)
            if idx.size == 0:
                continue
            # Most pixels of one material: evaluate everywhere rather than gather and scatter.
            every = idx.size > 0.7 * n
            pick: slice | NDArray[np.intp] = slice(None) if every else idx
            weight = weights[pick, k]
            part = (np.tile(footprint[0][pick], samples), np.tile(footprint[1][pick], samples))
            colour = make(x[:, pick].ravel(), y[:, pick].ravel(), u[:, pick].ravel(),
                          s[:, pick].ravel(), part).reshape(samples, -1, 3)
            out[:, pick] += weight[None, :, None] * colour
        return np.asarray(np.clip(out, 0.01, 0.95), np.float32)

    def _road(self, x: FloatArray, y: FloatArray, u: FloatArray, s: FloatArray,
              f: tuple[FloatArray, FloatArray]) -> FloatArray:
        """Gravel and soil, with compacted ruts that carry tread streaks along the track."""
        patches = self._sum(x, y, f, ((1.6, 0.10, 0), (0.4, 0.10, 1), (0.1, 0.10, 2)))
        # Stones and the gaps between them, a little drawn out along the track by traffic.
        stones = self._sum(u, s, f, ((0.045, 0.7, 3), (0.022, 0.5, 4)), stretch=1.6)
        grit = self._sum(u, s, f, ((0.010, 0.22, 5), (0.005, 0.18, 24)), stretch=1.6)
        tint = np.clip(0.5 + 0.35 * self.noise.octave(x, y, 0.05, index=6), 0.0, 1.0)
        light = np.tanh(1.6 * np.maximum(stones, 0.0))
        dark = np.tanh(1.2 * np.maximum(-stones, 0.0))
        brightness = 1.0 + patches + grit - 0.45 * dark
        soil = (_SOIL[None, :] * brightness[:, None]
                + (_PEBBLE - _SOIL)[None, :] * (light * (0.6 + 0.8 * tint))[:, None])
        rut = np.clip(1.0 - np.abs(np.abs(u) - self._w) / self._r, 0.0, 1.0)
        out = soil
        idx = np.flatnonzero(rut > 0)
        if idx.size:
            fi = (f[0][idx], f[1][idx])
            streaks = self._sum(u[idx], s[idx], fi, ((0.05, 0.12, 7), (0.016, 0.12, 8)),
                                stretch=5.0)
            rut_colour = _RUT[None, :] * (1.0 + patches[idx] + grit[idx] + streaks
                                          - 0.3 * dark[idx])[:, None]
            rut_colour += (_PEBBLE - _RUT)[None, :] * (0.5 * light[idx])[:, None]
            out[idx] = soil[idx] * (1.0 - rut[idx, None]) + rut_colour * rut[idx, None]
        return np.asarray(out, np.float32)

    def _grass(self, x: FloatArray, y: FloatArray, u: FloatArray, s: FloatArray,
               f: tuple[FloatArray, FloatArray]) -> FloatArray:
        """Grass, dry in patches, with blades along the track."""
        dry = np.clip(0.5 + 0.8 * self.noise.octave(x, y, 0.9, index=9), 0.0, 1.0)[:, None]
        clumps = self._sum(x, y, f, ((0.25, 0.22, 10), (0.06, 0.22, 11)))
        blades = self._sum(u, s, f, ((0.02, 0.30, 12), (0.007, 0.30, 13)), stretch=4.0)
        return np.asarray((_GRASS[None, :] * (1.0 - dry) + _DRY_GRASS[None, :] * dry)
                          * np.clip(1.0 + clumps + blades, 0.2, 2.5)[:, None], np.float32)

    def _crop(self, x: FloatArray, y: FloatArray, u: FloatArray, s: FloatArray,
              f: tuple[FloatArray, FloatArray]) -> FloatArray:
        """Leaves of the crop rows."""
        leaves = self._sum(x, y, f, ((0.12, 0.25, 14), (0.04, 0.3, 15), (0.012, 0.25, 16)))
        return np.asarray(_CROP[None, :] * np.clip(1.0 + leaves, 0.2, 2.5)[:, None], np.float32)

    def _tilled(self, x: FloatArray, y: FloatArray, u: FloatArray, s: FloatArray,
                f: tuple[FloatArray, FloatArray]) -> FloatArray:
        """Tilled soil between the crop rows."""
        clods = self._sum(x, y, f, ((0.3, 0.12, 17), (0.04, 0.18, 18), (0.012, 0.14, 19)))
        return np.asarray(_TILLED[None, :] * (1.0 + clods)[:, None], np.float32)

    def curtain(self, x: FloatArray, z: FloatArray, footprint: FloatArray,
                hedge: bool) -> FloatArray:
        """Reflectance (N, 3) of foliage at world (x, z) of the curtain."""
        base = _HEDGE if hedge else _FOLIAGE
        f = (footprint, footprint)
        clumps = self._sum(x, z, f, ((2.5, 0.3, 20), (0.9, 0.3, 21), (0.35, 0.3, 22),
                                     (0.12, 0.3, 23), (0.04, 0.25, 25)))
        # Gaps between the leaves, dark.
        gaps = np.maximum(self._sum(x, z, f, ((0.6, 0.5, 26), (0.2, 0.5, 27))), 0.0)
        light = np.clip(1.0 + clumps - 0.8 * np.tanh(gaps), 0.1, 2.6)
        return np.asarray(np.clip(base[None, :] * light[:, None], 0.005, 0.9), np.float32)

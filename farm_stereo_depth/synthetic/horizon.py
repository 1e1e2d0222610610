"""What closes the view: a line of distant trees or a near hedge, as a ragged curtain.

The curtain is a vertical surface across the world, ``y = y_m + depth_wander(x)``, rising from
the ground to a crown line ``top(x)`` that is ragged at several scales. It is intersected
analytically (a few Newton steps), which is exact and cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .sampling import smooth_random_1d

__all__ = ['Curtain']

_DX_M = 0.1
_HALF_SPAN_M = 400.0


@dataclass(frozen=True)
class Curtain:
    """A tree line or hedge across the world.

    Attributes
    ----------
    kind : str
        ``'trees'`` or ``'hedge'``.
    y_m : float
        Mean world y of the curtain.
    base_z_m : float
        Ground elevation at its foot.
    xs_m, wander_m, top_m : ndarray
        Tabulated x, depth wander (added to y) and crown height (world z) along the curtain.

    """

    kind: str
    y_m: float
    base_z_m: float
    xs_m: NDArray[np.float64]
    wander_m: NDArray[np.float64]
    top_m: NDArray[np.float64]

    @staticmethod
    def build(kind: str, rng: np.random.Generator, y_m: float, base_z_m: float) -> Curtain:
        """Draw a curtain of ``kind`` at about world ``y_m``."""
        xs = np.arange(-_HALF_SPAN_M, _HALF_SPAN_M + _DX_M, _DX_M)
        n = xs.size
        if kind == 'trees':
            # A row of round crowns of various sizes, standing a little in front of or behind
            # one another.
            top = np.full(n, base_z_m + 1.5)
            x = -_HALF_SPAN_M
            while x < _HALF_SPAN_M:
                radius = rng.uniform(1.8, 4.5)
                height = rng.uniform(6.0, 14.0)
                inside = np.abs(xs - x) < radius
                crown = height - radius + np.sqrt(radius ** 2 - (xs[inside] - x) ** 2)
                top[inside] = np.maximum(top[inside], base_z_m + crown)
                x += radius * rng.uniform(0.8, 1.6)
            top += 0.15 * smooth_random_1d(rng, n, _DX_M, 0.4)
            wander = 4.0 * smooth_random_1d(rng, n, _DX_M, 12.0)
        else:
            height = rng.uniform(1.8, 3.0)
            crown = (0.12 * smooth_random_1d(rng, n, _DX_M, 4.0)
                     + 0.06 * smooth_random_1d(rng, n, _DX_M, 0.8)
                     + 0.03 * smooth_random_1d(rng, n, _DX_M, 0.25))
            wander = 0.8 * smooth_random_1d(rng, n, _DX_M, 6.0)
            top = base_z_m + height * np.clip(1.0 + crown, 0.35, 1.8)
        return Curtain(kind=kind, y_m=y_m, base_z_m=base_z_m, xs_m=xs,
                       wander_m=np.asarray(wander, np.float64),
                       top_m=np.asarray(top, np.float64))

    def intersect(self, centre_m: NDArray[np.float64],
                  directions: NDArray[np.float32]) -> NDArray[np.float32]:
        """Ray parameter (optical depth) of the first hit of each ray; inf where it misses.

        Parameters
        ----------
        centre_m : ndarray, shape (3,)
            Ray origin.
        directions : ndarray of float32, shape (..., 3)
            Ray directions scaled to unit optical depth.

        """
        shape = directions.shape[:-1]
        flat = directions.reshape(-1, 3)
        cx, cy, cz = (float(v) for v in centre_m)
        out = np.full(flat.shape[0], np.inf, np.float32)
        # Only rays that reach the curtain's band of y below its highest crown can hit it.
        reach = self.y_m + float(np.max(np.abs(self.wander_m))) - cy
        with np.errstate(divide='ignore', invalid='ignore'):
            t_far = reach / flat[:, 1]
        candidates = np.flatnonzero((flat[:, 1] > 1e-6)
                                    & (cz + np.minimum(t_far, 1e6) * np.minimum(flat[:, 2], 0)
                                       <= float(self.top_m.max()) + 1.0))
        if candidates.size == 0:
            return out.reshape(shape)
        d = flat[candidates].astype(np.float64)
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        forward = dy > 1e-6
        safe_dy = np.where(forward, dy, 1.0)
        t = (self.y_m - cy) / safe_dy
        slope = np.gradient(self.wander_m, _DX_M)
        for _ in range(4):
            x = cx + t * dx
            residual = cy + t * dy - self.y_m - np.interp(x, self.xs_m, self.wander_m)
            derivative = dy - np.interp(x, self.xs_m, slope) * dx
            t = t - residual / np.where(np.abs(derivative) > 1e-6, derivative, 1e-6)
        x = cx + t * dx
        z = cz + t * dz
        hit = forward & (t > 0.0) & (z <= np.interp(x, self.xs_m, self.top_m)) & (
            z >= self.base_z_m - 3.0)
        out[candidates] = np.where(hit, t, np.inf)
        return out.reshape(shape)

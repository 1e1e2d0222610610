"""Weather as light: sun, sky, shadows, haze, wet ground and puddle reflections.

All radiances here are display-linear (after exposure): 1 is the camera's white. Ground light
is Lambertian and so view-independent; only the puddles reflect the sky, which makes their
brightness differ slightly between the two cameras, as real water does.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .sampling import ValueNoise, smoothstep

__all__ = ['Light', 'Sky', 'light_for']

FloatArray = NDArray[np.float32]


@dataclass(frozen=True)
class Light:
    """The light of one weather (every field blends linearly between weathers).

    Attributes
    ----------
    sun, ambient : float
        Irradiance from the sun (on a surface facing it) and from the sky, before exposure.
    hard_shadow : float
        Share of the sunlight that hard cast shadows (trees, bushes) take away.
    shadow_edge : float
        Softness of their edges, in units of the shadow noise (0.02 hard, 0.15 soft).
    cloud_shadow : float
        Depth of the soft, moving cloud shadows.
    contrast : float
        Contrast of the tone curve around mid grey (1 full, lower for overcast light).
    wetness : float
        Darkening of wet ground (0 dry).
    haze_m : float
        Distance over which the air veils the view.
    exposure : float
        Scale from irradiance times reflectance to display-linear radiance.
    sky_horizon, sky_zenith : tuple of float
        Sky colours (display-linear RGB).
    clouds : float
        Cloud cover of the sky, 0..1.

    """

    sun: float
    ambient: float
    hard_shadow: float
    shadow_edge: float
    cloud_shadow: float
    contrast: float
    wetness: float
    haze_m: float
    exposure: float
    sky_horizon: tuple[float, float, float]
    sky_zenith: tuple[float, float, float]
    clouds: float

    def blend(self, other: Light, weight: float) -> Light:
        """``self`` with ``weight`` (0..1) of ``other`` mixed in."""
        changes: dict[str, Any] = {}
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, tuple):
                changes[f.name] = tuple((1 - weight) * p + weight * q
                                        for p, q in zip(a, b, strict=True))
            else:
                changes[f.name] = (1 - weight) * a + weight * b
        return replace(self, **changes)


def light_for(weather: str) -> Light:
    """Return the light of a weather name (see :data:`WEATHERS`)."""
    table = {
        'sunny': Light(sun=1.0, ambient=0.30, hard_shadow=0.85, shadow_edge=0.03,
                       cloud_shadow=0.0, contrast=1.0, wetness=0.0, haze_m=900.0,
                       exposure=1.0, sky_horizon=(0.62, 0.72, 0.86),
                       sky_zenith=(0.22, 0.40, 0.78), clouds=0.15),
        'partly_cloudy': Light(sun=0.85, ambient=0.40, hard_shadow=0.75, shadow_edge=0.12,
                               cloud_shadow=0.8, contrast=0.92, wetness=0.0, haze_m=700.0,
                               exposure=1.0, sky_horizon=(0.70, 0.75, 0.84),
                               sky_zenith=(0.35, 0.50, 0.80), clouds=0.5),
        'cloudy': Light(sun=0.06, ambient=0.95, hard_shadow=0.0, shadow_edge=0.2,
                        cloud_shadow=0.0, contrast=0.62, wetness=0.0, haze_m=450.0,
                        exposure=1.0, sky_horizon=(0.80, 0.81, 0.83),
                        sky_zenith=(0.66, 0.68, 0.72), clouds=0.9),
        'watery': Light(sun=0.08, ambient=0.9, hard_shadow=0.0, shadow_edge=0.2,
                        cloud_shadow=0.0, contrast=0.72, wetness=1.0, haze_m=400.0,
                        exposure=1.0, sky_horizon=(0.74, 0.76, 0.79),
                        sky_zenith=(0.56, 0.59, 0.64), clouds=0.85),
    }
    light = table[weather]
    # Expose a ground of reflectance 0.33, lit as usual, to about 45 % grey.
    typical = light.ambient + 0.75 * light.sun
    return replace(light, exposure=0.172 / (0.33 * typical))


class Sky:
    """Sun direction, sky and shadow patterns of one world (fixed by the seed).

    Parameters
    ----------
    rng : numpy.random.Generator

    """

    def __init__(self, rng: np.random.Generator) -> None:
        self.noise = ValueNoise(rng, size=512)
        azimuth = rng.uniform(0.0, 2.0 * math.pi)
        elevation = math.radians(rng.uniform(35.0, 55.0))
        self.sun_direction = np.array([math.cos(elevation) * math.sin(azimuth),
                                       math.cos(elevation) * math.cos(azimuth),
                                       math.sin(elevation)], np.float32)
        self._azimuth = azimuth
        self._coverage = float(rng.uniform(-0.1, 0.3))
        wind = rng.uniform(0.0, 2.0 * math.pi)
        self._wind = (math.cos(wind), math.sin(wind))

    def sun_visibility(self, x: FloatArray, y: FloatArray, light: Light, position_m: float,
                       footprint: FloatArray) -> FloatArray:
        """Share of the sunlight reaching world (x, y): cast shadows and cloud shadows."""
        out = np.ones_like(x)
        if light.hard_shadow > 0:
            ca, sa = math.cos(self._azimuth), math.sin(self._azimuth)
            along = x * np.float32(sa) + y * np.float32(ca)
            across = x * np.float32(ca) - y * np.float32(sa)
            n = self.noise
            pattern = (n.octave(across, along, 2.8, index=0, stretch=2.2)
                       + 0.45 * n.octave(across, along, 0.8, index=1)
                       + 0.2 * n.octave(across, along, 0.2, index=2)
                       - np.float32(0.75 + self._coverage))
            edge = np.maximum(np.float32(light.shadow_edge), np.float32(2.0) * footprint)
            shade = np.clip(0.5 - pattern / (2.0 * edge), 0.0, 1.0)
            out = out * (1.0 - np.float32(light.hard_shadow) * (1.0 - shade))
        if light.cloud_shadow > 0:
            drift = 0.8 * position_m
            cx = x - np.float32(self._wind[0] * drift)
            cy = y - np.float32(self._wind[1] * drift)
            cloud = (self.noise.octave(cx, cy, 30.0, index=3)
                     + 0.4 * self.noise.octave(cx, cy, 9.0, index=4))
            sunlit = smoothstep(-0.5, 0.4, cloud)
            out = out * (1.0 - np.float32(light.cloud_shadow) * (1.0 - sunlit))
        return out.astype(np.float32)

    def radiance(self, directions: FloatArray, light: Light, *,
                 thin_at_horizon: bool = True) -> FloatArray:
        """Display-linear colour (N, 3) of the sky seen along ``directions`` (N, 3).

        With ``thin_at_horizon`` the clouds fade into the haze towards the horizon, where the
        cloud layer is seen edge-on (the water's rippled mirror does without).
        """
        d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        up = np.clip(d[:, 2], 0.0, 1.0)
        horizon = np.asarray(light.sky_horizon, np.float32)
        zenith = np.asarray(light.sky_zenith, np.float32)
        mix = np.sqrt(up)[:, None]
        colour = horizon[None, :] * (1.0 - mix) + zenith[None, :] * mix
        # Clouds on a plane above the world.
        lift = np.maximum(d[:, 2], 0.08)
        px, py = d[:, 0] / lift, d[:, 1] / lift
        cloud = (self.noise.octave(px, py, 1.6, index=5)
                 + 0.5 * self.noise.octave(px, py, 0.5, index=6)
                 + 0.25 * self.noise.octave(px, py, 0.15, index=7))
        amount = smoothstep(0.6 - 1.2 * light.clouds, 1.3 - 1.2 * light.clouds, cloud)
        if thin_at_horizon:
            amount = amount * smoothstep(0.04, 0.2, d[:, 2])
        white = np.float32(0.92) - np.float32(0.25 * light.clouds) * smoothstep(0.5, 1.5, cloud)
        colour = colour * (1.0 - amount[:, None]) + white[:, None] * amount[:, None]
        return np.asarray(colour, np.float32)

    def irradiance(self, normal: FloatArray, light: Light) -> tuple[FloatArray, FloatArray]:
        """Display-linear light on Lambertian ground of ``normal`` (N, 3): (sky, full sun).

        The radiance of a sample is ``albedo * (sky + sun * sun_visibility)``.
        """
        lambert = np.clip(normal @ self.sun_direction, 0.0, 1.0)
        scale = np.float32(light.exposure * (1.0 - 0.38 * light.wetness))
        sky = (np.float32(light.ambient) * scale
               * (0.55 + 0.45 * np.clip(normal[:, 2], 0.0, 1.0))).astype(np.float32)
        sun = (np.float32(light.sun) * scale * lambert).astype(np.float32)
        return sky, sun

    def water(self, mud: FloatArray, x: FloatArray, y: FloatArray, directions: FloatArray,
              light: Light) -> FloatArray:
        """Display-linear radiance (N, 3) of rippled puddle water at world (x, y).

        The water mirrors the sky and the bright patch of it around the (hidden) sun, so
        its brightness depends on the direction it is seen from: the two cameras see it a
        little differently.
        """
        d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        step = np.float32(0.02)
        ripple = [self.noise.octave(x + dx, y + dy, 0.12, index=8)
                  for dx, dy in ((step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step))]
        slope = np.float32(0.015 / (2 * 0.02))
        normal = np.stack([-(ripple[0] - ripple[1]) * slope, -(ripple[2] - ripple[3]) * slope,
                           np.ones_like(x)], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        along = np.einsum('ij,ij->i', d, normal)
        mirrored = d - 2.0 * along[:, None] * normal
        fresnel = 0.02 + 0.98 * (1.0 - np.clip(-along, 0.0, 1.0)) ** 5
        sky = self.radiance(mirrored, light, thin_at_horizon=False)
        glow = np.clip(mirrored @ self.sun_direction, 0.0, 1.0) ** 12
        sky = sky + (0.8 * glow)[:, None]
        body = mud * np.float32(light.ambient * light.exposure * 0.6)
        return np.asarray(body * (1.0 - fresnel[:, None]) + 0.18 * sky * fresnel[:, None],
                          np.float32)

    @staticmethod
    def veil(radiance: FloatArray, distance_m: FloatArray, light: Light) -> FloatArray:
        """Aerial perspective: blend towards the horizon colour with distance."""
        clear = np.exp(-distance_m / np.float32(light.haze_m))[:, None]
        horizon = np.asarray(light.sky_horizon, np.float32)[None, :]
        return np.asarray(radiance * clear + horizon * (1.0 - clear), np.float32)

    @staticmethod
    def tone(radiance: NDArray[np.float32], light: Light) -> NDArray[np.float32]:
        """Display-linear radiance to grey levels 0..255 (float): gamma 2.2 and contrast."""
        v = np.clip(radiance, 0.0, 1.0) ** np.float32(1.0 / 2.2)
        v = 0.5 + np.float32(light.contrast) * (v - 0.5)
        return np.asarray(255.0 * np.clip(v, 0.0, 1.0), np.float32)

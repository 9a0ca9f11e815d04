# SPDX-License-Identifier: GPL-3.0-or-later
"""Single scattering of scene lights, bpy-free: the binding definition the CPU reference and
the GPU renderer share (docs/design.md §10).

Medium
------
A scattering volume keeps its extinction ``sigma_t(s) = extinction * alpha(s)`` from the
ramp. Its scattering coefficient is ``sigma_s = albedo * sigma_t`` with ``albedo`` a colour
(``ScatteringMedium.albedo``) or, with ``albedo=None``, what the ramp would emit:
``sigma_s(s) = E(s)`` (``tau(s) c(s)`` in the tau_c model: the ramp colour is the albedo),
so the pre-integration table of the ramp is also the table of its scattering. It does not
emit (glow comes from an Emission Field). Along a view ray the source per unit length is

    sigma_s(x) * ( sum_i E_i(x) * p(cos theta_i) * T_i(x)  +  L_ambient )

* ``E_i(x)``: the light's unshadowed irradiance at ``x`` in Blender's units (``Light``);
* ``p``: the Henyey–Greenstein phase with anisotropy ``g`` (``henyey_greenstein``), with
  ``cos theta = dot(toward_light, ray_direction)`` (1 looking into the light: forward
  scattering for ``g > 0``);
* ``T_i(x)``: the transmittance from ``x`` toward light ``i`` through the volume (its
  shadow ray; the GPU reads it from a light-transmittance volume, ``core.light_volume``);
* ``L_ambient``: the world colour, scattered isotropically and unshadowed (the phase
  integrates to 1 over the sphere).

Lights (Blender's conventions, as Cycles renders them)
-----------------------------------------------------
* Sun: ``strength`` is the irradiance in W/m² on a surface facing it, everywhere.
* Point: ``strength`` is the power in W, radiated evenly: radiant intensity
  ``P / (4 pi)`` W/sr, irradiance ``P / (4 pi r^2)`` at distance ``r``.
* Spot: a point light cut to a cone of full angle ``spot_size`` around its axis, the edge
  softened over ``spot_blend`` as Cycles does: ``smoothstep((cos a - cos(size/2)) /
  ((1 - cos(size/2)) * blend))``.
Each light's colour and its *Volume* multiplier (``volume_factor``) scale it. At most
``MAX_LIGHTS`` lights light a volume (the GPU binds one transmittance volume per light).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["LIGHT_KINDS", "MAX_LIGHTS", "Light", "ScatteringMedium", "SceneLighting",
           "henyey_greenstein"]

LIGHT_KINDS = ("SUN", "POINT", "SPOT")
MAX_LIGHTS = 4
MAX_ANISOTROPY = 0.95   # |g| beyond this the phase is a spike no segment sampling resolves


def henyey_greenstein(cos_theta, g):
    """The Henyey–Greenstein phase function (per steradian; integrates to 1 over the sphere)."""
    if not -1.0 < g < 1.0:
        raise ValueError(f"anisotropy g must be in (-1, 1), got {g}")
    cos_theta = np.asarray(cos_theta, dtype=np.float64)
    denominator = 1.0 + g * g - 2.0 * g * cos_theta
    return (1.0 - g * g) / (4.0 * math.pi * denominator * np.sqrt(denominator))


def _unit(vector, name):
    vector = np.asarray(vector, dtype=np.float64)
    norm = float(np.linalg.norm(vector))
    if vector.shape != (3,) or not norm > 0.0 or not math.isfinite(norm):
        raise ValueError(f"{name} must be a non-zero 3-vector, got {vector}")
    return vector / norm


@dataclass(frozen=True)
class Light:
    """One scene light. ``direction``: the world direction the light travels (a sun's rays,
    a spot's axis); ``position``: world position (point and spot)."""
    kind: str
    colour: tuple = (1.0, 1.0, 1.0)
    strength: float = 1.0
    position: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, -1.0)
    spot_size: float = math.pi
    spot_blend: float = 0.0
    volume_factor: float = 1.0

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise ValueError(f"unknown light kind {self.kind!r}; expected one of {LIGHT_KINDS}")
        colour = tuple(float(c) for c in self.colour)
        if len(colour) != 3 or min(colour) < 0.0 or not all(map(math.isfinite, colour)):
            raise ValueError(f"light colour must be 3 finite values >= 0, got {self.colour}")
        for name in ("strength", "volume_factor"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"light {name} must be finite and >= 0, got {value}")
        if not 0.0 < self.spot_size <= math.pi:
            raise ValueError(f"spot_size must be in (0, pi], got {self.spot_size}")
        if not 0.0 <= self.spot_blend <= 1.0:
            raise ValueError(f"spot_blend must be in [0, 1], got {self.spot_blend}")
        object.__setattr__(self, "colour", colour)
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))
        object.__setattr__(self, "direction", tuple(_unit(self.direction, "direction")))

    @property
    def radiance_scale(self):
        """colour x strength x volume factor (rgb)."""
        return np.asarray(self.colour) * float(self.strength) * float(self.volume_factor)

    def toward(self, points):
        """(unit vectors from ``points`` (..., 3) toward the light, distances to it: inf for
        the sun)."""
        points = np.asarray(points, dtype=np.float64)
        if self.kind == "SUN":
            to_light = np.broadcast_to(-np.asarray(self.direction), points.shape)
            return to_light, np.full(points.shape[:-1], np.inf)
        offset = np.asarray(self.position) - points
        distance = np.linalg.norm(offset, axis=-1)
        return offset / np.maximum(distance, 1e-12)[..., None], distance

    def irradiance(self, points):
        """Unshadowed irradiance (..., 3) at ``points`` (W/m² per channel)."""
        points = np.asarray(points, dtype=np.float64)
        scale = self.radiance_scale
        if self.kind == "SUN":
            return np.broadcast_to(scale, points.shape).copy()
        to_light, distance = self.toward(points)
        falloff = 1.0 / (4.0 * math.pi * np.maximum(distance, 1e-6) ** 2)
        if self.kind == "SPOT":
            falloff = falloff * self.spot_factor(-to_light)
        return falloff[..., None] * scale

    def spot_factor(self, travel):
        """The cone's attenuation for light travelling along unit ``travel`` (..., 3)."""
        cos_angle = np.asarray(travel) @ np.asarray(self.direction)
        cos_half = math.cos(0.5 * self.spot_size)
        smooth = (1.0 - cos_half) * self.spot_blend
        if smooth <= 0.0:
            return (cos_angle > cos_half).astype(np.float64)
        x = np.clip((cos_angle - cos_half) / smooth, 0.0, 1.0)
        return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class ScatteringMedium:
    """How a volume scatters: ``albedo`` rgb in [0, 1] (None: the ramp's RGB) and the
    Henyey–Greenstein anisotropy ``g``."""
    albedo: tuple = None
    anisotropy: float = 0.0

    def __post_init__(self):
        if self.albedo is not None:
            albedo = tuple(float(a) for a in self.albedo)
            # each value compared on its own: min/max skip NaN
            if len(albedo) != 3 or not all(0.0 <= a <= 1.0 for a in albedo):
                raise ValueError(f"albedo must be 3 values in [0, 1], got {self.albedo}")
            object.__setattr__(self, "albedo", albedo)
        if not -MAX_ANISOTROPY <= float(self.anisotropy) <= MAX_ANISOTROPY:   # False for NaN
            raise ValueError(f"anisotropy must be in [-{MAX_ANISOTROPY}, {MAX_ANISOTROPY}], "
                             f"got {self.anisotropy}")
        object.__setattr__(self, "anisotropy", float(self.anisotropy))

    def coefficient(self, extinction, emission):
        """sigma_s (..., 3) where the transfer function gives ``extinction`` (...) and
        ``emission`` (..., 3)."""
        if self.albedo is None:
            return np.asarray(emission, dtype=np.float64)
        return np.asarray(extinction, dtype=np.float64)[..., None] * np.asarray(self.albedo)


@dataclass(frozen=True)
class SceneLighting:
    """The lights and the ambient (world) radiance that scattering volumes see."""
    lights: tuple = ()
    ambient: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        lights = tuple(self.lights)
        if len(lights) > MAX_LIGHTS:
            raise ValueError(f"{len(lights)} lights; a volume is lit by at most {MAX_LIGHTS}")
        object.__setattr__(self, "lights", lights)
        object.__setattr__(self, "ambient", tuple(float(a) for a in self.ambient))

    @property
    def reaches(self):
        """Whether any light or ambient light could reach a volume."""
        return (any(light.radiance_scale.max() > 0.0 for light in self.lights)
                or max(self.ambient) > 0.0)

    def source(self, points, ray_directions, medium, transmittances):
        """In-scattered radiance per unit sigma_s (..., 3) at ``points`` seen along
        ``ray_directions`` (..., 3, unit, from the eye); ``transmittances``: one (...) array
        per light (the shadow toward it)."""
        points = np.asarray(points, dtype=np.float64)
        total = np.broadcast_to(np.asarray(self.ambient), points.shape).copy()
        for light, transmittance in zip(self.lights, transmittances):
            to_light, _distance = light.toward(points)
            cos_theta = np.sum(to_light * np.asarray(ray_directions), axis=-1)
            phase = henyey_greenstein(cos_theta, medium.anisotropy)
            total += light.irradiance(points) * (phase * np.asarray(transmittance))[..., None]
        return total

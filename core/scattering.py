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
* Area: a one-sided Lambertian emitter of power ``P`` on its rectangle (``size`` x
  ``size_y`` along the light's local x and y, the object's scale included), shining along
  its local -Z: radiance ``P / (pi A)`` as Cycles gives it (``area.h``: ``eval_fac = 1 /
  (pi area)``, so ``P`` is the flux it emits), so the light arriving at x is that radiance
  times the solid angle ``Omega(x)`` the rectangle subtends there (0 behind it; exact,
  Van Oosterom–Strackee), which far away is ``P cos(theta) / (pi r^2)``. A disk or an
  ellipse is taken as the rectangle of the same area and aspect (the same far field). The phase and the shadow ray are taken toward
  its centre (``toward``), exact for g = 0 and far from the light; Spread below 180 deg is
  not modelled.
Each light's colour and its *Volume* multiplier (``volume_factor``) scale it. At most
``MAX_LIGHTS`` lights light a volume (the GPU binds one transmittance volume per light).

A kind is added here: its name in ``LIGHT_KINDS``, the Blender light settings it reads in
``LIGHT_SETTINGS``, its fields on ``Light`` and its branch in ``Light.irradiance``; the GPU
side is one feature record (``gpu_shaders/features``) and one GLSL branch
(``gpu_shaders/lights.glsl``), docs/design.md §10.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AREA_SHAPES", "LIGHT_KINDS", "LIGHT_SETTINGS", "MAX_LIGHTS", "Light",
           "ScatteringMedium", "SceneLighting", "rectangle_solid_angle",
           "henyey_greenstein"]

LIGHT_KINDS = ("SUN", "POINT", "SPOT", "AREA")
# The ``Light`` fields each kind reads from its Blender light (``bpy.types.<Kind>Light``
# attribute names; blender/lights.py reads every kind through this table).
LIGHT_SETTINGS = {"SPOT": {"spot_size": "spot_size", "spot_blend": "spot_blend"},
                  "AREA": {"shape": "shape", "size": "size", "size_y": "size_y"}}
AREA_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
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
    a spot's axis, an area light's normal); ``position``: world position (point, spot and
    area); ``local_x``, ``local_y``: the world vectors of the light's local x and y axes,
    its object's scale included (an area light's sides lie along them)."""
    kind: str
    colour: tuple = (1.0, 1.0, 1.0)
    strength: float = 1.0
    position: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, -1.0)
    spot_size: float = math.pi
    spot_blend: float = 0.0
    volume_factor: float = 1.0
    shape: str = "SQUARE"
    size: float = 1.0
    size_y: float = 1.0
    local_x: tuple = (1.0, 0.0, 0.0)
    local_y: tuple = (0.0, 1.0, 0.0)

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
        if self.shape not in AREA_SHAPES:
            raise ValueError(f"unknown area shape {self.shape!r}; expected one of {AREA_SHAPES}")
        for name in ("size", "size_y"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"light {name} must be finite and > 0, got {value}")
            object.__setattr__(self, name, value)
        if self.shape in ("SQUARE", "DISK"):       # one size for both sides, as Blender
            object.__setattr__(self, "size_y", self.size)
        object.__setattr__(self, "colour", colour)
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))
        object.__setattr__(self, "direction", tuple(_unit(self.direction, "direction")))
        for name in ("local_x", "local_y"):
            axis = tuple(float(v) for v in getattr(self, name))
            if self.kind == "AREA":
                _unit(axis, name)         # refuses a zero or non-finite side
            object.__setattr__(self, name, axis)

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

    @property
    def half_extents(self):
        """An area light's half sides (2 world vectors; a disk or an ellipse: those of the
        rectangle of the same area and aspect)."""
        rounded = math.sqrt(math.pi) / 2.0 if self.shape in ("DISK", "ELLIPSE") else 1.0
        return (np.asarray(self.local_x) * (0.5 * self.size * rounded),
                np.asarray(self.local_y) * (0.5 * self.size_y * rounded))

    def irradiance(self, points):
        """Unshadowed irradiance (..., 3) at ``points`` (W/m² per channel)."""
        points = np.asarray(points, dtype=np.float64)
        scale = self.radiance_scale
        if self.kind == "SUN":
            return np.broadcast_to(scale, points.shape).copy()
        if self.kind == "AREA":
            u, v = self.half_extents
            radiance = scale / (4.0 * math.pi * np.linalg.norm(np.cross(u, v)))  # P/(pi A)
            return rectangle_solid_angle(np.asarray(self.position) - points, u, v,
                                         np.asarray(self.direction))[..., None] * radiance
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


def _triangle_solid_angle(a, b, c):
    """Solid angle of the triangle a, b, c (..., 3) seen from the origin (Van Oosterom and
    Strackee); the determinant from the edges, so no cancellation far away."""
    norm = [np.linalg.norm(x, axis=-1) for x in (a, b, c)]
    det = np.abs(np.sum(a * np.cross(b - a, c - a), axis=-1))
    dots = (np.sum(a * b, axis=-1) * norm[2] + np.sum(a * c, axis=-1) * norm[1]
            + np.sum(b * c, axis=-1) * norm[0])
    return 2.0 * np.arctan2(det, norm[0] * norm[1] * norm[2] + dots)


def rectangle_solid_angle(offset, u, v, normal):
    """Solid angle (...) of the rectangle centre ± u ± v seen from points ``offset`` =
    centre - point away (..., 3), 0 where the point is not in front of it (one-sided, the
    side ``normal`` faces)."""
    offset = np.asarray(offset, dtype=np.float64)
    corners = [offset + su * u + sv * v for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    omega = (_triangle_solid_angle(corners[0], corners[1], corners[2])
             + _triangle_solid_angle(corners[0], corners[2], corners[3]))
    return np.where(offset @ normal < 0.0, omega, 0.0)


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

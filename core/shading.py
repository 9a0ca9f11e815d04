# SPDX-License-Identifier: GPL-3.0-or-later
"""Shading model shared by the CPU reference renderer and the GPU renderer, bpy-free.

Everything here is the *binding* definition of lighting in this project: the GPU shaders
implement exactly these formulas and are checked against ``core.reference``.

Gradients
---------
``gradient_grid(data, voxel_size)`` is the per-voxel gradient in **object space per unit
length**, float32 ``(nx, ny, nz, 3)``:

* interior voxels: central differences ``ds/dx[i] = (s[i+1] - s[i-1]) / (2 vx)``;
* border voxels: one-sided differences ``(s[1] - s[0]) / vx`` and ``(s[n-1] - s[n-2]) / vx``;
* an axis of size 1: that component is 0.

The gradient at any point is the trilinear, clamp-to-edge interpolation of this grid (the
rule of ``VolumeGrid.sample_texture``: ``trilinear_clamped`` at voxel index ``u * n - 0.5``;
on the GPU a linearly filtered RGB(A) 3D texture with CLAMP_TO_EDGE). The world-space
gradient of ``s(x_w) = s_obj(world_to_object @ x_w)`` is
``g_w = world_to_object[:3, :3].T @ g_obj`` (``object_gradient_to_world``).

Normals
-------
``n = -g_w / |g_w|``: the normal points toward *decreasing* ``s`` (out of a dense blob). With
``two_sided`` it is flipped to face the viewer when ``dot(n, V) < 0``; ``V = -ray_direction``
is the unit vector from the sample toward the eye (per ray; for an orthographic camera the
same for every ray). Where ``|g_w| < GRADIENT_EPS`` (1e-6 per world unit) there is no defined
normal: ``surface_normals`` returns the zero vector there and ``blinn_phong_factor`` returns
``f = 1`` for a zero normal, i.e. such points are **unshaded**.

Lighting (Blinn-Phong)
----------------------
``L``: world unit vector from the surface toward the light (``Lighting.light_direction``),
or ``L = V`` per ray for the headlight (``light_direction=None``); ``H = normalize(L + V)``
(``H = 0``, i.e. no specular, in the degenerate case ``L = -V``). The lighting factor is::

    f(n) = ambient + diffuse * max(n.L, 0) + specular * max(n.H, 0) ** shininess

and a lit colour is ``C * f(n)``. This is the issue's
``I = Ia + Id C max(n.l, 0) + Is C (n.h)^shininess`` with ``Id = diffuse``, ``Is = specular``,
one white light, and the ambient term read as ``Ia = ambient * C`` (ambient light reflected
by the surface colour, so a black surface stays black and ``f`` is a pure colour scale).

Where it is applied (see ``core.reference``):

* DVR with ``shading=True``: each sample's emission density ``E(s)`` is multiplied by ``f``
  at that sample; the extinction ``tau`` is untouched (the alpha image does not change).
* Isosurfaces (always lit): a crossing composites the premultiplied
  ``(C * f(n) * opacity, opacity)`` with ``n`` from the interpolated gradient at the crossing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "GRADIENT_EPS",
    "Lighting",
    "Isosurface",
    "gradient_grid",
    "object_gradient_to_world",
    "surface_normals",
    "light_directions",
    "blinn_phong_factor",
    "shading_factor",
]

GRADIENT_EPS = 1e-6  # |g_w| below this (1/world unit): no normal, f = 1 (unshaded)


def _finite(name, value):
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class Lighting:
    """Blinn-Phong parameters (see the module docstring for the formula).

    ``light_direction``: world vector from the surface toward the light (normalised here),
    or ``None`` for a headlight (``L = V`` per ray). ``two_sided``: normals are flipped to
    face the viewer. ``shininess``: exponent > 0 (the UI offers 1-256).
    """

    ambient: float = 0.2
    diffuse: float = 0.7
    specular: float = 0.3
    shininess: float = 32.0
    light_direction: tuple | None = None
    two_sided: bool = True

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular"):
            value = _finite(name, getattr(self, name))
            if value < 0.0:
                raise ValueError(f"{name} must be >= 0, got {value}")
            object.__setattr__(self, name, value)
        shininess = _finite("shininess", self.shininess)
        if shininess <= 0.0:
            raise ValueError(f"shininess must be > 0, got {shininess}")
        object.__setattr__(self, "shininess", shininess)
        if self.light_direction is not None:
            d = np.asarray(self.light_direction, dtype=np.float64).reshape(-1)
            norm = float(np.linalg.norm(d)) if d.shape == (3,) else 0.0
            if d.shape != (3,) or not np.all(np.isfinite(d)) or norm == 0.0:
                raise ValueError(f"light_direction must be a non-zero 3-vector or None, got {self.light_direction!r}")
            object.__setattr__(self, "light_direction", tuple(float(v) for v in d / norm))
        object.__setattr__(self, "two_sided", bool(self.two_sided))

    @property
    def headlight(self) -> bool:
        return self.light_direction is None


@dataclass(frozen=True)
class Isosurface:
    """An infinitely thin surface ``s = value``: straight RGB ``colour`` and ``opacity``."""

    value: float
    colour: tuple = field(default=(1.0, 1.0, 1.0))
    opacity: float = 1.0
    enabled: bool = True

    def __post_init__(self):
        value = _finite("value", self.value)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"isosurface value must lie in [0, 1], got {value}")
        colour = np.asarray(self.colour, dtype=np.float64).reshape(-1)
        if colour.shape != (3,) or not np.all(np.isfinite(colour)) or np.any(colour < 0.0):
            raise ValueError(f"colour must be 3 finite values >= 0, got {self.colour!r}")
        opacity = _finite("opacity", self.opacity)
        if not 0.0 <= opacity <= 1.0:
            raise ValueError(f"opacity must lie in [0, 1], got {opacity}")
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "colour", tuple(float(c) for c in colour))
        object.__setattr__(self, "opacity", opacity)
        object.__setattr__(self, "enabled", bool(self.enabled))


def gradient_grid(data, voxel_size=1.0) -> np.ndarray:
    """Per-voxel object-space gradient (per unit length), float32 ``(nx, ny, nz, 3)``.

    Central differences inside, one-sided differences on the border voxels, 0 along an
    axis of size 1 (module docstring). ``voxel_size``: scalar or per-axis object lengths.
    """
    s = np.asarray(data, dtype=np.float64)
    if s.ndim != 3:
        raise ValueError(f"data must be 3D [x, y, z], got shape {s.shape}")
    vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
    if np.any(vs <= 0):
        raise ValueError("voxel_size must be positive")
    grad = np.zeros(s.shape + (3,), dtype=np.float64)
    for axis in range(3):
        n = s.shape[axis]
        if n < 2:
            continue
        g = np.moveaxis(grad[..., axis], axis, 0)  # view: writes go into grad
        a = np.moveaxis(s, axis, 0)
        g[1:-1] = (a[2:] - a[:-2]) / (2.0 * vs[axis])
        g[0] = (a[1] - a[0]) / vs[axis]
        g[-1] = (a[-1] - a[-2]) / vs[axis]
    return grad.astype(np.float32)


def object_gradient_to_world(gradients_object, world_to_object) -> np.ndarray:
    """``g_w = world_to_object[:3, :3].T @ g_obj`` for ``(..., 3)`` gradients (float64)."""
    g = np.asarray(gradients_object, dtype=np.float64)
    m = np.asarray(world_to_object, dtype=np.float64)[:3, :3]
    return g @ m  # row vectors: (M^T g)^T = g^T M


def surface_normals(gradients_world, view_dirs, two_sided=True) -> np.ndarray:
    """Unit normals ``-g_w / |g_w|`` (toward decreasing ``s``), ``(..., 3)`` float64.

    ``view_dirs``: unit vectors toward the eye (``-ray_direction``), broadcastable.
    ``two_sided``: flip normals with ``dot(n, V) < 0`` to face the viewer. Where
    ``|g_w| < GRADIENT_EPS`` the result is the zero vector (undefined normal).
    """
    g = np.asarray(gradients_world, dtype=np.float64)
    v = np.asarray(view_dirs, dtype=np.float64)
    length = np.linalg.norm(g, axis=-1, keepdims=True)
    defined = length >= GRADIENT_EPS
    n = np.where(defined, -g / np.where(defined, length, 1.0), 0.0)
    if two_sided:
        facing = np.sum(n * v, axis=-1, keepdims=True)
        n = np.where(facing < 0.0, -n, n)
    return n


def light_directions(view_dirs, lighting: Lighting) -> np.ndarray:
    """Per-point ``L``: the fixed light direction, or ``V`` itself for the headlight."""
    v = np.asarray(view_dirs, dtype=np.float64)
    if lighting.light_direction is None:
        return v
    return np.broadcast_to(np.asarray(lighting.light_direction, dtype=np.float64), v.shape)


def blinn_phong_factor(normals, light_dirs, view_dirs, lighting: Lighting) -> np.ndarray:
    """``f = ambient + diffuse max(n.L, 0) + specular max(n.H, 0)^shininess``, shape ``(...)``.

    All inputs ``(..., 3)`` unit vectors (broadcast); ``H = normalize(L + V)`` (0 where
    ``L = -V``). A zero-length normal (undefined, see ``surface_normals``) gives ``f = 1``.
    """
    n = np.asarray(normals, dtype=np.float64)
    light = np.asarray(light_dirs, dtype=np.float64)
    v = np.asarray(view_dirs, dtype=np.float64)
    n, light, v = np.broadcast_arrays(n, light, v)
    half = light + v
    half_len = np.linalg.norm(half, axis=-1, keepdims=True)
    half = np.where(half_len > 0.0, half / np.where(half_len > 0.0, half_len, 1.0), 0.0)
    n_dot_l = np.maximum(np.sum(n * light, axis=-1), 0.0)
    n_dot_h = np.maximum(np.sum(n * half, axis=-1), 0.0)
    f = lighting.ambient + lighting.diffuse * n_dot_l + lighting.specular * n_dot_h**lighting.shininess
    defined = np.sum(n * n, axis=-1) > 0.0
    return np.where(defined, f, 1.0)


def shading_factor(gradients_world, view_dirs, lighting: Lighting) -> np.ndarray:
    """``f`` from world gradients: ``blinn_phong_factor(surface_normals(g, V), L(V), V)``."""
    v = np.asarray(view_dirs, dtype=np.float64)
    n = surface_normals(gradients_world, v, lighting.two_sided)
    return blinn_phong_factor(n, light_directions(v, lighting), v, lighting)

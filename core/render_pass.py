# SPDX-License-Identifier: GPL-3.0-or-later
"""What a flipbook pass asks of a volume's render, bpy-free (docs/design.md §11, *Passes*).

A flipbook renders each frame several times through ``PIV_RENDER``; every render but the
colour pass draws the volumes with a :class:`RenderPass` that changes how they are drawn,
never the data:

- ``LIGHT``: lit by one sun (``light``) and nothing else: the scene's lights and world
  off, nothing emitting (the Emission Field off, and the main field scatters instead of
  glowing), self-shadowed through the light-transmittance volumes as the lit renderer
  does. A volume that scatters keeps its albedo and anisotropy; one that does not is lit as
  a scatterer whose albedo is its ramp's colour (the ramp colour of the ``tau_c`` model, an
  isotropic phase), so a flame's soot is lit as its colour says. Isosurface modes keep
  Blinn–Phong, lit from the sun's side.
- ``DARK``: every light and the world off, the Emission Field on: what the medium emits,
  absorbed by itself (a scatterer is black without light), i.e. the six-way map's emission
  and the emission pass.
- ``MOTION``: the alpha-weighted mean along each view ray of a per-voxel quantity (the
  screen motion and view depth, ``blender.render_pass``): the main field keeps its
  extinction with a white colour and that quantity as its per-voxel colour (the
  ``COLOUR_FIELD`` variant divides by its weight after interpolating), so a pixel's RGB is
  ``Σ w_i q_i`` with ``Σ w_i`` its alpha; no light, no emission, DVR.

:func:`pass_settings` and :func:`white_transfer_function` make those changes on the frozen
``VolumeSettings`` and on the ``TransferFunction``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .scattering import Light, ScatteringMedium, SceneLighting
from .shading import Lighting
from .transfer import TransferFunction

__all__ = ["PASS_KINDS", "RenderPass", "pass_settings", "white_transfer_function",
           "RAMP_ALBEDO"]

PASS_KINDS = ("LIGHT", "DARK", "MOTION")
# How a volume that does not scatter is lit for the six-way maps: its ramp's colour as the
# albedo, isotropic.
RAMP_ALBEDO = ScatteringMedium(None, 0.0)


@dataclass(frozen=True)
class RenderPass:
    """One render of a flipbook frame. ``light``: the ``LIGHT`` pass's sun (a
    ``core.scattering.Light``). ``MOTION``: ``object_motion`` {object name: 4x4 world
    motion over one flipbook frame (next world matrix @ inverse of this one)},
    ``seconds`` (one flipbook frame), ``frame`` and ``step`` (the scene frame and the
    flipbook's step, for a simulation's next cache frame), ``reference_depth`` (subtracted
    from the view depth so half floats keep its precision)."""
    kind: str
    light: Light = None
    object_motion: dict = field(default_factory=dict, compare=False)
    seconds: float = 0.0
    frame: int = 0
    step: int = 1
    reference_depth: float = 0.0

    def __post_init__(self):
        if self.kind not in PASS_KINDS:
            raise ValueError(f"unknown render pass {self.kind!r}; expected one of {PASS_KINDS}")
        if self.kind == "LIGHT" and not isinstance(self.light, Light):
            raise ValueError("a LIGHT pass needs its light (core.scattering.Light)")


def pass_settings(settings, render_pass):
    """``settings`` (a ``VolumeSettings``) as ``render_pass`` draws them."""
    if render_pass is None:
        return settings
    kind = render_pass.kind
    if kind == "MOTION":
        return replace(settings, mode="DVR", isosurfaces=(), shading=False, emission=False,
                       scattering=None, scene_lighting=None, colour=True)
    medium = settings.scattering or RAMP_ALBEDO
    if kind == "DARK":
        return replace(settings, shading=False, scattering=medium,
                       scene_lighting=SceneLighting((), (0.0, 0.0, 0.0)))
    light = render_pass.light
    changes = dict(emission=False, scattering=medium,
                   scene_lighting=SceneLighting((light,), (0.0, 0.0, 0.0)))
    if (settings.drawn_mode or "ISOSURFACES") != "DVR":
        toward = tuple(-np.asarray(light.direction))
        lighting = settings.lighting
        changes["lighting"] = Lighting(ambient=0.0, diffuse=lighting.diffuse,
                                       specular=lighting.specular,
                                       shininess=lighting.shininess,
                                       two_sided=lighting.two_sided, light_direction=toward)
    return replace(settings, **changes)


def white_transfer_function(tf):
    """``tf`` with the same extinction everywhere and a white colour in the ``tau_c`` model
    (emission density = extinction): a segment's colour is then its opacity, so a tint
    gives the opacity-weighted tint."""
    rgba = np.array(tf.knot_rgba, dtype=np.float64)
    rgba[:, :3] = 1.0
    return TransferFunction.from_knots(tf.knots, rgba, tf.extinction, "tau_c")

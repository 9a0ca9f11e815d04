# SPDX-License-Identifier: GPL-3.0-or-later
"""A material's volume shader as Cycles evaluates it, and what the extension draws of it
(bpy-free; docs/design.md §5, *The domain's material*). ``blender/materials.py`` reads the
node tree into a :class:`VolumeShader`; this module holds the arithmetic.

Cycles' closures per unit length (``kernel/svm/closure.h``), with ``d`` the density:

* **Principled Volume**: ``d = Density × density attribute``, ``C = Color × colour
  attribute``; scattering ``σ_s = C d``; extinction ``σ_t = (C + max(1 − C, 0) ·
  max(1 − √A, 0)) d`` with ``A`` the Absorption Color; emission ``Emission Strength ×
  Emission Color`` wherever the volume is (not × d); blackbody ``σ_SB·10⁻⁶/π ·
  mix(1, T⁴, Blackbody Intensity) · Blackbody Tint · Blackbody(T)`` with ``T =
  Temperature × temperature attribute``.
* **Volume Scatter**: ``σ_s = σ_t = Color × Density`` (albedo 1 per channel).
* **Volume Absorption**: ``σ_t = (1 − Color) × Density``, no scattering.
* **Emission** (in a volume): ``Strength × Color`` everywhere.
* **Add Shader**: the coefficients add.

A :class:`VolumeShader` is that sum with its constant inputs: ``scattering`` and
``absorption`` per unit of the density attribute (Density included), ``emission``,
the blackbody terms and the attribute names, plus ``notes``: what the extension does not
follow (an input driven by a texture, several phase functions, ...), each a sentence the
panel and the render report show.

What the extension draws (:func:`extension_look`): one extinction (the channels' mean
when the absorption is coloured: the extension's extinction is one number, noted), the
albedo ``σ_s / σ_t`` per channel (clipped to [0, 1]), the anisotropy (clipped to the
renderer's ±0.95), and the blackbody fire. With a black Absorption Color and ``C ≤ 1`` the
extinction is exactly ``d`` and the albedo exactly ``C``: Quick Smoke's material
(Density 5, Color 0.5) is extinction 5 per unit density, albedo 0.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .scattering import MAX_ANISOTROPY

__all__ = ["VolumeShader", "MediumLook", "extension_look", "principled_coefficients"]

# Channels of the extinction closer than this (relative) count as grey.
GREY_TOLERANCE = 1e-3


def _rgb(value, name):
    rgb = tuple(float(v) for v in tuple(value)[:3])
    if len(rgb) != 3 or not all(math.isfinite(v) for v in rgb):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return rgb


def principled_coefficients(colour, density, absorption_colour):
    """(σ_s, σ_t) rgb of Principled Volume per unit of its density attribute, at colour
    ``colour`` (Color × colour attribute), ``density`` (the Density input) and
    ``absorption_colour``: Cycles' formula, negative inputs clamped as Cycles does."""
    c = np.maximum(np.asarray(_rgb(colour, "colour")), 0.0)
    d = max(float(density), 0.0)
    a = np.sqrt(np.maximum(np.asarray(_rgb(absorption_colour, "absorption colour")), 0.0))
    absorption = np.maximum(1.0 - c, 0.0) * np.maximum(1.0 - a, 0.0)
    return tuple(c * d), tuple((c + absorption) * d)


@dataclass(frozen=True)
class VolumeShader:
    """The constant inputs of a volume shader, in Cycles' terms (see the module)."""
    scattering: tuple = (0.0, 0.0, 0.0)
    absorption: tuple = (0.0, 0.0, 0.0)
    anisotropy: float = 0.0
    emission: tuple = (0.0, 0.0, 0.0)
    blackbody_intensity: float = 0.0
    blackbody_tint: tuple = (1.0, 1.0, 1.0)
    temperature: float = 1000.0
    density_attribute: str = ""
    colour_attribute: str = ""
    temperature_attribute: str = ""
    absorption_colour: tuple = (0.0, 0.0, 0.0)   # Principled's, to redo σ_t per voxel colour
    notes: tuple = field(default=())

    def __post_init__(self):
        for name in ("scattering", "absorption", "emission", "blackbody_tint",
                     "absorption_colour"):
            object.__setattr__(self, name, _rgb(getattr(self, name), name))
        for name in ("anisotropy", "blackbody_intensity", "temperature"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "notes", tuple(self.notes))

    # -- the nodes --------------------------------------------------------------------

    @classmethod
    def principled(cls, colour=(0.5, 0.5, 0.5), density=1.0, anisotropy=0.0,
                   absorption_colour=(0.0, 0.0, 0.0), emission_strength=0.0,
                   emission_colour=(1.0, 1.0, 1.0), blackbody_intensity=0.0,
                   blackbody_tint=(1.0, 1.0, 1.0), temperature=1000.0,
                   density_attribute="density", colour_attribute="",
                   temperature_attribute="temperature", notes=()):
        """Principled Volume (its defaults are the node's)."""
        colour, absorption_colour = _rgb(colour, "colour"), _rgb(absorption_colour,
                                                                  "absorption colour")
        scattering, extinction = principled_coefficients(colour, density, absorption_colour)
        emission = np.maximum(float(emission_strength), 0.0) * np.asarray(
            _rgb(emission_colour, "emission colour"))
        return cls(scattering, tuple(np.subtract(extinction, scattering)), anisotropy,
                   tuple(emission), max(float(blackbody_intensity), 0.0), blackbody_tint,
                   temperature, density_attribute, colour_attribute,
                   temperature_attribute, absorption_colour, notes)

    @classmethod
    def scatter(cls, colour=(0.8, 0.8, 0.8), density=1.0, anisotropy=0.0, notes=()):
        """Volume Scatter: scattering = extinction = Color × Density."""
        coefficient = tuple(np.maximum(_rgb(colour, "colour"), 0.0) * max(float(density), 0.0))
        return cls(scattering=coefficient, anisotropy=anisotropy, notes=notes)

    @classmethod
    def absorber(cls, colour=(0.8, 0.8, 0.8), density=1.0, notes=()):
        """Volume Absorption: extinction = (1 − Color) × Density."""
        coefficient = np.maximum(1.0 - np.asarray(_rgb(colour, "colour")), 0.0)
        return cls(absorption=tuple(coefficient * max(float(density), 0.0)), notes=notes)

    @classmethod
    def emitter(cls, colour=(1.0, 1.0, 1.0), strength=1.0, notes=()):
        """An Emission node as a volume shader: Strength × Color everywhere."""
        return cls(emission=tuple(np.asarray(_rgb(colour, "colour"))
                                  * max(float(strength), 0.0)), notes=notes)

    def plus(self, other):
        """Both shaders at once (Add Shader): coefficients add; one phase function (the
        scattering-weighted anisotropy, noted when they differ)."""
        notes = list(self.notes) + list(other.notes)
        weights = (sum(self.scattering), sum(other.scattering))
        anisotropy = self.anisotropy if weights[1] <= 0.0 else other.anisotropy
        if min(weights) > 0.0:
            anisotropy = ((self.anisotropy * weights[0] + other.anisotropy * weights[1])
                          / sum(weights))
            if abs(self.anisotropy - other.anisotropy) > 1e-6:
                notes.append(f"two scatterers with anisotropy {self.anisotropy:g} and "
                             f"{other.anisotropy:g}: drawn with one phase function "
                             f"(g = {anisotropy:.3g})")
        attributes = {}
        for name in ("density_attribute", "colour_attribute", "temperature_attribute"):
            mine, theirs = getattr(self, name), getattr(other, name)
            if mine and theirs and mine != theirs:
                notes.append(f"two shaders name {name.replace('_', ' ')}s {mine!r} and "
                             f"{theirs!r}: {mine!r} is drawn")
            attributes[name] = mine or theirs
        blackbody = self if self.blackbody_intensity >= other.blackbody_intensity else other
        if min(self.blackbody_intensity, other.blackbody_intensity) > 0.0:
            notes.append("two blackbody emitters: only the stronger is drawn")
        return VolumeShader(
            tuple(np.add(self.scattering, other.scattering)),
            tuple(np.add(self.absorption, other.absorption)), anisotropy,
            tuple(np.add(self.emission, other.emission)), blackbody.blackbody_intensity,
            blackbody.blackbody_tint, blackbody.temperature, notes=tuple(notes),
            absorption_colour=(self if sum(self.absorption) >= sum(other.absorption)
                               else other).absorption_colour, **attributes)

    # -- what it is -------------------------------------------------------------------

    @property
    def extinction(self):
        """σ_t rgb per unit of the density attribute."""
        return tuple(np.add(self.scattering, self.absorption))

    @property
    def emits(self):
        return max(self.emission) > 0.0

    @property
    def blackbody(self):
        return self.blackbody_intensity > 0.0


@dataclass(frozen=True)
class MediumLook:
    """What the extension draws of a :class:`VolumeShader`: ``extinction`` (one number,
    per unit of the density attribute), ``albedo`` rgb in [0, 1] (None: nothing scatters),
    ``anisotropy`` in ±0.95, and ``notes`` (the shader's and the mapping's)."""
    extinction: float
    albedo: tuple
    anisotropy: float
    notes: tuple


def extension_look(shader: VolumeShader) -> MediumLook:
    """The extension's extinction, albedo and anisotropy for ``shader`` (module docstring);
    what it cannot follow is added to the notes."""
    notes = list(shader.notes)
    extinction_rgb = np.asarray(shader.extinction)
    extinction = float(extinction_rgb.mean())
    if extinction > 0.0 and (extinction_rgb.max() - extinction_rgb.min()) > GREY_TOLERANCE * extinction:
        notes.append("the extinction differs per channel "
                     f"({', '.join(f'{v:.3g}' for v in extinction_rgb)}: a coloured Absorption "
                     f"Color or Color); drawn with their mean {extinction:.3g}, so shadows "
                     "and the smoke's edge are not tinted")
    albedo = None
    scattering = np.asarray(shader.scattering)
    if scattering.max() > 0.0 and extinction > 0.0:
        raw = scattering / extinction
        albedo = tuple(float(a) for a in np.clip(raw, 0.0, 1.0))
        if raw.max() > 1.0 + 1e-6:
            notes.append(f"the scattering exceeds the extinction (albedo {raw.max():.3g}); "
                         "drawn with albedo 1")
    anisotropy = float(np.clip(shader.anisotropy, -MAX_ANISOTROPY, MAX_ANISOTROPY))
    if albedo is not None and abs(anisotropy - shader.anisotropy) > 1e-9:
        notes.append(f"Anisotropy {shader.anisotropy:g} is drawn as {anisotropy:g} (the "
                     "renderer's limit)")
    return MediumLook(extinction, albedo, anisotropy, tuple(notes))

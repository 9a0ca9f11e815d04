# SPDX-License-Identifier: GPL-3.0-or-later
"""One frozen, bpy-free description of how a volume is drawn (docs/design.md §5).

The Blender layer reads a volume's ``piv`` settings once per frame into a
:class:`VolumeSettings` (``blender/settings.snapshot``); the GPU renderer, the CPU reference
helpers and the benchmarks all take this object, so no one reads the RNA at another depth
or maps it to ``core.shading`` objects by hand. The identifiers are the saved enum ids of
``properties.py`` (one vocabulary for the UI, the renderer and the reference).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from .render_plan import TECHNIQUES, splits_segments
from .shading import Isosurface, Lighting

CLASSIFICATIONS = ("PRE_CLASSIFIED", "POST_CLASSIFIED", "PRE_INTEGRATED")
MODES = ("DVR", "ISOSURFACES", "MIXED")
RAY_SAMPLES = ("RAY", "VOXEL_PLANES")
TABLE_METHODS = ("EXACT", "INTEGRAL")
TABLE_SIZES = (64, 128, 256, 512, 1024)


def _one_of(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; expected one of {allowed}")
    return value


@dataclass(frozen=True)
class VolumeSettings:
    """How one volume is drawn this frame. ``table_size`` None is Auto
    (``core.table_plan``); ``isosurfaces`` holds the enabled ones inside the ramp's range;
    ``lighting`` carries the light direction resolved for this frame (None: headlight);
    ``emission``: a second, purely emitting field with its own table is drawn
    (pre-integrated classification only, so it is False for the others); ``scattering``: a
    ``core.scattering.ScatteringMedium`` when the volume scatters the scene's lights
    (``scene_lighting``, a ``core.scattering.SceneLighting``), DVR mode only, in place of
    Blinn-Phong shading. ``colour``: a per-voxel colour (a smoke's colour grids) tints
    the main field's colour, lit or not."""

    technique: str = "RAYCAST"
    classification: str = "PRE_INTEGRATED"
    mode: str = "DVR"
    sampling_rate: float = 1.0
    ray_samples: str = "VOXEL_PLANES"
    jitter: bool = False
    table_size: int | None = None
    table_method: str = "EXACT"
    shading: bool = False
    lighting: Lighting = field(default_factory=Lighting)
    isosurfaces: tuple = ()
    split_segments: bool = True
    emission: bool = False
    scattering: object = None
    scene_lighting: object = None
    colour: bool = False

    def __post_init__(self):
        _one_of("technique", self.technique, TECHNIQUES)
        _one_of("classification", self.classification, CLASSIFICATIONS)
        _one_of("mode", self.mode, MODES)
        _one_of("ray_samples", self.ray_samples, RAY_SAMPLES)
        _one_of("table_method", self.table_method, TABLE_METHODS)
        if self.table_size is not None:
            _one_of("table_size", int(self.table_size), TABLE_SIZES)
            object.__setattr__(self, "table_size", int(self.table_size))
        rate = float(self.sampling_rate)
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"sampling_rate must be finite and > 0, got {self.sampling_rate}")
        object.__setattr__(self, "sampling_rate", rate)
        object.__setattr__(self, "jitter", bool(self.jitter))
        object.__setattr__(self, "shading", bool(self.shading))
        object.__setattr__(self, "split_segments", bool(self.split_segments))
        object.__setattr__(self, "colour", bool(self.colour))
        object.__setattr__(self, "emission", bool(self.emission)
                           and self.classification == "PRE_INTEGRATED")
        if not isinstance(self.lighting, Lighting):
            raise ValueError("lighting must be a core.shading.Lighting")
        surfaces = tuple(self.isosurfaces)
        if not all(isinstance(s, Isosurface) for s in surfaces):
            raise ValueError("isosurfaces must be core.shading.Isosurface values")
        object.__setattr__(self, "isosurfaces", surfaces)
        from .scattering import ScatteringMedium, SceneLighting
        if self.scattering is not None:
            if not isinstance(self.scattering, ScatteringMedium):
                raise ValueError("scattering must be a core.scattering.ScatteringMedium")
            if self.mode != "DVR":
                object.__setattr__(self, "scattering", None)   # isosurfaces stay Blinn-Phong
        if self.scattering is not None:
            lighting = self.scene_lighting or SceneLighting()
            if not isinstance(lighting, SceneLighting):
                raise ValueError("scene_lighting must be a core.scattering.SceneLighting")
            object.__setattr__(self, "scene_lighting", lighting)
        else:
            object.__setattr__(self, "scene_lighting", None)

    @property
    def drawn_mode(self):
        """The mode actually drawn: isosurface modes without a surface fall back to DVR
        (MIXED) or draw nothing (ISOSURFACES gives None)."""
        if self.mode != "DVR" and not self.isosurfaces:
            return "DVR" if self.mode == "MIXED" else None
        return self.mode

    @property
    def shaded(self):
        """Whether the volume part is lit by Blinn-Phong (isosurfaces always are; a
        scattering volume is lit by its scattering instead)."""
        return self.shading and self.drawn_mode != "ISOSURFACES" and self.scattering is None

    @property
    def lights(self):
        """The scene lights a scattering volume is lit by (() when it does not scatter)."""
        return self.scene_lighting.lights if self.scattering is not None else ()

    @property
    def splits(self):
        """Whether the ray caster integrates each segment as its two halves
        (``render_plan.splits_segments``)."""
        return splits_segments(self.technique, self.ray_samples, self.classification,
                               self.drawn_mode or "ISOSURFACES", self.split_segments)

    @property
    def length_rule(self):
        """How the shader serves lengths between table layers (``table_plan.layer_errors``):
        the split ray caster rescales the nearest layer, everything else blends two."""
        return "nearest" if self.splits else "ratio"

    @property
    def lighting_weights(self):
        lighting = self.lighting
        return (lighting.ambient, lighting.diffuse, lighting.specular, lighting.shininess)

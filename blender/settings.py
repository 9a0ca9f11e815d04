# SPDX-License-Identifier: GPL-3.0-or-later
"""A volume's ``piv`` settings read once into a frozen ``core.volume_settings.VolumeSettings``
(the only place the renderer's view of the RNA is made; docs/design.md §5), after
:func:`check_settings` found every number it draws with finite."""

import math

import numpy as np

from ..core.scattering import ScatteringMedium
from ..core.shading import Isosurface, Lighting
from ..core.volume_settings import VolumeSettings


# Float settings that never shape a frame (bookkeeping, or derived from another setting).
NOT_DRAWN_NUMBERS = {"last_bake_ms", "data_value"}


class InvalidSetting(ValueError):
    """A drawing setting holds a value no volume can be drawn with (RNA float properties
    accept NaN and inf from Python)."""


def _non_finite(data, prefix=""):
    """UI names (with ``prefix``) of the float properties of ``data`` that are NaN or inf."""
    bad = []
    for prop in data.bl_rna.properties:
        if prop.type != "FLOAT" or prop.identifier in NOT_DRAWN_NUMBERS:
            continue
        value = getattr(data, prop.identifier)
        values = tuple(value) if prop.array_length > 0 else (value,)
        if not all(math.isfinite(v) for v in values):
            shown = ", ".join(f"{v:g}" for v in values)
            bad.append(f"{prefix}{prop.name} is {shown if len(values) == 1 else f'({shown})'}")
    return bad


def check_settings(owner, label=None):
    """Raise :class:`InvalidSetting` naming ``label`` (the object the user knows; default
    the datablock's name) and every non-finite number among ``owner``'s drawing settings:
    the ``piv`` floats (extinction, data range, emission field, sampling, lighting,
    scattering) and those of its enabled isosurfaces. The one check every path that draws
    a volume passes (:func:`snapshot`, and ``renderer.scene_draw`` before it reads data)."""
    piv = owner.piv
    bad = _non_finite(piv)
    for index, iso in enumerate(piv.isosurfaces):
        if iso.enabled:
            bad += _non_finite(iso, f"Isosurface {index + 1} ")
    if bad:
        raise InvalidSetting(f"{label or owner.name}: {'; '.join(bad)} (not a finite number; "
                             "set from Python?)")


def light_direction(piv, depsgraph, centre):
    """World direction toward the light, None for the headlight. Suns shine along their -Z;
    point, spot and area lights are taken from ``centre``, the volume's centre in world space
    (one direction per volume keeps the cost independent of the light type)."""
    light = piv.light_object
    if piv.light_source != "OBJECT" or light is None or light.type != "LIGHT":
        return None
    if depsgraph is not None:
        light = light.evaluated_get(depsgraph)
    matrix = np.array([list(row) for row in light.matrix_world], dtype=np.float64)
    if light.data.type == "SUN":
        direction = matrix[:3, 2]
    else:
        direction = matrix[:3, 3] - np.asarray(centre, dtype=np.float64)
    norm = np.linalg.norm(direction)
    return None if norm < 1e-12 else tuple(direction / norm)


def snapshot(owner, depsgraph=None, centre=(0.0, 0.0, 0.0), scene=None):
    """The drawing settings of ``owner`` (a Volume or fluid-domain Mesh datablock) for this
    frame; ``centre`` (the volume's centre in world space) places a point light relative to
    it (``blender.volume_source.VolumeData.world_centre``); ``scene``: the frame's lights
    (``blender.lights.read_scene``), read here when a scattering volume needs them and none
    is given). Raises :class:`InvalidSetting` first when a drawing setting is not a finite
    number (:func:`check_settings`)."""
    check_settings(owner)
    piv = owner.piv
    lighting = Lighting(ambient=piv.ambient, diffuse=piv.diffuse, specular=piv.specular,
                        shininess=piv.shininess, two_sided=piv.two_sided,
                        light_direction=light_direction(piv, depsgraph, centre))
    surfaces = tuple(Isosurface(iso.value, tuple(iso.colour), iso.opacity)
                     for iso in piv.enabled_isosurfaces())
    scattering = scene_lights = None
    if piv.scattering:
        scattering = ScatteringMedium(
            None if piv.albedo_source == "RAMP" else tuple(piv.albedo), piv.anisotropy)
        if depsgraph is not None:
            from .lights import scene_lighting
            scene_lights, _dropped = scene_lighting(depsgraph, piv.world_ambient, scene)
    return VolumeSettings(
        technique=piv.technique, classification=piv.classification, mode=piv.mode,
        sampling_rate=piv.sampling_rate, ray_samples=piv.ray_samples, jitter=piv.jitter,
        table_size=None if piv.table_size == "AUTO" else int(piv.table_size),
        table_method=piv.table_method, shading=piv.shading, lighting=lighting,
        isosurfaces=surfaces, split_segments=piv.split_segments,
        emission=bool(piv.emission_grid) and piv.classification == "PRE_INTEGRATED",
        scattering=scattering, scene_lighting=scene_lights, colour=bool(piv.colour_grid))

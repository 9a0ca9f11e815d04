# SPDX-License-Identifier: GPL-3.0-or-later
"""A volume's ``piv`` settings read once into a frozen ``core.volume_settings.VolumeSettings``
(the only place the renderer's view of the RNA is made; docs/design.md §5)."""

import numpy as np

from ..core.scattering import ScatteringMedium
from ..core.shading import Isosurface, Lighting
from ..core.volume_settings import VolumeSettings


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
    is given."""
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

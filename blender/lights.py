# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's lights and world colour as a ``core.scattering.SceneLighting`` (what
scattering volumes are lit by), read from the evaluated depsgraph."""

import numpy as np

from ..core.scattering import LIGHT_KINDS, LIGHT_SETTINGS, MAX_LIGHTS, Light, SceneLighting


def world_colour(scene):
    """The world's uniform colour (its Background node's colour x strength where it has nodes
    and they are not driven by a texture), scene-linear RGB; black without a world."""
    world = scene.world
    if world is None:
        return (0.0, 0.0, 0.0)
    tree = world.node_tree if getattr(world, "use_nodes", True) else None
    if tree is not None:
        background = next((n for n in tree.nodes if n.type == "BACKGROUND"), None)
        if background is not None and not background.inputs["Color"].is_linked:
            strength = background.inputs["Strength"].default_value
            return tuple(float(c) * strength for c in background.inputs["Color"].default_value[:3])
    return tuple(float(c) for c in world.color[:3])


def _light(obj, matrix):
    """The ``core.scattering.Light`` of a light object: what every kind has, and the
    settings its kind reads (``core.scattering.LIGHT_SETTINGS``)."""
    data = obj.data
    matrix = np.array([list(row) for row in matrix], dtype=np.float64)
    travel = -matrix[:3, 2]            # Blender lights shine along their local -Z
    own = {name: getattr(data, attribute)
           for name, attribute in LIGHT_SETTINGS.get(data.type, {}).items()}
    return Light(kind=data.type, colour=tuple(data.color),
                 strength=max(float(data.energy), 0.0), position=tuple(matrix[:3, 3]),
                 direction=tuple(travel), local_x=tuple(matrix[:3, 0]),
                 local_y=tuple(matrix[:3, 1]),
                 volume_factor=max(float(getattr(data, "volume_factor", 1.0)), 0.0), **own)


def read_scene(depsgraph):
    """(lights, names left out past MAX_LIGHTS, world colour) of the evaluated scene: the
    lights of ``core.scattering.LIGHT_KINDS`` in name order. Read once per frame and shared
    by every scattering volume (``scene_lighting``)."""
    found = []
    for instance in depsgraph.object_instances:
        obj = instance.object
        if obj.type != "LIGHT" or obj.data.type not in LIGHT_KINDS:
            continue
        found.append((obj.name, _light(obj, instance.matrix_world)))
    found.sort(key=lambda item: item[0])
    return (tuple(light for _name, light in found[:MAX_LIGHTS]),
            tuple(name for name, _light in found[MAX_LIGHTS:]), world_colour(depsgraph.scene))


def scene_lighting(depsgraph, ambient=True, scene=None):
    """(SceneLighting, names of the lights left out past MAX_LIGHTS): the scene's lights
    (``scene``: what ``read_scene`` gave this frame, read now when None) and the world
    colour as ambient light when ``ambient``."""
    lights, dropped, colour = scene if scene is not None else read_scene(depsgraph)
    return SceneLighting(lights, colour if ambient else (0.0, 0.0, 0.0)), dropped

# SPDX-License-Identifier: GPL-3.0-or-later
"""Meshes whose material is a volume (a fog box): what ``PIV_RENDER`` draws of them, as the
medium Cycles renders (docs/design.md §5, *Fog boxes*).

A mesh qualifies when every material it has is volume-only (a linked Volume output, no
Surface) and it is not a fluid domain (those draw their cache). Its medium is the first
material's volume shader read with constant inputs (``blender.materials``): extinction,
scattering albedo and phase, constant emission. It is drawn through the volume pipeline as
a field over the mesh's bounds, so it is interleaved with the volumes it overlaps, lit by
the scene's lights, shadowed and shadowing like them:

* the field is the mesh's occupancy: a box mesh (its vertices on its bounding box's
  corners) is 1 everywhere, exactly; another closed mesh is sampled at
  ``OCCUPANCY_EDGE`` voxels along its longest side, each voxel ``clip(0.5 − d / h, 0,
  1)`` of its centre's signed distance ``d`` to the surface (``h`` the voxel's smallest
  side), so the surface is placed to a fraction of a voxel and softened over one;
* the transfer function is linear in the occupancy, extinction the shader's (the mean of
  its channels), black colour (a scattering medium's colour is its albedo; one that does
  not scatter only absorbs); constant emission is an Emission Field of the same occupancy.

What the medium cannot follow (a textured density, a coloured extinction, several
materials) is noted; the render report names it.

A fluid domain's material with Emission Strength: Cycles emits Strength × Emission Color
evenly through the box of the frame's grid (its texture of the cache covers the active
voxels' box and half a voxel beyond: measured, the glow is that box, not the smoke nor
the domain), which is a
medium of the same kind: a pure emitter over that box (:func:`domain_glows`), interleaved
with the smoke that absorbs it.
"""

from dataclasses import dataclass
import hashlib

import numpy as np

from ..core.scattering import ScatteringMedium
from ..core.transfer import TransferFunction
from ..core.volume_material import extension_look
from ..core.volume_settings import VolumeSettings
from . import materials
from .fluid_cache import fluid_modifier
from .volume_source import FLUID_MARGIN, VolumeData, load_object_data

OCCUPANCY_EDGE = 32          # voxels along the longest side of a non-box mesh's field
# Voxels per axis of a box's (constant) field: only its light-transmittance volumes and the
# ray caster's segments depend on it, so thin layers get as many as thick ones.
BOX_EDGE = 32
BOX_TOLERANCE = 1e-6         # relative to the box's size: vertices on its corners

# Resources of a domain's glow are kept under its mesh's name with this suffix.
GLOW_SUFFIX = "#glow"

_cache = {}


def is_medium_mesh(obj):
    """A mesh object drawn as a medium: every material volume-only, not a fluid domain."""
    if obj is None or obj.type != "MESH" or fluid_modifier(obj) is not None:
        return False
    found = [slot.material for slot in obj.material_slots if slot.material is not None]
    return bool(found) and all(materials.is_volume_only(m) for m in found)


def domain_glows(obj):
    """A fluid domain drawn by the extension whose volume material has Emission Strength
    (and a Density, without which Cycles draws no volume at all)."""
    if obj is None or fluid_modifier(obj) is None or not obj.data.piv.enabled:
        return False
    material = materials.object_volume_material(obj)
    shader = materials.read_volume_shader(material) if material is not None else None
    return shader is not None and shader.emits and max(shader.extinction) > 0.0


def drawn_as_medium(obj):
    """Whether final renders draw ``obj`` (original) as a medium: a fog mesh, or a domain's
    even glow."""
    return is_medium_mesh(obj) or domain_glows(obj)


@dataclass
class MeshMedium:
    """One medium mesh for this frame: ``owner`` names its GPU resources and table bakes
    (the mesh datablock's ``name_full``)."""
    owner: str
    name: str
    data: VolumeData
    settings: VolumeSettings
    tf: TransferFunction
    emission_tf: TransferFunction
    notes: tuple


def _vertices(mesh):
    vertices = np.empty((len(mesh.vertices), 3), dtype=np.float64)
    mesh.vertices.foreach_get("co", vertices.ravel())
    return vertices


def _is_box(vertices, low, high):
    """Whether every vertex is a corner of the bounding box [low, high]."""
    tolerance = BOX_TOLERANCE * max(float(np.max(high - low)), 1e-12)
    on_low = np.abs(vertices - low) <= tolerance
    on_high = np.abs(vertices - high) <= tolerance
    return bool(np.all(on_low | on_high))


def _shape(size, edge):
    """Voxels per axis for a box ``size`` with ``edge`` along its longest side (at least 2)."""
    voxel = float(np.max(size)) / edge
    return tuple(int(max(2, round(s / voxel))) for s in size)


def occupancy(mesh, low, high):
    """The mesh's occupancy field over [low, high] (see the module): float32 [x, y, z]."""
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree
    size = high - low
    shape = _shape(size, OCCUPANCY_EDGE)
    voxel = size / np.asarray(shape)
    vertices = _vertices(mesh)
    mesh.calc_loop_triangles()
    triangles = np.empty((len(mesh.loop_triangles), 3), dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", triangles.ravel())
    tree = BVHTree.FromPolygons(vertices.tolist(), triangles.tolist(), all_triangles=True)
    h = float(voxel.min())
    field = np.zeros(shape, dtype=np.float32)
    centres = [a + (np.arange(n) + 0.5) * v for a, n, v in zip(low, shape, voxel)]
    for i, x in enumerate(centres[0]):
        for j, y in enumerate(centres[1]):
            for k, z in enumerate(centres[2]):
                point = Vector((x, y, z))
                location, normal, _index, distance = tree.find_nearest(point)
                if location is None:
                    continue
                inside = (point - location).dot(normal) < 0.0
                signed = -distance if inside else distance
                field[i, j, k] = min(max(0.5 - signed / h, 0.0), 1.0)
    return field


def _field(obj, mesh, name):
    """(VolumeData of the occupancy over the mesh's bounds, note or None); cached under
    ``name`` (the original mesh's) by the geometry."""
    vertices = _vertices(mesh)
    if len(vertices) == 0:
        return None, f"{obj.name}: an empty mesh with a volume material; not drawn"
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    size = high - low
    if not np.all(size > 1e-9 * max(float(size.max()), 1e-30)):
        return None, f"{obj.name}: a flat mesh holds no volume; its volume material is not drawn"
    digest = hashlib.sha1(vertices.tobytes()).hexdigest()
    key = ("medium", name, digest, len(mesh.polygons))
    cached = _cache.get(name)
    if cached is not None and cached[0] == key:
        return cached[1], cached[2]
    note = None
    if _is_box(vertices, low, high):
        field = np.ones((BOX_EDGE,) * 3, dtype=np.float32)
    else:
        field = occupancy(mesh, low, high)
        note = (f"{obj.name}: not a box; its volume is drawn from a {field.shape[0]}×"
                f"{field.shape[1]}×{field.shape[2]} occupancy of the mesh (the surface "
                "softened over one voxel)")
    data = VolumeData(field, tuple(size / np.asarray(field.shape)), tuple(low), tuple(size),
                      key, emission=None)
    _cache[name] = (key, data, note)
    return data, note


def medium_of(obj, depsgraph=None, scene=None):
    """The :class:`MeshMedium` of ``obj`` (evaluated or original) this frame, or None when
    it has nothing to draw (the reason as its only note: ``(None, note)``). ``scene``: the
    frame's lights (``blender.lights.read_scene``)."""
    original = getattr(obj, "original", obj)
    if fluid_modifier(original) is not None:
        return _domain_glow(original, depsgraph)
    found = [slot.material for slot in original.material_slots if slot.material is not None]
    shader = materials.read_volume_shader(found[0]) if found else None
    if shader is None:
        return None, f"{original.name}: its volume material has no shader the extension reads"
    notes = list(shader.notes)
    others = [m.name for m in found[1:] if m != found[0]]
    if others:
        notes.append(f"{original.name}: only its first material {found[0].name!r} is drawn "
                     f"(not {', '.join(repr(n) for n in others)})")
    for attribute in (shader.density_attribute, shader.colour_attribute):
        # Cycles ignores an attribute the mesh does not have, as the constant medium does
        if attribute and attribute in original.data.attributes:
            notes.append(f"{original.name}: the mesh's attribute {attribute!r} is not read; "
                         "the medium is the material's constant")
    if shader.blackbody:
        notes.append(f"{original.name}: Blackbody Intensity of a mesh volume is not drawn")
    mesh = obj.data
    if not obj.is_evaluated and depsgraph is not None:
        mesh = obj.evaluated_get(depsgraph).data     # with its modifiers
    data, note = _field(original, mesh, original.data.name_full)
    if data is None:
        return None, note
    if note:
        notes.append(note)
    emitting = shader.emits
    if emitting:
        data = VolumeData(data.scalar, data.voxel_size, data.box_min, data.box_size,
                          data.key + ("emission",), emission=data.scalar)
    look = extension_look(shader)
    notes += [f"{original.name}: {n}" for n in look.notes if n not in shader.notes]
    scattering = (ScatteringMedium(look.albedo, look.anisotropy)
                  if look.albedo is not None else None)
    lighting = None
    if scattering is not None and depsgraph is not None:
        from .lights import scene_lighting
        lighting, _dropped = scene_lighting(depsgraph, True, scene)
    settings = VolumeSettings(emission=emitting, scattering=scattering,
                              scene_lighting=lighting)
    tf = TransferFunction.from_ramp([0.0, 1.0], [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)],
                                    extinction=max(look.extinction, 0.0))
    emission_tf = None
    if emitting:
        emission_tf = TransferFunction.from_ramp(
            [0.0, 1.0], [(0.0, 0.0, 0.0, 0.0), (*shader.emission, 0.0)], extinction=1.0,
            colour_model="associated")
    return MeshMedium(original.data.name_full, original.name, data, settings, tf, emission_tf,
                      tuple(dict.fromkeys(notes))), None


def _domain_glow(domain, depsgraph=None):
    """The even glow of a domain's Emission Strength over the box of this frame's grid (what
    Cycles fills: its texture of the cache covers the active voxels' box and half a voxel
    beyond, measured against Cycles)."""
    material = materials.object_volume_material(domain)
    shader = materials.read_volume_shader(material)
    smoke = load_object_data(domain, depsgraph)
    if smoke is None:
        return None, None                     # nothing due this frame
    # Cycles' box of the texture reaches half a voxel past the outer voxels (measured); the
    # smoke's box already holds FLUID_MARGIN voxels of background past them
    voxel = np.asarray(smoke.voxel_size)
    beyond = (0.5 - FLUID_MARGIN) * voxel
    size = np.asarray(smoke.box_size) + 2.0 * beyond
    field = np.ones((2, 2, 2), dtype=np.float32)     # constant: nothing to resolve
    data = VolumeData(field, tuple(size / 2), tuple(np.asarray(smoke.box_min) - beyond),
                      tuple(size), smoke.key + ("glow",), grid_matrix=smoke.grid_matrix,
                      emission=field)
    tf = TransferFunction.from_ramp([0.0, 1.0], [(0.0, 0.0, 0.0, 0.0)] * 2, extinction=0.0)
    emission_tf = TransferFunction.from_ramp(
        [0.0, 1.0], [(*shader.emission, 0.0)] * 2, extinction=1.0, colour_model="associated")
    return MeshMedium(domain.data.name_full + GLOW_SUFFIX,
                      f"{domain.name} (Emission Strength)", data,
                      VolumeSettings(emission=True), tf, emission_tf, ()), None


def forget(live_names=None):
    for name in list(_cache):
        if live_names is None or name not in live_names:
            del _cache[name]

# SPDX-License-Identifier: GPL-3.0-or-later
"""What a drawable object holds for the current frame: Blender Volume objects (VDB files and
sequences) and Mantaflow gas domains (a Mesh with a Fluid modifier, read from its OpenVDB
cache), turned into a scalar field in [0, 1] with its box. bpy + openvdb, no GPU.

Which file a frame uses follows Blender (``blender.frame_files``): a Volume's evaluated
datablock has the frame's file (``grids.frame_filepath``, the original datablock's is
empty), so sequences, offsets and the clip/repeat/ping-pong modes are Blender's own; a fluid
domain reads the cache frame Blender shows and places its cells as Blender does
(``blender.fluid_cache``). Nothing to draw this frame (a clipped sequence, a frame outside
the cache range, a frame whose grids are empty) is ``None``; data that should be there and
cannot be read raises :class:`blender.vdb.MissingVolumeData`.
"""

from dataclasses import dataclass
import os

import numpy as np
import bpy

from ..core.readers import VolumeReadError, downsample, downsample_factors
from . import vdb
from .fluid_cache import fluid_cache_frame, fluid_frame, fluid_modifier
from .frame_files import frame_file
from .vdb import MissingVolumeData

# Largest edge uploaded as a 3D texture; larger volumes are downsampled with a warning.
MAX_TEXTURE_EDGE = 1024

_cache = {}
# Per-volume edge limits learned from refused texture allocations (see reduce_edge_limit).
_edge_limits = {}


@dataclass
class VolumeData:
    """Scalar field in [0,1] indexed [x, y, z], with its box. ``box_min``/``box_size``/
    ``voxel_size`` are in box space; ``grid_matrix`` maps box space to the owner's object
    space (None when the grid is axis-aligned, which box space then equals)."""
    scalar: np.ndarray
    voxel_size: tuple
    box_min: tuple
    box_size: tuple
    key: tuple
    warnings: tuple = ()
    grid_matrix: np.ndarray = None
    emission: np.ndarray = None   # the emitting field in [0, 1], same box and shape as scalar
    # The smoke's per-voxel colour, [x, y, z, 4] in the same box: RGB premultiplied by A
    # (the colour grids x density, density), read as Cycles reads a domain's "color".
    colour: np.ndarray = None

    def object_matrix(self, world):
        """Box space to world: what the renderer draws the box with."""
        world = np.asarray(world, dtype=np.float64)
        return world if self.grid_matrix is None else world @ self.grid_matrix

    def world_centre(self, world):
        """The box centre in world space."""
        return self.centred_matrix(world)[:3, 3]

    def centred_matrix(self, world):
        """World matrix of the same box centred on its origin (core.volume.VolumeGrid)."""
        centre = np.eye(4)
        centre[:3, 3] = np.asarray(self.box_min) + 0.5 * np.asarray(self.box_size)
        return self.object_matrix(world) @ centre


# ------------------------------------------------------------------------------------------
# what owns the settings


def settings_owner(obj):
    """The datablock whose ``piv`` settings describe ``obj``: a Volume's data, or a fluid
    domain's mesh; None for anything else."""
    if obj is None:
        return None
    if obj.type == "VOLUME":
        return obj.data
    if fluid_modifier(obj) is not None:
        return obj.data
    return None


def object_of(owner):
    """The object the user knows for settings owner ``owner`` (a Volume, or a fluid domain's
    mesh): of the objects using it (linked duplicates share one) the first by name, so the
    choice is stable; None when no object uses it."""
    users = [obj for obj in bpy.data.objects if obj.data == owner]
    return min(users, key=lambda obj: obj.name) if users else None


def object_name(owner):
    """The name messages and generated datablocks use for ``owner``: its object's name
    ('Smoke Domain', not its mesh 'Cube.001'), the datablock's own without an object."""
    obj = object_of(owner)
    return obj.name if obj is not None else owner.name


# ------------------------------------------------------------------------------------------
# voxels


def _file_stamp(path):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


@dataclass(frozen=True)
class _Nothing:
    """A cached frame whose grids are empty: nothing to draw, and nothing to read again."""
    key: tuple


def load_volume_data(owner, path, fluid=None, label=None):
    """:class:`VolumeData` of ``owner`` (a datablock with ``piv``) from the VDB ``path``,
    from cache when nothing changed; None when the frame's grids are empty (a simulation
    before its smoke starts: nothing to draw). ``fluid`` (:class:`FluidFrame`) reads a
    domain's grids (the noise grids with Noise) and places them on the domain's cells
    instead of by their own transform. An empty emission grid is no emission. Raises
    :class:`blender.vdb.MissingVolumeData` naming ``label`` (the object the user knows; default the
    owner) and the file when the data cannot be read."""
    settings = owner.piv
    label = label or owner.name
    emission = _emission_settings(settings)
    colour = _colour_settings(settings)
    main = (path, settings.grid_name) if fluid is None else fluid.grid(settings.grid_name)
    glow = None
    if emission is not None:
        glow = (path, emission[0]) if fluid is None else fluid.grid(emission[0], like=main[1])
    tint = None
    if colour is not None:
        tint = _colour_sources(path, fluid, colour, main)
    sources = [main] + ([glow] if glow else []) + (
        list(tint[0]) + ([tint[1]] if tint[1] else []) if tint else [])
    files = sorted({file for file, _name in sources})
    stamps = tuple(_file_stamp(f) if f else None for f in files)
    for file, stamp in zip(files, stamps):
        if stamp is None:
            raise MissingVolumeData(f"{label}: volume file not found: {file or '(none)'}"
                                    + _missing_hint(fluid, file))
    if not settings.value_max > settings.value_min:
        raise ValueError(f"{label}: data maximum must be above the minimum")
    limit = min(MAX_TEXTURE_EDGE, _edge_limits.get(owner.name_full, MAX_TEXTURE_EDGE))
    key = (main, glow, tint, stamps, float(settings.value_min), float(settings.value_max),
           limit, fluid, emission)
    data = _cache.get(owner.name_full)
    if data is not None and data.key == key:
        return None if isinstance(data, _Nothing) else data
    margin = 0 if fluid is None else FLUID_MARGIN
    found = _read(label, *main, margin)
    lit = _read(label, *glow, margin) if glow is not None else None
    if found is None and lit is None:
        _cache[owner.name_full] = _Nothing(key)
        return None
    source = main
    if found is None:     # a flame with no smoke yet: the main field is empty in its box
        found, source = (np.zeros_like(lit[0]),) + lit[1:], glow
    dense, origin, matrix = found
    emission_dense = None
    if glow is not None:
        emission_dense = _emission_dense(lit, dense.shape, origin, matrix, label,
                                         emission[0], settings.grid_name)
    colour_dense = None
    if tint is not None:
        colour_dense = _colour_dense(tint, dense, origin, matrix, label, settings.grid_name)
    if fluid is not None:
        try:
            matrix = fluid.index_matrix(*source)
        except VolumeReadError as error:
            raise MissingVolumeData(f"{label}: {error}") from None
    data = _volume_data(dense, origin, matrix, settings, key, limit, label, emission_dense,
                        colour_dense)
    _cache[owner.name_full] = data
    return data


# Voxels of background kept around a fluid domain's grids: Mantaflow's cells outside the
# active voxels hold 0 (where the range starts), and Cycles interpolates towards it past the
# outer active voxels, so a sharp emitter face fades over a voxel instead of ending at the
# box's face. (A Volume object's box stays its active box: a file's background may lie below
# its range, where the ramp's start could be opaque.)
FLUID_MARGIN = 1


def _read(label, path, name, margin=0):
    """(values, origin, matrix) of a grid (``margin``: voxels of background around its
    active box), None when it is empty; unreadable data raises :class:`blender.vdb.MissingVolumeData`."""
    try:
        return vdb.read_dense(path, name, allow_empty=True, margin=margin)
    except VolumeReadError as error:
        raise MissingVolumeData(f"{label}: {error}") from None


def _missing_hint(fluid, file):
    if fluid is None:
        return ""
    if file == fluid.noise:
        return " (the domain has Noise: bake its noise, or turn Noise off)"
    return " (bake the domain, or check its cache folder)"


def _emission_settings(settings):
    """(grid, min, max) of the emission field, or None when it is off (no grid named, or a
    classification that does not draw it: only pre-integration does, so nothing is read)."""
    if not settings.emission_grid or settings.classification != "PRE_INTEGRATED":
        return None
    if not settings.emission_value_max > settings.emission_value_min:
        raise ValueError("emission maximum must be above the minimum")
    return (settings.emission_grid, float(settings.emission_value_min),
            float(settings.emission_value_max))


def _emission_dense(lit, shape, origin, main_matrix, name, emission_grid, main_grid):
    """The emission grid (``lit``: its values, origin and matrix, None when it is empty) in
    the main grid's dense box (by index offsets; voxels of that box outside the emission
    grid's own dense box are 0). Both grids must share one index-to-object transform
    (``main_matrix``, the main grid's)."""
    if lit is None:
        return np.zeros(shape, dtype=np.float32)     # nothing burns this frame
    values, emission_origin, matrix = lit
    if not np.allclose(matrix, main_matrix, rtol=1e-6, atol=1e-9):
        raise ValueError(f"{name}: emission grid {emission_grid!r} and grid "
                         f"{main_grid!r} have different transforms; they must share "
                         "one voxel grid")
    return _placed_in_box(values, emission_origin, shape, origin)


# A smoke's colour grids (Mantaflow's names): what a fluid domain's ``color`` attribute reads.
COLOUR_GRIDS = {"color": ("color_r", "color_g", "color_b")}


def _colour_settings(settings):
    """The colour grids' names, or None when the per-voxel colour is off."""
    if not settings.colour_grid:
        return None
    grids = COLOUR_GRIDS.get(settings.colour_grid)
    if grids is None:
        raise ValueError(f"colour grids {settings.colour_grid!r} are not known; 'color' reads "
                         "a fluid cache's color_r, color_g and color_b")
    return grids


def _placed_in_box(values, values_origin, shape, origin):
    """``values`` (index origin ``values_origin``) in the dense box ``shape`` at ``origin``:
    voxels of the box outside it are 0."""
    out = np.zeros(shape, dtype=np.float32)
    offset = np.asarray(values_origin) - np.asarray(origin)
    dst_lo = np.maximum(offset, 0)
    dst_hi = np.minimum(offset + np.asarray(values.shape), np.asarray(shape))
    if np.all(dst_hi > dst_lo):
        src_lo, src_hi = dst_lo - offset, dst_hi - offset
        out[tuple(slice(a, b) for a, b in zip(dst_lo, dst_hi))] = \
            values[tuple(slice(a, b) for a, b in zip(src_lo, src_hi))]
    return out


def _colour_sources(path, fluid, grids, main):
    """((file, grid) of each colour grid, (file, grid) of the density or None when the main
    field is the density): a domain's through :meth:`FluidFrame.grid` at the main field's
    resolution, so a domain with Noise colours its noise density with ``color_*_noise``, as
    Blender gives Cycles its ``color`` (``manta_noise_get_rgba``)."""
    if fluid is None:
        channels = tuple((path, name) for name in grids)
        density = (path, "density")
    else:
        channels = tuple(fluid.grid(name, like=main[1]) for name in grids)
        density = fluid.grid("density", like=main[1])
    return channels, (None if density == main else density)


def _colour_dense(tint, dense, origin, main_matrix, name, main_grid):
    """The per-voxel colour in the main grid's dense box, [x, y, z, 4]: RGB = the colour
    grids x the density, A = the density (the raw ``dense`` when the main grid is the
    density). Cycles reads a domain's ``color`` attribute this way, Blender premultiplying
    the grids by the density (``manta_smoke_get_rgba``) and Cycles dividing RGB by A after
    interpolation; measured against Cycles on a coloured smoke (docs/design.md §5).
    ``tint``: :func:`_colour_sources`. An empty colour grid is none of its channel (a red
    smoke's green and blue grids hold no voxels), as the 0 Cycles reads there."""
    channels, density_source = tint
    density = dense
    if density_source is not None:
        found = _read(name, *density_source)
        density = (np.zeros(dense.shape, dtype=np.float32) if found is None
                   else _placed_in_box(found[0], found[1], dense.shape, origin))
    rgba = np.zeros(dense.shape + (4,), dtype=np.float32)
    rgba[..., 3] = density
    for channel, (path, grid_name) in enumerate(channels):
        found = _read(name, path, grid_name)
        if found is None:
            continue
        values, grid_origin, matrix = found
        if not np.allclose(matrix, main_matrix, rtol=1e-6, atol=1e-9):
            raise ValueError(f"{name}: colour grid {grid_name!r} and grid {main_grid!r} have "
                             "different transforms; they must share one voxel grid")
        np.multiply(_placed_in_box(values, grid_origin, dense.shape, origin), density,
                    out=rgba[..., channel])
    return rgba


def _volume_data(dense, origin, matrix, settings, key, limit, name, emission=None,
                 colour=None):
    linear = matrix[:3, :3]
    voxel = np.linalg.norm(linear, axis=0)
    rotation = linear / voxel
    origin = np.asarray(origin, dtype=np.float64)
    if np.allclose(rotation, np.eye(3), atol=1e-9):
        box_min = matrix[:3, 3] + (origin - 0.5) * voxel
        grid_matrix = None
    else:   # rotated, mirrored or sheared grid: box space is the index space scaled
        box_min = (origin - 0.5) * voxel
        grid_matrix = np.eye(4)
        grid_matrix[:3, :3] = rotation
        grid_matrix[:3, 3] = matrix[:3, 3]
    box_size = np.asarray(dense.shape) * voxel
    warnings = []
    factors = downsample_factors(dense.shape, limit)
    if max(factors) > 1:
        warnings.append(f"{name}: {dense.shape} voxels exceed the {limit}³ texture limit, "
                        f"drawn at 1/{max(factors)} resolution")
        dense = downsample(dense, factors)
        if emission is not None:
            emission = downsample(emission, factors)
        if colour is not None:   # a box filter of premultiplied RGB and its A
            colour = np.stack([downsample(colour[..., c], factors) for c in range(4)], axis=-1)
        voxel = box_size / np.asarray(dense.shape)
    if emission is not None:
        emission = np.ascontiguousarray(emission, dtype=np.float32)
        emission = normalised_scalar(emission, settings.emission_value_min,
                                     settings.emission_value_max)
    return VolumeData(normalised_scalar(dense, settings.value_min, settings.value_max),
                      tuple(voxel), tuple(box_min), tuple(box_size), key, tuple(warnings),
                      grid_matrix, emission, colour)


def normalised_scalar(dense, value_min, value_max):
    """``clip((dense - value_min) / (value_max - value_min), 0, 1)`` computed in place in the
    float32 ``dense`` (no temporaries of the volume's size), which stays C-contiguous: the
    texture upload then wraps it without a copy (renderer/textures.py)."""
    np.subtract(dense, value_min, out=dense)
    np.divide(dense, value_max - value_min, out=dense)
    return np.clip(dense, 0.0, 1.0, out=dense)


def load_object_data(obj, depsgraph=None):
    """:class:`VolumeData` of a drawable object for the current frame, or None when it has
    nothing to draw this frame."""
    original = getattr(obj, "original", obj)
    if (original.type == "VOLUME" and original.data.piv.effect_live
            and original.data.piv.effect_generator):
        return live_effect_data(original.data, depsgraph)
    if fluid_modifier(original) is None:
        path = frame_file(original, depsgraph)
        return None if path is None else load_volume_data(original.data, path)
    scene = depsgraph.scene if depsgraph is not None else bpy.context.scene
    cache_frame = fluid_cache_frame(original, scene.frame_current)
    if cache_frame is None:
        return None
    fluid = fluid_frame(original, cache_frame)
    return load_volume_data(original.data, fluid.data, fluid, label=original.name)


def live_effect_data(owner, depsgraph=None):
    """A generated effect regenerated for the current frame (``piv.effect_live``): its
    generator (``piv.effect_generator``) at the frame's time (``presets.effect_time``: a loop
    wraps by whole frames), in the same centred 2-unit box its VDB files have, with no file
    read or written."""
    import json
    from .presets import effect_frame, effect_time
    settings = owner.piv
    scene = depsgraph.scene if depsgraph is not None else bpy.context.scene
    spec = json.loads(settings.effect_generator)
    time = effect_time(spec, scene, scene.frame_current)
    emission = _emission_settings(settings)
    limit = min(MAX_TEXTURE_EDGE, _edge_limits.get(owner.name_full, MAX_TEXTURE_EDGE))
    key = ("live effect", settings.effect_generator, time, float(settings.value_min),
           float(settings.value_max), limit, emission)
    data = _cache.get(owner.name_full)
    if data is not None and data.key == key:
        return data
    grids = effect_frame(spec, scene, scene.frame_current)
    n = spec["voxels"]
    matrix = np.eye(4)
    matrix[:3, :3] *= 2.0 / n
    matrix[:3, 3] = 1.0 / n - 1.0              # voxel centres as the effect's VDB places them
    flame = None
    if emission is not None:
        if emission[0] not in grids:
            raise MissingVolumeData(f"{owner.name}: the effect has no {emission[0]!r} grid")
        flame = grids[emission[0]].copy()
    data = _volume_data(grids["density"].copy(), (0, 0, 0), matrix, settings, key, limit,
                        owner.name, flame)
    _cache[owner.name_full] = data
    return data


def reduce_edge_limit(owner, shape):
    """After the GPU refused a texture of ``shape``: halve the volume's largest edge next
    time. Returns False when there is nothing left to halve."""
    edge = max(shape) // 2
    if edge < 8:
        return False
    _edge_limits[owner.name_full] = edge
    return True


def forget(live_names=None):
    """Drop cached voxel data (all, or of datablocks no longer in ``live_names``)."""
    for store in (_cache, _edge_limits):
        for name in list(store):
            if live_names is None or name not in live_names:
                del store[name]

# SPDX-License-Identifier: GPL-3.0-or-later
"""What a drawable object holds for the current frame: Blender Volume objects (VDB files and
sequences) and Mantaflow gas domains (a Mesh with a Fluid modifier, read from its OpenVDB
cache), turned into a scalar field in [0, 1] with its box. bpy + openvdb, no GPU.

Which file a frame uses follows Blender: a Volume's evaluated datablock has the frame's file
(``grids.frame_filepath``, the original datablock's is empty), so sequences, offsets and the
clip/repeat/ping-pong modes are Blender's own; a fluid domain reads
``<cache>/data/fluid_data_####.vdb`` inside its cache frame range. Nothing to draw this
frame (a clipped sequence, a frame outside the cache range) is ``None``; data that should
be there and cannot be read raises :class:`MissingVolumeData`.
"""

from dataclasses import dataclass
import os

import numpy as np
import bpy

from ..core.file_sequence import numbered_path, played_paths
from ..core.readers import VolumeReadError, downsample, downsample_factors
from . import vdb

# Largest edge uploaded as a 3D texture; larger volumes are downsampled with a warning.
MAX_TEXTURE_EDGE = 1024

_cache = {}
# Per-volume edge limits learned from refused texture allocations (see reduce_edge_limit).
_edge_limits = {}


class MissingVolumeData(ValueError):
    """The scene asks for a volume whose data cannot be read (missing, corrupt, empty)."""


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
# what owns the settings, and which file a frame reads


def fluid_modifier(obj):
    """The Fluid modifier of a gas (smoke/fire) domain object, else None."""
    if obj is None or obj.type != "MESH":
        return None
    for modifier in obj.modifiers:
        if (modifier.type == "FLUID" and modifier.fluid_type == "DOMAIN"
                and modifier.domain_settings is not None
                and modifier.domain_settings.domain_type == "GAS"):
            return modifier
    return None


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


def _fluid_cache_file(obj, frame):
    settings = fluid_modifier(obj).domain_settings
    if settings.cache_data_format != "OPENVDB":
        raise MissingVolumeData(
            f"{obj.name}: fluid cache format {settings.cache_data_format} cannot be read; "
            "set the domain's Cache > Format Volumes to OpenVDB and bake again")
    if settings.use_adaptive_domain:
        raise MissingVolumeData(f"{obj.name}: adaptive fluid domains are not supported; turn "
                                "off Adaptive Domain and bake again")
    if not settings.cache_frame_start <= frame <= settings.cache_frame_end:
        return None
    return _fluid_data_path(obj, frame)


def _fluid_data_path(obj, frame):
    settings = fluid_modifier(obj).domain_settings
    directory = bpy.path.abspath(settings.cache_directory, library=obj.library)
    return os.path.join(directory, "data", f"fluid_data_{frame:04d}.vdb")


def played_files(target):
    """Absolute paths of every file ``target`` plays over the whole timeline, the one answer
    for what a volume needs (Remove Unused, the first save's move, packing for a farm): a
    Volume datablock (or Volume object) its file and, for a sequence, the whole frame-number
    run Blender plays (``core.file_sequence.played_paths``); a fluid gas domain object its
    cache's ``data`` files over the cache frame range. Paths whether the files exist or
    not."""
    if isinstance(target, bpy.types.Object):
        if fluid_modifier(target) is not None:
            settings = fluid_modifier(target).domain_settings
            return [_fluid_data_path(target, frame) for frame in
                    range(settings.cache_frame_start, settings.cache_frame_end + 1)]
        if target.type != "VOLUME" or target.data is None:
            return []
        target = target.data
    return volume_datablock_files(target)


def volume_datablock_files(volume, blend=None):
    """:func:`played_files` of a Volume datablock; ``blend``: the .blend a datablock read
    from another file (not the open one) came from, its ``//`` paths' base."""
    if not volume.filepath:
        return []
    paths = played_paths(volume.filepath, volume.is_sequence, volume.frame_duration,
                         volume.frame_offset)
    if blend is not None:
        base = os.path.dirname(os.path.abspath(blend))
        return [os.path.normpath(os.path.join(base, p[2:]) if p.startswith("//") else p)
                for p in paths]
    return [os.path.normpath(bpy.path.abspath(p, library=volume.library)) for p in paths]


def sequence_frame(volume, scene_frame):
    """The file number a Volume sequence plays at ``scene_frame`` (Blender's rule for the
    clip, extend, repeat and ping-pong modes), or None outside a clipped sequence."""
    duration = max(1, volume.frame_duration)
    frame = int(scene_frame) - volume.frame_start + 1
    mode = volume.sequence_mode
    if mode == "CLIP":
        if not 1 <= frame <= duration:
            return None
    elif mode == "EXTEND":
        frame = min(max(frame, 1), duration)
    elif mode == "REPEAT":
        frame %= duration
        frame = frame or duration
    elif mode == "PING_PONG":
        period = max(1, 2 * duration - 2)
        frame %= period
        frame = frame or period
        if frame > duration:
            frame = 2 * duration - frame
    return frame + volume.frame_offset


def frame_file(obj, depsgraph=None, frame=None):
    """Absolute path of the file ``obj`` draws this frame, or None when nothing is due.
    ``obj`` may be original or evaluated; ``depsgraph`` gives the evaluated Volume."""
    obj = getattr(obj, "original", obj)
    if fluid_modifier(obj) is not None:
        scene = depsgraph.scene if depsgraph is not None else bpy.context.scene
        return _fluid_cache_file(obj, scene.frame_current if frame is None else frame)
    volume = obj.data
    if depsgraph is None:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = volume.evaluated_get(depsgraph)
    path = evaluated.grids.frame_filepath
    if not path and volume.is_sequence:
        # Blender leaves the frame's path empty both outside a clipped sequence and when the
        # frame's file is missing; only the first is "nothing to draw".
        number = sequence_frame(volume, depsgraph.scene.frame_current if frame is None
                                else frame)
        if number is None:
            return None
        path = numbered_path(volume.filepath, number)
    elif not path:
        path = volume.filepath
    return bpy.path.abspath(path, library=volume.library) if path else ""


def domain_bounds(obj):
    """(bounds min, bounds max, |scale|) of a fluid domain: what its cell mapping depends on
    besides the cache's cell size."""
    corners = np.array([tuple(v) for v in obj.bound_box], dtype=np.float64)
    scale = np.abs(np.asarray(obj.matrix_world.to_scale(), dtype=np.float64))
    return tuple(corners.min(axis=0)), tuple(corners.max(axis=0)), tuple(scale)


def domain_index_matrix(bounds, grid_matrix):
    """Index-to-object matrix of a Mantaflow grid: Blender maps the domain's cells onto its
    mesh bounds (cell i spans bounds_min + i·cell .. + (i+1)·cell in object space), whatever
    translation the VDB transform carries. The resolution per axis is the world size over
    Mantaflow's (uniform) cell size, the length of the grid transform's first axis."""
    low, high, scale = (np.asarray(v, dtype=np.float64) for v in bounds)
    dx = float(np.linalg.norm(grid_matrix[:3, 0]))
    resolution = np.maximum(np.floor((high - low) * scale / dx + 0.5), 1.0)
    cell = (high - low) / resolution
    matrix = np.diag([*cell, 1.0])
    matrix[:3, 3] = low + 0.5 * cell
    return matrix


# ------------------------------------------------------------------------------------------
# voxels


def _file_stamp(path):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


def load_volume_data(owner, path, domain=None, missing_hint=""):
    """:class:`VolumeData` of ``owner`` (a datablock with ``piv``) from the VDB ``path``,
    from cache when nothing changed. ``domain`` (:func:`domain_bounds`) places the grid as
    a fluid domain's cells instead of by its own transform. Raises
    :class:`MissingVolumeData` naming the owner and the file when the data cannot be read."""
    settings = owner.piv
    stamp = _file_stamp(path) if path else None
    if stamp is None:
        raise MissingVolumeData(f"{owner.name}: volume file not found: {path or '(none)'}"
                                + missing_hint)
    if not settings.value_max > settings.value_min:
        raise ValueError(f"{owner.name}: data maximum must be above the minimum")
    limit = min(MAX_TEXTURE_EDGE, _edge_limits.get(owner.name_full, MAX_TEXTURE_EDGE))
    emission = _emission_settings(settings)
    colour = _colour_settings(settings)
    key = (path, stamp, settings.grid_name, float(settings.value_min),
           float(settings.value_max), limit, domain, emission, colour)
    data = _cache.get(owner.name_full)
    if data is not None and data.key == key:
        return data
    try:
        dense, origin, matrix = vdb.read_dense(path, settings.grid_name)
    except VolumeReadError as error:
        raise MissingVolumeData(f"{owner.name}: {error}") from None
    grid_matrix = matrix
    if domain is not None:
        matrix = domain_index_matrix(domain, matrix)
    emission_dense = None
    if emission is not None:
        emission_dense = _emission_dense(path, settings, dense.shape, origin, grid_matrix,
                                         owner.name)
    colour_dense = None
    if colour is not None:
        colour_dense = _colour_dense(path, settings, dense, origin, grid_matrix, owner.name)
    data = _volume_data(dense, origin, matrix, settings, key, limit, owner.name,
                        emission_dense, colour_dense)
    _cache[owner.name_full] = data
    return data


def _emission_settings(settings):
    """(grid, min, max) of the emission field, or None when it is off (no grid named, or a
    classification that does not draw it: only pre-integration does, so nothing is read)."""
    if not settings.emission_grid or settings.classification != "PRE_INTEGRATED":
        return None
    if not settings.emission_value_max > settings.emission_value_min:
        raise ValueError("emission maximum must be above the minimum")
    return (settings.emission_grid, float(settings.emission_value_min),
            float(settings.emission_value_max))


def _emission_dense(path, settings, shape, origin, main_matrix, name):
    """The emission grid of the same file in the main grid's dense box (by index offsets;
    voxels of that box outside the emission grid's own dense box are 0). Both grids must
    share one index-to-object transform (``main_matrix``, the main grid's)."""
    try:
        values, emission_origin, matrix = vdb.read_dense(path, settings.emission_grid)
    except VolumeReadError as error:
        raise MissingVolumeData(f"{name}: {error}") from None
    if not np.allclose(matrix, main_matrix, rtol=1e-6, atol=1e-9):
        raise ValueError(f"{name}: emission grid {settings.emission_grid!r} and grid "
                         f"{settings.grid_name!r} have different transforms; they must share "
                         "one voxel grid")
    out = np.zeros(shape, dtype=np.float32)
    offset = np.asarray(emission_origin) - np.asarray(origin)
    dst_lo = np.maximum(offset, 0)
    dst_hi = np.minimum(offset + np.asarray(values.shape), np.asarray(shape))
    if np.all(dst_hi > dst_lo):
        src_lo = dst_lo - offset
        src_hi = dst_hi - offset
        out[tuple(slice(a, b) for a, b in zip(dst_lo, dst_hi))] = \
            values[tuple(slice(a, b) for a, b in zip(src_lo, src_hi))]
    return out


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


def _colour_dense(path, settings, dense, origin, main_matrix, name):
    """The per-voxel colour in the main grid's dense box, [x, y, z, 4]: RGB = the colour
    grids x the density, A = the density (the raw ``dense`` when the main grid is the
    density). Cycles reads a domain's ``color`` attribute this way, Blender premultiplying
    the grids by the density (``manta_smoke_get_rgba``) and Cycles dividing RGB by A after
    interpolation; measured against Cycles on a coloured smoke (docs/design.md §5). A colour
    grid with no active voxels (nothing coloured yet) is black."""
    try:
        density = dense
        if settings.grid_name != "density":
            values, density_origin, _matrix = vdb.read_dense(path, "density")
            density = _placed_in_box(values, density_origin, dense.shape, origin)
        rgba = np.empty(dense.shape + (4,), dtype=np.float32)
        rgba[..., 3] = density
        for channel, grid_name in enumerate(COLOUR_GRIDS[settings.colour_grid]):
            if int(vdb.read_grid(path, grid_name).activeVoxelCount()) == 0:
                rgba[..., channel] = 0.0
                continue
            values, grid_origin, matrix = vdb.read_dense(path, grid_name)
            if not np.allclose(matrix, main_matrix, rtol=1e-6, atol=1e-9):
                raise ValueError(f"{name}: colour grid {grid_name!r} and grid "
                                 f"{settings.grid_name!r} have different transforms; they "
                                 "must share one voxel grid")
            np.multiply(_placed_in_box(values, grid_origin, dense.shape, origin), density,
                        out=rgba[..., channel])
    except VolumeReadError as error:
        raise MissingVolumeData(f"{name}: {error}") from None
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
    path = frame_file(original, depsgraph)
    if path is None:
        return None
    if fluid_modifier(original) is None:
        return load_volume_data(original.data, path)
    return load_volume_data(original.data, path, domain_bounds(original),
                            " (bake the domain, or check its cache folder)")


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

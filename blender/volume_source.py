# SPDX-License-Identifier: GPL-3.0-or-later
"""What a drawable object holds for the current frame: Blender Volume objects (VDB files and
sequences) and Mantaflow gas domains (a Mesh with a Fluid modifier, read from its OpenVDB
cache), turned into a scalar field in [0, 1] with its box. bpy + openvdb, no GPU.

Which file a frame uses follows Blender: a Volume's evaluated datablock has the frame's file
(``grids.frame_filepath``, the original datablock's is empty), so sequences, offsets and the
clip/repeat/ping-pong modes are Blender's own; a fluid domain reads
``<cache>/data/fluid_data_####.vdb`` (with Noise, ``noise/fluid_noise_####.vdb``) of the
cache frame Blender shows (Cache > Offset applied) and places its cells as Blender does
(:func:`fluid_frame`). Nothing to draw this frame (a clipped sequence, a frame outside the
cache range, a frame whose grids are empty) is ``None``; data that should be there and cannot
be read raises :class:`MissingVolumeData`.
"""

from dataclasses import dataclass
import os

import numpy as np
import bpy

from ..core.file_sequence import numbered_path, played_paths
from ..core.mantaflow_config import domain_cell_size, read_config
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


# What Cache > Format Volumes offers, as the user reads it in the menu.
_FORMAT_LABELS = {"OPENVDB": "OpenVDB", "UNI": "Uni Cache", "RAW": "Raw Cache"}


def _check_formats(obj, settings):
    """The extension reads OpenVDB caches; Mantaflow's own .uni/.raw files are refused with
    the reason and the way out."""
    wanted = [("Format Volumes", settings.cache_data_format)]
    if settings.use_noise:
        wanted.append(("Noise format", settings.cache_noise_format))
    for what, kind in wanted:
        if kind != "OPENVDB":
            label = _FORMAT_LABELS.get(kind, kind)
            raise MissingVolumeData(
                f"{obj.name}: its fluid cache is in Mantaflow's {label} format ({what} in the "
                "domain's Cache panel), which the extension cannot read: it reads OpenVDB "
                f"caches. Set {what} to OpenVDB and bake again")


def fluid_cache_frame(obj, scene_frame):
    """The cache frame a domain shows at ``scene_frame``, or None outside its cache. As
    Blender's fluid modifier reads it: an All or Modular cache plays frame ``scene frame -
    Cache > Offset``; a Replay cache has no offset; frames outside ``cache_frame_start ..
    cache_frame_end`` hold nothing."""
    settings = fluid_modifier(obj).domain_settings
    _check_formats(obj, settings)
    frame = int(scene_frame)
    if settings.cache_type != "REPLAY":
        frame -= settings.cache_frame_offset
    if not settings.cache_frame_start <= frame <= settings.cache_frame_end:
        return None
    return frame


def _cache_directory(obj):
    settings = fluid_modifier(obj).domain_settings
    return bpy.path.abspath(settings.cache_directory, library=obj.library)


def fluid_data_file(obj, cache_frame):
    """``<cache>/data/fluid_data_####.vdb`` of a cache frame."""
    return os.path.join(_cache_directory(obj), "data", f"fluid_data_{cache_frame:04d}.vdb")


def _fluid_cache_file(obj, frame):
    cache_frame = fluid_cache_frame(obj, frame)
    return None if cache_frame is None else fluid_data_file(obj, cache_frame)


# Grids Mantaflow also writes at the noise resolution, as ``<name>_noise`` in
# noise/fluid_noise_####.vdb: Blender and Cycles draw those when the domain has Noise
# (temperature, heat and velocity stay at the base resolution).
NOISE_GRIDS = ("density", "flame", "fuel", "react", "color_r", "color_g", "color_b")


@dataclass(frozen=True)
class FluidFrame:
    """One cache frame of a fluid domain: its files and where its cells sit. ``box`` is the
    object-space (low, high) corners the frame's grids are stretched over, as Blender maps
    them (:func:`fluid_frame`); None when only the files are wanted."""
    name: str
    data: str
    noise: str
    config: str
    noise_scale: int = 1
    box: tuple = None

    def grid(self, name, like=None):
        """(file, grid name in it) of the domain's grid ``name``: with Noise, the noise grid
        for the grids Mantaflow refines. ``like``: the grid name (in its file) of the main
        field, so that an emission grid is read at the main field's resolution."""
        refined = self.noise is not None and name in NOISE_GRIDS
        if like is not None:
            refined = refined and like.endswith("_noise")
        return (self.noise, name + "_noise") if refined else (self.data, name)

    def index_matrix(self, path, name):
        """Index-to-object matrix of grid ``name`` of ``path``: its dense resolution (as
        Mantaflow recorded it, else the frame's configuration) stretched over ``box``, cell
        i spanning low + i·cell .. low + (i+1)·cell, whatever the VDB transform says."""
        resolution = vdb.baked_resolution(path, name)
        if resolution is None:
            config = read_config(self.config)
            resolution = config.resolution
            if name.endswith("_noise"):
                resolution = tuple(r * self.noise_scale for r in resolution)
        low, high = (np.asarray(v, dtype=np.float64) for v in self.box)
        cell = (high - low) / np.asarray(resolution, dtype=np.float64)
        matrix = np.diag([*cell, 1.0])
        matrix[:3, 3] = low + 0.5 * cell
        return matrix


def fluid_frame(obj, cache_frame, placed=True):
    """The :class:`FluidFrame` of ``obj`` (a gas domain) at ``cache_frame``. ``placed``: also
    the box its cells fill, from the domain as it is now. Blender stretches the baked grid
    over the domain's mesh bounds (texture space), so moving, turning or scaling the domain
    after the bake carries the simulation with it; an adaptive domain's frame fills the box
    its configuration records, shifted back to where the domain was at the bake when it has
    been moved since (what Blender's fluid modifier gives Cycles)."""
    settings = fluid_modifier(obj).domain_settings
    directory = _cache_directory(obj)
    number = f"{cache_frame:04d}"
    noise = (os.path.join(directory, "noise", f"fluid_noise_{number}.vdb")
             if settings.use_noise else None)
    config = os.path.join(directory, "config", f"config_{number}.uni")
    box = None
    if placed:
        if settings.use_adaptive_domain:
            box = _adaptive_box(obj, config)
        else:
            box = _texture_space(obj.data)
    return FluidFrame(obj.name, fluid_data_file(obj, cache_frame), noise, config,
                      int(settings.noise_scale), box)


def _texture_space(mesh):
    """(low, high) of a mesh's texture space, what Cycles maps a domain's grids onto: the
    vertices' bounds, or the user's own texture space."""
    if not mesh.use_auto_texspace:
        centre = np.asarray(mesh.texspace_location, dtype=np.float64)
        half = np.asarray(mesh.texspace_size, dtype=np.float64)
        return tuple(centre - half), tuple(centre + half)
    return _vertex_bounds(mesh)


def _vertex_bounds(mesh):
    count = len(mesh.vertices)
    if count == 0:
        return (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)
    positions = np.empty(count * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", positions)
    positions = positions.reshape(-1, 3).astype(np.float64)
    return tuple(positions.min(axis=0)), tuple(positions.max(axis=0))


def _adaptive_box(obj, config_path):
    """The box an adaptive frame fills, as Blender's fluid modifier builds the domain's
    mesh for Cycles (``create_smoke_geometry``): the frame's cells from its configuration at
    the cell size Blender derives from the domain as it is now, shifted back by the domain's
    move since the bake."""
    try:
        config = read_config(config_path)
    except VolumeReadError as error:
        raise MissingVolumeData(f"{obj.name}: adaptive domain: {error} (bake the domain "
                                "again, with its config folder)") from None
    low, high = _vertex_bounds(obj.data)
    settings = fluid_modifier(obj).domain_settings
    cell = domain_cell_size(np.subtract(high, low), tuple(obj.scale), settings.resolution_max)
    low, high = config.adaptive_box(cell)
    world = np.array(obj.matrix_world, dtype=np.float64)
    moved = config.object_matrix[:3, 3] - world[:3, 3]
    shift = np.linalg.solve(world[:3, :3], moved)
    return tuple(low + shift), tuple(high + shift)


def fluid_cache_frames(obj):
    """Every cache frame of ``obj``'s cache range whose data file exists, in order."""
    settings = fluid_modifier(obj).domain_settings
    frames = range(settings.cache_frame_start, settings.cache_frame_end + 1)
    return [f for f in frames if os.path.isfile(fluid_data_file(obj, f))]


def played_files(target):
    """Absolute paths of every file ``target`` plays over the whole timeline, the one answer
    for what a volume needs (Remove Unused, the first save's move, packing for a farm): a
    Volume datablock (or Volume object) its file and, for a sequence, the whole frame-number
    run Blender plays (``core.file_sequence.played_paths``); a fluid gas domain object
    :func:`domain_files`. Paths whether the files exist or not."""
    if isinstance(target, bpy.types.Object):
        if fluid_modifier(target) is not None:
            return domain_files(target)
        if target.type != "VOLUME" or target.data is None:
            return []
        target = target.data
    return volume_datablock_files(target)


def domain_files(obj):
    """The files a fluid gas domain plays, frame by frame over its cache range (the cache
    frames :func:`fluid_cache_frame` can show: Cache > Offset moves them along the timeline,
    every one of ``cache_frame_start … cache_frame_end`` is still shown at some scene frame):
    ``data/fluid_data_####.vdb``, with Noise ``noise/fluid_noise_####.vdb`` (what is drawn),
    and ``config/config_####.uni`` (Blender's fluid modifier reads each frame's
    configuration; the extension places an adaptive frame, or one whose grids do not record
    their resolution, by it)."""
    settings = fluid_modifier(obj).domain_settings
    files = []
    for cache_frame in range(settings.cache_frame_start, settings.cache_frame_end + 1):
        frame = fluid_frame(obj, cache_frame, placed=False)
        files += [frame.data] + ([frame.noise] if frame.noise else []) + [frame.config]
    return files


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
    :class:`MissingVolumeData` naming ``label`` (the object the user knows; default the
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
    active box), None when it is empty; unreadable data raises :class:`MissingVolumeData`."""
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

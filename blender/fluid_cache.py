# SPDX-License-Identifier: GPL-3.0-or-later
"""A Mantaflow gas domain's cache as Blender's fluid modifier reads it (bpy + openvdb, no
GPU): which object is a gas domain, which cache frame it shows at a scene frame (Cache >
Offset applied), its files (``<cache>/data/fluid_data_####.vdb``, with Noise
``noise/fluid_noise_####.vdb``, ``config/config_####.uni``) and where its cells sit
(:func:`fluid_frame`). A cache the extension cannot read raises
:class:`blender.vdb.MissingVolumeData`.
"""

from dataclasses import dataclass
import os

import numpy as np
import bpy

from ..core.mantaflow_config import domain_cell_size, read_config
from ..core.readers import VolumeReadError
from . import vdb
from .vdb import MissingVolumeData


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

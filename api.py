# SPDX-License-Identifier: GPL-3.0-or-later
"""Scripting API: volumes and transfer functions for pre-integrated rendering.

    from bl_ext.user_default.preintegrated_volumes import api
    obj = api.add_volume(array, name="Smoke", voxel_size=0.05, value_range=(0.0, 1.0))
    api.set_ramp(obj, [0.0, 0.5, 1.0], [(0, 0, 0, 0), (1, 0.3, 0, 0.5), (1, 1, 1, 1)],
                 extinction=20.0)
"""

import os
import re
import tempfile
import uuid

import numpy as np
import bpy

from .renderer.volume_source import SHAPE_METADATA, openvdb_module
from .blender.ramp import ensure_ramp_node, set_ramp_stops

PACKAGE = __package__


def cache_directory():
    """Where generated VDB files go: next to a saved .blend, else the extension's user
    directory (never the extension folder itself), else a temporary directory."""
    if bpy.data.filepath:
        directory = os.path.join(os.path.dirname(bpy.data.filepath), "piv_volumes")
    else:
        try:
            directory = os.path.join(bpy.utils.extension_path_user(PACKAGE, create=True),
                                     "volumes")
        except (ValueError, RuntimeError, KeyError):  # not loaded as an extension
            directory = os.path.join(tempfile.gettempdir(), "preintegrated_volumes")
    os.makedirs(directory, exist_ok=True)
    return directory


def _file_name(name):
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "volume"
    return f"{safe}_{uuid.uuid4().hex[:8]}.vdb"


def write_vdb(array, path, voxel_size=1.0, grid_name="density"):
    """Write ``array[x, y, z]`` as a float grid whose voxel centres sit at
    ``(i + 0.5)·voxel_size - n·voxel_size/2``: the box is centred on the object origin."""
    vdb = openvdb_module()
    data = np.ascontiguousarray(array, dtype=np.float32)
    voxel = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
    grid = vdb.FloatGrid()
    grid.copyFromArray(data)
    grid.name = grid_name
    offset = 0.5 * voxel - 0.5 * np.asarray(data.shape) * voxel
    grid.transform = vdb.createLinearTransform(
        [[voxel[0], 0, 0, 0], [0, voxel[1], 0, 0], [0, 0, voxel[2], 0], [*offset, 1.0]])
    grid[SHAPE_METADATA] = tuple(float(n) for n in data.shape)
    vdb.write(path, grids=[grid])
    return path


def add_volume(array, name="Volume", voxel_size=1.0, value_range=(0.0, 1.0)):
    """A new Volume object from a float array indexed ``[x, y, z]``, linked to the active
    collection; ``value_range`` maps data values to the transfer-function scalar [0, 1]."""
    array = np.asarray(array)
    if array.ndim != 3 or min(array.shape) < 1:
        raise ValueError(f"volume data must be a non-empty 3D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError("volume data contains NaN or infinite values")
    lo, hi = (float(v) for v in value_range)
    if not hi > lo:
        raise ValueError(f"value_range must be increasing, got {value_range}")
    if not np.all(np.asarray(voxel_size, dtype=float) > 0):
        raise ValueError(f"voxel_size must be positive, got {voxel_size}")

    path = write_vdb(array, os.path.join(cache_directory(), _file_name(name)), voxel_size)
    volume = bpy.data.volumes.new(name)
    volume.filepath = bpy.path.relpath(path) if bpy.data.filepath else path
    volume.piv.value_min, volume.piv.value_max = lo, hi
    volume.piv.grid_name = "density"
    volume.piv.enabled = True
    ensure_ramp_node(volume)
    obj = bpy.data.objects.new(name, volume)
    bpy.context.collection.objects.link(obj)
    return obj


def _volume_of(obj):
    volume = getattr(obj, "data", obj)
    if not isinstance(volume, bpy.types.Volume):
        raise ValueError(f"{getattr(obj, 'name', obj)!r} is not a volume object")
    return volume


def set_ramp(obj, positions, rgba, extinction=None, colour_model="tau_c",
             interpolation="LINEAR"):
    """Set the volume's ColorRamp transfer function (stops at ``positions`` with scene-linear
    ``rgba``), and its extinction and colour model."""
    volume = _volume_of(obj)
    from .core.transfer import TransferFunction
    # Validate through the core before touching Blender data: bad input changes nothing.
    TransferFunction.from_ramp(positions, rgba, interpolation=interpolation,
                               extinction=1.0 if extinction is None else extinction,
                               colour_model=colour_model)
    node = ensure_ramp_node(volume)
    set_ramp_stops(node.color_ramp, positions, rgba, interpolation)
    if extinction is not None:
        volume.piv.extinction = extinction
    volume.piv.colour_model = colour_model
    return volume

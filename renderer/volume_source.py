# SPDX-License-Identifier: GPL-3.0-or-later
"""Voxel data of a Blender Volume datablock, read from its VDB file with Blender's bundled
``openvdb`` and cached by file, modification time, grid and data range."""

import os

import numpy as np
import bpy

from .resources import VolumeData

# Grids written by api.add_volume carry their dense shape, so zero borders (which VDB does
# not store) still belong to the box.
SHAPE_METADATA = "piv_shape"
# Largest edge uploaded as a 3D texture; larger volumes are downsampled with a warning.
MAX_TEXTURE_EDGE = 1024

_cache = {}
# Per-volume edge limits learned from refused texture allocations (see reduce_edge_limit).
_edge_limits = {}


def openvdb_module():
    bpy.utils.expose_bundled_modules()
    import openvdb
    return openvdb


def volume_file(volume):
    """Absolute path of the VDB file for the current frame (sequences follow the frame)."""
    path = volume.grids.frame_filepath or volume.filepath
    return bpy.path.abspath(path, library=volume.library) if path else ""


def dense_box(grid):
    """(origin index, shape) of the dense box a grid covers: its recorded shape when written
    by api.add_volume (zero borders are not stored by VDB), else its active bounding box."""
    if SHAPE_METADATA in grid.metadata:
        return (0, 0, 0), tuple(int(round(v)) for v in grid[SHAPE_METADATA])
    lo, hi = grid.evalActiveVoxelBoundingBox()
    return tuple(int(v) for v in lo), tuple(int(h) - int(l) + 1 for l, h in zip(lo, hi))


def _read_dense(path, grid_name):
    vdb = openvdb_module()
    try:
        grid = vdb.read(path, grid_name)
    except Exception as error:
        raise ValueError(f"cannot read grid {grid_name!r} from {path}: {error}") from None
    voxel = np.asarray(grid.transform.voxelSize(), dtype=np.float64)
    origin, shape = dense_box(grid)
    if min(shape) < 1:
        raise ValueError(f"grid {grid_name!r} in {path} has no active voxels")
    dense = np.zeros(shape, dtype=np.float32)
    grid.copyToArray(dense, ijk=origin)
    first_centre = np.asarray(grid.transform.indexToWorld(origin), dtype=np.float64)
    return dense, voxel, first_centre - 0.5 * voxel


def grid_summary(path, preferred="density"):
    """(grid name, (min, max) of its values) for a VDB file: the preferred grid if present,
    else the first float grid."""
    vdb = openvdb_module()
    try:
        grids = vdb.readAllGridMetadata(path)
    except Exception as error:
        raise ValueError(f"cannot read {path}: {error}") from None
    names = [grid.name for grid in grids]
    if not names:
        raise ValueError(f"{path} contains no grids")
    name = preferred if preferred in names else names[0]
    try:
        low, high = vdb.read(path, name).evalMinMax()
    except Exception as error:
        raise ValueError(f"cannot read grid {name!r} from {path}: {error}") from None
    low, high = float(low), float(high)
    if not high > low:
        high = low + 1.0   # constant grid: map it to the start of the ramp
    return name, (low, high)


def downsample_factor(shape, limit=None):
    limit = MAX_TEXTURE_EDGE if limit is None else limit
    return max(1, int(np.ceil(max(shape) / limit)))


def _downsample(dense, factor):
    """Box-filter by an integer factor (edges padded by replication)."""
    pad = [(0, (-n) % factor) for n in dense.shape]
    padded = np.pad(dense, pad, mode="edge")
    nx, ny, nz = (n // factor for n in padded.shape)
    return padded.reshape(nx, factor, ny, factor, nz, factor).mean(axis=(1, 3, 5))


def load_volume_data(volume):
    """:class:`VolumeData` for a Volume datablock, from cache when nothing changed."""
    settings = volume.piv
    path = volume_file(volume)
    if not path or not os.path.exists(path):
        raise ValueError(f"volume {volume.name!r}: file not found: {path or '(none)'}")
    limit = min(MAX_TEXTURE_EDGE, _edge_limits.get(volume.name_full, MAX_TEXTURE_EDGE))
    key = (path, os.path.getmtime(path), settings.grid_name,
           float(settings.value_min), float(settings.value_max), limit)
    data = _cache.get(volume.name_full)
    if data is not None and data.key == key:
        return data
    dense, voxel, box_min = _read_dense(path, settings.grid_name)
    warnings = []
    factor = downsample_factor(dense.shape, limit)
    if factor > 1:
        warnings.append(f"{volume.name}: {dense.shape} voxels exceed the {limit}³ "
                        f"texture limit, drawn at 1/{factor} resolution")
        box_size = np.asarray(dense.shape) * voxel
        dense = _downsample(dense, factor)
        voxel = box_size / np.asarray(dense.shape)
    span = settings.value_max - settings.value_min
    if span == 0:
        raise ValueError(f"volume {volume.name!r}: data minimum equals maximum")
    scalar = np.clip((dense - settings.value_min) / span, 0.0, 1.0).astype(np.float32)
    box_size = np.asarray(scalar.shape) * voxel
    data = VolumeData(scalar, tuple(voxel), tuple(box_min), tuple(box_size), key,
                      tuple(warnings))
    _cache[volume.name_full] = data
    return data


def reduce_edge_limit(volume, shape):
    """After the GPU refused a texture of ``shape``: halve the volume's largest edge next
    time. Returns False when there is nothing left to halve."""
    edge = max(shape) // 2
    if edge < 8:
        return False
    _edge_limits[volume.name_full] = edge
    return True


def forget(live_names=None):
    """Drop cached voxel data (all, or of volumes no longer in ``live_names``)."""
    for store in (_cache, _edge_limits):
        for name in list(store):
            if live_names is None or name not in live_names:
                del store[name]

# SPDX-License-Identifier: GPL-3.0-or-later
"""Every OpenVDB read and write of the extension, and the one rule for "which grid, what
value range" that File > Import, Use Pre-Integrated Display and the renderer share.

Grids are read with Blender's bundled ``openvdb``. A grid's dense box is its recorded shape
when written by :func:`write_vdb` (VDB does not store zero borders), else its active
bounding box; values outside the active voxels are the grid's background, so the range
counts the background whenever the box holds inactive voxels.
"""

import math
import os

import numpy as np
import bpy

from ..core.readers import VolumeReadError, constant_range, data_range
from ..core.vdb_file import declared_end, write_dense_float_grid

class MissingVolumeData(ValueError):
    """The scene asks for a volume whose data cannot be read (missing, corrupt, empty, or in
    a format the extension does not read)."""


# Grids written by write_vdb carry their dense shape, so zero borders still belong to the box.
SHAPE_METADATA = "piv_shape"
# VDB value types that can become a scalar field.
SCALAR_GRID_TYPES = ("float", "double")
# Percentiles of a grid are estimated from whole z slices holding at most this many voxels.
_PERCENTILE_VOXELS = 1 << 24


def openvdb_module():
    bpy.utils.expose_bundled_modules()
    import openvdb
    return openvdb


def list_grids(path):
    """[(name, value type)] of the grids in ``path`` in file order."""
    if not path or not os.path.isfile(path):
        raise VolumeReadError(path or "(no file)", "file not found")
    try:
        metas = openvdb_module().readAllGridMetadata(path)
    except Exception as error:  # OSError, LookupError (truncated), RuntimeError
        raise VolumeReadError(path, f"not a readable OpenVDB file, truncated or corrupt ({error})") \
            from None
    return [(str(m.name), str(m.valueTypeName)) for m in metas]


def scalar_grids(grids):
    """The ``(name, value type)`` pairs of ``grids`` (:func:`list_grids`) that can become a
    scalar field, in file order."""
    return [(name, kind) for name, kind in grids if kind in SCALAR_GRID_TYPES]


def default_grid(grids):
    """``density`` if it is a scalar grid, else the first scalar grid, else None."""
    scalar = [name for name, _kind in scalar_grids(grids)]
    if "density" in scalar:
        return "density"
    return scalar[0] if scalar else None


def choose_grid(path, wanted=None, strict=True):
    """The scalar grid to render from ``path``: ``wanted`` when given, else
    :func:`default_grid`. ``strict``: ``wanted`` must exist and be scalar; otherwise a
    ``wanted`` that is not a scalar grid of the file falls back to the default. Raises
    :class:`VolumeReadError` listing the file's grids."""
    grids = list_grids(path)
    if not grids:
        raise VolumeReadError(path, "OpenVDB file holds no grids")
    kinds = dict(grids)
    if wanted and not strict and kinds.get(wanted) not in SCALAR_GRID_TYPES:
        wanted = None
    if wanted:
        if wanted not in kinds:
            raise VolumeReadError(path, f"no grid named {wanted!r}; grids: {', '.join(kinds)}")
        if kinds[wanted] not in SCALAR_GRID_TYPES:
            raise VolumeReadError(path, f"grid {wanted!r} holds {kinds[wanted]} values; choose a "
                                 "scalar (float) grid")
        return wanted
    name = default_grid(grids)
    if name is None:
        listing = ", ".join(f"{n} ({k})" for n, k in grids)
        raise VolumeReadError(path, f"no scalar (float) grid to render; grids: {listing}")
    return name


def read_grid(path, name):
    end = declared_end(path)
    if end is not None and os.path.getsize(path) < end:
        raise VolumeReadError(path, f"truncated file ({os.path.getsize(path)} of {end} bytes)")
    try:
        return openvdb_module().read(path, name)
    except MemoryError:
        raise
    except Exception as error:
        raise VolumeReadError(path, f"cannot read grid {name!r}, truncated or corrupt file "
                             f"({error})") from None


def dense_box(grid):
    """(origin index, shape) of the dense box a grid covers."""
    if SHAPE_METADATA in grid.metadata:
        return (0, 0, 0), tuple(int(round(v)) for v in grid[SHAPE_METADATA])
    lo, hi = grid.evalActiveVoxelBoundingBox()
    return tuple(int(v) for v in lo), tuple(int(h) - int(l) + 1 for l, h in zip(lo, hi))


def is_empty(grid):
    """A grid with no active voxels (and no recorded shape): nothing in it. In a simulation
    frame that is normal (nothing burns yet, the smoke has not started): nothing to draw,
    not missing data."""
    return SHAPE_METADATA not in grid.metadata and int(grid.activeVoxelCount()) == 0


def _check_not_empty(path, name, grid):
    if is_empty(grid):
        raise VolumeReadError(path, f"grid {name!r} has no active voxels (empty grid)")


def has_voxels(path, name):
    """Whether ``path`` has a grid ``name`` with active voxels, from the file's metadata
    (OpenVDB records each grid's voxel count) where it says, else from the grid itself."""
    try:
        metas = openvdb_module().readAllGridMetadata(path)
    except Exception as error:
        raise VolumeReadError(path, f"not a readable OpenVDB file ({error})") from None
    meta = next((m for m in metas if str(m.name) == name), None)
    if meta is None:
        return False
    if "file_voxel_count" in meta.metadata:
        return int(meta["file_voxel_count"]) > 0
    return not is_empty(read_grid(path, name))


# Mantaflow's record of a grid's dense size (the simulation's resolution at that frame).
BASE_RESOLUTION_METADATA = "file_base_resolution"


def baked_resolution(path, name):
    """The grid's dense resolution as Mantaflow recorded it (``file_base_resolution``), or
    None when the file does not say. Reads the metadata only."""
    try:
        metas = openvdb_module().readAllGridMetadata(path)
    except Exception as error:
        raise VolumeReadError(path, f"not a readable OpenVDB file ({error})") from None
    for meta in metas:
        if str(meta.name) == name and BASE_RESOLUTION_METADATA in meta.metadata:
            value = tuple(int(v) for v in meta[BASE_RESOLUTION_METADATA])
            if len(value) == 3 and all(0 < v <= 1 << 14 for v in value):
                return value
            raise VolumeReadError(path, f"grid {name!r} records an impossible resolution "
                                        f"{value}")
    return None


def _z_slabs(grid, origin, shape, stride=1):
    """(k, slab) for every ``stride``-th z slice of the dense box: one slice in memory at a
    time, inactive voxels holding the background."""
    plane = np.empty((shape[0], shape[1], 1), dtype=np.float32)
    for k, z in enumerate(range(0, shape[2], stride)):
        plane.fill(grid.background)
        grid.copyToArray(plane, ijk=(origin[0], origin[1], origin[2] + z))
        yield k, plane[:, :, 0]


def _grid_range(grid, path, mode, low, high):
    """(lo, hi) over the dense box, possibly equal (constant), plus the box shape; None for
    an empty grid (no values to range over)."""
    name = grid.name
    if is_empty(grid):
        return None
    lo, hi = (float(v) for v in grid.evalMinMax())
    origin, shape = dense_box(grid)
    if int(grid.activeVoxelCount()) < math.prod(shape):
        background = float(grid.background)
        lo, hi = min(lo, background), max(hi, background)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise VolumeReadError(path, f"grid {name!r} contains non-finite values (NaN or inf)")
    if mode == "percentile" and lo < hi:
        stride = max(1, math.ceil(math.prod(shape) / _PERCENTILE_VOXELS))
        sample = np.empty((shape[0], shape[1], len(range(0, shape[2], stride))), np.float32)
        for k, plane in _z_slabs(grid, origin, shape, stride):
            sample[:, :, k] = plane
        lo, hi = data_range(sample, "percentile", low, high)
    return (lo, hi), shape


def check_finite(path, name):
    """Raise when grid ``name`` holds NaN or inf (``evalMinMax`` skips them), reading the
    dense box one z slice at a time."""
    grid = read_grid(path, name)
    if is_empty(grid):
        return                      # nothing in it to be non-finite
    origin, shape = dense_box(grid)
    for _k, plane in _z_slabs(grid, origin, shape):
        if not np.isfinite(plane).all():
            raise VolumeReadError(path, f"grid {name!r} contains non-finite values "
                                        "(NaN or inf)")


def sequence_value_range(paths, name, mode="minmax", low=0.5, high=99.5, progress=None):
    """The union of every file's range: one mapping for the whole animation, so the ramp
    does not shift from frame to frame; a constant union follows :func:`constant_range`.
    Empty frames (nothing in them yet) add nothing; all of them empty is an error.
    Returns ((lo, hi), largest shape)."""
    return sources_value_range([(path, name) for path in paths], mode, low, high, progress)


def sources_value_range(sources, mode="minmax", low=0.5, high=99.5, progress=None):
    """:func:`sequence_value_range` over ``(path, grid name)`` pairs (a fluid domain with
    Noise reads each frame's grid from another file, under another name)."""
    lo, hi, shape = math.inf, -math.inf, (0, 0, 0)
    for index, (path, name) in enumerate(sources):
        found = _grid_range(read_grid(path, name), path, mode, low, high)
        if found is not None:
            (a, b), shape_i = found
            lo, hi = min(lo, a), max(hi, b)
            shape = tuple(max(s, t) for s, t in zip(shape, shape_i))
        if progress is not None:
            progress(index + 1, len(sources))
    if lo > hi:
        if not sources:
            raise VolumeReadError("(no file)", "no files to read a range from")
        path, name = sources[0]
        where = f" in any of the {len(sources)} files" if len(sources) > 1 else ""
        raise VolumeReadError(path, f"grid {name!r} has no active voxels{where} (empty grid"
                                    f"{'s' if where else ''})")
    return (constant_range(lo) if not lo < hi else (lo, hi)), shape


def index_to_object(grid, path=""):
    """The 4x4 affine matrix mapping a grid's index coordinates (voxel centres at integers)
    to the Volume object's local space, as Blender and Cycles place the grid."""
    transform = grid.transform
    if not transform.isLinear:
        raise VolumeReadError(path, f"grid {grid.name!r} has a non-linear (frustum) transform, "
                             "which is not supported")
    origin = np.asarray(transform.indexToWorld((0, 0, 0)), dtype=np.float64)
    matrix = np.eye(4)
    for axis in range(3):
        unit = [0, 0, 0]
        unit[axis] = 1
        matrix[:3, axis] = np.asarray(transform.indexToWorld(tuple(unit))) - origin
    matrix[:3, 3] = origin
    if abs(np.linalg.det(matrix[:3, :3])) < 1e-30:
        raise VolumeReadError(path, f"grid {grid.name!r} has a degenerate transform")
    return matrix


def read_dense(path, name, allow_empty=False, margin=0):
    """(values[x, y, z] float32, index origin, index-to-object matrix) of a scalar grid.
    An empty grid raises, or with ``allow_empty`` (a simulation frame) returns None.
    ``margin``: voxels of the grid's background kept around its active box (not around a
    recorded shape, which is the whole box), so that a renderer interpolating in the dense
    box fades to the background past the outer active voxels as Blender and Cycles do,
    instead of holding the edge value up to the box's face."""
    grid = read_grid(path, name)
    if allow_empty and is_empty(grid):
        return None
    _check_not_empty(path, name, grid)
    origin, shape = dense_box(grid)
    if margin and SHAPE_METADATA not in grid.metadata:
        origin = tuple(o - margin for o in origin)
        shape = tuple(n + 2 * margin for n in shape)
    matrix = index_to_object(grid, path)
    dense = np.full(shape, float(grid.background), dtype=np.float32)
    try:
        grid.copyToArray(dense, ijk=origin)
    except MemoryError:
        raise
    except Exception as error:
        raise VolumeReadError(path, f"cannot read the voxels of grid {name!r} ({error})") from None
    if not all_finite(dense):
        raise VolumeReadError(path, f"grid {name!r} contains non-finite values (NaN or inf)")
    return dense, origin, matrix


def all_finite(array):
    """Whether every value is finite: min and max propagate NaN and reach ±inf, so two
    reductions decide it without a boolean array of the data's size."""
    if array.dtype.kind != "f" or array.size == 0:
        return True
    return bool(np.isfinite(array.min()) and np.isfinite(array.max()))


def write_vdb(array, path, voxel_size=1.0, grid_name="density"):
    """Write ``array[x, y, z]`` as a float grid whose voxel centres sit at
    ``(i + 0.5)·voxel_size - n·voxel_size/2``: the box is centred on the object origin.

    The file is laid out by :mod:`core.vdb_file` (uncompressed, the tree
    ``FloatGrid.copyFromArray`` builds): about 3x faster to write and to read back than
    ``openvdb.write``, whose Blosc compression of every leaf took most of a 512³
    ``api.add_volume``; dense smooth fields make files up to ~1.6x larger."""
    data = np.ascontiguousarray(array, dtype=np.float32)
    voxel = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
    offset = 0.5 * voxel - 0.5 * np.asarray(data.shape) * voxel
    return write_dense_float_grid(path, data, voxel, offset, grid_name,
                                  {SHAPE_METADATA: tuple(float(n) for n in data.shape)})

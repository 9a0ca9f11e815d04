# SPDX-License-Identifier: GPL-3.0-or-later
"""How fast what an object draws moves: the data's own velocity at the voxels of its
``VolumeData`` box, in object-space units per second (docs/design.md §11, *Motion*). The
object's own animation is not in it (``blender.render_pass`` adds it). bpy + openvdb.

- **A generated effect** (``piv.effect_generator``, baked or regenerated each frame): the
  generator's seen velocity (``core.effects``, ``velocity=True``) at the frame's time, in
  the centred 2-unit box its files fill (box units are object units).
- **A Mantaflow gas domain**: its cache's ``velocity`` grid (base resolution, placed on the
  domain's cells as the density is), which Mantaflow keeps in cells per unit of its time
  (a frame lasts the ``dt`` of ``config_####.uni``); the picture's motion from this cache
  frame to the one a flipbook frame later is that flow scaled, voxel by voxel, by the share
  of the change of the density and flame it explains (``core.seen_motion.seen_share``: 0
  at a steady flame's base and an emitter, about 1 where the gas carries the picture;
  at the cache's last frame, of the change from the frame before), or as it is when the
  cache has no other frame to compare with.
- **A Volume object**: its file's velocity grid as Blender and Cycles name and scale it
  (the Volume's *Velocity* settings: ``velocity_grid`` or the standard ``velocity``, else
  the three ``velocity_x/y/z_grid`` scalar grids or the standard ``velocity_x/y/z``;
  ``velocity_unit`` per second or per frame; ``velocity_scale``), in object space.
- Anything else (or a file without a velocity grid): still.
"""

import json

import numpy as np

from ..core.readers import VolumeReadError
from ..core.mantaflow_config import read_config
from ..core.seen_motion import box_points, sample_grid, seen_share
from . import fluid_cache, frame_files, vdb, volume_source

__all__ = ["data_velocity", "read_vector_grid"]


# The largest velocity grid read (its dense box): 384³ vectors are 680 MB of float32.
MAX_VELOCITY_VOXELS = 384 ** 3


def read_vector_grid(path, name):
    """(values (nx, ny, nz, 3) float32, index origin, index-to-object matrix) of a vector
    grid, or None when the file has no such grid or it is empty; a dense box over
    ``MAX_VELOCITY_VOXELS`` is refused (ValueError naming the file and the grid)."""
    grids = dict(vdb.list_grids(path))
    if name not in grids:
        return None
    grid = vdb.read_grid(path, name)
    if vdb.is_empty(grid):
        return None
    origin, shape = vdb.dense_box(grid)
    if int(np.prod(np.asarray(shape, dtype=np.int64))) > MAX_VELOCITY_VOXELS:
        raise ValueError(f"{path}: velocity grid {name!r} covers {tuple(shape)} voxels, over "
                         f"the {MAX_VELOCITY_VOXELS} a motion pass reads")
    values = np.zeros(tuple(shape) + (3,), dtype=np.float32)
    try:
        grid.copyToArray(values, ijk=origin)
    except Exception as error:
        raise VolumeReadError(path, f"cannot read the vectors of grid {name!r} ({error})") \
            from None
    if not vdb.all_finite(values):
        raise VolumeReadError(path, f"grid {name!r} contains non-finite values (NaN or inf)")
    return values, origin, vdb.index_to_object(grid, path)


def _scalar_components(path, names):
    """The three scalar grids ``names`` as one vector grid (None when any is missing)."""
    grids = dict(vdb.list_grids(path))
    if not all(name in grids for name in names):
        return None
    found = [vdb.read_dense(path, name, allow_empty=True) for name in names]
    if any(f is None for f in found):
        return None
    origin = np.min([f[1] for f in found], axis=0)
    high = np.max([np.asarray(f[1]) + f[0].shape for f in found], axis=0)
    values = np.zeros(tuple(high - origin) + (3,), dtype=np.float32)
    for axis, (dense, grid_origin, _matrix) in enumerate(found):
        offset = np.asarray(grid_origin) - origin
        values[tuple(slice(o, o + n) for o, n in zip(offset, dense.shape)) + (axis,)] = dense
    return values, tuple(int(o) for o in origin), found[0][2]


def _effect_velocity(owner, points, scene, frame):
    from .presets import effect_frame
    spec = json.loads(owner.piv.effect_generator)
    grids = effect_frame(spec, scene, frame, velocity=True)
    n = spec["voxels"]
    matrix = np.eye(4)
    matrix[:3, :3] *= 2.0 / n
    matrix[:3, 3] = 1.0 / n - 1.0             # voxel centres as the effect's files place them
    return sample_grid(grids["velocity"], matrix, points)


def _volume_velocity(obj, points, scene, frame):
    volume = obj.data
    path = frame_files.frame_file(obj, frame=frame)
    if not path:
        return None
    # Cycles takes the grid named in the Volume's Velocity settings and, whatever they say,
    # the standard names ("velocity"; "velocity_x/y/z" for components)
    found = None
    for name in dict.fromkeys(n for n in (volume.velocity_grid, "velocity") if n):
        found = found or read_vector_grid(path, name)
    for names in ((volume.velocity_x_grid, volume.velocity_y_grid, volume.velocity_z_grid),
                  ("velocity_x", "velocity_y", "velocity_z")):
        if found is None and all(names):
            found = _scalar_components(path, names)
    if found is None:
        return None
    values, origin, matrix = found
    velocity = sample_grid(values, matrix, points, origin)
    per_second = float(volume.velocity_scale)
    if volume.velocity_unit == "FRAME":
        per_second *= scene.render.fps / scene.render.fps_base
    return velocity * per_second


def _domain_velocity(obj, points, scene, frame, step):
    """The flow of a gas domain's cache frame as the picture moves over one flipbook frame
    (``step`` scene frames), per second: Mantaflow's ``v · dt`` cells a frame, scaled per
    voxel by the share of the next cache frame's change it explains (``seen_share``)."""
    cache_frame = fluid_cache.fluid_cache_frame(obj, frame)
    if cache_frame is None:
        return None
    fluid = fluid_cache.fluid_frame(obj, cache_frame)
    found = read_vector_grid(fluid.data, "velocity")
    if found is None:
        return None
    values, origin, _vdb_matrix = found
    matrix = fluid.index_matrix(fluid.data, "velocity")     # on the domain's cells
    displacement = values * (step * read_config(fluid.config).dt)   # cells, Mantaflow's rate
    # the change to the cache frame a flipbook frame later, or at the cache's end the
    # change from the one a flipbook frame earlier
    later = fluid_cache.fluid_cache_frame(obj, frame + step)
    earlier = fluid_cache.fluid_cache_frame(obj, frame - step)
    pair = None
    if later is not None and later != cache_frame:
        pair = (fluid, fluid_cache.fluid_frame(obj, later))
    elif earlier is not None and earlier != cache_frame:
        pair = (fluid_cache.fluid_frame(obj, earlier), fluid)
    if pair is not None:
        share = _seen_share(*pair, displacement, origin, matrix)
        if share is not None:
            displacement = displacement * share[..., None]
    cell = np.linalg.norm(matrix[:3, :3], axis=0)
    seconds = step / (scene.render.fps / scene.render.fps_base)
    return sample_grid(displacement * (cell / seconds), matrix, points, origin)


# the grids whose picture a domain's motion follows (what absorbs and what glows)
SEEN_GRIDS = ("density", "flame")


def _seen_share(fluid, later, displacement, origin, matrix):
    """``seen_share`` of the displacement on the velocity grid's cells, from the density
    and flame of cache frame ``fluid`` and the ``later`` one (the data files, base
    resolution)."""
    index = np.stack(np.meshgrid(*[np.arange(n) + o for n, o in
                                   zip(displacement.shape[:3], origin)], indexing="ij"),
                     axis=-1)
    points = index @ matrix[:3, :3].T + matrix[:3, 3]       # the velocity's cells
    fields, following = [], []
    for name in SEEN_GRIDS:
        pair = []
        for frame in (fluid, later):
            if name not in dict(vdb.list_grids(frame.data)):
                break
            found = vdb.read_dense(frame.data, name, allow_empty=True)
            pair.append(np.zeros(points.shape[:3]) if found is None else sample_grid(
                found[0], frame.index_matrix(frame.data, name), points, found[1]))
        if len(pair) == 2:
            fields.append(pair[0])
            following.append(pair[1])
    if not fields:
        return None
    return seen_share(fields, following, displacement, (1.0, 1.0, 1.0))


def data_velocity(obj, data, scene, frame, step=1, points=None):
    """Object-space velocity (..., 3), units per second, of what ``obj`` (original) draws at
    scene ``frame`` (its ``VolumeData`` ``data``), as seen over ``step`` frames, at
    object-space ``points`` (default the voxel centres of ``data``'s box); None when its
    data does not move by itself."""
    owner = volume_source.settings_owner(obj)
    if owner is None:
        return None
    if points is None:
        points = box_points(data.scalar.shape, data.box_min, data.voxel_size,
                            data.grid_matrix)
    if obj.type == "VOLUME" and owner.piv.effect_generator:
        return _effect_velocity(owner, points, scene, frame)
    if fluid_cache.fluid_modifier(obj) is not None:
        return _domain_velocity(obj, points, scene, frame, step)
    if obj.type == "VOLUME":
        return _volume_velocity(obj, points, scene, frame)
    return None

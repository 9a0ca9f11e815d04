# SPDX-License-Identifier: GPL-3.0-or-later
"""The flipbook's render passes on Blender data (docs/design.md §11, *Passes*).

A flipbook (``blender/flipbook.py``) renders a frame through ``PIV_RENDER`` inside
:func:`rendering`; the engine reads :func:`active` once per frame and hands it to
:func:`for_volume` for each volume it draws, which returns what the volume is drawn with
for that pass (``core.render_pass``: the settings and ramp of a LIGHT, DARK or MOTION
render, and for MOTION the per-voxel screen motion and view depth as its colour field).
Outside a flipbook nothing is active and every render is the scene's own; the viewport
never reads it. The pass lives here rather than on the scene's RNA because a MOTION pass
carries each object's world motion over the next flipbook frame, which only the flipbook,
having set the scene to that frame, knows.
"""

from contextlib import contextmanager
from dataclasses import replace
import itertools

import numpy as np

from ..core.motion_vectors import moved_points, screen_motion
from ..core.readers import downsample, downsample_factors
from ..core.render_pass import pass_settings, white_transfer_function
from ..core.seen_motion import box_points

# The motion field's largest edge: motion and depth vary smoothly, and the colour field is
# read in normalised texture coordinates, so a 1024³ volume's pass costs a 128³ field.
MOTION_EDGE = 128

_active = None
_serial = itertools.count()


@contextmanager
def rendering(render_pass):
    """Renders inside this block draw ``render_pass`` (a ``core.render_pass.RenderPass``)."""
    global _active
    _active = render_pass
    try:
        yield render_pass
    finally:
        _active = None


def active():
    """The pass the frame being rendered draws, None for the scene's own render."""
    return _active


def owner_key(owner, render_pass):
    """The name a pass's textures and table bakes are kept under: apart from the scene's own
    render's, so a flipbook does not evict or rebuild what the colour render keeps."""
    return owner if render_pass is None else f"{owner}#{render_pass.kind.lower()}"


def for_volume(obj, data, settings, tf, world, camera, scene, render_pass):
    """(data, settings, tf) that ``obj`` (evaluated) is drawn with in ``render_pass``
    (None: unchanged). ``world``: its world matrix; ``camera``: the frame's
    ``core.camera.Camera``; MOTION needs ``scene`` for the data's velocity."""
    if render_pass is None:
        return data, settings, tf
    settings = pass_settings(settings, render_pass)
    if render_pass.kind != "MOTION":
        return data, settings, tf
    tint = motion_field(obj.original, data, tf, world, camera, scene, render_pass)
    data = replace(data, colour=tint, key=(data.key, "motion pass", next(_serial)))
    return data, settings, white_transfer_function(tf)


def motion_field(obj, data, tf, world, camera, scene, render_pass):
    """The MOTION pass's per-voxel colour field (nx, ny, nz, 4) over the volume's box, at
    most ``MOTION_EDGE`` voxels a side: RGB = (du, dv, depth) x w, A = w, with (du, dv) the
    screen motion of each voxel centre over one flipbook frame (the data's velocity and the
    object's own motion, in the image's UV units, v up), depth its view depth less
    ``render_pass.reference_depth``, and w the voxel's extinction under ``tf`` relative to
    its largest, at least 1e-3 (the shader's RGB / A then interpolates them weighted by what
    weighs each sample along the ray)."""
    from .velocity import data_velocity
    world = np.asarray(world, dtype=np.float64)
    scalar = downsample(data.scalar, downsample_factors(data.scalar.shape, MOTION_EDGE))
    voxel = np.asarray(data.box_size) / np.asarray(scalar.shape)
    local = box_points(scalar.shape, data.box_min, voxel, data.grid_matrix)
    points = local @ world[:3, :3].T + world[:3, 3]
    velocity = data_velocity(obj, data, scene, render_pass.frame, render_pass.step, local)
    if velocity is not None:
        velocity = velocity @ world[:3, :3].T
    object_motion = render_pass.object_motion.get(obj.name)
    moved = moved_points(points, velocity, render_pass.seconds, object_motion)
    motion = screen_motion(points, moved, camera)
    view = camera.view_matrix
    depth = -(points @ view[2, :3] + view[2, 3]) - render_pass.reference_depth
    extinction = tf.extinction_at(scalar)
    weight = np.maximum(extinction / max(float(extinction.max()), 1e-30), 1e-3)
    tint = np.empty(scalar.shape + (4,), dtype=np.float32)
    tint[..., 0] = motion[..., 0] * weight
    tint[..., 1] = motion[..., 1] * weight
    tint[..., 2] = depth * weight
    tint[..., 3] = weight
    return tint

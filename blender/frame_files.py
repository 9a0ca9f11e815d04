# SPDX-License-Identifier: GPL-3.0-or-later
"""Which file a drawable object reads at a frame, and every file it plays over the timeline
(bpy, no GPU). A Volume follows Blender's own sequence rule (clip, extend, repeat,
ping-pong, ``frame_offset``); a fluid gas domain its cache (``blender.fluid_cache``).
"""

import os

import bpy

from ..core.file_sequence import numbered_path, played_paths
from .fluid_cache import domain_files, fluid_cache_frame, fluid_data_file, fluid_modifier


def _fluid_cache_file(obj, frame):
    cache_frame = fluid_cache_frame(obj, frame)
    return None if cache_frame is None else fluid_data_file(obj, cache_frame)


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

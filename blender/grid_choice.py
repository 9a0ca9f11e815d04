# SPDX-License-Identifier: GPL-3.0-or-later
"""Which grid of an existing volume or fluid domain is drawn, and which data range maps to
the ramp: the rule of :mod:`blender.vdb` (``density``, else the first scalar grid) with a
range over every frame of the animation, so the ramp means the same on every frame."""

from contextlib import contextmanager
import os

import bpy

from ..core.file_sequence import frame_span
from . import vdb
from .fluid_cache import fluid_cache_frames, fluid_data_file, fluid_frame, fluid_modifier
from .frame_files import frame_file
from .volume_source import settings_owner

_quiet = False


def animation_files(obj):
    """Every existing file ``obj`` draws over its animation, in frame order."""
    if fluid_modifier(obj) is not None:
        return [fluid_data_file(obj, f) for f in fluid_cache_frames(obj)]
    volume = obj.data
    path = bpy.path.abspath(volume.filepath, library=volume.library) if volume.filepath else ""
    if not volume.is_sequence:
        return [path] if os.path.isfile(path) else []
    span = frame_span(path)
    if span is None:
        return [path] if os.path.isfile(path) else []
    _first, _last, frames, _gaps = span
    # The files Blender plays: numbers offset+1 .. offset+duration.
    wanted = range(volume.frame_offset + 1, volume.frame_offset + volume.frame_duration + 1)
    return [frames[n] for n in wanted if n in frames]


def _reference_file(obj, files):
    """The file whose grids are listed: the current frame's, else the animation's first."""
    current = frame_file(obj)
    if current and os.path.isfile(current):
        return current
    if files:
        return files[0]
    raise ValueError(f"{obj.name}: no volume data found "
                     + ("(bake the fluid domain first)" if fluid_modifier(obj) else
                        f"(file: {current or obj.data.filepath or 'none'})"))


def choose(obj, wanted=None, strict=False):
    """(grid name, (lo, hi), files) for ``obj``: ``wanted`` when the file has it as a
    scalar grid, else the default rule (``strict``: ``wanted`` must be one); the range spans
    every file of the animation."""
    files = animation_files(obj)
    reference = _reference_file(obj, files)
    name = vdb.choose_grid(reference, wanted, strict=strict)
    files = files or [reference]
    return name, value_range_of(obj, files, name), files


def value_range_of(obj, files, name):
    """(lo, hi) of grid ``name`` over ``files``, the frames of ``obj``'s animation, read
    where it is drawn (a fluid domain with Noise: its noise grids); empty frames add
    nothing (``vdb.sources_value_range``)."""
    return vdb.sources_value_range(_sources(obj, files, name))[0]


def _sources(obj, files, name):
    """(file, grid name) of grid ``name`` in every file of the animation: a fluid domain
    with Noise reads its refined grids from the noise files (what is drawn)."""
    if fluid_modifier(obj) is None:
        return [(f, name) for f in files]
    return [fluid_frame(obj, f, placed=False).grid(name) for f in fluid_cache_frames(obj)] \
        or [(f, name) for f in files]


def domain_burns(obj, scene=None):
    """Whether a fluid domain's simulation makes fire, so that its flame can be an Emission
    Field (the domain's material says whether it glows, ``look._fire``): its flows say so
    (Flow Type Fire, or Smoke + Fire; the domain's Flow collection, else the scene's
    objects, as Mantaflow finds them). A domain whose flows are gone (deleted after the
    bake) asks its cache: a flame grid with voxels in some frame. The flame grid is in every
    gas cache, a smoke-only one too, so its presence says nothing."""
    settings = fluid_modifier(obj).domain_settings
    scene = scene or bpy.context.scene
    group = settings.fluid_group
    candidates = group.all_objects if group is not None else scene.objects
    flows = [m.flow_settings for o in candidates if o is not obj for m in o.modifiers
             if m.type == "FLUID" and m.fluid_type == "FLOW" and m.flow_settings is not None
             and m.flow_settings.flow_type != "LIQUID"]
    if flows:
        return any(f.flow_type in ("FIRE", "BOTH") for f in flows)
    return any(vdb.has_voxels(*fluid_frame(obj, frame, placed=False).grid("flame"))
               for frame in fluid_cache_frames(obj))


def simulation_burns(obj, files):
    """Whether the simulation ``obj`` draws makes fire: a fluid domain's
    :func:`domain_burns`; a Volume's frames (``files``) burn when their flame grid has voxels
    in some file (an imported smoke-only cache keeps its empty flame grid)."""
    if fluid_modifier(obj) is not None:
        return domain_burns(obj)
    return any(vdb.has_voxels(path, "flame") for path in files)


def read_range(obj, grid_name):
    """The range of ``grid_name`` (which must be a scalar grid) over the animation."""
    return choose(obj, grid_name, strict=True)[1]


@contextmanager
def quiet():
    """Set ``piv.grid_name`` without re-reading the range (the caller sets it)."""
    global _quiet
    _quiet, previous = True, _quiet
    try:
        yield
    finally:
        _quiet = previous


def _object_of(owner, context):
    active = getattr(context, "active_object", None)
    if active is not None and settings_owner(active) == owner:
        return active
    return next((o for o in bpy.data.objects if o.data == owner and settings_owner(o)), None)


def on_emission_grid_changed(settings, context):
    """An emission grid was named: map its range over the animation (a grid that is not in
    the file, or not scalar, leaves the range as it is and says why on the console; the
    frame then reports the missing grid)."""
    if _quiet or not settings.emission_grid:
        return
    obj = _object_of(settings.id_data, context)
    if obj is None:
        return
    try:
        lo, hi = read_range(obj, settings.emission_grid)
    except (ValueError, OSError) as error:
        print(f"Pre-Integrated Volumes: {error}")
        return
    settings.emission_value_min, settings.emission_value_max = lo, hi


def on_grid_changed(settings, context):
    """Another grid was chosen in the panel: map its range, not the old grid's."""
    if _quiet:
        return
    owner = settings.id_data
    obj = _object_of(owner, context)
    if obj is None or not settings.grid_name:
        return
    try:
        lo, hi = read_range(obj, settings.grid_name)
    except ValueError as error:
        print(f"Pre-Integrated Volumes: {error}")
        return
    settings.value_min, settings.value_max = lo, hi

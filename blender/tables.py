# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-integration tables of a Blender volume as Images: baked by the operator, and kept up
to date while the ramp is edited (fast integral-function table at once, the exact one once
the edit settles)."""

import time

import numpy as np
import bpy

from ..core import render_plan
from ..core.preintegration import build_table
from ..renderer import resources, volume_source
from .ramp import resolved_table_size, volume_transfer_function

TABLE_IMAGE_PREFIX = "PIV Table "
ISO_IMAGE_PREFIX = "PIV Iso Table "


def nominal_segment_length(obj, data):
    """The length the renderer's ray caster uses: one world voxel over the sampling rate."""
    return render_plan.nominal_segment_length(np.array(obj.matrix_world), data.voxel_size,
                                              obj.data.piv.sampling_rate)


def bake_tables(obj, method=None):
    """(table, iso_table or None, segment length, bake ms, tf) for the volume's current
    settings (``method`` overrides the volume's table method)."""
    volume = obj.data
    piv = volume.piv
    data = volume_source.load_volume_data(volume)
    tf = volume_transfer_function(volume)
    length = nominal_segment_length(obj, data)
    size = resolved_table_size(volume)
    start = time.perf_counter()
    method = (method or piv.table_method).lower()
    table = build_table(tf, segment_length=length, size=size, method=method)
    elapsed = (time.perf_counter() - start) * 1000.0
    iso = None
    surfaces = piv.enabled_isosurfaces()
    if surfaces:
        from ..core.isotable import build_iso_table
        iso = build_iso_table([s.value for s in surfaces], [tuple(s.colour) for s in surfaces],
                              [s.opacity for s in surfaces], size)
    return table, iso, length, elapsed, tf


def store_image(name, rgba):
    """A packed float Image holding ``rgba[i_f, i_b]`` at pixel (x = i_b, y = i_f)."""
    height, width = rgba.shape[:2]
    image = bpy.data.images.get(name)
    if image is not None and (tuple(image.size) != (width, height) or not image.is_float):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"   # table values, not a picture
    image.alpha_mode = "PREMUL"
    image.pixels.foreach_set(np.ascontiguousarray(rgba, dtype=np.float32).ravel())
    image.pack()
    return image


def store_tables(obj, method=None):
    """Bake and store the volume's table (and iso table) Images; returns bake ms."""
    volume = obj.data
    table, iso, _length, elapsed, _tf = bake_tables(obj, method)
    store_image(TABLE_IMAGE_PREFIX + volume.name, table)
    if iso is not None:
        store_image(ISO_IMAGE_PREFIX + volume.name, iso.colour_opacity)
    volume.piv.last_bake_ms = elapsed
    return elapsed


def has_baked_image(volume):
    return (TABLE_IMAGE_PREFIX + volume.name) in bpy.data.images


_pending = set()


def _object_of(volume):
    return next((obj for obj in bpy.data.objects if obj.data == volume), None)


def _bake_settled():
    """Timer: exact tables for the volumes whose ramp stopped changing."""
    for name in list(_pending):
        _pending.discard(name)
        volume = bpy.data.volumes.get(name)
        obj = _object_of(volume) if volume is not None else None
        if obj is not None:
            try:
                store_tables(obj)
            except (ValueError, MemoryError):
                pass  # the panel's next bake reports it; a timer has no one to tell
    return None


def ramp_changed(volume):
    """The ramp of a volume with baked Images changed: fast table now, exact when settled."""
    obj = _object_of(volume)
    if obj is None or not has_baked_image(volume):
        return
    try:
        store_tables(obj, method="INTEGRAL")
    except (ValueError, MemoryError):
        return
    _pending.add(volume.name)
    if bpy.app.timers.is_registered(_bake_settled):
        bpy.app.timers.unregister(_bake_settled)
    bpy.app.timers.register(_bake_settled, first_interval=resources.SETTLE_SECONDS)


def cancel_pending():
    _pending.clear()
    if bpy.app.timers.is_registered(_bake_settled):
        bpy.app.timers.unregister(_bake_settled)

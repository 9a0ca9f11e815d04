# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-integration tables of a Blender volume as Images: baked by the operator, and kept up
to date while the ramp is edited (fast integral-function table at once, the exact one once
the edit settles)."""

import time

import numpy as np
import bpy

from ..core import render_plan
from ..core.preintegration import build_table
from . import volume_source
from .ramp import RAMP_TREE_PREFIX, resolved_table_size, volume_transfer_function

# The exact table is baked once the ramp has not changed for this long (seconds).
SETTLE_SECONDS = 0.3
# Without readable voxel data a table is baked for this many voxels across the object.
FALLBACK_VOXELS = 64

TABLE_IMAGE_PREFIX = "PIV Table "
ISO_IMAGE_PREFIX = "PIV Iso Table "


def nominal_segment_length(obj, data=None):
    """The length the renderer's ray caster uses: one world voxel over the sampling rate.
    A table depends only on the ramp and this length, so without readable voxel data (file
    missing or not yet baked) the object's size over FALLBACK_VOXELS stands in."""
    world = np.array(obj.matrix_world)
    rate = obj.data.piv.sampling_rate
    if data is not None:
        return render_plan.nominal_segment_length(data.object_matrix(world), data.voxel_size,
                                                  rate)
    corners = np.array([tuple(v) for v in obj.bound_box], dtype=np.float64)
    extent = float((corners.max(axis=0) - corners.min(axis=0)).max()) or 1.0
    voxel = (extent / FALLBACK_VOXELS,) * 3
    return render_plan.nominal_segment_length(world, voxel, rate)


def _object_data(obj):
    """The object's voxel data when readable now (only its voxel size is used)."""
    try:
        return volume_source.load_object_data(obj)
    except (ValueError, RuntimeError, OSError):
        return None


def bake_tables(obj, method=None):
    """(table, iso_table or None, segment length, bake ms, tf) for the volume's current
    settings (``method`` overrides the volume's table method)."""
    volume = obj.data
    piv = volume.piv
    data = _object_data(obj)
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


def store_image(name, rgba, image=None):
    """A packed float Image holding ``rgba[i_f, i_b]`` at pixel (x = i_b, y = i_f), reusing
    ``image`` when given. It gets a fake user: packed data with no user is dropped on save."""
    height, width = rgba.shape[:2]
    image = image if image is not None else bpy.data.images.get(name)
    if image is not None and (tuple(image.size) != (width, height) or not image.is_float):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    elif image.name != name:
        image.name = name
    image.colorspace_settings.name = "Non-Color"   # table values, not a picture
    image.alpha_mode = "PREMUL"
    image.use_fake_user = True
    image.pixels.foreach_set(np.ascontiguousarray(rgba, dtype=np.float32).ravel())
    image.pack()
    return image


def store_tables(obj, method=None):
    """Bake and store the volume's table (and iso table) Images; returns (table, iso table
    or None, segment length, bake ms, tf)."""
    volume = obj.data
    piv = volume.piv
    baked = bake_tables(obj, method)
    table, iso, _length, elapsed, _tf = baked
    piv.table_image = store_image(TABLE_IMAGE_PREFIX + volume.name, table, piv.table_image)
    if iso is not None:
        piv.iso_table_image = store_image(ISO_IMAGE_PREFIX + volume.name,
                                          iso.colour_opacity, piv.iso_table_image)
    piv.last_bake_ms = elapsed
    return baked


def has_baked_image(volume):
    return volume.piv.table_image is not None


def sync_names(owners):
    """Keep the ramp tree and table Images named after their volume after a rename (they
    are found by pointer; the names are for the artist). Renames only what differs."""
    for owner in owners:
        piv = owner.piv
        for block, prefix in ((piv.ramp_tree, RAMP_TREE_PREFIX),
                              (piv.table_image, TABLE_IMAGE_PREFIX),
                              (piv.iso_table_image, ISO_IMAGE_PREFIX)):
            if (block is not None and block.name.startswith(prefix)
                    and block.name != prefix + owner.name):
                block.name = prefix + owner.name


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
    bpy.app.timers.register(_bake_settled, first_interval=SETTLE_SECONDS)


def cancel_pending():
    _pending.clear()
    if bpy.app.timers.is_registered(_bake_settled):
        bpy.app.timers.unregister(_bake_settled)

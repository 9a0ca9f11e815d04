# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-integration tables of a Blender volume as Images: baked by the operator, and kept up
to date while the ramp is edited (from the shared table cache once the edit settles, so the
Image holds layer 0 of exactly the stack the renderer draws)."""

import numpy as np
import bpy

from ..core import render_plan
from ..core.table_cache import EDIT_SETTLE_SECONDS, baker
from . import volume_source
from .ramp import (EMISSION_RAMP_TREE_PREFIX, RAMP_TREE_PREFIX, emission_transfer_function,
                   volume_transfer_function)
from .settings import snapshot

# Without readable voxel data a table is baked for this many voxels across the object.
FALLBACK_VOXELS = 64
# How often a settled edit checks whether its stack is baked (seconds).
IMAGE_POLL_SECONDS = 0.1

# An ID property on the table Images the extension bakes (their names are the artist's).
TABLE_MARK = "piv_table"
TABLE_IMAGE_PREFIX = "PIV Table "
ISO_IMAGE_PREFIX = "PIV Iso Table "
EMISSION_IMAGE_PREFIX = "PIV Emission Table "


def table_range(obj, data=None, settings=None):
    """(first, last) segment lengths of the volume's stack, as the renderer plans it. A table
    depends only on the ramp and these lengths, so without readable voxel data (file missing
    or not yet baked) the object's size over FALLBACK_VOXELS stands in for the voxel."""
    world = np.array(obj.matrix_world)
    settings = settings or snapshot(obj.data)
    if data is not None:
        matrix, voxel = data.object_matrix(world), data.voxel_size
    else:
        corners = np.array([tuple(v) for v in obj.bound_box], dtype=np.float64)
        extent = float((corners.max(axis=0) - corners.min(axis=0)).max()) or 1.0
        matrix, voxel = world, (extent / FALLBACK_VOXELS,) * 3
    return render_plan.table_range(settings.technique, matrix, voxel, settings.sampling_rate,
                                   settings.ray_samples, settings.splits)


def _object_data(obj):
    """The object's voxel data when readable now (only its voxel size is used)."""
    try:
        return volume_source.load_object_data(obj)
    except (ValueError, RuntimeError, OSError):
        return None


def table_request(obj, method=None):
    """(tf, first, last, size or None for Auto, method, length rule): what the volume's
    stack depends on."""
    settings = snapshot(obj.data)
    first, last = table_range(obj, _object_data(obj), settings)
    return (volume_transfer_function(obj.data), first, last, settings.table_size,
            method or settings.table_method, settings.length_rule)


def emission_owner(volume):
    """The name the emission field's stack is baked under (as the renderer bakes it)."""
    return volume.name_full + "#emission"


def emission_table_request(obj, method=None):
    """What the emission field's stack depends on (the main stack's lengths and rule, its
    own transfer function), or None without an emission field."""
    if not snapshot(obj.data).emission:
        return None
    tf, first, last, size, method, rule = table_request(obj, method)
    return (emission_transfer_function(obj.data), first, last, size, method, rule)


def bake_emission_table(obj, method=None):
    """(table, segment length, tf) of layer 0 of the emission field's stack, or None without
    an emission field."""
    request = emission_table_request(obj, method)
    if request is None:
        return None
    key, stack, _choice = baker.bake_now(emission_owner(obj.data), *request)
    return np.array(stack[0]), key.lengths[0], request[0]


def _iso_table(obj, size):
    surfaces = snapshot(obj.data).isosurfaces
    if not surfaces:
        return None
    from ..core.isotable import build_iso_table
    return build_iso_table([s.value for s in surfaces], [s.colour for s in surfaces],
                           [s.opacity for s in surfaces], size)


def bake_tables(obj, method=None):
    """(table, iso_table or None, segment length, bake ms, tf) for the volume's current
    settings (``method`` overrides the volume's table method): layer 0 of the stack the
    renderer draws, from the shared cache when it is there."""
    request = table_request(obj, method)
    key, stack, _choice = baker.bake_now(obj.data.name_full, *request)
    return _baked(obj, key, stack, request[0])


def _baked(obj, key, stack, tf):
    """What bake_tables returns, for the stack of ``key``."""
    return (np.array(stack[0]), _iso_table(obj, key.size), key.lengths[0],
            baker.bake_ms.get(key, 0.0), tf)


def store_image(name, rgba, image=None):
    """A packed float Image holding ``rgba[i_f, i_b]`` at pixel (x = i_b, y = i_f), reusing
    ``image`` when given. Its user is the volume's pointer to it (no fake user), so it is
    saved with its volume and goes with it (:func:`release_images`)."""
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
    image.use_fake_user = False
    image[TABLE_MARK] = True
    image.pixels.foreach_set(np.ascontiguousarray(rgba, dtype=np.float32).ravel())
    image.pack()
    return image


def store_tables(obj, method=None, baked=None, emission=None):
    """Bake (unless ``baked``/``emission`` are given) and store the volume's table Images:
    the main table, the iso table with isosurfaces, the emission field's table with one;
    returns (table, iso table or None, segment length, bake ms, tf)."""
    volume = obj.data
    piv = volume.piv
    baked = baked or bake_tables(obj, method)
    emission = emission or bake_emission_table(obj, method)
    table, iso, _length, elapsed, _tf = baked
    name = volume_source.object_name(volume)
    piv.table_image = store_image(TABLE_IMAGE_PREFIX + name, table, piv.table_image)
    if iso is not None:
        piv.iso_table_image = store_image(ISO_IMAGE_PREFIX + name,
                                          iso.colour_opacity, piv.iso_table_image)
    if emission is not None:
        piv.emission_table_image = store_image(EMISSION_IMAGE_PREFIX + name,
                                               emission[0], piv.emission_table_image)
    piv.last_bake_ms = elapsed
    return baked


def has_baked_image(volume):
    return volume.piv.table_image is not None


_IMAGES = (("table_image", TABLE_IMAGE_PREFIX), ("iso_table_image", ISO_IMAGE_PREFIX),
           ("emission_table_image", EMISSION_IMAGE_PREFIX))
_TREES = (("ramp_tree", RAMP_TREE_PREFIX), ("emission_ramp_tree", EMISSION_RAMP_TREE_PREFIX))


def sync_names(owners):
    """Keep the ramp trees and table Images named after the object the user knows (the
    domain 'Smoke Domain', not its mesh) after a rename (they are found by pointer; the
    names are for the artist). Renames only what differs."""
    for owner in owners:
        piv = owner.piv
        name = volume_source.object_name(owner)
        for attribute, prefix in (*_TREES, *_IMAGES):
            block = getattr(piv, attribute)
            if (block is not None and block.name.startswith(prefix)
                    and block.name != prefix + name):
                block.name = prefix + name


_datablock_count = None


def unshare_copies():
    """Give each Volume (or domain mesh) copied with Duplicate Data (Shift-D) its own ramp
    trees and table Images: Blender copies the datablock with its ``piv`` pointers, so the
    copy would share the original's hidden ramp (editing one recolours both). Linked
    duplicates (Alt-D) share the datablock itself, and so the look, as they share a
    material. Of the datablocks sharing a block the original is the one it is named after
    (else the first by name); the others get copies. Looks only when datablocks were added
    or removed: cheap on every other depsgraph update."""
    global _datablock_count
    count = len(bpy.data.volumes) + len(bpy.data.meshes)
    if count == _datablock_count:
        return []
    _datablock_count = count
    owners = [o for o in (*bpy.data.volumes, *bpy.data.meshes) if o.piv.ramp_tree is not None
              or o.piv.emission_ramp_tree is not None or o.piv.table_image is not None]
    copied = []
    for attribute, prefix in (*_TREES, *_IMAGES):
        sharing = {}
        for owner in owners:
            block = getattr(owner.piv, attribute)
            if block is not None:
                sharing.setdefault(block, []).append(owner)
        for block, users in sharing.items():
            if len(users) < 2:
                continue
            users.sort(key=lambda o: (block.name != prefix + volume_source.object_name(o),
                                      o.name))
            for copy in users[1:]:
                name = prefix + volume_source.object_name(copy)
                if attribute.endswith("_tree"):
                    own = block.copy()
                    own.name = name
                else:
                    pixels = np.empty(len(block.pixels), dtype=np.float32)
                    block.pixels.foreach_get(pixels)
                    width, height = block.size
                    own = store_image(name, pixels.reshape(height, width, 4))
                setattr(copy.piv, attribute, own)
                copied.append(copy)
    return copied


_pending = set()


def _object_of(volume):
    return next((obj for obj in bpy.data.objects if obj.data == volume), None)


def _update_settled():
    """Timer: store the Images of volumes whose ramp stopped changing, once the baker has
    their stack (asking it to bake when it has not); runs again while some are waiting."""
    for name in list(_pending):
        volume = bpy.data.volumes.get(name) or bpy.data.meshes.get(name)
        obj = _object_of(volume) if volume is not None else None
        if obj is None or not has_baked_image(volume):
            _pending.discard(name)
            continue
        try:
            request = table_request(obj)
            emission_request = emission_table_request(obj)
            ready = baker.ready(*request)
            emission_ready = emission_request and baker.ready(*emission_request)
            if ready is None or (emission_request and emission_ready is None):
                # chosen and baked on the worker
                if ready is None:
                    baker.submit(volume.name_full, *request)
                if emission_request and emission_ready is None:
                    baker.submit(emission_owner(volume), *emission_request)
                continue
            key, stack, _choice = ready
            emission = None
            if emission_ready:
                emission_key, emission_stack, _choice = emission_ready
                emission = (np.array(emission_stack[0]), emission_key.lengths[0],
                            emission_request[0])
            store_tables(obj, baked=_baked(obj, key, stack, request[0]), emission=emission)
        except (ValueError, MemoryError):
            pass  # the panel's next bake reports it; a timer has no one to tell
        _pending.discard(name)
    return IMAGE_POLL_SECONDS if _pending else None


def ramp_changed(volume):
    """The ramp of a volume with baked Images changed: their update waits for the edit to
    settle and for the stack, never blocking the edit itself."""
    if not has_baked_image(volume):
        return
    _pending.add(volume.name_full)
    if bpy.app.timers.is_registered(_update_settled):
        bpy.app.timers.unregister(_update_settled)
    bpy.app.timers.register(_update_settled, first_interval=EDIT_SETTLE_SECONDS)


def cancel_pending():
    _pending.clear()
    if bpy.app.timers.is_registered(_update_settled):
        bpy.app.timers.unregister(_update_settled)


_IMAGE_POINTERS = ("table_image", "iso_table_image", "emission_table_image")


def _is_table_image(image):
    """Baked by the extension: marked, or (files saved before the mark) a packed float
    Image under a table name."""
    if image.get(TABLE_MARK):
        return True
    return (image.packed_file is not None and image.is_float
            and image.name.startswith((TABLE_IMAGE_PREFIX, ISO_IMAGE_PREFIX,
                                       EMISSION_IMAGE_PREFIX)))


def release_images():
    """Table Images go with their volume: a deleted volume (or fluid domain mesh) that a
    save drops lets go of its Images, so they are not saved either; table Images carry no
    fake user (files saved before kept them with one, and so for ever)."""
    for owners in (bpy.data.volumes, bpy.data.meshes):
        for owner in owners:
            if owner.library is not None or owner.users > 0:
                continue
            piv = owner.piv
            for attribute in _IMAGE_POINTERS:
                if getattr(piv, attribute) is not None:
                    setattr(piv, attribute, None)
    for image in bpy.data.images:
        if image.library is None and image.use_fake_user and _is_table_image(image):
            image.use_fake_user = False


@bpy.app.handlers.persistent
def _before_save(*_args):
    release_images()


def register():
    bpy.app.handlers.save_pre.append(_before_save)


def unregister():
    if _before_save in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(_before_save)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The 3D viewport: a ``POST_VIEW`` draw handler drawing every visible volume over the scene,
and a depsgraph handler that redraws the viewport when a ramp changes and frees the GPU
resources of deleted volumes."""

import bpy
import gpu

from ..core.camera import Camera
from ..core.table_cache import baker
from .. import gpu_shaders
from ..blender import media_meshes, ramp, tables, volume_source
from . import resources, scene_draw

_draw_handle = None


def _scene_depth_texture(width, height):
    """A copy of the viewport depth buffer: volumes must stop at meshes, and a texture being
    rendered to cannot be sampled, so the depth is read back and uploaded."""
    framebuffer = gpu.state.active_framebuffer_get()
    depth = framebuffer.read_depth(0, 0, width, height)
    return gpu.types.GPUTexture((width, height), format="DEPTH_COMPONENT32F", data=depth)


def draw_viewport():
    context = bpy.context
    region, region_3d = context.region, context.region_data
    if region is None or region_3d is None or context.space_data.type != "VIEW_3D":
        return
    if not scene_draw.any_enabled():
        return
    draw_view(context.evaluated_depsgraph_get(), region_3d.view_matrix,
              region_3d.window_matrix, region.width, region.height, context.view_layer)


def draw_view(depsgraph, view_matrix, window_matrix, width, height, view_layer=None):
    """Draw the volumes over the bound framebuffer (colour + depth of the scene so far)."""
    camera = Camera(scene_draw.numpy_matrix(view_matrix), scene_draw.numpy_matrix(window_matrix),
                    width, height)
    depth = _scene_depth_texture(width, height)
    scene_draw.draw_volumes(depsgraph, camera, depth, view_layer=view_layer, interactive=True)
    if baker.busy() or scene_draw.FrameStats.provisional:
        watch_baker()


POLL_SECONDS = 0.05
_seen_finished = None


def _poll_baker():
    """Timer while the table baker works: redraw when a stack is done (it replaces the
    provisional table) and while progress changes (the statistics panel shows it)."""
    global _seen_finished
    busy = baker.busy()
    if baker.finished != _seen_finished or busy:
        _seen_finished = baker.finished
        tag_viewports_redraw()
    return POLL_SECONDS if busy else None


def watch_baker():
    if not bpy.app.timers.is_registered(_poll_baker):
        bpy.app.timers.register(_poll_baker, first_interval=POLL_SECONDS)


def stop_watching_baker():
    if bpy.app.timers.is_registered(_poll_baker):
        bpy.app.timers.unregister(_poll_baker)


def tag_viewports_redraw():
    window_manager = bpy.context.window_manager
    for window in (window_manager.windows if window_manager else ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def _ramp_owners(volume):
    """The datablocks whose update means the volume's ramp may have changed."""
    piv = volume.piv
    owners = [piv.ramp_tree, piv.emission_ramp_tree]
    if piv.ramp_source == "MATERIAL" and piv.ramp_material is not None:
        owners += [piv.ramp_material, piv.ramp_material.node_tree]
    return [owner for owner in owners if owner is not None]


@bpy.app.handlers.persistent
def on_depsgraph_update(_scene, depsgraph):
    updated = {update.id.original for update in depsgraph.updates
               if isinstance(update.id, (bpy.types.NodeTree, bpy.types.Material))}
    if updated:
        changed = [v for v in bpy.data.volumes if any(o in updated for o in _ramp_owners(v))]
        if changed:
            tag_viewports_redraw()
        for volume in changed:
            tables.ramp_changed(volume)
    # A copied Volume (Shift-D) gets its own ramps before names follow the objects.
    copied = tables.unshare_copies()
    # A rename shows up as an update of the renamed datablock (or object).
    owners = set(copied)
    for update in depsgraph.updates:
        block = update.id.original
        if isinstance(block, (bpy.types.Volume, bpy.types.Mesh)):
            owners.add(block)
        elif isinstance(block, bpy.types.Object):
            owner = volume_source.settings_owner(block)
            if owner is not None:
                owners.add(owner)
    tables.sync_names(owners)
    cached = resources.cache.keys()
    if cached:
        live = {block.name_full for block in (*bpy.data.volumes, *bpy.data.meshes)}
        if not cached <= live:
            scene_draw.forget_deleted(live)


def register():
    global _draw_handle
    _draw_handle = bpy.types.SpaceView3D.draw_handler_add(draw_viewport, (), "WINDOW",
                                                          "POST_VIEW")
    bpy.app.handlers.depsgraph_update_post.append(on_depsgraph_update)


def unregister():
    global _draw_handle
    if _draw_handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_draw_handle, "WINDOW")
        _draw_handle = None
    if on_depsgraph_update in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(on_depsgraph_update)
    tables.cancel_pending()
    stop_watching_baker()
    baker.stop()
    baker.cache.clear()
    baker.choices.clear()
    baker.forget()
    resources.cache.clear()
    volume_source.forget()
    media_meshes.forget()
    ramp.forget()
    gpu_shaders.clear_cache()

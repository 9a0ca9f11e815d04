# SPDX-License-Identifier: GPL-3.0-or-later
"""View3D > Sidebar > "Volumes": everything about the active volume, in the order an artist
works: source, transfer function, rendering, isosurfaces, lighting, tables, statistics."""

import bpy

from ..blender.materials import object_volume_material
from ..blender.ramp import RAMP_NODE, material_ramp_node
from ..blender.settings import InvalidSetting, check_settings
from ..blender.fluid_cache import fluid_modifier
from ..blender.volume_source import settings_owner


def _active_volume(context):
    """The settings owner of the active Volume object or fluid gas domain."""
    return settings_owner(context.active_object)


class VolumePanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Volumes"

    @classmethod
    def poll(cls, context):
        return _active_volume(context) is not None


class PIV_PT_volume(VolumePanel, bpy.types.Panel):
    bl_label = "Pre-Integrated Volume"

    @classmethod
    def poll(cls, context):
        return True   # says what to do when no volume is active

    def draw_header(self, context):
        volume = _active_volume(context)
        if volume is not None:
            self.layout.prop(volume.piv, "enabled", text="")

    def draw(self, context):
        layout = self.layout
        volume = _active_volume(context)
        if volume is None:
            layout.label(text="Select a volume object or a smoke/fire domain", icon="INFO")
            if hasattr(bpy.types, "PIV_OT_import_volume"):
                layout.operator("piv.import_volume", icon="IMPORT")
            return
        piv = volume.piv
        _draw_preset_row(layout, volume)
        layout.use_property_split = True
        layout.use_property_decorate = False
        column = layout.column()
        domain = fluid_modifier(context.active_object)
        if domain is not None:
            column.prop(domain.domain_settings, "cache_directory", text="Fluid Cache")
            column.prop(piv, "grid_name", text="Grid")
        else:
            column.prop(volume, "filepath", text="File")
            column.prop_search(piv, "grid_name", volume, "grids", text="Grid")
        row = column.row(align=True)
        row.prop(piv, "value_min", text="Range")
        row.prop(piv, "value_max", text="")
        row.operator("piv.range_read", text="", icon="FILE_REFRESH")
        if not piv.enabled or piv.ramp_tree is None:
            layout.operator("piv.volume_enable", icon="SHADING_RENDERED")
        elif domain is not None or piv.material_notes or object_volume_material(
                context.active_object) is not None:
            draw_material_look(layout.box(), context.active_object, piv)
        try:
            check_settings(volume, context.active_object.name)
        except InvalidSetting as error:   # a script set it: drawing and renders refuse it
            layout.label(text=f"Not drawn: {error}", icon="ERROR")


def draw_material_look(box, obj, piv):
    """Where a simulation's look comes from (its volume material, read by Use Pre-Integrated
    Display), the button that reads it again, and each input it cannot follow."""
    material = object_volume_material(obj)
    row = box.row(align=True)
    row.label(text=f"Look: {material.name if material else 'Quick Smoke defaults'}",
              icon="MATERIAL")
    row.operator("piv.material_read", text="Read Material", icon="FILE_REFRESH")
    notes = piv.material_notes.splitlines()
    if notes:
        box.label(text=f"Not followed ({len(notes)}):", icon="ERROR")
        for note in notes:
            box.label(text=note)


class PIV_PT_transfer_function(VolumePanel, bpy.types.Panel):
    bl_label = "Transfer Function"
    bl_parent_id = "PIV_PT_volume"

    def draw(self, context):
        layout = self.layout
        volume = _active_volume(context)
        piv = volume.piv
        layout.prop(piv, "ramp_source", expand=True)
        node = None
        if piv.ramp_source == "MATERIAL":
            layout.prop(piv, "ramp_material", text="")
            node = material_ramp_node(piv.ramp_material)
        elif piv.ramp_tree is not None:
            node = piv.ramp_tree.nodes.get(RAMP_NODE)
        if node is not None:
            layout.template_color_ramp(node, "color_ramp", expand=True)
        else:
            layout.operator("piv.volume_enable", text="Add Ramp", icon="ADD")
        layout.use_property_split = True
        layout.use_property_decorate = False
        column = layout.column()
        column.prop(piv, "extinction")
        column.prop(piv, "colour_model")
        column.prop(piv, "table_size")
        column.label(text=table_summary(volume))
        limited = ramp_summary(volume)
        if limited:
            column.label(text=limited, icon="INFO")
        column.prop(piv, "table_method")
        layout.operator("piv.material_create", icon="MATERIAL")
        draw_emission_field(layout.box(), piv)


def draw_emission_field(box, piv):
    """The second, emitting field (fire's flame): grid, range, strength and its ColorRamp.
    Only pre-integrated classification draws it."""
    box.label(text="Emission Field", icon="LIGHT_SUN")
    box.prop(piv, "emission_grid", text="Grid")
    if not piv.emission_grid:
        return
    if piv.classification != "PRE_INTEGRATED":
        box.label(text="Drawn with Pre-Integrated classification only", icon="INFO")
    row = box.row(align=True)
    row.prop(piv, "emission_value_min", text="Min")
    row.prop(piv, "emission_value_max", text="Max")
    box.prop(piv, "emission_strength", text="Strength")
    tree = piv.emission_ramp_tree
    node = tree.nodes.get(RAMP_NODE) if tree is not None else None
    if node is not None:
        box.template_color_ramp(node, "color_ramp", expand=True)


def ramp_summary(volume):
    """What the knot budget cost a curved ramp (core.colorramp, *Knot budget*), or "" when
    the ramp is within its tolerances."""
    from ..blender.ramp import volume_transfer_function
    try:
        tf = volume_transfer_function(volume)
    except ValueError:
        return ""   # the render and check_settings say why
    if not tf.knot_limited:
        return ""
    return (f"Ramp sampled at the {tf.knots.size - 1}-interval limit: colour within "
            f"{tf.sampling_error:.1e}, optical depth within {tf.optical_depth_error:.1e} "
            f"per unit")


def table_summary(volume):
    """What the drawn stack is: size, layers and measured error (core.table_plan)."""
    from ..renderer import resources
    textures = resources.cache.get(volume.name_full)
    choice = textures.table_choice if textures is not None else None
    if choice is None:
        return "Chosen when first drawn" if volume.piv.table_size == "AUTO" else ""
    text = (f"{choice.size}², {choice.count} layer{'s' if choice.count > 1 else ''}, "
            f"error {max(choice.size_error, choice.layer_error):.1e}")
    return text + (" (capped by bake time)" if choice.capped else "")


def _effect_timing(record):
    """How a generated effect plays over the timeline, in words."""
    import json
    from ..blender import presets
    scene = bpy.context.scene
    spec = json.loads(record)
    first, last = presets.effect_range(spec, scene)
    if presets.loop_frames(spec, scene):
        return f"Loops every {last - first + 1} frames from frame {first}"
    if presets.plays_once(spec):
        return f"Plays once, frames {first}–{last}"
    return "Plays on"


def _draw_preset_row(layout, volume):
    """Which preset the look came from (and whether it was edited since), the library menu,
    saving, preset files left out of the library, and for a generated effect its timeline
    bake and flipbook."""
    from ..blender.presets import is_modified, library
    piv = volume.piv
    row = layout.row(align=True)
    if piv.preset_id:
        text = f"Preset: {piv.preset_id}" + (" (modified)" if is_modified(volume) else "")
    else:
        text = "No preset"
    row.label(text=text, icon="PRESET")
    row.operator_menu_enum("piv.preset_apply", "preset", text="", icon="DOWNARROW_HLT")
    row.operator("piv.preset_save", text="", icon="ADD")
    row.menu("PIV_MT_presets", text="", icon="COLLAPSEMENU")
    _found, errors = library(__package__.rsplit(".", 1)[0])
    if errors:
        count = len(errors)
        layout.label(text=f"{count} preset file{'s' if count > 1 else ''} left out "
                          "(Presets menu)", icon="ERROR")
    if piv.effect_generator:
        layout.prop(piv, "effect_live")
        layout.label(text=_effect_timing(piv.effect_generator), icon="TIME")
        layout.operator("piv.effect_bake", icon="RENDER_ANIMATION")


class PIV_PT_flipbook(VolumePanel, bpy.types.Panel):
    """Render Flipbook's choices (``scene.piv_flipbook``) for the active effect: passes,
    layout, size, frames, motion convention; the job's progress while it runs."""
    bl_label = "Flipbook"
    bl_parent_id = "PIV_PT_volume"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.piv_flipbook
        column = layout.column(heading="Passes")
        for name in ("pass_colour", "pass_six_way", "pass_motion", "pass_emission",
                     "pass_depth"):
            column.prop(settings, name)
        column = layout.column()
        column.prop(settings, "frames")
        column.prop(settings, "frame_step")
        column.prop(settings, "tile_size")
        column.prop(settings, "columns")
        column.prop(settings, "power_of_two")
        column.prop(settings, "padding")
        column = layout.column()
        column.prop(settings, "file_format")
        column.prop(settings, "alpha")
        row = column.row()
        row.active = settings.file_format == "PNG" and settings.pass_colour
        row.prop(settings, "view_transform")
        row = column.row()
        row.active = settings.pass_motion
        row.prop(settings, "motion_convention")
        column.prop(settings, "filepath")
        if not settings.filepath and not bpy.data.filepath:
            column.label(text="Save the .blend or choose a file", icon="INFO")
        progress = context.window_manager.piv_flipbook_progress
        if progress >= 0.0:
            layout.progress(factor=progress, type="BAR",
                            text=f"Rendering flipbook {progress:.0%} (Esc cancels)")
        layout.operator("piv.flipbook_render", icon="IMAGE_DATA")


class PIV_PT_rendering(VolumePanel, bpy.types.Panel):
    bl_label = "Rendering"
    bl_parent_id = "PIV_PT_volume"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        from ..renderer.scene_draw import FrameStats
        volume = _active_volume(context)
        piv = volume.piv
        column = layout.column()
        column.prop(piv, "mode")
        column.prop(piv, "technique")
        if piv.technique == "RAYCAST":
            column.prop(context.scene, "piv_overlap")
        if volume.name in FrameStats.whole_object:
            column.label(text="Overlaps another volume but drawn whole: see Statistics",
                         icon="ERROR")
        elif piv.technique == "OBJECT_SLABS":
            column.label(text="Overlapping volumes are not interleaved with object slabs",
                         icon="INFO")
        column.prop(piv, "classification")
        column.prop(piv, "sampling_rate")
        column = column.column()
        column.active = piv.technique == "RAYCAST"
        column.prop(piv, "ray_samples")
        row = column.row()
        row.active = piv.ray_samples == "VOXEL_PLANES" and piv.classification == "PRE_INTEGRATED"
        row.prop(piv, "split_segments")
        row = column.row()
        row.active = piv.ray_samples == "RAY"
        row.prop(piv, "jitter")
        column = layout.column()
        row = column.row()
        row.active = piv.mode != "ISOSURFACES"
        row.prop(piv, "shading")


class PIV_UL_isosurfaces(bpy.types.UIList):
    def draw_item(self, _context, layout, _data, item, _icon, _active_data, _active_prop,
                  _index=0):
        row = layout.row(align=True)
        row.prop(item, "enabled", text="")
        inside = 0.0 <= item.value <= 1.0
        row.prop(item, "data_value", text="", icon="NONE" if inside else "ERROR")
        row.prop(item, "colour", text="")
        row.prop(item, "opacity", text="", slider=True)


class PIV_PT_isosurfaces(VolumePanel, bpy.types.Panel):
    bl_label = "Isosurfaces"
    bl_parent_id = "PIV_PT_volume"

    def draw(self, context):
        layout = self.layout
        piv = _active_volume(context).piv
        row = layout.row()
        row.template_list("PIV_UL_isosurfaces", "", piv, "isosurfaces", piv,
                          "active_isosurface", rows=3)
        buttons = row.column(align=True)
        buttons.operator("piv.isosurface_add", icon="ADD", text="")
        buttons.operator("piv.isosurface_remove", icon="REMOVE", text="")
        buttons.separator()
        buttons.operator("piv.isosurface_move", icon="TRIA_UP", text="").direction = "UP"
        buttons.operator("piv.isosurface_move", icon="TRIA_DOWN", text="").direction = "DOWN"
        if piv.isosurfaces and piv.mode == "DVR":
            layout.label(text="Set Mode to Isosurfaces or Mixed to see them", icon="INFO")


class PIV_PT_lighting(VolumePanel, bpy.types.Panel):
    bl_label = "Lighting"
    bl_parent_id = "PIV_PT_volume"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        piv = _active_volume(context).piv
        layout.active = (piv.shading and not piv.scattering) or piv.mode != "DVR"
        column = layout.column()
        if piv.scattering and piv.mode == "DVR":
            column.label(text="Scattering lights this volume (see Scattering)", icon="INFO")
        column.prop(piv, "ambient")
        column.prop(piv, "diffuse")
        column.prop(piv, "specular")
        column.prop(piv, "shininess")
        column.prop(piv, "light_source")
        if piv.light_source == "OBJECT":
            column.prop(piv, "light_object")
        column.prop(piv, "two_sided")


class PIV_PT_scattering(VolumePanel, bpy.types.Panel):
    """Lit media: the volume scatters the scene's lights, self-shadowed."""
    bl_label = "Scattering"
    bl_parent_id = "PIV_PT_volume"
    bl_options = {"DEFAULT_CLOSED"}

    def draw_header(self, context):
        self.layout.prop(_active_volume(context).piv, "scattering", text="")

    def draw(self, context):
        from ..core.scattering import LIGHT_KINDS, MAX_LIGHTS
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        piv = _active_volume(context).piv
        layout.active = piv.scattering
        column = layout.column()
        column.prop(piv, "albedo_source")
        row = column.row()
        row.active = piv.albedo_source == "COLOUR"
        row.prop(piv, "albedo")
        column.prop(piv, "anisotropy")
        column.prop(piv, "colour_grid")
        column.prop(piv, "world_ambient")
        if piv.mode != "DVR":
            column.label(text="Scattering lights Direct Volume Rendering only", icon="INFO")
        lights = [o for o in context.scene.objects
                  if o.type == "LIGHT" and o.data.type in LIGHT_KINDS
                  and o.visible_get()]
        text = f"{min(len(lights), MAX_LIGHTS)} scene light(s) reach it"
        if len(lights) > MAX_LIGHTS:
            text += f" (the first {MAX_LIGHTS} by name; {len(lights) - MAX_LIGHTS} left out)"
        column.label(text=text, icon="LIGHT")


class PIV_PT_tables(VolumePanel, bpy.types.Panel):
    bl_label = "Tables & Statistics"
    bl_parent_id = "PIV_PT_volume"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        from ..renderer.engine import LastRender
        from ..renderer.scene_draw import FrameStats
        layout = self.layout
        volume = _active_volume(context)
        row = layout.row(align=True)
        row.operator("piv.table_bake", icon="IMAGE_DATA")
        row.operator("piv.table_export", icon="EXPORT")
        column = layout.column(align=True)
        column.label(text=f"Bake operator: {volume.piv.last_bake_ms:.1f} ms")
        method = FrameStats.table_method.lower() or "none yet"
        column.label(text=f"Drawn table: {method}, {FrameStats.table_bake_ms:.1f} ms")
        if FrameStats.bake_progress is not None:
            column.progress(factor=FrameStats.bake_progress, type="BAR",
                            text=f"Baking exact table {FrameStats.bake_progress:.0%}")
        column.label(text=f"Last render frame: {LastRender.frame_ms:.1f} ms")
        column.label(text=f"GPU memory: {FrameStats.gpu_bytes / 2 ** 20:.2f} MiB "
                          f"for {FrameStats.volumes} volume(s)")
        for warning in FrameStats.warnings:
            column.label(text=warning, icon="ERROR")
        layout.operator("piv.volume_files_clean", icon="TRASH")


classes = (PIV_UL_isosurfaces, PIV_PT_volume, PIV_PT_transfer_function, PIV_PT_rendering,
           PIV_PT_isosurfaces, PIV_PT_lighting, PIV_PT_scattering, PIV_PT_tables,
           PIV_PT_flipbook)

register, unregister = bpy.utils.register_classes_factory(classes)

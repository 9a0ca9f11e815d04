# SPDX-License-Identifier: GPL-3.0-or-later
"""Effects-library operators: add an effect, apply / save a preset, bake an effect over the
timeline, render a flipbook, open the user presets folder; and the Add > Volume menu of the
library with thumbnails (docs/design.md §11)."""

import os

import bpy
import bpy.utils.previews
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..blender import presets
from ..core.preset_files import thumbnail_file_problem
from .volume_ops import VolumeOperator, active_volume

_previews = None
# What a preset operator reports instead of a traceback: the api raises ValueError naming
# the file, the key or the object; OSError and RuntimeError come from the disk and Blender.
FAILURES = (ValueError, OSError, RuntimeError)


def _package():
    return __package__.rsplit(".", 1)[0]


def preset_items(_self=None, _context=None):
    """(id, name, description, icon id, index) of every preset, thumbnails as icons."""
    global _items
    found, _errors = presets.library(_package())
    rows = sorted(found.items(), key=lambda item: (item[1][0]["category"], item[1][0]["name"]))
    _items = []
    for index, (pid, (preset, path, source)) in enumerate(rows):
        icon = 0
        thumbnail = path.with_suffix(".png")
        if _previews is not None and pid not in _previews and thumbnail.exists() and \
                thumbnail_file_problem(thumbnail) is not None:
            thumbnail = None            # not a small PNG: no icon rather than a huge image
        if _previews is not None and thumbnail is not None and thumbnail.exists():
            if pid not in _previews:
                _previews.load(pid, str(thumbnail), "IMAGE")
            icon = _previews[pid].icon_id
        label = preset["name"] + (" (user)" if source == "user" else "")
        _items.append((pid, label, f"{preset['category']}: {preset['description']}", icon,
                       index))
    return _items


_items = []


class PIV_OT_effect_add(bpy.types.Operator):
    """Add a procedural volumetric effect from the library at the 3D cursor"""
    bl_idname = "piv.effect_add"
    bl_label = "Pre-Integrated Effect"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "preset"

    preset: EnumProperty(name="Effect", items=preset_items)
    resolution: EnumProperty(name="Resolution", default="medium",
                             items=(("low", "Low (32³)", ""), ("medium", "Medium (64³)", ""),
                                    ("high", "High (128³)", "")))
    seed: IntProperty(name="Seed", default=0, min=0)

    def execute(self, context):
        from .. import api
        try:
            obj = api.add_effect(self.preset, resolution=self.resolution, seed=self.seed)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {"FINISHED"}

    def invoke(self, context, _event):
        context.window_manager.invoke_search_popup(self)
        return {"RUNNING_MODAL"}


class PIV_OT_preset_apply(VolumeOperator, bpy.types.Operator):
    """Give the active volume the look of a preset (its grids stay; the emission range is
    read from its data)"""
    bl_idname = "piv.preset_apply"
    bl_label = "Apply Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", items=preset_items)

    def execute(self, context):
        from .. import api
        obj, _volume = active_volume(context)
        try:
            api.apply_preset(obj, self.preset)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return {"FINISHED"}


class PIV_OT_preset_save(VolumeOperator, bpy.types.Operator):
    """Save the active volume's look as a user preset (kept across extension updates; an
    uninstall removes it: export a pack to keep it)"""
    bl_idname = "piv.preset_save"
    bl_label = "Save Preset"

    name: StringProperty(name="Name", default="My Effect")
    category: EnumProperty(name="Category", default="Smoke",
                           items=[(c, c, "") for c in ("Fire", "Smoke", "Atmosphere", "Magic")])
    overwrite: BoolProperty(name="Replace", default=False, options={"SKIP_SAVE"},
                            description="Replace the user preset of this name (it is lost)")

    def invoke(self, context, _event):
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, _context):
        layout = self.layout
        layout.prop(self, "name")
        layout.prop(self, "category")
        found, _errors = presets.library(_package())
        existing = presets.user_preset_named(found, self.name)
        if existing is not None:
            layout.label(text=f"A user preset {self.name!r} exists: Replace overwrites it",
                         icon="ERROR")
            layout.prop(self, "overwrite")

    def execute(self, context):
        from .. import api
        obj, _volume = active_volume(context)
        try:
            path = api.save_preset(obj, self.name, self.category, overwrite=self.overwrite)
        except FAILURES as error:
            message = str(error).replace("pass overwrite=True", "tick Replace")
            self.report({"ERROR"}, message)
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved {path}")
        return {"FINISHED"}


class PIV_OT_effect_bake(VolumeOperator, bpy.types.Operator):
    """Write the active effect's frames as a VDB sequence next to the .blend, so it plays on
    the timeline and renders as an animation: one loop of a looping effect (repeated
    seamlessly), a one-shot's whole life, or else the scene's range"""
    bl_idname = "piv.effect_bake"
    bl_label = "Bake Effect Animation"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return (obj is not None and obj.type == "VOLUME"
                and bool(obj.data.piv.effect_generator))

    def execute(self, context):
        from .. import api
        obj, _volume = active_volume(context)
        window_manager = context.window_manager
        window_manager.progress_begin(0, 1)
        try:
            first = api.bake_effect(obj)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            window_manager.progress_end()
        volume = obj.data
        self.report({"INFO"}, f"Baked frames {volume.frame_start}–"
                              f"{volume.frame_start + volume.frame_duration - 1} "
                              f"({'looping' if volume.sequence_mode == 'REPEAT' else 'once'}) "
                              f"from {os.path.basename(first)}")
        return {"FINISHED"}


# (steps, window manager, timer) of the Render Flipbook job running, so unregistering the
# add-on mid-job stops it and puts the scene back
_running_job = []


def flipbook_request(context, overwrite=False):
    """(the effect, the checked ``blender.flipbook.Request``) of Render Flipbook: the active
    volume (None: every volume) with the scene's Flipbook settings."""
    from ..blender import flipbook
    from ..blender.volume_source import settings_owner
    scene, settings = context.scene, context.scene.piv_flipbook
    obj = context.active_object
    if obj is None or settings_owner(obj) is None:
        obj = None
    frames = None
    if settings.frames == "SCENE":
        frames = list(range(scene.frame_start, scene.frame_end + 1, settings.frame_step))
    passes = tuple(name for name in flipbook.PASSES if getattr(settings, "pass_" + name))
    request = flipbook.plan(
        scene, obj, frames=frames, columns=settings.columns or None,
        filepath=settings.filepath or None, file_format=settings.file_format, passes=passes,
        alpha=settings.alpha, motion_convention=settings.motion_convention,
        frame_step=settings.frame_step,
        view_transform=None if settings.view_transform == "SCENE" else settings.view_transform,
        power_of_two=settings.power_of_two, padding=settings.padding,
        tile=int(settings.tile_size), overwrite=overwrite)
    return obj, request


def flipbook_existing(context):
    """The files Render Flipbook would replace (asked about before it starts)."""
    _obj, request = flipbook_request(context, overwrite=True)
    paths = [p for files in request.files.values() for p in files] + [request.sidecar]
    return [p for p in paths if os.path.lexists(p)]


class PIV_OT_flipbook_render(bpy.types.Operator):
    """Render the active effect's frames with the Pre-Integrated Volumes engine into sprite
    sheets of the chosen passes (colour, six-way lightmaps, motion vectors, emission,
    depth) and a JSON sidecar, for game engines. Runs as a job: progress shows, Esc cancels
    (nothing is written until every frame is rendered)"""
    bl_idname = "piv.flipbook_render"
    bl_label = "Render Flipbook"

    replace: BoolProperty(name="Replace Existing Files", default=False, options={"SKIP_SAVE"},
                          description="Replace the flipbook's files that exist already")

    running = False       # one flipbook at a time

    @classmethod
    def poll(cls, context):
        return not cls.running and context.scene.camera is not None

    def invoke(self, context, _event):
        try:
            self._existing = flipbook_existing(context)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        if self._existing and not self.replace:
            return context.window_manager.invoke_props_dialog(self, width=420)
        return self.execute(context)

    def draw(self, _context):
        existing = getattr(self, "_existing", [])
        layout = self.layout
        layout.label(text=f"{len(existing)} of the flipbook's files exist, e.g. "
                          f"{os.path.basename(existing[0]) if existing else ''}", icon="ERROR")
        layout.prop(self, "replace")

    def execute(self, context):
        from ..blender.flipbook import Flipbook
        try:
            obj, request = flipbook_request(context, overwrite=self.replace)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self._book = Flipbook(context.scene, obj, request)
        self._steps = self._book.steps()
        if context.window is None or bpy.app.background:    # a script or a farm: at once
            try:
                for _progress in self._steps:
                    pass
                return self._finish(self._book.write())
            except FAILURES as error:
                self.report({"ERROR"}, str(error))
                return {"CANCELLED"}
        manager = context.window_manager
        self._timer = manager.event_timer_add(0.01, window=context.window)
        manager.modal_handler_add(self)
        manager.progress_begin(0, 1)
        manager.piv_flipbook_progress = 0.0
        type(self).running = True
        _running_job[:] = [(self._steps, manager, self._timer)]
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._steps.close()          # puts the scene back; nothing was written
            self._end(context)
            self.report({"WARNING"}, "Flipbook cancelled: nothing written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"RUNNING_MODAL"}     # the scene is being rendered: hold other input
        try:
            done, total = next(self._steps)
        except StopIteration:
            try:
                return self._finish(self._book.write())
            except FAILURES as error:
                self.report({"ERROR"}, str(error))
                return {"CANCELLED"}
            finally:
                self._end(context)
        except FAILURES as error:        # the job has already put the scene back
            self._end(context)
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        manager = context.window_manager
        manager.progress_update(done / total)
        manager.piv_flipbook_progress = done / total
        for area in context.screen.areas if context.screen else ():
            if area.type == "PROPERTIES" or area.type == "VIEW_3D":
                area.tag_redraw()
        return {"RUNNING_MODAL"}

    def _end(self, context):
        manager = context.window_manager
        manager.event_timer_remove(self._timer)
        manager.progress_end()
        manager.piv_flipbook_progress = -1.0
        type(self).running = False
        _running_job.clear()

    def _finish(self, sidecar):
        request = self._book.request
        self.report({"INFO"}, f"Wrote a {sidecar['rows']}×{sidecar['columns']} flipbook of "
                              f"{len(request.frames)} frames ({', '.join(request.passes)}) to "
                              f"{os.path.dirname(request.filepath)}")
        return {"FINISHED"}


class PIV_OT_presets_folder_open(bpy.types.Operator):
    """Open the folder of user presets (kept when the extension is updated, deleted when it
    is uninstalled)"""
    bl_idname = "piv.presets_folder_open"
    bl_label = "Open Presets Folder"

    def execute(self, _context):
        path = presets.user_directory(_package(), create=True)
        bpy.ops.wm.path_open(filepath=str(path))
        return {"FINISHED"}


def user_preset_items(_self=None, _context=None):
    """The user presets only (what remove and rename change)."""
    global _user_items
    _user_items = [item for item in preset_items() if item[1].endswith(" (user)")] or [
        ("", "No user presets", "Save a look as a preset first", 0, 0)]
    return _user_items


_user_items = []


class PIV_OT_preset_remove(bpy.types.Operator):
    """Delete a user preset (factory presets stay)"""
    bl_idname = "piv.preset_remove"
    bl_label = "Remove Preset"

    preset: EnumProperty(name="Preset", items=user_preset_items)

    def invoke(self, context, _event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, _context):
        from .. import api
        try:
            api.remove_preset(self.preset)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return {"FINISHED"}


class PIV_OT_preset_rename(bpy.types.Operator):
    """Give a user preset a new name"""
    bl_idname = "piv.preset_rename"
    bl_label = "Rename Preset"

    preset: EnumProperty(name="Preset", items=user_preset_items)
    name: StringProperty(name="New Name", default="")

    def invoke(self, context, _event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, _context):
        from .. import api
        try:
            api.rename_preset(self.preset, self.name)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return {"FINISHED"}


class PIV_OT_presets_export(bpy.types.Operator, ExportHelper):
    """Write the user presets as a preset pack (.zip) to share, or to keep before an
    uninstall (which removes the extension's user folder)"""
    bl_idname = "piv.presets_export"
    bl_label = "Export Preset Pack"
    filename_ext = ".zip"
    filter_glob: StringProperty(default="*.zip", options={"HIDDEN"})

    def execute(self, _context):
        from .. import api
        try:   # the file browser showed that the file exists (ExportHelper.check_existing)
            ids = api.export_presets(self.filepath, overwrite=True)
        except FAILURES as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Wrote {len(ids)} preset(s) to {self.filepath}")
        return {"FINISHED"}


class PIV_OT_presets_import(bpy.types.Operator, ImportHelper):
    """Add the presets of a preset pack (.zip) to the user presets: all of them or, when one
    does not validate or would replace one of yours, none"""
    bl_idname = "piv.presets_import"
    bl_label = "Import Preset Pack"
    filename_ext = ".zip"
    filter_glob: StringProperty(default="*.zip", options={"HIDDEN"})
    overwrite: BoolProperty(name="Replace My Presets", default=False, options={"SKIP_SAVE"},
                            description="Replace your user presets of the same id with the "
                                        "pack's (factory presets are never replaced)")

    def execute(self, _context):
        from .. import api
        try:
            ids = api.import_presets(self.filepath, overwrite=self.overwrite)
        except FAILURES as error:
            self.report({"ERROR"}, str(error).replace("overwrite=True (Replace)",
                                                      "Replace My Presets"))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Added {len(ids)} preset(s)")
        return {"FINISHED"}


MENU_ERRORS = 12          # left-out files the menu names (the rest: api.preset_errors())


def error_line(error, limit=110):
    """One line for a left-out preset file: its name and why."""
    path = getattr(error, "path", None)
    text = str(error)
    if path:
        text = f"{os.path.basename(str(path))}{text[len(str(path)):]}" \
            if text.startswith(str(path)) else text
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


class PIV_MT_presets(bpy.types.Menu):
    """The library's housekeeping: packs, rename, remove, the folder, and the preset files
    that were left out (and why)."""
    bl_idname = "PIV_MT_presets"
    bl_label = "Presets"

    def draw(self, _context):
        layout = self.layout
        layout.operator("piv.presets_import", icon="IMPORT")
        layout.operator("piv.presets_export", icon="EXPORT")
        layout.operator("piv.preset_rename", icon="GREASEPENCIL")
        layout.operator("piv.preset_remove", icon="TRASH")
        layout.operator("piv.presets_folder_open", icon="FILE_FOLDER")
        _found, errors = presets.library(_package())
        if errors:
            layout.separator()
            layout.label(text=f"Left out ({len(errors)}):", icon="ERROR")
            for error in errors[:MENU_ERRORS]:
                layout.label(text=error_line(error))
            if len(errors) > MENU_ERRORS:
                layout.label(text=f"… and {len(errors) - MENU_ERRORS} more "
                                  "(api.preset_errors())")


def add_menu(self, _context):
    self.layout.operator_menu_enum(PIV_OT_effect_add.bl_idname, "preset",
                                   text="Pre-Integrated Effect", icon="OUTLINER_OB_VOLUME")


classes = (PIV_OT_effect_add, PIV_OT_preset_apply, PIV_OT_preset_save, PIV_OT_effect_bake,
           PIV_OT_flipbook_render, PIV_OT_presets_folder_open, PIV_OT_preset_remove,
           PIV_OT_preset_rename, PIV_OT_presets_export, PIV_OT_presets_import, PIV_MT_presets)


def register():
    global _previews
    _previews = bpy.utils.previews.new()
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_volume_add.append(add_menu)


def unregister():
    global _previews
    for steps, manager, timer in _running_job:
        steps.close()
        manager.event_timer_remove(timer)
        manager.progress_end()
    _running_job.clear()
    PIV_OT_flipbook_render.running = False
    bpy.types.VIEW3D_MT_volume_add.remove(add_menu)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    if _previews is not None:
        bpy.utils.previews.remove(_previews)
        _previews = None

# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators on the files volumes play: Remove Unused Volume Files (moves, never deletes)
and Pack Volumes for Farm (docs/design.md §6). Thin wrappers over blender.volume_files and
blender.farm_pack."""

import os

import bpy
from bpy.props import StringProperty

from ..blender import farm_pack, volume_files
from ..core.file_sequence import frame_parts

# The confirmation shows at most this many lines of files.
LISTED_LINES = 12


def _grouped(names):
    """File names with each numbered run shown once: ``smoke_0001…0005.vdb (5 files)``."""
    runs = {}
    for name in sorted(names):
        parts = frame_parts(name)
        key = (parts[1], len(parts[2]), parts[3], parts[4].lower()) if parts else (name,)
        runs.setdefault(key, []).append(name)
    lines = []
    for members in runs.values():
        if len(members) == 1:
            lines.append(members[0])
        else:
            last = frame_parts(members[-1])
            lines.append(f"{members[0][:-len(last[4]) - len(last[3])]}…{last[2]}{last[3]}"
                         f"{last[4]} ({len(members)} files)")
    return lines


def confirmation_lines(unused=None):
    """What the confirmation of Remove Unused says: the files (sequences on one line), where
    they go, and what is kept and why."""
    unused = unused or volume_files.unused_files()
    lines = _grouped(os.path.basename(p) for p in unused.files)
    if len(lines) > LISTED_LINES:
        lines = lines[:LISTED_LINES - 1] + [f"… and {len(lines) - LISTED_LINES + 1} more"]
    lines.append(f"They move to //{volume_files.FOLDER}/{volume_files.REMOVED}/<date_time>/: "
                 "move them back to restore; Ctrl-Z brings them back too.")
    if unused.other_blends:
        users = sorted({b for blends in unused.other_blends.values() for b in blends})
        lines.append(f"Kept: {len(unused.other_blends)} file(s) that {', '.join(users)} "
                     "play.")
    if unused.not_owned:
        lines.append(f"Kept: {len(unused.not_owned)} file(s) the extension did not write "
                     "for this .blend.")
    for name in unused.unreadable:
        lines.append(f"Could not read {name}: the files it plays may be among these.")
    return lines


class PIV_OT_volume_files_clean(bpy.types.Operator):
    """Move the VDB files the extension wrote for this .blend in //piv_volumes that no
    volume here and no other .blend in this folder plays into //piv_volumes/removed/
    (nothing is deleted; Ctrl-Z and reopening a file that plays them bring them back)"""
    bl_idname = "piv.volume_files_clean"
    bl_label = "Remove Unused Volume Files"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return bool(bpy.data.filepath)

    def invoke(self, context, event):
        unused = volume_files.unused_files()
        if not unused.files:
            kept = [line for line in confirmation_lines(unused)
                    if line.startswith(("Kept", "Could not"))]
            self.report({"INFO"}, " ".join(["No unused volume files."] + kept))
            return {"CANCELLED"}
        self._lines = confirmation_lines(unused)
        return context.window_manager.invoke_props_dialog(
            self, width=520, title=f"Move {len(unused.files)} unused volume file(s)?",
            confirm_text="Move to removed/")

    def draw(self, _context):
        column = self.layout.column(align=True)
        for line in getattr(self, "_lines", None) or confirmation_lines():
            column.label(text=line)

    def execute(self, context):
        unused = volume_files.unused_files()
        try:
            target, moved, failed = volume_files.remove_unused(unused.files)
        except OSError as error:       # the removed/ folder cannot be made: nothing moved
            self.report({"ERROR"}, f"Could not make a folder in {volume_files.removed_root()}: "
                                   f"{error.strerror or error}; nothing was moved")
            return {"CANCELLED"}
        if failed:
            self.report({"ERROR"}, "Could not move " + ", ".join(failed))
        if not moved:
            self.report({"INFO"}, "No unused volume files")
            return {"CANCELLED"} if not failed else {"FINISHED"}
        self.report({"INFO"}, f"Moved {len(moved)} unused volume file(s) to "
                              f"{bpy.path.relpath(target)} (move them back to restore)")
        return {"FINISHED"}


class PIV_OT_pack_for_farm(bpy.types.Operator):
    """Copy this .blend and every file its volumes play (VDB sequences whole, fluid caches)
    into an empty folder, with relative paths: the folder renders on a farm as it is.
    Blender Asset Tracer packs only the first file of each VDB sequence"""
    bl_idname = "piv.pack_for_farm"
    bl_label = "Pack Volumes for Farm"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH",
                              description="An empty (or new) folder for the packed copy")
    filter_folder: bpy.props.BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})

    @classmethod
    def poll(cls, context):
        return bool(bpy.data.filepath)

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            packed = farm_pack.pack(self.directory,
                                    progress=lambda f: wm.progress_update(int(100 * f)))
        except (ValueError, OSError) as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        for warning in packed["warnings"]:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"Packed {packed['blend']} with {len(packed['files'])} "
                              "volume file(s)")
        return {"FINISHED"}


def menu_func_external_data(self, _context):
    self.layout.separator()
    self.layout.operator(PIV_OT_pack_for_farm.bl_idname, icon="PACKAGE")


classes = (PIV_OT_volume_files_clean, PIV_OT_pack_for_farm)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_external_data.append(menu_func_external_data)


def unregister():
    bpy.types.TOPBAR_MT_file_external_data.remove(menu_func_external_data)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators on the active volume: enable pre-integrated display, isosurface list, Cycles
material, table bake into Images and EXR export. Thin wrappers over api/core."""

import os

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..blender.ramp import ensure_ramp_node
from ..blender.tables import bake_emission_table, bake_tables, store_tables
from ..blender import grid_choice, look, materials, volume_source


def active_volume(context):
    """(object, settings owner) of the active Volume object or fluid gas domain."""
    obj = context.active_object
    owner = volume_source.settings_owner(obj)
    if owner is None:
        return None, None
    return obj, owner


class VolumeOperator:
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return active_volume(context)[1] is not None


class PIV_OT_volume_enable(VolumeOperator, bpy.types.Operator):
    """Display this volume (for example a baked smoke or fire simulation) with pre-integrated
    rendering: picks a grid, maps its value range to the ramp and gives it a ramp; a
    simulation gets the look of its own volume material (Quick Smoke's without one)"""
    bl_idname = "piv.volume_enable"
    bl_label = "Use Pre-Integrated Display"

    def execute(self, context):
        obj, volume = active_volume(context)
        try:
            grid_name, value_range, files = grid_choice.choose(obj, volume.piv.grid_name)
            piv = volume.piv
            with grid_choice.quiet():
                piv.grid_name = grid_name
            piv.value_min, piv.value_max = value_range
            ensure_ramp_node(volume)
            summary = look.apply_look(obj, volume, files, grid_name, value_range)
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        piv.enabled = True
        frames = f" over {len(files)} frames" if len(files) > 1 else ""
        self.report({"INFO"}, f"{obj.name}: grid {piv.grid_name!r}, range "
                              f"{piv.value_min:.4g} … {piv.value_max:.4g}{frames}"
                              + (f"; {summary}" if summary else ""))
        return {"FINISHED"}


class PIV_OT_material_read(VolumeOperator, bpy.types.Operator):
    """Read the object's volume material again (Density, Color, Absorption Color,
    Anisotropy, the blackbody fire, Color Attribute) into the simulation's look; the
    panel lists what cannot be followed"""
    bl_idname = "piv.material_read"
    bl_label = "Read Material"

    @classmethod
    def poll(cls, context):
        obj, volume = active_volume(context)
        return volume is not None and volume.piv.enabled

    def execute(self, context):
        obj, volume = active_volume(context)
        piv = volume.piv
        try:
            files = grid_choice.animation_files(obj)
            if not files:
                raise ValueError(f"{obj.name}: no volume data found to read the look for")
            summary = look.apply_look(obj, volume, files, piv.grid_name,
                                      (piv.value_min, piv.value_max))
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        if not summary:
            self.report({"WARNING"}, f"{obj.name}: not a simulation; its look is its ramp")
            return {"CANCELLED"}
        self.report({"INFO"}, f"{obj.name}: {summary}")
        return {"FINISHED"}


class PIV_OT_range_read(VolumeOperator, bpy.types.Operator):
    """Read the data range of the chosen grid again (over every frame of a sequence or
    fluid cache) and map it to the ramp"""
    bl_idname = "piv.range_read"
    bl_label = "Read Data Range"

    def execute(self, context):
        obj, volume = active_volume(context)
        try:
            lo, hi = grid_choice.read_range(obj, volume.piv.grid_name)
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        volume.piv.value_min, volume.piv.value_max = lo, hi
        self.report({"INFO"}, f"{volume.name}: range {lo:.4g} … {hi:.4g}")
        return {"FINISHED"}


class PIV_OT_isosurface_add(VolumeOperator, bpy.types.Operator):
    """Add an isosurface at the middle of the scalar range"""
    bl_idname = "piv.isosurface_add"
    bl_label = "Add Isosurface"

    def execute(self, context):
        piv = active_volume(context)[1].piv
        iso = piv.isosurfaces.add()
        iso.value = 0.5
        piv.active_isosurface = len(piv.isosurfaces) - 1
        if piv.mode == "DVR":
            piv.mode = "MIXED"
        return {"FINISHED"}


class PIV_OT_isosurface_remove(VolumeOperator, bpy.types.Operator):
    """Remove the selected isosurface"""
    bl_idname = "piv.isosurface_remove"
    bl_label = "Remove Isosurface"

    @classmethod
    def poll(cls, context):
        volume = active_volume(context)[1]
        return volume is not None and len(volume.piv.isosurfaces) > 0

    def execute(self, context):
        piv = active_volume(context)[1].piv
        index = min(piv.active_isosurface, len(piv.isosurfaces) - 1)
        piv.isosurfaces.remove(index)
        piv.active_isosurface = max(0, min(index, len(piv.isosurfaces) - 1))
        return {"FINISHED"}


class PIV_OT_isosurface_move(VolumeOperator, bpy.types.Operator):
    """Move the selected isosurface up or down the list"""
    bl_idname = "piv.isosurface_move"
    bl_label = "Move Isosurface"

    direction: EnumProperty(items=(("UP", "Up", ""), ("DOWN", "Down", "")))

    def execute(self, context):
        piv = active_volume(context)[1].piv
        index = piv.active_isosurface
        target = index - 1 if self.direction == "UP" else index + 1
        if not 0 <= index < len(piv.isosurfaces) or not 0 <= target < len(piv.isosurfaces):
            return {"CANCELLED"}
        piv.isosurfaces.move(index, target)
        piv.active_isosurface = target
        return {"FINISHED"}


class PIV_OT_table_bake(VolumeOperator, bpy.types.Operator):
    """Bake the pre-integration table (and the isosurface and emission field tables, when
    used) into float Images packed with the .blend (Image Editor: front scalar up, back
    across)"""
    bl_idname = "piv.table_bake"
    bl_label = "Bake Table"

    def execute(self, context):
        obj, volume = active_volume(context)
        window_manager = context.window_manager
        window_manager.progress_begin(0, 2)
        try:
            table, _iso, length, elapsed, _tf = store_tables(obj)
            window_manager.progress_update(1)
        except (ValueError, MemoryError) as error:
            self.report({"ERROR"}, f"{volume.name}: table bake failed: {error}")
            return {"CANCELLED"}
        finally:
            window_manager.progress_end()
        self.report({"INFO"}, f"Baked {table.shape[0]}² {volume.piv.table_method.lower()} table "
                              f"(segment {length:.4g}) in {elapsed:.0f} ms")
        return {"FINISHED"}


class PIV_OT_table_export(VolumeOperator, ExportHelper, bpy.types.Operator):
    """Write the pre-integration table (and the isosurface and emission field tables, when
    used) as EXR lookup textures with their metadata, for game-engine shaders"""
    bl_idname = "piv.table_export"
    bl_label = "Export Table (EXR)"
    bl_options = {"REGISTER"}

    filename_ext = ".exr"
    filter_glob: StringProperty(default="*.exr", options={"HIDDEN"})
    half: BoolProperty(name="Half Float", default=False,
                       description="16-bit channels (smaller files; float32 keeps faint "
                                   "volumes exact)")

    def execute(self, context):
        from ..core.exr import write_table_exr
        obj, volume = active_volume(context)
        try:
            table, iso, length, _elapsed, tf = bake_tables(obj)
            common = dict(segment_length=length, colour_model=tf.colour_model,
                          tf_digest=tf.digest(), half=self.half)
            write_table_exr(self.filepath, table, method=volume.piv.table_method.lower(),
                            **common)
            written = [self.filepath]
            if iso is not None:
                iso_path = os.path.splitext(self.filepath)[0] + "_iso.exr"
                write_table_exr(iso_path, iso.colour_opacity, method="isosurface",
                                extra={"piv_content": "first isosurface: straight RGB, "
                                                      "opacity"}, **common)
                written.append(iso_path)
            emission = bake_emission_table(obj)
            if emission is not None:
                emission_table, emission_length, emission_tf = emission
                emission_path = os.path.splitext(self.filepath)[0] + "_emission.exr"
                write_table_exr(emission_path, emission_table,
                                method=volume.piv.table_method.lower(),
                                segment_length=emission_length,
                                colour_model=emission_tf.colour_model,
                                tf_digest=emission_tf.digest(), half=self.half,
                                extra={"piv_content": "emission field: a pure emitter, "
                                                      f"grid {volume.piv.emission_grid}"})
                written.append(emission_path)
        except (OSError, ValueError, RuntimeError) as error:  # OpenEXR raises RuntimeError
            self.report({"ERROR"}, f"Export to {self.filepath} failed: {error}")
            return {"CANCELLED"}
        self.report({"INFO"}, "Wrote " + ", ".join(written))
        return {"FINISHED"}


class PIV_OT_material_create(VolumeOperator, bpy.types.Operator):
    """Create a Cycles/EEVEE material driven by this volume's ramp, data range and
    extinction (emission + absorption, or scattering when the volume scatters, plus its
    emission field), and make its ColorRamp the volume's transfer function so the viewport
    and the material share one ramp. The object's own materials are kept: the new one is
    added beside them"""
    bl_idname = "piv.material_create"
    bl_label = "Create Matching Material"

    def execute(self, context):
        obj, volume = active_volume(context)
        material = materials.build_matching_material(volume)
        where = materials.attach_matching_material(obj, material)
        volume.piv.ramp_source = "MATERIAL"
        volume.piv.ramp_material = material
        self.report({"INFO"}, f"Material {material.name!r} shares the volume's ramp; it {where}")
        return {"FINISHED"}


classes = (PIV_OT_volume_enable, PIV_OT_range_read, PIV_OT_isosurface_add, PIV_OT_isosurface_remove,
           PIV_OT_isosurface_move, PIV_OT_table_bake, PIV_OT_table_export,
           PIV_OT_material_create, PIV_OT_material_read)

register, unregister = bpy.utils.register_classes_factory(classes)

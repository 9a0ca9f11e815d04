# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators on the active volume: enable pre-integrated display, isosurface list, Cycles
material, table bake into Images and EXR export. Thin wrappers over api/core."""

import os

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..blender.ramp import RAMP_NODE, ensure_ramp_node, set_ramp_stops, volume_ramp
from ..blender.tables import bake_emission_table, bake_tables, store_tables
from ..blender import grid_choice, volume_files, volume_source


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
    rendering: picks a grid, maps its value range to the ramp and gives it a ramp"""
    bl_idname = "piv.volume_enable"
    bl_label = "Use Pre-Integrated Display"

    def execute(self, context):
        obj, volume = active_volume(context)
        try:
            grid_name, value_range, files = grid_choice.choose(obj, volume.piv.grid_name)
        except ValueError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        piv = volume.piv
        with grid_choice.quiet():
            piv.grid_name = grid_name
        piv.value_min, piv.value_max = value_range
        ensure_ramp_node(volume)
        # A fire (density and flame): the flame glows, as Principled Volume shows it. Every
        # gas cache has a flame grid; a domain's flame glows only when its simulation burns.
        emission = ""
        domain = volume_source.fluid_modifier(obj) is not None
        if not piv.emission_grid and files:
            from ..blender import vdb
            found = vdb.default_emission_grid(vdb.list_grids(files[0]), grid_name)
            if found and (not domain or grid_choice.domain_burns(obj, context.scene)):
                piv.emission_grid = found          # reads its range, adds its ramp
                emission = f"; {found!r} glows (Emission Field)"
        smoke = ""
        if domain or emission:
            smoke = principled_smoke(piv, value_range)
        piv.enabled = True
        frames = f" over {len(files)} frames" if len(files) > 1 else ""
        self.report({"INFO"}, f"{obj.name}: grid {grid_name!r}, range "
                              f"{value_range[0]:.4g} … {value_range[1]:.4g}{frames}{emission}"
                              f"{smoke}")
        return {"FINISHED"}


# What Blender's Quick Smoke / Quick Fire give a domain: Principled Volume at Density 5 and
# its default grey Color, which scatters the scene's lights.
PRINCIPLED_DENSITY = 5.0
PRINCIPLED_COLOUR = (0.5, 0.5, 0.5)


def principled_smoke(piv, value_range):
    """A simulation's smoke as Principled Volume draws it at Blender's defaults: extinction
    Density x the grid's value (the default ramp's alpha is linear over the range) and
    scattering with its Color as albedo, lit by the scene's lights and the world."""
    low, high = value_range
    piv.extinction = PRINCIPLED_DENSITY * max(high - low, 1e-6)
    piv.scattering, piv.albedo_source, piv.albedo = True, "COLOUR", PRINCIPLED_COLOUR
    piv.anisotropy, piv.world_ambient = 0.0, True
    return f"; smoke as Principled Volume (Density {PRINCIPLED_DENSITY:g}, scattering)"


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
    and the material share one ramp"""
    bl_idname = "piv.material_create"
    bl_label = "Create Matching Material"

    def execute(self, context):
        obj, volume = active_volume(context)
        material = build_matching_material(volume)
        if obj.data.materials:
            obj.data.materials[0] = material
        else:
            obj.data.materials.append(material)
        volume.piv.ramp_source = "MATERIAL"
        volume.piv.ramp_material = material
        self.report({"INFO"}, f"Material {material.name!r} shares the volume's ramp")
        return {"FINISHED"}


def build_matching_material(volume):
    """Emission-absorption with the same ramp: emission density tau·c (or extinction·rgb for
    the associated model) and absorption tau = extinction·alpha, black absorption colour so
    Cycles' coefficient is exactly tau."""
    piv = volume.piv
    material = bpy.data.materials.new(f"PIV {volume.name}")
    tree = material.node_tree   # node-based since Blender 5.0 (use_nodes is deprecated)
    if tree is None:            # Blender 5.1 still creates the tree on request
        material.use_nodes = True
        tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    attribute = tree.nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = piv.grid_name
    attribute.attribute_type = "GEOMETRY"
    mapping = tree.nodes.new("ShaderNodeMapRange")
    mapping.clamp = True
    mapping.inputs["From Min"].default_value = piv.value_min
    mapping.inputs["From Max"].default_value = piv.value_max
    ramp_node = tree.nodes.new("ShaderNodeValToRGB")
    ramp_node.name = ramp_node.label = RAMP_NODE
    source = volume_ramp(volume)
    if source is not None:
        copy_ramp(source, ramp_node.color_ramp)
    extinction = tree.nodes.new("ShaderNodeMath")
    extinction.operation = "MULTIPLY"
    extinction.inputs[1].default_value = piv.extinction
    emission = tree.nodes.new("ShaderNodeEmission")
    absorption = tree.nodes.new("ShaderNodeVolumeAbsorption")
    absorption.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    add = tree.nodes.new("ShaderNodeAddShader")
    links = tree.links
    links.new(attribute.outputs["Fac"], mapping.inputs["Value"])
    links.new(mapping.outputs["Result"], ramp_node.inputs["Fac"])
    links.new(ramp_node.outputs["Alpha"], extinction.inputs[0])
    links.new(ramp_node.outputs["Color"], emission.inputs["Color"])
    links.new(extinction.outputs["Value"], absorption.inputs["Density"])
    if piv.colour_model == "tau_c":
        links.new(extinction.outputs["Value"], emission.inputs["Strength"])
    else:
        emission.inputs["Strength"].default_value = piv.extinction
    links.new(emission.outputs["Emission"], add.inputs[0])
    links.new(absorption.outputs["Volume"], add.inputs[1])
    links.new(add.outputs["Shader"], output.inputs["Volume"])
    for index, node in enumerate((attribute, mapping, ramp_node, extinction, emission,
                                  absorption, add, output)):
        node.location = (index * 220 - 800, 0)
    if piv.scattering:
        _scattering_nodes(tree, piv, ramp_node, extinction, emission, absorption, add)
    if piv.emission_grid:
        _emission_field_nodes(tree, volume, add, output)
    return material


def _scattering_nodes(tree, piv, ramp_node, extinction, emission, absorption, add):
    """A scattering volume: Volume Scatter with the albedo as its colour and a Volume
    Absorption of the rest (colour = albedo: absorption density x (1 - albedo)), so the
    extinction stays extinction x alpha and the ramp no longer emits."""
    links = tree.links
    scatter = tree.nodes.new("ShaderNodeVolumeScatter")
    scatter.inputs["Anisotropy"].default_value = piv.anisotropy
    links.new(extinction.outputs["Value"], scatter.inputs["Density"])
    if piv.albedo_source == "RAMP":
        links.new(ramp_node.outputs["Color"], scatter.inputs["Color"])
        links.new(ramp_node.outputs["Color"], absorption.inputs["Color"])
    else:
        scatter.inputs["Color"].default_value = (*piv.albedo, 1.0)
        absorption.inputs["Color"].default_value = (*piv.albedo, 1.0)
    tree.nodes.remove(emission)
    links.new(scatter.outputs["Volume"], add.inputs[0])
    scatter.location = (80, 200)


def _emission_field_nodes(tree, volume, add, output):
    """The emission field: its grid mapped by its range through a copy of its ramp, emitted
    with its strength (per unit, as the extension draws it), added to the main field."""
    from ..blender.ramp import ensure_emission_ramp_node
    piv, links = volume.piv, tree.links
    attribute = tree.nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = piv.emission_grid
    attribute.attribute_type = "GEOMETRY"
    mapping = tree.nodes.new("ShaderNodeMapRange")
    mapping.clamp = True
    mapping.inputs["From Min"].default_value = piv.emission_value_min
    mapping.inputs["From Max"].default_value = piv.emission_value_max
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    ramp.label = "PIV Emission Ramp"
    copy_ramp(ensure_emission_ramp_node(volume).color_ramp, ramp.color_ramp)
    glow = tree.nodes.new("ShaderNodeEmission")
    glow.inputs["Strength"].default_value = piv.emission_strength
    total = tree.nodes.new("ShaderNodeAddShader")
    links.new(attribute.outputs["Fac"], mapping.inputs["Value"])
    links.new(mapping.outputs["Result"], ramp.inputs["Fac"])
    links.new(ramp.outputs["Color"], glow.inputs["Color"])
    links.new(add.outputs["Shader"], total.inputs[0])
    links.new(glow.outputs["Emission"], total.inputs[1])
    links.new(total.outputs["Shader"], output.inputs["Volume"])
    for index, node in enumerate((attribute, mapping, ramp, glow, total)):
        node.location = (index * 220 - 800, -300)


def copy_ramp(source, target):
    set_ramp_stops(target, [e.position for e in source.elements],
                   [tuple(e.color) for e in source.elements], source.interpolation)
    target.color_mode = source.color_mode
    target.hue_interpolation = source.hue_interpolation


class PIV_OT_volume_files_clean(bpy.types.Operator):
    """Delete the generated VDB files in //piv_volumes that no volume of this file uses
    (left by deleted volumes). Other .blend files saved in the same folder may still use
    them"""
    bl_idname = "piv.volume_files_clean"
    bl_label = "Remove Unused Volume Files"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return bool(bpy.data.filepath)

    def invoke(self, context, event):
        files = volume_files.unused_files()
        if not files:
            self.report({"INFO"}, "No unused volume files")
            return {"CANCELLED"}
        return context.window_manager.invoke_confirm(
            self, event, title=f"Delete {len(files)} unused volume file(s)?")

    def execute(self, context):
        removed, failed = 0, []
        for path in volume_files.unused_files():
            try:
                os.remove(path)
                removed += 1
            except OSError as error:
                failed.append(f"{os.path.basename(path)} ({error})")
        if failed:
            self.report({"ERROR"}, "Could not delete " + ", ".join(failed))
        self.report({"INFO"}, f"Deleted {removed} unused volume file(s)")
        return {"FINISHED"}


classes = (PIV_OT_volume_enable, PIV_OT_volume_files_clean, PIV_OT_range_read, PIV_OT_isosurface_add, PIV_OT_isosurface_remove,
           PIV_OT_isosurface_move, PIV_OT_table_bake, PIV_OT_table_export,
           PIV_OT_material_create)

register, unregister = bpy.utils.register_classes_factory(classes)

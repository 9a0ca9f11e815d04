# SPDX-License-Identifier: GPL-3.0-or-later
"""Settings stored on Blender data: ``volume.piv`` (saved with the .blend, undoable)."""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       PointerProperty, StringProperty)

TECHNIQUE_ITEMS = (
    ("OBJECT_SLABS", "Object-Aligned Slabs",
     "Three stacks of slices through voxel centres; the stack facing the view is drawn "
     "(paper §5.1)"),
    ("VIEW_SLABS", "View-Aligned Slabs",
     "Slab polygons perpendicular to the view through a 3D texture (paper §5.2)"),
    ("RAYCAST", "Ray Casting",
     "Fixed-length pre-integrated segments per pixel with early ray termination"),
)
CLASSIFICATION_ITEMS = (
    ("PRE_CLASSIFIED", "Pre-Classified",
     "Transfer function applied per voxel, then interpolated (blurs sharp features)"),
    ("POST_CLASSIFIED", "Post-Classified",
     "Transfer function applied per sample; needs many samples for sharp ramps"),
    ("PRE_INTEGRATED", "Pre-Integrated",
     "Segments looked up in a pre-integrated table: sharp ramps at few samples"),
)
TABLE_SIZE_ITEMS = tuple((str(n), f"{n}²", f"Pre-integration table of {n}×{n} entries")
                         for n in (64, 128, 256, 512, 1024))
TABLE_METHOD_ITEMS = (
    ("EXACT", "Exact", "Self-attenuated, closed form per ramp segment (reference quality)"),
    ("INTEGRAL", "Integral Functions",
     "The paper's fast approximation without self-attenuation inside a segment"),
)
COLOUR_MODEL_ITEMS = (
    ("tau_c", "Extinction × Colour",
     "Emission density is extinction times the ramp colour (paper eq. 7)"),
    ("associated", "Associated Colour",
     "Ramp colour is an associated colour density (paper eq. 6)"),
)


def _tag_redraw(_self, context):
    screen = getattr(context, "screen", None)
    for area in (screen.areas if screen else ()):
        if area.type == "VIEW_3D":
            area.tag_redraw()


class PIV_VolumeSettings(bpy.types.PropertyGroup):
    enabled: BoolProperty(
        name="Pre-Integrated Display", default=True, update=_tag_redraw,
        description="Draw this volume with pre-integrated rendering in the viewport and "
                    "in Pre-Integrated Volumes renders")
    grid_name: StringProperty(
        name="Grid", default="density", update=_tag_redraw,
        description="Name of the VDB grid holding the scalar field")
    value_min: FloatProperty(
        name="Data Minimum", default=0.0, update=_tag_redraw,
        description="Data value mapped to scalar 0 (start of the ramp)")
    value_max: FloatProperty(
        name="Data Maximum", default=1.0, update=_tag_redraw,
        description="Data value mapped to scalar 1 (end of the ramp)")
    ramp_tree: PointerProperty(
        type=bpy.types.NodeTree, name="Ramp Node Tree",
        description="Node tree owning this volume's ColorRamp transfer function")
    extinction: FloatProperty(
        name="Extinction", default=1.0, min=0.0, soft_max=100.0, update=_tag_redraw,
        description="Extinction per Blender unit at ramp alpha 1 (like Principled Volume "
                    "density)")
    colour_model: EnumProperty(
        name="Colour Model", items=COLOUR_MODEL_ITEMS, default="tau_c", update=_tag_redraw,
        description="How the ramp colour becomes emission")
    technique: EnumProperty(
        name="Technique", items=TECHNIQUE_ITEMS, default="RAYCAST", update=_tag_redraw,
        description="How rays are cut into segments on the GPU")
    classification: EnumProperty(
        name="Classification", items=CLASSIFICATION_ITEMS, default="PRE_INTEGRATED",
        update=_tag_redraw, description="Where the transfer function is applied")
    sampling_rate: FloatProperty(
        name="Sampling Rate", default=1.0, min=0.05, soft_max=8.0, max=64.0,
        update=_tag_redraw,
        description="Slabs or ray segments per voxel along the view")
    table_size: EnumProperty(
        name="Table Size", items=TABLE_SIZE_ITEMS, default="256", update=_tag_redraw,
        description="Resolution of the pre-integration table over front and back scalar")
    table_method: EnumProperty(
        name="Table Method", items=TABLE_METHOD_ITEMS, default="EXACT", update=_tag_redraw,
        description="How the pre-integration table is computed")
    jitter: BoolProperty(
        name="Jitter", default=False, update=_tag_redraw,
        description="Offset each pixel's first ray segment to turn wood-grain banding into "
                    "noise (ray casting)")
    box_min: FloatVectorProperty(
        name="Box Minimum", size=3, subtype="XYZ", options={"HIDDEN"},
        description="Object-space corner of the voxel box, as written by the importer")


classes = (PIV_VolumeSettings,)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Volume.piv = PointerProperty(type=PIV_VolumeSettings)


def unregister():
    del bpy.types.Volume.piv
    _unregister_classes()

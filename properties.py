# SPDX-License-Identifier: GPL-3.0-or-later
"""Settings stored on Blender data: ``volume.piv`` (saved with the .blend, undoable)."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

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
TABLE_SIZE_ITEMS = (("AUTO", "Auto",
                     "The smallest size (64² to 1024²) whose measured lookup error is within "
                     "0.1% of the table's peak, capped so the exact bake takes about a "
                     "second at most"),) + tuple(
    (str(n), f"{n}²", f"Pre-integration table of {n}×{n} entries")
    for n in (64, 128, 256, 512, 1024))
TABLE_METHOD_ITEMS = (
    ("EXACT", "Exact", "Self-attenuated, closed form per ramp segment (reference quality)"),
    ("INTEGRAL", "Integral Functions",
     "The paper's fast approximation without self-attenuation inside a segment"),
)
MODE_ITEMS = (
    ("DVR", "Direct Volume Rendering", "Emission and absorption from the transfer function"),
    ("ISOSURFACES", "Isosurfaces", "Only the isosurfaces in the list, lit with Blinn-Phong"),
    ("MIXED", "Mixed", "Semi-transparent volume and isosurfaces together, ordered per ray"),
)
LIGHT_SOURCE_ITEMS = (
    ("HEADLIGHT", "Headlight", "Light from the viewer's position"),
    ("OBJECT", "Scene Light", "Direction of a chosen light object (from the volume's centre "
                              "toward a point or spot light; along a sun's rays)"),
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


def _grid_changed(self, context):
    from .blender.grid_choice import on_grid_changed
    on_grid_changed(self, context)
    _tag_redraw(self, context)


def _data_range(isosurface):
    settings = isosurface.id_data.piv
    return settings.value_min, settings.value_max


def _emission_grid_changed(self, context):
    """A new emission grid gets its value range over the animation, as the main grid does,
    then (drawing must not create data) the default fire ramp for that range."""
    from .blender.grid_choice import on_emission_grid_changed
    on_emission_grid_changed(self, context)
    if self.emission_grid and self.emission_ramp_tree is None:
        from .blender.ramp import ensure_emission_ramp_node
        ensure_emission_ramp_node(self.id_data)
    _tag_redraw(self, context)


def _iso_data_value(self):
    lo, hi = _data_range(self)
    return lo + self.value * (hi - lo)


def _set_iso_data_value(self, data_value):
    lo, hi = _data_range(self)
    if hi > lo:
        self.value = (data_value - lo) / (hi - lo)


class PIV_Isosurface(bpy.types.PropertyGroup):
    enabled: BoolProperty(name="Enabled", default=True, update=_tag_redraw,
                          description="Draw this isosurface")
    value: FloatProperty(name="Ramp Position", default=0.5, soft_min=0.0, soft_max=1.0,
                         precision=4, update=_tag_redraw,
                         description="Scalar of the surface as a ramp position (0–1 spans "
                                     "the data range); outside it the surface is not drawn")
    data_value: FloatProperty(name="Value", get=_iso_data_value, set=_set_iso_data_value,
                              precision=4, update=_tag_redraw,
                              description="Data value of the surface, in the grid's units "
                                          "(mapped through the volume's data range)")
    colour: FloatVectorProperty(name="Colour", subtype="COLOR", size=3, min=0.0, soft_max=1.0,
                                default=(0.8, 0.8, 0.8), update=_tag_redraw,
                                description="Surface colour, scene-linear")
    opacity: FloatProperty(name="Opacity", default=1.0, min=0.0, max=1.0, update=_tag_redraw,
                           description="Opacity of the surface (1 = opaque)")


def _poll_light(_self, obj):
    return obj.type == "LIGHT"


class PIV_VolumeSettings(bpy.types.PropertyGroup):
    enabled: BoolProperty(
        name="Pre-Integrated Display", default=False, update=_tag_redraw,
        description="Draw this volume with pre-integrated rendering in the viewport and "
                    "in Pre-Integrated Volumes renders (on for imported volumes; existing "
                    "volumes opt in from the panel)")
    grid_name: StringProperty(
        name="Grid", default="density", update=_grid_changed,
        description="Name of the VDB grid holding the scalar field (choosing another one "
                    "reads its data range)")
    value_min: FloatProperty(
        name="Data Minimum", default=0.0, update=_tag_redraw,
        description="Data value mapped to scalar 0 (start of the ramp)")
    value_max: FloatProperty(
        name="Data Maximum", default=1.0, update=_tag_redraw,
        description="Data value mapped to scalar 1 (end of the ramp)")
    ramp_tree: PointerProperty(
        type=bpy.types.NodeTree, name="Ramp Node Tree",
        description="Node tree owning this volume's ColorRamp transfer function")
    emission_grid: StringProperty(
        name="Emission Grid", default="", update=_emission_grid_changed,
        description="Grid of the same file that emits light (e.g. 'flame' of a fire), with "
                    "its own ColorRamp; empty: off. Pre-integrated classification only (the "
                    "other classifications ignore it)")
    emission_value_min: FloatProperty(
        name="Emission Minimum", default=0.0, update=_tag_redraw,
        description="Emission grid value mapped to the start of the emission ramp")
    emission_value_max: FloatProperty(
        name="Emission Maximum", default=1.0, update=_tag_redraw,
        description="Emission grid value mapped to the end of the emission ramp")
    emission_strength: FloatProperty(
        name="Emission Strength", default=1.0, min=0.0, soft_max=100.0, update=_tag_redraw,
        description="Emission per Blender unit at emission ramp colour 1 (the emitting "
                    "field absorbs nothing). The default fire ramp is Principled Volume's "
                    "blackbody emission, so 1 matches its Blackbody Intensity 1")
    colour_grid: StringProperty(
        name="Colour Grids", default="", update=_tag_redraw,
        description="A smoke's per-voxel colour: 'color' reads a fluid cache's colour grids "
                    "(color_r, color_g, color_b), as Principled Volume's Color Attribute "
                    "'color' does; it tints the scattering albedo (or the ramp's colour "
                    "when the volume does not scatter). Empty: off")
    material_notes: StringProperty(
        name="Not Followed", default="",
        description="What the look read from the object's volume material could not follow "
                    "(one line each): shown in the panel")
    emission_ramp_tree: PointerProperty(
        type=bpy.types.NodeTree, name="Emission Ramp Node Tree",
        description="Node tree owning the emission field's ColorRamp")
    ramp_source: EnumProperty(
        name="Ramp Source", default="VOLUME", update=_tag_redraw,
        items=(("VOLUME", "Volume", "The volume's own ColorRamp"),
               ("MATERIAL", "Material", "The ColorRamp node of a material, shared with "
                                        "Cycles/EEVEE renders")),
        description="Which ColorRamp is the transfer function")
    ramp_material: PointerProperty(
        type=bpy.types.Material, name="Ramp Material", update=_tag_redraw,
        description="Material whose ColorRamp node (the one named 'PIV Ramp', else the "
                    "first) is the transfer function")
    table_image: PointerProperty(
        type=bpy.types.Image, name="Table Image",
        description="Baked pre-integration table (packed float Image, kept up to date with "
                    "the ramp)")
    iso_table_image: PointerProperty(
        type=bpy.types.Image, name="Isosurface Table Image",
        description="Baked isosurface table (packed float Image)")
    emission_table_image: PointerProperty(
        type=bpy.types.Image, name="Emission Table Image",
        description="Baked pre-integration table of the emission field (packed float Image, "
                    "kept up to date with its ramp)")
    last_bake_ms: FloatProperty(
        name="Table Bake", default=0.0, subtype="TIME_ABSOLUTE", options={"SKIP_SAVE"},
        description="Milliseconds the last pre-integration table bake took")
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
        name="Table Size", items=TABLE_SIZE_ITEMS, default="AUTO", update=_tag_redraw,
        description="Resolution of the pre-integration table over front and back scalar")
    table_method: EnumProperty(
        name="Table Method", items=TABLE_METHOD_ITEMS, default="EXACT", update=_tag_redraw,
        description="How the pre-integration table is computed")
    ray_samples: EnumProperty(
        name="Ray Samples", default="VOXEL_PLANES", update=_tag_redraw,
        items=(("RAY", "Fixed Steps", "Segments of fixed length from where the ray enters"),
               ("VOXEL_PLANES", "Voxel Planes",
                "Segments end on the planes through voxel centres of the axis facing the "
                "view, where trilinear data has its kinks along that axis (more accurate "
                "for sharp transfer functions; no jitter)")),
        description="Where the ray caster places its samples")
    split_segments: BoolProperty(
        name="Split Segments", default=True, update=_tag_redraw,
        description="Sample each ray segment's midpoint as well and integrate its two halves: "
                    "the trilinear scalar is curved between voxel planes, not linear as "
                    "pre-integration assumes (16³: 3.6x less error, 64³: 1.2x, for about "
                    "1.2x the frame time). Voxel-plane ray casting, pre-integrated")
    jitter: BoolProperty(
        name="Jitter", default=False, update=_tag_redraw,
        description="Offset each pixel's first ray segment to turn wood-grain banding into "
                    "noise (ray casting)")
    mode: EnumProperty(
        name="Mode", items=MODE_ITEMS, default="DVR", update=_tag_redraw,
        description="What is rendered: the volume, isosurfaces, or both")
    isosurfaces: CollectionProperty(
        type=PIV_Isosurface, name="Isosurfaces",
        description="Surfaces of constant scalar, any number at the cost of one table lookup")
    active_isosurface: IntProperty(name="Active Isosurface", default=0, min=0,
                                   description="Index of the selected isosurface in the list")
    shading: BoolProperty(
        name="Volume Shading", default=False, update=_tag_redraw,
        description="Light the volume with gradients (central differences taken from the "
                    "scalar texture, no extra GPU memory); costs six extra texture fetches "
                    "per sample")
    ambient: FloatProperty(name="Ambient", default=0.2, min=0.0, soft_max=1.0,
                           update=_tag_redraw, description="Ambient light weight")
    diffuse: FloatProperty(name="Diffuse", default=0.7, min=0.0, soft_max=1.0,
                           update=_tag_redraw, description="Lambert diffuse weight")
    specular: FloatProperty(name="Specular", default=0.3, min=0.0, soft_max=1.0,
                            update=_tag_redraw, description="Blinn-Phong specular weight")
    shininess: FloatProperty(name="Shininess", default=32.0, min=1.0, max=256.0,
                             update=_tag_redraw, description="Blinn-Phong exponent")
    light_source: EnumProperty(name="Light", items=LIGHT_SOURCE_ITEMS, default="HEADLIGHT",
                               update=_tag_redraw, description="Where the light comes from")
    light_object: PointerProperty(type=bpy.types.Object, name="Light Object",
                                  poll=_poll_light, update=_tag_redraw,
                                  description="Scene light giving the light direction")
    two_sided: BoolProperty(name="Two-Sided", default=True, update=_tag_redraw,
                            description="Light both sides of surfaces (normals face the viewer)")
    scattering: BoolProperty(
        name="Scatter Light", default=False, update=_tag_redraw,
        description="Light the volume as a scattering medium (smoke, steam, clouds, fog): "
                    "the scene's Sun, Point, Spot and Area lights (up to 4), self-shadowed, and "
                    "the world colour. Off: the ramp's colour is emitted (the fast path)")
    albedo_source: EnumProperty(
        name="Albedo", default="RAMP", update=_tag_redraw,
        items=(("RAMP", "From Ramp", "The ramp's colour is the albedo: what it would emit, "
                                     "it scatters instead"),
               ("COLOUR", "Colour", "One albedo colour for the whole volume")),
        description="Where the scattering albedo comes from")
    albedo: FloatVectorProperty(
        name="Albedo Colour", subtype="COLOR", size=3, min=0.0, max=1.0,
        default=(0.8, 0.8, 0.8), update=_tag_redraw,
        description="Fraction of the extinguished light that is scattered, per channel")
    anisotropy: FloatProperty(
        name="Anisotropy", default=0.0, min=-0.95, max=0.95, update=_tag_redraw,
        description="Henyey-Greenstein g: 0 scatters evenly, > 0 forward (bright looking "
                    "into the light, like Principled Volume's Anisotropy), < 0 back")
    preset_id: StringProperty(
        name="Preset", default="",
        description="The effect preset this volume's look came from (empty: none)")
    effect_live: BoolProperty(
        name="Regenerate Each Frame", default=False, update=_tag_redraw,
        description="Play the procedural effect by regenerating it for every frame (no "
                    "files; the extension's renders only). Off: the VDB files play (Bake "
                    "Effect Animation writes a sequence Cycles and EEVEE render too)")
    effect_generator: StringProperty(
        name="Effect Generator", default="", options={"HIDDEN"},
        description="The procedural effect this volume was generated from (JSON: generator, "
                    "parameters, seed, voxels), so it can be baked over the timeline")
    preset_version: IntProperty(name="Preset Schema", default=0, min=0,
                                description="Schema version of that preset")
    preset_digest: StringProperty(
        name="Preset Digest", default="", options={"HIDDEN"},
        description="The look's settings right after the preset was applied (to tell an "
                    "edited look from the preset's)")
    world_ambient: BoolProperty(
        name="World Light", default=True, update=_tag_redraw,
        description="Scatter the world colour as ambient light (unshadowed)")

    def enabled_isosurfaces(self):
        """Enabled surfaces inside the data range (others are never crossed)."""
        return [iso for iso in self.isosurfaces if iso.enabled and 0.0 <= iso.value <= 1.0]


class PIV_Preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    render_missing_volumes: BoolProperty(
        name="Render Without Missing Volumes", default=False,
        description="Write frames without the volumes that cannot be drawn (data missing "
                    "or unreadable, a setting that is not a finite number), with only a "
                    "warning. Off: such a render fails naming the object and the reason, "
                    "and `blender -b` exits with status 1, so a farm never ships a frame "
                    "without its volumes")

    def draw(self, _context):
        layout = self.layout
        layout.prop(self, "render_missing_volumes")
        from .blender.presets import library, user_directory
        found, _errors = library(__package__)
        mine = sum(1 for _preset, _path, source in found.values() if source == "user")
        box = layout.box()
        box.label(text=f"Your presets: {mine}, in {user_directory(__package__)}")
        box.label(text="Updating the extension keeps them; uninstalling it deletes that "
                       "folder. Export them first:", icon="INFO")
        row = box.row()
        row.operator("piv.presets_export", text="Export My Presets", icon="EXPORT")
        row.operator("piv.presets_folder_open", icon="FILE_FOLDER")


class _DefaultPreferences:
    """Preference values when the add-on's preferences are not loaded (module use)."""
    render_missing_volumes = False


def preferences():
    addon = bpy.context.preferences.addons.get(__package__)
    prefs = getattr(addon, "preferences", None) if addon is not None else None
    return prefs if prefs is not None else _DefaultPreferences


class PIV_FlipbookSettings(bpy.types.PropertyGroup):
    """How Render Flipbook renders the active effect for a game engine (``scene.piv_flipbook``;
    ``api.render_flipbook`` takes the same choices as arguments)."""
    filepath: StringProperty(
        name="File", subtype="FILE_PATH", default="",
        description="The colour sheet; the other passes' images go beside it. Empty: "
                    "<effect>_flipbook beside the saved .blend")
    file_format: EnumProperty(
        name="Format", default="PNG",
        items=(("PNG", "PNG", "8 bits per channel: the colour through the view transform, "
                              "the other passes linear"),
               ("OPEN_EXR", "OpenEXR", "32-bit float, scene-linear")),
        description="The image format of every pass")
    pass_colour: BoolProperty(name="Colour", default=True,
                              description="The frames as rendered (RGBA)")
    pass_six_way: BoolProperty(
        name="Six-Way Lightmaps", default=False,
        description="Unity VFX Graph's Six-way Smoke Lit maps: A = right, top, back, alpha; "
                    "B = left, bottom, front, emission (lit by a sun from each side of the "
                    "camera)")
    pass_motion: BoolProperty(
        name="Motion Vectors", default=False,
        description="Screen motion of the medium to the next frame, for Flipbook Motion "
                    "Blend (RG)")
    pass_emission: BoolProperty(
        name="Emission", default=False,
        description="The luminance of the emitted light, for recolouring in the engine")
    pass_depth: BoolProperty(
        name="Depth", default=False,
        description="The alpha-weighted view depth, for soft particles")
    alpha: EnumProperty(
        name="Alpha", default="premultiplied",
        items=(("premultiplied", "Premultiplied",
                "Colour weighted by coverage (blend One, OneMinusSrcAlpha): keeps a glow "
                "where there is no coverage"),
               ("straight", "Straight", "Colour divided by alpha (blend SrcAlpha, "
                                        "OneMinusSrcAlpha): light without coverage is lost")),
        description="How colour and alpha are stored")
    view_transform: EnumProperty(
        name="View", default="SCENE",
        items=(("SCENE", "Scene", "The scene's view transform, look, exposure and gamma "
                                  "(what F12 shows)"),
               ("Standard", "Standard", "sRGB-encoded linear colour, no tone mapping (for "
                                        "an engine that tone-maps itself)"),
               ("Raw", "Raw", "Linear colour, no transform")),
        description="The colour management of an 8-bit colour sheet")
    motion_convention: EnumProperty(
        name="Motion", default="unity",
        items=(("unity", "Unity", "u right, v up (VFX Graph's Flipbook Motion Blend)"),
               ("sidefx", "SideFX / Unreal", "u right, v down (green flipped)")),
        description="Which way the motion vectors' green channel points")
    frames: EnumProperty(
        name="Frames", default="EFFECT",
        items=(("EFFECT", "Effect", "A generated effect's own frames: one loop, or a one-shot's "
                                    "life (the scene's range otherwise)"),
               ("SCENE", "Scene Range", "The scene's frame range")),
        description="Which frames become tiles")
    frame_step: IntProperty(name="Step", default=1, min=1, max=64,
                            description="Every how many frames a tile is taken")
    tile_size: EnumProperty(
        name="Tile", default="128",
        items=tuple((str(n), f"{n} px", f"Square tiles of {n} pixels")
                    for n in (32, 64, 128, 256, 512, 1024)),
        description="The size of one tile (the frames are rendered at it, less the padding)")
    columns: IntProperty(name="Columns", default=0, min=0, max=64,
                         description="Tiles per row (0: the squarest power-of-two sheet)")
    power_of_two: BoolProperty(
        name="Power of Two", default=True,
        description="Columns and rows are powers of two (so is the sheet, for mipmaps and "
                    "compression); tiles past the last frame stay empty")
    padding: IntProperty(name="Padding", default=0, min=0, max=64,
                         description="Pixels on each side of a tile that repeat its border "
                                     "outward, so mipmaps do not mix neighbouring frames")


classes = (PIV_Isosurface, PIV_VolumeSettings, PIV_Preferences, PIV_FlipbookSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


OVERLAP_ITEMS = (
    ("EXACT", "Exact", "Cut the ray where any overlapping volume's segment begins or ends and "
                       "add their optical depths (exact for homogeneous media; about 2.4x "
                       "the volumes' cost where they overlap under a software rasteriser)"),
    ("FAST", "Fast", "Composite whole segments in the order of their midpoints (exact "
                     "opacity, a small colour error where dense volumes overlap; about "
                     "the sum of the volumes' costs)"),
)


def register():
    _register_classes()
    # Volumes, and the meshes of fluid gas domains (drawn from their cache).
    bpy.types.Volume.piv = PointerProperty(type=PIV_VolumeSettings)
    bpy.types.Mesh.piv = PointerProperty(type=PIV_VolumeSettings)
    bpy.types.Scene.piv_overlap = EnumProperty(
        name="Overlapping Volumes", items=OVERLAP_ITEMS, default="EXACT",
        update=_tag_redraw,
        description="How the ray caster integrates volumes that overlap along a ray")
    bpy.types.Scene.piv_flipbook = PointerProperty(type=PIV_FlipbookSettings)
    bpy.types.WindowManager.piv_flipbook_progress = FloatProperty(
        name="Flipbook Progress", default=-1.0, min=-1.0, max=1.0, options={"SKIP_SAVE"},
        description="The share of a running Render Flipbook's renders done (-1: none runs)")


def unregister():
    del bpy.types.WindowManager.piv_flipbook_progress
    del bpy.types.Scene.piv_flipbook
    del bpy.types.Scene.piv_overlap
    del bpy.types.Mesh.piv
    del bpy.types.Volume.piv
    _unregister_classes()

# SPDX-License-Identifier: GPL-3.0-or-later
"""What a volume shader variant is, in one place (docs/design.md §5).

A :class:`VolumeVariant` (technique, classification, mode, shading, split, emission field,
scattering, per-voxel colour) yields its GLSL
defines (the enum ordinals included, so GLSL never writes them), its samplers with their
bindings, and the textures ``renderer.resources`` must build for it. Features are small
pieces (``SAMPLERS`` says which variants need which texture), the way Blender's own
``workbench_volume_info.hh`` composes its variants.

The uniform block is generated too: ``PARAMS`` lists every field by name, ``glsl_struct``
writes the GLSL ``struct VolumeParams`` from that list and ``pack`` fills a float32 array by
name. Only ``mat4``, ``vec4`` and runs of four ``float``s are allowed, so every field sits at
the same offset under std140 and under Metal/Vulkan rules (no vec3, no implicit padding);
``check_layout`` enforces it.
"""

import re
from dataclasses import dataclass

import numpy as np

from ..core.scattering import MAX_LIGHTS
from ..core.volume_settings import CLASSIFICATIONS, MODES, TECHNIQUES

# ------------------------------------------------------------------ the uniform block

# (GLSL type, name, meaning); lengths are world units along the view ray.
PARAMS = (
    ("mat4", "inverse_view_projection", "clip -> world, for per-pixel rays and scene depth"),
    ("mat4", "world_to_object", "world -> the volume's box space"),
    ("vec4", "eye", "xyz: world position of the eye (w unused)"),
    ("vec4", "box_min", "xyz: box corner, box space (w unused)"),
    ("vec4", "box_size", "xyz: box size, box space (w unused)"),
    ("vec4", "slab_plane", "box-space plane q(p) = dot(xyz, p) + w, |grad q| = 1 world unit"),
    ("vec4", "light_direction", "xyz: world direction toward the light (w unused)"),
    ("float", "viewport_width", "target width in pixels"),
    ("float", "viewport_height", "target height in pixels"),
    ("float", "perspective", "1 perspective, 0 orthographic"),
    ("float", "early_termination_alpha", "the ray caster stops past this opacity"),
    ("float", "max_segments", "the ray caster's loop bound"),
    ("float", "segment_length", "nominal segment length d"),
    ("float", "jitter", "1: offset each pixel's first segment"),
    ("float", "table_layers", "layers of the pre-integration table stack"),
    ("float", "table_first_length", "segment length of layer 0"),
    ("float", "table_layer_spacing", "length step between layers (1 with one layer)"),
    ("float", "table_size", "entries N per table axis"),
    ("float", "iso_table_size", "entries per axis of the isosurface table"),
    ("float", "slab_far_front", "q of the farthest slab's front plane"),
    ("float", "slab_spacing", "slab spacing in q units (0: fixed ray steps)"),
    ("float", "slab_count", "slabs drawn"),
    ("float", "two_sided", "1: normals face the viewer"),
    ("float", "ambient", "Blinn-Phong ambient weight"),
    ("float", "diffuse", "Blinn-Phong diffuse weight"),
    ("float", "specular", "Blinn-Phong specular weight"),
    ("float", "shininess", "Blinn-Phong exponent"),
    ("float", "headlight", "1: the light is at the eye (light_direction unused)"),
    ("float", "max_segment_length", "the ray caster's longest segment (the plan's range)"),
    ("float", "pad1", "(std140 row fill)"),
    ("float", "pad2", "(std140 row fill)"),
    ("float", "emission_table_size", "entries per axis of the emission field's table"),
    ("float", "emission_table_layers", "layers of the emission table stack"),
    ("float", "emission_table_first_length", "segment length of its layer 0"),
    ("float", "emission_table_layer_spacing", "its length step between layers"),
    ("mat4", "object_to_world", "the volume's box space -> world (scattering: light positions)"),
    ("vec4", "ambient_radiance", "rgb: world light scattered unshadowed; w: HG anisotropy g"),
    ("vec4", "albedo", "rgb: scattering albedo; w: 1 takes sigma_s from the ramp's emission"),
) + tuple(
    row for k in range(MAX_LIGHTS) for row in (
        ("vec4", f"light_{k}_vector", "xyz: a sun's travel direction or a light's position; "
                                      "w: 0 sun, 1 point, 2 spot"),
        ("vec4", f"light_{k}_radiance", "rgb: colour x strength x volume factor; w: spot blend"
                                        " width (1 - cos half angle) x blend"),
        ("vec4", f"light_{k}_axis", "xyz: a spot's axis (travel direction); w: cos half angle"),
    ))
_FLOATS = {"mat4": 16, "vec4": 4, "float": 1}


def check_layout(fields=PARAMS):
    """{name: (offset in floats, size)}; raises ValueError unless every field is a mat4, a
    vec4 or one of a run of four floats starting on a 16-byte row (then std140 and the
    tighter Metal/Vulkan rules agree and nothing is padded implicitly)."""
    offsets, offset, run = {}, 0, 0
    for glsl_type, name, _meaning in fields:
        if glsl_type not in _FLOATS:
            raise ValueError(f"{name}: {glsl_type} is not allowed in the uniform block")
        if glsl_type != "float" and run % 4:
            raise ValueError(f"{name}: a {glsl_type} after {run % 4} floats is padded")
        run = run + 1 if glsl_type == "float" else 0
        if offset % (4 if glsl_type != "float" else 1):
            raise ValueError(f"{name}: offset {offset} is not aligned")
        if name in offsets:
            raise ValueError(f"{name}: twice in the uniform block")
        offsets[name] = (offset, _FLOATS[glsl_type])
        offset += _FLOATS[glsl_type]
    if offset % 4:
        raise ValueError(f"the uniform block ends mid-row ({offset} floats)")
    return offsets


OFFSETS = check_layout()
PARAMS_FLOATS = sum(size for _offset, size in OFFSETS.values())


def glsl_struct(fields=PARAMS):
    """The GLSL declaration of ``struct VolumeParams`` (typedef source of every volume shader)."""
    lines = ["/* Generated from gpu_shaders/variants.PARAMS: edit the field list there. */",
             "struct VolumeParams {"]
    lines += [f"  {glsl_type} {name}; /* {meaning} */" for glsl_type, name, meaning in fields]
    lines.append("};")
    return "\n".join(lines) + "\n"


def pack(**values):
    """The uniform block as float32, every field given by name (matrices row-major numpy
    4x4, written column-major as GLSL reads them; vec4 from up to 4 numbers, the rest 0)."""
    missing = {name for _t, name, _m in PARAMS if not name.startswith("pad")} - set(values)
    unknown = set(values) - set(OFFSETS)
    if missing or unknown:
        raise ValueError(f"uniform block: missing {sorted(missing)}, unknown {sorted(unknown)}")
    block = np.zeros(PARAMS_FLOATS, dtype=np.float32)
    for glsl_type, name, _meaning in PARAMS:
        if name not in values:
            continue
        offset, size = OFFSETS[name]
        value = values[name]
        if glsl_type == "mat4":
            block[offset:offset + 16] = np.asarray(value, dtype=np.float32).T.ravel()
        elif glsl_type == "vec4":
            flat = np.asarray(value, dtype=np.float32).ravel()
            if flat.size > 4:
                raise ValueError(f"{name}: {flat.size} values for a vec4")
            block[offset:offset + flat.size] = flat
        else:
            block[offset] = float(value)
    return block


# ------------------------------------------------------------------ variants

@dataclass(frozen=True)
class Sampler:
    slot: int
    glsl_type: str
    name: str          # the GLSL sampler
    texture: str       # the renderer.resources.VolumeTextures attribute (None: scene depth)
    part: int = None   # index into a tuple-valued texture attribute


@dataclass(frozen=True)
class VolumeVariant:
    technique: str
    classification: str
    mode: str = "DVR"
    shading: bool = False
    split: bool = False
    emission: bool = False
    scattering: bool = False
    lights: int = 0
    colour: bool = False

    def __post_init__(self):
        for name, value, allowed in (("technique", self.technique, TECHNIQUES),
                                     ("classification", self.classification, CLASSIFICATIONS),
                                     ("mode", self.mode, MODES)):
            if value not in allowed:
                raise ValueError(f"unknown {name} {value!r}; expected one of {allowed}")
        # Features that cannot apply are switched off, so equal pictures share one program.
        object.__setattr__(self, "shading", bool(self.shading) and self.mode != "ISOSURFACES")
        object.__setattr__(self, "split", bool(self.split) and self.technique == "RAYCAST"
                           and self.classifies("PRE_INTEGRATED"))
        object.__setattr__(self, "emission", bool(self.emission)
                           and self.classifies("PRE_INTEGRATED"))
        # Scattering lights DVR in place of Blinn-Phong; one shadow texture per light.
        scattering = bool(self.scattering) and self.mode == "DVR"
        object.__setattr__(self, "scattering", scattering)
        if scattering:
            object.__setattr__(self, "shading", False)
        # The per-voxel colour tints the DVR part; isosurfaces alone have none.
        object.__setattr__(self, "colour", bool(self.colour) and self.mode != "ISOSURFACES")
        lights = int(self.lights) if scattering else 0
        if not 0 <= lights <= MAX_LIGHTS:
            raise ValueError(f"{lights} lights; at most {MAX_LIGHTS}")
        object.__setattr__(self, "lights", lights)

    @classmethod
    def of(cls, settings, plan):
        """The variant drawing ``settings`` (a VolumeSettings) with ``plan`` (a FramePlan)."""
        return cls(settings.technique, settings.classification, settings.drawn_mode,
                   settings.shaded, plan.split, settings.emission,
                   settings.scattering is not None, len(settings.lights), settings.colour)

    def classifies(self, classification):
        """Whether the volume part is drawn with ``classification``."""
        return self.classification == classification and self.mode != "ISOSURFACES"

    @property
    def uses_gradient(self):
        return self.shading or self.mode != "DVR"

    @property
    def uses_scalar(self):
        # gradients are central differences of the scalar texture (gradient.glsl)
        return self.classification != "PRE_CLASSIFIED" or self.uses_gradient

    @property
    def fragment_body(self):
        """Both slab stacks share one fragment program; only their plane function differs."""
        return "raycast_frag" if self.technique == "RAYCAST" else "slab_frag"

    def volume_sources(self):
        """The GLSL files that draw this volume (everything reading ``params`` or its
        textures), each after those it requires: what the interleaved pass compiles once per
        volume."""
        return (["rays"] + (["gradient"] if self.uses_gradient else [])
                + ["classification", "lighting"]
                + (["scattering"] if self.scattering else []) + ["segment"]
                + (["raycast_march"] if self.technique == "RAYCAST" else []))

    def fragment_sources(self):
        """The GLSL files of the fragment program, each after those it requires."""
        return list(SHARED_SOURCES) + self.volume_sources() + [self.fragment_body]

    @property
    def cache_key(self):
        return ("volume", self.fragment_body, self.classification, self.mode, self.shading,
                self.split, self.emission, self.scattering, self.lights, self.colour)

    def feature_defines(self):
        """The defines that differ between variants (suffixed per volume when interleaved)."""
        return dict(CLASSIFICATION=str(CLASSIFICATIONS.index(self.classification)),
                    MODE=str(MODES.index(self.mode)), SHADING=str(int(self.shading)),
                    SPLIT_SEGMENTS=str(int(self.split)),
                    EMISSION_FIELD=str(int(self.emission)),
                    SCATTERING=str(int(self.scattering)), LIGHT_COUNT=str(self.lights),
                    COLOUR_FIELD=str(int(self.colour)),
                    USES_GRADIENT=str(int(self.uses_gradient)),
                    USES_SCALAR=str(int(self.uses_scalar)))

    def defines(self):
        """GLSL defines, the enum ordinals among them (GLSL never writes them itself)."""
        return {**enum_defines(), **self.feature_defines()}

    def samplers(self):
        return tuple(sampler for sampler, needed in _SAMPLERS if needed(self))

    def textures(self):
        """The VolumeTextures attributes this variant binds (what resources must build)."""
        return {sampler.texture for sampler in self.samplers() if sampler.texture}


def enum_defines():
    """The enum ordinals as defines, shared by every variant."""
    defines = {name: str(index) for index, name in enumerate(CLASSIFICATIONS)}
    defines.update({f"MODE_{name}": str(index) for index, name in enumerate(MODES)})
    return defines


# Pure functions every volume shares (they read no uniform and no texture).
SHARED_SOURCES = ("volume_axes", "segment_math")

# Which variants need which sampler: the one feature table.
_SAMPLERS = (
    (Sampler(0, "DEPTH_2D", "scene_depth", None), lambda v: True),
    (Sampler(1, "FLOAT_3D", "volume_texture", "scalar"), lambda v: v.uses_scalar),
    (Sampler(2, "FLOAT_3D", "classified_volume", "classified"),
     lambda v: v.classifies("PRE_CLASSIFIED")),
    (Sampler(2, "FLOAT_2D_ARRAY", "preintegration_table", "table"),
     lambda v: v.classifies("PRE_INTEGRATED")),
    (Sampler(2, "FLOAT_2D", "transfer_function", "transfer_function"),
     lambda v: v.classifies("POST_CLASSIFIED")),
    (Sampler(4, "FLOAT_2D", "iso_table", "iso", 0), lambda v: v.mode != "DVR"),
    (Sampler(5, "FLOAT_2D", "iso_weight", "iso", 1), lambda v: v.mode != "DVR"),
    (Sampler(6, "FLOAT_3D", "emission_volume", "emission_scalar"), lambda v: v.emission),
    (Sampler(7, "FLOAT_2D_ARRAY", "emission_table", "emission_table"), lambda v: v.emission),
    (Sampler(12, "FLOAT_3D", "colour_volume", "colour"), lambda v: v.colour),
) + tuple(
    (Sampler(8 + k, "FLOAT_3D", f"light_transmittance_{k}", "light_transmittance", k),
     lambda v, k=k: v.lights > k) for k in range(MAX_LIGHTS))


# ------------------------------------------------------------------ interleaved volumes

# The interleaved ray caster marches at most this many volumes in one pass
# (interleaved_frag.glsl has a case per slot), and binds at most this many textures: the
# fragment-stage minimum of OpenGL 4.5, Metal and Vulkan's common devices.
MAX_INTERLEAVED = 4
MAX_TEXTURE_UNITS = 16


def slot_suffix(slot):
    return f"_s{slot}"


_TOP_LEVEL_NAME = re.compile(
    r"^(?:const\s+)?(?:struct\s+(\w+)|\w+\s+(\w+)\s*[(;=\[])", re.MULTILINE)


def top_level_names(text):
    """Names a GLSL source defines at file level (functions, structs, globals, constants):
    this repository's GLSL writes every top-level definition from column 0."""
    return {struct or name for struct, name in _TOP_LEVEL_NAME.findall(text)}


def suffixed(text, names, suffix):
    """``text`` with every whole-word occurrence of ``names`` suffixed."""
    if not names:
        return text
    pattern = re.compile(r"\b(" + "|".join(sorted(map(re.escape, names), key=len,
                                                    reverse=True)) + r")\b")
    return pattern.sub(lambda match: match.group(1) + suffix, text)


@dataclass(frozen=True)
class SlotSampler:
    slot: int          # which volume (None: the scene depth, shared)
    sampler: Sampler   # binding and GLSL name in the interleaved program


@dataclass(frozen=True)
class InterleavedVariant:
    """Several ray-cast volumes in one program (interleaved_frag.glsl). Each volume keeps
    its own variant: its sources are compiled once per slot with every top-level name, its
    uniform block (``params``), its samplers and its feature defines suffixed
    (:func:`slot_suffix`), so two volumes of different classifications, shading or fields
    march side by side."""
    slots: tuple
    ordered: bool = False   # the fast mode: whole segments in midpoint order, no cuts

    def __post_init__(self):
        object.__setattr__(self, "slots", tuple(self.slots))
        object.__setattr__(self, "ordered", bool(self.ordered))
        if not 2 <= len(self.slots) <= MAX_INTERLEAVED:
            raise ValueError(f"the interleaved pass takes 2 to {MAX_INTERLEAVED} volumes, "
                             f"got {len(self.slots)}")
        if any(v.technique != "RAYCAST" for v in self.slots):
            raise ValueError("only ray-cast volumes interleave in one pass")
        if self.texture_units > MAX_TEXTURE_UNITS:
            raise ValueError(f"{self.texture_units} textures for one pass (at most "
                             f"{MAX_TEXTURE_UNITS})")

    @staticmethod
    def textures_needed(variants):
        """Texture units a pass over ``variants`` binds (the scene depth once)."""
        return 1 + sum(sum(1 for s in v.samplers() if s.texture is not None) for v in variants)

    @property
    def texture_units(self):
        return self.textures_needed(self.slots)

    @property
    def cache_key(self):
        return ("interleaved", self.ordered) + tuple(v.cache_key for v in self.slots)

    def samplers(self):
        """Every binding of the pass: the scene depth at 0, then each volume's textures."""
        bound = [SlotSampler(None, Sampler(0, "DEPTH_2D", "scene_depth", None))]
        for index, variant in enumerate(self.slots):
            for sampler in variant.samplers():
                if sampler.texture is None:
                    continue
                bound.append(SlotSampler(index, Sampler(
                    len(bound), sampler.glsl_type, sampler.name + slot_suffix(index),
                    sampler.texture, sampler.part)))
        return tuple(bound)

    def defines(self):
        defines = {**enum_defines(), "SLOTS": str(len(self.slots)),
                   "ORDERED": str(int(self.ordered))}
        for index, variant in enumerate(self.slots):
            defines.update({name + slot_suffix(index): value
                            for name, value in variant.feature_defines().items()})
        return defines

    def slot_renames(self, index, text):
        """The names slot ``index``'s sources must suffix."""
        variant = self.slots[index]
        return (top_level_names(text) | {"params"} | set(variant.feature_defines())
                | {s.name for s in variant.samplers() if s.texture is not None})

    def fragment_source(self, source):
        """The whole fragment program; ``source(name)`` reads a GLSL file."""
        parts = [source(name) for name in SHARED_SOURCES]
        for index, variant in enumerate(self.slots):
            text = "\n".join(source(name) for name in variant.volume_sources())
            parts.append(suffixed(text, self.slot_renames(index, text), slot_suffix(index)))
        parts.append(source("interleaved_frag"))
        return "\n".join(parts)

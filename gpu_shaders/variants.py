# SPDX-License-Identifier: GPL-3.0-or-later
"""What a volume shader variant is, in one place (docs/design.md §5).

A :class:`VolumeVariant` is the set of feature records (``gpu_shaders/features``) that
apply to a volume this frame: its GLSL defines (the enum ordinals included, so GLSL never
writes them), its samplers with their bindings, its uniform block (generated from the
features' named fields, ``gpu_shaders/uniforms.py``), its GLSL sources (ordered by their
``Requires:``, ``gpu_shaders.ordered``) and the textures ``renderer.resources`` builds for
it are all loops over those features, the way Blender's own ``workbench_volume_info.hh``
composes its variants.
"""

import re
from dataclasses import dataclass, field

from ..core.scattering import LIGHT_KINDS, MAX_LIGHTS
from ..core.volume_settings import CLASSIFICATIONS, MODES, TECHNIQUES
from . import uniforms
from .features import FEATURES, Sampler
from .features.frame import SCALAR
from .features.lighting import LIGHTING, SHADING
from .features.classification import SPLIT
from .features.emission import EMISSION
from .features.colour import COLOUR
from .features.scattering import SCATTERING
from .features.lights import LIGHTS

# Pure functions every volume shares (they read no uniform and no texture).
SHARED_SOURCES = ("volume_axes", "segment_math")


def enum_defines():
    """The enum ordinals as defines, shared by every variant: the classifications, the modes
    (``MODE_<name>``) and the light kinds (``LIGHT_<kind>``, core.scattering.LIGHT_KINDS)."""
    defines = {name: str(index) for index, name in enumerate(CLASSIFICATIONS)}
    defines.update({f"MODE_{name}": str(index) for index, name in enumerate(MODES)})
    defines.update({f"LIGHT_{name}": str(index) for index, name in enumerate(LIGHT_KINDS)})
    return defines


@dataclass(frozen=True)
class VolumeVariant:
    """The switches a volume asks for (``of``: read from its frozen settings and the frame
    plan); ``features`` the records that apply. A switch whose feature cannot apply is
    switched off, so equal pictures share one program."""
    technique: str
    classification: str
    mode: str = "DVR"
    shading: bool = False
    split: bool = False
    emission: bool = False
    scattering: bool = False
    lights: int = 0
    colour: bool = False
    light_kinds: tuple = None     # the kinds among the lights (None: every kind)
    features: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name, value, allowed in (("technique", self.technique, TECHNIQUES),
                                     ("classification", self.classification, CLASSIFICATIONS),
                                     ("mode", self.mode, MODES)):
            if value not in allowed:
                raise ValueError(f"unknown {name} {value!r}; expected one of {allowed}")
        if SCATTERING.applies(self) and not 0 <= int(self.lights) <= MAX_LIGHTS:
            raise ValueError(f"{self.lights} lights; at most {MAX_LIGHTS}")
        kinds = LIGHT_KINDS if self.light_kinds is None else tuple(self.light_kinds)
        unknown = set(kinds) - set(LIGHT_KINDS)
        if unknown:
            raise ValueError(f"unknown light kinds {sorted(unknown)}; expected {LIGHT_KINDS}")
        object.__setattr__(self, "light_kinds", tuple(k for k in LIGHT_KINDS if k in kinds))
        features = tuple(feature for feature in FEATURES if feature.applies(self))
        object.__setattr__(self, "features", features)
        for name, feature in (("shading", SHADING), ("split", SPLIT), ("emission", EMISSION),
                              ("scattering", SCATTERING), ("colour", COLOUR)):
            object.__setattr__(self, name, feature in features)
        object.__setattr__(self, "lights", int(self.lights) if LIGHTS in features else 0)
        if LIGHTS not in features:
            object.__setattr__(self, "light_kinds", ())

    @classmethod
    def of(cls, settings, plan):
        """The variant drawing ``settings`` (a VolumeSettings) with ``plan`` (a FramePlan)."""
        return cls(settings.technique, settings.classification, settings.drawn_mode,
                   settings.shaded, plan.split, settings.emission,
                   settings.scattering is not None, len(settings.lights), settings.colour,
                   tuple(light.kind for light in settings.lights))

    def has(self, feature):
        return feature in self.features

    def classifies(self, classification):
        """Whether the volume part is drawn with ``classification``."""
        return self.classification == classification and self.mode != "ISOSURFACES"

    @property
    def uses_gradient(self):
        return LIGHTING in self.features

    @property
    def uses_scalar(self):
        return SCALAR in self.features

    @property
    def fragment_body(self):
        """Both slab stacks share one fragment program; only their plane function differs."""
        return "raycast_frag" if self.technique == "RAYCAST" else "slab_frag"

    def feature_defines(self):
        """The defines that differ between variants (suffixed per volume when interleaved):
        every feature's, its off values too."""
        defines = {}
        for feature in FEATURES:
            defines.update(feature.defines_of(self, feature in self.features))
        return defines

    def defines(self):
        """GLSL defines, the enum ordinals among them (GLSL never writes them itself)."""
        return {**enum_defines(), **self.feature_defines()}

    def volume_sources(self):
        """The GLSL files that draw this volume (everything reading ``params`` or its
        textures), each after those it requires: what the interleaved pass compiles once per
        volume."""
        names = [name for feature in self.features for name in feature.sources]
        return [name for name in self._ordered(list(SHARED_SOURCES) + names)
                if name not in SHARED_SOURCES]

    def fragment_sources(self):
        """The GLSL files of the fragment program, each after those it requires."""
        return self._ordered(list(SHARED_SOURCES) + self.volume_sources()
                             + [self.fragment_body])

    def _ordered(self, names):
        from . import ordered
        return ordered(names, self.defines())

    @property
    def cache_key(self):
        """The program: its body and its defines (which decide its sources)."""
        return ("volume", self.fragment_body) + tuple(sorted(self.feature_defines().items()))

    def samplers(self):
        """Every feature's samplers, by binding slot."""
        found = [s for feature in self.features for s in feature.samplers(self)]
        return tuple(sorted(found, key=lambda sampler: sampler.slot))

    def textures(self):
        """The VolumeTextures attributes this variant binds (what resources must build)."""
        return {sampler.texture for sampler in self.samplers() if sampler.texture}

    def fields(self):
        """The uniform block's fields, laid out (``uniforms.layout``)."""
        return uniforms.layout(f for feature in self.features for f in feature.fields(self))

    def typedefs(self, suffix=""):
        """The GLSL structs of the uniform block (``struct VolumeParams<suffix>``)."""
        return uniforms.declarations(self.fields(), "VolumeParams", suffix)

    def pack(self, inputs):
        """The uniform block as float32 from a ``features.DrawInputs``: every feature packs
        its own fields."""
        values = {}
        for feature in self.features:
            if feature.pack is not None:
                values.update(feature.pack(inputs))
        return uniforms.pack(self.fields(), values)

    def build_textures(self, textures, inputs):
        """Every feature refreshes its textures on ``textures`` (a VolumeTextures) from a
        ``features.TextureInputs``; then what they left to finish (a bake final renders wait
        for, the scalar texture whose format follows the chosen table)."""
        finishing = [feature.build(textures, inputs) for feature in self.features
                     if feature.build is not None]
        for finish in finishing:
            if finish is not None:
                finish()


# ------------------------------------------------------------------ interleaved volumes

# The interleaved ray caster marches at most this many volumes in one pass, and binds at
# most this many textures: the fragment-stage minimum of OpenGL 4.5, Metal and Vulkan's
# common devices.
MAX_INTERLEAVED = 4
MAX_TEXTURE_UNITS = 16
SLOT_MARK = "@"


def slot_suffix(slot):
    return f"_s{slot}"


def expand_slots(text, count):
    """``text`` with each line holding SLOT_MARK written once per slot 0 .. count - 1, the
    mark replaced by the slot's number (interleaved_frag.glsl)."""
    lines = []
    for line in text.splitlines():
        if SLOT_MARK in line:
            lines += [line.replace(SLOT_MARK, str(slot)) for slot in range(count)]
        else:
            lines.append(line)
    return "\n".join(lines) + "\n"


_TOP_LEVEL_NAME = re.compile(
    r"^(?:const\s+)?(?:struct\s+(\w+)|\w+\s+(\w+)\s*[(;=\[])", re.MULTILINE)


def top_level_names(text):
    """Names a GLSL source defines at file level (functions, structs, globals, constants):
    this repository's GLSL writes every top-level definition from column 0."""
    return {struct or name for struct, name in _TOP_LEVEL_NAME.findall(text)}


def suffixed(text, names, suffix):
    """``text`` with every whole-word occurrence of ``names`` suffixed (not after a dot:
    a struct member keeps its name)."""
    if not names:
        return text
    pattern = re.compile(r"(?<!\.)\b(" + "|".join(sorted(map(re.escape, names), key=len,
                                                    reverse=True)) + r")\b")
    return pattern.sub(lambda match: match.group(1) + suffix, text)


@dataclass(frozen=True)
class SlotSampler:
    slot: int          # which volume (None: the scene depth, shared)
    sampler: Sampler   # binding and GLSL name in the interleaved program


@dataclass(frozen=True)
class InterleavedVariant:
    """Several ray-cast volumes in one program (interleaved_frag.glsl). Each volume keeps
    its own variant: its sources and its steps of the pass (interleaved_slot.glsl) are
    compiled once per slot with every top-level name, its uniform block (``params``) and
    structs, its samplers and its feature defines suffixed (:func:`slot_suffix`), so two
    volumes of different classifications, shading or fields march side by side."""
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

    def typedefs(self):
        return "".join(v.typedefs(slot_suffix(i)) for i, v in enumerate(self.slots))

    def slot_renames(self, index, text):
        """The names slot ``index``'s sources must suffix."""
        variant = self.slots[index]
        return (top_level_names(text) | {"params"} | set(variant.feature_defines())
                | uniforms.struct_names(variant.fields())
                | {s.name for s in variant.samplers() if s.texture is not None})

    def fragment_source(self, source):
        """The whole fragment program; ``source(name)`` reads a GLSL file."""
        from . import ordered
        parts = [source(name) for name in SHARED_SOURCES]
        for index, variant in enumerate(self.slots):
            names = ordered(list(SHARED_SOURCES) + variant.volume_sources()
                            + ["interleaved_slot"], {**variant.defines(),
                                                     "ORDERED": str(int(self.ordered))})
            text = "\n".join(source(name) for name in names if name not in SHARED_SOURCES)
            parts.append(suffixed(text, self.slot_renames(index, text), slot_suffix(index)))
        parts.append(expand_slots(source("interleaved_frag"), len(self.slots)))
        return "\n".join(parts)

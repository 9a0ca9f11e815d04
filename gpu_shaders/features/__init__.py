# SPDX-License-Identifier: GPL-3.0-or-later
"""Feature records: each feature of the volume shaders described once, in one place
(docs/design.md §5), the shape of Inviwo's shader components and of Blender's own
create-info composition (``workbench_volume_info.hh``).

A :class:`Feature` says when it applies (a predicate over the variant's requested
switches, which ``VolumeVariant.of`` reads from the frozen ``core.volume_settings.
VolumeSettings`` and the frame plan), its defines, its samplers, its uniform fields (each a
named field, ``gpu_shaders/uniforms.py``; per-light members go into the light array), how
it packs them from the frame, its GLSL files, and how it builds its textures. A
``VolumeVariant`` is the set of features that apply; the uniform block, the defines, the
samplers, the sources and the texture update are loops over it.

``FEATURES`` is the registry, in the order textures are built (the pre-integration table
first: final renders bake it on the worker while the others upload).
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Sampler:
    slot: int
    glsl_type: str
    name: str          # the GLSL sampler
    texture: str       # the renderer.resources.VolumeTextures attribute (None: scene depth)
    part: int = None   # index into a tuple-valued texture attribute


@dataclass(frozen=True)
class DrawInputs:
    """What a feature packs its uniform fields from, for one draw."""
    variant: object       # the VolumeVariant drawn
    textures: object      # renderer.resources.VolumeTextures
    settings: object      # core.volume_settings.VolumeSettings
    camera: object        # core.camera.Camera
    object_matrix: object  # 4x4, the volume's box space -> world
    plan: object          # core.render_plan.FramePlan


@dataclass(frozen=True)
class TextureInputs:
    """What a feature builds its textures from, for one frame of one volume."""
    variant: object
    data: object          # blender.volume_source.VolumeData
    tf: object            # core.transfer.TransferFunction of the main field
    settings: object
    plan: object
    owner: str            # the name table bakes are tracked under
    interactive: bool     # the viewport, which never waits for a bake
    emission_tf: object = None
    world: object = None  # the object's world matrix


def _empty(_variant):
    return ()


@dataclass(frozen=True)
class Feature:
    """One feature of the volume shaders.

    - ``applies(variant)``: whether it is on; called on the requested switches, so a
      feature that cannot apply is off and equal pictures share one program;
    - ``flag``: a define 1 where it applies and 0 elsewhere (GLSL tests ``#if FLAG``);
      ``defines(variant)``: further defines, given in every variant (their off values too);
    - ``samplers(variant)``: its textures' bindings; ``fields(variant)``: its uniform
      fields; ``light_fields``: members of each light's entry in the light array
      (``features.lights``), ``pack_light(light)`` fills them for one
      ``core.scattering.Light``;
    - ``pack(inputs)``: its fields' values from a :class:`DrawInputs`;
    - ``sources``: its GLSL files (the loader orders them by their ``Requires:``);
    - ``build(textures, inputs)``: refreshes its textures on a ``VolumeTextures`` from a
      :class:`TextureInputs`; may return a callable run once every feature has started
      (final renders wait for a bake there).
    """
    name: str
    applies: object
    flag: str = None
    defines: object = None
    samplers: object = _empty
    fields: object = _empty
    light_fields: tuple = ()
    pack: object = None
    pack_light: object = None
    sources: tuple = ()
    build: object = None

    def defines_of(self, variant, on):
        defines = {} if self.flag is None else {self.flag: str(int(on))}
        if self.defines is not None:
            defines.update(self.defines(variant))
        return defines

    def __repr__(self):
        return f"Feature({self.name})"


def classifies(variant, classification):
    """Whether the volume part of ``variant`` is drawn with ``classification``."""
    return variant.classification == classification and variant.mode != "ISOSURFACES"


def gpu_textures():
    """``renderer.textures`` (numpy arrays to GPU textures), imported when a texture is
    built: the renderer imports the variants, so they cannot import it first."""
    from ...renderer import textures
    return textures


from . import (frame, classification, lighting, isosurfaces, emission, colour,  # noqa: E402
               scattering, lights, area_light)

FEATURES = (classification.PRE_INTEGRATED, frame.FRAME, frame.RAYCAST, frame.SCALAR,
            lighting.LIGHTING, lighting.SHADING, classification.SPLIT,
            classification.PRE_CLASSIFIED, classification.POST_CLASSIFIED,
            isosurfaces.ISOSURFACES, emission.EMISSION, colour.COLOUR,
            scattering.SCATTERING, lights.LIGHTS, lights.SPOT_LIGHTS, area_light.AREA_LIGHTS)

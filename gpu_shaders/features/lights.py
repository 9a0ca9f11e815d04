# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's lights of a scattering volume (LIGHTS): one entry of the light array per
light and one light-transmittance texture per light (its shadow, core/light_volume.py);
the kinds are ``core.scattering.LIGHT_KINDS`` (GLSL compares with the generated
``LIGHT_<KIND>`` defines). A kind with parameters of its own is a record beside it that
adds members to each light's entry (SPOT_LIGHTS here, ``features.area_light``).

The light array's entry is the struct ``SceneLight``, generated from the ``light_fields``
of every feature of the variant, so a light kind adds its members without touching the
others (docs/design.md §10)."""

import math

import numpy as np

from ...core.scattering import LIGHT_KINDS, MAX_LIGHTS
from ...core.table_cache import baker
from ..uniforms import Field, Struct, layout
from . import Feature, Sampler, gpu_textures

# The viewport's light-transmittance volumes are at most this many voxels per edge: a 64³
# sweep takes ~30 ms, a 128³ one ~0.25 s (core/light_volume.py).
INTERACTIVE_LIGHT_EDGE = 64


def light_struct(variant):
    """The struct of one light's entry: every applying feature's ``light_fields``."""
    members = [f for feature in variant.features for f in feature.light_fields]
    return Struct("SceneLight", layout(members), "one scene light of a scattering volume")


def _light_values(inputs):
    features = [f for f in inputs.variant.features if f.pack_light is not None]
    entries = []
    for light in inputs.settings.lights:
        entry = {}
        for feature in features:
            entry.update(feature.pack_light(light))
        entries.append(entry)
    return dict(lights=entries)


def _build_transmittance(textures, inputs):
    """One transmittance texture per light (core.light_volume), rebuilt only when the
    light, the volume's placement, its data or its extinction change: never for a camera
    move. The viewport builds it at most INTERACTIVE_LIGHT_EDGE voxels per edge (dragging
    a light stays interactive), final renders at the volume's resolution."""
    from ...core.light_volume import entry_faces, light_transmittance, with_face_texels
    from ...core.volume import VolumeGrid
    from ...renderer.resources import TextureAllocationError
    data, tf, world = inputs.data, inputs.tf, inputs.world
    placement = np.asarray(data.centred_matrix(np.eye(4) if world is None else world))
    made, keys = [], []
    for k, light in enumerate(inputs.settings.lights):
        edge = INTERACTIVE_LIGHT_EDGE if inputs.interactive else None
        key = (data.key, tf.digest(), light, placement.round(9).tobytes(), edge)
        keys.append(key)
        old = textures.light_keys[k] if k < len(textures.light_keys) else None
        if old == key:
            made.append(textures.light_transmittance[k])
            continue
        start = baker.clock()
        grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size, object_matrix=placement)
        transmittance = light_transmittance(grid, tf, light, max_edge=edge)
        textures.light_self[k] = transmittance
        textures.light_casters_key[k] = None
        texels = with_face_texels(transmittance, entry_faces(grid, light))
        textures.light_bytes[k] = texels.size * 2
        try:
            made.append(gpu_textures().volume_texture(texels, format="R16F"))
        except Exception as error:   # the gpu module reports allocation failures so
            raise TextureAllocationError(f"light transmittance texture: {error}") from error
        textures.light_bake_ms = (baker.clock() - start) * 1000.0
    textures.light_transmittance, textures.light_keys = tuple(made), keys
    textures.gpu_bytes["light_transmittance"] = sum(textures.light_bytes.get(k, 0)
                                                    for k in range(len(made)))


def apply_casters(textures, data, settings, world, casters):
    """Multiply other volumes' shadows into the light-transmittance textures of
    ``textures``: ``casters`` [(key, reference_media.Medium)] of the other visible volumes.
    Rebuilt only when a light's self-shadow or a caster changed."""
    from ...core.light_volume import (CASTER_EDGE, caster_transmittance, entry_faces,
                                      resample_linear, with_face_texels)
    from ...core.volume import VolumeGrid
    if not settings.lights:
        return
    placement = np.asarray(data.centred_matrix(np.eye(4) if world is None else world))
    grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size, object_matrix=placement)
    caster_keys = tuple(key for key, _medium in casters)
    media = [medium for _key, medium in casters]
    made = list(textures.light_transmittance)
    for k, light in enumerate(settings.lights):
        key = (textures.light_keys[k], caster_keys)
        if textures.light_casters_key.get(k) == key:
            continue
        own = textures.light_self[k]
        textures.light_casters_key[k] = key
        if not media and made[k] is not None:
            continue                 # the self-shadow texture is already bound
        combined = with_face_texels(own, entry_faces(grid, light))
        if media:
            coarse = tuple(min(n, CASTER_EDGE) for n in own.shape)
            step = min(float(np.min(m.volume.world_voxel_size)) for m in media) / 2.0
            shadow = caster_transmittance(grid, media, light, coarse, step)
            # the casters' shadow on the faces is their border's (the face texels bring the
            # self-shadow to 1 on a face the light enters by, not theirs)
            combined *= np.pad(resample_linear(shadow, own.shape), 1, mode="edge")
        made[k] = gpu_textures().volume_texture(combined, format="R16F")
    textures.light_transmittance = tuple(made)


def _applies(variant):
    from .scattering import SCATTERING
    return SCATTERING.applies(variant) and int(variant.lights) > 0


def lights_of_kind(kind):
    """The predicate of a light kind's record: lights of ``kind`` among the variant's (its
    code is compiled only then, so the others pay nothing for it)."""
    return lambda variant: _applies(variant) and kind in variant.light_kinds


LIGHTS = Feature(
    "lights", applies=_applies,
    # which kinds' code lights.glsl compiles (the spot's and the area light's: their records)
    defines=lambda v: dict(LIGHT_COUNT=str(v.lights),
                           SUN_LIGHTS=str(int("SUN" in v.light_kinds)),
                           POSITIONAL_LIGHTS=str(int(any(k != "SUN" for k in v.light_kinds)))),
    samplers=lambda v: tuple(Sampler(8 + k, "FLOAT_3D", f"light_transmittance_{k}",
                                     "light_transmittance", k) for k in range(v.lights)),
    fields=lambda v: (Field(light_struct(v), "lights", "the scene's lights", count=v.lights),),
    light_fields=(
        Field("vec4", "position", "xyz: world position of a point, spot or area light (w unused)"),
        Field("vec4", "direction", "xyz: world direction the light travels: a sun's rays, a "
                                   "spot's axis, an area light's normal (w unused)"),
        Field("vec4", "radiance", "rgb: colour x strength x volume factor (w unused)"),
        Field("float", "kind", "LIGHT_<KIND>: its index in core.scattering.LIGHT_KINDS")),
    pack_light=lambda light: dict(position=light.position, direction=light.direction,
                                  radiance=light.radiance_scale,
                                  kind=LIGHT_KINDS.index(light.kind)),
    pack=_light_values,
    sources=("lights",),
    build=_build_transmittance)


def _spot_values(light):
    if light.kind != "SPOT":
        return dict(cos_half_angle=0.0, blend_width=0.0)
    cos_half = math.cos(0.5 * light.spot_size)
    return dict(cos_half_angle=cos_half, blend_width=(1.0 - cos_half) * light.spot_blend)


SPOT_LIGHTS = Feature(
    "spot_lights", applies=lights_of_kind("SPOT"), flag="SPOT_LIGHTS",
    light_fields=(
        Field("float", "cos_half_angle", "a spot's cone: cos of its half angle"),
        Field("float", "blend_width", "a spot's edge: (1 - cos half angle) x blend")),
    pack_light=_spot_values)

assert MAX_LIGHTS <= 4, "samplers 8 + k must stay below the colour field's unit 12"

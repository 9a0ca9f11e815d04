# SPDX-License-Identifier: GPL-3.0-or-later
"""The drawing core: one volume, one camera, into the bound target. Shared by the render
engine and the viewport draw handler, so what tests check is what artists see."""

import math

import numpy as np
import gpu
from gpu_extras.batch import batch_for_shader

from .. import gpu_shaders
from ..gpu_shaders import variants
from ..core import render_plan

EARLY_TERMINATION_ALPHA = 0.995


def pack_params(plan, camera, object_matrix, box_min, box_size, table_size, jitter,
                lighting=(0.2, 0.7, 0.3, 32.0), light_direction=None, two_sided=True,
                iso_table_size=256, table_lengths=None, emission_table=None,
                scattering=None, scene_lighting=None):
    """The VolumeParams uniform block as float32, packed by name
    (``gpu_shaders.variants.PARAMS``). ``light_direction`` is a world vector toward the
    light, None for a headlight. ``table_lengths``: the layers of the bound table stack
    (default: the plan's range at render_plan.LAYER_STEP). ``emission_table``: (size,
    TableLengths) of the emission field's stack, None without one. ``scattering`` (a
    ``core.scattering.ScatteringMedium``) and ``scene_lighting`` (its
    ``SceneLighting``): the scattering rows, zero without them."""
    lengths = table_lengths or render_plan.TableLengths.spanning(*plan.table_range)
    emission_size, emission_lengths = emission_table or (0, render_plan.TableLengths(1.0, 0.0, 1))
    ambient, diffuse, specular, shininess = lighting
    return variants.pack(
        inverse_view_projection=np.linalg.inv(camera.view_projection),
        world_to_object=np.linalg.inv(np.asarray(object_matrix, dtype=np.float64)),
        eye=camera.eye, box_min=box_min, box_size=box_size,
        slab_plane=plan.slab_plane,
        light_direction=(0.0, 0.0, 1.0) if light_direction is None else light_direction,
        viewport_width=camera.width, viewport_height=camera.height,
        perspective=0.0 if camera.is_orthographic else 1.0,
        early_termination_alpha=EARLY_TERMINATION_ALPHA, max_segments=plan.max_segments,
        segment_length=plan.segment_length, jitter=1.0 if jitter else 0.0,
        table_layers=lengths.count, table_first_length=lengths.first,
        table_layer_spacing=lengths.spacing or 1.0, table_size=table_size,
        iso_table_size=iso_table_size, slab_far_front=plan.farthest_front,
        slab_spacing=plan.slab_spacing, slab_count=plan.slab_count,
        two_sided=1.0 if two_sided else 0.0, ambient=ambient, diffuse=diffuse,
        specular=specular, shininess=shininess,
        headlight=1.0 if light_direction is None else 0.0,
        # a whole segment: the split ray caster's range holds half segments
        max_segment_length=plan.table_range[1] * (2.0 if plan.split else 1.0),
        emission_table_size=emission_size, emission_table_layers=emission_lengths.count,
        emission_table_first_length=emission_lengths.first,
        emission_table_layer_spacing=emission_lengths.spacing or 1.0,
        object_to_world=np.asarray(object_matrix, dtype=np.float64),
        **scattering_rows(scattering, scene_lighting))


def scattering_rows(scattering, scene_lighting):
    """The uniform block's scattering rows (core/scattering.py's lights, in
    gpu_shaders/scattering.glsl's packing)."""
    from ..core.scattering import MAX_LIGHTS
    rows = {}
    lights = scene_lighting.lights if scattering is not None else ()
    for k in range(MAX_LIGHTS):
        vector = radiance = axis = (0.0, 0.0, 0.0, 0.0)
        if k < len(lights):
            light = lights[k]
            kind = ("SUN", "POINT", "SPOT").index(light.kind)
            cos_half = math.cos(0.5 * light.spot_size)
            place = light.direction if light.kind == "SUN" else light.position
            vector = (*place, float(kind))
            radiance = (*light.radiance_scale, (1.0 - cos_half) * light.spot_blend)
            axis = (*light.direction, cos_half)
        rows[f"light_{k}_vector"], rows[f"light_{k}_radiance"] = vector, radiance
        rows[f"light_{k}_axis"] = axis
    if scattering is None:
        rows.update(ambient_radiance=(0.0, 0.0, 0.0, 0.0), albedo=(0.0, 0.0, 0.0, 0.0))
    else:
        rows.update(ambient_radiance=(*scene_lighting.ambient, scattering.anisotropy),
                    albedo=((0.0, 0.0, 0.0, 1.0) if scattering.albedo is None
                            else (*scattering.albedo, 0.0)))
    return rows


def _uniform_block(textures, settings, camera, object_matrix, plan, variant):
    params = pack_params(plan, camera, object_matrix, textures.box_min, textures.box_size,
                         textures.table_size, settings.jitter, settings.lighting_weights,
                         settings.lighting.light_direction, settings.lighting.two_sided,
                         textures.iso_table_size, textures.table_lengths,
                         (textures.emission_table_size, textures.emission_table_lengths)
                         if variant.emission else None,
                         settings.scattering, settings.scene_lighting)
    return gpu.types.GPUUniformBuf(gpu.types.Buffer("FLOAT", params.size, params))


def _bound_texture(textures, sampler, scene_depth):
    if sampler.texture is None:
        return scene_depth
    texture = getattr(textures, sampler.texture)
    return texture if sampler.part is None else texture[sampler.part]


def _rectangle_batch(shader, camera, boxes):
    """A screen rectangle covering the projections of ``boxes`` [(object matrix, box_min,
    box_size)]."""
    rectangles = np.array([render_plan.screen_rectangle(
        camera.view_projection, matrix, box_min, box_size, 2, camera.width, camera.height)
        for matrix, box_min, box_size in boxes])
    x0, y0 = rectangles[:, :2].min(axis=0)
    x1, y1 = rectangles[:, 2:].max(axis=0)
    return batch_for_shader(shader, "TRI_FAN",
                            {"position": [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]})


class _Blending:
    """Premultiplied over-blending, no depth test (volumes test the scene depth
    themselves)."""

    def __enter__(self):
        gpu.state.depth_test_set("NONE")
        gpu.state.depth_mask_set(False)
        gpu.state.blend_set("ALPHA_PREMULT")

    def __exit__(self, *exc):
        gpu.state.blend_set("NONE")


def draw_volume(textures, settings, camera, object_matrix, scene_depth, plan=None):
    """Draw one volume. ``textures`` is a :class:`renderer.resources.VolumeTextures` built
    for ``settings`` (a ``core.volume_settings.VolumeSettings``) and the plan's table
    lengths; ``camera`` a :class:`core.camera.Camera` matching the bound target;
    ``scene_depth`` a DEPTH texture of the opaque scene; ``plan`` the frame plan (default
    the one the textures were built with)."""
    plan = plan or textures.plan
    variant = variants.VolumeVariant.of(settings, plan)
    shader = gpu_shaders.volume_shader(variant)
    ubo = _uniform_block(textures, settings, camera, object_matrix, plan, variant)
    batch = _rectangle_batch(shader, camera,
                             [(object_matrix, textures.box_min, textures.box_size)])
    with _Blending():
        shader.bind()
        shader.uniform_block("params", ubo)
        for sampler in variant.samplers():
            shader.uniform_sampler(sampler.name, _bound_texture(textures, sampler, scene_depth))
        if plan.slab_count:
            # (the ray caster never reads the slab index, so its program has no slab_base)
            shader.uniform_int("slab_base", 0)
            batch.draw_instanced(shader, instance_start=0, instance_count=plan.slab_count)
        else:
            batch.draw(shader)


def interleaved_variant(members, ordered=False):
    """The InterleavedVariant of ``members`` [(textures, settings, matrix)], all ray-cast;
    ``ordered``: the fast mode (whole segments in midpoint order)."""
    return variants.InterleavedVariant(tuple(
        variants.VolumeVariant.of(settings, textures.plan)
        for textures, settings, _matrix in members), ordered)


def draw_interleaved(members, camera, scene_depth, ordered=False):
    """Draw overlapping ray-cast volumes in one pass, segment by segment in one depth order
    (``gpu_shaders/interleaved_frag.glsl``). ``members``: [(textures, settings, object
    matrix)], 2 to variants.MAX_INTERLEAVED of them (see :func:`interleaved_variant`)."""
    variant = interleaved_variant(members, ordered)
    shader = gpu_shaders.interleaved_shader(variant)
    blocks = [_uniform_block(textures, settings, camera, matrix, textures.plan, slot)
              for (textures, settings, matrix), slot in zip(members, variant.slots)]
    batch = _rectangle_batch(shader, camera, [(matrix, textures.box_min, textures.box_size)
                                              for textures, _settings, matrix in members])
    with _Blending():
        shader.bind()
        for index, block in enumerate(blocks):
            shader.uniform_block("params" + variants.slot_suffix(index), block)
        for bound in variant.samplers():
            textures = members[bound.slot][0] if bound.slot is not None else None
            shader.uniform_sampler(bound.sampler.name,
                                   _bound_texture(textures, bound.sampler, scene_depth))
        batch.draw(shader)


def draw_shared_slabs(members, camera, scene_depth):
    """Draw overlapping view-aligned slab stacks interleaved: their plans share one set of
    planes (``render_plan.shared_slab_spacing``), and slab k of every volume is drawn before
    slab k + 1 of any, farthest first. ``members``: [(textures, settings, object matrix,
    plan)]."""
    draws = []
    for textures, settings, matrix, plan in members:
        variant = variants.VolumeVariant.of(settings, plan)
        shader = gpu_shaders.volume_shader(variant)
        draws.append((plan, shader, variant,
                      _uniform_block(textures, settings, camera, matrix, plan, variant),
                      _rectangle_batch(shader, camera,
                                       [(matrix, textures.box_min, textures.box_size)]),
                      textures))
    with _Blending():
        for _global_slab, index, member in render_plan.interleaved_slabs(
                [draw[0] for draw in draws]):
            plan, shader, variant, ubo, batch, textures = draws[member]
            shader.bind()
            shader.uniform_block("params", ubo)
            shader.uniform_int("slab_base", index)
            for sampler in variant.samplers():
                shader.uniform_sampler(sampler.name,
                                       _bound_texture(textures, sampler, scene_depth))
            batch.draw_instanced(shader, instance_start=0, instance_count=1)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The drawing core: one volume, one camera, into the bound target. Shared by the render
engine and the viewport draw handler, so what tests check is what artists see."""

import numpy as np
import gpu
from gpu_extras.batch import batch_for_shader

from .. import gpu_shaders
from ..gpu_shaders import variants
from ..core import render_plan

EARLY_TERMINATION_ALPHA = 0.995


def pack_params(plan, camera, object_matrix, box_min, box_size, table_size, jitter,
                lighting=(0.2, 0.7, 0.3, 32.0), light_direction=None, two_sided=True,
                iso_table_size=256, table_lengths=None, emission_table=None):
    """The VolumeParams uniform block as float32, packed by name
    (``gpu_shaders.variants.PARAMS``). ``light_direction`` is a world vector toward the
    light, None for a headlight. ``table_lengths``: the layers of the bound table stack
    (default: the plan's range at render_plan.LAYER_STEP). ``emission_table``: (size,
    TableLengths) of the emission field's stack, None without one."""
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
        emission_table_layer_spacing=emission_lengths.spacing or 1.0)


def draw_volume(textures, settings, camera, object_matrix, scene_depth):
    """Draw one volume. ``textures`` is a :class:`renderer.resources.VolumeTextures` built
    for ``settings`` (a ``core.volume_settings.VolumeSettings``) and the plan's table
    lengths; ``camera`` a :class:`core.camera.Camera` matching the bound target;
    ``scene_depth`` a DEPTH texture of the opaque scene."""
    plan = textures.plan
    variant = variants.VolumeVariant.of(settings, plan)
    shader = gpu_shaders.volume_shader(variant)
    params = pack_params(plan, camera, object_matrix, textures.box_min, textures.box_size,
                         textures.table_size, settings.jitter, settings.lighting_weights,
                         settings.lighting.light_direction, settings.lighting.two_sided,
                         textures.iso_table_size, textures.table_lengths,
                         (textures.emission_table_size, textures.emission_table_lengths)
                         if variant.emission else None)
    ubo = gpu.types.GPUUniformBuf(gpu.types.Buffer("FLOAT", params.size, params))
    x0, y0, x1, y1 = render_plan.screen_rectangle(
        camera.view_projection, object_matrix, textures.box_min, textures.box_size, 2,
        camera.width, camera.height)
    batch = batch_for_shader(shader, "TRI_FAN",
                             {"position": [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]})

    gpu.state.depth_test_set("NONE")
    gpu.state.depth_mask_set(False)
    gpu.state.blend_set("ALPHA_PREMULT")
    try:
        shader.bind()
        shader.uniform_block("params", ubo)
        for sampler in variant.samplers():
            if sampler.texture is None:
                texture = scene_depth
            else:
                texture = getattr(textures, sampler.texture)
                texture = texture if sampler.part is None else texture[sampler.part]
            shader.uniform_sampler(sampler.name, texture)
        if plan.slab_count:
            batch.draw_instanced(shader, instance_start=0, instance_count=plan.slab_count)
        else:
            batch.draw(shader)
    finally:
        gpu.state.blend_set("NONE")

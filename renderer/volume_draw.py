# SPDX-License-Identifier: GPL-3.0-or-later
"""The drawing core: one volume, one camera, into the bound target. Shared by the render
engine and the viewport draw handler, so what tests check is what artists see."""

import numpy as np
import gpu
from gpu_extras.batch import batch_for_shader

from .. import gpu_shaders
from ..core import render_plan

EARLY_TERMINATION_ALPHA = 0.995


def _column_major(matrix):
    return np.asarray(matrix, dtype=np.float32).T.ravel()


def pack_params(plan, camera, object_matrix, box_min, box_size, table_size, jitter,
                lighting=(0.2, 0.7, 0.3, 32.0), light_direction=None, two_sided=True,
                iso_table_size=256, table_lengths=None):
    """The VolumeParams uniform block (std140: mat4s and vec4s only) as float32.
    ``light_direction`` is a world vector toward the light, None for a headlight.
    ``table_lengths``: the layers of the bound table stack (default: the plan's range at
    render_plan.LAYER_STEP)."""
    lengths = table_lengths or render_plan.TableLengths.spanning(*plan.table_range)
    world_to_object = np.linalg.inv(np.asarray(object_matrix, dtype=np.float64))
    values = np.concatenate([
        _column_major(np.linalg.inv(camera.view_projection)),
        _column_major(world_to_object),
        [*camera.eye, 0.0 if camera.is_orthographic else 1.0],
        [*box_min, 0.0],
        [*box_size, 0.0],
        [camera.width, camera.height, EARLY_TERMINATION_ALPHA, plan.max_segments],
        [plan.segment_length, 1.0 if jitter else 0.0, lengths.count, 0.0],
        [lengths.first, lengths.spacing or 1.0, table_size, 0.0],
        list(plan.slab_plane),
        [plan.farthest_front, plan.slab_spacing, plan.slab_count, 0.0],
        list(lighting),
        [0.0, 0.0, 1.0, 1.0] if light_direction is None else [*light_direction, 0.0],
        [1.0 if two_sided else 0.0, iso_table_size, 0.0, 0.0],
    ]).astype(np.float32)
    assert values.size == gpu_shaders.PARAMS_FLOATS
    return values


def draw_volume(textures, settings, camera, object_matrix, scene_depth):
    """Draw one volume. ``textures`` is a :class:`renderer.resources.VolumeTextures` built
    for ``settings`` (a ``core.volume_settings.VolumeSettings``) and the plan's table
    lengths; ``camera`` a :class:`core.camera.Camera` matching the bound target;
    ``scene_depth`` a DEPTH texture of the opaque scene."""
    plan = textures.plan
    mode = settings.drawn_mode
    shading = settings.shaded
    shader = gpu_shaders.volume_shader(settings.technique, settings.classification, mode,
                                       shading, plan.split)
    params = pack_params(plan, camera, object_matrix, textures.box_min, textures.box_size,
                         textures.table_size, settings.jitter, settings.lighting_weights,
                         settings.lighting.light_direction, settings.lighting.two_sided,
                         textures.iso_table_size, textures.table_lengths)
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
        shader.uniform_sampler("scene_depth", scene_depth)
        classification = settings.classification
        gradients = shading or mode != "DVR"   # central differences of the scalar texture
        if classification != "PRE_CLASSIFIED" or gradients:
            shader.uniform_sampler("volume_texture", textures.scalar)
        if mode != "ISOSURFACES":
            if classification == "PRE_CLASSIFIED":
                shader.uniform_sampler("classified_volume", textures.classified)
            elif classification == "PRE_INTEGRATED":
                shader.uniform_sampler("preintegration_table", textures.table)
            else:
                shader.uniform_sampler("transfer_function", textures.transfer_function)
        if mode != "DVR":
            shader.uniform_sampler("iso_table", textures.iso[0])
            shader.uniform_sampler("iso_weight", textures.iso[1])
        if plan.slab_count:
            batch.draw_instanced(shader, instance_start=0, instance_count=plan.slab_count)
        else:
            batch.draw(shader)
    finally:
        gpu.state.blend_set("NONE")

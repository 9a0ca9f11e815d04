# SPDX-License-Identifier: GPL-3.0-or-later
"""The drawing core: one volume, one camera, into the bound target. Shared by the render
engine and the viewport draw handler, so what tests check is what artists see."""

import numpy as np
import gpu
from gpu_extras.batch import batch_for_shader

from .. import gpu_shaders
from ..gpu_shaders import features, variants
from ..core import render_plan


def pack_params(variant, textures, settings, camera, object_matrix, plan):
    """The VolumeParams uniform block of ``variant`` as float32: every feature of the
    variant packs its own named fields (``gpu_shaders/features``)."""
    return variant.pack(features.DrawInputs(variant, textures, settings, camera,
                                            object_matrix, plan))


def _uniform_block(textures, settings, camera, object_matrix, plan, variant):
    params = pack_params(variant, textures, settings, camera, object_matrix, plan)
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

# SPDX-License-Identifier: GPL-3.0-or-later
"""What every volume draw has: the pixel's ray, the box and the scene depth (FRAME); the ray
caster's march (RAYCAST); the scalar texture (SCALAR)."""

import numpy as np

from ...core.volume_settings import CLASSIFICATIONS, MODES
from ..uniforms import Field
from . import Feature, Sampler, gpu_textures
from .lighting import LIGHTING

# The ray caster stops past this opacity.
EARLY_TERMINATION_ALPHA = 0.995


def _frame_values(inputs):
    camera, plan, textures = inputs.camera, inputs.plan, inputs.textures
    return dict(
        inverse_view_projection=np.linalg.inv(camera.view_projection),
        world_to_object=np.linalg.inv(np.asarray(inputs.object_matrix, dtype=np.float64)),
        eye=camera.eye, box_min=textures.box_min, box_size=textures.box_size,
        slab_plane=plan.slab_plane, viewport_width=camera.width,
        viewport_height=camera.height, perspective=0.0 if camera.is_orthographic else 1.0,
        slab_far_front=plan.farthest_front, slab_spacing=plan.slab_spacing,
        slab_count=plan.slab_count)


FRAME = Feature(
    "frame", applies=lambda v: True,
    defines=lambda v: dict(CLASSIFICATION=str(CLASSIFICATIONS.index(v.classification)),
                           MODE=str(MODES.index(v.mode))),
    samplers=lambda v: (Sampler(0, "DEPTH_2D", "scene_depth", None),),
    fields=lambda v: (
        Field("mat4", "inverse_view_projection", "clip -> world, for per-pixel rays and "
                                                 "scene depth"),
        Field("mat4", "world_to_object", "world -> the volume's box space"),
        Field("vec4", "eye", "xyz: world position of the eye (w unused)"),
        Field("vec4", "box_min", "xyz: box corner, box space (w unused)"),
        Field("vec4", "box_size", "xyz: box size, box space (w unused)"),
        Field("vec4", "slab_plane", "box-space plane q(p) = dot(xyz, p) + w, |grad q| = 1 "
                                    "world unit"),
        Field("float", "viewport_width", "target width in pixels"),
        Field("float", "viewport_height", "target height in pixels"),
        Field("float", "perspective", "1 perspective, 0 orthographic"),
        Field("float", "slab_far_front", "q of the farthest slab's front plane"),
        Field("float", "slab_spacing", "slab spacing in q units (0: fixed ray steps)"),
        Field("float", "slab_count", "slabs drawn")),
    pack=_frame_values,
    sources=("rays", "classification", "segment"))


def _march_values(inputs):
    plan = inputs.plan
    return dict(early_termination_alpha=EARLY_TERMINATION_ALPHA,
                max_segments=plan.max_segments, segment_length=plan.segment_length,
                jitter=1.0 if inputs.settings.jitter else 0.0,
                # a whole segment: the split ray caster's range holds half segments
                max_segment_length=plan.table_range[1] * (2.0 if plan.split else 1.0))


RAYCAST = Feature(
    "raycast", applies=lambda v: v.technique == "RAYCAST",
    fields=lambda v: (
        Field("float", "early_termination_alpha", "the ray caster stops past this opacity"),
        Field("float", "max_segments", "the ray caster's loop bound"),
        Field("float", "segment_length", "nominal segment length d"),
        Field("float", "jitter", "1: offset each pixel's first segment"),
        Field("float", "max_segment_length", "the ray caster's longest segment (the plan's "
                                             "range)")),
    pack=_march_values,
    sources=("march_state", "march_integration"))


def scalar_format(table_size, gradients=False):
    """Half floats resolve 2^-11 near s = 1: enough while table cells are >= 4x coarser.
    Gradients are differences of neighbouring scalars, which half floats would round to a
    few bits where the field varies slowly, so a scalar texture that gradients are taken
    from is R32F."""
    return "R16F" if table_size <= 256 and not gradients else "R32F"


def _build_scalar(textures, inputs):
    def refresh():
        data = inputs.data
        fmt = scalar_format(textures.table_size, inputs.variant.uses_gradient)
        textures.refresh("scalar", (data.key, fmt),
                         lambda: gpu_textures().volume_texture(data.scalar, format=fmt),
                         data.scalar.size * (2 if fmt == "R16F" else 4))
    refresh()
    return refresh   # again once the table is chosen: its size may need R32F


SCALAR = Feature(
    "scalar",
    # gradients are central differences of the scalar texture (gradient.glsl)
    applies=lambda v: v.classification != "PRE_CLASSIFIED" or LIGHTING.applies(v),
    flag="USES_SCALAR",
    samplers=lambda v: (Sampler(1, "FLOAT_3D", "volume_texture", "scalar"),),
    build=_build_scalar)

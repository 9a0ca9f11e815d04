# SPDX-License-Identifier: GPL-3.0-or-later
"""The three classifications of the DVR part (PRE_CLASSIFIED, POST_CLASSIFIED,
PRE_INTEGRATED), the midpoint split of the pre-integrated ray caster (SPLIT), and the
table-stack struct that the main table and the emission field's share (TABLE_STACK)."""

import numpy as np

from ...core.render_plan import TableLengths
from ..uniforms import Field, Struct
from . import Feature, Sampler, classifies, gpu_textures

# A pre-integration table stack over segment length, as a GLSL struct: the main table and
# the emission field's table are both one (table_stack.glsl looks layers up in it).
TABLE_STACK = Struct("TableStack", (
    Field("float", "size", "entries N per table axis"),
    Field("float", "layers", "layers of the stack"),
    Field("float", "first_length", "segment length of layer 0"),
    Field("float", "layer_spacing", "length step between layers (1 with one layer)")),
    "a pre-integration table stack over segment length")


def table_stack(size, lengths):
    """The TABLE_STACK members of a stack of ``size``² entries at ``lengths`` (a
    ``core.render_plan.TableLengths``)."""
    return dict(size=size, layers=lengths.count, first_length=lengths.first,
                layer_spacing=lengths.spacing or 1.0)


def _start_table(textures, inputs):
    return textures.start_table(inputs.tf, inputs.settings, inputs.plan, inputs.owner,
                                inputs.interactive)


PRE_INTEGRATED = Feature(
    "pre_integrated", applies=lambda v: classifies(v, "PRE_INTEGRATED"),
    samplers=lambda v: (Sampler(2, "FLOAT_2D_ARRAY", "preintegration_table", "table"),),
    fields=lambda v: (Field(TABLE_STACK, "main_stack", "the pre-integration table stack"),),
    pack=lambda inputs: dict(main_stack=table_stack(
        inputs.textures.table_size,
        inputs.textures.table_lengths or TableLengths.spanning(*inputs.plan.table_range))),
    sources=("table_stack",),
    build=_start_table)

SPLIT = Feature(
    "split", applies=lambda v: (bool(v.split) and v.technique == "RAYCAST"
                                and classifies(v, "PRE_INTEGRATED")),
    flag="SPLIT_SEGMENTS")


def classified_texture(scalar, tf):
    """Pre-classification: (emission density, extinction) per voxel, interpolated later."""
    rgba = np.concatenate([tf.emission_at(scalar), tf.extinction_at(scalar)[..., None]], axis=-1)
    return gpu_textures().volume_texture(rgba, format="RGBA32F")


def _build_classified(textures, inputs):
    data, tf = inputs.data, inputs.tf
    textures.refresh("classified", (data.key, tf.digest()),
                     lambda: classified_texture(data.scalar, tf), data.scalar.size * 16)


PRE_CLASSIFIED = Feature(
    "pre_classified", applies=lambda v: classifies(v, "PRE_CLASSIFIED"),
    samplers=lambda v: (Sampler(2, "FLOAT_3D", "classified_volume", "classified"),),
    build=_build_classified)

# Post-classification reads the transfer function from a 1D lookup this fine, so its error
# is the sampling of the ray, not the resolution of the lookup.
TRANSFER_FUNCTION_SAMPLES = 4096


def transfer_function_texture(tf, samples=TRANSFER_FUNCTION_SAMPLES):
    """(emission density, extinction) sampled finely: a 1-row texture for post-classification."""
    s = np.linspace(0.0, 1.0, samples)
    rgba = np.concatenate([tf.emission_at(s), tf.extinction_at(s)[:, None]], axis=1)
    return gpu_textures().float_texture((samples, 1), rgba, "RGBA32F")


def _build_transfer_function(textures, inputs):
    tf = inputs.tf
    textures.refresh("transfer_function", tf.digest(), lambda: transfer_function_texture(tf),
                     TRANSFER_FUNCTION_SAMPLES * 16)


POST_CLASSIFIED = Feature(
    "post_classified", applies=lambda v: classifies(v, "POST_CLASSIFIED"),
    samplers=lambda v: (Sampler(2, "FLOAT_2D", "transfer_function", "transfer_function"),),
    build=_build_transfer_function)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The emission field (EMISSION_FIELD): a second, purely emitting field with its own scalar
texture and table stack, combined with the main field per segment (pre-integrated
classification only)."""

from ..uniforms import Field
from . import Feature, Sampler, classifies
from .classification import TABLE_STACK, table_stack


def _build_emission(textures, inputs):
    textures.update_emission(inputs.data, inputs.emission_tf, inputs.settings, inputs.plan,
                             inputs.owner, inputs.interactive)


EMISSION = Feature(
    "emission", applies=lambda v: bool(v.emission) and classifies(v, "PRE_INTEGRATED"),
    flag="EMISSION_FIELD",
    samplers=lambda v: (Sampler(6, "FLOAT_3D", "emission_volume", "emission_scalar"),
                        Sampler(7, "FLOAT_2D_ARRAY", "emission_table", "emission_table")),
    fields=lambda v: (Field(TABLE_STACK, "emission_stack", "the emission field's table stack"),),
    pack=lambda inputs: dict(emission_stack=table_stack(
        inputs.textures.emission_table_size, inputs.textures.emission_table_lengths)),
    sources=("emission",),
    build=_build_emission)

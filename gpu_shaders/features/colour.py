# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-voxel colour (COLOUR_FIELD: a smoke's colour grids) tinting the main field's
colour, lit or not; isosurfaces alone have nothing to tint."""

from . import Feature, Sampler, gpu_textures


def _build_colour(textures, inputs):
    data = inputs.data
    if data.colour is None:
        raise ValueError(f"{inputs.owner}: the colour grids have no data")
    # half floats: RGB / A keeps 11 bits where the smoke is thin
    textures.refresh("colour", data.key,
                     lambda: gpu_textures().volume_texture(data.colour, format="RGBA16F"),
                     data.colour.size * 2)


COLOUR = Feature(
    "colour", applies=lambda v: bool(v.colour) and v.mode != "ISOSURFACES",
    flag="COLOUR_FIELD",
    samplers=lambda v: (Sampler(12, "FLOAT_3D", "colour_volume", "colour"),),
    build=_build_colour)

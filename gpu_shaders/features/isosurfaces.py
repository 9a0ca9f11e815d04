# SPDX-License-Identifier: GPL-3.0-or-later
"""The isosurface table (paper §5.3): the first surface a segment crosses, in one lookup for
any number of surfaces (ISOSURFACES: the Isosurfaces and Mixed modes)."""

from ..uniforms import Field
from . import Feature, Sampler, gpu_textures


def iso_textures(isosurfaces, size):
    """The isosurface table as two nearest-filtered textures: straight RGB + opacity of the
    first surface crossed, and the interpolation weight IP. ``isosurfaces``:
    ``core.shading.Isosurface`` values."""
    from ...core.isotable import build_iso_table
    table = build_iso_table([iso.value for iso in isosurfaces],
                            [iso.colour for iso in isosurfaces],
                            [iso.opacity for iso in isosurfaces], size)
    colour_opacity, weight = table.packed()
    make = gpu_textures().table_texture
    return (make(colour_opacity, "RGBA32F", filtered=False),
            make(weight, "R32F", filtered=False))


def _build_iso(textures, inputs):
    surfaces, size = inputs.settings.isosurfaces, textures.iso_table_size
    textures.refresh("iso", (surfaces, size), lambda: iso_textures(surfaces, size),
                     size ** 2 * 20)


ISOSURFACES = Feature(
    "isosurfaces", applies=lambda v: v.mode != "DVR",
    samplers=lambda v: (Sampler(4, "FLOAT_2D", "iso_table", "iso", 0),
                        Sampler(5, "FLOAT_2D", "iso_weight", "iso", 1)),
    fields=lambda v: (Field("float", "iso_table_size", "entries per axis of the isosurface "
                                                       "table"),),
    pack=lambda inputs: dict(iso_table_size=inputs.textures.iso_table_size),
    build=_build_iso)

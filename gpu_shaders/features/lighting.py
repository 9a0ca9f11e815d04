# SPDX-License-Identifier: GPL-3.0-or-later
"""Blinn–Phong lighting from the scalar's gradient (LIGHTING: every isosurface and a shaded
DVR part) and the switch that lights the DVR part with it (SHADING)."""

from ..uniforms import Field
from . import Feature
from .scattering import SCATTERING

SHADING = Feature(
    "shading",
    # scattering lights DVR in place of Blinn-Phong; isosurfaces alone have no DVR part
    applies=lambda v: (bool(v.shading) and v.mode != "ISOSURFACES"
                       and not SCATTERING.applies(v)),
    flag="SHADING")


def _blinn_phong_values(inputs):
    settings = inputs.settings
    ambient, diffuse, specular, shininess = settings.lighting_weights
    direction = settings.lighting.light_direction
    return dict(light_direction=(0.0, 0.0, 1.0) if direction is None else direction,
                two_sided=1.0 if settings.lighting.two_sided else 0.0, ambient=ambient,
                diffuse=diffuse, specular=specular, shininess=shininess,
                headlight=1.0 if direction is None else 0.0)


LIGHTING = Feature(
    "lighting", applies=lambda v: SHADING.applies(v) or v.mode != "DVR",
    flag="USES_GRADIENT",
    fields=lambda v: (
        Field("vec4", "light_direction", "xyz: world direction toward the light (w unused)"),
        Field("float", "two_sided", "1: normals face the viewer"),
        Field("float", "ambient", "Blinn-Phong ambient weight"),
        Field("float", "diffuse", "Blinn-Phong diffuse weight"),
        Field("float", "specular", "Blinn-Phong specular weight"),
        Field("float", "shininess", "Blinn-Phong exponent"),
        Field("float", "headlight", "1: the light is at the eye (light_direction unused)")),
    pack=_blinn_phong_values,
    sources=("gradient", "lighting"))

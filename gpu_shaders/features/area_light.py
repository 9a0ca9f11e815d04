# SPDX-License-Identifier: GPL-3.0-or-later
"""Area lights (AREA_LIGHTS): an area light's rectangle on each light's entry, and its
irradiance (area_light.glsl, one branch in lights.glsl); the model is
``core.scattering.Light`` (docs/design.md §10, the worked example of adding a light kind)."""

from ..uniforms import Field
from . import Feature
from .lights import lights_of_kind


def _area_values(light):
    if light.kind != "AREA":
        return dict(area_u=(0.0, 0.0, 0.0), area_v=(0.0, 0.0, 0.0))
    u, v = light.half_extents
    return dict(area_u=u, area_v=v)


AREA_LIGHTS = Feature(
    "area_lights", applies=lights_of_kind("AREA"), flag="AREA_LIGHTS",
    light_fields=(
        Field("vec4", "area_u", "xyz: an area light's half side along its local x, world "
                                "(w unused)"),
        Field("vec4", "area_v", "xyz: its half side along its local y (w unused)")),
    pack_light=_area_values,
    sources=("area_light",))

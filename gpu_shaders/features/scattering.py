# SPDX-License-Identifier: GPL-3.0-or-later
"""Single scattering of the scene's light (SCATTERING: core/scattering.py is the model, DVR
only, in place of Blinn–Phong): the medium's albedo and phase and the world's ambient; the
lights themselves are ``features.lights``."""

import numpy as np

from ..uniforms import Field
from . import Feature


def _medium_values(inputs):
    medium, lighting = inputs.settings.scattering, inputs.settings.scene_lighting
    from_ramp = medium.albedo is None
    return dict(object_to_world=np.asarray(inputs.object_matrix, dtype=np.float64),
                ambient_radiance=lighting.ambient,
                albedo=(0.0, 0.0, 0.0) if from_ramp else medium.albedo,
                anisotropy=medium.anisotropy, albedo_from_ramp=1.0 if from_ramp else 0.0)


SCATTERING = Feature(
    "scattering", applies=lambda v: bool(v.scattering) and v.mode == "DVR",
    flag="SCATTERING",
    fields=lambda v: (
        Field("mat4", "object_to_world", "the volume's box space -> world (where the lights "
                                         "are)"),
        Field("vec4", "ambient_radiance", "rgb: world light scattered unshadowed (w unused)"),
        Field("vec4", "albedo", "rgb: scattering albedo (w unused)"),
        Field("float", "anisotropy", "Henyey-Greenstein g"),
        Field("float", "albedo_from_ramp", "1: sigma_s is the ramp's emission, albedo "
                                           "unused")),
    pack=_medium_values,
    sources=("scattering",))

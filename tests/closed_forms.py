# SPDX-License-Identifier: GPL-3.0-or-later
"""Closed forms of lit media that the CPU reference (tests/core) and the renderer
(tests/gpu) are both held to, bpy-free. The model they solve is core/scattering.py's."""

import math

import numpy as np

from preintegrated_volumes.core.scattering import henyey_greenstein


def oblique_sun_closed_form(albedo, sigma, thickness, strength, zenith, g):
    """Single scattering from a homogeneous slab (extinction s, thickness L, albedo a) under
    a sun at ``zenith`` from the vertical (mu = cos zenith), seen straight down by an
    orthographic camera. At depth z below the top face the sun's light has come z / mu
    through the slab and the scattered light goes z back up to the camera, so

        L_out = int_0^L a s E p(-mu) exp(-s z / mu) exp(-s z) dz
              = a E p(-mu) mu (1 - exp(-s L (1 + 1 / mu))) / (1 + mu)

    with p the Henyey-Greenstein phase at cos theta = dot(toward the sun, view) = -mu
    (alpha = 1 - exp(-s L)). At mu = 1 it is a s E p(-1) (1 - exp(-2 s L)) / (2 s)."""
    mu = math.cos(zenith)
    return (np.asarray(albedo) * strength * henyey_greenstein(-mu, g) * mu
            * -math.expm1(-sigma * thickness * (1.0 + 1.0 / mu)) / (1.0 + mu))

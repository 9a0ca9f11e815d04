# SPDX-License-Identifier: GPL-3.0-or-later
"""Six-way lightmaps as Unity's VFX Graph reads them, bpy-free (docs/design.md §11).

**Layout** (Unity's *Six-way Smoke Lit*, two RGBA images): map **A** holds R = right,
G = top, B = back, A = the colour pass's alpha; map **B** holds R = left, G = bottom,
B = front, A = the emission. Each lighting channel is the luminance (Rec. 709 Y) of the
frame lit by one sun of strength π from that side, with the scene's lights and world off and
nothing emitting: a white Lambertian surface facing a sun of irradiance π has radiance 1,
so a map value is the frame's radiance per unit of Unity's light intensity.

**Directions are the camera's** (Blender camera space: the camera looks along -Z, +Y up):
right = light coming from +X, top = from +Y, back = from -Z (behind the effect, shining
toward the camera), left = -X, bottom = -Y, front = +Z (from the camera's side).
``SIDES`` lists them in channel order (A's RGB, then B's RGB); :func:`toward_light` is the
camera-space unit vector toward the light of each.

**Unity's shading model** (HDRP ``SixWaySmokeLit.hlsl`` ``EvaluateBSDF``, no colour
absorption): for a light arriving from unit direction ``L`` (toward the light) in the
particle's frame (x right, y up, z away from the camera: z = -Z of Blender's camera),
``weights = L >= 0 ? rightTopBack : leftBottomFront`` per component and the lighting is
``dot(L², weights) × light colour`` (the directional lobe of each axis is its cosine
squared; the six squared cosines of any direction sum to 1). :func:`unity_lighting`
evaluates it from the two maps for a camera-space direction, so it can be held against a
direct render of the frame under a sun from that direction.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SIDES", "SUN_STRENGTH", "toward_light", "unity_lighting", "unity_frame"]

SIDES = ("right", "top", "back", "left", "bottom", "front")
SUN_STRENGTH = math.pi

_TOWARD = {"right": (1.0, 0.0, 0.0), "top": (0.0, 1.0, 0.0), "back": (0.0, 0.0, -1.0),
           "left": (-1.0, 0.0, 0.0), "bottom": (0.0, -1.0, 0.0), "front": (0.0, 0.0, 1.0)}


def toward_light(side):
    """Camera-space unit vector from the effect toward the light of ``side``."""
    if side not in _TOWARD:
        raise ValueError(f"unknown six-way side {side!r}; expected one of {SIDES}")
    return np.asarray(_TOWARD[side])


def unity_frame(toward):
    """A camera-space direction toward the light as Unity's particle frame holds it: x right,
    y up, z away from the camera (Blender camera space's -Z)."""
    toward = np.asarray(toward, dtype=np.float64)
    norm = float(np.linalg.norm(toward))
    if not norm > 0.0:
        raise ValueError("the light direction must be a non-zero vector")
    x, y, z = toward / norm
    return np.array([x, y, -z])


def unity_lighting(map_a, map_b, toward, colour=1.0):
    """What Six-way Smoke Lit draws (H, W) from map A's and B's RGB (straight or
    premultiplied alike) for one light toward camera-space ``toward`` of intensity
    ``colour``: ``dot(L², L >= 0 ? A.rgb : B.rgb) · colour``."""
    local = unity_frame(toward)
    a = np.asarray(map_a, dtype=np.float64)[..., :3]
    b = np.asarray(map_b, dtype=np.float64)[..., :3]
    weights = np.where(local >= 0.0, a, b)
    return (weights * (local * local)).sum(axis=-1) * colour

# SPDX-License-Identifier: GPL-3.0-or-later
"""Screen-space motion vectors of a flipbook, bpy-free (docs/design.md §11, *Motion*).

**What a tile's motion is.** The motion of the medium seen at a pixel from its frame to the
next, in the tile's UV units per flipbook frame (a whole tile is 1), alpha-weighted along
the view ray where several depths overlap. A point ``p`` of the medium moves to
``p' = N · p + v · Δt``: ``v`` the data's velocity (a simulation's velocity grid, a
generator's seen velocity) in world units per second, ``Δt`` one flipbook frame
(``frame_step / fps``), ``N`` the object's own motion over that time (its world matrix at
the next frame times the inverse of this frame's); its motion is
``project(p') - project(p)`` divided by the tile's size in pixels (:func:`screen_motion`).

**Conventions** (how the two channels are stored; :func:`to_convention`):

- ``unity``: u to the right, v up (texture V grows upward). VFX Graph's Flipbook Motion
  Blend decodes it as it is.
- ``sidefx``: u to the right, v down (Houdini's Labs motion vectors; Unreal's and Houdini's
  shaders flip green).

**Encoding** (8-bit images): ``RG = motion / scale · 0.5 + 0.5`` (0.5 is still), ``scale``
(the largest component over the sheet) recorded in the sidecar; :func:`decode` inverts it.

**Interpolation** (:func:`flipbook_blend`) is VFX Graph's Flipbook Motion Blend
(``VFXCommon.hlsl``, ``GetFlipbookMotionVectors`` and ``SampleTexture(VFXSampler2D,
VFXUVData)``): at blend ``b`` between frames A and B, with each frame's decoded motion
``m_A``, ``m_B`` read at the fragment's own UV,
``lerp(A(uv - m_A(uv)·b), B(uv + m_B(uv)·(1 - b)), b)`` (VFX Graph multiplies its Motion
Vector Scale by the inverse flipbook size to go from a tile's UV to the atlas's, so the
texture holds tile UV units, as here). A plain crossfade is the same with zero motion.

**Dilation.** Outside the medium there is no motion, yet the blend reads a frame at
``uv - m·b``: where the medium is about to arrive it would read nothing. :func:`dilate`
extends the motion of covered pixels outward into transparent ones (alpha-weighted means of
covered neighbours, ring by ring), as motion-vector exporters do, so edges move too.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CONVENTIONS", "screen_motion", "moved_points", "to_convention", "encode",
           "decode", "motion_scale", "dilate", "bilinear", "flipbook_blend"]

CONVENTIONS = ("unity", "sidefx")
COVERED = 1.0 / 255.0   # alpha below one 8-bit step carries no motion of its own


def moved_points(points, velocity=None, seconds=0.0, object_motion=None):
    """Where world ``points`` (..., 3) are one flipbook frame later: moved by the object's
    own motion ``object_motion`` (4x4, next world matrix @ inverse of this one; None: still)
    and by ``velocity`` (..., 3, world units per second) over ``seconds``."""
    points = np.asarray(points, dtype=np.float64)
    moved = points
    if object_motion is not None:
        matrix = np.asarray(object_motion, dtype=np.float64)
        moved = points @ matrix[:3, :3].T + matrix[:3, 3]
    if velocity is not None:
        moved = moved + np.asarray(velocity, dtype=np.float64) * float(seconds)
    return moved


def screen_motion(points, moved, camera):
    """(du, dv) per point (..., 2): the motion from ``points`` to ``moved`` (world, (..., 3))
    on ``camera``'s image in its UV units (the whole image is 1; u right, v up)."""
    before = camera.project(points)[..., :2]
    after = camera.project(moved)[..., :2]
    return (after - before) / np.array([camera.width, camera.height], dtype=np.float64)


def _check_convention(convention):
    if convention not in CONVENTIONS:
        raise ValueError(f"motion convention must be one of {CONVENTIONS}, got {convention!r}")


def to_convention(motion, convention):
    """Motion (..., 2) in u-right, v-up tile UV as ``convention`` stores it (an involution:
    the same call converts back)."""
    _check_convention(convention)
    motion = np.array(motion, dtype=np.float64)
    if convention == "sidefx":
        motion[..., 1] = -motion[..., 1]
    return motion


def motion_scale(motion, alpha):
    """The encoding's scale: the largest motion component over the covered pixels (at
    least 1e-6, so a still sheet still decodes to 0)."""
    motion = np.asarray(motion, dtype=np.float64)
    covered = np.asarray(alpha) >= COVERED
    peak = float(np.abs(motion[covered]).max()) if covered.any() else 0.0
    return max(peak, 1e-6)


def encode(motion, scale):
    """RG in [0, 1] of ``motion`` (..., 2): ``motion / scale · 0.5 + 0.5``."""
    return np.clip(np.asarray(motion, dtype=np.float64) / float(scale) * 0.5 + 0.5, 0.0, 1.0)


def decode(rg, scale):
    """Motion (..., 2) of stored ``rg`` in [0, 1]: ``(rg · 2 - 1) · scale``."""
    return (np.asarray(rg, dtype=np.float64)[..., :2] * 2.0 - 1.0) * float(scale)


def dilate(motion, alpha, rings=4):
    """``motion`` (H, W, 2) with its transparent pixels (alpha below one 8-bit step) filled
    from their covered neighbours, ``rings`` pixels outward: each ring takes the
    alpha-weighted mean of the already known pixels among its 8 neighbours."""
    motion = np.array(motion, dtype=np.float64)
    weight = np.where(np.asarray(alpha) >= COVERED, np.asarray(alpha, dtype=np.float64), 0.0)
    known = weight > 0.0
    motion[~known] = 0.0
    for _ring in range(int(rings)):
        if known.all():
            break
        padded_w = np.pad(weight * known, 1)
        padded_m = np.pad(motion * (weight * known)[..., None], ((1, 1), (1, 1), (0, 0)))
        total_w = np.zeros(weight.shape)
        total_m = np.zeros(motion.shape)
        height, width = weight.shape
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if dy == 0 and dx == 0:
                    continue
                total_w += padded_w[1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
                total_m += padded_m[1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
        fill = ~known & (total_w > 0.0)
        motion[fill] = total_m[fill] / total_w[fill][:, None]
        weight = np.where(fill, total_w / 8.0, weight)
        known = known | fill
    return motion


def bilinear(image, x, y):
    """``image`` (H, W, C) at pixel coordinates ``x``, ``y`` (centres at integers; row 0 at
    the bottom as the arrays here), clamped to the image's edge."""
    image = np.asarray(image, dtype=np.float64)
    height, width = image.shape[:2]
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, width - 1.0)
    y = np.clip(np.asarray(y, dtype=np.float64), 0.0, height - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), width - 2 if width > 1 else 0)
    y0 = np.minimum(np.floor(y).astype(np.int64), height - 2 if height > 1 else 0)
    x1, y1 = np.minimum(x0 + 1, width - 1), np.minimum(y0 + 1, height - 1)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    return ((image[y0, x0] * (1 - fx) + image[y0, x1] * fx) * (1 - fy)
            + (image[y1, x0] * (1 - fx) + image[y1, x1] * fx) * fy)


def flipbook_blend(frame_a, frame_b, motion_a, motion_b, blend):
    """VFX Graph's Flipbook Motion Blend of two tiles (H, W, C) at ``blend`` in [0, 1]:
    ``motion_a``/``motion_b`` (H, W, 2) are each frame's decoded motion in tile UV units per
    frame, u right, v up (the ``unity`` convention; None: a plain crossfade)."""
    frame_a, frame_b = np.asarray(frame_a), np.asarray(frame_b)
    height, width = frame_a.shape[:2]
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    b = float(blend)

    def read(frame, motion, sign, amount):
        if motion is None:
            return np.asarray(frame, dtype=np.float64)
        motion = np.asarray(motion, dtype=np.float64)
        return bilinear(frame, xs + sign * motion[..., 0] * amount * width,
                        ys + sign * motion[..., 1] * amount * height)

    first = read(frame_a, motion_a, -1.0, b)
    second = read(frame_b, motion_b, 1.0, 1.0 - b)
    return first * (1.0 - b) + second * b

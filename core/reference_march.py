# SPDX-License-Identifier: GPL-3.0-or-later
"""The march of the CPU reference renderers (``core.reference``, ``core.reference_media``).

One march, over pieces: a piece is a per-ray interval ``[t_a, t_b)``; pieces are given in
ray order (front to back per ray) with what each contributes, and :func:`march_pieces`
composites them all into one image's colour and optical depth. ``render_reference`` marches
one piece per ray (its clipped box interval), ``render_media`` the pieces of constant media
between box entries and exits.

Quadrature
----------
Each step of length ``dt`` (the final partial step uses the exact remaining length) is a
homogeneous segment with ``tau`` and ``E`` taken at its midpoint::

    alpha_i = -expm1(-tau dt),   C_i = E dt · phi(tau dt),   phi(x) = -expm1(-x) / x

(``phi -> 1`` as ``tau -> 0``, so no division by ``tau`` or ``alpha``), composited front to
back with the transmittance accumulated as ``exp(-Σ tau dt)``. The midpoint rule makes the
scheme second order in ``dt`` where the integrand is smooth; a constant integrand (Beer–
Lambert box) is exact at any step. Rays start at ``max(t_box_enter, 0)`` (a camera inside
the box works), clipped by default to the camera's near/far planes as a GPU would be, and
stop at the box exit or at an optional scene ``depth`` (world-space distance along the ray
from the ray origin). Rays are retired once their transmittance drops below
``min_transmittance`` (1e-7 by default: the truncation error is below 1e-7 times the
brightest emitted colour).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .camera import Camera
from .volume import VolumeGrid, trilinear_clamped

__all__ = [
    "CLASSIFICATIONS",
    "EmissionAbsorptionTF",
    "PixelRays",
    "check_classification",
    "composite_over",
    "default_step",
    "field_sampler",
    "march_pieces",
    "march_step",
    "ray_box_interval",
    "ray_intervals",
    "segment_events",
    "marched_image",
]

CLASSIFICATIONS = ("continuous", "pre_classified")


class EmissionAbsorptionTF(Protocol):
    """What the reference renderer needs from a transfer function (duck-typed)."""

    def extinction_at(self, s: np.ndarray) -> np.ndarray:  # tau, same shape as s
        ...

    def emission_at(self, s: np.ndarray) -> np.ndarray:  # emission density, s.shape + (3,)
        ...


def default_step(volume: VolumeGrid) -> float:
    """The converged default step: 1/32 of the smallest world-space voxel edge.

    (1/16 is enough for smooth transfer functions, but a Fig. 10 random high-frequency
    ramp needs 1/32 to stay within 1e-3 of the limit; see core.reference's docstring.)
    """
    return float(np.min(volume.world_voxel_size)) / 32.0


def march_step(step, volumes) -> float:
    """The world-space step: ``step``, or by default the smallest ``default_step`` of
    ``volumes``; ValueError unless positive."""
    dt = min(default_step(v) for v in volumes) if step is None else float(step)
    if not dt > 0.0:
        raise ValueError("step must be positive")
    return dt


def _slab(origin, direction, lo, hi):
    """Per-ray [t_enter, t_exit] of the axis-aligned box [lo, hi] (inputs (N, 3))."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / direction
        ta = (lo - origin) * inv
        tb = (hi - origin) * inv
    t_lo = np.minimum(ta, tb)
    t_hi = np.maximum(ta, tb)
    # A ray parallel to a slab is inside it for all t or for none (avoids 0 * inf = nan).
    parallel = direction == 0.0
    inside = (origin >= lo) & (origin <= hi)
    t_lo = np.where(parallel, np.where(inside, -np.inf, np.inf), t_lo)
    t_hi = np.where(parallel, np.where(inside, np.inf, -np.inf), t_hi)
    return t_lo.max(axis=-1), t_hi.min(axis=-1)


def ray_box_interval(volume: VolumeGrid, origins, directions):
    """World-space ray distances ``(t_enter, t_exit)`` of the volume box (any object matrix).

    The test runs in texture space, where the box is [0, 1]^3 and ``t`` is unchanged
    because the affine map keeps the ray parameter. ``t_exit <= t_enter`` means a miss.
    """
    origins = np.asarray(origins, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    w2t = volume.world_to_texture
    uo = origins @ w2t[:3, :3].T + w2t[:3, 3]
    ud = directions @ w2t[:3, :3].T
    shape = origins.shape[:-1]
    t0, t1 = _slab(uo.reshape(-1, 3), ud.reshape(-1, 3), 0.0, 1.0)
    return t0.reshape(shape), t1.reshape(shape)


def ray_intervals(volume: VolumeGrid, camera: Camera, depth=None, clip_to_frustum=True):
    """Per-pixel integration interval ``(t_start, t_end)`` (H, W); empty where ``t_end <= t_start``.

    ``t_start = max(box entry, 0[, near plane])``, ``t_end = min(box exit[, far plane][, depth])``.
    """
    origins, directions = camera.rays()
    t0, t1 = ray_box_interval(volume, origins, directions)
    t0 = np.maximum(t0, 0.0)
    if clip_to_frustum:
        c0, c1 = camera.ray_clip_range(directions)
        t0 = np.maximum(t0, c0)
        t1 = np.minimum(t1, c1)
    if depth is not None:
        depth = np.asarray(depth, dtype=np.float64)
        if depth.shape != t0.shape:
            raise ValueError(f"depth must have shape {t0.shape}, got {depth.shape}")
        t1 = np.minimum(t1, depth)
    return t0, t1


def composite_over(rgba, background) -> np.ndarray:
    """Premultiplied ``rgba`` (..., 4) over a background.

    ``background``: RGB (opaque, alpha 1) or premultiplied RGBA, a single colour or an
    image broadcastable to ``rgba``. Returns premultiplied RGBA (alpha 1 for an opaque
    background, as a render over a world colour gives).
    """
    rgba = np.asarray(rgba, dtype=np.float64)
    bg = np.asarray(background, dtype=np.float64)
    if bg.shape[-1] == 3:
        bg = np.concatenate([bg, np.ones(bg.shape[:-1] + (1,))], axis=-1)
    if bg.shape[-1] != 4:
        raise ValueError("background must be RGB or RGBA")
    return rgba + (1.0 - rgba[..., 3:4]) * bg


def _phi(x):
    """(1 - exp(-x)) / x with the x -> 0 limit (segment emission weight)."""
    small = x < 1e-6
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x, -np.expm1(-safe) / safe)


def _classified_grid(volume: VolumeGrid, tf) -> np.ndarray:
    """Per-voxel (tau, E_r, E_g, E_b), float64 (nx, ny, nz, 4)."""
    s = volume.data.astype(np.float64)
    tau = np.asarray(tf.extinction_at(s), dtype=np.float64)
    emission = np.asarray(tf.emission_at(s), dtype=np.float64)
    return np.concatenate([tau[..., None], emission], axis=-1)


class PixelRays:
    """Per-pixel rays in voxel-index space, ``idx(t) = io + t * idv``, and their intervals."""

    def __init__(self, volume, camera, depth, clip_to_frustum):
        origins, directions = camera.rays()
        t_start, t_end = ray_intervals(volume, camera, depth=depth, clip_to_frustum=clip_to_frustum)
        self.t_start, self.t_end = t_start.ravel(), t_end.ravel()
        w2t = volume.world_to_texture
        n = np.array(volume.shape, dtype=np.float64)
        self.origins = origins.reshape(-1, 3)
        self.directions = directions.reshape(-1, 3)
        self.io = (self.origins @ w2t[:3, :3].T + w2t[:3, 3]) * n - 0.5
        self.idv = (self.directions @ w2t[:3, :3].T) * n
        self.view = -self.directions  # unit, toward the eye

    def boundaries(self, active, first_step, k_chunk, dt):
        """Step boundaries ``t_k = min(t_start + k dt, t_end)``, k = first..first+K, (R, K+1)."""
        return _boundaries(self.t_start, self.t_end, active, first_step, k_chunk, dt)

    def index_points(self, rays, t):
        """Voxel-index points of rays ``rays`` (broadcast to ``t``) at distances ``t``."""
        return self.io[rays] + t[..., None] * self.idv[rays]


def _boundaries(t_start, t_end, active, first_step, k_chunk, dt):
    """Step boundaries ``t_k = min(t_start + k dt, t_end)`` of rays ``active``, k = first..first+K, (R, K+1)."""
    ks = first_step + np.arange(k_chunk + 1, dtype=np.float64)
    return np.minimum(t_start[active, None] + ks[None, :] * dt, t_end[active, None])


def field_sampler(volume, tf, classification):
    """``sample(idx) -> (tau, E)`` at voxel-index points ``idx`` (..., 3) of ``volume``.

    ``"continuous"``: the field, then the TF; ``"pre_classified"``: the classified voxels
    ``(tau, E)`` interpolated trilinearly.
    """
    if classification == "continuous":
        grid = volume.data

        def sample(idx):
            s = trilinear_clamped(grid, idx)
            return (np.asarray(tf.extinction_at(s), dtype=np.float64),
                    np.asarray(tf.emission_at(s), dtype=np.float64))
    else:
        grid = _classified_grid(volume, tf)

        def sample(idx):
            sampled = trilinear_clamped(grid, idx)
            return sampled[..., 0], sampled[..., 1:]
    return sample


def segment_events(tau, emission, length):
    """Homogeneous segments: optical depth ``tau dt`` and colour ``E dt phi(tau dt)`` at unit transmittance."""
    od = tau * length
    return od, emission * (length * _phi(od))[..., None]


def _march(t_start, t_end, dt, events, colour, optical_depth, max_log_t, max_chunk_samples):
    """March every ray over ``[t_start, t_end)`` front to back, accumulating in place.

    All active rays advance in lockstep (same step index); ``events(active, tb)`` turns the
    step boundaries ``tb`` (R, K+1) of rays ``active`` into events ``(od (R, E), col (R, E, 3))``
    in ray order. ``colour`` (N, 3) and ``optical_depth`` (N,) hold what lies in front
    (``T = exp(-optical_depth)``); rays already past ``max_log_t`` are not marched.
    """
    active = np.flatnonzero((t_end > t_start) & ~(optical_depth > max_log_t))
    first_step = 0  # lockstep: all active rays are at the same step index
    while active.size:
        k_chunk = int(max(1, min(256, max_chunk_samples // active.size)))
        tb = _boundaries(t_start, t_end, active, first_step, k_chunk, dt)
        ev_od, ev_col = events(active, tb)
        # Front-to-back: transmittance in front of each event = exp(-exclusive cumulative depth)
        # (no subtraction, so an opaque surface's infinite depth stays exact).
        cum = np.cumsum(ev_od, axis=1)
        od_before = optical_depth[active, None] + np.concatenate([np.zeros((active.size, 1)), cum[:, :-1]], axis=1)
        weight = np.exp(-od_before)
        colour[active] += np.einsum("re,rec->rc", weight, ev_col)
        optical_depth[active] += cum[:, -1]

        first_step += k_chunk
        done = (t_start[active] + first_step * dt >= t_end[active]) | (optical_depth[active] > max_log_t)
        active = active[~done]

def march_pieces(pieces, dt, n_rays, min_transmittance, max_chunk_samples):
    """Colour (N, 3) and optical depth (N,) of ``n_rays`` rays marched over ``pieces``.

    ``pieces``: ``(t_start, t_end, events)`` per piece, in ray order (front to back per
    ray), each marched from its own start at step ``dt`` (see :func:`_march` for
    ``events``); a ray is retired once its transmittance drops below
    ``min_transmittance``.
    """
    colour = np.zeros((n_rays, 3))
    optical_depth = np.zeros(n_rays)  # accumulated ∫ tau dt (+ surfaces); T = exp(-optical_depth)
    max_log_t = -np.log(min_transmittance)
    for t_start, t_end, events in pieces:
        _march(t_start, t_end, dt, events, colour, optical_depth, max_log_t, max_chunk_samples)
    return colour, optical_depth


def marched_image(colour, optical_depth, camera: Camera, background=None) -> np.ndarray:
    """The marched rays as the image, float32 ``(H, W, 4)`` premultiplied, row 0 bottom,
    over ``background`` when given (:func:`composite_over`)."""
    alpha = -np.expm1(-optical_depth)
    image = np.concatenate([colour, alpha[:, None]], axis=-1).reshape(camera.height, camera.width, 4)
    if background is not None:
        image = composite_over(image, background)
    return image.astype(np.float32)


def check_classification(classification):
    key = str(classification).lower()
    if key == "post_classified":
        key = "continuous"
    if key not in CLASSIFICATIONS:
        raise ValueError(f"classification must be one of {CLASSIFICATIONS}, got {classification!r}")
    return key

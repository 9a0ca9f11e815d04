"""CPU reference renderer: the converged emission-absorption integral, in numpy.

What it computes
----------------
For every pixel ray (``Camera.rays()``: row 0 = bottom row) it integrates, inside the
volume box,

    C = ∫ E(s(x(t))) · exp(-∫_0^t tau(s(x(t'))) dt') dt,      alpha = 1 - exp(-∫ tau dt)

with ``s`` the trilinear, clamp-to-edge reconstruction of ``VolumeGrid`` (exactly what a GL
3D texture with linear filtering returns) and the transfer function applied per sample
(``classification="continuous"``, the limit of post-classification with infinitely many
samples: the "true" image every GPU technique is compared against). ``E`` is the emission
density ``tf.emission_at(s)`` (``tau * c`` in the ``tau_c`` model) and ``tau`` the extinction
``tf.extinction_at(s)`` in 1/world unit. Output: float32 ``(H, W, 4)`` premultiplied,
scene-linear RGBA.

``classification="pre_classified"`` instead classifies every voxel first and interpolates
the classified ``(tau, E)`` trilinearly (opacity-weighted colour interpolation, what a GPU
does with premultiplied RGBA voxels); it is the converged image of the pre-classified model,
useful to separate "model error" from "sampling error" of a GPU pre-classified render.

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

Measured convergence (reproduce with ``convergence_study()``): 64x64 perspective view
(eye (5, -20, 3) -> origin, 40° fov) of 16^3 voxels of size 1, ``core.transfer``
``TransferFunction.from_ramp(..., extinction=1)``; "change" = max abs difference over all
RGBA channels between the image at ``dt`` and at ``2 dt``, "error" = max abs difference to
the image at ``dt = 1/256`` voxel:

====================================  =======  =======  =======  =======  =======  =======
``dt`` (voxels)                        1/2      1/4      1/8      1/16     1/32     1/64
====================================  =======  =======  =======  =======  =======  =======
smooth: sphere_distance, soft ramp
  change                                 --    2.1e-03  6.1e-04  1.7e-04  3.4e-05  9.4e-06
  error                                2.0e-03 6.2e-04  1.5e-04  3.1e-05  9.1e-06  2.2e-06
Fig. 10: spherical_harmonic, random 24-stop ramp
  change                                 --    1.2e-01  4.6e-02  1.0e-02  4.1e-03  8.4e-04
  error                                1.0e-01 4.6e-02  1.0e-02  3.6e-03  7.9e-04  1.7e-04
====================================  =======  =======  =======  =======  =======  =======

Each halving divides the error by ~4 (second order). The default step,
``default_step(volume) = min(world voxel edge) / 32``, is within 1e-5 (smooth) and 8e-4
(Fig. 10 high-frequency ramp, the worst pixel) of the limit, under the 1e-3 target; a
smooth ramp is converged to 1.5e-4 already at 1/8 voxel. Runtime at the default step on
2 CPU cores (numpy 2.x, Fig. 10 case, real TF): 64x64 0.5 s, 512x512 33 s (the time grows
with pixels x steps; about half of it is TF evaluation). For 64^3+ volumes at 512x512 pass a
coarser ``step`` and state its measured change on halving.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .camera import Camera
from .volume import VolumeGrid, trilinear_clamped

__all__ = [
    "EmissionAbsorptionTF",
    "default_step",
    "ray_box_interval",
    "ray_intervals",
    "render_reference",
    "beer_lambert_box",
    "composite_over",
    "convergence_study",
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
    ramp needs 1/32 to stay within 1e-3 of the limit; see the module docstring.)
    """
    return float(np.min(volume.world_voxel_size)) / 32.0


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


def render_reference(
    volume: VolumeGrid,
    tf: EmissionAbsorptionTF,
    camera: Camera,
    step: float | None = None,
    classification: str = "continuous",
    background=None,
    depth=None,
    clip_to_frustum: bool = True,
    min_transmittance: float = 1e-7,
    max_chunk_samples: int = 1 << 16,
) -> np.ndarray:
    """Converged emission-absorption image, float32 ``(H, W, 4)`` premultiplied, row 0 bottom.

    volume: ``VolumeGrid``. tf: any object with ``extinction_at(s)`` (tau, 1/world unit) and
    ``emission_at(s)`` (emission density, ``(..., 3)``). camera: ``Camera``.
    step: world-space step (default ``default_step(volume)``, converged to < 1e-3).
    classification: ``"continuous"`` (TF per sample, the true image; alias
    ``"post_classified"``) or ``"pre_classified"`` (TF per voxel, then interpolated).
    background: optional RGB (opaque) or premultiplied RGBA composited behind the volume.
    depth: optional (H, W) world-space ray distances where rays stop, measured from the ray
    origin (the eye for perspective, the near plane for orthographic; convert a GL depth
    buffer with ``Camera.depth_buffer_to_distance``); ``inf`` for no geometry. clip_to_frustum: start/stop at the near/far planes like a GPU.
    """
    mode = classification.lower()
    if mode == "post_classified":
        mode = "continuous"
    if mode not in CLASSIFICATIONS:
        raise ValueError(f"classification must be one of {CLASSIFICATIONS}, got {classification!r}")
    dt = default_step(volume) if step is None else float(step)
    if not dt > 0.0:
        raise ValueError("step must be positive")

    height, width = camera.height, camera.width
    origins, directions = camera.rays()
    t_start, t_end = ray_intervals(volume, camera, depth=depth, clip_to_frustum=clip_to_frustum)
    t_start, t_end = t_start.ravel(), t_end.ravel()

    # March in voxel-index space: idx(t) = io + t * idv, with t the world distance.
    w2t = volume.world_to_texture
    n = np.array(volume.shape, dtype=np.float64)
    io = (origins.reshape(-1, 3) @ w2t[:3, :3].T + w2t[:3, 3]) * n - 0.5
    idv = (directions.reshape(-1, 3) @ w2t[:3, :3].T) * n

    grid = volume.data if mode == "continuous" else _classified_grid(volume, tf)

    colour = np.zeros((height * width, 3))
    optical_depth = np.zeros(height * width)  # accumulated ∫ tau dt; T = exp(-optical_depth)
    active = np.flatnonzero(t_end > t_start)
    max_log_t = -np.log(min_transmittance)
    first_step = 0  # lockstep: all active rays are at the same step index
    while active.size:
        k_chunk = int(max(1, min(256, max_chunk_samples // active.size)))
        ks = first_step + np.arange(k_chunk, dtype=np.float64)
        t0 = t_start[active]
        t1 = t_end[active]
        seg_a = t0[:, None] + ks[None, :] * dt
        seg_b = np.minimum(seg_a + dt, t1[:, None])
        seg_len = np.maximum(seg_b - seg_a, 0.0)  # zero past the ray's end
        t_mid = 0.5 * (seg_a + np.maximum(seg_b, seg_a))
        pts = io[active, None, :] + t_mid[..., None] * idv[active, None, :]

        sampled = trilinear_clamped(grid, pts)
        if mode == "continuous":
            tau = np.asarray(tf.extinction_at(sampled), dtype=np.float64)
            emission = np.asarray(tf.emission_at(sampled), dtype=np.float64)
        else:
            tau, emission = sampled[..., 0], sampled[..., 1:]

        seg_od = tau * seg_len
        # Transmittance in front of each segment: exp of the exclusive cumulative depth.
        od_before = optical_depth[active, None] + np.cumsum(seg_od, axis=1) - seg_od
        weight = np.exp(-od_before) * seg_len * _phi(seg_od)
        colour[active] += np.einsum("rk,rkc->rc", weight, emission)
        optical_depth[active] = od_before[:, -1] + seg_od[:, -1]

        first_step += k_chunk
        done = (t0 + first_step * dt >= t1) | (optical_depth[active] > max_log_t)
        active = active[~done]

    alpha = -np.expm1(-optical_depth)
    image = np.concatenate([colour, alpha[:, None]], axis=-1).reshape(height, width, 4)
    if background is not None:
        image = composite_over(image, background)
    return image.astype(np.float32)


def beer_lambert_box(
    volume: VolumeGrid,
    camera: Camera,
    tau: float,
    colour,
    depth=None,
    background=None,
    clip_to_frustum: bool = True,
) -> np.ndarray:
    """Closed form for a homogeneous box (constant ``tau``, colour ``c``, ``tau_c`` model).

    ``alpha = 1 - exp(-tau L)``, ``rgb = c * alpha`` with ``L`` the chord length inside the
    box (after near/far clipping and the optional ``depth`` stop). float32 (H, W, 4).
    """
    t0, t1 = ray_intervals(volume, camera, depth=depth, clip_to_frustum=clip_to_frustum)
    chord = np.maximum(t1 - t0, 0.0)
    alpha = -np.expm1(-float(tau) * chord)
    rgb = np.asarray(colour, dtype=np.float64)[None, None, :3] * alpha[..., None]
    image = np.concatenate([rgb, alpha[..., None]], axis=-1)
    if background is not None:
        image = composite_over(image, background)
    return image.astype(np.float32)


def convergence_study(volume: VolumeGrid, tf, camera: Camera, steps, **kwargs):
    """Render at each step and return ``[(step, max_abs_change_vs_previous_step), ...]``.

    The first entry has ``None`` (nothing to compare with). Used to produce the table in
    the module docstring; ``steps`` should be decreasing (e.g. halving).
    """
    results, previous = [], None
    for dt in steps:
        image = render_reference(volume, tf, camera, step=dt, **kwargs).astype(np.float64)
        change = None if previous is None else float(np.max(np.abs(image - previous)))
        results.append((float(dt), change))
        previous = image
    return results

# SPDX-License-Identifier: GPL-3.0-or-later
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
The march of :mod:`core.reference_march`: the midpoint rule per step, composited front to
back, rays clipped to the box, the near/far planes and an optional ``depth``, retired below
``min_transmittance``.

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

Isosurfaces, shading and mixed mode
-----------------------------------
The lighting model (gradients, normals, Blinn-Phong factor ``f``) is defined in
``core.shading``; this renderer applies it as follows.

* ``mode="DVR"`` (default): the integral above. With ``shading=True`` every sample's emission
  density is multiplied by ``f(n)`` at that sample (``E -> E f``; ``tau`` untouched, so alpha
  does not change); ``f = 1`` where ``|g_w| < 1e-6``. ``isosurfaces`` are ignored.
* ``mode="ISOSURFACES"``: no emission-absorption (``tf`` may be ``None``); only surfaces.
* ``mode="MIXED"``: DVR (shaded if ``shading``) and surfaces composited in ray order.

An ``Isosurface(value, colour, opacity)`` is an infinitely thin layer: wherever the
continuous field ``s(t)`` along the ray crosses ``value`` (either direction) it composites
the premultiplied ``(C f(n) opacity, opacity)`` at the crossing point, ``n`` from the
trilinearly interpolated gradient grid at that point. Surfaces are always lit.

Exact crossings: the march keeps the fine step; its boundaries are
``t_k = min(t_start + k dt, t_end)``. Between consecutive boundary samples ``s0 = s(t_k)``,
``s1 = s(t_k+1)`` the field is taken as linear and every isovalue in the half-open interval
(``[s0, s1)`` ascending, ``(s1, s0]`` descending, empty if ``s0 == s1``: closed at the front,
open at the back, as ``core.isotable``) is crossed at ``frac = (v - s0) / (s1 - s0)``, in
ray order (sorted by ``frac``; several per step are all drawn). A value met exactly on a
sample is drawn once, also when the ray only touches it and turns back. The step is then
split: DVR sub-step from the front to the first crossing, surface, sub-step to the next
crossing, ..., sub-step to the back, each sub-step homogeneous at its own midpoint (field,
TF and shading sampled there). Steps without crossings are exactly the plain DVR steps, so
``MIXED`` without (enabled) surfaces equals ``DVR`` bit for bit. An opaque surface sets the
transmittance to exactly 0. Disabled surfaces are ignored; of equal values only the first
listed is drawn (the isosurface table's rule). ``isosurface_crossings`` returns the same
crossings (pixel, t, surface, position, gradient, normal) for tests.

Measured (tests/test_reference_iso.py): 32^3 ``sphere_distance`` (box [-1, 1]^3), sphere
``r = 1 - v``: crossings within 0.031 voxel of the analytic sphere for ``v = 0.5`` (r = 8
voxels; the limit is the trilinear reconstruction of ``r``, reached already at 1/4 voxel;
0.040 at one step per voxel), normals within 0.18 degrees of radial. Step-induced crossing
error (vs dt = 1/128 voxel, non-grazing rays): 0.068 voxel at dt = 1 voxel, 8e-4 at the
default 1/32 (first order where a step straddles a cell face: the trilinear field has
kinks there). Opaque head-on pole: ``C (ambient + diffuse + specular)`` to 1e-7; other
pixels ``C f(n_radial)`` to 1.0e-3 (normal error). Convergence, 16^3 sphere, soft ramp,
three surfaces (0.4 / 0.6 / 1.0 opaque), light (1, -1, 2), 32x32: max change on halving
(cost on 2 CPU cores)

=============================  =======  =======  =======  =======  =======
``dt`` (voxels)                 1/8      1/16     1/32     1/64     (cost, 1/32)
=============================  =======  =======  =======  =======  =======
ISOSURFACES                    3.0e-03  4.6e-04  1.9e-04  7.3e-05  0.13 s
MIXED, shaded DVR              4.6e-03  2.3e-03  1.2e-03  5.7e-04  0.47 s
MIXED, unshaded DVR            2.7e-03  3.1e-04  1.7e-04  2.9e-05
=============================  =======  =======  =======  =======  =======

Shaded DVR converges to first order only with ``two_sided`` *and* a fixed light direction:
the flip ``n -> -n`` where ``n.V`` changes sign inside the volume makes ``f`` jump there
(``max(n.L, 0)`` is not symmetric unless ``L = V``), which the midpoint rule resolves to
O(dt). It is part of the model; use ``step = default_step / 2`` for < 1e-3 in that case.
(Shaded DVR alone, same case, change at 1/32: 1.2e-3 with this light, 1.1e-4 with the
headlight, 5.3e-5 one-sided.) At a step of a voxel or more, small or grazed surfaces are
missed where both crossings fall in one step (image changes up to 0.6 at 1/2 voxel in the
case above): pass a fine step. Cost: as DVR plus one scalar sample per step boundary for
the crossings, three gradient channels per sample when shading, and the split sub-steps.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .camera import Camera
from .reference_march import (
    EmissionAbsorptionTF,
    PixelRays,
    check_classification,
    composite_over,
    field_sampler,
    march_pieces,
    march_step,
    ray_intervals,
    segment_events,
    marched_image,
)
from .shading import (
    Isosurface,
    Lighting,
    gradient_grid,
    object_gradient_to_world,
    shading_factor,
    surface_normals,
)
from .volume import VolumeGrid, trilinear_clamped

__all__ = [
    "render_reference",
    "isosurface_crossings",
    "IsoCrossings",
    "MODES",
    "beer_lambert_box",
    "convergence_study",
]



MODES = ("DVR", "ISOSURFACES", "MIXED")


class _SurfaceSet:
    """Enabled isosurfaces as arrays sorted by value (equal values: the first listed wins)."""

    def __init__(self, isosurfaces):
        items = []
        for index, surface in enumerate(() if isosurfaces is None else isosurfaces):
            if not isinstance(surface, Isosurface):
                surface = Isosurface(float(surface))
            if surface.enabled:
                items.append((surface.value, index, surface))
        items.sort(key=lambda item: (item[0], item[1]))  # stable: first listed first
        unique = []
        for item in items:
            if not unique or item[0] != unique[-1][0]:
                unique.append(item)
        self.values = np.array([v for v, _, _ in unique], dtype=np.float64)
        self.source = np.array([i for _, i, _ in unique], dtype=np.int64)
        self.colours = np.array([s.colour for _, _, s in unique], dtype=np.float64).reshape(-1, 3)
        self.opacities = np.array([s.opacity for _, _, s in unique], dtype=np.float64)

    def __len__(self):
        return int(self.values.size)


def _segment_crossings(s0, s1, values):
    """Isovalue crossings of linear segments ``s0 -> s1`` (arrays of one shape), in ray order.

    Ascending segments (``s0 < s1``) cross every value in ``[s0, s1)``, descending ones every
    value in ``(s1, s0]`` (closed at the front, open at the back, as ``core.isotable``);
    ``s0 == s1`` crosses nothing. ``values`` ascending and unique. Returns ``counts``
    (crossings per segment, ``s0.shape``) and, per crossing ordered by (flat segment index,
    position along it): ``segment`` (flat index), ``j`` (its rank inside the segment),
    ``which`` (index into ``values``) and ``fraction`` in [0, 1] (``(v - s0) / (s1 - s0)``).
    """
    shape = np.shape(s0)
    s0 = np.asarray(s0, dtype=np.float64).ravel()
    s1 = np.asarray(s1, dtype=np.float64).ravel()
    asc, desc = s1 > s0, s1 < s0
    lo = np.where(asc, np.searchsorted(values, s0, side="left"), np.searchsorted(values, s1, side="right"))
    hi = np.where(asc, np.searchsorted(values, s1, side="left"), np.searchsorted(values, s0, side="right"))
    counts = np.where(asc | desc, hi - lo, 0)
    segment = np.repeat(np.arange(s0.size), counts)
    starts = np.cumsum(counts) - counts
    j = np.arange(segment.size) - np.repeat(starts, counts)
    which = np.where(asc[segment], lo[segment] + j, hi[segment] - 1 - j)
    a, b = s0[segment], s1[segment]
    fraction = np.clip((values[which] - a) / (b - a), 0.0, 1.0) if segment.size else np.zeros(0)
    return counts.reshape(shape), segment, j, which, fraction


def _check_mode(mode):
    key = str(mode).upper()
    if key not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return key


def render_reference(
    volume: VolumeGrid,
    tf: EmissionAbsorptionTF | None,
    camera: Camera,
    step: float | None = None,
    classification: str = "continuous",
    background=None,
    depth=None,
    clip_to_frustum: bool = True,
    min_transmittance: float = 1e-7,
    max_chunk_samples: int = 1 << 16,
    mode: str = "DVR",
    shading: bool = False,
    lighting: Lighting | None = None,
    isosurfaces=(),
) -> np.ndarray:
    """Converged reference image, float32 ``(H, W, 4)`` premultiplied, row 0 bottom.

    volume: ``VolumeGrid``. tf: any object with ``extinction_at(s)`` (tau, 1/world unit) and
    ``emission_at(s)`` (emission density, ``(..., 3)``); may be ``None`` for
    ``mode="ISOSURFACES"``. camera: ``Camera``.
    step: world-space step (default ``default_step(volume)``, converged to < 1e-3).
    classification: ``"continuous"`` (TF per sample, the true image; alias
    ``"post_classified"``) or ``"pre_classified"`` (TF per voxel, then interpolated).
    background: optional RGB (opaque) or premultiplied RGBA composited behind the volume.
    depth: optional (H, W) world-space ray distances where rays stop, measured from the ray
    origin (the eye for perspective, the near plane for orthographic; convert a GL depth
    buffer with ``Camera.depth_buffer_to_distance``); ``inf`` for no geometry. clip_to_frustum: start/stop at the near/far planes like a GPU.
    mode: ``"DVR"`` (emission-absorption only; ``isosurfaces`` ignored), ``"ISOSURFACES"``
    (isosurfaces only, no emission-absorption) or ``"MIXED"`` (both, in ray order).
    shading: light the DVR emission (``E * f(n)`` per sample; DVR and MIXED).
    lighting: ``core.shading.Lighting`` (default ``Lighting()``), used by shaded DVR and by
    isosurfaces (always lit). isosurfaces: sequence of ``core.shading.Isosurface`` (a bare
    number is a white opaque surface); disabled ones are ignored, of equal values only the
    first listed is drawn.
    """
    cls_mode = check_classification(classification)
    render_mode = _check_mode(mode)
    dvr = render_mode != "ISOSURFACES"
    if dvr and tf is None:
        raise ValueError(f"mode {render_mode!r} needs a transfer function")
    dt = march_step(step, [volume])
    if lighting is None:
        lighting = Lighting()
    surfaces = _SurfaceSet(isosurfaces if render_mode != "DVR" else ())
    shade_dvr = dvr and bool(shading)

    rays = PixelRays(volume, camera, depth, clip_to_frustum)
    sample = field_sampler(volume, tf, cls_mode) if dvr else None
    gradients = gradient_grid(volume.data, volume.voxel_size) if (shade_dvr or len(surfaces)) else None
    w2o = volume.world_to_object

    def lit(r, idx):
        """Lighting factor f at voxel-index points ``idx`` of rays ``r`` (broadcast)."""
        g_world = object_gradient_to_world(trilinear_clamped(gradients, idx), w2o)
        return shading_factor(g_world, rays.view[r], lighting)

    def dvr_segments(r, t_mid, length):
        """Homogeneous segments at midpoints: optical depth and colour at unit transmittance."""
        idx = rays.index_points(r, t_mid)
        tau, emission = sample(idx)
        if shade_dvr:
            emission = emission * lit(r, idx)[..., None]
        return segment_events(tau, emission, length)

    def events(active, tb):
        seg_a = tb[:, :-1]
        seg_len = tb[:, 1:] - seg_a  # zero past the ray's end
        t_mid = 0.5 * (seg_a + tb[:, 1:])
        r_col = active[:, None]
        if dvr:
            ev_od, ev_col = dvr_segments(r_col, t_mid, seg_len)
        else:
            ev_od, ev_col = np.zeros(seg_len.shape), np.zeros(seg_len.shape + (3,))
        if len(surfaces):
            s_b = trilinear_clamped(volume.data, rays.index_points(r_col, tb))
            counts, seg, j, which, frac = _segment_crossings(s_b[:, :-1], s_b[:, 1:], surfaces.values)
            if seg.size:
                ev_od, ev_col = _insert_surfaces(
                    ev_od, ev_col, counts, seg, j, which, frac, seg_a, seg_len, active, surfaces,
                    lit, rays, dvr_segments if dvr else None,
                )
        return ev_od, ev_col

    colour, optical_depth = march_pieces([(rays.t_start, rays.t_end, events)], dt,
                                         camera.height * camera.width, min_transmittance,
                                         max_chunk_samples)
    return marched_image(colour, optical_depth, camera, background)


def _insert_surfaces(ev_od, ev_col, counts, seg, j, which, frac, seg_a, seg_len, active, surfaces, lit, rays, dvr_segments):
    """Split the steps that contain crossings: DVR part, surface, DVR part, ... in ray order.

    Input events are one per step ``(R, K)``; the output has, per ray, the steps without a
    crossing unchanged and every step with ``c`` crossings replaced by ``2c + 1`` events
    (``c + 1`` homogeneous DVR sub-steps sampled at their midpoints and ``c`` surfaces),
    padded with empty events to a common length.
    """
    n_rays, k_steps = counts.shape
    cum = np.cumsum(counts, axis=1)
    offset = np.arange(k_steps)[None, :] + 2 * (cum - counts)  # event slot of each step's first event
    n_events = int(k_steps + 2 * cum[:, -1].max())
    out_od = np.zeros((n_rays, n_events))
    out_col = np.zeros((n_rays, n_events, 3))
    plain_r, plain_k = np.nonzero(counts == 0)
    out_od[plain_r, offset[plain_r, plain_k]] = ev_od[plain_r, plain_k]
    out_col[plain_r, offset[plain_r, plain_k]] = ev_col[plain_r, plain_k]

    # Surfaces: seg is the flat (r, k) index, in the same row-major order as np.nonzero.
    x_r, x_k = np.divmod(seg, k_steps)
    t_cross = seg_a[x_r, x_k] + frac * seg_len[x_r, x_k]
    rays_global = active[x_r]
    f = lit(rays_global, rays.index_points(rays_global, t_cross))
    opacity = surfaces.opacities[which]
    slot = offset[x_r, x_k] + 2 * j + 1
    with np.errstate(divide="ignore"):
        out_od[x_r, slot] = -np.log1p(-opacity)  # opacity 1 -> inf (exact opaque)
    out_col[x_r, slot] = surfaces.colours[which] * (f * opacity)[:, None]

    if dvr_segments is not None:
        g_r, g_k = np.nonzero(counts > 0)
        c = counts[g_r, g_k]
        first_x = np.cumsum(c) - c  # index of each step's first crossing in the crossing list
        group = np.repeat(np.arange(g_r.size), c + 1)
        part = np.arange(group.size) - np.repeat(np.cumsum(c + 1) - (c + 1), c + 1)
        last = frac.size - 1
        f_start = np.where(part == 0, 0.0, frac[np.clip(first_x[group] + part - 1, 0, last)])
        f_end = np.where(part == c[group], 1.0, frac[np.clip(first_x[group] + part, 0, last)])
        p_r, p_k = g_r[group], g_k[group]
        length = (f_end - f_start) * seg_len[p_r, p_k]
        t_mid = seg_a[p_r, p_k] + 0.5 * (f_start + f_end) * seg_len[p_r, p_k]
        od, col = dvr_segments(active[p_r], t_mid, length)
        slot = offset[p_r, p_k] + 2 * part
        out_od[p_r, slot] = od
        out_col[p_r, slot] = col
    return out_od, out_col


class IsoCrossings(NamedTuple):
    """All isosurface crossings of a camera's rays, ordered by (pixel, t)."""

    pixel: np.ndarray     # int (m,): flat pixel index, row-major over (H, W), row 0 bottom
    t: np.ndarray         # (m,): world distance from the ray origin
    surface: np.ndarray   # int (m,): index into the ``isosurfaces`` argument
    position: np.ndarray  # (m, 3): world-space crossing point
    gradient: np.ndarray  # (m, 3): world-space interpolated gradient there
    normal: np.ndarray    # (m, 3): shading normal (``surface_normals``; zero if undefined)


def isosurface_crossings(
    volume: VolumeGrid,
    camera: Camera,
    isosurfaces,
    step: float | None = None,
    depth=None,
    clip_to_frustum: bool = True,
    two_sided: bool = True,
    max_chunk_samples: int = 1 << 16,
) -> IsoCrossings:
    """The crossings ``render_reference`` composites (same march, same rules), for tests/tools.

    ``isosurfaces``: ``Isosurface`` objects or bare values. No early ray termination: every
    crossing inside the ray interval is reported.
    """
    dt = march_step(step, [volume])
    surfaces = _SurfaceSet(isosurfaces)
    rays = PixelRays(volume, camera, depth, clip_to_frustum)
    gradients = gradient_grid(volume.data, volume.voxel_size)
    parts = []
    active = np.flatnonzero(rays.t_end > rays.t_start)
    first_step = 0
    while active.size and len(surfaces):
        k_chunk = int(max(1, min(256, max_chunk_samples // active.size)))
        tb = rays.boundaries(active, first_step, k_chunk, dt)
        s_b = trilinear_clamped(volume.data, rays.index_points(active[:, None], tb))
        _, seg, _, which, frac = _segment_crossings(s_b[:, :-1], s_b[:, 1:], surfaces.values)
        x_r, x_k = np.divmod(seg, k_chunk)
        t = tb[x_r, x_k] + frac * (tb[x_r, x_k + 1] - tb[x_r, x_k])
        parts.append((active[x_r], t, surfaces.source[which]))
        first_step += k_chunk
        active = active[rays.t_start[active] + first_step * dt < rays.t_end[active]]
    if parts:
        pixel, t, surface = (np.concatenate(p) for p in zip(*parts))
    else:
        pixel, t, surface = np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
    order = np.lexsort((t, pixel))
    pixel, t, surface = pixel[order], t[order], surface[order]
    position = rays.origins[pixel] + t[:, None] * rays.directions[pixel]
    idx = rays.index_points(pixel, t)
    gradient = object_gradient_to_world(trilinear_clamped(gradients, idx).reshape(-1, 3), volume.world_to_object)
    normal = surface_normals(gradient, rays.view[pixel], two_sided)
    return IsoCrossings(pixel, t, surface, position, gradient, normal)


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

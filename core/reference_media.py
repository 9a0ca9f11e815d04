# SPDX-License-Identifier: GPL-3.0-or-later
"""CPU reference for several media along one ray: overlapping volumes, fields of one volume.

Model
-----
A scene is a sequence of ``Medium(volume, tf)``: a ``VolumeGrid`` (its box, placement and
scalar field ``s_k``) and a transfer function as ``render_reference`` takes
(``extinction_at``, ``emission_at``). Inside medium ``k``'s box it contributes
``tau_k(s_k(x))`` and ``e_k(s_k(x))``; outside its box nothing. Along a ray the media add:

    sigma_t(x) = sum_k tau_k(s_k(x)),      E(x) = sum_k e_k(s_k(x))

and the image is the emission-absorption integral of ``render_reference`` with these
(``C = ∫ E exp(-∫ sigma_t)``, ``alpha = 1 - exp(-∫ sigma_t)``), premultiplied, float32
``(H, W, 4)``, row 0 bottom, with the same camera, near/far clipping, ``depth`` stop and
``background`` rules. The image depends only on what occupies space: not on the order of
``media`` (the sums commute) nor on how an object's transform and grid place a field.

Two fields of one volume (fire: density absorbs, flame emits) are two media whose
``VolumeGrid`` s share the box: ``co_located(volume, other_data)`` places another grid
(any resolution) in ``volume``'s box and transform. Give each field its own TF, e.g.
``Medium(density, tf with emission 0)`` and ``Medium(flame, tf with extinction 0)``;
one grid in two media splits one TF into parts (checked equal to the whole in the tests).

Quadrature
----------
The one march of ``core.reference_march`` (``march_pieces``: the midpoint rule per step,
segments composited front to back, early termination at ``min_transmittance``) runs over the union
of the media's clipped box intervals, split at every box entry and exit: per ray the sorted
entries and exits cut it into pieces inside which the set of media is constant; pieces no
medium covers (gaps) are skipped, and each covered piece is marched from its own start,
``t_k = min(t_a + k dt, t_b)``, sampling only the media that cover it. So a step never
straddles a box face: piecewise-homogeneous media are exact at any step (Beer–Lambert with
the summed extinction in overlaps), and one medium is exactly ``render_reference`` (one
piece, the same boundaries and samples: equal bit for bit).

Measured convergence (the ball in a fog box of ``tests/core/test_reference_media.py``: a
16^3 ``sphere_distance`` ball, voxel 1/16, soft ramp, extinction 8, off-centre inside a
random 4^3 fog box [-1, 1]^3 with a linear ramp, extinction 0.8; 32x32 perspective);
"change" = max abs RGBA difference to the image at twice the step, "error" to the image
at 1/256 ball voxel; runtime on 2 shared CPU cores:

==================  =======  =======  =======  =======  =======  =======
``dt`` (ball voxels)  1/4      1/8      1/16     1/32     1/64     1/128
==================  =======  =======  =======  =======  =======  =======
change                --     1.6e-04  3.7e-05  1.2e-05  3.8e-06  1.0e-06
error               1.7e-04  3.6e-05  8.7e-06  3.0e-06  8.3e-07  1.8e-07
time                0.06 s   0.04 s   0.08 s   0.12 s   0.20 s   0.34 s
==================  =======  =======  =======  =======  =======  =======

Second order (the faces are cuts, so no step straddles one); the default step, the
smallest medium's ``default_step`` (1/32 of its smallest voxel), changes by 1.2e-5 on
halving here. Cost: as ``render_reference`` per medium sample, plus one lockstep march
per piece (at most ``2M - 1``).

Single scattering (``core.scattering``): a medium with ``scattering`` (a
``ScatteringMedium``) emits nothing; its source is ``sigma_s (sum_i E_i p_i T_i + L_amb)``
with the scene's ``lighting`` (a ``SceneLighting``), ``T_i`` from a shadow ray per sample
toward each light through *every* medium (so one volume shadows another), marched by the
midpoint rule at ``shadow_step`` (default: the view step) from the sample to where the ray
leaves the last box (a sun) or reaches the light. Cost: a shadow march per view sample and
light, ``~(box / shadow_step)`` samples each.

A per-voxel colour (``Medium.colour``, a smoke's colour grids): an RGBA array ``[x, y, z, 4]``
on the medium's own voxels whose RGB is premultiplied by its A, read as Cycles reads a
fluid domain's ``color`` attribute: both interpolated trilinearly, then ``rgb / a`` where
``a > 1e-6`` (else ``rgb``). It multiplies the medium's source per channel: the scattering
coefficient ``sigma_s`` of a scattering medium (Principled Volume's Color x Color Attribute),
the emission of one that emits; extinction is unchanged (a black Absorption Color).

Not covered: shading, isosurfaces and ``MIXED`` (``render_reference`` alone has them);
fields of one volume are separate grids, each trilinearly sampled in its own index space.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from .camera import Camera
from .reference_march import (
    EmissionAbsorptionTF,
    PixelRays,
    check_classification,
    field_sampler,
    march_pieces,
    march_step,
    ray_box_interval,
    segment_events,
    marched_image,
)
from .volume import VolumeGrid, trilinear_clamped

__all__ = ["Medium", "colour_at", "co_located", "media_pieces", "optical_depth_toward", "render_media"]


class Medium(NamedTuple):
    """One participating medium: a placed scalar field and its transfer function; with
    ``scattering`` (a ``core.scattering.ScatteringMedium``) it scatters the scene's lights
    instead of emitting; ``colour``: its per-voxel colour (RGBA ``[x, y, z, 4]`` on the
    field's voxels, RGB premultiplied by A; see the module docstring), or None."""

    volume: VolumeGrid
    tf: EmissionAbsorptionTF
    scattering: object = None
    colour: object = None


def colour_at(colour, index):
    """The per-voxel colour (..., 3) at voxel-index points ``index`` (..., 3): RGB and A
    interpolated trilinearly, then RGB / A where A > 1e-6 (Cycles' rule for an RGBA volume
    attribute)."""
    rgba = trilinear_clamped(colour, index)
    alpha = rgba[..., 3:4]
    return np.where(alpha > 1e-6, rgba[..., :3] / np.maximum(alpha, 1e-6), rgba[..., :3])


def _check_colour(medium):
    if medium.colour is None:
        return
    colour = np.asarray(medium.colour)
    if colour.shape != tuple(medium.volume.shape) + (4,):
        raise ValueError(f"a medium's colour must be RGBA on its voxels "
                         f"{tuple(medium.volume.shape) + (4,)}, got {colour.shape}")
    if not np.all(np.isfinite(colour)):
        raise ValueError("a medium's colour must be finite")


def optical_depth_toward(media, points, light, step, chunk=1 << 15):
    """Optical depth (P,) from world ``points`` (P, 3) toward ``light`` through every medium
    of ``media``, by the midpoint rule at ``step`` (world units) from each point to where the
    shadow ray leaves each box or reaches the light."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    depth = np.zeros(points.shape[0])
    samplers = [(m.volume, field_sampler(m.volume, m.tf, "continuous")) for m in media]
    for start in range(0, points.shape[0], chunk):
        p = points[start:start + chunk]
        to_light, distance = light.toward(p)
        for volume, sample in samplers:
            t0, t1 = ray_box_interval(volume, p, to_light)
            t0, t1 = np.maximum(t0, 0.0), np.minimum(t1, distance)
            length = np.maximum(t1 - t0, 0.0)
            count = np.ceil(length / step).astype(np.int64)
            most = int(count.max()) if count.size else 0
            if most == 0:
                continue
            dt = length / np.maximum(count, 1)
            n = np.array(volume.shape, dtype=np.float64)
            w2t = volume.world_to_texture
            for k in range(most):
                live = k < count
                t = t0[live] + (k + 0.5) * dt[live]
                world = p[live] + t[:, None] * to_light[live]
                index = (world @ w2t[:3, :3].T + w2t[:3, 3]) * n - 0.5
                tau, _emission = sample(index)
                depth[start:start + chunk][live] += tau * dt[live]
    return depth


def co_located(volume: VolumeGrid, data) -> VolumeGrid:
    """Another field ``data[x, y, z]`` in the same box and transform as ``volume``.

    The voxel size is the box divided by ``data``'s resolution, so a field of another
    resolution (an up-resolved flame beside a coarse density) covers the same box.
    """
    data = np.asarray(data)
    if data.ndim != 3:
        raise ValueError(f"data must be 3D [x, y, z], got shape {data.shape}")
    same = tuple(data.shape) == tuple(volume.shape)
    voxel_size = volume.voxel_size if same else volume.box_size / np.array(data.shape, dtype=np.float64)
    return VolumeGrid(data, voxel_size=voxel_size, object_matrix=volume.object_matrix)


def media_pieces(intervals_start, intervals_end):
    """Cut each ray's media intervals into pieces of constant media.

    ``intervals_start``/``intervals_end``: (M, N) per medium and ray (empty where
    ``end <= start``). Returns ``(a, b, covers)``: piece bounds (P, N) in ray order,
    ``P = 2M - 1``, and ``covers`` (M, P, N), whether medium ``k`` fills piece ``p``.
    Pieces no medium covers (gaps, padding) are empty (``b == a`` or ``inf``).
    """
    t0 = np.asarray(intervals_start, dtype=np.float64)
    t1 = np.asarray(intervals_end, dtype=np.float64)
    hit = t1 > t0
    t0 = np.where(hit, t0, np.inf)  # a miss adds no cut and covers nothing
    t1 = np.where(hit, t1, np.inf)
    cuts = np.sort(np.concatenate([t0, t1], axis=0), axis=0)
    a, b = cuts[:-1], cuts[1:]
    covers = (t0[:, None] <= a[None]) & (b[None] <= t1[:, None]) & (b > a)[None]
    b = np.where(covers.any(axis=0), b, a)
    return a, b, covers


def _scattered(media, medium, marcher, rays, t, tau, emission, lighting, shadow_step):
    """The scattering source sigma_s (sum_i E_i p_i T_i + L_amb) at ray samples ``t`` (R, K)
    of ``rays`` (``ScatteringMedium.coefficient`` gives sigma_s from the TF's values)."""
    points = marcher.origins[rays][:, None, :] + t[..., None] * marcher.directions[rays][:, None, :]
    directions = np.broadcast_to(marcher.directions[rays][:, None, :], points.shape)
    flat = points.reshape(-1, 3)
    transmittances = [np.exp(-optical_depth_toward(media, flat, light, shadow_step)).reshape(
        t.shape) for light in lighting.lights]
    source = lighting.source(points, directions, medium.scattering, transmittances)
    return medium.scattering.coefficient(tau, emission) * source


def render_media(
    media: Sequence[Medium],
    camera: Camera,
    step: float | None = None,
    classification: str = "continuous",
    background=None,
    depth=None,
    clip_to_frustum: bool = True,
    min_transmittance: float = 1e-7,
    max_chunk_samples: int = 1 << 16,
    lighting=None,
    shadow_step: float | None = None,
) -> np.ndarray:
    """Converged image of several media, float32 ``(H, W, 4)`` premultiplied, row 0 bottom.

    media: ``Medium(volume, tf[, scattering])`` items (a sequence of pairs works). step:
    world-space step (default: the smallest ``default_step`` of the media).
    ``classification``, ``background``, ``depth``, ``clip_to_frustum``,
    ``min_transmittance``: as ``render_reference``. ``lighting``: the
    ``core.scattering.SceneLighting`` scattering media see (required when one scatters);
    ``shadow_step``: the shadow rays' step (default ``step``).
    With one medium the result equals ``render_reference(volume, tf, camera, ...)`` exactly.
    """
    media = [Medium(*m) for m in media]
    if not media:
        raise ValueError("render_media needs at least one medium")
    for medium in media:
        if not isinstance(medium.volume, VolumeGrid):
            raise TypeError(f"a medium's volume must be a VolumeGrid, got {type(medium.volume).__name__}")
        if medium.tf is None:
            raise ValueError("every medium needs a transfer function")
        _check_colour(medium)
    cls_mode = check_classification(classification)
    dt = march_step(step, [m.volume for m in media])
    scattering = any(m.scattering is not None for m in media)
    if scattering and lighting is None:
        raise ValueError("a scattering medium needs the scene's lighting")
    if scattering and cls_mode != "continuous":
        raise ValueError("scattering media are sampled continuously (no pre-classification)")
    shadow_dt = dt if shadow_step is None else float(shadow_step)

    rays = [PixelRays(m.volume, camera, depth, clip_to_frustum) for m in media]
    samplers = [field_sampler(m.volume, m.tf, cls_mode) for m in media]
    a, b, covers = media_pieces([r.t_start for r in rays], [r.t_end for r in rays])

    def events_in(cover):
        """The events of the media ``cover`` (M,) says fill a piece."""
        def events(active, tb):
            seg_len = tb[:, 1:] - tb[:, :-1]  # zero past the piece's end
            t_mid = 0.5 * (tb[:, :-1] + tb[:, 1:])
            tau = np.zeros(seg_len.shape)
            emission = np.zeros(seg_len.shape + (3,))
            for medium, marcher, sample, inside in zip(media, rays, samplers, cover):
                sub = inside[active]
                if not sub.any():
                    continue
                index = marcher.index_points(active[sub, None], t_mid[sub])
                tau_k, e_k = sample(index)
                tau[sub] += tau_k
                if medium.scattering is not None:
                    e_k = _scattered(media, medium, marcher, active[sub], t_mid[sub], tau_k,
                                     e_k, lighting, shadow_dt)
                if medium.colour is not None:
                    e_k = e_k * colour_at(medium.colour, index)
                emission[sub] += e_k
            return segment_events(tau, emission, seg_len)
        return events

    pieces = [(a[p], b[p], events_in(covers[:, p])) for p in range(a.shape[0])]
    colour, optical_depth = march_pieces(pieces, dt, camera.height * camera.width,
                                         min_transmittance, max_chunk_samples)
    return marched_image(colour, optical_depth, camera, background)

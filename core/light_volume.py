# SPDX-License-Identifier: GPL-3.0-or-later
"""Light-transmittance volumes: for every voxel centre of a volume, the transmittance toward
one light through the volume itself (its self-shadowing), bpy-free (docs/design.md §10).

Computed by a sweep, not by a shadow ray per voxel: slices are taken across the grid axis
most aligned with the direction toward the light, starting at the slice nearest the light.
The optical depth of a voxel is the depth at the point where its ray toward the light
crosses the previous slice (bilinear in that slice) plus the trapezoid of the extinction
over the one-slice step::

    tau[k](v) = tau[k-1](v + o) + (sigma[k](v) + sigma[k-1](v + o)) / 2 * h

with ``o`` the in-slice offset of that crossing and ``h`` the world length of the step.
Each voxel costs one bilinear lookup per light, so a 128³ volume and a sun take ~0.25 s in
numpy on this 2-core machine (against ~N shadow-ray samples per voxel). Its error against
shadow rays (``reference_media.optical_depth_toward``) is the repeated bilinear
interpolation (a blur of the shadow along the light) and the trapezoid rule: on a 24³ blob
of optical depth ~3.5, transmittance off by 4e-3 to 1.6e-2 weighted by extinction, worst
for a point light inside the box (``tests/core/test_light_volume.py``).

A sun has one direction and so one offset for every voxel; a point or spot light has one
per voxel, and when it lies within the grid's range along the sweep axis the grid is swept
from the light's slice outward both ways. Rays that leave the box sideways between two
slices see no further medium.

Other volumes' shadows (``caster_transmittance``) come from shadow rays through them at the
centres of a coarse grid over the receiving volume (at most ``CASTER_EDGE`` per edge),
resampled linearly and multiplied in: a shadow from another volume is as sharp as that
grid.
"""

from __future__ import annotations

import math

import numpy as np

from .volume import VolumeGrid

CASTER_EDGE = 24

__all__ = ["caster_transmittance", "coarse_extinction", "extinction_grid",
           "light_transmittance", "resample_linear"]


def extinction_grid(volume: VolumeGrid, tf) -> np.ndarray:
    """sigma_t at the voxel centres (float64, the grid's shape). A ramp transfer function's
    knots go through numpy's interp (several times faster than the general right-continuous
    lookup, and equal to it except exactly on a jump, which shadows cannot see)."""
    knots, values = getattr(tf, "knots", None), getattr(tf, "knot_tau", None)
    hold = getattr(tf, "_hold_until", None)
    if knots is not None and values is not None and hold is not None:
        s = np.clip(volume.data, 0.0, 1.0)
        sigma = np.interp(s, knots, values)
        return np.where(s <= hold, values[0], sigma) if hold >= 0.0 else sigma
    return np.asarray(tf.extinction_at(volume.data.astype(np.float64)), dtype=np.float64)


def _bilinear(plane, a, b, edge):
    """``plane`` sampled bilinearly at continuous in-slice indices (a, b) (same shapes),
    with ``edge`` one voxel beyond the border voxels (a ray leaving the box sideways sees
    the box's face in between); ``edge`` further out. Also returns where (a, b) is outside
    the box (beyond half a voxel from the border centres)."""
    na, nb = plane.shape
    padded = np.pad(plane, 1, constant_values=edge)
    a = np.clip(a + 1.0, 0.0, na + 1.0)
    b = np.clip(b + 1.0, 0.0, nb + 1.0)
    a0 = np.minimum(np.floor(a).astype(np.int64), na)
    b0 = np.minimum(np.floor(b).astype(np.int64), nb)
    fa, fb = a - a0, b - b0
    value = ((1 - fa) * ((1 - fb) * padded[a0, b0] + fb * padded[a0, b0 + 1])
             + fa * ((1 - fb) * padded[a0 + 1, b0] + fb * padded[a0 + 1, b0 + 1]))
    outside = (a < 0.5) | (a > na + 0.5) | (b < 0.5) | (b > nb + 0.5)
    return value, outside


def _index_frame(volume: VolumeGrid):
    """(3x3 world-vector -> index-vector map, index -> world affine (4x4))."""
    n = np.array(volume.shape, dtype=np.float64)
    w2t = volume.world_to_texture
    to_index = np.diag(n) @ w2t[:3, :3]
    t2w = volume.texture_to_world
    index_to_world = t2w @ np.vstack([np.c_[np.diag(1.0 / n), (0.5 / n)[:, None]], [0, 0, 0, 1]])
    return to_index, index_to_world


def _shifted_bilinear(planes, offset_a, offset_b):
    """``planes`` (C, na, nb) sampled at every (i + offset_a, j + offset_b): the same rule as
    :func:`_bilinear` (0 beyond the border voxels' centres) for one offset everywhere, by
    slicing a zero-padded copy instead of gathering; also the outside mask (na, nb)."""
    channels, na, nb = planes.shape
    ia, ib = math.floor(offset_a), math.floor(offset_b)
    fa, fb = offset_a - ia, offset_b - ib
    pad = max(abs(ia), abs(ib)) + 2
    padded = np.zeros((channels, na + 2 * pad, nb + 2 * pad))
    padded[:, pad:pad + na, pad:pad + nb] = planes

    def window(da, db):
        a0, b0 = pad + ia + da, pad + ib + db
        return padded[:, a0:a0 + na, b0:b0 + nb]

    value = ((1 - fa) * ((1 - fb) * window(0, 0) + fb * window(0, 1))
             + fa * ((1 - fb) * window(1, 0) + fb * window(1, 1)))
    a = np.arange(na) + offset_a
    b = np.arange(nb) + offset_b
    outside = (((a < -0.5) | (a > na - 0.5))[:, None]) | (((b < -0.5) | (b > nb - 0.5))[None, :])
    return value, outside


def _slice_points(shape, axis, k):
    """Index coordinates (na, nb, 3) of slice ``k`` across ``axis``."""
    others = [a for a in range(3) if a != axis]
    grid_a, grid_b = np.meshgrid(np.arange(shape[others[0]], dtype=np.float64),
                                 np.arange(shape[others[1]], dtype=np.float64), indexing="ij")
    index = np.zeros(grid_a.shape + (3,))
    index[..., axis], index[..., others[0]], index[..., others[1]] = k, grid_a, grid_b
    return index, grid_a, grid_b


def _sweep(sigma, light, to_index, index_to_world, axis, order, first_length):
    """Optical depth of the slices ``order`` across ``axis`` (nearest the light first), each
    from the one before; NaN elsewhere. ``first_length(k)``: voxels from slice ``k`` to
    where the light's ray leaves the medium (in steps of the sweep axis)."""
    others = [a for a in range(3) if a != axis]
    # slices contiguous in memory (a strided slice costs more than the arithmetic on it)
    sigma_s = np.ascontiguousarray(np.moveaxis(sigma, axis, 0))
    tau_s = np.full(sigma_s.shape, np.nan)
    cached = None
    previous = None
    for k in order:
        if cached is None or light.kind != "SUN":   # a sun's step is the same everywhere
            index, grid_a, grid_b = _slice_points(sigma.shape, axis, k)
            world = index @ index_to_world[:3, :3].T + index_to_world[:3, 3]
            to_light, _distance = light.toward(world)
            d = to_light @ to_index.T                  # voxels per world unit, per axis
            along = np.maximum(np.abs(d[..., axis]), 1e-9)
            cached = (grid_a + d[..., others[0]] / along, grid_b + d[..., others[1]] / along,
                      1.0 / along)
        a, b, h = cached
        if previous is None:
            tau_s[k] = sigma_s[k] * first_length(k) * h
        elif light.kind == "SUN":      # one offset for the whole slice: slices, not gathers
            values, outside = _shifted_bilinear(
                np.stack([tau_s[previous], sigma_s[previous]]),
                float(a.flat[0] - grid_a.flat[0]), float(b.flat[0] - grid_b.flat[0]))
            sigma_prev = np.where(outside, sigma_s[k], values[1])
            tau_s[k] = values[0] + 0.5 * (sigma_s[k] + sigma_prev) * h
        else:
            # no medium outside the box: depth 0 beyond its faces, and the step's extinction
            # there is this voxel's (the ray leaves within the step)
            tau_prev, outside = _bilinear(tau_s[previous], a, b, 0.0)
            sigma_prev, _outside = _bilinear(sigma_s[previous], a, b, 0.0)
            sigma_prev = np.where(outside, sigma_s[k], sigma_prev)
            tau_s[k] = tau_prev + 0.5 * (sigma_s[k] + sigma_prev) * h
        previous = k
    return np.moveaxis(tau_s, 0, axis)


def coarse_extinction(sigma, max_edge):
    """``sigma`` block-averaged so that no edge exceeds ``max_edge`` (the mean extinction of a
    block keeps its optical depth), edges padded by repetition to whole blocks."""
    factor = int(np.ceil(max(sigma.shape) / max_edge))
    if factor <= 1:
        return sigma
    pad = [(0, (-n) % factor) for n in sigma.shape]
    padded = np.pad(sigma, pad, mode="edge")
    a, b, c = (n // factor for n in padded.shape)
    return padded.reshape(a, factor, b, factor, c, factor).mean(axis=(1, 3, 5))


def light_transmittance(volume: VolumeGrid, tf, light, max_edge=None) -> np.ndarray:
    """Transmittance (float32, the grid's shape, or coarser: at most ``max_edge`` voxels per
    edge) from every voxel centre toward ``light`` (a ``core.scattering.Light``) through
    ``volume`` with extinction ``tf.extinction_at``. The coarse grid spans the same box (its
    voxels slightly stretched where an edge is not a whole number of blocks): a texture of it
    is sampled with the same coordinates.

    A sun is one sweep along the axis its direction is most aligned with. A point or spot
    light is six: each voxel takes the sweep along the axis (and side) its own direction to
    the light is most aligned with, so its ray stays within that sweep's pyramid of voxels
    around the light (the light may be inside the box)."""
    sigma = extinction_grid(volume, tf)
    if max_edge is not None and max(sigma.shape) > max_edge:
        sigma = coarse_extinction(sigma, max_edge)
        volume = VolumeGrid(sigma, voxel_size=volume.box_size / np.array(sigma.shape),
                            object_matrix=volume.object_matrix)
    to_index, index_to_world = _index_frame(volume)
    shape = sigma.shape
    if light.kind == "SUN":
        toward = to_index @ (-np.asarray(light.direction))
        axis = int(np.argmax(np.abs(toward)))
        order = range(shape[axis] - 1, -1, -1) if toward[axis] > 0 else range(shape[axis])
        tau = _sweep(sigma, light, to_index, index_to_world, axis, order, lambda _k: 0.5)
        return np.exp(-tau).astype(np.float32)
    light_index = np.linalg.solve(index_to_world[:3, :3],
                                  np.asarray(light.position) - index_to_world[:3, 3])
    index = np.stack(np.meshgrid(*[np.arange(n, dtype=np.float64) for n in shape],
                                 indexing="ij"), axis=-1)
    d = (light_index - index) * (1.0 / np.linalg.norm(
        (light_index - index) @ index_to_world[:3, :3].T, axis=-1, keepdims=True).clip(1e-12))
    major = np.argmax(np.abs(d), axis=-1)
    positive = np.take_along_axis(d, major[..., None], axis=-1)[..., 0] > 0
    tau = np.zeros(shape)
    for axis in range(3):
        for side in (True, False):        # the light on the +axis side of these voxels
            chosen = (major == axis) & (positive == side)
            if not chosen.any():
                continue
            ks = [k for k in range(shape[axis]) if (k < light_index[axis]) == side]
            order = ks[::-1] if side else ks
            swept = _sweep(sigma, light, to_index, index_to_world, axis, order,
                           lambda k, axis=axis: min(abs(light_index[axis] - k), 0.5))
            tau[chosen] = swept[chosen]
    return np.exp(-tau).astype(np.float32)


def resample_linear(array, shape):
    """``array`` resampled to ``shape`` by separable linear interpolation between voxel
    centres (both grids spanning the same box; clamped at the edges)."""
    result = np.asarray(array, dtype=np.float64)
    for axis, n in enumerate(shape):
        m = result.shape[axis]
        if m == n:
            continue
        source = (np.arange(n) + 0.5) * m / n - 0.5
        lo = np.clip(np.floor(source).astype(np.int64), 0, m - 1)
        hi = np.minimum(lo + 1, m - 1)
        w = np.clip(source - lo, 0.0, 1.0)
        shape_w = [1, 1, 1]
        shape_w[axis] = n
        w = w.reshape(shape_w)
        result = (np.take(result, lo, axis=axis) * (1.0 - w)
                  + np.take(result, hi, axis=axis) * w)
    return result


def caster_transmittance(volume: VolumeGrid, casters, light, shape, step):
    """Transmittance (float32, ``shape``) toward ``light`` through the other volumes
    ``casters`` (``reference_media.Medium`` items) at the centres of a ``shape`` grid over
    ``volume``'s box: shadow rays at ``step``, so one volume's shadow falls on another."""
    from .reference_media import optical_depth_toward
    n = np.array(shape, dtype=np.float64)
    index = np.stack(np.meshgrid(*[np.arange(k, dtype=np.float64) for k in shape],
                                 indexing="ij"), axis=-1)
    world = volume.texture_to_world_points((index + 0.5) / n)
    depth = optical_depth_toward(list(casters), world.reshape(-1, 3), light, step)
    return np.exp(-depth).reshape(shape).astype(np.float32)

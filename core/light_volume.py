# SPDX-License-Identifier: GPL-3.0-or-later
"""Light-transmittance volumes: for every voxel centre of a volume, the transmittance toward
one light through the volume itself (its self-shadowing), bpy-free (docs/design.md §10).

Computed by a sweep, not by a shadow ray per voxel: slices are taken across the grid axis
most aligned with the direction toward the light, starting at the slice nearest the light.
The optical depth of a voxel is the depth where its ray toward the light crosses the
previous slice (bilinear in that slice) plus the trapezoid of the extinction over the
one-slice step::

    tau[k](v) = tau[k-1](c) + e (L(c) - L~(c)) + (sigma[k](v) + sigma[k-1](c)) / 2 * h

with ``c = v + o`` the crossing, ``h`` the world length of the step, ``L`` the exact length
of a light path in the box (to the face it leaves by, or to the light), ``L~`` the same
interpolated like the depth, ``e`` the extinction where the path ends; a voxel whose ray
leaves the box (or reaches the light) within the step has the depth of that part alone.
The correction makes a homogeneous medium exact under any light (tested to 1e-6 at every
voxel): without it an oblique light entering a thin layer between slices counted the
medium half a voxel beyond the face it enters by, and a layer 8 voxels thick under a sun
50 deg from the vertical rendered 10% dark (the "How a sweep works" note below).

Its error against shadow rays (``reference_media.optical_depth_toward``) is then the
repeated bilinear interpolation (a blur of the shadow along the light) and the trapezoid
rule: on a 24³ blob of optical depth ~3.5, transmittance off by 2.5e-3 to 3.7e-3 weighted
by extinction (suns, a point light outside and inside the box;
``tests/core/test_light_volume.py``). Cost (``bench/bench_light_volume.py``, CPU time on
this 2-core machine): 64³ and a sun 11 ms, a point light 0.13 s; 128³ 33 ms and 0.9 s.

A sun has one direction and so one offset for every voxel; a point or spot light has one
per voxel, and when it lies within the grid's range along the sweep axis the grid is swept
from the light's slice outward both ways.

A texture of it is sampled up to the box's faces, half a voxel beyond the border voxels'
centres: ``with_face_texels`` adds a texel beyond each face so that linear filtering is
right there (1 on a face the light enters by) instead of holding the border's shadow.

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

__all__ = ["caster_transmittance", "coarse_extinction", "entry_faces", "extinction_grid",
           "light_transmittance", "resample_linear", "with_face_texels"]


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


def _index_frame(volume: VolumeGrid):
    """(3x3 world-vector -> index-vector map, index -> world affine (4x4))."""
    n = np.array(volume.shape, dtype=np.float64)
    w2t = volume.world_to_texture
    to_index = np.diag(n) @ w2t[:3, :3]
    t2w = volume.texture_to_world
    index_to_world = t2w @ np.vstack([np.c_[np.diag(1.0 / n), (0.5 / n)[:, None]], [0, 0, 0, 1]])
    return to_index, index_to_world


FAR = 1e12    # steps toward a face the ray runs parallel to (finite: 0 x FAR is 0)


def _steps_to_face(position, step, count):
    """Steps of ``step`` index units (per step, along one axis) from index ``position``
    until the ray crosses that axis's face at -0.5 or ``count`` - 0.5 (at most FAR)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        steps = np.where(step > 0.0, (count - 0.5 - position) / step,
                         np.where(step < 0.0, (position + 0.5) / -step, FAR))
    return np.minimum(steps, FAR)


# How a sweep works (both kinds): slice j's optical depth toward the light is slice j-1's
# (nearer the light) at the point c where each voxel's ray crosses it, bilinear between
# its four neighbours (beyond the border voxels' centres the border's values: the medium
# reaches the face), plus the trapezoid of the extinction over the step. Bilinear
# interpolation is exact where the depth is linear across the neighbours, and the depth is
# far from linear where the light path's length L in the box is: near a face the light
# enters by (L is 0 on it), where the rays' exit face changes (L kinked) and in a point
# light's fan (L curved). The depth at c is taken as tau~(c) + e (L(c) - L~(c)): L~
# interpolated like the depth, L(c) exact (the voxel's own, one step shorter), e the
# extinction where the path ends (paths that differ in length differ by their ends). A
# homogeneous medium is then exact for every light; without it a thin layer under a low sun
# counted the medium half a voxel beyond the face it enters by (up to twice the true depth
# in the top voxels). A voxel whose ray leaves the box (or reaches the light) within one
# step, before slice j-1, has the depth of that part alone: an oblique light enters a thin
# layer through the faces parallel to the sweep axis, between slices.
#
# Everything but the depth depends on the geometry and the extinction alone, so it is
# computed for the whole sweep at once (whole-volume numpy, not per slice); only the depth
# lookup runs slice by slice.


def _end_extinction(sigma, axis, others, end):
    """The extinction at the voxel nearest each path's end (index coordinates along
    ``axis`` and ``others``, each an array): e only weighs a length difference, so its
    own error is second order."""
    n = sigma.shape
    strides = (n[1] * n[2], n[2], 1)
    flat = np.zeros(np.broadcast(*end).shape, dtype=np.int64)
    for coordinate, dim in zip(end, [axis] + list(others)):
        flat += np.clip(np.rint(coordinate), 0, n[dim] - 1).astype(np.int64) * strides[dim]
    return np.ascontiguousarray(sigma).reshape(-1)[flat]


def _sweep_sun(sigma, light, to_index, axis, order):
    """Optical depth toward a sun of the slices ``order`` across ``axis`` (nearest the light
    first). One direction, so one in-slice offset per step (the lookups are shifted
    windows, not gathers) and separable path lengths (each lateral axis's steps to its face
    depend on that coordinate alone): the voxels where L is not linear across the
    neighbours (a few rows, columns and a diagonal band per slice) come from 1D arrays."""
    others = [a for a in range(3) if a != axis]
    na, nb = sigma.shape[others[0]], sigma.shape[others[1]]
    d = to_index @ (-np.asarray(light.direction))   # voxels per world unit, per axis
    step = d / abs(d[axis])                           # index units per step: 1 along axis
    h = 1.0 / abs(d[axis])                            # world length of a step
    o_a, o_b = float(step[others[0]]), float(step[others[1]])
    ks = np.asarray(order)
    n = len(ks)
    # h sigma / 2 per slice (the trapezoid's halves), slices contiguous in memory (a
    # strided slice costs more than the arithmetic on it)
    moved = np.moveaxis(sigma, axis, 0)
    half = np.multiply(moved, 0.5 * h, out=np.empty(moved.shape))
    side_a = _steps_to_face(np.arange(na, dtype=np.float64), o_a, na)
    side_b = _steps_to_face(np.arange(nb, dtype=np.float64), o_b, nb)
    sideways = np.minimum.outer(side_a, side_b)      # steps to the faces beside the axis
    # c's neighbours, clipped (the border's values beyond its centres)
    ia, ib = math.floor(o_a), math.floor(o_b)
    fa, fb = o_a - ia, o_b - ib
    rows = [np.clip(np.arange(na) + ia + r, 0, na - 1) for r in (0, 1)]
    cols = [np.clip(np.arange(nb) + ib + c, 0, nb - 1) for c in (0, 1)]
    weights = [(1 - fa) * (1 - fb), (1 - fa) * fb, fa * (1 - fb), fa * fb]
    corners = [np.minimum.outer(side_a[r], side_b[c]) for r in rows for c in cols]

    # path-length corrections: slice j's c is t = j - 0.5 steps from the axis's face, so
    # L(c)/h = min(sideways - 1, t) against L~/h = the corners' min(sideways, t), which
    # differ only where t is between the corners' steps, or past where the voxel's own
    # lateral steps stop being linear across them (a lateral kink, a face it heads for)
    lo, hi = np.minimum.reduce(corners), np.maximum.reduce(corners)
    interpolated = sum(w * corner for w, corner in zip(weights, corners))
    kinked = np.abs(interpolated - (sideways - 1.0)) > 1e-9 * (1.0 + np.abs(sideways))
    first = np.where(kinked, np.minimum(lo, sideways - 1.0), lo) + 0.5
    last = np.where(kinked, np.inf, hi + 0.5)
    j_from = np.clip(np.floor(first) + 1, 1, n).astype(np.int64).reshape(-1)
    j_to = np.clip(np.ceil(last) - 1, 0, n - 1).astype(np.int64).reshape(-1)
    counts = np.maximum(j_to - j_from + 1, 0)
    total = int(counts.sum())
    voxel = np.repeat(np.arange(na * nb), counts)
    j = np.repeat(j_from, counts) + np.arange(total) - np.repeat(np.cumsum(counts) - counts,
                                                                   counts)
    t = j - 0.5
    exact = np.minimum(sideways.flat[voxel] - 1.0, t)
    interp = sum(w * np.minimum(corner.flat[voxel], t) for w, corner in zip(weights, corners))
    a, b = np.divmod(voxel, nb)
    steps = np.minimum(sideways.flat[voxel], j + 0.5)
    end = [ks[j] + step[axis] * steps, a + o_a * steps, b + o_b * steps]
    correction = _end_extinction(sigma, axis, others, end) * (exact - interp) * h
    by_slice = np.argsort(j, kind="stable")
    voxel, correction = voxel[by_slice], correction[by_slice]
    bounds = np.searchsorted(j[by_slice], np.arange(n + 1))

    # tau_j = B(tau_j-1 + h sigma_j-1 / 2) + h sigma_j / 2 + the correction (bilinear is
    # linear: the trapezoid's half from the previous slice is interpolated with its depth)
    leaves = np.flatnonzero(sideways < 1.0)          # within a step (beyond the first)
    leaving = 2.0 * sideways.flat[leaves]            # x h sigma / 2: sigma x the length
    tau_s = np.empty_like(half)
    tau_s[ks[0]] = half[ks[0]] * (2.0 * np.minimum(sideways, 0.5))
    # the lookup: tau_j-1 in a buffer with a ring of its border values (all that a window
    # reads with a non-zero weight), shifted windows
    pad = max(abs(ia), abs(ib)) + 2
    buffer = np.zeros((na + 2 * pad, nb + 2 * pad))
    inner = buffer[pad:pad + na, pad:pad + nb]
    windows = [buffer[pad + ia + da:pad + ia + da + na, pad + ib + db:pad + ib + db + nb]
               for da in (0, 1) for db in (0, 1)]
    terms = [(w, window) for w, window in zip(weights, windows) if w != 0.0]
    for j in range(1, n):
        k, previous = ks[j], ks[j - 1]
        np.add(tau_s[previous], half[previous], out=inner)
        buffer[pad - 1, pad:pad + nb] = buffer[pad, pad:pad + nb]
        buffer[pad + na, pad:pad + nb] = buffer[pad + na - 1, pad:pad + nb]
        buffer[:, pad - 1] = buffer[:, pad]
        buffer[:, pad + nb] = buffer[:, pad + nb - 1]
        tau = tau_s[k]
        np.multiply(terms[0][1], terms[0][0], out=tau)
        for w, window in terms[1:]:
            tau += w * window
        tau += half[k]
        flat = tau.reshape(-1)
        s0, s1 = bounds[j], bounds[j + 1]
        if s1 > s0:
            flat[voxel[s0:s1]] += correction[s0:s1]
        flat[leaves] = half[k].reshape(-1)[leaves] * leaving
    return np.moveaxis(tau_s, 0, axis)


CHUNK_VOXELS = 1 << 16   # the point sweep's geometry a chunk of slices at a time: 512 KiB arrays
# stay in the heap and the cache (4x as many slices at once: 1.5x the time, page faults)


def _sweep_point(sigma, light_index, index_to_world, axis, order):
    """Optical depth toward a point light at ``light_index`` (its position in index
    coordinates; rays end there) of the slices ``order`` across ``axis`` (nearest the light
    first): a direction, offset and path length per voxel, so bilinear gathers."""
    others = [a for a in range(3) if a != axis]
    count = np.array(sigma.shape, dtype=np.float64)
    na, nb = sigma.shape[others[0]], sigma.shape[others[1]]
    ks = np.asarray(order)
    n = len(ks)
    sigma_j = np.ascontiguousarray(np.moveaxis(sigma, axis, 0)[ks]).reshape(n, -1)
    grid_a, grid_b = np.meshgrid(np.arange(na, dtype=np.float64),
                                 np.arange(nb, dtype=np.float64), indexing="ij")
    grid_a, grid_b = grid_a.reshape(-1), grid_b.reshape(-1)
    da, db = (nb if na > 1 else 0), (1 if nb > 1 else 0)   # c's neighbours: base + these
    to_world = index_to_world[:3, :3]
    tau_s = np.full((sigma.shape[axis], na * nb), np.nan)
    length_before = tau_before = None
    per_chunk = max(1, CHUNK_VOXELS // (na * nb))
    for j0 in range(0, n, per_chunk):              # the geometry a chunk of slices at once
        j1 = min(n, j0 + per_chunk)
        k = ks[j0:j1, None].astype(np.float64)
        toward = [light_index[axis] - k, light_index[others[0]] - grid_a,
                  light_index[others[1]] - grid_b]    # index units toward the light
        along = np.maximum(np.abs(toward[0]), 1e-9)
        step_a, step_b = toward[1] / along, toward[2] / along   # per step (1 along axis)
        world_step = (to_world[:, axis, None, None] * np.sign(toward[0])
                      + to_world[:, others[0], None, None] * step_a
                      + to_world[:, others[1], None, None] * step_b)
        h = np.sqrt(np.sum(world_step * world_step, axis=0))   # world length of a step
        ahead = np.where(toward[0] > 0.0, count[axis] - 0.5 - k, k + 0.5)
        steps = np.minimum(along, ahead)               # to the light or the axis's face
        steps = np.minimum(np.minimum(steps, _steps_to_face(grid_a, step_a, na)),
                           _steps_to_face(grid_b, step_b, nb))
        length = steps * h
        # c's bilinear neighbours in the previous slice (clamped: the border's values)
        ca = np.clip(grid_a + step_a, 0.0, na - 1)
        cb = np.clip(grid_b + step_b, 0.0, nb - 1)
        a0 = np.minimum(ca.astype(np.int64), max(na - 2, 0))
        b0 = np.minimum(cb.astype(np.int64), max(nb - 2, 0))
        base, fa, fb = a0 * nb + b0, ca - a0, cb - b0

        def at_c(planes):
            """Planes (j1 - j0, na * nb) bilinear at each voxel's c."""
            rows = base + (np.arange(j1 - j0) * (na * nb))[:, None]
            flat = planes.reshape(-1)
            return ((1 - fa) * ((1 - fb) * flat[rows] + fb * flat[rows + db])
                    + fa * ((1 - fb) * flat[rows + da] + fb * flat[rows + da + db]))

        sigma_here = sigma_j[j0:j1]
        sigma_cross = at_c(np.concatenate([sigma_j[max(j0 - 1, 0):max(j0, 1)],
                                           sigma_j[j0:j1 - 1]]))
        miss = (length - h) - at_c(np.concatenate([length_before if j0 else length[:1],
                                                   length[:-1]]))   # L(c) - L~(c)
        ends = _end_extinction(sigma, axis, others,
                               [k + np.sign(toward[0]) * steps, grid_a + step_a * steps,
                                grid_b + step_b * steps])
        increment = 0.5 * (sigma_here + sigma_cross) * h + ends * miss
        leaves = steps < 1.0
        if j0 == 0:
            leaves[0] = True                           # the first slice: its own part alone
        own = sigma_here * length
        for j in range(j1 - j0):                      # the lookup, slice by slice
            if j0 + j == 0:
                tau = own[0]
            else:
                previous = tau_s[ks[j0 + j - 1]] if j else tau_before
                rows, wa, wb = base[j], fa[j], fb[j]
                tau = ((1 - wa) * ((1 - wb) * previous[rows] + wb * previous[rows + db])
                       + wa * ((1 - wb) * previous[rows + da] + wb * previous[rows + da + db]))
                tau += increment[j]
                tau = np.where(leaves[j], own[j], tau)
            tau_s[ks[j0 + j]] = tau
        length_before, tau_before = length[-1:], tau_s[ks[j1 - 1]]
    return np.moveaxis(tau_s.reshape(sigma.shape[axis], na, nb), 0, axis)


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
        tau = _sweep_sun(sigma, light, to_index, axis, order)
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
            swept = _sweep_point(sigma, light_index, index_to_world, axis, order)
            tau[chosen] = swept[chosen]
    return np.exp(-tau).astype(np.float32)


def entry_faces(volume: VolumeGrid, light) -> np.ndarray:
    """(3, 2) bool: per grid axis, whether ``light`` enters the box by its low and its high
    face (its rays leave the box there at once, so the transmittance on them is 1): a sun
    shining against the face's outward normal, a point light beyond the face's plane."""
    to_index, index_to_world = _index_frame(volume)
    n = np.array(volume.shape, dtype=np.float64)
    if light.kind == "SUN":
        toward = to_index @ (-np.asarray(light.direction))
        return np.stack([toward < 0.0, toward > 0.0], axis=-1)
    light_index = np.linalg.solve(index_to_world[:3, :3],
                                  np.asarray(light.position) - index_to_world[:3, 3])
    return np.stack([light_index < -0.5, light_index > n - 0.5], axis=-1)


def with_face_texels(transmittance, entry) -> np.ndarray:
    """``transmittance`` (float, the light volume's shape) with one more texel beyond each
    face (float32, each edge + 2), so that a linearly filtered texture of it is right
    between the border voxels' centres and the box's faces, which clamping to the edge
    is not (half a voxel of shadow that is not there: the top half voxel of a layer under a
    low sun, 1.3% of a layer 8 voxels thick at 75 deg). The box spans the inner texels: a
    shader maps box coordinate u to ``(u n + 1) / (n + 2)``. On a face the light enters by
    (``entry``, :func:`entry_faces`) the outer texel is 2 - T, so that the transmittance is
    1 on the face; on the others the transmittance on the face continues the last two
    voxels' ratio (exact for Beer-Lambert along the normal), at most 1. Each axis in turn,
    so an edge and a corner take both rules."""
    transmittance = np.asarray(transmittance)
    padded = np.empty(tuple(n + 2 for n in transmittance.shape), dtype=np.float32)
    padded[1:-1, 1:-1, 1:-1] = transmittance
    for axis in range(3):
        # this axis's two outer layers, over the layers already added along earlier axes
        inside = tuple(slice(None) if a <= axis else slice(1, -1) for a in range(3))
        view = np.moveaxis(padded[inside], axis, 0)
        for end, enters in zip((0, -1), entry[axis]):
            step = 1 if end == 0 else -1
            border = view[end + step].astype(np.float64)
            if enters:
                face = np.ones_like(border)
            else:
                inner = view[end + 2 * step] if view.shape[0] > 3 else border
                with np.errstate(divide="ignore", invalid="ignore"):
                    face = np.where((inner > 0.0) & (border > 0.0),
                                    border * np.sqrt(border / inner), border)
                face = np.clip(face, 0.0, 1.0)
            view[end] = 2.0 * face - border
    return padded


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

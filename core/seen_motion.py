# SPDX-License-Identifier: GPL-3.0-or-later
"""How fast a simulation's medium is seen to move, bpy-free (docs/design.md §11, *Motion*).

A fluid cache's velocity grid says where the gas flows, in the solver's units; what a
motion-vector pass needs is how its density is *seen* to move from one cached frame to the
next. Mantaflow's velocity is in cells per unit of its time, and a frame lasts ``dt`` of
that time (the frame length Blender gives it, ``config_####.uni``), so one frame moves the
gas ``v · dt`` cells; the picture moves less where the solver's advection diffuses it, and
not at all where the emitter or a flame's steady base holds still while the gas streams
through. :func:`seen_share` is, per voxel, the least-squares factor over its 5³
neighbourhood that makes the frame's density and flame advected by ``k · v · dt`` (one
step, linearised: ``f₁ - f₀ ≈ -k d·∇f₀``) come closest to the next frame's: the same
principle as the generators' seen velocity (``core.effects``). Over the whole of the
repository's Mantaflow cache (``tests/data/mantaflow_fire_r40``) the one factor that fits
best is 0.4–0.7.

:func:`sample_grid` reads a grid (scalar or vector) at object-space points, trilinearly,
0 outside it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sample_grid", "seen_share", "box_points", "box_sum"]


def box_points(shape, box_min, voxel_size, grid_matrix=None):
    """Object-space centres (nx, ny, nz, 3) of a dense box's voxels: ``box_min`` and
    ``voxel_size`` in box space, ``grid_matrix`` box space -> object space (None: the
    same)."""
    axes = [np.asarray(box_min[a]) + (np.arange(shape[a]) + 0.5) * voxel_size[a]
            for a in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    if grid_matrix is not None:
        matrix = np.asarray(grid_matrix, dtype=np.float64)
        points = points @ matrix[:3, :3].T + matrix[:3, 3]
    return points


def sample_grid(values, index_to_object, points, origin=(0, 0, 0)):
    """``values`` (nx, ny, nz) or (nx, ny, nz, C) whose voxel ``i`` (index ``origin + i``)
    sits at ``index_to_object @ (origin + i)``, read trilinearly at object-space ``points``
    (..., 3); 0 beyond half a voxel outside the grid, the edge value within it."""
    values = np.asarray(values)
    matrix = np.linalg.inv(np.asarray(index_to_object, dtype=np.float64))
    index = (np.asarray(points, dtype=np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
             - np.asarray(origin, dtype=np.float64))
    shape = np.asarray(values.shape[:3])
    inside = np.all((index >= -0.5) & (index <= shape - 0.5), axis=-1)
    index = np.clip(index, 0.0, shape - 1.0)
    low = np.minimum(np.floor(index).astype(np.int64), np.maximum(shape - 2, 0))
    frac = index - low
    high = np.minimum(low + 1, shape - 1)
    extra = values.ndim - 3
    out = 0.0
    for corner in range(8):
        pick = [(high if (corner >> a) & 1 else low)[..., a] for a in range(3)]
        weight = np.ones(index.shape[:-1])
        for a in range(3):
            weight = weight * (frac[..., a] if (corner >> a) & 1 else 1.0 - frac[..., a])
        out = out + values[pick[0], pick[1], pick[2]] * weight.reshape(
            weight.shape + (1,) * extra)
    return np.where(inside.reshape(inside.shape + (1,) * extra), out, 0.0)


def box_sum(values, radius=2):
    """The sum of ``values`` (nx, ny, nz) over the (2r+1)³ box around each voxel (the box
    cut at the grid's faces), by cumulative sums along each axis."""
    out = np.asarray(values, dtype=np.float64)
    for axis in range(3):
        n = out.shape[axis]
        padded = np.concatenate([np.zeros_like(np.take(out, [0], axis=axis)),
                                 np.cumsum(out, axis=axis)], axis=axis)
        high = np.minimum(np.arange(n) + radius + 1, n)
        low = np.maximum(np.arange(n) - radius, 0)
        out = np.take(padded, high, axis=axis) - np.take(padded, low, axis=axis)
    return out


def seen_share(fields, next_fields, displacement, voxel_size, radius=2, limit=2.0):
    """Per voxel, the least-squares factor (over its (2r+1)³ neighbourhood, in [0,
    ``limit``]) by which ``displacement`` (nx, ny, nz, 3, in ``voxel_size`` units) must be
    scaled so that advecting ``fields`` (arrays (nx, ny, nz), summed: a fire's density and
    flame) reproduces ``next_fields`` (linearised: ``f₁ - f₀ ≈ -k d·∇f₀``). 0 where the
    picture holds still while the gas flows through it (a flame's steady base, an
    emitter), about 1 where the gas carries it; where nothing changes along the flow (no
    gradient) the mean factor of the rest, or None when there is none anywhere."""
    field = sum(np.asarray(f, dtype=np.float64) for f in fields)
    change = sum(np.asarray(f, dtype=np.float64) for f in next_fields) - field
    gradient = np.stack(np.gradient(field, *voxel_size), axis=-1)
    along = np.sum(gradient * np.asarray(displacement, dtype=np.float64), axis=-1)
    agreement = box_sum(-change * along, radius)
    strength = box_sum(along * along, radius)
    total = float(strength.sum())
    if not total > 1e-20:
        return None
    overall = float(np.clip(float((-change * along).sum()) / float((along * along).sum()),
                            0.0, limit))
    floor = 1e-3 * float(strength.mean()) + 1e-20
    share = np.where(strength > floor, agreement / np.maximum(strength, floor), overall)
    return np.clip(share, 0.0, limit)

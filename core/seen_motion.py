# SPDX-License-Identifier: GPL-3.0-or-later
"""How fast a simulation's medium is seen to move, bpy-free (docs/design.md §11, *Motion*).

A fluid cache's velocity grid says where the gas flows, in the solver's units; what a
motion-vector pass needs is how its density is *seen* to move from one cached frame to the
next. Mantaflow's velocity is in cells per unit of its time, and a frame lasts ``dt`` of
that time (the frame length Blender gives it, ``config_####.uni``), so one frame moves the
gas ``v · dt`` cells; the density's picture moves less where the solver's advection
diffuses it and where the emitter adds gas that does not move. :func:`seen_scale` is the
least-squares factor ``k`` that makes the frame's density advected by ``k · v`` (one step,
linearised: ``ρ₁ - ρ₀ ≈ -k v·∇ρ₀``) come closest to the next frame's, the same principle
as the generators' seen velocity (``core.effects``). On the repository's Mantaflow cache
(``tests/data/mantaflow_fire_r40``) it is 0.4–0.7 of ``dt``.

:func:`sample_grid` reads a grid (scalar or vector) at object-space points, trilinearly,
0 outside it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sample_grid", "seen_scale", "box_points"]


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


def seen_scale(density, next_density, displacement, voxel_size):
    """The least-squares ``k`` with ``next_density ≈ density`` advected by
    ``k · displacement`` (linearised; all (nx, ny, nz) on one grid, ``displacement``
    (nx, ny, nz, 3) in the units of ``voxel_size``); None when the density does not change
    along the displacement (nothing to fit)."""
    density = np.asarray(density, dtype=np.float64)
    gradient = np.stack(np.gradient(density, *voxel_size), axis=-1)
    along = np.sum(gradient * np.asarray(displacement, dtype=np.float64), axis=-1)
    change = np.asarray(next_density, dtype=np.float64) - density
    norm = float(np.sum(along * along))
    if not norm > 1e-20:
        return None
    return float(-np.sum(change * along) / norm)

# SPDX-License-Identifier: GPL-3.0-or-later
"""A scalar voxel grid placed in the world, sampled like a GL 3D texture.

Conventions (docs/design.md §2):

- ``data`` is indexed ``[x, y, z]`` and holds the scalar ``s`` in [0, 1].
- The box is centred on the object origin: voxel ``(i, j, k)`` has its centre at
  ``((i + 0.5) * vx - nx * vx / 2, ...)`` in object space, so the box spans
  ``[-n * vs / 2, +n * vs / 2]`` per axis (``box_min`` / ``box_max``).
- Texture coordinates ``u`` run over [0, 1]^3 across the box (``u = 0`` at ``box_min``).
  Sampling is what a GL 3D texture with ``GL_LINEAR`` and ``CLAMP_TO_EDGE`` returns:
  trilinear interpolation of voxel centres at continuous index ``u * n - 0.5``, the index
  clamped to ``[0, n - 1]`` (so the outer half voxel is constant along the normal).
- ``object_matrix`` is the 4x4 object -> world matrix (Blender ``matrix_world``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["VolumeGrid", "trilinear_clamped"]


def trilinear_clamped(data: np.ndarray, index_coords: np.ndarray) -> np.ndarray:
    """Trilinear interpolation of ``data[x, y, z, ...]`` at continuous voxel indices.

    ``index_coords`` is ``(..., 3)`` in voxel-centre index space (voxel ``i`` centre at
    ``i``); indices are clamped to ``[0, n - 1]`` (CLAMP_TO_EDGE). Trailing channel axes
    of ``data`` are carried through: result shape ``index_coords.shape[:-1] + data.shape[3:]``.
    """
    idx = np.asarray(index_coords, dtype=np.float64)
    shape = np.array(data.shape[:3])
    idx = np.clip(idx, 0.0, shape - 1)
    base = np.floor(idx).astype(np.intp)
    # Keep base + 1 inside the grid; the weight then reaches 1.0 at the last voxel.
    base = np.minimum(base, np.maximum(shape - 2, 0))
    frac = idx - base

    # Gather through flat indices (much faster than three-array fancy indexing).
    channels = data.shape[3:]
    flat = np.ascontiguousarray(data).reshape((-1,) + channels)
    sx, sy = int(shape[1] * shape[2]), int(shape[2])
    # Size-1 axes have no upper neighbour: their stride step is 0.
    dx, dy, dz = (sx if shape[0] > 1 else 0), (sy if shape[1] > 1 else 0), (1 if shape[2] > 1 else 0)
    i000 = base[..., 0] * sx + base[..., 1] * sy + base[..., 2]
    fx, fy, fz = frac[..., 0], frac[..., 1], frac[..., 2]
    if channels:  # broadcast weights over channel axes
        extra = (Ellipsis,) + (None,) * len(channels)
        fx, fy, fz = fx[extra], fy[extra], fz[extra]

    def at(offset):
        return np.take(flat, i000 + offset, axis=0)

    c00 = at(0) * (1 - fx) + at(dx) * fx
    c10 = at(dy) * (1 - fx) + at(dx + dy) * fx
    c01 = at(dz) * (1 - fx) + at(dx + dz) * fx
    c11 = at(dy + dz) * (1 - fx) + at(dx + dy + dz) * fx
    c0 = c00 * (1 - fy) + c10 * fy
    c1 = c01 * (1 - fy) + c11 * fy
    return c0 * (1 - fz) + c1 * fz


def _transform_points(matrix: np.ndarray, points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    return pts @ matrix[:3, :3].T + matrix[:3, 3]


class VolumeGrid:
    """Scalar grid ``data[x, y, z]`` in a box centred on the object origin."""

    def __init__(self, data, voxel_size=1.0, object_matrix=None):
        data = np.asarray(data)
        if data.ndim != 3:
            raise ValueError(f"data must be 3D [x, y, z], got shape {data.shape}")
        if min(data.shape) < 1:
            raise ValueError("data must have at least one voxel per axis")
        self.data = data.astype(np.float32, copy=False)
        vs = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,)).copy()
        if np.any(vs <= 0):
            raise ValueError("voxel_size must be positive")
        self.voxel_size = vs
        m = np.eye(4) if object_matrix is None else np.array(object_matrix, dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError("object_matrix must be 4x4")
        self.object_matrix = m

    # --- geometry ----------------------------------------------------------------------
    @property
    def shape(self) -> tuple:
        return self.data.shape

    @property
    def box_size(self) -> np.ndarray:
        """Box edge lengths in object space."""
        return np.array(self.data.shape, dtype=np.float64) * self.voxel_size

    @property
    def box_min(self) -> np.ndarray:
        return -0.5 * self.box_size

    @property
    def box_max(self) -> np.ndarray:
        return 0.5 * self.box_size

    @property
    def world_to_object(self) -> np.ndarray:
        return np.linalg.inv(self.object_matrix)

    @property
    def object_to_texture(self) -> np.ndarray:
        """4x4 affine object -> texture: ``u = (p - box_min) / box_size``."""
        m = np.eye(4)
        m[:3, :3] = np.diag(1.0 / self.box_size)
        m[:3, 3] = -self.box_min / self.box_size
        return m

    @property
    def world_to_texture(self) -> np.ndarray:
        """4x4 affine world -> texture coordinates (what a GPU shader needs)."""
        return self.object_to_texture @ self.world_to_object

    @property
    def texture_to_world(self) -> np.ndarray:
        return np.linalg.inv(self.world_to_texture)

    def world_to_texture_points(self, points) -> np.ndarray:
        return _transform_points(self.world_to_texture, points)

    def texture_to_world_points(self, coords) -> np.ndarray:
        return _transform_points(self.texture_to_world, coords)

    def voxel_centres_object(self) -> np.ndarray:
        """Object-space voxel centres, ``(nx, ny, nz, 3)``."""
        axes = [
            (np.arange(n) + 0.5) * v - n * v / 2.0
            for n, v in zip(self.data.shape, self.voxel_size)
        ]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def corners_world(self) -> np.ndarray:
        """The 8 box corners in world space, ``(8, 3)``, corner ``k`` = bits (x, y, z) of k."""
        bits = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=np.float64)
        return self.texture_to_world_points(bits)

    @property
    def world_voxel_size(self) -> np.ndarray:
        """Length in world units of one voxel step along each object axis."""
        return np.linalg.norm(self.object_matrix[:3, :3] * self.voxel_size, axis=0)

    # --- sampling ----------------------------------------------------------------------
    def sample_texture(self, coords, data=None) -> np.ndarray:
        """Sample at texture coordinates ``(..., 3)`` with linear filtering and clamp-to-edge.

        ``data`` lets callers sample a co-registered grid (e.g. pre-classified channels
        ``[x, y, z, c]``) with the identical rule.
        """
        grid = self.data if data is None else data
        n = np.array(grid.shape[:3], dtype=np.float64)
        return trilinear_clamped(grid, np.asarray(coords, dtype=np.float64) * n - 0.5)

    def sample_object(self, points_object) -> np.ndarray:
        return self.sample_texture(_transform_points(self.object_to_texture, points_object))

    def sample(self, points_world) -> np.ndarray:
        """Scalar at world points ``(..., 3)``; points outside the box get the clamped edge value."""
        return self.sample_texture(self.world_to_texture_points(points_world))

    def contains_world(self, points_world) -> np.ndarray:
        u = self.world_to_texture_points(points_world)
        return np.all((u >= 0.0) & (u <= 1.0), axis=-1)

    def __repr__(self) -> str:
        return f"VolumeGrid(shape={self.data.shape}, voxel_size={self.voxel_size.tolist()})"

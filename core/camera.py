# SPDX-License-Identifier: GPL-3.0-or-later
"""bpy-free camera shared by the CPU reference renderer and the GPU renderer.

Conventions (OpenGL, the same as Blender's ``matrix_world.inverted()`` /
``calc_matrix_camera()`` pair):

- ``view_matrix``: 4x4 world -> camera; the camera looks down its -Z axis, +Y is up.
- ``projection_matrix``: 4x4 OpenGL clip matrix (NDC x, y, z in [-1, 1], z = -1 on the
  near plane). Orthographic when its last row is (0, 0, 0, 1), perspective otherwise.
- Pixels: ``width`` x ``height``; pixel (row ``j``, column ``i``) has its centre at window
  coordinates ``(i + 0.5, j + 0.5)``; **row 0 is the bottom row** of the image (OpenGL
  framebuffer and Blender render-result order). Flip with ``image[::-1]`` for PNG order.
- ``rays()``: unit world-space directions through pixel centres; perspective rays start at
  the eye, orthographic rays are parallel and start on the near plane. Ray parameters
  ``t`` elsewhere in ``core`` are world-space distances from these origins.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Camera", "look_at", "perspective_matrix", "orthographic_matrix"]


def _normalised(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if n == 0.0:
        raise ValueError("zero-length vector")
    return v / n


def look_at(eye, target, up) -> np.ndarray:
    """World -> camera matrix (gluLookAt): camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = _normalised(np.asarray(target, dtype=np.float64) - eye)
    side = np.cross(forward, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(side) < 1e-12:
        raise ValueError("up vector is parallel to the viewing direction")
    side = _normalised(side)
    true_up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective_matrix(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL perspective clip matrix (gluPerspective); ``fov_y_deg`` is the full vertical angle."""
    if not (0.0 < near < far):
        raise ValueError("need 0 < near < far")
    f = 1.0 / np.tan(np.radians(fov_y_deg) / 2.0)
    p = np.zeros((4, 4))
    p[0, 0] = f / aspect
    p[1, 1] = f
    p[2, 2] = (far + near) / (near - far)
    p[2, 3] = 2.0 * far * near / (near - far)
    p[3, 2] = -1.0
    return p


def orthographic_matrix(ortho_height: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL orthographic clip matrix; ``ortho_height`` is the full vertical extent (world units)."""
    if not near < far:
        raise ValueError("need near < far")
    top = ortho_height / 2.0
    right = top * aspect
    p = np.eye(4)
    p[0, 0] = 1.0 / right
    p[1, 1] = 1.0 / top
    p[2, 2] = -2.0 / (far - near)
    p[2, 3] = -(far + near) / (far - near)
    return p


class Camera:
    """A pinhole or orthographic camera described by OpenGL matrices and a pixel grid."""

    def __init__(self, view_matrix, projection_matrix, width: int, height: int):
        self.view_matrix = np.array(view_matrix, dtype=np.float64).reshape(4, 4)
        self.projection_matrix = np.array(projection_matrix, dtype=np.float64).reshape(4, 4)
        self.width = int(width)
        self.height = int(height)
        if self.width < 1 or self.height < 1:
            raise ValueError("width and height must be positive")

    # --- constructors -------------------------------------------------------------------
    @classmethod
    def perspective(cls, eye, target, up, fov_y_deg, width, height, near=0.01, far=100.0):
        """Perspective camera; ``fov_y_deg`` is the full vertical field of view."""
        proj = perspective_matrix(fov_y_deg, width / height, near, far)
        return cls(look_at(eye, target, up), proj, width, height)

    @classmethod
    def orthographic(cls, eye, target, up, ortho_height, width, height, near=0.01, far=100.0):
        """Orthographic camera; ``ortho_height`` is the full vertical extent in world units.

        (Blender's ``ortho_scale`` is the extent of the *larger* image side.)
        """
        proj = orthographic_matrix(ortho_height, width / height, near, far)
        return cls(look_at(eye, target, up), proj, width, height)

    # --- derived quantities -------------------------------------------------------------
    @property
    def is_orthographic(self) -> bool:
        p = self.projection_matrix
        return bool(np.allclose(p[3], (0.0, 0.0, 0.0, 1.0)))

    @property
    def view_projection(self) -> np.ndarray:
        return self.projection_matrix @ self.view_matrix

    @property
    def camera_to_world(self) -> np.ndarray:
        return np.linalg.inv(self.view_matrix)

    @property
    def eye(self) -> np.ndarray:
        """Camera position in world space."""
        return self.camera_to_world[:3, 3].copy()

    @property
    def forward(self) -> np.ndarray:
        """Unit viewing direction (camera -Z) in world space."""
        return _normalised(-self.camera_to_world[:3, 2])

    @property
    def near(self) -> float:
        p = self.projection_matrix
        if self.is_orthographic:
            return float((p[2, 3] + 1.0) / p[2, 2])
        return float(p[2, 3] / (p[2, 2] - 1.0))

    @property
    def far(self) -> float:
        p = self.projection_matrix
        if self.is_orthographic:
            return float((p[2, 3] - 1.0) / p[2, 2])
        return float(p[2, 3] / (p[2, 2] + 1.0))

    # --- pixels <-> world ---------------------------------------------------------------
    def _pixel_centre_ndc(self):
        """NDC x, y of all pixel centres, shape (H, W); row 0 at the bottom (y = -1 side)."""
        xs = (np.arange(self.width) + 0.5) / self.width * 2.0 - 1.0
        ys = (np.arange(self.height) + 0.5) / self.height * 2.0 - 1.0
        ndc_x, ndc_y = np.meshgrid(xs, ys)  # indexing "xy": [row, column]
        return ndc_x, ndc_y

    def unproject_ndc(self, ndc) -> np.ndarray:
        """World-space points of NDC coordinates ``(..., 3)``."""
        ndc = np.asarray(ndc, dtype=np.float64)
        homog = np.concatenate([ndc, np.ones(ndc.shape[:-1] + (1,))], axis=-1)
        world = homog @ np.linalg.inv(self.view_projection).T
        return world[..., :3] / world[..., 3:4]

    def project(self, points) -> np.ndarray:
        """World points ``(..., 3)`` -> window coordinates ``(..., 3)``: x, y in pixels with
        pixel centres at half-integers (row 0 bottom), z the [0, 1] depth-buffer value."""
        pts = np.asarray(points, dtype=np.float64)
        homog = np.concatenate([pts, np.ones(pts.shape[:-1] + (1,))], axis=-1)
        clip = homog @ self.view_projection.T
        ndc = clip[..., :3] / clip[..., 3:4]
        return np.stack(
            [
                (ndc[..., 0] + 1.0) * 0.5 * self.width,
                (ndc[..., 1] + 1.0) * 0.5 * self.height,
                (ndc[..., 2] + 1.0) * 0.5,
            ],
            axis=-1,
        )

    def rays(self):
        """Ray origins and unit directions through pixel centres, each ``(H, W, 3)`` float64.

        Row 0 is the bottom image row. Perspective: origins are the eye. Orthographic:
        origins lie on the near plane and all directions equal ``forward``.
        """
        ndc_x, ndc_y = self._pixel_centre_ndc()
        near_pts = self.unproject_ndc(np.stack([ndc_x, ndc_y, -np.ones_like(ndc_x)], axis=-1))
        far_pts = self.unproject_ndc(np.stack([ndc_x, ndc_y, np.ones_like(ndc_x)], axis=-1))
        directions = far_pts - near_pts
        directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
        if self.is_orthographic:
            origins = near_pts
        else:
            origins = np.broadcast_to(self.eye, near_pts.shape).copy()
        return origins, directions

    def ray_clip_range(self, directions=None):
        """Per-pixel ray distances ``(t_min, t_max)`` to the near and far clip planes, each (H, W).

        Orthographic: ``(0, far - near)``. Perspective: ``near / cos``, ``far / cos`` where
        ``cos`` is the cosine between the ray and the viewing axis.
        """
        if directions is None:
            _, directions = self.rays()
        cos = directions @ self.forward
        if self.is_orthographic:
            t_min = np.zeros(cos.shape)
            t_max = np.full(cos.shape, self.far - self.near)
        else:
            t_min = self.near / cos
            t_max = self.far / cos
        return t_min, t_max

    def depth_buffer_to_distance(self, depth) -> np.ndarray:
        """Window depth ``(H, W)`` in [0, 1] (row 0 bottom, default glDepthRange) -> ray
        distance from this camera's ray origins. Depth >= 1 (cleared buffer) maps to +inf."""
        depth = np.asarray(depth, dtype=np.float64)
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth must have shape {(self.height, self.width)}")
        ndc_x, ndc_y = self._pixel_centre_ndc()
        pts = self.unproject_ndc(np.stack([ndc_x, ndc_y, depth * 2.0 - 1.0], axis=-1))
        origins, _ = self.rays()
        dist = np.linalg.norm(pts - origins, axis=-1)
        return np.where(depth >= 1.0, np.inf, dist)

    def __repr__(self) -> str:
        kind = "orthographic" if self.is_orthographic else "perspective"
        return f"Camera({kind}, {self.width}x{self.height}, eye={self.eye.round(4).tolist()})"

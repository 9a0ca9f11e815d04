# SPDX-License-Identifier: GPL-3.0-or-later
"""Camera conventions shared by the CPU reference and the GPU renderer (bpy-free)."""

import numpy as np
import pytest

from preintegrated_volumes.core.camera import Camera


def _persp(width=33, height=21, eye=(3.0, -4.0, 2.0), target=(0.5, 0.25, -0.5)):
    return Camera.perspective(eye, target, (0, 0, 1), 50.0, width, height, near=0.1, far=50.0)


def _ortho(width=33, height=21, eye=(3.0, -4.0, 2.0), target=(0.5, 0.25, -0.5)):
    return Camera.orthographic(eye, target, (0, 0, 1), 4.0, width, height, near=0.1, far=50.0)


@pytest.mark.parametrize("make", [_persp, _ortho])
def test_centre_pixel_ray_hits_target(make):
    cam = make()  # odd sizes: a pixel centre sits exactly on the optical axis
    origins, directions = cam.rays()
    assert origins.shape == directions.shape == (21, 33, 3)
    o, d = origins[10, 16], directions[10, 16]
    target = np.array([0.5, 0.25, -0.5])
    t = np.dot(target - o, d)
    np.testing.assert_allclose(o + t * d, target, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize("make", [_persp, _ortho])
def test_row_zero_is_bottom_and_column_zero_is_left(make):
    cam = make()
    _, d = cam.rays()
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(cam.forward, up)
    origins, _ = cam.rays()
    if cam.is_orthographic:  # parallel rays: the origins move instead
        assert np.dot(origins[0, 16] - origins[-1, 16], up) < 0
        assert np.dot(origins[10, 0] - origins[10, -1], right) < 0
    else:
        assert np.dot(d[0, 16], up) < np.dot(d[-1, 16], up)
        assert np.dot(d[10, 0], right) < np.dot(d[10, -1], right)


def test_project_round_trip_uses_pixel_centres():
    for cam in (_persp(), _ortho()):
        origins, directions = cam.rays()
        pts = origins + 3.7 * directions
        win = cam.project(pts)
        cols, rows = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        np.testing.assert_allclose(win[..., 0], cols, atol=1e-8)
        np.testing.assert_allclose(win[..., 1], rows, atol=1e-8)


def test_orthographic_rays_parallel_on_near_plane():
    cam = _ortho()
    origins, directions = cam.rays()
    np.testing.assert_allclose(directions, np.broadcast_to(cam.forward, directions.shape), atol=1e-12)
    # every origin lies on the near plane
    np.testing.assert_allclose((origins - cam.eye) @ cam.forward, cam.near, atol=1e-9)
    # the image spans ortho_height vertically and aspect * ortho_height horizontally
    up = np.cross(np.cross(cam.forward, (0, 0, 1)), cam.forward)
    up /= np.linalg.norm(up)
    span_v = np.dot(origins[-1, 16] - origins[0, 16], up)
    np.testing.assert_allclose(span_v, 4.0 * (cam.height - 1) / cam.height, atol=1e-9)


def test_perspective_rays_start_at_eye_and_span_fov():
    cam = Camera.perspective((0, 0, 5), (0, 0, 0), (0, 1, 0), 60.0, 40, 20, near=0.5, far=20.0)
    origins, directions = cam.rays()
    np.testing.assert_allclose(origins, np.broadcast_to([0, 0, 5], origins.shape))
    # Top edge of the frustum is at 30° above the axis: pixel-centre rays lie just inside.
    top = directions[-1, 20]
    angle = np.degrees(np.arctan2(top[1], -top[2]))
    expected = np.degrees(np.arctan(np.tan(np.radians(30.0)) * (1.0 - 1.0 / 20.0)))  # top row centre: ndc 1 - 1/H
    np.testing.assert_allclose(angle, expected, atol=1e-9)
    # horizontal: aspect 2
    right = directions[10, -1]
    expected_h = np.degrees(np.arctan(2 * np.tan(np.radians(30.0)) * (1.0 - 1.0 / 40.0)))
    np.testing.assert_allclose(np.degrees(np.arctan2(right[0], -right[2])), expected_h, atol=1e-9)


def test_near_far_recovered_from_matrices():
    for cam in (_persp(), _ortho()):
        assert cam.near == pytest.approx(0.1)
        assert cam.far == pytest.approx(50.0)
    assert _ortho().is_orthographic and not _persp().is_orthographic


def test_view_matrix_is_world_to_camera_looking_down_minus_z():
    cam = _persp()
    target_cam = cam.view_matrix @ np.array([0.5, 0.25, -0.5, 1.0])
    assert target_cam[0] == pytest.approx(0, abs=1e-12)
    assert target_cam[1] == pytest.approx(0, abs=1e-12)
    assert target_cam[2] < 0
    np.testing.assert_allclose(cam.view_matrix @ np.append(cam.eye, 1.0), [0, 0, 0, 1], atol=1e-12)


def test_clip_range_and_depth_buffer_conversion():
    for cam in (_persp(), _ortho()):
        origins, directions = cam.rays()
        t_min, t_max = cam.ray_clip_range()
        near_pts = origins + t_min[..., None] * directions
        far_pts = origins + t_max[..., None] * directions
        np.testing.assert_allclose(cam.project(near_pts)[..., 2], 0.0, atol=1e-9)
        np.testing.assert_allclose(cam.project(far_pts)[..., 2], 1.0, atol=1e-9)
        # a depth buffer made from known distances converts back
        dist = np.full((cam.height, cam.width), 6.5)
        window_z = cam.project(origins + dist[..., None] * directions)[..., 2]
        np.testing.assert_allclose(cam.depth_buffer_to_distance(window_z), dist, rtol=1e-6)
        cleared = cam.depth_buffer_to_distance(np.ones((cam.height, cam.width)))
        assert np.all(np.isinf(cleared))


def test_camera_from_raw_matrices_matches_constructor():
    cam = _persp()
    clone = Camera(cam.view_matrix, cam.projection_matrix, cam.width, cam.height)
    for a, b in zip(cam.rays(), clone.rays()):
        np.testing.assert_allclose(a, b)


def test_bad_arguments():
    with pytest.raises(ValueError):
        Camera.perspective((0, 0, 1), (0, 0, 0), (0, 0, 1), 50, 8, 8)  # up parallel to view
    with pytest.raises(ValueError):
        Camera(np.eye(4), np.eye(4), 0, 8)

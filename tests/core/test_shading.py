# SPDX-License-Identifier: GPL-3.0-or-later
"""core.shading: gradients, normals and the Blinn-Phong factor (bpy-free).

Exact rules are checked exactly (to float32/float64 rounding): central differences inside,
one-sided differences on the border, exact gradients of linear fields, the world transform
``g_w = world_to_object[:3, :3].T @ g_obj``, normal orientation and the lighting formula.
"""

import numpy as np
import pytest

from preintegrated_volumes.core.shading import (
    GRADIENT_EPS,
    Isosurface,
    Lighting,
    blinn_phong_factor,
    gradient_grid,
    light_directions,
    object_gradient_to_world,
    shading_factor,
    surface_normals,
)
from preintegrated_volumes.core.volume import VolumeGrid, trilinear_clamped
from core_helpers import rotation as _rotation


# --- dataclasses --------------------------------------------------------------------------
def test_lighting_defaults_and_validation():
    lit = Lighting()
    assert (lit.ambient, lit.diffuse, lit.specular, lit.shininess) == (0.2, 0.7, 0.3, 32.0)
    assert lit.light_direction is None and lit.headlight and lit.two_sided
    lit = Lighting(light_direction=(0, 3, 4))
    np.testing.assert_allclose(lit.light_direction, (0, 0.6, 0.8))  # normalised
    assert not lit.headlight
    for bad in (dict(ambient=-0.1), dict(shininess=0), dict(light_direction=(0, 0, 0)),
                dict(light_direction=(1, 2)), dict(diffuse=float("nan"))):
        with pytest.raises(ValueError):
            Lighting(**bad)


def test_isosurface_validation():
    iso = Isosurface(0.25, (1, 0.5, 0), 0.4)
    assert iso.colour == (1.0, 0.5, 0.0) and iso.opacity == 0.4 and iso.enabled
    assert Isosurface(0.5).colour == (1.0, 1.0, 1.0)
    for bad in (dict(value=1.5), dict(value=0.5, opacity=1.2), dict(value=0.5, colour=(1, -1, 0)),
                dict(value=0.5, colour=(1, 1))):
        with pytest.raises(ValueError):
            Isosurface(**bad)


# --- gradients ----------------------------------------------------------------------------
def test_gradient_exact_for_linear_fields_anisotropic_voxels():
    vs = np.array([0.3, 0.5, 0.7])
    vol = VolumeGrid(np.zeros((5, 4, 6)), voxel_size=vs)
    p = vol.voxel_centres_object()
    coef = np.array([0.11, -0.07, 0.05])
    data = 0.5 + p @ coef
    grad = gradient_grid(data, vs)
    assert grad.dtype == np.float32 and grad.shape == (5, 4, 6, 3)
    # interior (central) and border (one-sided) voxels alike
    np.testing.assert_allclose(grad, np.broadcast_to(coef, grad.shape), atol=1e-6)
    # the interpolated gradient anywhere (also in the clamped outer half voxel) is exact too
    idx = np.random.default_rng(0).uniform(-1.0, 7.0, size=(50, 3))
    np.testing.assert_allclose(trilinear_clamped(grad, idx), np.broadcast_to(coef, (50, 3)), atol=1e-6)


def test_gradient_difference_rule_and_borders():
    rng = np.random.default_rng(1)
    s = rng.random((5, 3, 4))
    vs = (0.5, 2.0, 0.25)
    g = gradient_grid(s, vs).astype(np.float64)
    # x: central inside, one-sided at both borders
    np.testing.assert_allclose(g[2, 1, 2, 0], (s[3, 1, 2] - s[1, 1, 2]) / (2 * 0.5), rtol=1e-6)
    np.testing.assert_allclose(g[0, 1, 2, 0], (s[1, 1, 2] - s[0, 1, 2]) / 0.5, rtol=1e-6)
    np.testing.assert_allclose(g[4, 1, 2, 0], (s[4, 1, 2] - s[3, 1, 2]) / 0.5, rtol=1e-6)
    # y (size 3): one interior voxel
    np.testing.assert_allclose(g[3, 1, 0, 1], (s[3, 2, 0] - s[3, 0, 0]) / (2 * 2.0), rtol=1e-6)
    np.testing.assert_allclose(g[3, 2, 0, 1], (s[3, 2, 0] - s[3, 1, 0]) / 2.0, rtol=1e-6)
    # z
    np.testing.assert_allclose(g[1, 0, 3, 2], (s[1, 0, 3] - s[1, 0, 2]) / 0.25, rtol=1e-6)
    np.testing.assert_allclose(g[1, 0, 1, 2], (s[1, 0, 2] - s[1, 0, 0]) / (2 * 0.25), rtol=1e-6)
    # quadratic along x: central differences are exact for the derivative at interior voxels
    x = np.arange(6.0)
    q = np.broadcast_to((0.01 * x**2)[:, None, None], (6, 2, 2))
    gq = gradient_grid(q, 1.0)[..., 0]
    np.testing.assert_allclose(gq[1:-1, 0, 0], 0.02 * x[1:-1], atol=1e-7)
    np.testing.assert_allclose(gq[[0, -1], 0, 0], [0.01, 0.01 * (25 - 16)], atol=1e-7)


def test_gradient_size_one_and_two_axes():
    s = np.array([[[0.2, 0.6]]])  # shape (1, 1, 2)
    g = gradient_grid(s, 0.5)
    np.testing.assert_allclose(g[..., 0], 0.0)
    np.testing.assert_allclose(g[..., 1], 0.0)
    np.testing.assert_allclose(g[0, 0, :, 2], [0.8, 0.8], rtol=1e-6)  # one-sided both ends
    assert not gradient_grid(np.ones((1, 1, 1))).any()
    with pytest.raises(ValueError):
        gradient_grid(np.ones((2, 2)))
    with pytest.raises(ValueError):
        gradient_grid(np.ones((2, 2, 2)), voxel_size=0.0)


def test_world_gradient_transform_matches_world_finite_differences():
    # linear object-space field under rotation, anisotropic scale and translation:
    # the world gradient must equal finite differences of VolumeGrid.sample in world space
    m = _rotation((1, 2, -1), 37) @ np.diag([1.7, 0.6, 1.1, 1.0])
    m[:3, 3] = (0.3, -0.2, 0.5)
    vs = (0.3, 0.25, 0.4)
    vol = VolumeGrid(np.zeros((6, 8, 5)), voxel_size=vs, object_matrix=m)
    coef = np.array([0.2, -0.15, 0.1])
    vol.data = (0.5 + vol.voxel_centres_object() @ coef).astype(np.float32)
    g_obj = gradient_grid(vol.data, vs)[2, 3, 1]
    g_world = object_gradient_to_world(g_obj, vol.world_to_object)
    x = m[:3, :3] @ vol.voxel_centres_object()[2, 3, 1] + m[:3, 3]
    h = 1e-3
    fd = np.array([(vol.sample(x + h * e) - vol.sample(x - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(g_world, fd, atol=2e-5)
    np.testing.assert_allclose(g_world, np.linalg.inv(m[:3, :3]).T @ coef, atol=2e-6)


# --- normals and lighting -----------------------------------------------------------------
def test_surface_normals_orientation_two_sided_and_undefined():
    g = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, -3.0], [1e-8, 0.0, 0.0], [3.0, 4.0, 0.0]])
    v = np.array([0.0, 0.0, 1.0])
    one = surface_normals(g, v, two_sided=False)
    np.testing.assert_allclose(one, [[0, 0, -1], [0, 0, 1], [0, 0, 0], [-0.6, -0.8, 0]])
    two = surface_normals(g, v, two_sided=True)
    np.testing.assert_allclose(two, [[0, 0, 1], [0, 0, 1], [0, 0, 0], [-0.6, -0.8, 0]])  # n.V = 0: kept
    assert GRADIENT_EPS == 1e-6
    assert surface_normals([[0, 0, 0.99e-6]], v).tolist() == [[0.0, 0.0, 0.0]]
    assert surface_normals([[0, 0, 1.01e-6]], v)[0, 2] == pytest.approx(1.0)


def test_blinn_phong_factor_hand_computed():
    lit = Lighting(ambient=0.1, diffuse=0.6, specular=0.5, shininess=8.0)
    v = np.array([0.0, 0.0, 1.0])
    light = np.array([0.6, 0.0, 0.8])
    n = np.array([0.0, 0.0, 1.0])
    h = (light + v) / np.linalg.norm(light + v)
    expected = 0.1 + 0.6 * 0.8 + 0.5 * h[2] ** 8
    assert blinn_phong_factor(n, light, v, lit) == pytest.approx(expected, rel=1e-12)
    # facing away from the light: ambient only; zero normal: unshaded (f = 1)
    assert blinn_phong_factor(-n, light, v, lit) == pytest.approx(0.1)
    assert blinn_phong_factor(np.zeros(3), light, v, lit) == 1.0
    # light exactly behind the surface as seen from the eye: H undefined -> no specular
    assert blinn_phong_factor(n, -v, v, lit) == pytest.approx(0.1)
    # vectorised with broadcasting
    normals = np.stack([n, -n, np.zeros(3), np.array([0.6, 0.0, 0.8])])
    f = blinn_phong_factor(normals[:, None, :], light, v, lit)
    assert f.shape == (4, 1)
    np.testing.assert_allclose(f[:3, 0], [expected, 0.1, 1.0])
    h4 = np.array([0.6, 0.0, 0.8]) @ h
    np.testing.assert_allclose(f[3, 0], 0.1 + 0.6 * 1.0 + 0.5 * h4**8)


def test_headlight_and_shading_factor():
    lit = Lighting()  # headlight
    v = np.array([[0.0, 0.0, 1.0], [0.0, 0.6, 0.8]])
    np.testing.assert_array_equal(light_directions(v, lit), v)
    # head-on: n.L = n.H = 1 -> ambient + diffuse + specular
    g = np.array([[0.0, 0.0, -5.0], [0.0, 0.0, -5.0]])  # n = +z
    f = shading_factor(g, v, lit)
    np.testing.assert_allclose(f[0], 1.2)
    np.testing.assert_allclose(f[1], 0.2 + 0.7 * 0.8 + 0.3 * 0.8**32)
    # two-sided: the same value seen from the other side; one-sided: ambient only
    np.testing.assert_allclose(shading_factor(-g, v, lit), f)
    np.testing.assert_allclose(shading_factor(-g, v, Lighting(two_sided=False)), [0.2, 0.2])
    fixed = Lighting(light_direction=(1.0, 0.0, 0.0))
    np.testing.assert_allclose(light_directions(v, fixed), [[1, 0, 0], [1, 0, 0]])
    assert shading_factor(np.zeros((2, 3)), v, fixed).tolist() == [1.0, 1.0]

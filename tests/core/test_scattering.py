# SPDX-License-Identifier: GPL-3.0-or-later
"""Single scattering (core.scattering) and its CPU reference (render_media with lighting),
bpy-free, against closed forms. Tolerances per test."""

import math

import numpy as np
import pytest

from preintegrated_volumes.core import fields
from preintegrated_volumes.core.camera import Camera
from preintegrated_volumes.core.reference_media import Medium, optical_depth_toward, render_media
from preintegrated_volumes.core.scattering import (Light, ScatteringMedium, SceneLighting,
                                                    henyey_greenstein)
from preintegrated_volumes.core.volume import VolumeGrid
from core_helpers import ConstantTF


def _slab(tau, thickness=0.5, width=4.0, n=4, centre=(0.0, 0.0, 0.0)):
    matrix = np.eye(4)
    matrix[:3, 3] = centre
    voxel = np.array([width, width, thickness]) / n
    return VolumeGrid(fields.homogeneous(n, 0.5), voxel_size=voxel, object_matrix=matrix)


def _camera(eye=(0, 0, 5), size=8):
    up = (0, 1, 0)
    return Camera.orthographic(eye, (0, 0, 0), up, 1.0, size, size, near=0.1, far=20.0)


def test_henyey_greenstein_integrates_to_one_and_is_isotropic_at_zero():
    mu = np.linspace(-1.0, 1.0, 200001)
    for g in (-0.8, -0.3, 0.0, 0.4, 0.9):
        total = 2.0 * math.pi * np.trapezoid(henyey_greenstein(mu, g), mu)
        assert total == pytest.approx(1.0, abs=1e-4)
    np.testing.assert_allclose(henyey_greenstein(mu[::1000], 0.0), 1.0 / (4.0 * math.pi))
    assert henyey_greenstein(1.0, 0.5) > henyey_greenstein(-1.0, 0.5)   # forward peak
    with pytest.raises(ValueError):
        henyey_greenstein(0.0, 1.0)


def test_lights_follow_blenders_units():
    sun = Light("SUN", (1.0, 0.5, 0.25), 3.0, direction=(0, 0, -2), volume_factor=2.0)
    np.testing.assert_allclose(sun.irradiance(np.zeros((2, 3))), [[6.0, 3.0, 1.5]] * 2)
    to_light, distance = sun.toward(np.zeros((1, 3)))
    np.testing.assert_allclose(to_light, [[0, 0, 1]]) and np.isinf(distance).all()
    point = Light("POINT", (1, 1, 1), 100.0, position=(0, 0, 2))
    expected = 100.0 / (4 * math.pi * 4.0)
    np.testing.assert_allclose(point.irradiance(np.zeros((1, 3))), [[expected] * 3])
    spot = Light("SPOT", (1, 1, 1), 100.0, position=(0, 0, 2), direction=(0, 0, -1),
                 spot_size=math.radians(60), spot_blend=0.0)
    inside, outside = spot.irradiance(np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    np.testing.assert_allclose(inside, expected) and np.testing.assert_allclose(outside, 0.0)
    soft = Light("SPOT", (1, 1, 1), 1.0, position=(0, 0, 0), direction=(0, 0, -1),
                 spot_size=math.radians(90), spot_blend=0.5)
    edge = math.radians(40)   # inside the blend band (45 deg half angle)
    factor = soft.spot_factor(np.array([math.sin(edge), 0.0, -math.cos(edge)]))
    assert 0.0 < factor < 1.0
    for bad in (dict(kind="NEON"), dict(kind="SUN", strength=-1.0),
                dict(kind="SUN", colour=(1, 1)), dict(kind="SUN", direction=(0, 0, 0))):
        with pytest.raises(ValueError):
            Light(**bad)
    with pytest.raises(ValueError, match="at most"):
        SceneLighting(lights=(sun,) * 5)


def test_shadow_ray_optical_depth_is_beer_lambert_through_every_box():
    """Two stacked slabs above a point: the sun's shadow ray crosses both (tau L summed);
    a point light between them sees only the lower one."""
    lower, upper = _slab(2.0, 0.5, centre=(0, 0, 0)), _slab(3.0, 0.25, centre=(0, 0, 1.0))
    media = [Medium(lower, ConstantTF(2.0, (1, 1, 1))), Medium(upper, ConstantTF(3.0, (1, 1, 1)))]
    point = np.array([[0.1, 0.2, -0.1]])          # inside the lower slab, 0.35 below its top
    sun = Light("SUN", direction=(0, 0, -1))
    depth = optical_depth_toward(media, point, sun, step=0.01)
    assert depth[0] == pytest.approx(2.0 * 0.35 + 3.0 * 0.25, rel=1e-9)
    lamp = Light("POINT", position=(0.1, 0.2, 0.6))
    assert optical_depth_toward(media, point, lamp, 0.01)[0] == pytest.approx(0.7, rel=1e-9)


@pytest.mark.parametrize("g", (0.0, 0.6))
def test_sunlit_slab_at_normal_incidence_is_the_closed_form(g):
    """A homogeneous slab (extinction s, thickness L, albedo a) under a sun straight above,
    seen straight down: L_out = a s E p(-1) (1 - exp(-2 s L)) / (2 s) (attenuated toward the
    light and the viewer alike), alpha = 1 - exp(-s L). Bound 1e-4 relative at the default
    steps (the midpoint rule on an exponential)."""
    sigma, thickness, albedo, strength = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 5.0
    grid = _slab(sigma, thickness)
    medium = Medium(grid, ConstantTF(sigma, (0.2, 0.2, 0.2)), ScatteringMedium(tuple(albedo), g))
    lighting = SceneLighting((Light("SUN", strength=strength, direction=(0, 0, -1)),))
    image = render_media([medium], _camera(), step=0.005, lighting=lighting)
    phase = henyey_greenstein(-1.0, g)
    expected = (albedo * sigma * strength * phase
                * -np.expm1(-2 * sigma * thickness) / (2 * sigma))
    np.testing.assert_allclose(image[4, 4, :3], expected, rtol=1e-4)
    assert image[4, 4, 3] == pytest.approx(-math.expm1(-sigma * thickness), rel=1e-6)


@pytest.mark.parametrize("zenith, g", ((30.0, 0.0), (50.0, 0.6), (75.0, 0.3)))
def test_sunlit_slab_at_oblique_incidence_is_the_closed_form(zenith, g):
    """The slab under a sun ``zenith`` from the vertical, seen straight down: the CPU
    reference (shadow rays) against ``closed_forms.oblique_sun_closed_form``, a E p(-mu) mu
    (1 - exp(-s L (1 + 1 / mu))) / (1 + mu), at every pixel (the slab wide enough that each
    pixel's light paths stay inside it). Bound 2e-4 relative at these steps (measured 9.7e-6,
    1.5e-5, 6.0e-5: the midpoint rule on the exponentials); the closed form the renderer's
    oblique tests are held to."""
    from closed_forms import oblique_sun_closed_form
    sigma, thickness, albedo, strength = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 5.0
    grid = _slab(sigma, thickness, width=6.0)
    medium = Medium(grid, ConstantTF(sigma, (0.2, 0.2, 0.2)), ScatteringMedium(tuple(albedo), g))
    theta = math.radians(zenith)
    sun = Light("SUN", strength=strength, direction=(math.sin(theta), 0.0, -math.cos(theta)))
    image = render_media([medium], _camera(), step=0.005, lighting=SceneLighting((sun,)),
                         shadow_step=0.005)
    expected = oblique_sun_closed_form(albedo, sigma, thickness, strength, theta, g)
    print(f"{zenith} deg: max relative {np.abs(image[..., :3] / expected - 1).max():.1e}")
    np.testing.assert_allclose(image[..., :3], np.broadcast_to(expected, image[..., :3].shape),
                               rtol=2e-4)


def test_ambient_light_scatters_unshadowed():
    """World colour only: source a s L_amb, so the slab shows a L_amb alpha."""
    sigma = 0.8
    medium = Medium(_slab(sigma), ConstantTF(sigma, (1, 1, 1)), ScatteringMedium((0.5, 0.5, 1.0)))
    image = render_media([medium], _camera(), lighting=SceneLighting((), (0.2, 0.4, 0.6)))
    alpha = -math.expm1(-sigma * 0.5)
    np.testing.assert_allclose(image[4, 4, :3], np.array([0.1, 0.2, 0.6]) * alpha, rtol=1e-5)


def test_an_opaque_blocker_between_the_light_and_a_volume_leaves_it_dark():
    """A thin lit slab; a dense (optical depth 60) non-scattering slab above it, outside the
    view: the lit slab goes dark (< 1e-20 of its lit value), and it shadows only where it
    covers."""
    thin = Medium(_slab(0.5, 0.1), ConstantTF(0.5, (1, 1, 1)), ScatteringMedium((1, 1, 1)))
    blocker = Medium(_slab(300.0, 0.2, width=2.0, centre=(-1.0, 0.0, 2.0)),
                     ConstantTF(300.0, (0, 0, 0)))
    lighting = SceneLighting((Light("SUN", strength=3.0, direction=(0, 0, -1)),))
    camera = Camera.orthographic((0, 0, 1.5), (0, 0, 0), (0, 1, 0), 3.0, 12, 12, near=0.1,
                                 far=20.0)
    lit = render_media([thin], camera, lighting=lighting)
    shadowed = render_media([thin, blocker], camera, lighting=lighting)
    left, right = shadowed[6, 1, :3], shadowed[6, 10, :3]      # x < -0.? under the blocker
    assert lit[6, 1, :3].min() > 1e-3
    assert left.max() < 1e-20 * lit[6, 1, :3].min() + 1e-30
    np.testing.assert_allclose(right, lit[6, 10, :3], rtol=1e-6)


@pytest.mark.parametrize("g, ratio", ((0.0, 1.0), (0.5, ((1.5 / 0.5 ** 2) / (0.5 / 1.5 ** 2)))))
def test_front_and_back_lighting_differ_by_the_phase_only(g, ratio):
    """An optically thin slab seen from above, lit by a sun from behind the camera
    (backscatter, cos theta = -1) and from below (forward, +1): with g = 0 the two views
    agree (to the thin slab's O(sigma L) attenuation difference: 1e-3), and with g = 0.5
    they differ by p(1) / p(-1) = 27."""
    sigma = 0.01
    medium = Medium(_slab(sigma, 0.2), ConstantTF(sigma, (1, 1, 1)), ScatteringMedium((1, 1, 1), g))
    back = render_media([medium], _camera(), lighting=SceneLighting(
        (Light("SUN", direction=(0, 0, -1)),)))
    front = render_media([medium], _camera(), lighting=SceneLighting(
        (Light("SUN", direction=(0, 0, 1)),)))
    assert front[4, 4, 0] / back[4, 4, 0] == pytest.approx(ratio, rel=2e-3)


def test_scattering_needs_lighting_and_continuous_samples():
    medium = Medium(_slab(1.0), ConstantTF(1.0, (1, 1, 1)), ScatteringMedium())
    with pytest.raises(ValueError, match="lighting"):
        render_media([medium], _camera())
    with pytest.raises(ValueError):
        ScatteringMedium(albedo=(1.2, 0, 0))
    with pytest.raises(ValueError):
        ScatteringMedium(anisotropy=0.99)


def test_a_per_voxel_colour_tints_the_scattering_as_cycles_reads_it():
    """Medium.colour (a smoke's colour grids): RGB premultiplied by A, both interpolated,
    then divided. A constant colour c is an albedo c (to 1e-6 of the albedo-c slab); a
    colour whose RGB and A both scale with the density gives that colour wherever the
    density is (the division undoes the premultiplication); extinction never changes."""
    from preintegrated_volumes.core.reference_media import colour_at
    sigma, strength = 1.6, 5.0
    grid = _slab(sigma)
    lighting = SceneLighting((Light("SUN", strength=strength, direction=(0, 0, -1)),))
    tint = np.array([0.9, 0.5, 0.1])
    density = np.linspace(0.2, 1.0, 4)[:, None, None] * np.ones((4, 4, 4))
    rgba = np.concatenate([tint * density[..., None], density[..., None]], axis=-1)
    index = np.random.default_rng(1).uniform(0.0, 3.0, (50, 3))
    np.testing.assert_allclose(colour_at(rgba, index), np.broadcast_to(tint, (50, 3)),
                               rtol=1e-6)
    coloured = Medium(grid, ConstantTF(sigma, (0.2, 0.2, 0.2)), ScatteringMedium((1, 1, 1)),
                      rgba.astype(np.float32))
    plain = Medium(grid, ConstantTF(sigma, (0.2, 0.2, 0.2)), ScatteringMedium(tuple(tint)))
    a = render_media([coloured], _camera(), lighting=lighting)
    b = render_media([plain], _camera(), lighting=lighting)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="RGBA on its voxels"):
        render_media([Medium(grid, ConstantTF(sigma, (1, 1, 1)), ScatteringMedium(),
                             np.ones((4, 4, 4, 3)))], _camera(), lighting=lighting)


def test_a_rectangles_solid_angle_is_exact_near_and_far_and_zero_behind():
    """core.scattering.rectangle_solid_angle: on the axis of an a x b rectangle at distance
    d it is 4 asin(ab / sqrt((a² + 4d²)(b² + 4d²))) (to 1e-12); off the axis and close it is
    the quadrature of cos(theta') / r² over the rectangle (to 1e-6); far away A cos(theta) /
    r² (to 1e-6 at 1000 sides); 0 behind it (one-sided)."""
    from preintegrated_volumes.core.scattering import rectangle_solid_angle
    a, b, normal = 0.6, 0.2, np.array([0.0, 0.0, -1.0])
    u, v = np.array([a / 2, 0, 0]), np.array([0, b / 2, 0])
    for d in (0.05, 0.5, 3.0):
        exact = 4 * math.asin(a * b / math.sqrt((a * a + 4 * d * d) * (b * b + 4 * d * d)))
        assert rectangle_solid_angle(np.array([0, 0, d]), u, v, normal) == pytest.approx(
            exact, rel=1e-12)
    point = np.array([0.4, -0.3, -0.25])                    # below, beside the edge
    n = 800
    xs = (np.arange(n) + 0.5) / n * a - a / 2
    ys = (np.arange(n) + 0.5) / n * b - b / 2
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    offset = np.stack([X - point[0], Y - point[1], np.full_like(X, -point[2])], axis=-1)
    r = np.linalg.norm(offset, axis=-1)
    quadrature = np.sum(offset[..., 2] / r ** 3) * (a / n) * (b / n)
    assert rectangle_solid_angle(-point, u, v, normal) == pytest.approx(quadrature, rel=1e-6)
    direction = np.array([0.3, -0.2, -1.0])
    far = 1000 * a * direction / np.linalg.norm(direction)
    cos_theta = float(far @ normal) / np.linalg.norm(far)
    assert rectangle_solid_angle(-far, u, v, normal) == pytest.approx(
        a * b * cos_theta / float(far @ far), rel=1e-6)
    assert rectangle_solid_angle(np.array([0, 0, -0.5]), u, v, normal) == 0.0


def test_an_area_light_is_a_one_sided_lambertian_emitter_in_blenders_units():
    """An area light of power P: radiance P / (pi A) (Cycles' area.h), so far away it gives
    P cos(theta) / (pi r²) (to 1e-5 at 300 sides) whatever its shape (a disk is the square of
    its area); nothing behind it; its object's scale sizes it; a square and a disk take one
    size for both sides."""
    power, colour = 50.0, (1.0, 0.5, 0.25)
    down = (0.0, 0.0, -1.0)
    points = np.array([[0.0, 0.0, -30.0], [12.0, 5.0, -30.0], [0.0, 0.0, 30.0]])
    for shape, size, size_y in (("SQUARE", 0.1, 7.0), ("RECTANGLE", 0.1, 0.05),
                                ("DISK", 0.1, 7.0), ("ELLIPSE", 0.08, 0.05)):
        light = Light("AREA", colour, power, direction=down, shape=shape, size=size,
                      size_y=size_y)
        assert light.size_y == (size if shape in ("SQUARE", "DISK") else size_y)
        irradiance = light.irradiance(points)
        for point, got in zip(points[:2], irradiance[:2]):
            r2 = float(point @ point)
            expected = power * (-point[2] / math.sqrt(r2)) / (math.pi * r2) * np.array(colour)
            np.testing.assert_allclose(got, expected, rtol=1e-5)
        np.testing.assert_array_equal(irradiance[2], 0.0)
    scaled = Light("AREA", colour, power, direction=down, size=0.1, local_x=(2, 0, 0),
                   local_y=(0, 3, 0))
    np.testing.assert_allclose(scaled.half_extents[0], (0.1, 0, 0))
    np.testing.assert_allclose(scaled.half_extents[1], (0, 0.15, 0))
    far = points[:1] * 10
    np.testing.assert_allclose(scaled.irradiance(far), Light(
        "AREA", colour, power, direction=down, size=0.1).irradiance(far), rtol=1e-4)
    for bad in (dict(shape="STAR"), dict(size=0.0), dict(size_y=float("nan")),
                dict(local_x=(0, 0, 0))):
        with pytest.raises(ValueError):
            Light("AREA", **bad)


def test_the_cpu_reference_lights_a_layer_with_an_area_light():
    """render_media with a small area light far above a thin slab (its shadow ray toward
    the light's centre), seen straight down at the centre: the single-scattering integral
    over depth t of a s E(t) p(-1) exp(-2 s t) with the far field E = P / (pi (h + t)²), h
    the light's height over the top face, to 1e-3 relative (the light 58 sides away)."""
    sigma, thickness, power, height = 1.6, 0.5, 400.0, 6.0
    albedo = np.array([0.9, 0.6, 0.3])
    medium = Medium(_slab(sigma, thickness), ConstantTF(sigma, (0.2, 0.2, 0.2)),
                    ScatteringMedium(tuple(albedo)))
    lamp = Light("AREA", strength=power, position=(0, 0, height), direction=(0, 0, -1),
                 size=0.1)
    image = render_media([medium], _camera(size=9), lighting=SceneLighting((lamp,)),
                         shadow_step=0.01)
    t = (np.arange(4000) + 0.5) / 4000 * thickness
    far_field = power / (math.pi * (height - thickness / 2 + t) ** 2)
    expected = albedo * sigma * henyey_greenstein(-1.0, 0.0) * np.sum(
        far_field * np.exp(-2 * sigma * t)) * (thickness / 4000)
    np.testing.assert_allclose(image[4, 4, :3], expected, rtol=1e-3)

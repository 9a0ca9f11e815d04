# SPDX-License-Identifier: GPL-3.0-or-later
"""Reference renderer: isosurfaces, shaded DVR and mixed mode (bpy-free).

Closed forms (opaque head-on surface, nested semi-transparent layers, DVR slab with a
surface inside, shaded DVR of a constant-gradient field) are checked to 1e-5..1e-3 as
stated per test; the sphere distance field against the analytic sphere: crossings within
0.5 voxel (measured ~0.04 voxel at one step per voxel), normals within 5° (measured 0.2°).
"""

import numpy as np
import pytest

from preintegrated_volumes.core import fields
from preintegrated_volumes.core.camera import Camera
from preintegrated_volumes.core.reference import (
    _segment_crossings,
    isosurface_crossings,
    render_reference,
)
from preintegrated_volumes.core.reference_march import default_step
from preintegrated_volumes.core.shading import Isosurface, Lighting, blinn_phong_factor
from preintegrated_volumes.core.volume import VolumeGrid
from core_helpers import ConstantTF, RampTF, SOFT_RAMP, rotation as _rotation


HEAD_ON = 0.2 + 0.7 + 0.3  # default Lighting, n.L = n.H = 1


def _sphere_volume(n=32):
    """s = 1 - r on a box [-1, 1]^3 (voxel 2/n): the isosurface s = v is the sphere r = 1 - v."""
    return VolumeGrid(fields.sphere_distance(n, 0.5), voxel_size=2.0 / n)


def _top_ortho(size, height, near=1.0, far=9.0):
    """Orthographic camera at z = 5 looking down -z (V = +z); odd size: a centre pixel on the axis."""
    return Camera.orthographic((0, 0, 5), (0, 0, 0), (0, 1, 0), height, size, size, near=near, far=far)


def _z_ramp_volume():
    """8^3, box [-1, 1]^3, s = k/8 + 1/16 on voxel layer k along z (exact dyadic values)."""
    layer = np.arange(8) / 8.0 + 1.0 / 16.0
    return VolumeGrid(np.broadcast_to(layer[None, None, :], (8, 8, 8)).astype(np.float32), voxel_size=0.25)


# --- crossing rules -------------------------------------------------------------------------
def test_segment_crossing_rules_half_open():
    values = np.array([0.2, 0.5, 0.8])
    # consecutive samples of one ray; each row is (s0, s1) of one segment
    cases = {
        "through a sample": ([0.1, 0.5], [0.5, 0.9]),      # 0.5 at the shared sample: once
        "touch from below": ([0.3, 0.5], [0.5, 0.3]),
        "touch from above": ([0.7, 0.5], [0.5, 0.7]),
        "plateau": ([0.3, 0.5, 0.5], [0.5, 0.5, 0.7]),
        "descending through": ([0.9, 0.5], [0.5, 0.1]),
    }
    expected_count = {"through a sample": 1, "touch from below": 1, "touch from above": 1,
                      "plateau": 1, "descending through": 1}
    for name, (s0, s1) in cases.items():
        counts, seg, j, which, frac = _segment_crossings(np.array(s0), np.array(s1), values)
        hits_05 = np.sum(values[which] == 0.5)
        assert hits_05 == expected_count[name], name
    # several isovalues inside one segment, in ray order, with exact fractions
    counts, seg, j, which, frac = _segment_crossings(np.array([0.0, 1.0]), np.array([1.0, 0.3]), values)
    assert counts.tolist() == [3, 2]
    assert seg.tolist() == [0, 0, 0, 1, 1] and j.tolist() == [0, 1, 2, 0, 1]
    np.testing.assert_allclose(values[which], [0.2, 0.5, 0.8, 0.8, 0.5])
    np.testing.assert_allclose(frac, [0.2, 0.5, 0.8, 0.2 / 0.7, 0.5 / 0.7])
    # closed at the front, open at the back, empty for a constant segment
    counts, *_ = _segment_crossings(np.array([0.2, 0.1, 0.8, 0.5]), np.array([0.3, 0.2, 0.5, 0.5]), values)
    assert counts.tolist() == [1, 0, 1, 0]


# --- sphere distance field: positions, normals, Lambert -------------------------------------
@pytest.mark.parametrize("value", [0.5, 0.3])
def test_sphere_crossings_and_normals(value):
    vol = _sphere_volume(32)
    voxel = 2.0 / 32
    radius = 1.0 - value
    cam = Camera.perspective((2.2, -3.1, 1.7), (0.05, 0.02, -0.03), (0, 0, 1), 30.0, 40, 40, near=0.1, far=20.0)
    origins, dirs = (a.reshape(-1, 3) for a in cam.rays())
    b = np.sum(origins * dirs, axis=1)
    disc = b * b - (np.sum(origins**2, axis=1) - radius**2)
    clear = disc > (0.2 * radius) ** 2  # away from grazing rays (tangent: crossings may merge)

    results = {}
    for name, step in (("coarse", voxel), ("default", None), ("fine", voxel / 128)):
        c = isosurface_crossings(vol, cam, [Isosurface(value)], step=step)
        counts = np.bincount(c.pixel, minlength=origins.shape[0])
        assert np.all(counts[clear] == 2)  # every clear ray enters and leaves the sphere
        assert np.all(counts[disc < 0] == 0)
        assert np.all(c.surface == 0)
        radial = np.abs(np.linalg.norm(c.position, axis=1) - radius) / voxel
        assert radial.max() < 0.5, name  # within 0.5 voxel of the analytic sphere
        # front and back crossings against the analytic ray parameters (non-grazing rays)
        keep = clear[c.pixel]
        sq = np.sqrt(np.maximum(disc, 0.0))
        first = np.r_[True, c.pixel[1:] != c.pixel[:-1]]
        t_exact = np.where(first, -b[c.pixel] - sq[c.pixel], -b[c.pixel] + sq[c.pixel])
        assert np.abs(c.t - t_exact)[keep].max() / voxel < 0.5, name
        # normals radial (outward, toward decreasing s), within 5 degrees
        radial_dir = c.position / np.linalg.norm(c.position, axis=1, keepdims=True)
        g_dir = -c.gradient / np.linalg.norm(c.gradient, axis=1, keepdims=True)
        angle = np.degrees(np.arccos(np.clip(np.sum(g_dir * radial_dir, axis=1), -1, 1)))
        assert angle.max() < 5.0, name
        results[name] = (c, radial.max(), angle.max())
    # measured: radial error 0.041 / 0.031 / 0.031 voxel (value 0.5), the limit being the
    # trilinear reconstruction of r; normals 0.19 degrees
    assert results["default"][1] < 0.05
    assert results["default"][2] < 1.0
    # step-induced error (vs the fine march) shrinks with the step: the crossings converge to
    # those of the trilinear field. Clear rays have exactly two crossings at every step, so
    # their lists align; non-grazing crossings only (|n.d| > 0.3, t is ill-conditioned at grazing).
    fine = results["fine"][0]
    fine_keep = clear[fine.pixel]
    well_posed = np.abs(np.sum(fine.normal * dirs[fine.pixel], axis=1))[fine_keep] > 0.3
    for name, limit in (("coarse", 0.2), ("default", 0.005)):  # measured 0.067 / 0.0011 voxel
        c = results[name][0]
        err = np.abs(c.t[clear[c.pixel]] - fine.t[fine_keep])[well_posed].max() / voxel
        assert err < limit, (name, err)


@pytest.mark.parametrize(
    "lighting",
    [Lighting(), Lighting(light_direction=(1.0, 1.0, 2.0)), Lighting(specular=0.0, diffuse=0.9)],
    ids=["headlight", "fixed-light", "diffuse-only"],
)
def test_opaque_sphere_head_on_lambert(lighting):
    vol = _sphere_volume(32)
    cam = _top_ortho(33, 1.2)
    colour = np.array([0.5, 0.6, 0.7])
    image = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[Isosurface(0.5, colour, 1.0)],
                             lighting=lighting)
    assert image.shape == (33, 33, 4) and image.dtype == np.float32
    origins, _ = cam.rays()
    x, y = origins[..., 0], origins[..., 1]
    radius = 0.5
    rr = np.hypot(x, y)
    z = np.sqrt(np.clip(radius**2 - rr**2, 0.0, None))
    n_radial = np.stack([x, y, z], axis=-1) / radius  # front hemisphere
    view = np.array([0.0, 0.0, 1.0])
    light = view if lighting.light_direction is None else np.array(lighting.light_direction)
    f = blinn_phong_factor(n_radial, light, view, lighting)
    # the centre pixel looks straight at the pole: n = V
    assert rr[16, 16] < 1e-12
    centre_expected = colour * f[16, 16]
    if lighting.headlight:
        np.testing.assert_allclose(centre_expected, colour * (lighting.ambient + lighting.diffuse + lighting.specular))
    np.testing.assert_allclose(image[16, 16, :3], centre_expected, atol=1e-3)
    assert image[16, 16, 3] == pytest.approx(1.0)
    # off-centre pixels (within 0.7 R, measured error 1.0e-3) match C f(n_radial)
    inside = rr < 0.7 * radius
    assert inside.sum() > 100
    np.testing.assert_allclose(image[..., :3][inside], (colour * f[..., None])[inside], atol=2e-3)
    np.testing.assert_allclose(image[..., 3][inside], 1.0)
    # outside the silhouette nothing at all
    assert not image[rr > radius + 2.0 / 32].any()


def _layers_closed_form(layers):
    """Front-to-back (premultiplied colour, opacity) list -> composited RGBA."""
    rgb, transmittance = np.zeros(3), 1.0
    for colour, opacity in layers:
        rgb += transmittance * colour * opacity
        transmittance *= 1.0 - opacity
    return np.concatenate([rgb, [1.0 - transmittance]])


@pytest.mark.parametrize("two_sided", [True, False])
def test_nested_semi_transparent_spheres_centre_ray(two_sided):
    vol = _sphere_volume(32)
    cam = _top_ortho(5, 0.05)  # narrow view: every pixel close to the z axis, centre on it
    surfaces = [
        Isosurface(0.3, (0.9, 0.2, 0.1), 0.35),  # outer, r = 0.7
        Isosurface(0.5, (0.1, 0.8, 0.2), 0.5),   # middle, r = 0.5
        Isosurface(0.7, (0.2, 0.3, 1.0), 0.6),   # inner, r = 0.3
    ]
    lighting = Lighting(two_sided=two_sided)
    back = HEAD_ON if two_sided else lighting.ambient  # back faces: n = -V, one-sided -> ambient
    for count in (2, 3):
        subset = surfaces[:count]
        # listing order must not matter: only the value order along the ray does
        image = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=subset[::-1], lighting=lighting)
        front = [(np.array(s.colour) * HEAD_ON, s.opacity) for s in subset]
        rear = [(np.array(s.colour) * back, s.opacity) for s in subset[::-1]]
        expected = _layers_closed_form(front + rear)
        np.testing.assert_allclose(image[2, 2], expected, atol=1e-5)
        # a wrong order (e.g. back to front) would be far off
        wrong = _layers_closed_form(front[::-1] + rear[::-1])
        assert np.abs(wrong - expected).max() > 0.02


def test_disabled_and_duplicate_isosurfaces():
    vol = _sphere_volume(16)
    cam = _top_ortho(5, 0.05)
    one = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[Isosurface(0.5, (1, 0, 0), 0.5)])
    with_disabled = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[
        Isosurface(0.3, (0, 1, 0), 0.9, enabled=False), Isosurface(0.5, (1, 0, 0), 0.5)])
    np.testing.assert_array_equal(one, with_disabled)
    # equal values: the first listed is drawn (the isosurface table's rule)
    dup = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[
        Isosurface(0.5, (1, 0, 0), 0.5), Isosurface(0.5, (0, 0, 1), 0.9)])
    np.testing.assert_array_equal(one, dup)
    assert not render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[]).any()


# --- surfaces exactly on sample values (paper Fig. 7) ---------------------------------------
def test_surface_exactly_on_voxel_and_sample_values_drawn_once():
    vol = _z_ramp_volume()
    cam = _top_ortho(8, 2.0)  # pixel centres on voxel centres; rays enter at t = 3 (z = 1)
    step = 1.0 / 64.0
    value = 0.5625  # exactly voxel layer 4 (z = 0.125, reached at t = 3 + 56/64)
    origins, dirs = cam.rays()
    point = origins[3, 5] + (3.0 + 56 * step) * dirs[3, 5]
    assert vol.sample(point) == value  # the march hits the isovalue exactly on a sample
    c = isosurface_crossings(vol, cam, [value], step=step)
    assert np.array_equal(c.pixel, np.arange(64))  # once per ray, not twice
    np.testing.assert_array_equal(c.t, 3.0 + 56 * step)

    opacity, colour = 0.5, np.array([0.9, 0.6, 0.3])
    def iso(v, mode="ISOSURFACES", tf=None):
        return render_reference(vol, tf, cam, step=step, mode=mode,
                                isosurfaces=[Isosurface(v, colour, opacity)]).astype(np.float64)
    exact = iso(value)
    np.testing.assert_allclose(exact[..., 3], opacity, atol=1e-7)  # no double darkening
    np.testing.assert_allclose(exact[..., :3], np.broadcast_to(colour * HEAD_ON * opacity, (8, 8, 3)), atol=1e-6)
    for eps in (-1e-4, 1e-4):
        np.testing.assert_allclose(iso(value + eps), exact, atol=1e-6)
    # mixed with DVR in front and behind: still continuous in the isovalue
    tf = RampTF(*SOFT_RAMP, extinction=2.0)
    mixed = iso(value, "MIXED", tf)
    for eps in (-1e-4, 1e-4):
        assert np.abs(iso(value + eps, "MIXED", tf) - mixed).max() < 1e-4


def test_touching_a_value_without_crossing_counts_once():
    # s along z peaks exactly at the isovalue on one voxel layer and turns back
    layer = np.array([0.0625, 0.1875, 0.3125, 0.4375, 0.3125, 0.1875, 0.0625, 0.0625])
    vol = VolumeGrid(np.broadcast_to(layer[None, None, :], (8, 8, 8)).astype(np.float32), voxel_size=0.25)
    cam = _top_ortho(8, 2.0)
    step = 1.0 / 64.0
    counts = {}
    for v in (0.4375 - 1e-4, 0.4375, 0.4375 + 1e-4):
        c = isosurface_crossings(vol, cam, [v], step=step)
        counts[v] = np.bincount(c.pixel, minlength=64)
    assert np.all(counts[0.4375 - 1e-4] == 2)
    assert np.all(counts[0.4375] == 1)
    assert np.all(counts[0.4375 + 1e-4] == 0)


# --- mixed mode closed form -----------------------------------------------------------------
@pytest.mark.parametrize("shading", [False, True])
@pytest.mark.parametrize("two_sided", [True, False])
def test_mixed_slab_with_surface_in_the_middle(shading, two_sided):
    # s = 0.5 + z/2 (linear in z), isovalue 0.5 at z = 0: DVR front half, surface, back half
    layer = np.arange(8) / 8.0 + 1.0 / 16.0
    vol = VolumeGrid(np.broadcast_to(layer[None, None, :], (8, 8, 8)).astype(np.float32), voxel_size=0.25)
    cam = _top_ortho(6, 1.5)
    tau, c_dvr = 0.8, np.array([0.3, 0.5, 0.9])
    c_iso, a_iso = np.array([1.0, 0.7, 0.2]), 0.45
    lighting = Lighting(two_sided=two_sided)
    # gradient +z, n = -z, V = +z: two-sided flips to head-on, one-sided sees the back (ambient)
    f = HEAD_ON if two_sided else lighting.ambient
    image = render_reference(vol, ConstantTF(tau, c_dvr), cam, step=0.03, mode="MIXED", shading=shading,
                             lighting=lighting, isosurfaces=[Isosurface(0.5, c_iso, a_iso)])
    t_half = np.exp(-tau * 1.0)
    half = c_dvr * (f if shading else 1.0) * (1.0 - t_half)
    rgb = half + t_half * c_iso * f * a_iso + t_half * (1.0 - a_iso) * half
    alpha = 1.0 - t_half * (1.0 - a_iso) * t_half
    np.testing.assert_allclose(image, np.broadcast_to(np.r_[rgb, alpha], image.shape), atol=1e-5)
    # the surface alone (ISOSURFACES) and the DVR alone (DVR mode ignores isosurfaces)
    only_iso = render_reference(vol, None, cam, mode="ISOSURFACES", lighting=lighting,
                                isosurfaces=[Isosurface(0.5, c_iso, a_iso)])
    np.testing.assert_allclose(only_iso[2, 3], np.r_[c_iso * f * a_iso, a_iso], atol=1e-6)
    dvr = render_reference(vol, ConstantTF(tau, c_dvr), cam, step=0.03, mode="DVR", shading=shading,
                           lighting=lighting, isosurfaces=[Isosurface(0.5, c_iso, a_iso)])
    t_full = t_half**2
    np.testing.assert_allclose(dvr[2, 3], np.r_[c_dvr * (f if shading else 1.0) * (1 - t_full), 1 - t_full], atol=1e-5)


def test_mixed_without_surfaces_equals_dvr_and_depth_hides_surfaces():
    vol = _sphere_volume(16)
    tf = RampTF(*SOFT_RAMP, extinction=1.5)
    cam = Camera.perspective((2.5, -3.5, 2.0), (0, 0, 0), (0, 0, 1), 35.0, 16, 16, near=0.1, far=20.0)
    dvr = render_reference(vol, tf, cam, step=0.05)
    np.testing.assert_array_equal(render_reference(vol, tf, cam, step=0.05, mode="MIXED"), dvr)
    np.testing.assert_array_equal(render_reference(vol, tf, cam, step=0.05, mode="mixed",
                                                   isosurfaces=[Isosurface(0.5, enabled=False)]), dvr)
    # an opaque surface stops everything behind it: MIXED alpha 1 where the sphere is hit
    mixed = render_reference(vol, tf, cam, step=0.05, mode="MIXED", isosurfaces=[Isosurface(0.5, (1, 1, 1), 1.0)])
    c = isosurface_crossings(vol, cam, [0.5], step=0.05)
    hit = np.zeros(16 * 16, bool)
    hit[c.pixel] = True
    np.testing.assert_allclose(mixed.reshape(-1, 4)[hit, 3], 1.0)
    # a scene depth in front of every crossing hides the surfaces: MIXED == DVR there
    depth = np.full((16, 16), np.inf)
    pixels, first = np.unique(c.pixel, return_index=True)  # sorted by (pixel, t): first = nearest
    depth.reshape(-1)[pixels] = c.t[first] - 0.02  # margin > the step-induced crossing error
    np.testing.assert_allclose(
        render_reference(vol, tf, cam, step=0.05, depth=depth, mode="MIXED", isosurfaces=[Isosurface(0.5)]),
        render_reference(vol, tf, cam, step=0.05, depth=depth), atol=1e-7)


def test_many_isovalues_in_one_step_closed_form():
    # s = 0.5 + z/2 (exactly linear between the outer voxel centres), 32 surfaces with
    # values in [0.2, 0.8] (z in [-0.6, 0.6]): the ray (downward, s decreasing) crosses them
    # in descending value order, several per step; linear s makes the crossings exact.
    layer = np.arange(8) / 8.0 + 1.0 / 16.0
    vol = VolumeGrid(np.broadcast_to(layer[None, None, :], (8, 8, 8)).astype(np.float32), voxel_size=0.25)
    cam = _top_ortho(4, 1.0)
    rng = np.random.default_rng(5)
    values = np.linspace(0.2, 0.8, 32)
    colours, opacities = rng.random((32, 3)), rng.uniform(0.05, 0.3, 32)
    order = rng.permutation(32)  # listing order is irrelevant
    surfaces = [Isosurface(values[i], colours[i], opacities[i]) for i in order]
    tau, c_dvr = 0.6, np.array([0.2, 0.9, 0.4])

    def closed_form(with_dvr):
        z_cross = 2.0 * (values[::-1] - 0.5)  # ray order: z from +1 down to -1
        bounds = np.r_[1.0, z_cross, -1.0]
        layers = []
        for i in range(33):
            if with_dvr:
                a = 1.0 - np.exp(-tau * (bounds[i] - bounds[i + 1]))
                layers.append((c_dvr, a))
            if i < 32:
                k = 31 - i
                layers.append((colours[k] * HEAD_ON, opacities[k]))
        return _layers_closed_form(layers)

    for step in (5.0, 0.25):  # the whole chord in one step; ~6 crossings per step
        image = render_reference(vol, None, cam, step=step, mode="ISOSURFACES", isosurfaces=surfaces)
        np.testing.assert_allclose(image[1, 2], closed_form(False), atol=1e-5)
    image = render_reference(vol, ConstantTF(tau, c_dvr), cam, step=0.25, mode="MIXED", isosurfaces=surfaces)
    np.testing.assert_allclose(image[1, 2], closed_form(True), atol=1e-5)
    c = isosurface_crossings(vol, cam, surfaces, step=0.25)
    first = c.pixel == c.pixel[0]
    np.testing.assert_array_equal(c.surface[first], np.argsort(order)[np.arange(32)[::-1]])
    np.testing.assert_allclose(c.position[first][:, 2], 2.0 * (values[::-1] - 0.5), atol=1e-6)


# --- shaded DVR --------------------------------------------------------------------------------
def test_shaded_dvr_constant_gradient_scales_emission():
    # linear object-space field under a rotation + anisotropic scale: constant world gradient
    m = _rotation((1, -2, 0.5), 28) @ np.diag([1.2, 0.9, 1.0, 1.0])
    m[:3, 3] = (0.1, -0.2, 0.05)
    vol = VolumeGrid(np.zeros((10, 12, 9)), voxel_size=(0.2, 0.17, 0.22), object_matrix=m)
    p = vol.voxel_centres_object()
    coef = np.array([0.15, -0.12, 0.18])
    vol.data = np.clip(0.5 + p @ coef, 0, 1).astype(np.float32)
    assert 0.0 < vol.data.min() and vol.data.max() < 1.0  # linear everywhere (no clipping)
    tf = RampTF(*SOFT_RAMP, extinction=2.0)
    g_world = np.linalg.inv(m[:3, :3]).T @ coef  # analytic world gradient
    n_world = -g_world / np.linalg.norm(g_world)

    cameras = {
        "ortho-headlight": (Camera.orthographic((0.3, -4, 1), (0, 0, 0), (0, 0, 1), 3.0, 20, 18, near=0.5, far=10),
                            Lighting()),
        "persp-fixed-light": (Camera.perspective((3, -2.5, 2), (0, 0, 0), (0, 0, 1), 40.0, 20, 18, near=0.1, far=20),
                              Lighting(light_direction=(-0.3, -1.0, 0.8), shininess=12.0)),
        "persp-one-sided": (Camera.perspective((-2, 3, -2.5), (0, 0, 0), (0, 0, 1), 40.0, 20, 18, near=0.1, far=20),
                            Lighting(two_sided=False, light_direction=(0.2, 0.4, 1.0))),
    }
    for name, (cam, lighting) in cameras.items():
        plain = render_reference(vol, tf, cam, step=0.05).astype(np.float64)
        lit = render_reference(vol, tf, cam, step=0.05, shading=True, lighting=lighting).astype(np.float64)
        assert plain[..., 3].max() > 0.3, name
        _, dirs = cam.rays()
        view = -dirs
        n = np.broadcast_to(n_world, view.shape)
        if lighting.two_sided:
            n = np.where(np.sum(n * view, axis=-1, keepdims=True) < 0, -n, n)
        light = view if lighting.headlight else np.array(lighting.light_direction)
        f = blinn_phong_factor(n, light, view, lighting)
        if name == "ortho-headlight":  # one f for the whole image, by hand
            v = -cam.forward
            nd = abs(n_world @ v)
            assert np.ptp(f) < 1e-12 and f[0, 0] == pytest.approx(0.2 + 0.7 * nd + 0.3 * nd**32)
        np.testing.assert_allclose(lit[..., 3], plain[..., 3], atol=1e-7, err_msg=name)  # extinction untouched
        np.testing.assert_allclose(lit[..., :3], plain[..., :3] * f[..., None], atol=1e-5, err_msg=name)
        assert np.abs(lit - plain).max() > 0.01, name


def test_shaded_dvr_unshaded_where_gradient_vanishes():
    vol = VolumeGrid(fields.homogeneous(8, 0.6), voxel_size=0.25)  # zero gradient everywhere
    tf = RampTF(*SOFT_RAMP, extinction=2.0)
    cam = _top_ortho(8, 2.5)
    np.testing.assert_array_equal(render_reference(vol, tf, cam, shading=True, step=0.1),
                                  render_reference(vol, tf, cam, step=0.1))


# --- convergence and API --------------------------------------------------------------------
def test_mixed_and_iso_converge_on_halving_step():
    vol = VolumeGrid(fields.sphere_distance(16, 0.5), voxel_size=1.0)
    cam = Camera.perspective((9, -16, 8), (0, 0, 0), (0, 0, 1), 40.0, 32, 32, near=0.1, far=100.0)
    tf = RampTF(*SOFT_RAMP, extinction=1.0)
    surfaces = [Isosurface(0.35, (1.0, 0.6, 0.2), 0.4), Isosurface(0.6, (0.2, 0.5, 1.0), 0.6),
                Isosurface(0.8, (0.9, 0.9, 0.9), 1.0)]
    dt = default_step(vol)
    for mode, shading in (("MIXED", True), ("ISOSURFACES", False)):
        kw = dict(mode=mode, shading=shading, isosurfaces=surfaces, lighting=Lighting(light_direction=(1, -1, 2)))
        coarse = render_reference(vol, tf, cam, step=8 * dt, **kw).astype(np.float64)
        fine = render_reference(vol, tf, cam, **kw).astype(np.float64)
        finer = render_reference(vol, tf, cam, step=dt / 2, **kw).astype(np.float64)
        assert fine[..., 3].max() > 0.99
        assert np.abs(finer - fine).max() < 1e-3, mode
        assert np.abs(coarse - finer).max() < 2e-2, mode  # 1/4 voxel is already close


def test_mode_arguments():
    vol = _sphere_volume(8)
    cam = _top_ortho(4, 2.0)
    tf = ConstantTF(0.5, (1, 1, 1))
    with pytest.raises(ValueError):
        render_reference(vol, tf, cam, mode="SURFACES")
    with pytest.raises(ValueError):
        render_reference(vol, None, cam, mode="DVR")
    with pytest.raises(ValueError):
        render_reference(vol, None, cam, mode="MIXED", isosurfaces=[Isosurface(0.5)])
    # pre-classified DVR in MIXED mode: equal to continuous for a TF linear in s
    lin = RampTF([0, 1], [[0.5, 0.2, 0.1, 0.0], [0.5, 0.2, 0.1, 1.0]], extinction=1.5)
    kw = dict(step=0.05, mode="MIXED", shading=True, isosurfaces=[Isosurface(0.6, (1, 0, 0), 0.5)])
    np.testing.assert_allclose(render_reference(vol, lin, cam, classification="pre_classified", **kw),
                               render_reference(vol, lin, cam, **kw), atol=1e-6)
    # bare numbers are white opaque surfaces
    a = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[0.5])
    b = render_reference(vol, None, cam, mode="isosurfaces", isosurfaces=[Isosurface(0.5, (1, 1, 1), 1.0)])
    np.testing.assert_array_equal(a, b)
    # background behind isosurfaces
    bg = np.array([0.1, 0.2, 0.3])
    over = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[Isosurface(0.5, (1, 0, 0), 0.5)],
                            background=bg)
    plain = render_reference(vol, None, cam, mode="ISOSURFACES", isosurfaces=[Isosurface(0.5, (1, 0, 0), 0.5)])
    np.testing.assert_allclose(over[..., :3], plain[..., :3] + (1 - plain[..., 3:]) * bg, atol=1e-6)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Isosurfaces, lighting and mixed mode on the GPU (through PIV_RENDER): analytic cases
(sphere distance field, Lambert profile, nested transparent shells, surfaces on slices) and
comparisons with the CPU reference of the same model."""

import math

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")
INVISIBLE_RAMP = ([0.0, 1.0], [(0.2, 0.5, 1.0, 0.0), (1.0, 1.0, 1.0, 0.0)])
AMBIENT, DIFFUSE, SPECULAR, SHININESS = 0.2, 0.7, 0.3, 32.0


def add_isosurfaces(obj, surfaces, mode="ISOSURFACES"):
    piv = obj.data.piv
    piv.mode = mode
    piv.isosurfaces.clear()
    for value, colour, opacity in surfaces:
        iso = piv.isosurfaces.add()
        iso.value, iso.colour, iso.opacity = value, colour, opacity
    piv.ambient, piv.diffuse, piv.specular, piv.shininess = AMBIENT, DIFFUSE, SPECULAR, SHININESS
    return piv


def sphere_volume(n=32, radius=0.5, ramp=INVISIBLE_RAMP, extinction=2.0):
    """sphere_distance: s = 1 - r/(2·radius) on box coordinates [-1, 1] (box 2 units wide),
    so the isosurface s = v is the sphere of radius 2·radius·(1 - v) world units."""
    from preintegrated_volumes.core import fields
    return rh.add_volume(fields.sphere_distance(n, radius), voxel_size=2.0 / n, ramp=ramp,
                         extinction=extinction)


def lambert(n_dot):
    return AMBIENT + DIFFUSE * n_dot + SPECULAR * n_dot ** SHININESS


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_opaque_sphere_position_and_lit_profile(addon, technique):
    """Isovalue 0.5 of the distance field is a sphere of radius 0.5: the silhouette radius is
    within 0.5 voxel (measured 0.002 px of 20 px), and the headlit profile across it matches
    C·(ambient + diffuse n·l + specular (n·h)^32) of the analytic radial normal to 0.03
    (normals within a few degrees; measured 0.006 at the centre)."""
    obj = sphere_volume()
    obj.data.piv.technique = technique
    add_isosurfaces(obj, [(0.5, (1.0, 0.5, 0.2), 1.0)])
    rh.place_camera((0, 0, 5), ortho_scale=2.4)
    pixels, _ = rh.render(96, 96)
    pixel = 2.4 / 96
    radius_pixels = math.sqrt((pixels[..., 3] > 0.5).sum() / math.pi)
    assert abs(radius_pixels * pixel - 0.5) < 0.5 * (2.0 / 32)
    offsets = (np.arange(48, 64) + 0.5 - 48) * pixel
    n_dot = np.sqrt(1 - (offsets / 0.5) ** 2)
    np.testing.assert_allclose(pixels[48, 48:64, 0], lambert(n_dot), atol=0.03)
    np.testing.assert_allclose(pixels[48, 48:64, 1], 0.5 * lambert(n_dot), atol=0.03)


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_nested_transparent_shells_composite_in_depth_order(addon, technique):
    """Two semi-transparent spheres: the centre ray crosses four surfaces (outer, inner,
    inner, outer), every one facing the headlight (two-sided). Closed form to 1e-2."""
    obj = sphere_volume()
    obj.data.piv.technique = technique
    outer, inner = (0.4, (0.2, 0.4, 1.0), 0.3), (0.7, (1.0, 0.3, 0.1), 0.5)
    add_isosurfaces(obj, [outer, inner])
    rh.place_camera((0, 0, 5), ortho_scale=2.4)
    pixels, _ = rh.render(49, 49)   # odd: the centre pixel's ray goes through the centre
    lit = lambda colour, a: np.r_[np.array(colour) * lambert(1.0) * a, a]  # noqa: E731
    expected = np.zeros(4)
    for _value, colour, opacity in (outer, inner, inner, outer):
        expected = expected + (1 - expected[3]) * lit(colour, opacity)
    np.testing.assert_allclose(pixels[24, 24], expected, atol=1e-2)
    # order matters: swapping the colours of the shells gives a different, wrong result
    swapped = np.zeros(4)
    for colour, opacity in ((inner[1], 0.3), (outer[1], 0.5), (outer[1], 0.5), (inner[1], 0.3)):
        swapped = swapped + (1 - swapped[3]) * lit(colour, opacity)
    assert np.abs(pixels[24, 24] - swapped).max() > 0.05


def test_surface_exactly_on_slices_is_drawn_once(addon):
    """The paper's Fig. 7 case: object-aligned slices through voxel centres, a linear field
    along the view axis and an isovalue equal to one slice's value. A half-open interval per
    slab draws it once: alpha 0.5, not 0.75 (double darkening); identical to a value 1e-4 off
    the slice within 1e-3."""
    n = 16
    z = np.arange(n, dtype=np.float32) / (n - 1)
    field = np.broadcast_to(z[None, None, :], (n, n, n)).copy()
    obj = rh.add_volume(field, voxel_size=2.0 / n, ramp=INVISIBLE_RAMP)
    piv = obj.data.piv
    piv.technique = "OBJECT_SLABS"
    rh.place_camera((0, 0, 5), ortho_scale=1.0)
    images = []
    for value in (7 / 15, 7 / 15 + 1e-4, 7 / 15 - 1e-4):
        add_isosurfaces(obj, [(value, (1.0, 1.0, 1.0), 0.5)])
        images.append(rh.render(16, 16)[0])
    np.testing.assert_allclose(images[0][..., 3], 0.5, atol=1e-5)
    for other in images[1:]:
        assert np.abs(images[0] - other).max() < 1e-3


def test_cost_does_not_depend_on_the_number_of_isosurfaces(addon):
    """One shader variant and one fixed-size table for any number of surfaces: the per-segment
    work is one table fetch (timings in make bench)."""
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.renderer import resources
    obj = sphere_volume(n=16)
    rh.place_camera((0, 0, 5), ortho_scale=2.4)
    sizes = set()
    for count in (1, 4, 32):
        values = np.linspace(0.1, 0.9, count)
        add_isosurfaces(obj, [(float(v), (1.0, 1.0, 1.0), 0.2) for v in values])
        rh.render(16, 16)
        textures = resources.cache.textures_for(obj.data.name_full)
        sizes.add(tuple(textures.iso[0].width for _ in range(1)) + (textures.gpu_bytes["iso"],))
    assert len(sizes) == 1
    keys = [key for key in gpu_shaders._shader_cache if key[0] == "volume"]
    assert len(keys) == 1, keys


def test_no_enabled_isosurface_draws_nothing_or_falls_back_to_dvr(addon):
    obj = sphere_volume(n=16, ramp=([0.0, 1.0], [(1, 1, 1, 1), (1, 1, 1, 1)]), extinction=0.5)
    rh.place_camera((0, 0, 5), ortho_scale=2.4)
    piv = add_isosurfaces(obj, [(0.5, (1, 1, 1), 1.0)])
    piv.isosurfaces[0].enabled = False
    pixels, _ = rh.render(16, 16)
    assert pixels.max() == 0.0
    piv.mode = "MIXED"
    mixed, _ = rh.render(16, 16)
    piv.mode = "DVR"
    dvr, _ = rh.render(16, 16)
    np.testing.assert_array_equal(mixed, dvr)


SOFT_RAMP = ([0.0, 0.3, 0.6, 1.0],
             [(0, 0, 0, 0), (0.2, 0.4, 1.0, 0.3), (1.0, 0.5, 0.1, 0.8), (1, 1, 1, 1)])


def _reference_scene(count, mode, shading, technique, rate=4.0):
    obj = sphere_volume(n=16, ramp=SOFT_RAMP, extinction=1.5)
    obj.rotation_euler = (0.3, 0.5, 0.2)
    rh.place_camera((3, -4, 2.5), lens=50)
    surfaces = [(float(v), (1.0, float(v), 0.3), 0.9 if count == 1 else 0.25)
                for v in np.linspace(0.15, 0.85, count)]
    piv = add_isosurfaces(obj, surfaces, mode=mode)
    piv.shading, piv.technique, piv.sampling_rate = shading, technique, rate
    pixels, camera = rh.render(40, 40)
    return pixels, rh.reference(obj, camera)


def _silhouette_misses(pixels, reference):
    """Fraction of covered pixels more than 0.05 off: rays grazing a surface over less than
    one segment cross it in the reference (1/32 voxel steps) but not between two samples."""
    covered = reference[..., 3] > 0
    return (np.abs(pixels - reference).max(axis=-1) > 0.05)[covered].mean()


@pytest.mark.parametrize("technique", TECHNIQUES)
@pytest.mark.parametrize("count", (1, 4, 32))
def test_isosurface_counts_match_the_reference(addon, technique, count):
    """1, 4 and 32 semi-transparent spheres, rotated volume, perspective, 4 samples per
    voxel: RMSE below 1e-2 (measured 3e-3 to 7.6e-3) and few covered pixels more than 0.05
    off (grazing rays): at most 3% with 1 or 4 surfaces (measured <= 2%), 6% with 32 thin
    shells 0.023 apart in s (measured 4.8%). 32 surfaces need the 4 samples per voxel: at 1
    per voxel several fall in one segment and only the first is drawn (RMSE 2.9e-2)."""
    from preintegrated_volumes.core import metrics
    pixels, reference = _reference_scene(count, "ISOSURFACES", False, technique)
    assert metrics.rmse(pixels, reference) < 1e-2
    assert _silhouette_misses(pixels, reference) <= (0.06 if count == 32 else 0.03)


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_mixed_mode_with_shading_matches_the_reference(addon, technique):
    """DVR (shaded) and four transparent isosurfaces ordered along each ray: RMSE below 5e-3
    at 4 samples per voxel (measured 2.7e-3 to 3.0e-3)."""
    from preintegrated_volumes.core import metrics
    pixels, reference = _reference_scene(4, "MIXED", True, technique)
    assert metrics.rmse(pixels, reference) < 5e-3
    assert _silhouette_misses(pixels, reference) <= 0.03


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_shaded_dvr_matches_the_reference(addon, technique):
    """Volume shading of the pre-integrated colour: max abs error below 3e-3 at 4 samples
    per voxel (measured 0.7e-3 to 1.4e-3) and below 3e-2 at 1 per voxel (measured 2.3e-2)."""
    from preintegrated_volumes.core import metrics
    for rate, bound in ((4.0, 3e-3), (1.0, 3e-2)):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        pixels, reference = _reference_scene(0, "DVR", True, technique, rate)
        assert metrics.max_abs(pixels, reference) < bound, rate


def test_scene_light_direction_is_used(addon):
    """A sun lighting the sphere from +X: the +X side is lit, the -X side gets ambient only."""
    obj = sphere_volume()
    piv = add_isosurfaces(obj, [(0.5, (1.0, 1.0, 1.0), 1.0)])
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    bpy.context.collection.objects.link(sun)
    sun.rotation_euler = (0.0, np.pi / 2, 0.0)     # its -Z points along -X: light from +X
    piv.light_source, piv.light_object, piv.specular = "OBJECT", sun, 0.0
    rh.place_camera((0, 0, 5), ortho_scale=2.4)
    pixels, camera = rh.render(49, 49)
    right, left = pixels[24, 24 + 7, 0], pixels[24, 24 - 7, 0]
    n_dot_l = 7 * 2.4 / 49 / 0.5                    # x-component of the normal there
    assert right == pytest.approx(AMBIENT + DIFFUSE * n_dot_l, abs=0.03)
    assert left == pytest.approx(AMBIENT, abs=0.01)
    np.testing.assert_allclose(pixels, rh.reference(obj, camera), atol=0.05)

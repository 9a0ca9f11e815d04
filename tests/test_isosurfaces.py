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

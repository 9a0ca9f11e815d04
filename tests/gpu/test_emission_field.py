# SPDX-License-Identifier: GPL-3.0-or-later
"""The emission field (fire: a ``density`` grid that absorbs, a ``flame`` grid that emits)
drawn by the pre-integrated renderer against the closed form of two homogeneous media and
against the multi-media CPU reference (core.reference_media.render_media)."""


import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu


def _fire(density, flame, voxel_size, ramp, extinction, emission_ramp, strength):
    from preintegrated_volumes.blender.ramp import ensure_emission_ramp_node, set_ramp_stops
    obj = rh.add_volume(density, voxel_size=voxel_size, ramp=ramp, extinction=extinction)
    rh.add_flame_grid(obj, flame)
    piv = obj.data.piv
    piv.emission_value_min, piv.emission_value_max = 0.0, 1.0
    piv.emission_strength = strength
    set_ramp_stops(ensure_emission_ramp_node(obj.data).color_ramp, *emission_ramp)
    return obj


@pytest.mark.parametrize("split", (True, False))
def test_homogeneous_fire_is_the_closed_form(addon, split):
    """Constant density with an absorbing-only ramp (tau), constant flame with an emitting
    ramp (e): alpha = 1 - exp(-tau L), colour = e L g(tau L) = e / tau · alpha, chord L per
    pixel, rotated. Bound 2e-3 (measured 2.2e-6 split, 1.8e-6 unsplit)."""
    from preintegrated_volumes.core.reference import beer_lambert_box
    from preintegrated_volumes.core.volume import VolumeGrid
    tau, emission_colour, strength = 0.8, np.array([1.0, 0.4, 0.1]), 1.5
    obj = _fire(np.full((8, 8, 8), 0.5, np.float32), np.full((8, 8, 8), 0.5, np.float32),
                0.25, rh.linear_ramp((0.0, 0.0, 0.0), 1.0), tau,
                rh.linear_ramp(tuple(emission_colour), 0.0), strength)
    obj.data.piv.split_segments = split
    obj.rotation_euler = (0.4, 0.7, 0.2)
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    pixels, camera = rh.render(32, 32)
    grid = VolumeGrid(np.full((8, 8, 8), 0.5), 0.25, np.array(obj.matrix_world))
    e = strength * emission_colour
    closed_form = beer_lambert_box(grid, camera, tau, e / tau)
    error = np.abs(pixels - closed_form).max()
    print(f"homogeneous fire, split={split}: max abs {error:.2e}")
    assert error < 2e-3
    assert pixels[..., :3].max() > 0.3     # the flame shows
    # Without the emission grid the same volume is a black absorber.
    obj.data.piv.emission_grid = ""
    dark, _camera = rh.render(32, 32)
    assert dark[..., :3].max() < 1e-6
    np.testing.assert_allclose(dark[..., 3], closed_form[..., 3], atol=2e-3)


def _smooth_fields(n=24):
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    density = np.exp(-(X ** 2 + Y ** 2 + Z ** 2) / (2 * 0.22 ** 2))
    flame = np.exp(-((X - 0.08) ** 2 + (Y + 0.05) ** 2 + (Z + 0.1) ** 2) / (2 * 0.12 ** 2))
    flame = np.where(flame > 0.02, flame, 0.0)   # inactive outside: a smaller dense box
    return density.astype(np.float32), flame.astype(np.float32)


SMOKE = ([0.0, 0.4, 1.0], [(0.0, 0.0, 0.0, 0.0), (0.3, 0.3, 0.3, 0.4), (0.1, 0.1, 0.1, 1.0)])
FLAME = ([0.0, 0.5, 1.0], [(0.0, 0.0, 0.0, 0.0), (1.0, 0.25, 0.02, 0.0),
                           (1.0, 0.8, 0.4, 0.0)])


def test_smooth_fire_matches_the_media_reference(addon):
    """A smooth density and a smaller, offset flame in one box, rotated, in perspective, at
    one sample per voxel (the default split ray caster) against render_media with
    Medium(density, its tf) + co_located(flame, emitter tf). Bound: RMSE 1e-3 (measured
    3.6e-4, max abs 3.4e-3 at a peak colour of 0.60)."""
    from preintegrated_volumes.blender.ramp import (emission_transfer_function,
                                                    volume_transfer_function)
    from preintegrated_volumes.blender.volume_source import load_object_data
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.core.reference_media import Medium, co_located, render_media
    from preintegrated_volumes.core.volume import VolumeGrid
    density, flame = _smooth_fields()
    obj = _fire(density, flame, 2.0 / 24, SMOKE, 6.0, FLAME, 4.0)
    obj.rotation_euler = (0.3, 0.1, 0.6)
    rh.place_camera((0.4, -3.2, 1.1), lens=50.0)
    pixels, camera = rh.render(64, 64)
    data = load_object_data(obj)
    assert data.emission is not None and data.emission.shape == data.scalar.shape
    np.testing.assert_allclose(data.emission, flame, atol=1e-6)   # placed by index offsets
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size,
                      object_matrix=data.centred_matrix(matrix))
    reference = render_media([Medium(grid, volume_transfer_function(obj.data)),
                              Medium(co_located(grid, data.emission),
                                     emission_transfer_function(obj.data))], camera)
    error = metrics.rmse(pixels, reference)
    peak = float(reference[..., :3].max())
    print(f"smooth fire: RMSE {error:.2e}, max abs {np.abs(pixels - reference).max():.2e}, "
          f"peak colour {peak:.2f}")
    assert peak > 0.2
    assert error < 1e-3


def test_emission_grid_with_another_transform_is_refused(addon):
    from preintegrated_volumes.blender import vdb
    from preintegrated_volumes.blender.volume_source import load_object_data
    obj = rh.add_volume(np.full((4, 4, 4), 0.5, np.float32), voxel_size=0.25)
    openvdb = vdb.openvdb_module()
    path = bpy.path.abspath(obj.data.filepath)
    density = openvdb.read(path, "density")
    flame = openvdb.FloatGrid()
    flame.copyFromArray(np.ones((4, 4, 4), np.float32))
    flame.name = "flame"    # default transform: voxel size 1, not 0.25
    openvdb.write(path[:-4] + "_bad.vdb", grids=[density, flame])
    obj.data.filepath = path[:-4] + "_bad.vdb"
    obj.data.piv.emission_grid = "flame"
    with pytest.raises(ValueError, match="'flame'.*'density'"):
        load_object_data(obj)


def test_viewport_draws_a_provisional_emission_table_until_the_stack_is_baked(addon,
                                                                             gpu_run):
    """Interactive drawing never waits for the emission stack: a one-layer integral-method
    table stands in (for a pure emitter, with no extinction, the integral method is exact
    up to its table: measured 6e-8 from the final image), then the baked stack gives the
    final render's image."""
    from preintegrated_volumes.core.table_cache import baker
    from preintegrated_volumes.blender.ramp import ensure_emission_ramp_node
    from preintegrated_volumes.renderer import resources, viewport
    density, flame = _smooth_fields(12)
    obj = _fire(density, flame, 2.0 / 12, SMOKE, 6.0, FLAME, 4.0)
    rh.place_camera((0.4, -3.2, 1.1), lens=50.0)
    _pixels, camera = rh.render(16, 16)
    textures = resources.cache.textures_for(obj.data.name_full)
    assert not textures.emission_provisional
    ramp = ensure_emission_ramp_node(obj.data).color_ramp
    ramp.elements[1].color = (0.9, 0.3, 0.05, 0.0)      # a new emission ramp: not baked

    def draw_interactive():
        return rh.viewport_image(camera, 16)

    provisional = gpu_run(draw_interactive)
    assert textures.emission_provisional and textures.emission_table_lengths.count == 1
    assert baker.wait_idle(30.0)
    image = gpu_run(draw_interactive)
    assert not textures.emission_provisional
    rendered, _camera = rh.render(16, 16)
    np.testing.assert_allclose(image, rendered, atol=1e-5)
    print(f"provisional emission table: max abs {np.abs(provisional - rendered).max():.2e}")
    assert np.abs(provisional - rendered).max() < 1e-4
    viewport.stop_watching_baker()


def test_shading_lights_the_smoke_not_the_fire(addon):
    """Volume shading scales the main field's colour by the lighting factor; the flame's
    emission is not lit. A black, absorbing density with a gradient and a glowing flame:
    with shading on the image equals the unshaded one (to float rounding, 1e-6), where a
    lit flame would change by the lighting factor (0.2 ambient at grazing normals)."""
    n = 16
    x = (np.arange(n) + 0.5) / n
    density = np.broadcast_to(x[:, None, None], (n, n, n)).astype(np.float32)   # a gradient
    flame = np.full((n, n, n), 0.6, np.float32)
    obj = _fire(density, flame, 0.125, rh.linear_ramp((0.0, 0.0, 0.0), 1.0), 2.0,
                rh.linear_ramp((1.0, 0.5, 0.2), 0.0), 1.0)
    piv = obj.data.piv
    rh.place_camera((0.5, -4.0, 1.0))
    piv.shading = False
    plain, _camera = rh.render(32, 32)
    piv.shading = True
    shaded, _camera = rh.render(32, 32)
    assert plain[..., :3].max() > 0.2                      # the flame shows
    np.testing.assert_allclose(shaded, plain, atol=1e-6)


def test_other_classifications_read_no_emission_grid(addon):
    """Only pre-integration draws the emission field, so the others read nothing for it:
    even a grid the file does not have does not stop them drawing."""
    from preintegrated_volumes.blender.volume_source import load_object_data
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp((1.0, 0.5, 0.2), 1.0), extinction=1.0)
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    piv = obj.data.piv
    piv.classification = "POST_CLASSIFIED"
    piv.emission_grid = "no_such_grid"
    assert load_object_data(obj).emission is None
    pixels, _camera = rh.render(16, 16)
    assert pixels[..., 3].max() > 0.5

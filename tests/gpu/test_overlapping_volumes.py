# SPDX-License-Identifier: GPL-3.0-or-later
"""Overlapping volumes integrated together (the interleaved ray caster, the shared planes of
view-aligned slabs) against closed forms and the multi-media CPU reference
(core.reference_media.render_media), and the whole-object fallback where a technique cannot
interleave. Bounds are stated per test with the measured value."""

import math

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

INTERLEAVED = ("RAYCAST", "VIEW_SLABS")


def _metrics():
    from preintegrated_volumes.core import metrics
    return metrics


def _box(value_colour, extinction, location, n=8, voxel=0.25, name="Box"):
    from preintegrated_volumes import api
    obj = api.add_volume(np.full((n, n, n), 0.5, np.float32), name=name, voxel_size=voxel)
    positions, rgba = rh.linear_ramp(value_colour)
    api.set_ramp(obj, positions, rgba, extinction=extinction)
    obj.location = location
    return obj


def _set(objects, **settings):
    for obj in objects:
        for key, value in settings.items():
            setattr(obj.data.piv, key, value)
    bpy.context.view_layer.update()


def _homogeneous(obj):
    """(emission density rgb, extinction) of a constant-field box, from its own TF."""
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    tf = volume_transfer_function(obj.data)
    return tf.emission_at(np.array([0.5]))[0], float(tf.extinction_at(np.array([0.5]))[0])


def _closed_form(objects, camera):
    """Exact emission-absorption of piecewise-homogeneous boxes: along each ray the box
    entry and exit points cut the ray into pieces; a piece holding several boxes has their
    summed emission and extinction (Beer–Lambert with the summed extinction)."""
    from preintegrated_volumes.core.reference_march import ray_intervals
    from preintegrated_volumes.core.volume import VolumeGrid
    intervals, media = [], []
    for obj in objects:
        grid = VolumeGrid(np.full((8, 8, 8), 0.5), 0.25, np.array(obj.matrix_world))
        intervals.append(ray_intervals(grid, camera))
        media.append(_homogeneous(obj))
    t0 = np.stack([i[0] for i in intervals])
    t1 = np.stack([i[1] for i in intervals])
    miss = ~(np.isfinite(t0) & np.isfinite(t1) & (t1 > t0))
    t0, t1 = np.where(miss, 0.0, t0), np.where(miss, 0.0, t1)   # an empty interval
    cuts = np.sort(np.concatenate([t0, t1]), axis=0)
    colour = np.zeros(t0.shape[1:] + (3,))
    depth = np.zeros(t0.shape[1:])
    for a, b in zip(cuts[:-1], cuts[1:]):
        length = np.maximum(b - a, 0.0)
        emission = np.zeros(colour.shape)
        tau = np.zeros(depth.shape)
        for k, (e_k, tau_k) in enumerate(media):
            inside = (t0[k] <= a) & (b <= t1[k]) & (t1[k] > t0[k])
            emission += inside[..., None] * e_k
            tau += inside * tau_k
        x = tau * length
        weight = np.where(x > 1e-9, -np.expm1(-x) / np.maximum(tau, 1e-30), length)
        colour += np.exp(-depth)[..., None] * emission * weight[..., None]
        depth += x
    return np.concatenate([colour, -np.expm1(-depth)[..., None]], axis=-1)


def _one_over_another(images):
    """What whole-object compositing gives: images[0] drawn first (farthest)."""
    result = np.zeros_like(images[0])
    for image in images:
        result = image + (1.0 - image[..., 3:4]) * result
    return result


@pytest.mark.parametrize("technique", INTERLEAVED)
def test_overlapping_homogeneous_boxes_are_beer_lambert(addon, technique):
    """A red and a blue box overlapping in x and z, seen along z: opacity is Beer–Lambert of
    the summed extinction in the overlap to 2e-3 (measured 2.7e-7 ray caster, 9.5e-8 slabs).
    Colour: the ray caster cuts both volumes' pieces at each other's ends and combines the
    parts by the media rule, exact here (bound 1e-3, measured 8.3e-7). View-aligned slabs
    draw slab k of each volume one over the other (blending cannot combine them), an error
    second order in the slabs' opacities (docs/design.md §5): with these dense boxes (slab
    opacity 0.31 and 0.18 at 1 sample per voxel) measured 3.7e-2 (bound 5e-2), falling 4x at
    4 samples per voxel. Whole-object order is off by 0.20 at any rate."""
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    red = _box((1.0, 0.2, 0.1), 1.5, (-0.4, 0.0, 0.0), name="Red")
    blue = _box((0.1, 0.3, 1.0), 0.8, (0.4, 0.1, 0.55), name="Blue")
    rh.place_camera((0, 0, 6), ortho_scale=4.0)
    errors = {}
    for rate in (1.0, 4.0):
        _set((red, blue), technique=technique, sampling_rate=rate)
        pixels, camera = rh.render(40, 40)
        assert FrameStats.whole_object == ()
        expected = _closed_form((red, blue), camera)
        errors[rate] = (np.abs(pixels[..., 3] - expected[..., 3]).max(),
                        np.abs(pixels[..., :3] - expected[..., :3]).max())
    # the images of each alone, composited as whole objects (the former behaviour)
    alone = []
    for obj, other in ((red, blue), (blue, red)):
        other.data.piv.enabled = False
        alone.append(rh.render(40, 40)[0])
        other.data.piv.enabled = True
    whole = min(np.abs(_one_over_another(order) - expected)[..., :3].max()
                for order in (alone, alone[::-1]))
    print(f"{technique}: alpha, colour {errors}, whole-object {whole:.2e}")
    assert max(alpha for alpha, _colour in errors.values()) < 2e-3
    if technique == "RAYCAST":
        assert max(colour for _alpha, colour in errors.values()) < 1e-3
    else:
        assert errors[1.0][1] < 5e-2
        assert errors[4.0][1] < errors[1.0][1] / 3
    assert whole > 4 * errors[1.0][1]


@pytest.mark.parametrize("technique", INTERLEAVED)
def test_emitter_behind_an_absorber_is_attenuated_by_its_transmittance(addon, technique):
    """A black absorbing box in front of a glowing emitter (no extinction), their boxes
    touching so they are drawn as one group: the glow is the emitter's own image times the
    absorber's transmittance exp(-tau L) exactly (bound 1e-3, measured 3e-7)."""
    absorber = _box((0.0, 0.0, 0.0), 1.2, (0.0, 0.0, 1.0), name="Absorber")
    emitter = _box((1.0, 0.6, 0.2), 1.0, (0.0, 0.0, -1.0), name="Emitter")
    from preintegrated_volumes import api
    api.set_ramp(emitter, [0.0, 1.0], [(1.0, 0.6, 0.2, 0.0)] * 2, extinction=1.0,
                 colour_model="associated")
    _set((absorber, emitter), technique=technique)
    rh.place_camera((0, 0, 6), ortho_scale=3.0)
    pixels, camera = rh.render(32, 32)
    expected = _closed_form((absorber, emitter), camera)
    absorber.data.piv.enabled = False
    glow, _camera = rh.render(32, 32)
    transmittance = math.exp(-1.2 * 2.0)
    centre = pixels[16, 16]
    print(f"{technique}: {np.abs(pixels - expected).max():.2e}")
    assert np.abs(pixels - expected).max() < 1e-3
    np.testing.assert_allclose(centre[:3], glow[16, 16, :3] * transmittance, rtol=1e-3)
    assert glow[16, 16, :3].max() > 0.5


def _ball_in_fog(ball_location, fog_location):
    from preintegrated_volumes import api
    n = 24
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    ball = api.add_volume(np.exp(-(X ** 2 + Y ** 2 + Z ** 2) / (2 * 0.15 ** 2)),
                          name="Ball", voxel_size=1.0 / n)
    api.set_ramp(ball, [0.0, 0.3, 1.0], [(1.0, 0.3, 0.1, 0.0), (1.0, 0.3, 0.1, 0.5),
                                         (1.0, 0.8, 0.3, 1.0)], extinction=12.0)
    fog = api.add_volume(0.35 + 0.3 * np.sin(5 * X) * np.cos(4 * Y) * np.cos(3 * Z),
                         name="Fog", voxel_size=2.0 / n)
    api.set_ramp(fog, [0.0, 1.0], [(0.2, 0.4, 1.0, 0.2), (0.6, 0.8, 1.0, 0.8)],
                 extinction=1.5)
    ball.location, fog.location = ball_location, fog_location
    return ball, fog


@pytest.mark.slow
@pytest.mark.parametrize("technique", INTERLEAVED)
def test_ball_inside_fog_matches_the_reference_wherever_the_origins_are(addon, technique):
    """A dense ball inside a fog box, oblique perspective view, at 1 sample per voxel: for
    origins moved so that the ball's is in front of the fog's and then behind it (whole-object
    order flips between the two), the frame is within RMSE 4e-3 of the converged reference
    of both media at once (bound 2e-3; measured: ray caster 1.4e-4, slabs <= 6.6e-4),
    while either whole-object order is > 10x further away (measured 2.1e-2 to 2.5e-2).
    out/ball_in_fog_<technique>.png: interleaved | fog over ball | ball over fog."""
    metrics = _metrics()
    ball, fog = _ball_in_fog((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    _set((ball, fog), technique=technique)
    rh.place_camera((2.2, -2.6, 1.6), lens=40.0)
    pictures = []
    for ball_location, fog_location in (((0.0, 0.0, 0.25), (0.0, 0.0, -0.1)),
                                        ((0.0, 0.0, -0.25), (0.0, 0.0, 0.1))):
        ball.location, fog.location = ball_location, fog_location
        bpy.context.view_layer.update()
        pixels, camera = rh.render(64, 64)
        reference = rh.reference_scene((ball, fog), camera)
        error = metrics.rmse(pixels, reference)
        alone = []
        for obj, other in ((fog, ball), (ball, fog)):
            other.data.piv.enabled = False
            alone.append(rh.render(64, 64)[0])
            other.data.piv.enabled = True
        whole = min(metrics.rmse(_one_over_another(order), reference)
                    for order in (alone, alone[::-1]))
        print(f"{technique} ball {ball_location}: RMSE {error:.2e}, whole-object {whole:.2e}")
        assert error < 2e-3
        assert whole > 10 * error
        pictures.append(np.concatenate([pixels, _one_over_another(alone),
                                        _one_over_another(alone[::-1])], axis=1))
    rh.save_png(np.kron(np.concatenate(pictures), np.ones((3, 3, 1))),
                f"ball_in_fog_{technique.lower()}.png", background=0.1)


def test_fire_inside_fog_interleaves_two_variants(addon):
    """Two ray-cast volumes of different variants in one pass, each with its own program
    pieces (suffixed per slot): a fire ball (density plus an Emission Field) inside a fog
    box matches the reference of all three media (RMSE bound 2e-3, measured 4.1e-4; the fire
    alone 3.2e-4); with
    the fog shaded the pair still draws in one pass."""
    from preintegrated_volumes.blender.ramp import ensure_emission_ramp_node, set_ramp_stops
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    metrics = _metrics()
    ball, fog = _ball_in_fog((0.0, 0.0, 0.1), (0.0, 0.0, 0.0))
    n = 24
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    rh.add_flame_grid(ball, np.exp(-(X ** 2 + Y ** 2 + (Z + 0.1) ** 2) / (2 * 0.1 ** 2)))
    piv = ball.data.piv
    piv.emission_value_min, piv.emission_value_max, piv.emission_strength = 0.0, 1.0, 4.0
    set_ramp_stops(ensure_emission_ramp_node(ball.data).color_ramp,
                   *rh.linear_ramp((1.0, 0.5, 0.1), 0.0))
    rh.place_camera((2.2, -2.6, 1.6), lens=40.0)
    pixels, camera = rh.render(32, 32)
    assert FrameStats.whole_object == ()
    error = metrics.rmse(pixels, rh.reference_scene((ball, fog), camera))
    fog.data.piv.enabled = False
    alone, camera = rh.render(32, 32)
    error_alone = metrics.rmse(alone, rh.reference_scene((ball,), camera))
    fog.data.piv.enabled = True
    print(f"fire in fog RMSE {error:.2e}, fire alone {error_alone:.2e}")
    assert error < 2e-3
    fog.data.piv.shading = True
    shaded, _camera = rh.render(32, 32)
    assert FrameStats.whole_object == () and shaded[..., 3].max() > 0.5
    assert np.abs(shaded - pixels).max() > 1e-2     # the fog is lit


def test_object_slabs_fall_back_to_whole_object_order_and_say_so(addon):
    """Object-aligned slabs cannot share planes: overlapping volumes are drawn one over the
    other (exactly the two single images composited), and the frame's warnings name them and
    the reason."""
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    red = _box((1.0, 0.2, 0.1), 1.5, (-0.4, 0.0, 0.0), name="Red")
    blue = _box((0.1, 0.3, 1.0), 0.8, (0.4, 0.1, 0.55), name="Blue")
    _set((red, blue), technique="OBJECT_SLABS")
    rh.place_camera((0, 0, 6), ortho_scale=4.0)
    pixels, _camera = rh.render(32, 32)
    assert set(FrameStats.whole_object) == {"Red", "Blue"}, FrameStats.warnings
    assert any("object-aligned slabs cannot interleave" in w and "Red" in w
               for w in FrameStats.warnings)
    red.data.piv.enabled = False
    blue_alone = rh.render(32, 32)[0]
    red.data.piv.enabled, blue.data.piv.enabled = True, False
    red_alone = rh.render(32, 32)[0]
    blue.data.piv.enabled = True
    # Blue's origin is nearer the camera: red first, blue over it.
    np.testing.assert_allclose(pixels, _one_over_another([red_alone, blue_alone]), atol=1e-5)
    # Mixed techniques fall back too.
    red.data.piv.technique, blue.data.piv.technique = "RAYCAST", "VIEW_SLABS"
    rh.render(32, 32)
    assert any("different techniques" in w for w in FrameStats.warnings)


def test_more_overlapping_volumes_than_one_pass_takes_fall_back_with_a_warning(addon):
    """Five overlapping ray-cast boxes: past variants.MAX_INTERLEAVED they are drawn
    whole-object, all of them, and the warning says why; four interleave."""
    from preintegrated_volumes.gpu_shaders.variants import MAX_INTERLEAVED
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    boxes = [_box((0.2 * k, 0.5, 1.0 - 0.2 * k), 0.5, (0.2 * k, 0.0, 0.15 * k),
                  name=f"Box{k}") for k in range(MAX_INTERLEAVED + 1)]
    rh.place_camera((0, 0, 6), ortho_scale=4.0)
    pixels, camera = rh.render(24, 24)
    assert len(FrameStats.whole_object) == MAX_INTERLEAVED + 1
    assert any(f"at most {MAX_INTERLEAVED}" in w for w in FrameStats.warnings)
    assert pixels[..., 3].max() > 0.5
    boxes[-1].data.piv.enabled = False
    pixels, camera = rh.render(24, 24)
    assert FrameStats.whole_object == ()
    expected = _closed_form(boxes[:-1], camera)
    assert np.abs(pixels[..., 3] - expected[..., 3]).max() < 2e-3


@pytest.mark.parametrize("technique", INTERLEAVED)
def test_a_mesh_inside_overlapping_volumes_stops_every_ray_there(addon, technique):
    """A black plane through a ball and the fog around it, seen from above: each volume's
    march stops at the scene depth, so the colour is the reference of both media cut at the
    plane and the volumes behind it are gone (uncut: RMSE 0.13). Bound 4e-3 and no worse
    than the ball alone with the plane (measured 2.4e-3 ray caster, 2.5e-3 slabs; the ball
    alone 2.9e-3 and 2.7e-3: its last segment is cut inside the dense core)."""
    metrics = _metrics()
    ball, fog = _ball_in_fog((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    _set((ball, fog), technique=technique)
    bpy.ops.mesh.primitive_plane_add(size=6.0, location=(0, 0, 0.05))
    plane = bpy.context.active_object
    material = bpy.data.materials.new("Black")
    material.diffuse_color = (0.0, 0.0, 0.0, 1.0)
    plane.data.materials.append(material)
    rh.place_camera((0, 0, 6), ortho_scale=2.6)
    pixels, camera = rh.render(48, 48, transparent=True)
    depth = np.full((48, 48), 6.0 - 0.05)
    reference = rh.reference_scene((ball, fog), camera, depth=depth)
    error = metrics.rmse(pixels[..., :3], reference[..., :3])
    uncut = rh.reference_scene((ball, fog), camera)
    fog.data.piv.enabled = False
    alone, camera = rh.render(48, 48, transparent=True)
    reference_alone = rh.reference_scene((ball,), camera, depth=depth)
    error_alone = metrics.rmse(alone[..., :3], reference_alone[..., :3])
    print(f"{technique} with a mesh: RMSE {error:.2e}, the ball alone {error_alone:.2e}")
    assert error < 4e-3 and error < 1.2 * error_alone + 5e-4
    assert metrics.rmse(pixels[..., :3], uncut[..., :3]) > 20 * error
    np.testing.assert_allclose(pixels[..., 3], 1.0, atol=1e-5)   # the plane is opaque


def test_the_viewport_interleaves_overlapping_volumes_as_the_final_render_does(addon,
                                                                              gpu_run):
    """The 3D viewport's draw handler goes through the same grouping: once the exact tables
    are baked, its picture of a ball inside fog equals the final render (1e-5)."""
    from preintegrated_volumes.core.table_cache import baker
    from preintegrated_volumes.renderer import viewport
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    ball, fog = _ball_in_fog((0.0, 0.0, 0.1), (0.0, 0.0, 0.0))
    rh.place_camera((2.2, -2.6, 1.6), lens=40.0)
    rendered, camera = rh.render(24, 24)

    def draw_interactive():
        return rh.viewport_image(camera, 24)

    gpu_run(draw_interactive)
    assert baker.wait_idle(30.0)
    image = gpu_run(draw_interactive)
    assert FrameStats.whole_object == ()
    np.testing.assert_allclose(image, rendered, atol=1e-5)
    viewport.stop_watching_baker()


@pytest.mark.parametrize("mode", ("EXACT", "FAST"))
def test_the_scenes_overlap_mode_trades_cost_for_accuracy(addon, mode):
    """Overlapping Volumes: Fast composites whole segments in midpoint order (no cuts):
    ball in fog within RMSE 2e-3 of the reference (measured 5.9e-4, Exact 1.5e-4), opacity
    of overlapping homogeneous boxes still Beer–Lambert (exact in any order); the mode is a
    scene setting saved with the file. Cost in bench/bench_media.py."""
    from preintegrated_volumes.core import metrics
    bpy.context.scene.piv_overlap = mode
    ball, fog = _ball_in_fog((0.0, 0.0, 0.25), (0.0, 0.0, -0.1))
    rh.place_camera((2.2, -2.6, 1.6), lens=40.0)
    pixels, camera = rh.render(48, 48)
    error = metrics.rmse(pixels, rh.reference_scene((ball, fog), camera))
    print(f"{mode}: ball in fog RMSE {error:.2e}")
    assert error < (2.5e-4 if mode == "EXACT" else 2e-3)
    # a fire ball with an emission field inside the fog (bound 3e-3; measured Fast 2.7e-3,
    # Exact 4.0e-4)
    n = 24
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    rh.add_flame_grid(ball, np.exp(-(X ** 2 + Y ** 2 + (Z + 0.1) ** 2) / (2 * 0.1 ** 2)))
    from preintegrated_volumes.blender.ramp import ensure_emission_ramp_node, set_ramp_stops
    piv = ball.data.piv
    piv.emission_value_min, piv.emission_value_max, piv.emission_strength = 0.0, 1.0, 4.0
    set_ramp_stops(ensure_emission_ramp_node(ball.data).color_ramp,
                   *rh.linear_ramp((1.0, 0.5, 0.1), 0.0))
    pixels, camera = rh.render(32, 32)
    fire_error = metrics.rmse(pixels, rh.reference_scene((ball, fog), camera))
    print(f"{mode}: fire in fog RMSE {fire_error:.2e}")
    assert fire_error < 3e-3
    for obj in (ball, fog):
        obj.hide_render = True
    red = _box((1.0, 0.2, 0.1), 1.5, (-0.4, 0.0, 0.0), name="Red")
    blue = _box((0.1, 0.3, 1.0), 0.8, (0.4, 0.1, 0.55), name="Blue")
    rh.place_camera((0, 0, 6), ortho_scale=4.0)
    boxes, camera = rh.render(24, 24)
    expected = _closed_form((red, blue), camera)
    assert np.abs(boxes[..., 3] - expected[..., 3]).max() < 2e-3

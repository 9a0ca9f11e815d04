# SPDX-License-Identifier: GPL-3.0-or-later
"""Lit media through PIV_RENDER: single scattering of scene lights with self-shadowing
(gpu_shaders/scattering.glsl, core/light_volume.py) against closed forms and the CPU
reference with shadow rays (render_media with lighting). Bounds per test."""

import math

import numpy as np
import pytest
import bpy

import render_helpers as rh
from closed_forms import oblique_sun_closed_form

pytestmark = pytest.mark.gpu


def _sun(rotation=(0.0, 0.0, 0.0), strength=5.0, colour=(1.0, 1.0, 1.0), name="Sun"):
    light = bpy.data.lights.new(name, "SUN")
    light.energy, light.color = strength, colour
    obj = bpy.data.objects.new(name, light)
    bpy.context.collection.objects.link(obj)
    obj.rotation_euler = rotation
    bpy.context.view_layer.update()
    return obj


def _slab(sigma, thickness=0.5, width=3.0, albedo=(0.9, 0.6, 0.3), g=0.0):
    from preintegrated_volumes import api
    obj = api.add_volume(np.full((8, 8, 8), 0.5, np.float32), name="Slab", voxel_size=1.0 / 8)
    api.set_ramp(obj, *rh.linear_ramp((0.2, 0.2, 0.2)), extinction=sigma)
    obj.scale = (width, width, thickness)
    piv = obj.data.piv
    piv.scattering, piv.albedo_source, piv.albedo = True, "COLOUR", albedo
    piv.anisotropy, piv.world_ambient = g, False
    bpy.context.view_layer.update()
    return obj


@pytest.mark.parametrize("g", (0.0, 0.6))
def test_sunlit_slab_at_normal_incidence_is_the_closed_form(addon, g):
    """A homogeneous slab (extinction s, thickness L, albedo a) under a sun straight above,
    seen straight down: L_out = a s E p(-1) (1 - exp(-2 s L)) / (2 s), alpha = 1 - exp(-s L),
    at the centre to 3e-4 relative (measured 3.4e-5; 2.3e-3 when the transmittance texture
    was clamped to its edge between the top voxels' centres and the top face)."""
    from preintegrated_volumes.core.scattering import henyey_greenstein
    sigma, thickness, albedo, strength = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 5.0
    _slab(sigma, thickness, albedo=tuple(albedo), g=g)
    _sun(strength=strength)
    rh.place_camera((0, 0, 4), ortho_scale=1.0)
    pixels, _camera = rh.render(16, 16)
    expected = (albedo * sigma * strength * henyey_greenstein(-1.0, g)
                * -math.expm1(-2 * sigma * thickness) / (2 * sigma))
    centre = pixels[8, 8]
    print(f"g={g}: {centre[:3]} vs {expected}, relative "
          f"{np.abs(centre[:3] / expected - 1).max():.2e}")
    np.testing.assert_allclose(centre[:3], expected, rtol=3e-4)
    assert centre[3] == pytest.approx(-math.expm1(-sigma * thickness), abs=1e-3)


def _thin_layer(sigma, voxels=8, thickness=0.5, width=5.0, albedo=(0.9, 0.6, 0.3), g=0.0):
    """A homogeneous layer ``voxels`` thick (cubic voxels), wide enough that every light path
    from the camera's view of its middle stays inside it (a fog layer, seen from above)."""
    from preintegrated_volumes import api
    voxel = thickness / voxels
    edge = int(round(width / voxel))
    obj = api.add_volume(np.full((edge, edge, voxels), 0.5, np.float32), name="Layer",
                         voxel_size=voxel)
    api.set_ramp(obj, *rh.linear_ramp((0.2, 0.2, 0.2)), extinction=sigma)
    piv = obj.data.piv
    piv.scattering, piv.albedo_source, piv.albedo = True, "COLOUR", albedo
    piv.anisotropy, piv.world_ambient = g, False
    bpy.context.view_layer.update()
    return obj


@pytest.mark.parametrize("zenith, azimuth", ((30, 0), (50, 0), (50, 130), (62, 35), (75, 200)))
def test_a_thin_layer_under_an_oblique_sun_is_the_closed_form(addon, zenith, azimuth):
    """A fog layer 8 voxels thick (cubic voxels, optical depth 0.8) under a sun up to 75 deg
    from the vertical, seen straight down (orthographic): every pixel within 1% of
    ``oblique_sun_closed_form`` (measured 5.6e-6 at 30 deg, 6.9e-4 at 50, 1.7e-3 at 62,
    7.5e-3 at 75). An oblique light enters a thin layer through its top face between the
    slices of a sweep along a lateral axis, so both the light volume's sweep (the depth near
    the face it enters by) and the lookup between the top voxels' centres and the face
    decide it: it was 7.9% dark at 50 deg, 10.6% at 62 and 14% at 75 (sweeps along the
    vertical, at 30 deg and at 50 deg towards a diagonal, were right)."""
    sigma, thickness, albedo, strength, g = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 5.0, 0.3
    _thin_layer(sigma, thickness=thickness, albedo=tuple(albedo), g=g)
    _sun(rotation=(math.radians(zenith), 0.0, math.radians(azimuth)), strength=strength)
    rh.place_camera((0, 0, 4), ortho_scale=1.0)
    pixels, _camera = rh.render(16, 16)
    expected = oblique_sun_closed_form(albedo, sigma, thickness, strength,
                                       math.radians(zenith), g)
    relative = np.abs(pixels[..., :3] / expected - 1.0)
    print(f"sun {zenith} deg (azimuth {azimuth}): centre {pixels[8, 8, :3]} vs {expected}, "
          f"mean relative {relative.mean():+.2e}, max {relative.max():.2e}")
    assert relative.max() < 1e-2
    np.testing.assert_allclose(pixels[..., 3], -math.expm1(-sigma * thickness), atol=1e-3)


def _cycles_scatter_material(obj, sigma, albedo, g):
    """Cycles' own model of the same medium: a Volume Scatter (colour = albedo) and a Volume
    Absorption (colour = albedo, so absorption (1 - albedo) x density) on the grid's
    ``density`` (0.5) x 2 sigma: extinction sigma, albedo, Henyey-Greenstein g."""
    material = bpy.data.materials.new("Layer (Cycles)")
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    output = nodes.new("ShaderNodeOutputMaterial")
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = "density"
    density = nodes.new("ShaderNodeMath")
    density.operation = "MULTIPLY"
    density.inputs[1].default_value = 2.0 * sigma
    links.new(attribute.outputs["Fac"], density.inputs[0])
    scatter = nodes.new("ShaderNodeVolumeScatter")
    scatter.inputs["Color"].default_value = (*albedo, 1.0)
    scatter.inputs["Anisotropy"].default_value = g
    absorb = nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Color"].default_value = (*albedo, 1.0)
    links.new(density.outputs[0], scatter.inputs["Density"])
    links.new(density.outputs[0], absorb.inputs["Density"])
    add = nodes.new("ShaderNodeAddShader")
    links.new(scatter.outputs[0], add.inputs[0])
    links.new(absorb.outputs[0], add.inputs[1])
    links.new(add.outputs[0], output.inputs["Volume"])
    obj.data.materials.clear()
    obj.data.materials.append(material)


@pytest.mark.slow
def test_a_thin_layer_under_an_oblique_sun_matches_cycles(addon):
    """The fog layer (8 voxels, optical depth 0.8) under a sun 50 deg from the vertical,
    seen straight down, beside Cycles rendering the same grid with Volume Scatter + Volume
    Absorption of the same extinction, albedo and g (direct light only: single scattering;
    the sun's angle 0): the mean over the frame (the layer is the same everywhere in view)
    of each within 1% of ``oblique_sun_closed_form`` and the two within 1.5% of each other
    (measured: the add-on +0.07%, Cycles -0.06% with a standard error of 0.23% at 64
    samples; on the old light volume the add-on was 8% dark here)."""
    import cycles_oracle
    sigma, thickness, albedo, strength, g = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 5.0, 0.3
    obj = _thin_layer(sigma, thickness=thickness, albedo=tuple(albedo), g=g)
    _cycles_scatter_material(obj, sigma, tuple(albedo), g)
    sun = _sun(rotation=(math.radians(50), 0.0, math.radians(20)), strength=strength)
    sun.data.angle = 0.0
    rh.place_camera((0, 0, 4), ortho_scale=1.0)
    scene = bpy.context.scene
    ours = cycles_oracle.render_piv(scene, 24)
    cycles = cycles_oracle.render_cycles(scene, 24, samples=64, max_bounces=0,
                                         volume_bounces=0, volume_step_rate=0.25)
    cycles_oracle.side_by_side_png(np.kron(ours, np.ones((4, 4, 1))),
                                   np.kron(cycles, np.ones((4, 4, 1))),
                                   rh.output_path("thin_layer_sun_50_vs_cycles.png"))
    expected = oblique_sun_closed_form(albedo, sigma, thickness, strength, math.radians(50), g)
    mean_ours = ours[..., :3].reshape(-1, 3).mean(axis=0)
    mean_cycles = cycles[..., :3].reshape(-1, 3).mean(axis=0)
    noise = cycles[..., :3].reshape(-1, 3).std(axis=0) / math.sqrt(cycles[..., 0].size)
    print(f"closed form {expected}; ours {mean_ours / expected - 1}; Cycles "
          f"{mean_cycles / expected - 1} (its standard error {noise / expected}); alpha "
          f"ours {ours[..., 3].mean():.4f} Cycles {cycles[..., 3].mean():.4f} closed form "
          f"{-math.expm1(-sigma * thickness):.4f}")
    np.testing.assert_allclose(mean_ours, expected, rtol=1e-2)
    np.testing.assert_allclose(mean_cycles, expected, rtol=1e-2)
    np.testing.assert_allclose(mean_ours, mean_cycles, rtol=1.5e-2)


def _point_over_layer_reference(camera, lamp, albedo, sigma, thickness, top, g, samples=4000):
    """Single scattering from a homogeneous slab whose top face is at height ``top``, lit by
    a point or spot ``lamp`` (a core.scattering.Light) above it, seen straight down along
    each pixel's ray: at depth z the light has come r z / (h + z) through the slab (r: the
    distance to the lamp, h: its height above the face; the rest of its path is above the
    slab) with irradiance P / (4 pi r^2) (times the spot's cone), and the view z, so

        L_out = int_0^L a s E(r) p(-(h + z) / r) exp(-s r z / (h + z)) exp(-s z) dz

    evaluated per pixel by the midpoint rule at ``samples`` steps (its own error < 1e-7)."""
    from preintegrated_volumes.core.scattering import henyey_greenstein
    origins, _directions = camera.rays()
    x, y = origins[..., 0], origins[..., 1]
    z = (np.arange(samples) + 0.5) / samples * thickness
    points = np.stack(np.broadcast_arrays(x[..., None], y[..., None], top - z), axis=-1)
    irradiance = lamp.irradiance(points)                      # P / (4 pi r^2) (x the cone)
    height = lamp.position[2] - top
    r = np.linalg.norm(np.asarray(lamp.position) - points, axis=-1)
    inside = r * z / (height + z)
    phase = henyey_greenstein(-(height + z) / r, g)
    source = (albedo * sigma) * irradiance * (phase * np.exp(-sigma * (inside + z)))[..., None]
    return source.sum(axis=-2) * (thickness / samples)


@pytest.mark.parametrize("kind, rate, bound", (("POINT", 2.0, 1e-2), ("SPOT", 2.0, 1e-2),
                                               ("POINT", 1.0, 1.5e-2), ("SPOT", 1.0, 1.5e-2)))
def test_a_point_light_just_above_a_thin_layer_is_the_closed_form(addon, kind, rate, bound):
    """The fog layer (8 voxels, optical depth 0.8) lit by a point or spot light 0.25 (four
    voxels) above its top face, seen straight down over 1.6 x 1.6 around the lamp (light
    paths up to 77 deg from the vertical), against the single-scattering integral of each
    pixel's ray (``_point_over_layer_reference``): every pixel within 1% at 2 segments per
    voxel (measured 0.86% point, 0.72% spot, worst where the paths graze the top face; it
    was 9.5% and 7.7% with the light volume's old boundary), 1.5% at the default 1
    (measured 1.1% under the lamp, 1.4% in the spot's blend: the light is taken at each
    segment's midpoint, and 1/r^2 and the cone's edge curve across a voxel this close)."""
    from preintegrated_volumes.core.scattering import Light
    sigma, thickness, albedo, g = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 0.3
    obj = _thin_layer(sigma, thickness=thickness, albedo=tuple(albedo), g=g)
    obj.data.piv.sampling_rate = rate
    top, height, power = thickness / 2, 0.25, 40.0
    light = bpy.data.lights.new("Lamp", kind)
    light.energy, light.shadow_soft_size = power, 0.0
    spot = dict(spot_size=math.radians(150), spot_blend=0.3) if kind == "SPOT" else {}
    for key, value in spot.items():
        setattr(light, key, value)
    lamp = bpy.data.objects.new("Lamp", light)
    bpy.context.collection.objects.link(lamp)
    lamp.location = (0.12, -0.07, top + height)
    bpy.context.view_layer.update()
    rh.place_camera((0, 0, 4), ortho_scale=1.6)
    pixels, camera = rh.render(16, 16)
    model = Light(kind, strength=power, position=tuple(lamp.location),
                  direction=(0.0, 0.0, -1.0), **spot)
    expected = _point_over_layer_reference(camera, model, albedo, sigma, thickness, top, g)
    relative = np.abs(pixels[..., :3] / expected - 1.0)
    worst = np.unravel_index(np.argmax(relative.max(axis=-1)), relative.shape[:2])
    print(f"{kind} {height} above the layer, {rate} segments per voxel: max relative "
          f"{relative.max():.2e} at pixel {worst} ({pixels[worst][:3]} vs {expected[worst]}), "
          f"mean {relative.mean():.2e}")
    if rate == 1.0:
        reference = np.concatenate([expected, np.full_like(expected[..., :1], -math.expm1(
            -sigma * thickness))], axis=-1)
        rh.save_png(np.kron(np.concatenate([pixels, reference], axis=1), np.ones((8, 8, 1))),
                    f"{kind.lower()}_over_a_thin_layer.png", background=0.1)
    assert expected.min() > 0.0 and relative.max() < bound


def _area_lamp(shape, size, size_y, power, location, rotation):
    light = bpy.data.lights.new("Panel", "AREA")
    light.energy, light.shape, light.size, light.size_y = power, shape, size, size_y
    lamp = bpy.data.objects.new("Panel", light)
    bpy.context.collection.objects.link(lamp)
    lamp.location, lamp.rotation_euler = location, rotation
    lamp.visible_camera = False       # Cycles would draw the panel itself
    bpy.context.view_layer.update()
    return lamp


@pytest.mark.parametrize("shape, size, size_y", (("RECTANGLE", 0.5, 0.2), ("DISK", 0.4, 0.4)))
def test_an_area_light_just_above_a_thin_layer_is_its_single_scattering_integral(
        addon, shape, size, size_y):
    """The fog layer lit by an area light 0.3 above its top face, tilted 15 deg (a
    rectangle 0.5 x 0.2, a disk 0.4 across: about its own size away, where its size
    decides the light), seen straight down: every pixel within 1.5% of the single-
    scattering integral of its ray (``_point_over_layer_reference`` with the area light's
    irradiance, core/scattering: radiance P / (pi A) times the solid angle its rectangle
    subtends, the disk as the square of its area; the phase and the shadow toward its
    centre), 1 segment per voxel (measured 0.70% rectangle, 0.75% disk; mean 0.24%). The
    far-field light would be off here by up to 34% (printed)."""
    from preintegrated_volumes.core.scattering import Light
    sigma, thickness, albedo, g, power = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 0.3, 20.0
    _thin_layer(sigma, thickness=thickness, albedo=tuple(albedo), g=g)
    top = thickness / 2
    lamp = _area_lamp(shape, size, size_y, power, (0.1, -0.05, top + 0.3),
                      (math.radians(15), 0.0, math.radians(30)))
    rh.place_camera((0, 0, 4), ortho_scale=1.2)
    pixels, camera = rh.render(16, 16)
    matrix = np.array(lamp.matrix_world)
    model = Light("AREA", strength=power, position=tuple(matrix[:3, 3]),
                  direction=tuple(-matrix[:3, 2]), shape=shape, size=size, size_y=size_y,
                  local_x=tuple(matrix[:3, 0]), local_y=tuple(matrix[:3, 1]))
    expected = _point_over_layer_reference(camera, model, albedo, sigma, thickness, top, g)
    relative = np.abs(pixels[..., :3] / expected - 1.0)
    origins, _directions = camera.rays()
    centre = np.stack([origins[..., 0], origins[..., 1], np.full(origins.shape[:2], top)], -1)
    offset = np.asarray(model.position) - centre
    r2 = np.sum(offset * offset, axis=-1)
    far = power * np.maximum(-offset @ np.asarray(model.direction), 0) / (math.pi * r2 ** 1.5)
    near = model.irradiance(centre)[..., 0]
    print(f"area {shape}: max relative {relative.max():.2e}, mean {relative.mean():.2e}; "
          f"the far field at the top face off by up to {np.abs(far / near - 1).max():.0%}")
    reference = np.concatenate([expected, np.full_like(expected[..., :1], -math.expm1(
        -sigma * thickness))], axis=-1)
    rh.save_png(np.kron(np.concatenate([pixels, reference], axis=1), np.ones((8, 8, 1))),
                f"area_{shape.lower()}_over_a_thin_layer.png", background=0.1)
    assert expected.min() > 0.0 and relative.max() < 1.5e-2


@pytest.mark.slow
def test_a_small_area_light_at_a_distance_matches_cycles(addon):
    """The fog layer (optical depth 0.8, g = 0.3) lit by a 0.1 x 0.1 area light 1.5 away
    (beside the view, aimed at the layer's centre, 50 W), seen straight down, beside Cycles
    rendering the same grid with Volume Scatter + Volume Absorption (direct light only): the
    mean over the frame of the add-on within 2% of Cycles' and every pixel of the add-on
    within 1.5% of the single-scattering integral of its ray (measured: -0.09% with
    Cycles' standard error 0.83% at 64 samples; 0.19%). With the radiance P / (4 A) of an
    older Cycles the add-on was 21.5% dark here: Cycles 4's is P / (pi A)."""
    import cycles_oracle
    from preintegrated_volumes.core.scattering import Light
    sigma, thickness, albedo, g, power = 1.6, 0.5, np.array([0.9, 0.6, 0.3]), 0.3, 50.0
    obj = _thin_layer(sigma, thickness=thickness, albedo=tuple(albedo), g=g)
    _cycles_scatter_material(obj, sigma, tuple(albedo), g)
    top = thickness / 2
    lamp = _area_lamp("SQUARE", 0.1, 0.1, power, (0.9, 0.0, top + 1.2),
                      (0.0, math.atan2(0.9, 1.2), 0.0))
    rh.place_camera((0, 0, 4), ortho_scale=1.0)
    scene = bpy.context.scene
    ours = cycles_oracle.render_piv(scene, 24)
    cycles = cycles_oracle.render_cycles(scene, 24, samples=64, max_bounces=0,
                                         volume_bounces=0, volume_step_rate=0.25)
    cycles_oracle.side_by_side_png(np.kron(ours, np.ones((4, 4, 1))),
                                   np.kron(cycles, np.ones((4, 4, 1))),
                                   rh.output_path("thin_layer_area_light_vs_cycles.png"))
    matrix = np.array(lamp.matrix_world)
    model = Light("AREA", strength=power, position=tuple(matrix[:3, 3]),
                  direction=tuple(-matrix[:3, 2]), size=0.1,
                  local_x=tuple(matrix[:3, 0]), local_y=tuple(matrix[:3, 1]))
    _pixels, camera = rh.render(24, 24)
    expected = _point_over_layer_reference(camera, model, albedo, sigma, thickness, top, g)
    mean_ours = ours[..., :3].reshape(-1, 3).mean(axis=0)
    mean_cycles = cycles[..., :3].reshape(-1, 3).mean(axis=0)
    noise = cycles[..., :3].reshape(-1, 3).std(axis=0) / math.sqrt(cycles[..., 0].size)
    relative = np.abs(ours[..., :3] / expected - 1.0)
    print(f"area light: ours / Cycles - 1 = {mean_ours / mean_cycles - 1} (Cycles' standard "
          f"error {noise / mean_cycles}); ours against its integral: max {relative.max():.2e}")
    assert relative.max() < 1.5e-2
    np.testing.assert_allclose(mean_ours, mean_cycles, rtol=2e-2)


def _blob(n=24, name="Smoke"):
    from preintegrated_volumes import api
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    data = np.exp(-((X - 0.08) ** 2 + Y ** 2 + (Z + 0.05) ** 2) / (2 * 0.2 ** 2))
    data += 0.35 * np.exp(-((X + 0.2) ** 2 + (Y - 0.15) ** 2 + (Z - 0.2) ** 2) / (2 * 0.1 ** 2))
    obj = api.add_volume(data.astype(np.float32), name=name, voxel_size=1.0 / n)
    api.set_ramp(obj, [0.0, 0.2, 1.0], [(0.9, 0.9, 0.9, 0.0), (0.8, 0.8, 0.85, 0.3),
                                        (0.7, 0.7, 0.75, 1.0)], extinction=10.0)
    piv = obj.data.piv
    piv.scattering, piv.world_ambient = True, True
    rh.set_world_colour(bpy.context.scene, (0.05, 0.07, 0.1))
    return obj


@pytest.mark.slow
@pytest.mark.parametrize("kind", ("SUN", "POINT", "SPOT", "AREA"))
def test_lit_smoke_matches_the_shadow_ray_reference(addon, kind):
    """Self-shadowed smoke (albedo from the ramp, g = 0.3) lit by one light and the world,
    rotated, in perspective, at 1 sample per voxel, against the CPU reference with shadow
    rays at fine steps: RMSE within the renderer's bound 5e-3 (measured in the print; the
    light is taken constant over each segment, at its midpoint, and from the swept
    transmittance volume; measured 3.1e-4 sun, 3.4e-4 point and spot at peak 0.3, 1.3e-3
    area at peak 1.06)."""
    metrics_module = __import__("preintegrated_volumes.core.metrics", fromlist=["rmse"])
    obj = _blob()
    obj.data.piv.anisotropy = 0.3
    obj.rotation_euler = (0.3, 0.2, 0.5)
    light = bpy.data.lights.new("Key", kind)
    light.energy = 12.0 if kind == "SUN" else 1000.0
    if kind == "SPOT":
        light.spot_size, light.spot_blend = math.radians(50), 0.3
    if kind == "AREA":
        light.shape, light.size, light.size_y = "RECTANGLE", 0.6, 0.3
    lamp = bpy.data.objects.new("Key", light)
    bpy.context.collection.objects.link(lamp)
    lamp.location = (1.5, -1.0, 2.0)
    lamp.rotation_euler = (0.6, 0.5, 0.0)
    if kind in ("SPOT", "AREA"):     # aim it at the smoke
        from mathutils import Vector
        lamp.rotation_euler = (Vector((0, 0, 0)) - lamp.location).to_track_quat(
            "-Z", "Y").to_euler()
    bpy.context.view_layer.update()
    rh.place_camera((1.8, -2.2, 1.2), lens=45.0)
    pixels, camera = rh.render(40, 40)
    reference = rh.reference_scene((obj,), camera, shadow_step=1.0 / 96)
    error = metrics_module.rmse(pixels, reference)
    peak = float(reference[..., :3].max())
    print(f"{kind}: RMSE {error:.2e} (peak {peak:.3f})")
    rh.save_png(np.kron(np.concatenate([pixels, reference], axis=1), np.ones((4, 4, 1))),
                f"lit_smoke_{kind.lower()}.png", background=0.1)
    assert peak > 0.05                      # lit, not black
    assert error < 5e-3


def test_an_opaque_layer_between_the_light_and_thin_smoke_leaves_it_dark(addon):
    """One volume: thin smoke below, a dense layer (optical depth ~50 toward the sun) above
    it, seen from below so that the layer is behind the smoke: the smoke under the layer is
    dark (< 1e-3 of the same smoke lit without the layer) and lit where the layer stops."""
    from preintegrated_volumes import api
    n = 16
    data = np.full((n, n, n), 0.1, np.float32)
    data[: n // 2, :, 12:15] = 1.0                      # a dense roof over the x < 0 half
    obj = api.add_volume(data, name="Roofed", voxel_size=1.0 / n)
    api.set_ramp(obj, [0.0, 0.5, 1.0], [(1, 1, 1, 0.0), (1, 1, 1, 0.002), (1, 1, 1, 1.0)],
                 extinction=300.0)
    piv = obj.data.piv
    piv.scattering, piv.world_ambient, piv.albedo_source = True, False, "COLOUR"
    _sun(strength=10.0)
    rh.place_camera((0, 0, -4), ortho_scale=1.0)        # from below, looking up
    shadowed, _camera = rh.render(16, 16)
    data[:] = 0.1
    obj2 = api.add_volume(data, name="Open", voxel_size=1.0 / n)
    api.set_ramp(obj2, [0.0, 0.5, 1.0], [(1, 1, 1, 0.0), (1, 1, 1, 0.002), (1, 1, 1, 1.0)],
                 extinction=300.0)
    obj2.data.piv.scattering, obj2.data.piv.world_ambient = True, False
    obj2.data.piv.albedo_source = "COLOUR"
    obj.hide_render = True
    bpy.context.view_layer.update()
    open_sky, _camera = rh.render(16, 16)
    # image x runs opposite to world x when looking up (+z) with up = +y
    under_roof = shadowed[8, 11, :3].max()
    beside = shadowed[8, 4, :3].max()
    lit = open_sky[8, 11, :3].max()
    print(f"under the roof {under_roof:.2e}, beside {beside:.3e}, open sky {lit:.3e}")
    assert lit > 1e-2
    assert under_roof < 1e-3 * lit
    assert beside == pytest.approx(open_sky[8, 4, :3].max(), rel=5e-2)


@pytest.mark.parametrize("g", (0.0, 0.5))
def test_isotropic_scattering_looks_the_same_from_front_and_back(addon, g):
    """An optically thin slab lit from behind the camera (back-scatter) and from behind the
    slab (forward): equal for g = 0 (to the thin slab's attenuation, 2e-2), p(1)/p(-1) = 27
    apart for g = 0.5 (5e-2 relative)."""
    obj = _slab(0.02, thickness=0.2, albedo=(1.0, 1.0, 1.0), g=g)
    sun = _sun(strength=10.0)
    rh.place_camera((0, 0, 4), ortho_scale=1.0)
    back, _camera = rh.render(8, 8)
    sun.rotation_euler = (math.pi, 0.0, 0.0)            # shining up, toward the camera
    bpy.context.view_layer.update()
    front, _camera = rh.render(8, 8)
    ratio = front[4, 4, 0] / back[4, 4, 0]
    expected = 1.0 if g == 0.0 else (1.5 / 0.25) / (0.5 / 2.25)
    print(f"g={g}: front/back {ratio:.4f} (expected {expected:.4f})")
    assert ratio == pytest.approx(expected, rel=2e-2 if g == 0.0 else 5e-2)
    assert obj.data.piv.scattering


def test_scattering_off_is_todays_image_bit_for_bit_and_unlit_smoke_is_dark(addon):
    """The same volume with Scatter Light never touched, switched on and off again: equal
    pixels bit for bit (the emission-absorption program, no light textures). On with every
    light hidden and no world light: nothing reaches it, so it only absorbs (black)."""
    obj = _blob()
    obj.data.piv.scattering = False
    rh.place_camera((1.8, -2.2, 1.2), lens=45.0)
    before, _camera = rh.render(24, 24)
    sun = _sun(strength=8.0)
    obj.data.piv.scattering = True
    lit, _camera = rh.render(24, 24)
    obj.data.piv.scattering = False
    after, _camera = rh.render(24, 24)
    assert np.array_equal(before, after)
    assert np.abs(lit - before).max() > 1e-2
    obj.data.piv.scattering, obj.data.piv.world_ambient = True, False
    sun.hide_render = True
    bpy.context.view_layer.update()
    dark, _camera = rh.render(24, 24)
    assert dark[..., :3].max() < 1e-6 and dark[..., 3].max() > 0.3


def test_light_volumes_are_rebuilt_only_when_what_they_depend_on_changes(addon):
    """Camera moves reuse the transmittance volume; moving the light, the volume or changing
    its transfer function rebuild it (counted by the light keys the textures hold)."""
    from preintegrated_volumes.renderer import resources
    obj = _blob()
    sun = _sun(rotation=(0.4, 0.2, 0.0))
    rh.place_camera((1.8, -2.2, 1.2), lens=45.0)
    rh.render(16, 16)
    textures = resources.cache.textures_for(obj.data.name_full)
    first = list(textures.light_keys)
    assert len(first) == 1
    rh.place_camera((-2.0, -1.5, 1.0), lens=35.0)
    rh.render(16, 16)
    assert textures.light_keys == first
    sun.rotation_euler = (0.5, 0.2, 0.0)
    bpy.context.view_layer.update()
    rh.render(16, 16)
    moved_light = list(textures.light_keys)
    assert moved_light != first
    obj.location = (0.1, 0.0, 0.0)
    bpy.context.view_layer.update()
    rh.render(16, 16)
    moved_volume = list(textures.light_keys)
    assert moved_volume != moved_light
    obj.data.piv.extinction = 12.0                     # the transfer function
    rh.render(16, 16)
    assert textures.light_keys != moved_volume


def test_the_viewport_lights_a_large_volume_from_a_coarse_light_volume(addon, gpu_run):
    """A 96³ smoke: the viewport's light-transmittance volume is at most 64 per edge (a
    light drag stays interactive), the final render's is full size; the two pictures agree
    to 5e-3 max abs (measured 1.1e-3 at peak ~0.3: the shadow is smooth at this scale)."""
    from preintegrated_volumes.renderer import resources, viewport
    from preintegrated_volumes.gpu_shaders.features.lights import INTERACTIVE_LIGHT_EDGE
    obj = _blob(96)
    _sun(rotation=(0.5, 0.3, 0.0), strength=6.0)
    rh.place_camera((1.8, -2.2, 1.2), lens=45.0)
    rendered, camera = rh.render(24, 24)
    textures = resources.cache.textures_for(obj.data.name_full)
    # the volume's resolution and a texel beyond each face (light_volume.with_face_texels)
    assert textures.light_keys[0][-1] is None and textures.light_bytes[0] == 98 ** 3 * 2

    def draw_interactive():
        return rh.viewport_image(camera, 24)

    image = gpu_run(draw_interactive)
    assert textures.light_keys[0][-1] == INTERACTIVE_LIGHT_EDGE
    assert textures.light_bytes[0] == 50 ** 3 * 2              # blocks of 2
    error = np.abs(image - rendered).max()
    print(f"coarse viewport light volume: max abs {error:.2e}")
    assert error < 5e-3 and rendered[..., :3].max() > 0.05
    viewport.stop_watching_baker()


def test_one_volume_shadows_another(addon):
    """Thin scattering smoke under a separate, dense, non-scattering cloud that covers half of
    it from the sun: the covered half is dark (measured 2.7e-5 against 0.081 lit), the rest
    lit, and the frame matches the reference whose shadow rays cross both volumes: RMSE
    bound 1e-2, measured 6.4e-3, all of it at the shadow's edge, which is linear across one
    voxel of the receiving volume (its light volume's resolution, 0.25 here) where the
    reference's is sharp."""
    from preintegrated_volumes import api
    from preintegrated_volumes.core import metrics
    smoke = _slab(0.8, thickness=0.3, width=2.0, albedo=(0.9, 0.9, 0.9))
    cloud = api.add_volume(np.full((8, 8, 8), 0.5, np.float32), name="Cloud", voxel_size=1 / 8)
    api.set_ramp(cloud, *rh.linear_ramp((0.0, 0.0, 0.0)), extinction=40.0)
    cloud.scale = (1.0, 2.2, 0.2)
    cloud.location = (-0.5, 0.0, 1.0)
    _sun(strength=6.0)
    rh.place_camera((0, 0, -4), ortho_scale=2.4)          # from below: the cloud is behind
    bpy.context.view_layer.update()
    pixels, camera = rh.render(24, 24)
    reference = rh.reference_scene((smoke, cloud), camera, shadow_step=1.0 / 64)
    error = metrics.rmse(pixels, reference)
    shaded, lit = pixels[12, 18, :3].max(), pixels[12, 5, :3].max()   # x < 0 | x > 0
    print(f"shadow from another volume: RMSE {error:.2e}, shaded {shaded:.2e}, lit {lit:.3f}")
    assert lit > 0.05 and shaded < 1e-3 * lit
    assert error < 1e-2

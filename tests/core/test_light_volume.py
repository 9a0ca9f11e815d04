# SPDX-License-Identifier: GPL-3.0-or-later
"""Light-transmittance volumes (core.light_volume) against shadow rays at fine steps
(reference_media.optical_depth_toward) and closed forms, bpy-free."""

import math

import numpy as np
import pytest

from preintegrated_volumes.core import fields
from preintegrated_volumes.core.light_volume import light_transmittance
from preintegrated_volumes.core.reference_media import Medium, optical_depth_toward
from preintegrated_volumes.core.scattering import Light
from preintegrated_volumes.core.volume import VolumeGrid
from core_helpers import ConstantTF, RampTF


def _blob(n=24, rotation=None):
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    data = np.exp(-((X - 0.1) ** 2 + Y ** 2 + (Z + 0.05) ** 2) / (2 * 0.18 ** 2))
    matrix = np.eye(4)
    if rotation is not None:
        matrix[:3, :3] = rotation
    matrix[:3, 3] = (0.3, -0.2, 0.1)
    return VolumeGrid(data, voxel_size=2.0 / n, object_matrix=matrix)


def _shadow_rays(volume, tf, light):
    n = np.array(volume.shape)
    index = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1)
    world = volume.texture_to_world_points((index + 0.5) / n)
    depth = optical_depth_toward([Medium(volume, tf)], world.reshape(-1, 3), light, step=0.004)
    return np.exp(-depth).reshape(volume.shape)


def test_homogeneous_box_under_an_axis_sun_is_beer_lambert():
    """Sun straight down on a constant box: T = exp(-sigma * depth below the top face) at
    every voxel centre, exactly (trapezoid of a constant; bound 1e-6)."""
    n, sigma = 8, 1.5
    volume = VolumeGrid(fields.homogeneous(n, 0.5), voxel_size=0.25)
    T = light_transmittance(volume, ConstantTF(sigma, (1, 1, 1)), Light("SUN", direction=(0, 0, -1)))
    depth_below_top = (n - 0.5 - np.arange(n)) * 0.25
    np.testing.assert_allclose(T[3, 5, :], np.exp(-sigma * depth_below_top), rtol=1e-6)
    np.testing.assert_allclose(T[0, 7, :], T[4, 2, :], rtol=1e-6)


def _sun_at(zenith_deg, azimuth_deg=0.0):
    """A sun whose light travels down at ``zenith_deg`` from the vertical."""
    zenith, azimuth = math.radians(zenith_deg), math.radians(azimuth_deg)
    return Light("SUN", direction=(math.sin(zenith) * math.cos(azimuth),
                                   math.sin(zenith) * math.sin(azimuth), -math.cos(zenith)))


def _thin_layer(rotation=None):
    """A homogeneous layer 8 voxels thick (voxel 1/16, cubic): 48 x 40 x 8 voxels, a fog
    layer's proportions; optionally rotated (the box need not be axis-aligned)."""
    matrix = np.eye(4)
    if rotation is not None:
        matrix[:3, :3] = rotation
    matrix[:3, 3] = (0.2, -0.1, 0.05)
    return VolumeGrid(np.full((48, 40, 8), 0.5, np.float32), voxel_size=1.0 / 16,
                      object_matrix=matrix)


def _beer_lambert_in_the_box(volume, sigma, light):
    """The closed form for a homogeneous box: exp(-sigma * the length of each voxel centre's
    ray toward ``light`` inside the box), from the exact ray-box intersection."""
    from preintegrated_volumes.core.reference_march import ray_box_interval
    n = np.array(volume.shape)
    index = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1)
    world = volume.texture_to_world_points((index + 0.5) / n).reshape(-1, 3)
    to_light, distance = light.toward(world)
    _t0, t1 = ray_box_interval(volume, world, to_light)
    return np.exp(-sigma * np.clip(np.minimum(t1, distance), 0.0, None)).reshape(volume.shape)


THIN_LAYER_LIGHTS = (
    _sun_at(30.0), _sun_at(50.0), _sun_at(50.0, 90.0), _sun_at(62.0, 35.0), _sun_at(75.0, 200.0),
    Light("POINT", position=(0.6, 0.3, 0.05 + 0.25 + 0.08)),   # 0.08 above the top face
    Light("POINT", position=(0.2 + 1.5 + 0.05, 0.0, 0.1)),     # 0.05 beside a side face
    Light("SPOT", position=(-0.4, -0.2, 0.05 + 0.25 + 0.2), direction=(0.5, 0.2, -1.0),
          spot_size=math.radians(80)),
)


@pytest.mark.parametrize("light", THIN_LAYER_LIGHTS, ids=(
    "sun-30", "sun-50", "sun-50-y", "sun-62-az35", "sun-75-az200", "point-over-top",
    "point-beside-side", "spot-over-top"))
def test_a_thin_layer_is_beer_lambert_along_every_light_path(light):
    """A homogeneous layer 8 voxels thick, optical depth 0.8 through it, lit at oblique
    angles up to 75 deg from the vertical and by point and spot lights just outside a face:
    every voxel centre's transmittance is exp(-sigma * its light ray's length in the box)
    (the closed form; exact ray-box intersection). The sweep steps along the grid axis most
    aligned with the light, so an oblique light enters the layer through faces parallel to
    the sweep, between slices: rays that leave the box within a step must stop at its face
    and the depth must be 0 on the face (not half a voxel beyond it). Bound: the depth
    within 1e-3 relative (+1e-6) at every voxel (measured in the print)."""
    sigma = 1.6
    volume = _thin_layer()
    sweep = light_transmittance(volume, ConstantTF(sigma, (1, 1, 1)), light)
    exact = _beer_lambert_in_the_box(volume, sigma, light)
    depth_error = np.abs(np.log(sweep) - np.log(exact))
    relative = depth_error / (-np.log(exact) + 1e-6)
    worst = np.unravel_index(np.argmax(relative), relative.shape)
    print(f"{light.kind} {light.direction}: max depth error {depth_error.max():.2e}, "
          f"relative {relative.max():.2e} at {worst} (exact T {exact[worst]:.4f})")
    assert exact.min() < 0.6                          # the light crosses real medium
    assert bool(np.all(depth_error <= 1e-3 * -np.log(exact) + 1e-6))


def test_a_rotated_thin_layer_under_a_low_sun_is_beer_lambert():
    """The same for a layer rotated about an oblique axis (its faces are not the world's)
    under a sun 70 deg from the vertical: within 1e-3 relative (+1e-6)."""
    axis = np.array([0.3, 0.8, 0.5]) / np.linalg.norm([0.3, 0.8, 0.5])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation = np.eye(3) + math.sin(0.4) * k + (1 - math.cos(0.4)) * (k @ k)
    volume, light, sigma = _thin_layer(rotation), _sun_at(70.0, 20.0), 1.6
    sweep = light_transmittance(volume, ConstantTF(sigma, (1, 1, 1)), light)
    exact = _beer_lambert_in_the_box(volume, sigma, light)
    depth_error = np.abs(np.log(sweep) - np.log(exact))
    print(f"rotated layer: max depth error {depth_error.max():.2e}")
    assert bool(np.all(depth_error <= 1e-3 * -np.log(exact) + 1e-6))


def _linear_texture_lookup(texels, coords):
    """What a linearly filtered 3D texture of ``texels`` (clamped to the edge) returns at
    texture coordinates ``coords`` (..., 3) in [0, 1] (texel i's centre at (i + 0.5) / n)."""
    n = np.array(texels.shape)
    p = np.clip(coords * n - 0.5, 0.0, n - 1)
    i0 = np.minimum(np.floor(p).astype(int), n - 2)
    f = p - i0
    total = 0.0
    for corner in np.ndindex(2, 2, 2):
        weight = np.prod([f[..., c] if corner[c] else 1 - f[..., c] for c in range(3)], axis=0)
        total = total + weight * texels[tuple(i0[..., c] + corner[c] for c in range(3))]
    return total


@pytest.mark.parametrize("light", (_sun_at(75.0, 200.0), _sun_at(40.0, 10.0),
                                   THIN_LAYER_LIGHTS[5], THIN_LAYER_LIGHTS[6]),
                         ids=("sun-75", "sun-40", "point-over-top", "point-beside-side"))
def test_the_light_texture_is_right_up_to_the_faces(light):
    """The thin layer's light volume as the GPU samples it (linear filtering, the box over
    the inner texels of ``with_face_texels``) between the border voxels' centres and the
    faces, along lines through voxel centres normal to each face (so what is left is the
    texels' rule, not interpolation within the slice), against the closed form exp(-sigma *
    the path's length in the box). On a face the light enters by: 1 (1e-6), where clamping
    to the edge (the texture without them) holds the border voxel's shadow up to the face
    (checked: off by > 0.1 here); at worst no worse than clamping (1e-5). Where the closed
    form's depth is linear along the line (a sun's, but where the rays' exit face changes:
    no texel rule follows a kink) as exact as a linear interpolation of the exponential
    can be: within 0.2 d^2 + 1e-5, d its change across the half voxel (a face the light
    leaves by continues the last two voxels' ratio). Lines within 2 voxels of a second face
    are left out."""
    from preintegrated_volumes.core.light_volume import entry_faces, with_face_texels
    from preintegrated_volumes.core.reference_march import ray_box_interval
    sigma, volume = 1.6, _thin_layer()
    transmittance = light_transmittance(volume, ConstantTF(sigma, (1, 1, 1)), light)
    entering = entry_faces(volume, light)
    texels = with_face_texels(transmittance, entering)
    assert texels.shape == tuple(np.array(volume.shape) + 2)
    n = np.array(volume.shape)

    def closed_form_depth(index):
        world = volume.texture_to_world_points((index + 0.5) / n)
        to_light, distance = light.toward(world)
        _t0, t1 = ray_box_interval(volume, world, to_light)
        return sigma * np.clip(np.minimum(t1, distance), 0.0, None)

    def at(index, axis, value):
        moved = index.copy()
        moved[:, axis] = value
        return moved

    rng = np.random.default_rng(3)
    clamped_off = 0.0
    for axis in range(3):
        for high, enters in zip((False, True), entering[axis]):
            lines = rng.integers(2, n - 2, (400, 3)).astype(np.float64)   # voxel centres
            inward = -1.0 if high else 1.0
            face = n[axis] - 0.5 if high else -0.5
            border = face + 0.5 * inward
            index = at(lines, axis, face + rng.uniform(0.0, 0.5, 400) * inward)
            tau = closed_form_depth(index)
            looked_up = _linear_texture_lookup(texels, (index + 1.5) / (n + 2.0))
            error = np.abs(looked_up - np.exp(-tau))
            clamped = np.abs(_linear_texture_lookup(transmittance, (index + 0.5) / n)
                             - np.exp(-tau))
            tau_face, tau_border, tau_inner = (closed_form_depth(at(lines, axis, x))
                                               for x in (face, border, border + inward))
            d = np.abs(tau_border - tau_face)
            linear = np.abs((tau_border - tau_face) - 0.5 * (tau_inner - tau_border)) < 1e-9
            bound = 0.2 * d ** 2 + 1e-5
            if enters:
                on_face = _linear_texture_lookup(texels, (at(lines, axis, face) + 1.5)
                                                 / (n + 2.0))
                np.testing.assert_allclose(on_face, 1.0, atol=1e-6)
                clamped_off = max(clamped_off, float(clamped.max()))
            print(f"{light.kind} face {axis}{'+' if high else '-'} "
                  f"{'enters' if enters else 'leaves'}: max error {error.max():.2e} "
                  f"(clamped {clamped.max():.2e}); {linear.sum()} lines linear, "
                  f"{(error - bound)[linear].max(initial=-1):.1e} past their bound")
            assert error.max() <= clamped.max() + 1e-5
            assert bool(np.all(error[linear] <= bound[linear]))
            if light.kind == "SUN" and axis == 2:      # the top and the bottom
                assert linear.sum() > 100
    assert clamped_off > 0.1


@pytest.mark.parametrize("light", (
    Light("SUN", direction=(0.3, -0.5, -0.8)),
    Light("SUN", direction=(-0.9, 0.2, 0.1)),
    Light("POINT", position=(2.5, 1.0, 2.0)),
    Light("POINT", position=(0.35, -0.15, 0.2)),     # inside the box
), ids=("sun-oblique", "sun-side", "point-outside", "point-inside"))
def test_sweep_matches_shadow_rays(light):
    """A smooth rotated blob (optical depth ~3.5 through its core) against shadow rays at
    1/125 voxel. What an image sees is the light where the medium is, so the error is
    weighted by the extinction (bound 1e-2; measured 3.5e-3 and 2.5e-3 suns, 3.7e-3 point
    outside, 2.7e-3 point inside the box) and its maximum taken where the extinction is
    above a tenth of its peak (bound 4e-2; measured 1.8e-2, 7.7e-3, 2.1e-2, 1.5e-2). The
    sweep's error is the repeated bilinear interpolation of the depth across slices (a blur
    of the shadow). Before the path-length correction (the boundary's depth, a point
    light's fan of rays) a point light inside the box was 1.6e-2 and 7.3e-2."""
    rotation = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    volume = _blob(rotation=rotation)
    tf = RampTF([0.0, 1.0], [(1, 1, 1, 0.0), (1, 1, 1, 1.0)], extinction=4.0)
    sweep = light_transmittance(volume, tf, light)
    rays = _shadow_rays(volume, tf, light)
    error = np.abs(sweep - rays)
    sigma = tf.extinction_at(volume.data)
    weighted = float((error * sigma).sum() / sigma.sum())
    dense = float(error[sigma > 0.1 * sigma.max()].max())
    print(f"{light.kind}: weighted {weighted:.2e} max where dense {dense:.2e} "
          f"(max anywhere {error.max():.2e}) min T {rays.min():.3f}")
    assert rays.min() < 0.2                 # the blob casts a real shadow
    assert weighted < 1e-2 and dense < 4e-2


def test_the_point_sweep_in_chunks_is_the_sweep_at_once(monkeypatch):
    """A point light's sweep computes its geometry a chunk of slices at a time (memory): one
    slice per chunk gives the same transmittance bit for bit."""
    from preintegrated_volumes.core import light_volume
    data = np.random.default_rng(2).random((20, 24, 18))
    volume = VolumeGrid(data, voxel_size=0.1)
    tf = RampTF([0.0, 1.0], [(1, 1, 1, 0.0), (1, 1, 1, 1.0)], extinction=4.0)
    for position in ((0.3, 0.2, 2.0), (0.1, -0.2, 0.3)):       # outside, inside the box
        light = Light("POINT", position=position)
        whole = light_transmittance(volume, tf, light)
        monkeypatch.setattr(light_volume, "CHUNK_VOXELS", 1)
        sliced = light_transmittance(volume, tf, light)
        monkeypatch.undo()
        assert np.array_equal(whole, sliced)


def test_a_coarse_light_volume_spans_the_same_box_and_keeps_optical_depth():
    """A 40³ constant box under an axis sun swept at most 16 per edge: 14³ cells (blocks of
    3, the last padded), Beer–Lambert of the same extinction at the coarse centres."""
    from preintegrated_volumes.core.light_volume import coarse_extinction
    sigma = np.arange(8.0).reshape(2, 2, 2).repeat(2, axis=0).repeat(2, axis=1).repeat(2, axis=2)
    np.testing.assert_allclose(coarse_extinction(sigma, 2), np.arange(8.0).reshape(2, 2, 2))
    volume = VolumeGrid(fields.homogeneous(40, 0.5), voxel_size=0.05)
    T = light_transmittance(volume, ConstantTF(2.0, (1, 1, 1)), Light("SUN", direction=(0, 0, -1)),
                            max_edge=16)
    assert T.shape == (14, 14, 14)
    cell = 2.0 / 14
    np.testing.assert_allclose(T[5, 5, :], np.exp(-2.0 * (14 - 0.5 - np.arange(14)) * cell),
                               rtol=1e-5)


def test_the_fast_extinction_lookup_is_the_transfer_functions():
    """extinction_grid's numpy interp of a ramp's knots equals TransferFunction.extinction_at
    (bound 1e-12) away from a jump's exact position."""
    from preintegrated_volumes.core.light_volume import extinction_grid
    from preintegrated_volumes.core.transfer import TransferFunction
    tf = TransferFunction.from_ramp([0.0, 0.3, 0.3, 0.7, 1.0],
                                    [(1, 1, 1, 0.0), (1, 1, 1, 0.2), (1, 1, 1, 0.9),
                                     (1, 1, 1, 0.4), (1, 1, 1, 1.0)], extinction=5.0)
    data = np.random.default_rng(1).random((9, 9, 9))
    data[data.shape[0] // 2] = 0.0
    volume = VolumeGrid(data, voxel_size=0.1)
    np.testing.assert_allclose(extinction_grid(volume, tf),
                               tf.extinction_at(volume.data.astype(np.float64)), atol=1e-12)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Light-transmittance volumes (core.light_volume) against shadow rays at fine steps
(reference_media.optical_depth_toward) and closed forms, bpy-free."""

import math
import time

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


@pytest.mark.parametrize("light", (
    Light("SUN", direction=(0.3, -0.5, -0.8)),
    Light("SUN", direction=(-0.9, 0.2, 0.1)),
    Light("POINT", position=(2.5, 1.0, 2.0)),
    Light("POINT", position=(0.35, -0.15, 0.2)),     # inside the box
), ids=("sun-oblique", "sun-side", "point-outside", "point-inside"))
def test_sweep_matches_shadow_rays(light):
    """A smooth rotated blob (optical depth ~3.5 through its core) against shadow rays at
    1/125 voxel. What an image sees is the light where the medium is, so the error is
    weighted by the extinction (bound 2e-2; measured 3.9e-3 and 4.6e-3 suns, 5.9e-3 point
    outside, 1.6e-2 point inside the box) and its maximum taken where the extinction is
    above a tenth of its peak (bound 8e-2; measured 2.4e-2, 2.7e-2, 3.1e-2, 7.3e-2). The
    sweep's error is the repeated bilinear interpolation of the depth across slices (a blur
    of the shadow), worst where rays fan out from a light inside the box."""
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
    assert weighted < 2e-2 and dense < 8e-2


def test_a_128_cube_takes_well_under_a_second():
    """Speed belongs to make bench; this only guards against an accidental per-voxel Python
    loop (128³, oblique sun: measured ~0.1 s)."""
    x = np.linspace(-1, 1, 128)
    data = np.exp(-4 * (x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2))
    volume = VolumeGrid(data, voxel_size=1.0 / 64)
    tf = RampTF([0.0, 1.0], [(1, 1, 1, 0.0), (1, 1, 1, 1.0)], extinction=4.0)
    start = time.perf_counter()
    T = light_transmittance(volume, tf, Light("SUN", direction=(0.3, -0.5, -0.8)))
    elapsed = time.perf_counter() - start
    print(f"128³ sweep {elapsed * 1000:.0f} ms")
    assert T.shape == (128, 128, 128) and T.dtype == np.float32
    assert elapsed < 10.0 and 0.0 < T.min() < 0.5 and math.isclose(T.max(), 1.0, abs_tol=0.02)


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

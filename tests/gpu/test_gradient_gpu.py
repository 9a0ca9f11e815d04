# SPDX-License-Identifier: GPL-3.0-or-later
"""The shaders' gradient (gpu_shaders/gradient.glsl: central differences of the scalar
texture, no gradient texture) against the binding CPU definition, core.shading.gradient_grid
interpolated with trilinear_clamped, and a shaded render against the CPU reference where the
one-sided border differences decide the normals. Mesa llvmpipe without a GPU."""

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu


def _probe(gpu_run, data, box_size, uv):
    """The shader gradient of ``data[x, y, z]`` (an R32F texture) at texture coordinates
    ``uv`` (..., 3), object units per unit length."""
    from gpu_extras.batch import batch_for_shader
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.renderer.offscreen import render_to_array
    from preintegrated_volumes.renderer.textures import float_texture, volume_texture
    points = np.asarray(uv, dtype=np.float32).reshape(-1, 3)
    width = 64
    height = -(-len(points) // width)
    padded = np.zeros((height * width, 4), np.float32)
    padded[:len(points), :3] = points

    def job():
        texture = volume_texture(np.asarray(data, np.float32), format="R32F")
        probe_points = float_texture((width, height), padded, "RGBA32F", filtered=False)
        shader = gpu_shaders.gradient_probe_shader()
        quad = batch_for_shader(shader, "TRI_FAN",
                                {"position": [(-1, -1), (1, -1), (1, 1), (-1, 1)]})

        def draw(targets):
            with targets.transparent.bind():
                shader.bind()
                shader.uniform_sampler("volume_texture", texture)
                shader.uniform_sampler("probe_points", probe_points)
                shader.uniform_float("box_size", tuple(float(v) for v in box_size))
                quad.draw(shader)
        return render_to_array(width, height, draw)

    image = gpu_run(job)
    return image.reshape(-1, 4)[:len(points), :3].reshape(np.shape(uv))


def _cpu_gradient(data, box_size, uv):
    from preintegrated_volumes.core.shading import gradient_grid
    from preintegrated_volumes.core.volume import trilinear_clamped
    shape = np.asarray(data.shape, dtype=np.float64)
    grid = gradient_grid(data, np.asarray(box_size) / shape)
    return trilinear_clamped(grid, np.asarray(uv) * shape - 0.5)


def _probe_points(shape, rng, count=3000):
    """Random points over the box and half a box beyond it, plus every texel centre and the
    midpoints of the border intervals (where the one-sided differences act)."""
    shape = np.asarray(shape)
    uv = [rng.uniform(-0.5, 1.5, size=(count, 3))]
    centres = np.stack(np.meshgrid(*[(np.arange(n) + 0.5) / n for n in shape],
                                   indexing="ij"), axis=-1).reshape(-1, 3)
    uv.append(centres)
    for axis in range(3):
        for voxel in (0.5, shape[axis] - 1.5, 0.25, shape[axis] - 1.25):
            points = rng.uniform(0.0, 1.0, size=(50, 3))
            points[:, axis] = (voxel + 0.5) / shape[axis]
            uv.append(points)
    return np.concatenate(uv)


def test_shader_gradient_is_the_interpolated_central_differences(addon, gpu_run):
    """A random field on an anisotropic 7x5x4 box, so every voxel is a border voxel along
    some axis: interior central differences, one-sided border differences and the
    clamp-to-edge outer half voxel all equal the CPU gradient within 1% of the gradient's
    scale (room for GPUs that filter with 8-bit weights; llvmpipe filters float textures
    exactly: measured 7e-7). Plain clamped central differences at the border (no one-sided
    rule) are off by half the one-sided difference there (measured 0.5)."""
    rng = np.random.default_rng(3)
    data = rng.random((7, 5, 4)).astype(np.float32)
    box = np.array([1.4, 0.5, 1.2])
    uv = _probe_points(data.shape, rng)
    gpu = _probe(gpu_run, data, box, uv)
    cpu = _cpu_gradient(data, box, uv)
    scale = np.abs(cpu).max()
    error = np.abs(gpu - cpu).max() / scale
    assert error < 1e-2, error
    # at texel centres there is nothing to interpolate: float rounding only
    centres = slice(3000, 3000 + data.size)
    np.testing.assert_allclose(gpu[centres], cpu[centres], atol=1e-5 * scale)


def test_shader_gradient_of_thin_axes(addon, gpu_run):
    """An axis of one voxel has no gradient component; an axis of two has the one-sided
    difference at every point (both voxels are border voxels)."""
    rng = np.random.default_rng(4)
    data = rng.random((1, 2, 6)).astype(np.float32)
    box = np.array([0.3, 0.8, 1.5])
    uv = _probe_points(data.shape, rng, count=500)
    gpu = _probe(gpu_run, data, box, uv)
    cpu = _cpu_gradient(data, box, uv)
    assert not gpu[:, 0].any()
    np.testing.assert_allclose(gpu[:, 1], cpu[:, 1], atol=1e-2 * np.abs(cpu[:, 1]).max())
    np.testing.assert_allclose(gpu, cpu, atol=1e-2 * np.abs(cpu).max())


def test_shaded_oblique_ramp_matches_the_reference_at_the_box_faces(addon):
    """s rises along (1, 2, 3) through the whole box, so each face shows its border voxels,
    lit with a fixed light: the normals there come from the one-sided differences. The shaded
    render is within 2e-3 max abs of the CPU reference at 4 segments per voxel (measured
    1.2e-4; shading changes pixels by up to 0.5 here). Plain clamped central differences
    at the border tilt the border normals: 4.8e-2."""
    from preintegrated_volumes.core import metrics
    n = 12
    x, y, z = np.meshgrid(*[np.arange(n) / (n - 1)] * 3, indexing="ij")
    data = ((x + 2 * y + 3 * z) / 6.0).astype(np.float32)
    obj = rh.add_volume(data, voxel_size=1.0 / n,
                        ramp=([0.0, 1.0], [(1.0, 0.8, 0.5, 0.6), (0.4, 0.6, 1.0, 0.6)]),
                        extinction=2.0, shading=True, sampling_rate=4.0, diffuse=0.9,
                        ambient=0.1, specular=0.0)
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    bpy.context.collection.objects.link(light)
    light.rotation_euler = (0.5, -0.7, 0.0)
    obj.data.piv.light_source, obj.data.piv.light_object = "OBJECT", light
    obj.rotation_euler = (0.4, 0.3, 0.2)
    rh.place_camera((2.0, -2.5, 1.5), lens=50)
    pixels, camera = rh.render(40, 40)
    reference = rh.reference(obj, camera)
    assert metrics.max_abs(pixels, reference) < 2e-3

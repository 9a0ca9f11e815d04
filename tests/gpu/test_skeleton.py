# SPDX-License-Identifier: GPL-3.0-or-later
"""Extension skeleton: bpy-free core, registration round trip, the render engine's GPU path,
3D texture conventions, and the built extension installing into Blender."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import bpy

from addon_loader import REPO_ROOT
from extension_tools import run_blender_python
from render_helpers import ensure_camera, set_world_colour

PYTHON = sys.executable


def test_core_imports_without_bpy():
    """core/ must be importable by plain numpy code: bpy and gpu imports are blocked."""
    script = textwrap.dedent("""
        import sys, importlib, pkgutil
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in ('bpy', 'gpu', 'bmesh', 'mathutils'):
                    raise ImportError('blocked: ' + name)
        sys.meta_path.insert(0, Block())
        import core
        for info in pkgutil.iter_modules(core.__path__):
            importlib.import_module('core.' + info.name)
        assert 'bpy' not in sys.modules
        print('ok', len(list(pkgutil.iter_modules(core.__path__))))
    """)
    done = subprocess.run([PYTHON, "-c", script], cwd=REPO_ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ok")


def _our_classes():
    return [cls for base in (bpy.types.RenderEngine, bpy.types.Operator, bpy.types.Panel,
                             bpy.types.PropertyGroup, bpy.types.UIList, bpy.types.Menu)
            for cls in base.__subclasses__()
            if cls.__module__.startswith("preintegrated_volumes") and cls.is_registered]


def test_register_unregister_register_leaves_nothing_behind(empty_blend):
    from addon_loader import load_addon
    addon = load_addon()
    handlers_before = {name: len(getattr(bpy.app.handlers, name))
                       for name in dir(bpy.app.handlers) if not name.startswith("_")
                       and isinstance(getattr(bpy.app.handlers, name), list)}
    addon.register()
    assert "PIV_RENDER" in _engine_ids()
    registered = {cls.__name__ for cls in _our_classes()}
    assert "PIV_RENDER" in registered
    addon.unregister()
    assert "PIV_RENDER" not in _engine_ids()
    assert _our_classes() == []
    addon.register()
    assert {cls.__name__ for cls in _our_classes()} == registered
    addon.unregister()
    assert _our_classes() == []
    handlers_after = {name: len(getattr(bpy.app.handlers, name)) for name in handlers_before}
    assert handlers_after == handlers_before


def _engine_ids():
    """Registered render engines (the RNA enum is dynamic: probe by assignment)."""
    render = bpy.context.scene.render
    saved = render.engine
    ids = set()
    for engine in bpy.types.RenderEngine.__subclasses__():
        idname = getattr(engine, "bl_idname", None)
        try:
            render.engine = idname
            ids.add(idname)
        except (TypeError, ValueError):
            pass
    render.engine = saved
    return ids


def _render(scene):
    from preintegrated_volumes.renderer.engine import LastRender
    ensure_camera(scene)
    LastRender.pixels = None
    scene.render.engine = "PIV_RENDER"
    bpy.ops.render.render()
    assert LastRender.pixels is not None, "PIV_RENDER.render() did not run"
    return LastRender.pixels


@pytest.mark.gpu
def test_engine_renders_world_colour_exactly(addon):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 32
    scene.render.resolution_percentage = 50
    set_world_colour(scene, (0.25, 0.5, 0.125))
    scene.render.film_transparent = False
    pixels = _render(scene)
    assert pixels.shape == (16, 32, 4)  # resolution percentage respected
    np.testing.assert_array_equal(pixels, np.broadcast_to([0.25, 0.5, 0.125, 1.0], pixels.shape))

    scene.render.film_transparent = True
    np.testing.assert_array_equal(_render(scene), 0.0)


@pytest.mark.gpu
def test_engine_writes_combined_pass_to_file(addon, tmp_path):
    """The pixels reach Blender's own output path (Combined pass -> EXR on disk)."""
    import OpenEXR
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 8, 4
    scene.render.resolution_percentage = 100
    set_world_colour(scene, (0.5, 0.25, 1.0))
    scene.render.engine = "PIV_RENDER"
    ensure_camera(scene)
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.filepath = str(tmp_path / "frame.exr")
    bpy.ops.render.render(write_still=True)
    with OpenEXR.File(str(tmp_path / "frame.exr")) as exr:
        rgba = exr.channels()["RGBA"].pixels
    assert rgba.shape == (4, 8, 4)
    np.testing.assert_allclose(rgba, np.broadcast_to([0.5, 0.25, 1.0, 1.0], rgba.shape), atol=1e-6)


@pytest.mark.gpu
def test_3d_r16f_texture_upload_and_linear_sampling(addon, gpu_run):
    """Pins the conventions the renderer relies on: an array [x, y, z] uploaded as it is and
    sampled at data coordinates (u along x) through volume_axes.glsl, texel centres at
    (i + 0.5)/n, hardware trilinear filtering between voxel centres."""
    from gpu_extras.batch import batch_for_shader
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.renderer.offscreen import render_to_array
    from preintegrated_volumes.renderer.textures import volume_texture

    nx, ny, nz = 4, 3, 2
    x, y, z = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    data = (0.1 * x + 0.01 * y + 0.3 * z).astype(np.float32)  # distinct per axis
    width, height = 2 * nx, 2 * ny  # two target pixels per voxel: centres and midpoints

    def job():
        texture = volume_texture(data, format="R16F")
        shader = gpu_shaders.slice_preview_shader()
        quad = batch_for_shader(shader, "TRI_FAN",
                                {"position": [(-1, -1), (1, -1), (1, 1), (-1, 1)]})
        images = []
        for depth in (0.25, 0.75, 0.5):  # slice centres of z = 0 and 1, and halfway
            def draw(targets, depth=depth):
                with targets.transparent.bind():
                    shader.bind()
                    shader.uniform_sampler("volume_texture", texture)
                    shader.uniform_float("slice_depth", depth)
                    quad.draw(shader)
            images.append(render_to_array(width, height, draw))
        return images

    images = gpu_run(job)
    # Pixel (px, py) has uv = ((px+0.5)/w, (py+0.5)/h); voxel coordinate = uv*n - 0.5.
    px = np.arange(width)
    py = np.arange(height)
    vx = np.clip((px + 0.5) / width * nx - 0.5, 0, nx - 1)
    vy = np.clip((py + 0.5) / height * ny - 0.5, 0, ny - 1)
    for image, vz in zip(images, (0.0, 1.0, 0.5)):
        expected = 0.1 * vx[None, :] + 0.01 * vy[:, None] + 0.3 * vz  # (row=y, col=x)
        # R16F holds ~3 significant digits; linear filtering adds 8-bit-weight rounding.
        np.testing.assert_allclose(image[..., 0], expected, atol=2e-3)
        np.testing.assert_allclose(image[..., 1], ((px + 0.5) / width)[None, :].repeat(height, 0),
                                   atol=1e-6)
        np.testing.assert_allclose(image[..., 3], 1.0)


@pytest.mark.slow
def test_extension_builds_validates_installs_and_enables(built_extension, tmp_path):
    import zipfile
    names = zipfile.ZipFile(built_extension).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert not [n for n in names if n.startswith(("tests/", ".ci/", "bench/", "tools/"))]

    script = textwrap.dedent(f"""
        import bpy, sys
        result = bpy.ops.extensions.package_install_files(
            filepath={str(built_extension)!r}, repo="user_default", enable_on_install=True)
        assert result == {{"FINISHED"}}, result
        name = "bl_ext.user_default.preintegrated_volumes"
        assert name in bpy.context.preferences.addons, list(bpy.context.preferences.addons.keys())
        engines = [c for c in bpy.types.RenderEngine.__subclasses__() if c.is_registered]
        ours = [c for c in engines if c.__module__.startswith(name)]
        assert [c.bl_idname for c in ours] == ["PIV_RENDER"], [(c.__module__, c.bl_idname) for c in engines]
        import OpenEXR, colour  # the bundled wheels are importable
        print("installed", ours[0].__module__)
    """)
    done = run_blender_python(script, tmp_path / "user")
    assert "installed bl_ext.user_default.preintegrated_volumes" in done.stdout

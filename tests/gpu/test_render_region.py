# SPDX-License-Identifier: GPL-3.0-or-later
"""Render Region (Ctrl-B, a farm manager's region render) and engine failures: the region
is that region of the full frame, with and without Crop to Render Region, and any exception
inside PIV_RENDER fails the render loudly (``bpy.ops.render.render`` raises, ``blender -b``
exits with status 1) instead of writing a black frame."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import bpy

import render_helpers as rh
from addon_loader import REPO_ROOT

pytestmark = pytest.mark.gpu

WIDTH, HEIGHT = 40, 30
# Not symmetric, not on a multiple of anything: x 0.2..0.7, y 0.3..0.9 of the frame.
BORDER = (0.2, 0.7, 0.3, 0.9)


def _scene():
    """A smooth volume (ramp with colour and opacity) and an opaque plane, in perspective,
    both crossing the region's edges."""
    x, y, z = np.meshgrid(*(np.linspace(-1, 1, 12),) * 3, indexing="ij")
    field = np.exp(-2.0 * (x * x + 1.5 * y * y + 0.7 * z * z))
    rh.add_volume(field.astype(np.float32), voxel_size=0.2,
                  ramp=([0.0, 0.4, 1.0], [(0, 0, 0, 0), (0.2, 0.5, 1.0, 0.4),
                                          (1.0, 0.6, 0.2, 1.0)]), extinction=3.0)
    bpy.ops.mesh.primitive_plane_add(size=1.2, location=(1.1, 0.8, -0.5), rotation=(1.4, 0.0, 0.3))
    rh.place_camera((1.2, -7.0, 1.5), lens=40)


def _render_exr(path):
    scene = bpy.context.scene
    scene.render.engine = "PIV_RENDER"
    scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    settings = scene.render.image_settings
    settings.file_format, settings.color_depth, settings.color_mode = "OPEN_EXR", "32", "RGBA"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    from preintegrated_volumes.core.exr import read_rgba_exr
    return read_rgba_exr(path)[::-1]   # row 0 at the bottom, as LastRender


def _region():
    """Blender's pixel rectangle of the border: ``int(border * size)`` (float32 maths)."""
    x0, x1, y0, y1 = (int(np.float32(b) * np.float32(n)) for b, n in
                      zip(BORDER, (WIDTH, WIDTH, HEIGHT, HEIGHT)))
    return x0, x1, y0, y1


@pytest.mark.parametrize("crop", [False, True], ids=["full_frame", "cropped"])
def test_render_region_is_that_region_of_the_full_frame(addon, tmp_path, crop):
    from preintegrated_volumes.renderer.engine import LastRender
    _scene()
    full = _render_exr(tmp_path / "full.exr")
    assert full.shape == (HEIGHT, WIDTH, 4)
    render = bpy.context.scene.render
    render.use_border, render.use_crop_to_border = True, crop
    render.border_min_x, render.border_max_x, render.border_min_y, render.border_max_y = BORDER
    region = _render_exr(tmp_path / "region.exr")
    x0, x1, y0, y1 = _region()
    expected = full[y0:y1, x0:x1]
    # the region shows the volume, the plane and the empty film around them
    assert expected[..., 3].max() > 0.5 and (expected[..., 3] == 0).any()
    np.testing.assert_allclose(LastRender.pixels, expected, atol=1e-6)
    if crop:
        assert region.shape == expected.shape
        np.testing.assert_allclose(region, expected, atol=1e-6)
    else:
        assert region.shape == full.shape
        np.testing.assert_allclose(region[y0:y1, x0:x1], expected, atol=1e-6)
        outside = np.ones((HEIGHT, WIDTH), bool)
        outside[y0:y1, x0:x1] = False
        assert np.all(region[outside] == 0.0)


def _break_drawing(monkeypatch, where):
    from preintegrated_volumes.renderer import engine, scene_draw

    def fails(*_args, **_kwargs):
        raise ZeroDivisionError("forced failure inside the engine")

    if where == "draw":
        monkeypatch.setattr(scene_draw, "draw_for_render", fails)
    else:   # the frame drawn, then the result cannot take it (the old Render Region bug)
        real = engine.render_to_array
        monkeypatch.setattr(engine, "render_to_array",
                            lambda *a, **k: np.concatenate([real(*a, **k)] * 2, axis=0))


@pytest.mark.parametrize("where", ["draw", "result"])
def test_an_exception_inside_the_engine_fails_the_render(addon, tmp_path, monkeypatch, where):
    _scene()
    _break_drawing(monkeypatch, where)
    frame = tmp_path / "frame.exr"
    with pytest.raises(RuntimeError) as info:
        _render_exr(frame)
    assert "Pre-Integrated Volumes" in str(info.value)
    if where == "draw":
        assert "forced failure inside the engine" in str(info.value)
    assert not frame.exists()


SCRIPT = textwrap.dedent("""
    import sys
    sys.path[:0] = [TOOLS]
    import bpy, numpy as np
    from addon_loader import load_addon
    load_addon().register()
    import render_helpers as rh
    from preintegrated_volumes.renderer import engine, scene_draw
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    rh.add_volume(np.full((4, 4, 4), 0.5, np.float32), ramp=rh.linear_ramp())
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=4.0)
    scene = bpy.context.scene
    rh.png_output(scene, 16, FRAMES)
    scene.frame_start, scene.frame_end = 1, 2
    engine.exits_on_render_error = lambda: True   # what the blender program does with -b

    def fails(*_args, **_kwargs):
        raise ZeroDivisionError("forced failure inside the engine")

    scene_draw.draw_for_render = fails
    try:
        bpy.ops.render.render(animation=True)      # blender -b scene.blend -a
    except RuntimeError:
        pass   # the blender program has no script to raise to: only the exit status tells
    print("rendered")
""")


@pytest.mark.slow
def test_an_engine_exception_exits_blender_b_with_status_1(tmp_path):
    frames = tmp_path / "frame_####"
    script = (SCRIPT.replace("TOOLS", repr(str(REPO_ROOT / "tools")))
              .replace("FRAMES", repr(str(frames))))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ,
                                                BLENDER_USER_RESOURCES=str(tmp_path / "u")))
    output = done.stdout + done.stderr
    assert done.returncode == 1, output[-3000:]
    assert "forced failure inside the engine" in output and "rendered" not in done.stdout
    assert not list(tmp_path.glob("frame_*"))

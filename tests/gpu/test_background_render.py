# SPDX-License-Identifier: GPL-3.0-or-later
"""Farm-style rendering: the installed extension renders a saved .blend in a fresh
background process, the way `blender -b scene.blend -f 1` does (this machine has the bpy
module, not the blender binary; the code path after start-up is the same)."""

import textwrap

import numpy as np
import pytest
import bpy

from extension_tools import RENDER_HELPERS, run_blender_python

pytestmark = [pytest.mark.slow, pytest.mark.gpu]


def test_saved_blend_renders_in_a_fresh_background_process(built_extension, tmp_path):
    user = tmp_path / "user"
    blend = tmp_path / "scene.blend"
    frame = tmp_path / "frame_0001.png"
    make_scene = textwrap.dedent(f"""
        import bpy, numpy as np
        bpy.ops.extensions.package_install_files(filepath={str(built_extension)!r},
                                                 repo="user_default", enable_on_install=True)
        from bl_ext.user_default.preintegrated_volumes import api
        for obj in list(bpy.data.objects):   # factory settings would disable the extension
            bpy.data.objects.remove(obj)
        bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})   # saved first: VDB goes beside it
        scene = bpy.context.scene
        obj = api.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25)
        api.set_ramp(obj, [0.0, 1.0], [(1.0, 0.5, 0.25, 1.0)] * 2, extinction=0.5)
        rh.place_camera((0.0, 0.0, 5.0), ortho_scale=3.0)
        rh.png_output(scene, 32, "//frame_####")
        bpy.ops.wm.save_mainfile()
        assert obj.data.filepath.startswith("//"), obj.data.filepath   # relative path kept
        print("saved")
    """)
    run_blender_python(RENDER_HELPERS + make_scene, user)

    render_frame = textwrap.dedent(f"""
        import bpy
        name = "bl_ext.user_default.preintegrated_volumes"
        if name not in bpy.context.preferences.addons:
            # A farm passes `--addons bl_ext.user_default.preintegrated_volumes` (or saves
            # preferences with the extension enabled); the bpy module does the same here.
            bpy.ops.preferences.addon_enable(module=name)
        bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
        scene = bpy.context.scene
        assert scene.render.engine == "PIV_RENDER", scene.render.engine
        scene.frame_start = scene.frame_end = 1
        bpy.ops.render.render(animation=True)   # what `blender -b scene.blend -f 1` runs
        print("rendered")
    """)
    done = run_blender_python(render_frame, user)
    assert "rendered" in done.stdout and frame.exists(), done.stdout[-2000:]

    image = bpy.data.images.load(str(frame))
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(32, 32, 4)
    bpy.data.images.remove(image)
    alpha = 1 - np.exp(-0.5 * 2.0)
    assert pixels[16, 16, 3] == pytest.approx(alpha, abs=2 / 255)
    assert pixels[0, 0, 3] == 0.0

# SPDX-License-Identifier: GPL-3.0-or-later
"""What a TD does, in fresh processes with the installed extension: save a scene, reopen it,
copy the project folder to another place with a fresh user directory and render there; a
missing file fails the render with a non-zero exit; the README's scripts run as copied;
Blender Asset Tracer (Flamenco's packer) on the saved scene."""

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import bpy

from addon_loader import REPO_ROOT
from extension_tools import RENDER_HELPERS, run_blender_python

pytestmark = [pytest.mark.slow, pytest.mark.gpu]

CACHE = Path(__file__).parents[1] / "data" / "mantaflow_fire_r40" / "data"
ENABLE = ('import bpy\n'
          'bpy.ops.preferences.addon_enable(module="bl_ext.user_default.preintegrated_volumes")\n')


def _install(built_extension, user):
    run_blender_python(textwrap.dedent(f"""
        import bpy
        bpy.ops.extensions.package_install_files(filepath={str(built_extension)!r},
                                                 repo="user_default", enable_on_install=True)
    """), user)


def _run(script, user, cwd=None):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    return subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def _png(path):
    image = bpy.data.images.load(str(path))
    pixels = np.array(image.pixels[:], np.float32).reshape(image.size[1], image.size[0], 4)
    bpy.data.images.remove(image)
    return pixels


MAKE_SCENE = ENABLE + RENDER_HELPERS + textwrap.dedent("""
    import numpy as np
    from bl_ext.user_default.preintegrated_volumes import api
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    scene = bpy.context.scene
    # Unsaved session: the generated VDB goes to a temporary folder first.
    fog = api.add_volume(np.full((8, 8, 8), 0.5, np.float32), name="Fog", voxel_size=0.25)
    fog.location = (-1.5, 0.0, 0.0)
    api.set_ramp(fog, [0.0, 1.0], [(1.0, 0.5, 0.25, 1.0)] * 2, extinction=0.5)
    assert bpy.ops.piv.import_volume(filepath=CACHE_FILE) == {"FINISHED"}
    smoke = bpy.context.view_layer.objects.active
    smoke.location = (0.0, -1.4, -2.4)
    smoke.data.piv.extinction = 8.0
    bpy.ops.piv.table_bake()
    rh.place_camera((0.0, 0.0, 8.0), ortho_scale=6.0)
    rh.png_output(scene, 48, "//frames/frame_####")
    scene.frame_start, scene.frame_end = 1, 16
    bpy.ops.wm.save_as_mainfile(filepath=BLEND)
    assert fog.data.filepath.startswith("//piv_volumes/"), fog.data.filepath
    assert smoke.data.filepath.startswith("//cache/"), smoke.data.filepath
    table = bpy.data.images["PIV Table " + smoke.data.name]
    print("TABLE", float(np.array(table.pixels[:]).sum()))
""")

RENDER = ENABLE + textwrap.dedent("""
    bpy.ops.wm.open_mainfile(filepath=BLEND)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = FRAMES
    import numpy as np
    table = bpy.data.images["PIV Table fluid_data"]
    print("TABLE", float(np.array(table.pixels[:]).sum()))
    if EXIT_AS_PROGRAM:   # what the blender program does in background mode
        from bl_ext.user_default.preintegrated_volumes.renderer import engine
        engine.exits_on_render_error = lambda: True
    bpy.ops.render.render(animation=True)   # blender -b scene.blend -a
    print("rendered")
""")


def _render_script(blend, frames, exit_like_blender=False):
    return (RENDER.replace("BLEND", repr(str(blend))).replace("FRAMES", repr(frames))
            .replace("EXIT_AS_PROGRAM", repr(exit_like_blender)))


def test_project_copied_to_a_farm_renders_everything_or_fails_loudly(built_extension, tmp_path):
    project = tmp_path / "project"
    (project / "cache").mkdir(parents=True)
    for path in CACHE.glob("fluid_data_*.vdb"):
        shutil.copy(path, project / "cache")
    made = run_blender_python(
        MAKE_SCENE.replace("CACHE_FILE", repr(str(project / "cache" / "fluid_data_0001.vdb")))
        .replace("BLEND", repr(str(project / "scene.blend"))), _fresh_user(tmp_path, "artist",
                                                                            built_extension))
    table_sum = re.search(r"TABLE (\S+)", made.stdout).group(1)
    assert list((project / "piv_volumes").glob("Fog_*.vdb"))

    # The farm: another folder, another user directory; the original is gone.
    farm = tmp_path / "farm" / "shot"
    shutil.copytree(project, farm)
    shutil.rmtree(project)
    worker = _fresh_user(tmp_path, "worker", built_extension)
    done = run_blender_python(_render_script(farm / "scene.blend", (1, 16)), worker)
    assert re.search(r"TABLE (\S+)", done.stdout).group(1) == table_sum   # packed Image kept
    first, last = (_png(farm / "frames" / f"frame_{n:04d}.png") for n in (1, 16))
    fog_pixel = (24, 12)   # world (-1.5, 0) at 8 px per unit
    for frame in (first, last):
        assert frame[fog_pixel][3] == pytest.approx(1 - np.exp(-0.5 * 2.0), abs=2 / 255)
    smoke_first = (first[:, 24:][..., 3] > 2 / 255).sum()
    smoke_last = (last[:, 24:][..., 3] > 2 / 255).sum()
    assert 0 < smoke_first < smoke_last, (smoke_first, smoke_last)

    # A frame file that did not travel: no frame is written and the process fails.
    os.remove(farm / "cache" / "fluid_data_0003.vdb")
    shutil.rmtree(farm / "frames")
    for exit_like_blender in (True, False):
        failed = _run(_render_script(farm / "scene.blend", (2, 4), exit_like_blender), worker)
        assert failed.returncode != 0, failed.stdout[-2000:]
        if exit_like_blender:
            assert failed.returncode == 1
        output = failed.stdout + failed.stderr
        assert "fluid_data_0003.vdb" in output and "fluid_data" in output
        assert (farm / "frames" / "frame_0002.png").exists()
        assert not (farm / "frames" / "frame_0003.png").exists()
        assert not (farm / "frames" / "frame_0004.png").exists()


def _fresh_user(tmp_path, name, built_extension):
    user = tmp_path / f"user_{name}"
    _install(built_extension, user)
    return user


def test_readme_scripts_run_as_copied(built_extension, tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", (REPO_ROOT / "README.md").read_text(), re.S)
    assert len(blocks) >= 3
    user = _fresh_user(tmp_path, "readme", built_extension)
    for block in blocks:
        done = _run(block, user, cwd=tmp_path)
        assert done.returncode == 0, block + done.stdout[-2000:] + done.stderr[-2000:]
    frame = _png(tmp_path / "frame.png")
    assert frame[32, 32, 3] > 0.05


def test_asset_tracer_lists_what_the_render_needs(tmp_path, addon):
    """BAT (what Flamenco packs with) finds the generated VDB and the imported files with
    paths relative to the project; of a sequence it lists only the first file, the
    limitation the README names, and a packed job then fails frame 2 loudly."""
    from preintegrated_volumes import api
    project = tmp_path / "project"
    (project / "cache").mkdir(parents=True)
    for path in CACHE.glob("fluid_data_*.vdb"):
        shutil.copy(path, project / "cache")
    bpy.ops.wm.save_as_mainfile(filepath=str(project / "scene.blend"))
    fog = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    assert bpy.ops.piv.import_volume(filepath=str(project / "cache" / "fluid_data_0001.vdb")) \
        == {"FINISHED"}
    bpy.ops.wm.save_mainfile()
    bat = Path(sys.executable).with_name("bat")
    listed = subprocess.run([str(bat), "--", "list", "--flat", str(project / "scene.blend")],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr[-2000:]
    lines = {line.strip() for line in listed.stdout.splitlines()}
    assert "piv_volumes/" + os.path.basename(fog.data.filepath) in lines
    assert "cache/fluid_data_0001.vdb" in lines
    assert "cache/fluid_data_0002.vdb" not in lines   # BAT 2.2.1: sequences not expanded
    packed = subprocess.run([str(bat), "--", "pack", str(project / "scene.blend"),
                             str(tmp_path / "pack")], capture_output=True, text=True,
                            timeout=120, cwd=tmp_path)
    assert packed.returncode == 0, packed.stderr[-2000:]
    assert (tmp_path / "pack" / "piv_volumes" / os.path.basename(fog.data.filepath)).exists()
    assert not (tmp_path / "pack" / "cache" / "fluid_data_0002.vdb").exists()
    # ... and of the extension's own baked effects: BAT copies frame 1 of 3
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 3
    torch = api.add_effect("fire.torch", resolution=12)
    api.bake_effect(torch)
    bpy.ops.wm.save_mainfile()
    listed = subprocess.run([str(bat), "--", "list", "--flat", str(project / "scene.blend")],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    lines = {line.strip() for line in listed.stdout.splitlines()}
    first = "piv_volumes/" + os.path.basename(torch.data.filepath)
    assert first in lines and first.replace("_0001.vdb", "_0002.vdb") not in lines


EFFECT_SCENE = ENABLE + RENDER_HELPERS + textwrap.dedent("""
    from bl_ext.user_default.preintegrated_volumes import api
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    scene = bpy.context.scene
    bpy.ops.wm.save_as_mainfile(filepath=BLEND)
    scene.frame_start, scene.frame_end = 1, 3
    fire = api.add_effect("fire.torch", resolution="low")
    fire.location = (-1.2, 0.0, 0.0)
    api.bake_effect(fire)
    steam = api.add_effect("smoke.steam", resolution="low")      # lit: scattering
    steam.location = (1.2, 0.0, 0.0)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 6.0
    scene.collection.objects.link(sun)
    scene.piv_overlap = "FAST"
    rh.place_camera((0.0, -6.0, 0.5), target=(0.0, 0.0, 0.0), lens=50.0)
    rh.png_output(scene, 32, "//frames/frame_####")
    bpy.ops.wm.save_mainfile()
    print("FILE", fire.data.filepath)
""")


def test_a_baked_effect_renders_its_motion_on_a_farm(built_extension, tmp_path):
    """The artist adds a torch effect, bakes it over frames 1-3, adds lit steam and a sun,
    and saves; the project folder is copied to a farm with a fresh user directory, where
    `blender -b scene.blend -a` (its Python equivalent) renders three frames: the torch moves
    (its baked sequence travelled beside the .blend) and the steam is lit (its scattering
    settings and the scene's overlap mode survived the file)."""
    project = tmp_path / "project"
    project.mkdir()
    made = run_blender_python(EFFECT_SCENE.replace("BLEND", repr(str(project / "scene.blend"))),
                              _fresh_user(tmp_path, "artist", built_extension))
    assert re.search(r"FILE //piv_volumes/\S+_0001\.vdb", made.stdout), made.stdout[-1500:]
    farm = tmp_path / "farm" / "shot"
    shutil.copytree(project, farm)
    shutil.rmtree(project)
    run_blender_python(_render_script(farm / "scene.blend", (1, 3)).replace(
        'table = bpy.data.images["PIV Table fluid_data"]\n', "").replace(
        'print("TABLE", float(np.array(table.pixels[:]).sum()))\n', ""),
        _fresh_user(tmp_path, "worker", built_extension))
    frames = [_png(farm / "frames" / f"frame_{n:04d}.png") for n in (1, 2, 3)]
    torch, steam = (slice(0, 16), slice(16, 32))            # left and right of the frame
    assert all(frame[:, torch, :3].max() > 0.05 for frame in frames)
    assert np.abs(frames[0][:, torch] - frames[2][:, torch]).max() > 2 / 255
    # the steam kept its scattering and is lit by the saved sun on the farm
    assert all(frame[:, steam, :3].max() > 0.05 for frame in frames)


PACK_SCENE = ENABLE + RENDER_HELPERS + textwrap.dedent("""
    import numpy as np
    from bl_ext.user_default.preintegrated_volumes import api
    from bl_ext.user_default.preintegrated_volumes.blender.vdb import write_vdb
    domain = rh.fluid_domain(CACHE_DIR, frames=(1, 3), remove_lights=True)
    domain.location = (0.0, 0.0, -1.4)
    # factory settings turned the extension off again
    bpy.ops.preferences.addon_enable(module="bl_ext.user_default.preintegrated_volumes")
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    for obj in [o for o in bpy.data.objects if o.type == "MESH" and o is not domain]:
        bpy.data.objects.remove(obj)
    scene = bpy.context.scene
    bpy.ops.wm.save_as_mainfile(filepath=BLEND)
    scene.frame_start, scene.frame_end = 1, 3
    torch = api.add_effect("fire.torch", resolution="low")
    torch.location = (-1.2, 0.0, 0.6)
    api.bake_effect(torch, 1, 3)
    # The artist's own simulation, outside the project, linked by an absolute path.
    x = np.linspace(-1.0, 1.0, 12)
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    for n in (1, 2, 3):
        write_vdb((r < 0.3 + 0.2 * n).astype(np.float32), f"{SIMS}/my_sim_{n:04d}.vdb", 1 / 6)
    assert bpy.ops.piv.import_volume(filepath=f"{SIMS}/my_sim_0001.vdb") == {"FINISHED"}
    sim = bpy.context.view_layer.objects.active
    sim.location, sim.data.piv.extinction = (1.2, 0.0, 0.6), 4.0
    sim.data.filepath = f"{SIMS}/my_sim_0001.vdb"
    rh.place_camera((0.0, -7.0, 0.0), target=(0.0, 0.0, 0.0), lens=40.0)
    rh.png_output(scene, 40, "//frames/frame_####")
    bpy.ops.wm.save_mainfile()
    bpy.ops.render.render(animation=True)        # what the artist sees
    packed = api.pack_for_farm(PACK_DIR)
    print("PACKED", len(packed["files"]), packed["missing"], packed["warnings"])
""")


def test_a_packed_folder_renders_every_frame_on_a_farm(built_extension, tmp_path):
    """The artist packs a scene with a baked torch (3 frames), a sequence from outside the
    project and a Mantaflow domain (api.pack_for_farm); the project and the outside files
    are gone; a worker with a fresh user folder renders the packed .blend (`blender -b -a`):
    every frame, and each the same as the artist's."""
    project, sims, pack = tmp_path / "project", tmp_path / "sims", tmp_path / "pack"
    shutil.copytree(CACHE.parent, project / "cache")
    sims.mkdir()
    made = run_blender_python(
        PACK_SCENE.replace("CACHE_DIR", repr(str(project / "cache")))
        .replace("BLEND", repr(str(project / "scene.blend"))).replace("SIMS", repr(str(sims)))
        .replace("PACK_DIR", repr(str(pack))), _fresh_user(tmp_path, "artist", built_extension))
    assert "PACKED" in made.stdout and " [] " in made.stdout, made.stdout[-2000:]
    artist = [_png(project / "frames" / f"frame_{n:04d}.png") for n in (1, 2, 3)]
    shutil.rmtree(project)
    shutil.rmtree(sims)
    run_blender_python(_render_script(pack / "scene.blend", (1, 3)).replace(
        'table = bpy.data.images["PIV Table fluid_data"]\n', "").replace(
        'print("TABLE", float(np.array(table.pixels[:]).sum()))\n', ""),
        _fresh_user(tmp_path, "worker", built_extension))
    farm = [_png(pack / "frames" / f"frame_{n:04d}.png") for n in (1, 2, 3)]
    for mine, theirs in zip(artist, farm):
        assert np.abs(mine - theirs).max() <= 1.5 / 255
    left, right, middle = slice(0, 14), slice(26, 40), slice(14, 26)
    for region in (left, right):            # the torch and the sequence move
        assert np.abs(farm[0][:, region] - farm[2][:, region]).max() > 2 / 255
    assert all(frame[:, middle, 3].max() > 0.05 for frame in farm)    # the smoke is there

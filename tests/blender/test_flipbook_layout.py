# SPDX-License-Identifier: GPL-3.0-or-later
"""What a flipbook's files hold and where they go: only the effect in the tiles (meshes,
other volumes hidden, then shown again), power-of-two sheets, gutters that repeat the tile's
border, the colour sheet through the scene's view transform (what F12 shows), straight alpha
with what it loses, the default path beside the .blend and a refusal when there is none,
no file replaced without asking, and a sidecar an engine importer can read alone."""

import json
import os

import numpy as np
import pytest
import bpy

import render_helpers as rh
from test_flipbook_passes import read_image, tile

pytestmark = pytest.mark.gpu


def _mesh_in_front():
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(0.0, -2.0, 0.0))
    return bpy.context.active_object


def test_only_the_effect_fills_power_of_two_tiles_with_a_repeated_border(addon, user_presets,
                                                                        tmp_path):
    """Five frames of the energy orb with a cube in front of it and a fog box beside it: a
    2 x 4 sheet of 16-px tiles (the last three empty), each tile's inner 12 px the render of
    the orb alone (to 1e-6), its 2-px gutter the inner border repeated; the cube and the fog
    box are shown again after, the scene's engine and size are back (before: only other
    volumes were hidden, so the cube covered the effect)."""
    from preintegrated_volumes import api
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.render.resolution_x, scene.render.resolution_y = 200, 100
    orb = api.add_effect("magic.energy_orb", resolution="low")
    cube = _mesh_in_front()
    fog = api.add_volume(np.full((8, 8, 8), 0.5, np.float32), name="Fog", voxel_size=0.2)
    fog.location = (0.3, -1.0, 0.0)
    rh.place_camera((0.0, -4.0, 0.0), ortho_scale=2.4)
    sidecar = api.render_flipbook(orb, frames=[1, 3, 5, 7, 9], tile=16, padding=2,
                                  file_format="OPEN_EXR", filepath=str(tmp_path / "orb.exr"))
    assert (sidecar["rows"], sidecar["columns"], sidecar["empty_tiles"]) == (2, 4, 3)
    assert (sidecar["sheet_width"], sidecar["sheet_height"], sidecar["padding"]) == (64, 32, 2)
    assert not cube.hide_render and not fog.hide_render and not orb.data.piv.effect_live
    assert scene.render.engine == "CYCLES"
    assert (scene.render.resolution_x, scene.render.resolution_y) == (200, 100)
    sheet = read_image(tmp_path / "orb.exr")
    assert sheet.shape == (32, 64, 4)
    cube.hide_render = fog.hide_render = True
    orb.data.piv.effect_live = True
    for index, frame in enumerate([1, 3, 5, 7, 9]):
        scene.frame_set(frame)
        alone = rh.render(12, 12)[0]
        found = tile(sheet, sidecar, index)
        np.testing.assert_allclose(found[2:14, 2:14], alone, atol=1e-6)
        np.testing.assert_array_equal(found[:2, 2:14], np.repeat(alone[:1], 2, axis=0))
        np.testing.assert_array_equal(found[2:14, 14:], np.repeat(alone[:, -1:], 2, axis=1))
    assert np.all(tile(sheet, sidecar, 7) == 0.0)            # an empty tile
    assert alone[..., :3].max() > 0.05                        # the orb glows


def test_the_default_path_is_beside_the_blend_and_nothing_is_replaced_unasked(
        addon, user_presets, tmp_path):
    """Unsaved and no path: refused, nothing written. Saved: //<effect>_flipbook.png beside
    the .blend; a second flipbook there is refused naming the file (the first untouched)
    until overwrite=True."""
    from preintegrated_volumes import api
    orb = api.add_effect("magic.energy_orb", resolution="low")
    rh.place_camera((0.0, -4.0, 0.0), ortho_scale=2.4)
    with pytest.raises(ValueError, match="not saved"):
        api.render_flipbook(orb, frames=[1, 2], tile=16)
    blend = tmp_path / "fx.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    sidecar = api.render_flipbook(orb, frames=[1, 2], tile=16, passes=("colour", "motion"))
    stem = bpy.path.clean_name(orb.name)                 # "Energy_Orb"
    expected = tmp_path / f"{stem}_flipbook.png"
    assert expected.exists() and (tmp_path / f"{stem}_flipbook_motion.png").exists()
    assert sidecar["image"] == expected.name
    assert json.loads((tmp_path / f"{expected.name}.json").read_text()) == sidecar
    stamp = expected.stat().st_mtime_ns
    with pytest.raises(ValueError, match="exists.*overwrite=True"):
        api.render_flipbook(orb, frames=[1, 2], tile=16)
    assert expected.stat().st_mtime_ns == stamp
    api.render_flipbook(orb, frames=[1, 2], tile=16, overwrite=True)
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".piv_")]   # no leftovers
    with pytest.raises(ValueError, match="power-of-two tiles"):
        api.render_flipbook(orb, frames=[1, 2], tile=24, overwrite=True)
    with pytest.raises(ValueError, match="unknown flipbook pass"):
        api.render_flipbook(orb, frames=[1, 2], tile=16, passes=("normals",), overwrite=True)


def _saved_view(scene, pixels, path):
    """What Blender writes for ``pixels`` (a render, row 0 at the bottom, over black) as an
    8-bit PNG through the scene's colour management: F12 saved; row 0 at the bottom."""
    image = bpy.data.images.new("view check", pixels.shape[1], pixels.shape[0],
                                float_buffer=True)
    image.pixels.foreach_set(np.concatenate([pixels[..., :3], np.ones_like(pixels[..., :1])],
                                            -1).astype(np.float32).ravel())
    settings = scene.render.image_settings
    settings.file_format, settings.color_depth, settings.color_mode = "PNG", "8", "RGB"
    scene.render.dither_intensity = 0.0
    image.save_render(str(path), scene=scene)
    bpy.data.images.remove(image)
    return read_image(path)[::-1, :, :3]


def test_the_colour_sheet_shows_what_f12_shows_and_straight_alpha_says_what_it_loses(
        addon, user_presets, tmp_path):
    """With the scene's AgX view, a look and exposure, a campfire tile is Blender's own
    8-bit save of that frame over black, to one step (before: the linear render sRGB-encoded,
    tens of steps off); Standard is the sRGB encoding; straight alpha divides by alpha and
    the sidecar says how much light it drops (the orb's glow where alpha is near 0)."""
    from preintegrated_volumes import api
    from preintegrated_volumes.core.sprite_sheet import srgb_encode, to_straight
    scene = bpy.context.scene
    scene.view_settings.view_transform = "AgX"
    scene.view_settings.look = "AgX - Punchy"
    scene.view_settings.exposure = 0.5
    fire = api.add_effect("fire.campfire", resolution="low")
    rh.place_camera((0.0, -4.0, 0.4), target=(0.0, 0.0, 0.4), ortho_scale=2.6)
    sidecar = api.render_flipbook(fire, frames=[1], tile=32,
                                  filepath=str(tmp_path / "fire.png"))
    entry = sidecar["passes"]["colour"]
    assert (entry["view_transform"], entry["look"], entry["exposure"]) == (
        "AgX", "AgX - Punchy", 0.5)
    stored = tile(read_image(tmp_path / "fire.png"), sidecar, 0)
    fire.data.piv.effect_live = True
    frame = rh.render(32, 32)[0]
    expected = _saved_view(scene, frame, tmp_path / "f12.png")
    assert np.abs(stored[..., :3] - expected).max() <= 1.0 / 255 + 1e-9
    assert np.abs(stored[..., 3] - frame[..., 3]).max() <= 0.5 / 255 + 1e-9
    assert np.abs(stored[..., :3] - srgb_encode(frame[..., :3])).max() > 10 / 255
    fire.data.piv.effect_live = False
    standard = api.render_flipbook(fire, frames=[1], tile=32, view_transform="Standard",
                                   alpha="straight", overwrite=True,
                                   filepath=str(tmp_path / "fire.png"))
    straight = tile(read_image(tmp_path / "fire.png"), standard, 0)
    wanted = srgb_encode(to_straight(frame[..., :3], frame[..., 3]))
    assert np.abs(straight[..., :3] - wanted).max() <= 1.0 / 255 + 1e-9
    assert standard["passes"]["colour"]["blend"].startswith("straight")
    orb = api.add_effect("magic.energy_orb", resolution="low")
    fire.hide_render = True
    glow = api.render_flipbook(orb, frames=[1], tile=32, alpha="straight",
                               filepath=str(tmp_path / "orb.png"))
    assert glow["passes"]["colour"]["light_lost_to_straight_alpha"] > 0.05


def test_the_sidecar_says_everything_an_importer_needs(addon, user_presets, tmp_path):
    """One loop of the torch every 4th frame: 12 tiles (4 x 4, 4 empty) that loop, the frame
    rate and step, the tile's world size (ortho 2.4 units) and the effect's pivot at the
    tile's centre, every pass with its files, channels, colour space, alpha, the motion's
    convention and scale and the depth's and emission's ranges."""
    from preintegrated_volumes import api
    scene = bpy.context.scene
    scene.render.fps = 24
    torch = api.add_effect("fire.torch", resolution="low")
    rh.place_camera((0.0, -4.0, 0.0), ortho_scale=2.4)
    sidecar = api.render_flipbook(torch, tile=16, frame_step=4, passes=(
        "colour", "six_way", "motion", "emission", "depth"), motion_convention="sidefx",
        filepath=str(tmp_path / "torch.png"))
    assert sidecar["frames"] == list(range(1, 49, 4)) and sidecar["loop"] is True
    assert (sidecar["frame_count"], sidecar["frame_rate"], sidecar["frame_step"]) == (12, 24.0, 4)
    assert (sidecar["rows"], sidecar["columns"], sidecar["empty_tiles"]) == (4, 4, 4)
    assert sidecar["origin"] == "top-left" and sidecar["order"].startswith("row-major")
    assert sidecar["world_size"] == pytest.approx([2.4, 2.4])
    assert sidecar["pivot"] == pytest.approx([0.5, 0.5], abs=1e-6)
    passes = sidecar["passes"]
    assert set(passes) == {"colour", "six_way", "motion", "emission", "depth"}
    for entry in passes.values():
        for name in entry.get("images", [entry.get("image")]):
            assert (tmp_path / name).exists(), name
        assert "colour_space" in entry and "channels" in entry and "alpha" in entry
    assert passes["six_way"]["channels"] == [["right", "top", "back", "alpha"],
                                             ["left", "bottom", "front", "emission"]]
    assert passes["motion"]["convention"] == "sidefx" and passes["motion"]["scale"] > 0
    assert passes["depth"]["range"][0] < passes["depth"]["range"][1]
    assert passes["emission"]["range"][1] > 0.0        # the torch glows
    assert passes["six_way"]["emission_range"][1] == pytest.approx(
        passes["emission"]["range"][1])
    short = api.render_flipbook(torch, frames=[1, 5, 9], tile=16, overwrite=True,
                                filepath=str(tmp_path / "torch.png"))
    assert short["loop"] is False


def test_render_flipbook_is_a_job_that_cancels_cleanly_and_the_panel_reaches_it(
        addon, user_presets, tmp_path):
    """The job renders one pass of one frame per step; closed half-way (Esc) it puts the
    scene back (the mesh shown, the engine and frame as they were) and writes nothing. The
    operator takes the scene's Flipbook settings (a script or a farm runs it at once), refuses
    to replace files unless asked, and the Flipbook section shows every choice."""
    from test_ui import draw_all_panels
    from preintegrated_volumes.blender.flipbook import Flipbook, plan
    from preintegrated_volumes import api
    scene = bpy.context.scene
    scene.frame_set(7)
    orb = api.add_effect("magic.energy_orb", resolution="low")
    cube = _mesh_in_front()
    rh.place_camera((0.0, -4.0, 0.0), ortho_scale=2.4)
    request = plan(scene, orb, frames=[1, 2, 3], tile=16, passes=("colour", "six_way"),
                   filepath=str(tmp_path / "job.png"))
    book = Flipbook(scene, orb, request)
    steps = book.steps()
    assert next(steps) == (1, 3 * 8)         # colour, six suns, the dark render per frame
    assert next(steps) == (2, 24)
    assert cube.hide_render and scene.render.engine == "PIV_RENDER"
    steps.close()
    assert not cube.hide_render and scene.render.engine != "PIV_RENDER"
    assert scene.frame_current == 7 and not orb.data.piv.effect_live
    assert not list(tmp_path.glob("job*"))
    with pytest.raises(RuntimeError, match="not finished"):
        book.write()
    bpy.context.view_layer.objects.active = orb
    settings = scene.piv_flipbook
    settings.filepath = str(tmp_path / "panel.png")
    settings.tile_size, settings.pass_motion, settings.frames = "32", True, "SCENE"
    scene.frame_start, scene.frame_end = 1, 2
    assert bpy.ops.piv.flipbook_render() == {"FINISHED"}
    assert (tmp_path / "panel.png").exists() and (tmp_path / "panel_motion.png").exists()
    sidecar = json.loads((tmp_path / "panel.png.json").read_text())
    assert sidecar["frames"] == [1, 2] and sidecar["tile_width"] == 32
    with pytest.raises(RuntimeError, match="exists"):
        bpy.ops.piv.flipbook_render()
    assert bpy.ops.piv.flipbook_render(replace=True) == {"FINISHED"}
    log = draw_all_panels(bpy.context)
    drawn = {name for _kind, name in log}
    assert {"pass_colour", "pass_six_way", "pass_motion", "pass_emission", "pass_depth",
            "tile_size", "padding", "power_of_two", "motion_convention", "alpha",
            "view_transform", "frames", "frame_step", "piv.flipbook_render"} <= drawn


def test_the_flipbook_settings_are_saved_with_the_file(addon, user_presets, tmp_path):
    """The Flipbook section's choices live on the scene: saved, reopened, the operator
    renders the same sheets from them (identical bytes) beside the reopened .blend."""
    from preintegrated_volumes import api
    orb = api.add_effect("magic.energy_orb", resolution="low")
    rh.place_camera((0.0, -4.0, 0.0), ortho_scale=2.4)
    settings = bpy.context.scene.piv_flipbook
    settings.tile_size, settings.pass_depth, settings.padding = "32", True, 1
    settings.motion_convention, settings.frame_step = "sidefx", 12
    bpy.context.view_layer.objects.active = orb
    blend, name = tmp_path / "saved.blend", orb.name
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert bpy.ops.piv.flipbook_render() == {"FINISHED"}
    first = {p.name: p.read_bytes() for p in tmp_path.glob("Energy_Orb_flipbook*")}
    assert len(first) == 3                            # colour, depth, sidecar
    for path in tmp_path.glob("Energy_Orb_flipbook*"):
        path.unlink()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    settings = bpy.context.scene.piv_flipbook
    assert (settings.tile_size, settings.pass_depth, settings.padding,
            settings.motion_convention, settings.frame_step) == ("32", True, 1, "sidefx", 12)
    bpy.context.view_layer.objects.active = bpy.data.objects[name]
    assert bpy.ops.piv.flipbook_render() == {"FINISHED"}
    again = {p.name: p.read_bytes() for p in tmp_path.glob("Energy_Orb_flipbook*")}
    assert again == first

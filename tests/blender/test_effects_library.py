# SPDX-License-Identifier: GPL-3.0-or-later
"""The effects library in Blender: every factory preset builds its effect, renders
non-empty through PIV_RENDER and matches the CPU reference; presets apply whole or not at
all; user presets save and reload; the volume remembers its preset."""

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu


def _lights():
    rh.set_world_colour(bpy.context.scene, (0.05, 0.06, 0.08))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 4.0
    sun.rotation_euler = (0.7, 0.2, 0.5)
    bpy.context.collection.objects.link(sun)
    bpy.context.view_layer.update()


def test_the_library_lists_the_factory_presets(addon, user_presets):
    from preintegrated_volumes import api
    rows = api.list_presets()
    assert len(rows) >= 15 and all(row["source"] == "factory" for row in rows)
    assert {row["category"] for row in rows} == {"Fire", "Smoke", "Atmosphere", "Magic"}
    assert [row["category"] for row in rows] == sorted(row["category"] for row in rows)


@pytest.mark.slow
def test_every_factory_preset_renders_its_effect_and_matches_the_reference(addon,
                                                                          user_presets):
    """Each preset's effect at the low tier (32³), seen from 5.5 units under a sun and a dim
    world: not empty, and within RMSE 5e-3 of the reference of its own media (emission
    field, scattering with shadow rays) at 1 sample per voxel. out/effects_contact_sheet.png
    shows them all."""
    from preintegrated_volumes import api
    from preintegrated_volumes.core import metrics
    _lights()
    rh.place_camera((0.0, -5.5, 1.0), target=(0.0, 0.0, 0.0), lens=50.0)
    tiles, errors = [], {}
    for row in api.list_presets():
        obj = api.add_effect(row["id"], resolution="low")
        assert obj.data.piv.preset_id == row["id"]
        pixels, camera = rh.render(32, 32)
        voxel = 2.0 / 32
        reference = rh.reference(obj, camera, step=voxel / 4) if not obj.data.piv.scattering \
            else rh.reference_scene((obj,), camera, step=voxel / 4, shadow_step=voxel / 2)
        errors[row["id"]] = metrics.rmse(pixels, reference)
        # glows (emissive) or covers (absorbing), and is never black
        assert max(pixels[..., 3].max(), pixels[..., :3].max()) > 0.05, row["id"]
        assert pixels[..., :3].max() > 0.02, row["id"]
        tiles.append(pixels)
        obj.hide_render = True
    print({pid: f"{e:.1e}" for pid, e in errors.items()})
    sheet = np.concatenate([np.concatenate(tiles[i:i + 5], axis=1)
                            for i in range(0, 15, 5)][::-1], axis=0)
    rh.save_png(np.kron(sheet, np.ones((3, 3, 1))), "effects_contact_sheet.png", 0.1)
    assert max(errors.values()) < 5e-3, errors


def test_a_bad_override_changes_nothing(addon, user_presets):
    from preintegrated_volumes import api
    obj = api.add_effect("fire.candle", resolution="low")
    piv = obj.data.piv
    before = (piv.extinction, piv.emission_strength, piv.preset_id, piv.technique)
    with pytest.raises(ValueError, match="look.extinction.optical_depth"):
        api.apply_preset(obj, "fire.torch",
                         overrides={"look": {"extinction": {"optical_depth": -1.0}}})
    with pytest.raises(ValueError, match="no preset 'fire.lava'"):
        api.apply_preset(obj, "fire.lava")
    assert (piv.extinction, piv.emission_strength, piv.preset_id, piv.technique) == before
    api.apply_preset(obj, "fire.torch", overrides={"render": {"sampling_rate": 2.0}})
    assert piv.preset_id == "fire.torch" and piv.sampling_rate == 2.0


def test_user_presets_save_reload_and_remember_where_a_look_came_from(addon, user_presets):
    """Apply a factory preset: the volume remembers it, unmodified; edit it: modified; save
    it as a user preset: the file is in the user folder, the library lists it as the user's,
    and applying it to another volume gives the same look (same digest and pixels)."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import presets
    obj = api.add_effect("smoke.steam", resolution="low")
    assert obj.data.piv.preset_id == "smoke.steam" and not presets.is_modified(obj.data)
    obj.data.piv.anisotropy = 0.1
    assert presets.is_modified(obj.data)
    path = api.save_preset(obj, "My Steam")
    assert path.startswith(str(user_presets)) and path.endswith("user.my_steam.json")
    rows = {row["id"]: row for row in api.list_presets()}
    assert rows["user.my_steam"]["source"] == "user"
    other = api.add_effect("smoke.steam", resolution="low", name="Other")
    api.apply_preset(other, "user.my_steam")
    assert presets.look_digest(other.data) == presets.look_digest(obj.data)
    assert other.data.piv.anisotropy == pytest.approx(0.1)
    _lights()
    rh.place_camera((0.0, -5.5, 1.0), target=(0.0, 0.0, 0.0), lens=50.0)
    obj.hide_render = True
    bpy.context.view_layer.update()
    second, _camera = rh.render(24, 24)
    obj.hide_render, other.hide_render = False, True
    bpy.context.view_layer.update()
    first, _camera = rh.render(24, 24)
    np.testing.assert_allclose(first, second, atol=1e-6)


def test_a_baked_effect_plays_on_the_timeline_and_its_flipbook_tiles_are_its_frames(
        addon, user_presets, tmp_path):
    """bake_effect writes the effect over the frame range as a VDB sequence the volume plays
    (frames differ; the same frame twice is the same); render_flipbook tiles the frames into
    one EXR sheet whose tiles equal the single-frame renders (bound 1e-6) with a JSON
    sidecar."""
    import json
    from preintegrated_volumes import api
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 4
    scene.render.fps = 24
    obj = api.add_effect("magic.energy_orb", resolution="low")
    first = api.bake_effect(obj)
    assert first.endswith("_0001.vdb") and obj.data.is_sequence
    rh.place_camera((0.0, -4.0, 0.0), target=(0.0, 0.0, 0.0), lens=50.0)
    frames = {}
    for frame in (1, 2, 4, 1):
        scene.frame_set(frame)
        frames.setdefault(frame, []).append(rh.render(24, 24)[0])
    assert np.array_equal(frames[1][0], frames[1][1])
    assert np.abs(frames[1][0] - frames[4][0]).max() > 1e-3      # it moves
    path = tmp_path / "orb_sheet.exr"
    sidecar = api.render_flipbook(obj, frames=[1, 2, 3, 4], columns=2, filepath=str(path),
                                  file_format="OPEN_EXR", power_of_two=False)
    assert json.loads((tmp_path / "orb_sheet.exr.json").read_text()) == sidecar
    assert (sidecar["rows"], sidecar["columns"], sidecar["tile_width"]) == (2, 2, 24)
    import OpenEXR                      # the file as a game engine reads it: top row first
    with OpenEXR.File(str(path)) as exr:
        channels = exr.channels()
        sheet = (np.array(channels["RGBA"].pixels) if "RGBA" in channels else
                 np.stack([np.asarray(channels[c].pixels) for c in "RGBA"], axis=-1))
    assert sheet.shape == (48, 48, 4)
    np.testing.assert_allclose(sheet[:24, :24], frames[1][0][::-1], atol=1e-6)   # top left
    np.testing.assert_allclose(sheet[24:, 24:], frames[4][0][::-1], atol=1e-6)   # last
    png = tmp_path / "orb_sheet.png"
    api.render_flipbook(obj, frames=[1, 2, 3, 4], columns=4, filepath=str(png),
                        power_of_two=False, view_transform="Standard")
    bpy.utils.expose_bundled_modules()
    import OpenImageIO
    config = OpenImageIO.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)       # the stored bytes, unconverted
    stored = OpenImageIO.ImageBuf(str(png), 0, 0, config).get_pixels(OpenImageIO.UINT8)
    assert stored.shape == (24, 96, 4)
    from preintegrated_volumes.core.sprite_sheet import srgb_encode
    expected = np.round(srgb_encode(frames[4][0][::-1, :, :3]) * 255)
    assert np.abs(stored[:, 72:, :3].astype(float) - expected).max() <= 1.0   # premultiplied


def test_the_menus_and_the_panel_reach_the_library(addon, user_presets):
    """Add > Volume has the library (every preset, thumbnails as icons); the Volumes panel
    shows the preset a look came from, 'modified' after an edit, and an effect's bake and
    flipbook buttons; the operators run without the UI."""
    from test_ui import draw_all_panels
    from preintegrated_volumes.operators import effects
    items = effects.preset_items()
    assert len(items) >= 15
    assert {pid for pid, *_rest in items} <= set(effects._previews)   # thumbnails loaded
    # (icon ids are assigned by the UI; background mode has none to show)
    assert bpy.ops.piv.effect_add(preset="magic.portal", resolution="low") == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    assert obj.data.piv.preset_id == "magic.portal"
    log = draw_all_panels(bpy.context)
    assert ("label", "Preset: magic.portal") in log
    assert {"piv.effect_bake", "piv.flipbook_render", "piv.preset_save"} <= {n for _k, n in log}
    obj.data.piv.emission_strength *= 2
    assert ("label", "Preset: magic.portal (modified)") in draw_all_panels(bpy.context)
    assert bpy.ops.piv.preset_apply(preset="magic.nebula") == {"FINISHED"}
    assert obj.data.piv.preset_id == "magic.nebula"
    assert effects.add_menu in bpy.types.VIEW3D_MT_volume_add._dyn_ui_initialize()


def test_preset_packs_export_import_whole_or_not_at_all(addon, user_presets, tmp_path):
    """Save two user presets, export them as a pack, remove them, import the pack back; a
    pack with one bad file is refused naming the file and the key and adds nothing; rename
    changes the name only; factory presets cannot be removed."""
    import json
    import zipfile
    from preintegrated_volumes import api
    obj = api.add_effect("smoke.steam", resolution="low")
    api.save_preset(obj, "Steam A")
    obj.data.piv.anisotropy = 0.4
    api.save_preset(obj, "Steam B")
    pack = tmp_path / "pack.zip"
    assert sorted(api.export_presets(str(pack))) == ["user.steam_a", "user.steam_b"]
    api.remove_preset("user.steam_a")
    api.remove_preset("user.steam_b")
    assert not any(row["source"] == "user" for row in api.list_presets())
    assert sorted(api.import_presets(str(pack))) == ["user.steam_a", "user.steam_b"]
    rows = {row["id"]: row for row in api.list_presets()}
    assert rows["user.steam_b"]["source"] == "user"
    api.rename_preset("user.steam_b", "Thick Steam")
    assert {r["id"]: r for r in api.list_presets()}["user.steam_b"]["name"] == "Thick Steam"
    with pytest.raises(ValueError, match="factory preset"):
        api.remove_preset("fire.candle")
    bad = tmp_path / "bad.zip"
    good = json.loads((user_presets / "user.steam_a.json").read_text())
    broken = dict(good, id="user.broken")
    broken["look"] = dict(good["look"], blend="GLOWING")
    with zipfile.ZipFile(bad, "w") as stream:
        stream.writestr("user.fine.json", json.dumps(dict(good, id="user.fine")))
        stream.writestr("user.broken.json", json.dumps(broken))
    with pytest.raises(ValueError, match=r"bad.zip:user.broken.json: look.blend"):
        api.import_presets(str(bad))
    assert not (user_presets / "user.fine.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("preset_id", ("fire.campfire", "smoke.steam"))
def test_create_matching_material_renders_a_preset_the_same_in_cycles(addon, user_presets,
                                                                      tmp_path, preset_id):
    """Create Matching Material on an effect: an emission field becomes an Attribute ->
    Map Range -> its ramp -> Emission added to the main field, scattering a Volume Scatter
    with the albedo plus the absorption of the rest. Cycles (64 samples, direct light only)
    then renders what PIV_RENDER does: RMSE below 2e-2 and mean brightness within 10 %
    (measured: campfire 1.95e-3 and 0.997, steam 2.0e-3 and 1.067)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import bench_peers as peers
    from preintegrated_volumes import api
    from preintegrated_volumes.core import metrics
    _lights()
    obj = api.add_effect(preset_id, resolution="low")
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.piv.material_create() == {"FINISHED"}
    tree = obj.data.materials[0].node_tree
    kinds = {node.type for node in tree.nodes}
    if obj.data.piv.emission_grid:
        assert any(n.type == "ATTRIBUTE" and n.attribute_name == "flame" for n in tree.nodes)
    if obj.data.piv.scattering:
        assert {"SCATTER", "VOLUME_SCATTER"} & kinds
    obj.data.render.precision = "FULL"
    rh.place_camera((0.0, -4.2, 0.5), target=(0.0, 0.0, 0.0), lens=50.0)
    ours, _camera = rh.render(24, 24)
    scene = bpy.context.scene
    peers.apply_settings(scene, "CYCLES", peers.cycles_settings(64, biased=True,
                                                                step_rate=0.25))
    rh.set_world_colour(scene, (0.05, 0.06, 0.08))
    cycles, _seconds = peers.render_frame(scene, 24, tmp_path)
    error = metrics.rmse(ours, cycles)
    ratio = float(ours[..., :3].mean() / max(cycles[..., :3].mean(), 1e-9))
    print(f"{preset_id}: RMSE {error:.2e}, brightness ours/Cycles {ratio:.3f}")
    assert error < 2e-2 and abs(ratio - 1.0) < 0.1


def test_blackbody_ramps_are_written_in_the_files_working_space(addon, monkeypatch):
    """A file whose working space is ACEScg gets ACEScg blackbody colours in preset ramps and
    in a fire's default emission ramp (core.blackbody's conversion, to 1e-9)."""
    import numpy as np
    from preintegrated_volumes.blender import presets, ramp
    from preintegrated_volumes.core.blackbody import blackbody_rgb
    monkeypatch.setattr(ramp, "working_space", lambda: "ACEScg")
    monkeypatch.setattr(presets, "working_space", lambda: "ACEScg")
    _positions, rgba = presets.blackbody_stops([1500.0, 3000.0], "physical")
    expected = blackbody_rgb(3000.0, clip_negative=True, working_space="ACEScg")
    expected = expected * ramp.BLACKBODY_SIGMA * 3000.0 ** 4
    np.testing.assert_allclose(rgba[-1][:3], expected, rtol=1e-9)
    np.testing.assert_allclose(ramp.blackbody_emission(3000.0), expected, rtol=1e-9)
    assert ramp.working_space() == "ACEScg"


def test_a_preset_gives_an_imported_fire_its_look_with_ranges_fitted_to_its_grids(addon,
                                                                                  user_presets):
    """The real Mantaflow cache imported as a Volume, then the campfire preset: its density
    keeps the imported range, the flame grid becomes the emission field with the range read
    from the data (not the generator's 0-1), and it glows where the flame is; a preset whose
    emission grid the file lacks is refused and changes nothing."""
    from pathlib import Path
    from preintegrated_volumes import api
    cache = Path(__file__).parents[1] / "data" / "mantaflow_fire_r40"
    frame = sorted((cache / "data").glob("fluid_data_*.vdb"))[-1]
    assert bpy.ops.piv.import_volume(filepath=str(frame)) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    piv = obj.data.piv
    density_range = (piv.value_min, piv.value_max)
    api.apply_preset(obj, "fire.campfire")
    assert (piv.value_min, piv.value_max) == density_range
    assert piv.emission_grid == "flame" and piv.preset_id == "fire.campfire"
    assert 0.0 <= piv.emission_value_min < piv.emission_value_max
    assert piv.emission_value_max != pytest.approx(1.0)       # fitted to the flame grid
    rh.place_camera((0.0, -12.0, 1.0), target=(0.0, 0.0, 1.0), ortho_scale=6.0)
    pixels, _camera = rh.render(32, 32)
    assert pixels[..., 0].max() > 0.05                       # it glows
    with pytest.raises(ValueError, match="no 'glow' grid"):
        api.apply_preset(obj, "fire.candle", overrides={"look": {"emission": {"grid": "glow"}}})
    assert piv.preset_id == "fire.campfire" and piv.emission_grid == "flame"


def test_an_effect_regenerated_each_frame_plays_what_its_baked_sequence_plays(addon,
                                                                             user_presets):
    """Regenerate Each Frame draws the generator at the frame's time with no file: frames
    differ, and each equals the baked sequence's frame (bound 1e-4: the files hold only the
    active voxels' box, the same voxels)."""
    from preintegrated_volumes import api
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 3
    obj = api.add_effect("fire.torch", resolution="low")
    rh.place_camera((0.0, -4.2, 0.5), target=(0.0, 0.0, 0.0), lens=50.0)
    api.bake_effect(obj)
    baked = {}
    for frame in (1, 3):
        scene.frame_set(frame)
        baked[frame] = rh.render(24, 24)[0]
    obj.data.piv.effect_live = True
    for frame in (1, 3):
        scene.frame_set(frame)
        live = rh.render(24, 24)[0]
        assert np.abs(live - baked[frame]).max() < 1e-4, frame
    assert np.abs(baked[1] - baked[3]).max() > 1e-3

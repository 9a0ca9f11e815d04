# SPDX-License-Identifier: GPL-3.0-or-later
"""Nothing lost, nothing silent in ramps and presets (issue 19, items 10-15 and 20): a ramp
Blender cannot hold is refused before the user's ramp changes; saving or importing never
replaces a preset without being told to; a bad file in the user folder leaves out only
itself and says so; a copied volume gets its own look; errors name the object the user
knows."""

import json
import zipfile

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

RED = ([0.0, 0.4, 1.0], [(0.0, 0.0, 0.0, 0.0), (1.0, 0.1, 0.0, 0.5), (1.0, 0.3, 0.1, 1.0)])
BLUE = ([0.0, 1.0], [(0.0, 0.0, 0.0, 0.0), (0.1, 0.2, 1.0, 1.0)])


def _stops(ramp):
    return [(round(e.position, 6), tuple(round(c, 6) for c in e.color)) for e in ramp.elements]


def _smoke(name="Smoke"):
    from preintegrated_volumes import api
    x = np.linspace(-1.0, 1.0, 12)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    ball = np.clip(1.0 - np.sqrt(X ** 2 + Y ** 2 + Z ** 2), 0.0, 1.0).astype(np.float32)
    obj = api.add_volume(ball, name=name, voxel_size=1.0 / 6)
    api.set_ramp(obj, *RED, extinction=6.0)
    return obj


def _render():
    rh.place_camera((0.0, -5.0, 0.0), target=(0.0, 0.0, 0.0), lens=50.0)
    return rh.render(16, 16)[0]


# ------------------------------------------------------------------ item 10: 32 stops


def test_a_ramp_of_33_stops_is_refused_and_the_users_ramp_kept(addon):
    """Blender's ColorRamp holds 32 stops: set_ramp with 33 (or a NaN or out-of-range
    position) raises ValueError naming the object and the limit, and the user's 3-stop ramp
    and its pixels are unchanged; api.reduce_ramp fits a 256-entry colour map in 32 stops
    and states the error, which the Blender ramp then renders within."""
    from preintegrated_volumes import api
    obj = _smoke("Smoke Domain")
    ramp = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
    before, pixels = _stops(ramp), _render()
    bad = [(np.linspace(0.0, 1.0, 33), [(1.0, 0.0, 0.0, 1.0)] * 33, "at most 32"),
           ([0.0, float("nan")], [(1, 0, 0, 1)] * 2, "positions[1]"),
           ([0.0, 1.5], [(1, 0, 0, 1)] * 2, "outside [0, 1]")]
    for positions, rgba, message in bad:
        with pytest.raises(ValueError, match=r"Smoke Domain: ramp") as caught:
            api.set_ramp(obj, positions, rgba)
        assert message in str(caught.value)
        assert _stops(ramp) == before
    np.testing.assert_array_equal(_render(), pixels)
    s = np.linspace(0.0, 1.0, 256)
    lut = np.stack([s, s ** 2, 0.5 * (1 - s), s], axis=-1)
    positions, rgba, error = api.reduce_ramp(s, lut)
    assert len(positions) == 32 and error < 2e-3
    api.set_ramp(obj, positions, rgba)
    blender = np.array([ramp.evaluate(float(x)) for x in s])
    assert np.abs(blender - lut).max() <= error + 1e-6        # float32 in Blender


def _write(folder, name, data):
    path = folder / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def _factory(preset_id="fire.campfire"):
    from preintegrated_volumes.blender import presets
    category = preset_id.split(".")[0]
    return json.loads((presets.FACTORY_DIRECTORY / category / f"{preset_id}.json").read_text())


def test_a_preset_of_33_stops_is_refused_before_anything_changes(addon, user_presets):
    """A user preset file with 33 ramp stops is left out of the library (named, with the
    limit); the same ramp as an override of a factory preset is refused and the volume's
    ramp and settings stay as they were."""
    from preintegrated_volumes import api
    data = _factory("smoke.steam")
    data["id"], data["name"] = "user.long", "Long"
    data["look"]["ramp"] = {"positions": list(np.linspace(0, 1, 33)),
                            "colours": [[1.0, 1.0, 1.0, 0.5]] * 33}
    path = _write(user_presets, "user.long.json", data)
    assert "user.long" not in {row["id"] for row in api.list_presets()}
    errors = api.preset_errors()
    assert [e["path"] for e in errors] == [str(path)]
    assert "look.ramp" in errors[0]["message"] and "at most 32" in errors[0]["message"]
    obj = _smoke()
    ramp = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
    before = (_stops(ramp), obj.data.piv.extinction, obj.data.piv.preset_id)
    with pytest.raises(ValueError, match="at most 32"):
        api.apply_preset(obj, "smoke.steam", overrides={"look": {"ramp": data["look"]["ramp"]}})
    assert (_stops(ramp), obj.data.piv.extinction, obj.data.piv.preset_id) == before


def test_applying_a_preset_is_all_or_nothing_when_blender_fails_midway(addon, user_presets,
                                                                      monkeypatch):
    """Blender refuses the emission ramp after the main ramp and some settings were set
    (here: a RuntimeError from the second ramp): the volume gets back its ramp, settings
    and isosurfaces, and no emission ramp tree is left behind."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import presets
    obj = api.add_effect("fire.candle", resolution="low", name="Smoke")
    piv = obj.data.piv
    piv.emission_grid = ""                       # a smoke now: no emission ramp
    bpy.data.node_groups.remove(piv.emission_ramp_tree)
    api.set_ramp(obj, *RED, extinction=6.0)
    piv.isosurfaces.add().value = 0.3
    ramp = piv.ramp_tree.nodes["PIV Ramp"].color_ramp

    def state():
        return (_stops(ramp), piv.extinction, piv.technique, piv.emission_grid, piv.mode,
                [round(i.value, 6) for i in piv.isosurfaces], piv.preset_id, piv.enabled)
    before = state()
    trees = set(bpy.data.node_groups)
    real, calls = presets.set_ramp_stops, []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("Error: Unable to add element to colorband (limit 32)")
        return real(*args, **kwargs)
    monkeypatch.setattr(presets, "set_ramp_stops", failing)
    with pytest.raises(ValueError, match="Smoke: preset 'fire.campfire' could not be applied"):
        api.apply_preset(obj, "fire.campfire")
    assert len(calls) == 2
    assert state() == before
    assert set(bpy.data.node_groups) == trees


# ------------------------------------------------------------------ item 11: no overwrite


def test_saving_over_a_user_preset_needs_overwrite(addon, user_presets):
    """'My Smoke' saved twice: the second save is refused (its file unchanged) unless told
    to overwrite; 'my-smoke!' (the same id once slugged) gets an id of its own; a file of that
    name the extension did not write (here: one that does not validate) is never replaced."""
    from preintegrated_volumes import api
    obj = _smoke()
    first = api.save_preset(obj, "My Smoke")
    assert first.endswith("user.my_smoke.json")
    saved = (user_presets / "user.my_smoke.json").read_bytes()
    obj.data.piv.extinction = 2.0
    with pytest.raises(ValueError, match="'My Smoke' exists.*overwrite=True"):
        api.save_preset(obj, "My Smoke")
    assert (user_presets / "user.my_smoke.json").read_bytes() == saved
    other = api.save_preset(obj, "my-smoke!")
    assert other.endswith("user.my_smoke_2.json")
    assert (user_presets / "user.my_smoke.json").read_bytes() == saved
    rows = {row["id"]: row["name"] for row in api.list_presets() if row["source"] == "user"}
    assert rows == {"user.my_smoke": "My Smoke", "user.my_smoke_2": "my-smoke!"}
    api.save_preset(obj, "My Smoke", overwrite=True)
    assert json.loads((user_presets / "user.my_smoke.json").read_text())["look"] != \
        json.loads(saved)["look"]
    (user_presets / "user.dusty.json").write_text("{ my own notes")
    assert api.save_preset(obj, "Dusty").endswith("user.dusty_2.json")
    assert (user_presets / "user.dusty.json").read_text() == "{ my own notes"
    with pytest.raises(ValueError, match="'My Smoke' exists"):
        api.rename_preset("user.my_smoke_2", "My Smoke")


def test_the_save_operator_asks_before_replacing(addon, user_presets):
    """The Save Preset dialog shows that a preset of that name exists and a Replace box;
    without it the operator refuses (an error report, the file unchanged)."""
    from test_ui import RecordingLayout
    from preintegrated_volumes.operators import effects
    obj = _smoke()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.piv.preset_save(name="My Smoke") == {"FINISHED"}
    saved = (user_presets / "user.my_smoke.json").read_bytes()
    obj.data.piv.extinction = 2.0
    with pytest.raises(RuntimeError, match="'My Smoke' exists"):
        bpy.ops.piv.preset_save(name="My Smoke")
    assert (user_presets / "user.my_smoke.json").read_bytes() == saved
    log = []
    fake = type("Dialog", (), {"layout": RecordingLayout(log), "name": "My Smoke",
                               "overwrite": False, "category": "Smoke",
                               "bl_rna": bpy.ops.piv.preset_save.get_rna_type()})()
    effects.PIV_OT_preset_save.draw(fake, bpy.context)
    assert ("prop", "overwrite") in log
    assert any(kind == "label" and "exists" in text for kind, text in log)
    assert bpy.ops.piv.preset_save(name="My Smoke", overwrite=True) == {"FINISHED"}
    assert (user_presets / "user.my_smoke.json").read_bytes() != saved


def _pack(path, members):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as pack:
        for name, data in members.items():
            pack.writestr(name, data if isinstance(data, (str, bytes)) else json.dumps(data))
    return path


def test_an_import_never_replaces_or_shadows_silently(addon, user_presets, tmp_path):
    """A pack with a preset the user already has (another look) is refused naming the
    conflict and changes nothing, unless told to overwrite; one with a factory preset's id
    and another look is refused (it would change what 'Campfire' means); an identical copy of
    a preset that is already there adds nothing and is no conflict; two members with one id
    refuse the pack."""
    from preintegrated_volumes import api
    obj = _smoke()
    api.save_preset(obj, "Mine")
    mine = (user_presets / "user.mine.json").read_bytes()
    theirs = json.loads(mine)
    theirs["look"]["extinction"] = {"optical_depth": 9.0}
    pack = _pack(tmp_path / "theirs.zip", {"user.mine.json": theirs})
    with pytest.raises(ValueError, match=r"theirs.zip: nothing imported: user.mine: you already have"):
        api.import_presets(str(pack))
    assert (user_presets / "user.mine.json").read_bytes() == mine
    assert api.import_presets(str(pack), overwrite=True) == ["user.mine"]
    assert json.loads((user_presets / "user.mine.json").read_text())["look"]["extinction"] \
        == {"optical_depth": 9.0}
    campfire = _factory()
    hijack = json.loads(json.dumps(campfire))
    hijack["look"]["ramp"]["colours"][-1] = [0.0, 1.0, 0.0, 1.0]
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="fire.campfire: a factory preset"):
            api.import_presets(str(_pack(tmp_path / "hijack.zip",
                                         {"fire.campfire.json": hijack})), overwrite=overwrite)
    assert not (user_presets / "fire.campfire.json").exists()
    same = _pack(tmp_path / "same.zip", {"fire.campfire.json": campfire,
                                         "user.new.json": dict(theirs, id="user.new")})
    assert api.import_presets(str(same)) == ["user.new"]
    assert not (user_presets / "fire.campfire.json").exists()
    twice = _pack(tmp_path / "twice.zip", {"user.a.json": dict(theirs, id="user.a"),
                                           "copy/user.a.json": dict(theirs, id="user.a")})
    with pytest.raises(ValueError, match="twice.zip"):
        api.import_presets(str(twice))
    twin = _pack(tmp_path / "twin.zip", {"user.a.json": dict(theirs, id="user.a"),
                                         "user.b.json": dict(theirs, id="user.a")})
    with pytest.raises(ValueError, match="user.b.json: id 'user.a' does not match"):
        api.import_presets(str(twin))
    assert not (user_presets / "user.a.json").exists()


def test_a_user_file_with_a_factory_id_does_not_shadow_it(addon, user_presets):
    """A file in the user folder claiming 'fire.campfire' with another look is left out (and
    said so); 'fire.campfire' still applies the factory look."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.presets import largest_extent
    hijack = _factory()
    hijack["look"]["extinction"] = {"optical_depth": 0.01}
    _write(user_presets, "fire.campfire.json", hijack)
    rows = {row["id"]: row for row in api.list_presets()}
    assert rows["fire.campfire"]["source"] == "factory"
    assert any("factory preset" in e["message"] for e in api.preset_errors())
    obj = api.add_effect("fire.candle", resolution="low")
    api.apply_preset(obj, "fire.campfire")
    assert obj.data.piv.extinction * largest_extent(obj) == pytest.approx(
        _factory()["look"]["extinction"]["optical_depth"], rel=1e-3)


# ------------------------------------------------------------------ item 12: what was left out


def test_the_panel_and_the_presets_menu_say_what_was_left_out(addon, user_presets):
    from test_ui import RecordingLayout, draw_all_panels
    from preintegrated_volumes.operators import effects
    _write(user_presets, "broken.json", "{")
    obj = _smoke()
    bpy.context.view_layer.objects.active = obj
    log = draw_all_panels(bpy.context)
    assert ("label", "1 preset file left out (Presets menu)") in log
    menu_log = []
    effects.PIV_MT_presets.draw(type("Menu", (), {"layout": RecordingLayout(menu_log)})(),
                                bpy.context)
    assert any(kind == "label" and "broken.json" in text and "not JSON" in text
               for kind, text in menu_log)


# ------------------------------------------------------------------ item 14: Shift-D


def _duplicate(obj, linked):
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.duplicate(linked=linked) == {"FINISHED"}
    bpy.context.view_layer.update()
    return bpy.context.view_layer.objects.active


def test_a_copied_volume_gets_its_own_ramps_and_a_linked_one_shares(addon, user_presets):
    """Shift-D (Duplicate Data on): the copy's Volume gets its own ramp and emission ramp,
    named after it; editing the copy's ramp, or applying a preset to it, leaves the
    original's pixels as they were. Alt-D (linked) shares the Volume and so the look."""
    from preintegrated_volumes import api
    bpy.context.preferences.edit.use_duplicate_volume = True
    obj = api.add_effect("fire.torch", resolution="low", name="Smoke")   # two ramps
    api.set_ramp(obj, *RED, extinction=6.0)
    pixels = _render()
    copy = _duplicate(obj, linked=False)
    assert copy is not obj and copy.data is not obj.data
    for attribute in ("ramp_tree", "emission_ramp_tree"):
        assert getattr(copy.data.piv, attribute) is not None
        assert getattr(copy.data.piv, attribute) != getattr(obj.data.piv, attribute)
    assert copy.data.piv.ramp_tree.name == ".PIV Ramp " + copy.name
    assert obj.data.piv.ramp_tree.name == ".PIV Ramp " + obj.name
    assert _stops(copy.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp) == \
        _stops(obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp)
    copy.location.x += 10.0                               # out of the camera's view
    api.set_ramp(copy, *BLUE)
    api.apply_preset(copy, "magic.portal")
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(_render(), pixels)
    linked = _duplicate(obj, linked=True)
    assert linked.data == obj.data
    assert obj.data.piv.ramp_tree.name == ".PIV Ramp " + obj.name


# ------------------------------------------------------------------ item 20: the user's names


def test_messages_and_generated_names_follow_the_object(addon, user_presets, tmp_path):
    """A fluid domain 'Smoke Domain' (its mesh is 'Cube...') and an imported fire 'FireSim'
    (its Volume is 'fluid_data_0016'): errors name the object, and the hidden ramp trees and
    the matching material are named after it, following a rename."""
    from pathlib import Path
    from preintegrated_volumes import api
    domain = rh.fluid_domain(tmp_path / "cache")
    assert domain.name == "Smoke Domain" and domain.data.name != "Smoke Domain"
    with pytest.raises(ValueError, match="Smoke Domain: ramp") as caught:
        api.set_ramp(domain, [0.0, 2.0], [(1, 1, 1, 1)] * 2)
    assert domain.data.name not in str(caught.value)
    api.set_ramp(domain, *RED)
    bpy.context.view_layer.update()
    assert domain.data.piv.ramp_tree.name == ".PIV Ramp Smoke Domain"
    cache = Path(__file__).parents[1] / "data" / "mantaflow_fire_r40" / "data"
    assert bpy.ops.piv.import_volume(filepath=str(cache / "fluid_data_0016.vdb")) == \
        {"FINISHED"}
    fire = bpy.context.view_layer.objects.active
    fire.name = "FireSim"
    bpy.context.view_layer.update()
    assert fire.data.name != "FireSim"
    assert fire.data.piv.ramp_tree.name == ".PIV Ramp FireSim"
    with pytest.raises(ValueError, match="FireSim has no 'glow' grid") as caught:
        api.apply_preset(fire, "fire.candle", overrides={"look": {"emission": {"grid": "glow"}}})
    assert fire.data.name not in str(caught.value)
    with pytest.raises(RuntimeError, match="FireSim has no 'glow' grid") as caught:
        _apply_operator_with_override(fire)
    assert "Traceback" not in str(caught.value)
    api.apply_preset(fire, "fire.campfire")
    bpy.context.view_layer.update()
    assert fire.data.piv.emission_ramp_tree.name == ".PIV Emission Ramp FireSim"
    assert bpy.ops.piv.material_create() == {"FINISHED"}
    assert fire.data.materials[0].name == "PIV FireSim"


def _apply_operator_with_override(obj):
    """The Apply Preset operator on a preset whose emission grid the volume lacks."""
    from preintegrated_volumes.blender import presets
    real = presets.find

    def find(package, preset_id):
        preset, path, source = real(package, preset_id)
        preset = json.loads(json.dumps(preset))
        preset["look"]["emission"]["grid"] = "glow"
        return preset, path, source
    presets.find = find
    try:
        bpy.context.view_layer.objects.active = obj
        return bpy.ops.piv.preset_apply(preset="fire.candle")
    finally:
        presets.find = real


def test_an_export_asks_before_replacing_and_carries_only_what_was_checked(addon,
                                                                          user_presets,
                                                                          tmp_path):
    """export_presets refuses to replace a file unless told to; a pack carries the validated
    presets and small PNG thumbnails only: a thumbnail that is a link to another file, or a
    PNG declaring a huge image, stays out of the pack and out of the menu's icons."""
    import struct
    import zlib
    from preintegrated_volumes import api
    from preintegrated_volumes.operators import effects
    obj = _smoke()
    api.save_preset(obj, "Mine")
    api.save_preset(obj, "Huge")
    secret = tmp_path / "secret.txt"
    secret.write_text("not for sharing")
    (user_presets / "user.mine.png").symlink_to(secret)
    ihdr = struct.pack(">2L5B", 60000, 60000, 8, 6, 0, 0, 0)
    (user_presets / "user.huge.png").write_bytes(
        b"\x89PNG\r\n\x1a\n" + struct.pack(">L", 13) + b"IHDR" + ihdr
        + struct.pack(">L", zlib.crc32(b"IHDR" + ihdr)))
    pack = tmp_path / "mine.zip"
    pack.write_text("my notes")
    with pytest.raises(ValueError, match="mine.zip exists: pass overwrite=True"):
        api.export_presets(str(pack))
    assert pack.read_text() == "my notes"
    assert sorted(api.export_presets(str(pack), overwrite=True)) == ["user.huge", "user.mine"]
    assert sorted(zipfile.ZipFile(pack).namelist()) == ["user.huge.json", "user.mine.json"]
    effects.preset_items()
    assert "user.mine" not in effects._previews and "user.huge" not in effects._previews

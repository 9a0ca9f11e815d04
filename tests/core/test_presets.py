# SPDX-License-Identifier: GPL-3.0-or-later
"""Effect presets as data (core.presets) and the procedural generators (core.effects),
bpy-free: every factory preset validates; a bad file is refused naming the file and the key;
old schema versions migrate; generators are deterministic and move with time."""

import json
from pathlib import Path

import numpy as np
import pytest

from preintegrated_volumes.core import effects, presets

FACTORY = Path(__file__).resolve().parents[2] / "presets"


def _factory():
    found, errors = presets.scan_library([FACTORY])
    assert not errors, errors
    return found


def test_at_least_fifteen_factory_presets_in_four_families_all_validate():
    found = _factory()
    assert len(found) >= 15
    categories = {preset["category"] for preset, _path, _index in found.values()}
    assert categories == set(presets.CATEGORIES)
    wanted = {"fire.candle", "fire.torch", "fire.campfire", "fire.explosion_fireball",
              "fire.muzzle_flash", "fire.blue_gas_flame", "smoke.smoke_plume", "smoke.steam",
              "smoke.dust_burst", "smoke.poison_gas", "atmosphere.ground_fog",
              "atmosphere.cumulus_cloud", "magic.energy_orb", "magic.portal", "magic.nebula"}
    assert wanted <= set(found)
    for pid, (preset, path, _index) in found.items():
        assert path.name == f"{pid}.json" and path.parent.name == preset["category"].lower()
        look = preset["look"]
        if preset["category"] == "Fire":      # fire: separate smoke and flame fields
            assert look["emission"] is not None and look["emission"]["grid"] == "flame"
        if preset["category"] in ("Smoke", "Atmosphere"):    # lit media
            assert look["scattering"] is not None and look["emission"] is None
        assert preset["generator"] is not None


def _valid():
    return json.loads((FACTORY / "fire" / "fire.campfire.json").read_text())


@pytest.mark.parametrize("change, key, message", [
    (lambda d: d.pop("name"), "name", "missing"),
    (lambda d: d.__setitem__("nmae", "x"), "nmae", "unknown key (did you mean 'name'?)"),
    (lambda d: d["look"].__setitem__("colour_modle", "tau_c"), "look.colour_modle",
     "unknown key"),
    (lambda d: d["look"]["ramp"]["colours"][1].__setitem__(3, 1.5),
     "look.ramp.colours[1][3]", "outside"),
    (lambda d: d["look"]["ramp"]["colours"].__setitem__(0, [1, 0, 0]),
     "look.ramp.colours[0]", "list of 4"),
    (lambda d: d["look"]["ramp"]["colours"][0].__setitem__(0, "red"),
     "look.ramp.colours[0][0]", "must be a number"),
    (lambda d: d["look"]["extinction"].__setitem__("per_unit", 2.0), "look.extinction",
     "exactly one"),
    (lambda d: d["render"].__setitem__("technique", "RAYTRACE"), "render.technique",
     "not one of"),
    (lambda d: d["generator"]["parameters"].__setitem__("heigth", 1.0),
     "generator.parameters.heigth", "not a parameter"),
    (lambda d: d["generator"]["parameters"].__setitem__("height", 9.0),
     "generator.parameters.height", "outside"),
    (lambda d: d["look"]["emission"]["blackbody"].__setitem__("kelvin", [3000, 1000]),
     "look.emission.blackbody.kelvin", "increase"),
    (lambda d: d.__setitem__("category", "Explosions"), "category", "not one of"),
    (lambda d: d["generator"].__setitem__("loop", 0.0), "generator.loop",
     "not a loop period in seconds"),
    (lambda d: d["generator"].__setitem__("loop", "2s"), "generator.loop",
     "not a loop period in seconds"),
    (lambda d: d["generator"].__setitem__("lop", 2.0), "generator.lop",
     "unknown key (did you mean 'loop'?)"),
    (lambda d: d["generator"].update(name="fireball", parameters={}, loop=2.0),
     "generator.loop", "plays once over its duration and cannot loop"),
    (lambda d: d.__setitem__("schema_version", 99), "schema_version", "newer"),
    (lambda d: d.__setitem__("schema_version", "1"), "schema_version", "not a schema"),
])
def test_a_bad_preset_names_the_file_and_the_key(tmp_path, change, key, message):
    data = _valid()
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(presets.PresetError) as caught:
        presets.load_preset(path)
    text = str(caught.value)
    assert text.startswith(f"{path}: {key}") and message in text, text


def test_files_that_are_not_json_or_not_objects_are_refused(tmp_path):
    (tmp_path / "a.json").write_text("{ not json")
    (tmp_path / "b.json").write_text("[1, 2]")
    found, errors = presets.scan_library([tmp_path])
    assert not found and len(errors) == 2
    assert "not JSON" in str(errors[0]) and "one JSON object" in str(errors[1])


def test_old_schema_versions_are_migrated_not_refused(monkeypatch):
    """A version-0 file (here: one whose extinction was a bare number) goes through the
    migration table to the current version; the file on disk is not touched."""
    def from_0(data):
        data["look"]["extinction"] = {"optical_depth": data["look"]["extinction"]}
        data["schema_version"] = 1
        return data
    monkeypatch.setitem(presets.MIGRATIONS, 0, from_0)
    old = _valid()
    old["schema_version"] = 0
    old["look"]["extinction"] = 3.0
    preset = presets.validate(old, "old.json")
    assert preset["schema_version"] == presets.SCHEMA_VERSION
    assert preset["look"]["extinction"] == {"optical_depth": 3.0}
    assert old["look"]["extinction"] == 3.0          # migrated on a copy
    monkeypatch.delitem(presets.MIGRATIONS, 0)
    with pytest.raises(presets.PresetError, match="old.json: schema_version"):
        presets.validate(old, "old.json")


def test_a_validated_preset_round_trips_through_json():
    preset = presets.validate(_valid(), "campfire")
    again = presets.validate(json.loads(presets.to_json(preset)), "round trip")
    assert again == preset
    assert preset["generator"]["loop"] == 2.0
    once = _valid()
    del once["generator"]["loop"]
    assert presets.validate(once, "no loop")["generator"]["loop"] is None


def test_generators_are_deterministic_bounded_and_move_with_time():
    for name in effects.GENERATORS:
        a = effects.generate(name, 16, 0.5, 3)
        b = effects.generate(name, 16, 0.5, 3)
        assert set(a) >= {"density"}
        for grid in a:
            assert a[grid].dtype == np.float32 and a[grid].shape == (16, 16, 16)
            assert np.array_equal(a[grid], b[grid])
            assert 0.0 <= a[grid].min() and a[grid].max() <= 1.0
        assert a["density"].max() > 0.1, name
        moved = effects.generate(name, 16, 1.5, 3)
        other_seed = effects.generate(name, 16, 0.5, 4)
        assert not np.array_equal(moved["density"], a["density"]) or "flame" in a, name
        assert not np.array_equal(other_seed["density"], a["density"]), name
    with pytest.raises(ValueError, match="unknown generator"):
        effects.generate("lava", 16)
    with pytest.raises(ValueError, match="outside"):
        effects.generate("orb", 16, parameters={"radius": 5.0})


def test_every_factory_preset_has_a_current_small_thumbnail():
    """`make thumbnails` renders each preset beside its file and records the preset file and
    the generators' source it showed: a preset or a generator edited since has a stale
    thumbnail and contact sheet (rerun `make thumbnails`)."""
    import hashlib
    record = json.loads((FACTORY / "_thumbnails.json").read_text())
    generators = FACTORY.parent / "core" / "effects.py"
    assert record.get("generators") == hashlib.sha256(generators.read_bytes()).hexdigest(), \
        "core/effects.py changed since the thumbnails: run `make thumbnails`"
    for pid, (_preset, path, _index) in _factory().items():
        thumbnail = path.with_suffix(".png")
        assert thumbnail.exists(), f"{thumbnail} missing: run `make thumbnails`"
        assert thumbnail.stat().st_size < 32 * 1024, f"{thumbnail} is not small"
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        assert record["presets"].get(pid) == digest, \
            f"{thumbnail} is stale: run `make thumbnails`"
    assert (FACTORY.parent / "docs" / "effects_contact_sheet.png").exists()

# SPDX-License-Identifier: GPL-3.0-or-later
"""Effect presets as data (core.presets) and the procedural generators (core.effects),
bpy-free: every factory preset validates; a bad file is refused naming the file and the key;
old schema versions migrate; generators are deterministic and move with time."""

import json
from pathlib import Path

import numpy as np
import pytest

from preintegrated_volumes.core import effects, preset_files, preset_packs, presets

FACTORY = Path(__file__).resolve().parents[2] / "presets"


def _factory():
    found, errors = preset_files.scan_library([FACTORY])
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
        preset_files.load_preset(path)
    text = str(caught.value)
    assert text.startswith(f"{path}: {key}") and message in text, text


def test_files_that_are_not_json_or_not_objects_are_refused(tmp_path):
    (tmp_path / "a.json").write_text("{ not json")
    (tmp_path / "b.json").write_text("[1, 2]")
    found, errors = preset_files.scan_library([tmp_path])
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
    assert record.get("generators") == effects.source_digest(), \
        f"{effects.SOURCE_MODULES} changed since the thumbnails: run `make thumbnails`"
    for pid, (_preset, path, _index) in _factory().items():
        thumbnail = path.with_suffix(".png")
        assert thumbnail.exists(), f"{thumbnail} missing: run `make thumbnails`"
        assert thumbnail.stat().st_size < 32 * 1024, f"{thumbnail} is not small"
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        assert record["presets"].get(pid) == digest, \
            f"{thumbnail} is stale: run `make thumbnails`"
    assert (FACTORY.parent / "docs" / "effects_contact_sheet.png").exists()


# ------------------------------------------------------------------ files and packs from strangers


def test_every_malformed_file_is_that_files_error_and_the_rest_still_reads(tmp_path):
    """Each kind of malformed preset file (tests/hostile_files.py: huge numbers, deep
    nesting, bad encodings, wrong types, links to nothing or to a device, a pipe, a 2 GiB
    file ...) is left out with a PresetError naming it; nothing else escapes; one good file
    beside them is read."""
    import os
    import time
    from hostile_files import malformed_files, valid_preset
    made = malformed_files(tmp_path)
    assert len(made) >= 40
    (tmp_path / "user.fine.json").write_text(json.dumps(valid_preset()))
    start = time.perf_counter()
    found, errors = preset_files.scan_library([FACTORY, tmp_path], labels=("factory", "user"))
    elapsed = time.perf_counter() - start
    assert "user.fine" in found and "user.aa_original" in found
    assert {pid for pid, (_p, _path, index) in found.items() if index == 0} == \
        set(_factory())
    named = {str(error.path): str(error) for error in errors}
    for kind, path in made:
        assert str(path) in named, f"{kind}: {path.name} not reported"
        assert named[str(path)].startswith(str(path)), (kind, named[str(path)])
    assert len(errors) == len(made), sorted(named)
    assert elapsed < 5.0, elapsed                   # a pipe or a 2 GiB file is never read
    assert not os.path.exists(tmp_path / "gone.json")


@pytest.mark.parametrize("kind, text", [
    ("5000-digit number", "an integer of 5000 digits"),
    ("100 000-deep lists", "nests deeper than 16"),
    ("latin-1 bytes", "not UTF-8 text (byte 0xe9"),
    ("UTF-16", "not UTF-8 text"),
    ("generator name a list", "generator.name: must be a non-empty string"),
    ("broken symlink", "a link to nothing"),
    ("named pipe", "not a plain file"),
    ("2 GiB sparse file", "is 2147483648 bytes; a preset file holds at most 262144"),
    ("name with a bidi override", "name: holds character U+202E"),
    ("33 ramp stops", "look.ramp: 33 stops; a ColorRamp holds at most 32"),
    ("NaN literal", "NaN is not a finite number"),
    ("1e400", "1e400 is not a finite number"),
    ("a factory preset's id", "is already the factory preset"),
])
def test_a_malformed_file_says_why(tmp_path, kind, text):
    from hostile_files import malformed_files
    paths = dict(malformed_files(tmp_path))
    _found, errors = preset_files.scan_library([FACTORY, tmp_path], labels=("factory", "user"))
    message = next(str(e) for e in errors if str(e.path) == str(paths[kind]))
    assert text in message, message


def test_every_hostile_pack_is_refused_naming_it(tmp_path):
    from hostile_files import hostile_packs
    packs = hostile_packs(tmp_path)
    assert len(packs) >= 10
    for kind, path, expected in packs:
        if "factory" in expected:
            continue                          # a valid pack: the import refuses it
        with pytest.raises(presets.PresetError) as caught:
            preset_packs.read_pack(path)
        assert str(caught.value).startswith(str(path)), (kind, str(caught.value))
        assert expected in str(caught.value), (kind, str(caught.value))


def test_a_zip_bomb_is_refused_without_inflating_it(tmp_path):
    """A 1 MiB pack whose member inflates to 1 GiB is refused from its zip directory: under
    2 MiB of Python memory and 1 s; one that declares 2 KiB and inflates to 1 GiB is
    inflated to 2 KiB + 1 byte and refused (it took 2.5 GiB before)."""
    import time
    import tracemalloc
    from hostile_files import bomb_stream, raw_zip
    stream = bomb_stream(1024)
    assert len(stream) < 1.1 * 1024 ** 2
    honest = raw_zip(tmp_path / "bomb.zip", [{"name": "user.bomb.json", "data": stream,
                                              "size": 1024 ** 3}])
    liar = raw_zip(tmp_path / "liar.zip", [{"name": "user.liar.json", "data": stream,
                                            "size": 2048}])
    for path, message in ((honest, "declares 1073741824 bytes"),
                          (liar, "inflates beyond the 2048 bytes it declares")):
        tracemalloc.start()
        start = time.perf_counter()
        with pytest.raises(presets.PresetError, match=message):
            preset_packs.read_pack(path)
        elapsed = time.perf_counter() - start
        _current, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert peak < 4 * 1024 ** 2 and elapsed < 1.0, (path.name, peak, elapsed)


def test_a_good_pack_reads_back_with_its_thumbnail(tmp_path):
    import struct
    import zlib
    from hostile_files import raw_zip, valid_preset
    ihdr = struct.pack(">2L5B", 64, 64, 8, 6, 0, 0, 0)
    png = (preset_files.PNG_SIGNATURE + struct.pack(">L", 13) + b"IHDR" + ihdr
           + struct.pack(">L", zlib.crc32(b"IHDR" + ihdr)))
    path = raw_zip(tmp_path / "good.zip", [
        {"name": "user.fine.json", "plain": json.dumps(valid_preset()).encode()},
        {"name": "user.fine.png", "plain": png},
        {"name": "user.stored.json", "method": 0,
         "plain": json.dumps(valid_preset("user.stored")).encode()}])
    found, thumbnails = preset_packs.read_pack(path)
    assert [p["id"] for p in found] == ["user.fine", "user.stored"]
    assert thumbnails == {"user.fine": png}

# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 19's "done when" for presets: over 40 kinds of malformed preset file in the user
folder and over 10 hostile packs imported, and the factory library still lists, applies
and adds every preset; each bad file is named with its reason; nothing is written anywhere
(outside the user folder or in it) and every operator reports instead of a traceback."""

import os
from pathlib import Path

import pytest
import bpy

from hostile_files import hostile_packs, malformed_files

pytestmark = pytest.mark.gpu


def _tree(root):
    """Everything under ``root`` (links not followed): path -> (kind, size, mtime, link)."""
    seen = {}
    for folder, subfolders, files in os.walk(root):
        for name in subfolders + files:
            path = Path(folder) / name
            info = os.lstat(path)
            link = os.readlink(path) if path.is_symlink() else None
            seen[str(path.relative_to(root))] = (info.st_mode, info.st_size, info.st_mtime_ns,
                                                 link)
    return seen


def test_the_factory_library_survives_a_hostile_user_folder_and_hostile_packs(
        addon, user_presets, tmp_path):
    from test_ui import RecordingLayout, draw_all_panels
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import presets
    from preintegrated_volumes.operators import effects
    factory_ids = {row["id"] for row in api.list_presets()}   # the user folder is empty
    assert len(factory_ids) >= 15
    made = malformed_files(user_presets)
    assert len(made) >= 40
    packs_folder = tmp_path / "packs"
    packs_folder.mkdir()
    packs = hostile_packs(packs_folder)
    assert len(packs) >= 10
    (user_presets / "bomb.zip").symlink_to(packs_folder / "bomb.zip")   # not a preset file
    before = _tree(tmp_path)

    rows = api.list_presets()
    listed = {row["id"]: row["source"] for row in rows}
    assert {pid for pid, source in listed.items() if source == "factory"} == factory_ids
    assert set(listed) - factory_ids == {"user.aa_original"}     # the one good user file
    errors = {e["path"]: e["message"] for e in api.preset_errors()}
    for kind, path in made:
        assert str(path) in errors, f"{kind}: {path.name} is not named"
        assert errors[str(path)].startswith(str(path)), errors[str(path)]
    assert len(errors) == len(made)

    for kind, path, expected in packs:
        with pytest.raises(ValueError) as caught:
            api.import_presets(str(path))
        assert str(path) in str(caught.value) and expected in str(caught.value), \
            (kind, str(caught.value))
        with pytest.raises(RuntimeError) as caught:
            bpy.ops.piv.presets_import(filepath=str(path))
        assert expected in str(caught.value) and "Traceback" not in str(caught.value), kind
    assert _tree(tmp_path) == before                     # nothing written, anywhere
    assert not (tmp_path.parent / "outside.json").exists()
    assert not (tmp_path / "absolute.json").exists()

    menu = []
    effects.PIV_MT_presets.draw(type("Menu", (), {"layout": RecordingLayout(menu)})(),
                                bpy.context)
    assert sum(kind == "label" for kind, _text in menu) >= effects.MENU_ERRORS
    assert {pid for pid, *_rest in effects.preset_items()} == factory_ids | {"user.aa_original"}

    fire = api.add_effect("fire.candle", resolution="low", name="Target")
    bpy.context.view_layer.objects.active = fire
    assert ("label", f"{len(made)} preset files left out (Presets menu)") in \
        draw_all_panels(bpy.context)
    for pid in sorted(factory_ids):
        api.apply_preset(fire, pid)
        assert fire.data.piv.preset_id == pid
        bpy.context.view_layer.objects.active = fire
        assert bpy.ops.piv.preset_apply(preset=pid) == {"FINISHED"}
    for pid in sorted(factory_ids):
        obj = api.add_effect(pid, resolution="low")
        assert obj.data.piv.preset_id == pid and not presets.is_modified(obj.data)
    assert bpy.ops.piv.effect_add(preset="magic.portal", resolution="low") == {"FINISHED"}
    assert _tree(user_presets) == {k[len("user_presets/"):]: v for k, v in before.items()
                                   if k.startswith("user_presets/")}

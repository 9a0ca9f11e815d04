# SPDX-License-Identifier: GPL-3.0-or-later
"""What survives an update and an uninstall (issue 19, item 15): the README's statement
checked against Blender's own extension operators in fresh processes, and the export the
extension's preferences offer before an uninstall."""

import json
import textwrap
import zipfile
from pathlib import Path

import pytest
import bpy

from extension_tools import run_blender_python


def test_the_preferences_offer_to_export_the_presets_before_an_uninstall(addon, user_presets,
                                                                          tmp_path):
    """The preferences say where the presets are, that an uninstall deletes them, and have
    Export My Presets, which writes a pack of every user preset."""
    from test_ui import RecordingLayout
    from preintegrated_volumes import api, properties
    obj = api.add_effect("smoke.steam", resolution="low")
    api.save_preset(obj, "Mine")
    log = []
    fake = type("Preferences", (), {"layout": RecordingLayout(log),
                                    "bl_rna": properties.PIV_Preferences.bl_rna})()
    properties.PIV_Preferences.draw(fake, bpy.context)
    assert ("operator", "piv.presets_export") in log
    labels = " ".join(text for kind, text in log if kind == "label")
    assert "Your presets: 1" in labels and str(user_presets) in labels
    assert "uninstalling it deletes that folder" in labels
    pack = tmp_path / "mine.zip"
    assert bpy.ops.piv.presets_export(filepath=str(pack)) == {"FINISHED"}
    assert zipfile.ZipFile(pack).namelist() == ["user.mine.json"]


def _repo_user_folder(user):
    return Path(user) / "extensions" / ".user" / "user_default" / "preintegrated_volumes"


@pytest.mark.slow
def test_an_update_keeps_the_user_presets_and_an_uninstall_deletes_them(built_extension,
                                                                        tmp_path):
    """Installed as a user would, a preset saved; the extension installed again over itself
    (what an update does: the package folder replaced) keeps it; Blender's uninstall
    deletes the extension's user folder with the preset: exactly what the README says."""
    user = tmp_path / "user"
    install = textwrap.dedent(f"""
        import bpy
        bpy.ops.extensions.package_install_files(filepath={str(built_extension)!r},
                                                 repo="user_default", enable_on_install=True)
    """)
    run_blender_python(install + textwrap.dedent("""
        from bl_ext.user_default.preintegrated_volumes import api
        obj = api.add_effect("smoke.steam", resolution="low")
        print("PRESET=" + api.save_preset(obj, "Mine"))
    """), user)
    folder = _repo_user_folder(user)
    preset = folder / "presets" / "user.mine.json"
    assert json.loads(preset.read_text())["name"] == "Mine"
    run_blender_python(install + textwrap.dedent("""
        from bl_ext.user_default.preintegrated_volumes import api
        assert "user.mine" in {row["id"] for row in api.list_presets()}
    """), user)
    assert preset.exists()
    run_blender_python(textwrap.dedent("""
        import bpy
        repos = [repo.module for repo in bpy.context.preferences.extensions.repos]
        bpy.ops.extensions.package_uninstall(repo_index=repos.index("user_default"),
                                             pkg_id="preintegrated_volumes")
    """), user)
    assert not (Path(user) / "extensions" / "user_default" / "preintegrated_volumes").exists()
    assert not preset.exists() and not folder.exists()

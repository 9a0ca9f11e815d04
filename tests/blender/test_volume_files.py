# SPDX-License-Identifier: GPL-3.0-or-later
"""The files the extension writes, as users meet them: a baked effect and an imported
sequence kept whole by Remove Unused, files another .blend uses kept, a removal that undo
and reopening bring back, the first save (whole sequences, a failed save), the private
folder of an unsaved session and the folders crashed sessions leave, table Images released
with their volume. Files are checked on disk and volumes rendered where they must still
play (docs/design.md §6)."""

import os
import re
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
import bpy

import render_helpers as rh
from addon_loader import REPO_ROOT

pytestmark = pytest.mark.gpu

FRAMES = 5


def _names(folder):
    """The .vdb files directly in ``folder`` (sorted names)."""
    folder = Path(folder)
    return sorted(p.name for p in folder.glob("*.vdb")) if folder.is_dir() else []


def _torch_frames(folder):
    """The baked torch's frames in ``folder`` (``Torch_<6 hex>_<4 digits>.vdb``)."""
    return [n for n in _names(folder) if re.fullmatch(r"Torch_[0-9a-f]{6}_\d{4}\.vdb", n)]


def _user_sequence(folder, stem="my_sim", count=3):
    """The user's own numbered VDB files (not written by the extension): a ball growing
    frame by frame, so every frame draws something different."""
    from preintegrated_volumes.blender.vdb import write_vdb
    folder.mkdir(parents=True, exist_ok=True)
    x = np.linspace(-1.0, 1.0, 12)
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    paths = []
    for n in range(1, count + 1):
        path = folder / f"{stem}_{n:04d}.vdb"
        write_vdb((r < 0.3 + 0.2 * n).astype(np.float32), str(path), 2.0 / 12)
        paths.append(path)
    return paths


def _camera():
    rh.place_camera((0.0, -8.0, 0.0), target=(0.0, 0.0, 0.0), ortho_scale=5.0)


def _frames(obj, frames):
    """Alpha images of ``obj`` alone at ``frames`` (the other volumes hidden)."""
    scene = bpy.context.scene
    hidden = [o for o in scene.objects if o.type == "VOLUME" and o is not obj
              and not o.hide_render]
    for other in hidden:
        other.hide_render = True
    try:
        images = []
        for frame in frames:
            scene.frame_set(frame)
            images.append(rh.render(24, 24)[0][..., 3].copy())
        return images
    finally:
        for other in hidden:
            other.hide_render = False


def _torch(frames=FRAMES):
    from preintegrated_volumes import api
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    torch = api.add_effect("fire.torch", resolution=12, name="Torch")
    api.bake_effect(torch, 1, frames)     # the scene's range (by default: one whole loop)
    return torch


def _import(path):
    assert bpy.ops.piv.import_volume(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    obj.location = (0.0, 0.0, 0.0)
    obj.data.piv.extinction = 4.0
    return obj


def _delete(obj):
    """What the artist's X in the viewport does: the object goes, its data stays as an
    orphan until the file is saved and reopened."""
    bpy.data.objects.remove(obj)


def test_remove_unused_keeps_every_frame_a_sequence_plays(addon, tmp_path):
    """A baked effect (5 frames) and the user's own my_sim_0001…0003 imported as a
    sequence keep every frame; the effect's pre-bake file and a deleted volume's file,
    both written by the extension and played by nothing, are what Remove Unused takes."""
    from preintegrated_volumes import api
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    folder = tmp_path / "piv_volumes"
    torch = _torch()
    sim = _import(_user_sequence(folder)[0])
    assert sim.data.is_sequence and sim.data.frame_duration == 3
    gone = api.add_volume(np.ones((2, 2, 2), np.float32), name="Gone")
    gone_file = os.path.basename(gone.data.filepath)
    _delete(gone)
    bpy.ops.wm.save_mainfile()
    torch_frames = _torch_frames(folder)
    assert len(torch_frames) == FRAMES
    pre_bake = [n for n in _names(folder) if n.startswith("Torch_") and n not in torch_frames]
    assert len(pre_bake) == 1

    assert bpy.ops.piv.volume_files_clean("EXEC_DEFAULT") == {"FINISHED"}
    left = _names(folder)
    assert [n for n in torch_frames if n not in left] == []
    assert [n for n in ("my_sim_0001.vdb", "my_sim_0002.vdb", "my_sim_0003.vdb")
            if n not in left] == []
    assert gone_file not in left and pre_bake[0] not in left
    _camera()
    torch_images = _frames(torch, range(1, FRAMES + 1))
    assert all(image.max() > 0.05 for image in torch_images)
    assert np.abs(torch_images[0] - torch_images[-1]).max() > 2 / 255
    sim_images = _frames(sim, (1, 2, 3))
    coverage = [int((image > 0.05).sum()) for image in sim_images]
    assert 0 < coverage[0] < coverage[1] < coverage[2], coverage


def test_remove_unused_keeps_what_another_blend_uses_and_undo_brings_files_back(
        addon, tmp_path):
    """Fog is shared with other.blend (saved as a copy in the same folder), Smoke is only
    this file's. With both deleted, Remove Unused lists Smoke's file alone and moves it into
    piv_volumes/removed/ (nothing is deleted); Ctrl-Z brings Smoke back and its file with
    it, and so does Ctrl-Z of the removal itself."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import volume_files
    scene_blend, other_blend = tmp_path / "scene.blend", tmp_path / "other.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_blend))
    fog = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    smoke = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Smoke")
    fog_file, smoke_file = (bpy.path.abspath(o.data.filepath) for o in (fog, smoke))
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.save_as_mainfile(filepath=str(other_blend))   # other.blend: Fog and Smoke
    _delete(bpy.data.objects["Smoke"])                        # other.blend: Fog only
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(scene_blend))
    bpy.ops.ed.undo_push(message="opened")
    _delete(bpy.data.objects["Fog"])
    _delete(bpy.data.objects["Smoke"])
    bpy.data.orphans_purge()                 # File > Clean Up > Purge Unused Data
    bpy.ops.ed.undo_push(message="deleted")

    assert bpy.ops.piv.volume_files_clean("EXEC_DEFAULT") == {"FINISHED"}
    bpy.ops.ed.undo_push(message="Remove Unused Volume Files")
    assert os.path.isfile(fog_file) and not os.path.exists(smoke_file)
    removed = list((tmp_path / "piv_volumes" / "removed").glob("*/" + Path(smoke_file).name))
    assert len(removed) == 1                                 # recoverable: moved, not deleted

    assert volume_files.unused_files().files == []
    bpy.ops.ed.undo()                                        # undo the removal
    assert os.path.isfile(smoke_file)
    bpy.ops.ed.redo()
    assert not os.path.exists(smoke_file)
    bpy.ops.ed.undo()
    bpy.ops.ed.undo()                                        # undo the deletion
    assert os.path.isfile(smoke_file) and "Smoke" in bpy.data.objects
    _camera()
    bpy.data.objects["Fog"].hide_render = True
    bpy.data.objects["Smoke"].data.piv.extinction = 2.0
    assert rh.render(8, 8)[0][4, 4, 3] > 0.5


def test_reopening_a_file_whose_files_were_removed_brings_them_back(addon, tmp_path):
    """The .blend1 backup Blender keeps still plays Fog after Fog was deleted, saved and
    its file removed: opening the backup brings the file back from piv_volumes/removed/."""
    from preintegrated_volumes import api
    bpy.context.preferences.filepaths.save_version = 1
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    bpy.ops.wm.save_mainfile()
    fog_file = bpy.path.abspath(bpy.data.volumes["Fog"].filepath)
    _delete(bpy.data.objects["Fog"])
    bpy.ops.wm.save_mainfile()
    assert (tmp_path / "scene.blend1").is_file()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "scene.blend"))
    assert bpy.ops.piv.volume_files_clean("EXEC_DEFAULT") == {"FINISHED"}
    assert not os.path.exists(fog_file)
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "scene.blend1"))
    assert os.path.isfile(fog_file)
    _camera()
    bpy.data.volumes["Fog"].piv.extinction = 2.0
    assert rh.render(8, 8)[0][4, 4, 3] > 0.5


def test_files_the_extension_did_not_write_are_never_removed(addon, tmp_path):
    """The user's own VDBs in //piv_volumes, played by nothing, stay: Remove Unused only
    takes files the extension wrote for this .blend."""
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    mine = _user_sequence(tmp_path / "piv_volumes", stem="keep_me", count=2)
    (tmp_path / "piv_volumes" / "notes.vdb").write_bytes(b"not even a VDB")
    bpy.ops.piv.volume_files_clean("EXEC_DEFAULT")
    assert all(p.is_file() for p in mine) and (tmp_path / "piv_volumes" / "notes.vdb").is_file()
    from preintegrated_volumes.blender import volume_files
    assert volume_files.unused_files().files == []


def test_the_confirmation_lists_the_files(addon, tmp_path):
    from preintegrated_volumes import api
    from preintegrated_volumes.operators import volume_files as ops
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    torch = _torch(frames=3)
    obj = api.add_volume(np.ones((2, 2, 2), np.float32), name="Gone")
    name = os.path.basename(obj.data.filepath)
    _delete(obj)
    _delete(torch)
    lines = ops.confirmation_lines()
    text = "\n".join(lines)
    assert name in text
    assert "Torch_" in text and "(3 files)" in text          # a sequence: one line
    assert "removed" in text                                  # where the files go


def test_a_sequence_baked_before_the_first_save_moves_whole(addon, tmp_path):
    """Unsaved: a torch baked over 3 frames. The first save moves every frame beside the
    .blend (none is left in the temporary folder), and the reopened file plays all three."""
    torch = _torch(frames=3)
    temporary = os.path.dirname(bpy.path.abspath(torch.data.filepath))
    _camera()
    before = _frames(torch, (1, 2, 3))
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot" / "scene.blend"))
    assert torch.data.filepath.startswith("//piv_volumes/")
    frames = _torch_frames(tmp_path / "shot" / "piv_volumes")
    assert len(frames) == 3
    assert not [n for n in _names(temporary) if n in frames]
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "shot" / "scene.blend"))
    after = _frames(bpy.data.objects["Torch"], (1, 2, 3))
    for a, b in zip(before, after):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_a_failed_save_leaves_the_session_working(addon, tmp_path):
    """The save fails (the path is a folder): nothing moves, the volumes still point at
    their files and render; the next good save then moves everything."""
    from preintegrated_volumes import api
    fog = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    torch = _torch(frames=2)
    paths = {o.name: o.data.filepath for o in (fog, torch)}
    (tmp_path / "folder.blend").mkdir()
    with pytest.raises(RuntimeError):
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "folder.blend"))
    with pytest.raises(RuntimeError):        # in a new folder: the folders made go again
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "new" / "piv_volumes"))
    assert not (tmp_path / "new").exists()
    assert {o.name: o.data.filepath for o in (fog, torch)} == paths
    assert all(os.path.isfile(bpy.path.abspath(p)) for p in paths.values())
    assert not (tmp_path / "piv_volumes").exists() or not _names(tmp_path / "piv_volumes")
    _camera()
    assert all(image.max() > 0.05 for image in _frames(torch, (1, 2)))
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    assert len(_names(tmp_path / "piv_volumes")) == 3


def test_files_that_cannot_be_placed_stay_where_they_are(addon, tmp_path, capfd):
    """//piv_volumes cannot be made (a file of that name is there): nothing is half-moved,
    the volumes keep playing their files, and the save says why."""
    from preintegrated_volumes import api
    torch = _torch(frames=2)
    files = [bpy.path.abspath(torch.data.filepath)]
    (tmp_path / "piv_volumes").write_text("a file, not a folder")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    assert "could not place the volume files" in capfd.readouterr().out
    assert os.path.normpath(bpy.path.abspath(torch.data.filepath)) == files[0]
    assert os.path.isfile(files[0])
    _camera()
    assert all(image.max() > 0.05 for image in _frames(torch, (1, 2)))


def test_save_copy_gives_the_copy_its_own_files(addon, tmp_path):
    """"Save Copy" of an unsaved session: the copy gets its files beside it (relative), the
    session keeps playing its own, and saving the session next to the copy later overwrites
    none of the copy's files."""
    from preintegrated_volumes import api
    obj = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    session_path = obj.data.filepath
    name = os.path.basename(session_path)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "copy.blend"), copy=True)
    assert not bpy.data.filepath
    assert obj.data.filepath == session_path and os.path.isfile(session_path)
    assert (tmp_path / "piv_volumes" / name).is_file()
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=4.0)
    obj.data.piv.extinction = 1.0
    assert rh.render(8, 8)[0][4, 4, 3] > 0.1
    copy_bytes = (tmp_path / "piv_volumes" / name).read_bytes()
    api.add_volume(np.zeros((4, 4, 4), np.float32), name="Fog2")
    obj.data.piv.extinction = 3.0
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "main.blend"))
    assert (tmp_path / "piv_volumes" / name).read_bytes() == copy_bytes
    assert os.path.isfile(bpy.path.abspath(obj.data.filepath))
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "copy.blend"))
    assert bpy.data.volumes["Fog"].filepath == "//piv_volumes/" + name


def test_undo_past_the_first_save_finds_the_moved_files(addon, tmp_path):
    """Undo to a step before the first save restores the old (temporary) path; the volume
    then plays the file where the save moved it."""
    from preintegrated_volumes import api
    bpy.ops.ed.undo_push(message="start")
    fog = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    fog.data.piv.extinction = 2.0
    bpy.ops.ed.undo_push(message="add")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    bpy.context.scene.frame_current = 3
    bpy.ops.ed.undo_push(message="frame")
    bpy.ops.ed.undo()
    path = bpy.path.abspath(bpy.data.volumes["Fog"].filepath)
    assert os.path.isfile(path)
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=4.0)
    assert rh.render(8, 8)[0][4, 4, 3] > 0.5


# ------------------------------------------------------------------ the unsaved session's folder

def test_the_unsaved_folder_is_private_and_a_planted_link_is_not_followed(addon, tmp_path):
    """Another user of the machine plants a link where a session's folder used to be (a
    fixed, guessable path in the shared temp folder): the session writes into a private
    folder of its own (0700, unguessable), never through the link."""
    from preintegrated_volumes import api
    victim = tmp_path / "victim"
    victim.mkdir()
    shared = Path(tempfile.gettempdir()) / "preintegrated_volumes"
    shared.mkdir(exist_ok=True)
    planted = shared / f"unsaved-{os.getpid()}"
    if planted.is_symlink() or not planted.exists():
        if planted.is_symlink():
            planted.unlink()
        planted.symlink_to(victim, target_is_directory=True)
    try:
        obj = api.add_volume(np.ones((2, 2, 2), np.float32), name="Fog")
        folder = Path(bpy.path.abspath(obj.data.filepath)).parent
        assert list(victim.iterdir()) == []
        assert not folder.is_symlink() and folder.resolve() == folder
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
        assert folder.parent == Path(tempfile.gettempdir())
        assert str(os.getpid()) not in folder.name                 # not guessable
    finally:
        if planted.is_symlink():
            planted.unlink()


def test_a_link_inside_the_unsaved_folder_is_not_followed_on_save(addon, tmp_path):
    """A volume pointing at a link in the session's folder (to a file outside it): the first
    save moves the session's own files, not what the link points at."""
    from preintegrated_volumes import api
    outside = tmp_path / "outside.vdb"
    _user_sequence(tmp_path / "src", count=1)[0].rename(outside)
    fog = api.add_volume(np.ones((2, 2, 2), np.float32), name="Fog")
    link = Path(bpy.path.abspath(fog.data.filepath)).parent / "link.vdb"
    link.symlink_to(outside)
    other = api.add_volume(np.ones((2, 2, 2), np.float32), name="Linked")
    other.data.filepath = str(link)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot" / "scene.blend"))
    assert outside.is_file() and link.is_symlink()
    assert os.path.normpath(bpy.path.abspath(other.data.filepath)) == str(link)
    assert not (tmp_path / "shot" / "piv_volumes" / "link.vdb").exists()


CRASHING_SESSION = textwrap.dedent("""
    import os, sys, time
    sys.path[:0] = [TESTS, TOOLS]
    import numpy as np
    import bpy
    from addon_loader import load_addon
    module = load_addon()
    from preintegrated_volumes.blender import session_folder
    session_folder.remove_stale = lambda: []   # these sessions start together: only the
    module.register()                          # test's own start-up cleans up
    from preintegrated_volumes import api
    obj = api.add_volume(np.ones((2, 2, 2), np.float32), name="Fog")
    print("FOLDER", os.path.dirname(bpy.path.abspath(obj.data.filepath)), os.getpid(), flush=True)
    if MODE == "crash":
        os._exit(1)                     # no atexit: what a crash or a kill leaves
    sys.stdin.readline()                # alive until told
""")


def _session(mode, user, temporary=None):
    script = (CRASHING_SESSION.replace("TESTS", repr(str(REPO_ROOT / "tests")))
              .replace("TOOLS", repr(str(REPO_ROOT / "tools"))).replace("MODE", repr(mode)))
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    if temporary is not None:
        env["TMPDIR"] = str(temporary)
    process = subprocess.Popen([sys.executable, "-c", script], env=env, text=True,
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE)
    for line in process.stdout:
        if line.startswith("FOLDER"):
            _tag, folder, pid = line.split()
            return process, Path(folder), int(pid)
    raise AssertionError(process.stderr.read()[-2000:])


@pytest.mark.slow
def test_start_up_removes_folders_of_crashed_sessions_only(tmp_path, monkeypatch):
    """Two sessions crash, one is still running: at start-up the crashed sessions' folders
    go, except one whose Blender auto-save still exists (File > Recover > Auto Save needs
    its volumes); the running session's folder stays. The sessions use a temporary folder
    of the test's own: any Blender starting elsewhere on the machine would (rightly) clear
    the crashed ones from the shared one first."""
    from addon_loader import load_addon
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    crashed, crashed_folder, _pid = _session("crash", tmp_path / "u1", temporary)
    crashed.wait(timeout=60)
    recoverable, recoverable_folder, recoverable_pid = _session("crash", tmp_path / "u2",
                                                                temporary)
    recoverable.wait(timeout=60)
    autosave = Path(bpy.app.tempdir).parent / f"{recoverable_pid}_autosave.blend"
    autosave.write_bytes(b"BLENDER")
    running, running_folder, _pid = _session("run", tmp_path / "u3", temporary)
    base = Path(tempfile.gettempdir())
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("mine")
    planted = base / f"piv-unsaved-planted{os.getpid()}"     # a link to someone's folder
    planted.symlink_to(victim, target_is_directory=True)
    stranger = base / f"piv-unsaved-stranger{os.getpid()}"   # another user's (no lock)
    stranger.mkdir()
    os.chown(stranger, 65534, 65534)
    try:
        assert crashed_folder.is_dir() and recoverable_folder.is_dir()
        assert crashed_folder.parent == running_folder.parent == temporary
        bpy.ops.wm.read_factory_settings(use_empty=True)
        module = load_addon()
        module.register()                                    # what start-up does
        module.unregister()
        assert not crashed_folder.exists()
        assert recoverable_folder.is_dir() and running_folder.is_dir()
        assert list(running_folder.glob("*.vdb"))
        assert planted.is_symlink() and (victim / "precious.txt").read_text() == "mine"
        assert stranger.is_dir()
    finally:
        planted.unlink()
        stranger.rmdir()
        autosave.unlink()
        running.stdin.write("\n")
        running.stdin.flush()
        running.wait(timeout=60)
    assert not running_folder.exists()                       # its own exit removes it
    import shutil
    shutil.rmtree(recoverable_folder, ignore_errors=True)


# ------------------------------------------------------------------ table Images

def test_a_deleted_volumes_table_images_are_not_saved(addon, tmp_path):
    """Tables baked into Images go with their volume: deleted and saved, the reopened
    file holds none of them (and is as small as one that never had them); a kept volume
    keeps its Images across save and reopen."""
    from preintegrated_volumes import api
    keep = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Keep")
    gone = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Gone")
    for obj in (keep, gone):
        bpy.context.view_layer.objects.active = obj
        obj.data.piv.table_size = "512"
        assert bpy.ops.piv.table_bake() == {"FINISHED"}
    _delete(gone)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "scene.blend"))
    tables = sorted(i.name for i in bpy.data.images if i.name.startswith("PIV "))
    assert tables == ["PIV Table Keep"]
    assert bpy.data.volumes["Keep"].piv.table_image.packed_file is not None
    _delete(bpy.data.objects["Keep"])
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "scene.blend"))
    assert not [i.name for i in bpy.data.images if i.name.startswith("PIV ")]
    assert (tmp_path / "scene.blend").stat().st_size < 512 * 512 * 16 / 4


# ------------------------------------------------------------------ what a volume plays

@pytest.mark.parametrize("mode", ["CLIP", "EXTEND", "REPEAT", "PING_PONG"])
def test_played_files_are_the_files_blender_plays(addon, tmp_path, mode):
    """The one answer to "which files does this volume play" (Remove Unused, the first
    save, packing) is exactly the set of files Blender's evaluated volume plays over the
    timeline, in every sequence mode."""
    from preintegrated_volumes.blender.frame_files import played_files
    paths = _user_sequence(tmp_path / "sim", count=20)
    obj = _import(paths[0])
    volume = obj.data
    volume.sequence_mode = mode
    volume.frame_start, volume.frame_offset, volume.frame_duration = 3, 2, 12
    scene = bpy.context.scene
    blender = set()
    for frame in range(-30, 60):
        scene.frame_set(frame)
        path = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.grids.frame_filepath
        if path:
            blender.add(os.path.normpath(bpy.path.abspath(path)))
    ours = set(played_files(obj))
    assert blender == ours - {str(paths[0])}        # plus the file it names itself
    assert len(ours) == 13


# ------------------------------------------------------------------ packing for a farm

def _packable_scene(tmp_path):
    """scene.blend in project/: a torch baked over 3 frames (//piv_volumes), the user's
    my_sim sequence imported from outside the project (an absolute path), and a Mantaflow
    domain whose cache is //cache."""
    import shutil
    project, outside = tmp_path / "project", tmp_path / "sims"
    shutil.copytree(Path(__file__).parents[1] / "data" / "mantaflow_fire_r40", project / "cache")
    domain = rh.fluid_domain(project / "cache", frames=(1, 3), remove_lights=True)
    domain.location = (0.0, 0.0, -1.0)
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    for obj in [o for o in bpy.data.objects if o.type == "MESH" and o is not domain]:
        bpy.data.objects.remove(obj)
    bpy.ops.wm.save_as_mainfile(filepath=str(project / "scene.blend"))
    torch = _torch(frames=3)
    torch.location = (-1.2, 0.0, 0.0)
    sim = _import(_user_sequence(outside)[0])
    sim.location = (1.2, 0.0, 0.0)
    sim.data.filepath = str(outside / "my_sim_0001.vdb")      # linked by absolute path
    bpy.ops.wm.save_mainfile()
    return project, outside


def test_pack_for_farm_copies_every_frame_with_relative_paths(addon, tmp_path):
    """The packed folder holds the .blend, all 3 torch frames, all 3 of the outside
    sequence's and the fluid cache; its paths are relative and inside the pack; with the
    project and the outside files gone it renders the same 3 frames."""
    import shutil
    from preintegrated_volumes import api
    project, outside = _packable_scene(tmp_path)
    rh.place_camera((0.0, -9.0, 0.0), target=(0.0, 0.0, 0.0), ortho_scale=6.0)
    bpy.ops.wm.save_mainfile()
    scene = bpy.context.scene
    before = []
    for frame in (1, 2, 3):
        scene.frame_set(frame)
        before.append(rh.render(32, 32)[0])
    session_paths = sorted(v.filepath for v in bpy.data.volumes)
    packed = api.pack_for_farm(str(tmp_path / "pack"))
    assert sorted(v.filepath for v in bpy.data.volumes) == session_paths   # session as it was
    assert packed["missing"] == []
    pack = tmp_path / "pack"
    assert len(_torch_frames(pack / "piv_volumes")) == 3
    outside_copy = pack / "_outside_project" / str(outside).lstrip("/")
    assert _names(outside_copy) == ["my_sim_0001.vdb", "my_sim_0002.vdb", "my_sim_0003.vdb"]
    assert len(list((pack / "cache" / "data").glob("fluid_data_*.vdb"))) == 16
    shutil.rmtree(project)
    shutil.rmtree(outside)
    bpy.ops.wm.open_mainfile(filepath=packed["blend"])
    for volume in bpy.data.volumes:
        assert volume.filepath.startswith("//") and ".." not in volume.filepath, volume.filepath
    domain = next(o for o in bpy.data.objects if o.name.startswith("Smoke Domain"))
    cache = domain.modifiers["Fluid"].domain_settings.cache_directory
    assert cache.startswith("//") and ".." not in cache, cache
    scene = bpy.context.scene
    for frame, expected in zip((1, 2, 3), before):
        scene.frame_set(frame)
        np.testing.assert_allclose(rh.render(32, 32)[0], expected, atol=1e-5)
    assert np.abs(before[0] - before[2]).max() > 2 / 255     # the frames differ


def test_pack_for_farm_refuses_a_folder_with_files(addon, tmp_path):
    from preintegrated_volumes import api
    (tmp_path / "project").mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "project" / "scene.blend"))
    (tmp_path / "pack").mkdir()
    (tmp_path / "pack" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty"):
        api.pack_for_farm(str(tmp_path / "pack"))
    assert (tmp_path / "pack" / "notes.txt").read_text() == "mine"
    with pytest.raises(ValueError, match="own folder"):
        api.pack_for_farm(str(tmp_path / "project"))
    with pytest.raises(RuntimeError, match="not empty"):      # the operator reports it
        bpy.ops.piv.pack_for_farm(directory=str(tmp_path / "pack"))
    assert sorted(os.listdir(tmp_path / "pack")) == ["notes.txt"]


# ------------------------------------------------------------- the whole story, fresh processes

SESSION = textwrap.dedent("""
    import os, sys, re
    sys.path[:0] = [TESTS, TOOLS]
    import numpy as np
    import bpy
    from addon_loader import load_addon
    load_addon().register()
    import render_helpers as rh
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import volume_files
    PROJECT = PROJECT_DIR

    def render(name):
        rh.png_output(bpy.context.scene, 32, f"//{name}/frame_####")
        bpy.ops.render.render(animation=True)

    def plays():
        from preintegrated_volumes.blender.frame_files import played_files
        return sorted({p for v in bpy.data.volumes if v.users for p in played_files(v)})
""")

ARTIST = textwrap.dedent("""
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 5
    # unsaved: the torch is baked into the session's temporary folder
    torch = api.add_effect("fire.torch", resolution=12, name="Torch")
    torch.location = (-1.5, 0.0, 0.0)
    api.bake_effect(torch, 1, 5)
    assert bpy.ops.piv.import_volume(filepath=os.path.join(PROJECT, "piv_volumes",
                                                           "my_sim_0001.vdb")) == {"FINISHED"}
    sim = bpy.context.view_layer.objects.active
    sim.location, sim.data.piv.extinction = (1.5, 0.0, 0.0), 4.0
    for name, z in (("Fog", 1.5), ("Smoke", -1.5)):
        obj = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name=name, voxel_size=0.2)
        obj.location = (0.0, 0.0, z)
    rh.place_camera((0.0, -9.0, 0.0), target=(0.0, 0.0, 0.0), ortho_scale=6.0)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(PROJECT, "scene.blend"))
    render("reference_scene")
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(PROJECT, "other.blend"))
    for name in ("my_sim", "Smoke"):                  # other.blend plays Torch and Fog
        bpy.data.objects.remove(bpy.data.objects[name])
    bpy.ops.wm.save_mainfile()
    render("reference_other")
""")

EDITOR = textwrap.dedent("""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(PROJECT, "scene.blend"))
    before = plays()
    bpy.ops.ed.undo_push(message="opened")
    for name in ("Torch", "Smoke"):
        bpy.data.objects.remove(bpy.data.objects[name])
    bpy.ops.ed.undo_push(message="deleted")
    assert bpy.ops.piv.volume_files_clean("EXEC_DEFAULT") == {"FINISHED"}
    bpy.ops.ed.undo_push(message="removed")
    root = volume_files.removed_root()
    print("MOVED", sorted(n for b in os.listdir(root) for n in os.listdir(os.path.join(root, b))))
    print("LEFT", sorted(os.listdir(os.path.join(PROJECT, "piv_volumes"))))
    bpy.ops.ed.undo()
    bpy.ops.ed.undo()
    assert plays() == before and all(os.path.isfile(p) for p in before), before
    render("after_undo")
    assert bpy.ops.piv.volume_files_clean("EXEC_DEFAULT") == {"CANCELLED"}   # all played
    bpy.ops.wm.save_mainfile()
""")

CHECK = textwrap.dedent("""
    for blend in ("scene", "other"):
        bpy.ops.wm.open_mainfile(filepath=os.path.join(PROJECT, blend + ".blend"))
        missing = [p for p in plays() if not os.path.isfile(p)]
        print("PLAYS", blend, len(plays()), "MISSING", missing)
        render("reopened_" + blend)
""")


def _fresh(script, tmp_path, project):
    from extension_tools import run_blender_python
    prefix = (SESSION.replace("TESTS", repr(str(REPO_ROOT / "tests")))
              .replace("TOOLS", repr(str(REPO_ROOT / "tools")))
              .replace("PROJECT_DIR", repr(str(project))))
    return run_blender_python(prefix + script, tmp_path / "user").stdout


def _png_frames(folder, count=5):
    images = []
    for n in range(1, count + 1):
        image = bpy.data.images.load(str(folder / f"frame_{n:04d}.png"))
        images.append(np.array(image.pixels[:], np.float32).reshape(32, 32, 4))
        bpy.data.images.remove(image)
    return images


@pytest.mark.slow
def test_save_reopen_undo_remove_unused_reopen_keeps_every_played_file(addon, tmp_path):
    """scene.blend plays a torch baked before the first save (5 frames), the artist's own
    my_sim_0001…0003 in //piv_volumes imported as a sequence, Fog and Smoke; other.blend,
    in the same folder, plays the torch and Fog. Reopened in a fresh process: the torch and
    Smoke deleted, Remove Unused, undo twice, Remove Unused again, save. Reopened in another
    fresh process, each .blend finds every file it plays and renders its 5 frames as
    before. Only Smoke's file was moved (into piv_volumes/removed/), and undo brought it
    back."""
    project = tmp_path / "project"
    _user_sequence(project / "piv_volumes")
    _fresh(ARTIST, tmp_path, project)
    folder = project / "piv_volumes"
    written = _names(folder)
    assert len(_torch_frames(folder)) == 5 and len(written) == 5 + 3 + 2
    smoke = next(n for n in written if n.startswith("Smoke_"))
    out = _fresh(EDITOR, tmp_path, project)
    assert re.search(r"MOVED (\[.*\])", out).group(1) == repr([smoke])
    left = re.search(r"LEFT (\[.*\])", out).group(1)
    assert all(n in left for n in _torch_frames(folder))      # other.blend plays the torch
    assert all(f"my_sim_000{n}.vdb" in left for n in (1, 2, 3))   # not the extension's
    out = _fresh(CHECK, tmp_path, project)
    assert "PLAYS scene 10 MISSING []" in out and "PLAYS other 6 MISSING []" in out, out
    assert _names(folder) == written
    for blend in ("scene", "other"):
        reference = _png_frames(project / f"reference_{blend}")
        for frame, (a, b) in enumerate(zip(reference, _png_frames(project / f"reopened_{blend}"))):
            assert np.abs(a - b).max() <= 1 / 255, (blend, frame + 1)
            assert a[..., 3].max() > 0.05
    for a, b in zip(_png_frames(project / "reference_scene"), _png_frames(project / "after_undo")):
        assert np.abs(a - b).max() <= 1 / 255


def test_undo_brings_a_deleted_volume_back_with_its_table_images(addon, tmp_path):
    """Deleted and saved (its Images let go), then Ctrl-Z: the volume is back with its
    baked Images, and the next save keeps them."""
    from preintegrated_volumes import api
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    obj = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.piv.table_bake() == {"FINISHED"}
    bpy.ops.ed.undo_push(message="baked")
    _delete(obj)
    bpy.ops.ed.undo_push(message="deleted")
    bpy.ops.wm.save_mainfile()
    bpy.ops.ed.undo()
    image = bpy.data.volumes["Fog"].piv.table_image
    assert "Fog" in bpy.data.objects and image is not None and image.packed_file is not None
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "scene.blend"))
    assert bpy.data.volumes["Fog"].piv.table_image.name == "PIV Table Fog"

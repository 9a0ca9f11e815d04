# SPDX-License-Identifier: GPL-3.0-or-later
"""The VDB files the extension writes (``api.add_volume``, ``add_effect``, ``bake_effect``,
NPY/RAW/NRRD/TIFF imports): where they live, which of them this .blend owns, moving an
unsaved session's files on its first save, and removing unused ones so that undo and
reopening bring them back (docs/design.md §6).

- A saved .blend: ``//piv_volumes/`` beside it, linked by relative paths.
- An unsaved session: its private folder (``session_folder``). Each save copies (or hard
  links) the files its volumes play there beside the .blend being written and repoints the
  volumes before the file is written (``save_pre``); the originals go only once the save
  succeeded (``save_post``); a failed save (``save_post_fail``) puts every path back. "Save
  Copy" gives the copy its own files and leaves the session as it was.
- Ownership: the record (a Text datablock saved in the .blend) names the files written for
  this .blend (by file name in its ``piv_volumes`` and the .blend's name). "Save As" keeps
  the record, so a file saved under another name owns none of its ancestor's files.
- Remove Unused moves the owned files that no volume of this file plays, and no .blend in
  the same folder plays, into ``piv_volumes/removed/<date_time>/``. A volume that undo or
  opening a file brings back gets its files back from there; undoing the removal itself
  brings its files back too.

Which files a volume plays (a sequence whole) is ``frame_files.played_files``'s answer.
"""

import atexit
from dataclasses import dataclass, field
import json
import os
import shutil
import stat
import time
import uuid

import bpy

from ..core.file_sequence import frame_parts
from . import session_folder
from .frame_files import played_files, volume_datablock_files

FOLDER = "piv_volumes"
REMOVED = "removed"
RECORD_NAME = ".PIV Volume Files"       # a leading dot keeps it out of the Text editor's list
RECORD_FORMAT = 1


def project_folder(blend=None):
    """``piv_volumes`` beside ``blend`` (default: the open .blend)."""
    return os.path.join(os.path.dirname(os.path.abspath(blend or bpy.data.filepath)), FOLDER)


def unsaved_directory():
    """The unsaved session's folder (made if needed)."""
    return session_folder.folder()


def output_directory():
    """Where a new generated VDB goes now (created if needed)."""
    if bpy.data.filepath:
        directory = project_folder()
        os.makedirs(directory, exist_ok=True)
        return directory
    return session_folder.folder()


def link_path(path):
    """The path a Volume should store for ``path``: relative once the .blend is saved."""
    if bpy.data.filepath:
        try:
            return bpy.path.relpath(path)
        except ValueError:   # another drive on Windows
            return path
    return path


def _key(path):
    return os.path.normcase(os.path.normpath(os.path.abspath(path)))


def _regular_file(path):
    """``path`` is a file itself (not a link, not a folder)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _blend_name(blend=None):
    blend = bpy.data.filepath if blend is None else blend
    return os.path.basename(blend) if blend else ""


# ------------------------------------------------------------------------------------------
# the ownership record

# Files written in this process: absolute path -> the .blend name they were written for ("":
# unsaved). Undo can take an entry out of the record (a Text datablock); this cannot.
_written = {}


def _record_text(create=False):
    text = bpy.data.texts.get(RECORD_NAME)
    if (text is None or text.library is not None) and create:
        text = bpy.data.texts.new(RECORD_NAME)
        text.use_fake_user = True
    return text if text is not None and text.library is None else None


def read_record():
    """{"files": {file name: .blend name}, "removed": [batch folder names]}; an edited or
    broken record owns nothing (so nothing is removed)."""
    text = _record_text()
    record = {"files": {}, "removed": []}
    if text is None:
        return record
    try:
        data = json.loads(text.as_string())
        files = data.get("files", {})
        removed = data.get("removed", [])
        if isinstance(files, dict):
            record["files"] = {str(k): str(v) for k, v in files.items()
                               if isinstance(k, str) and isinstance(v, str)}
        if isinstance(removed, list):
            record["removed"] = [str(b) for b in removed if isinstance(b, str)]
    except (ValueError, AttributeError):
        pass
    return record


def _write_record(record):
    text = _record_text(create=True)
    text.from_string(json.dumps({"format": RECORD_FORMAT, **record}, indent=1,
                                sort_keys=True))


def claim(paths):
    """Record files the extension just wrote (for this .blend, or for the unsaved session
    until its first save)."""
    record = read_record()
    owner = _blend_name()
    for path in paths:
        _written[_key(path)] = owner
        record["files"][os.path.basename(path)] = owner
    _write_record(record)


def owned_names(blend=None):
    """Names of the files in ``piv_volumes`` written for the open .blend."""
    owner = _blend_name(blend)
    if not owner:
        return set()
    folder = _key(project_folder(blend))
    names = {name for name, written_for in read_record()["files"].items()
             if written_for == owner}
    names.update(os.path.basename(path) for path, written_for in _written.items()
                 if written_for == owner and os.path.dirname(path) == folder)
    return names


# ------------------------------------------------------------------------------------------
# what is unused


def _saved(volume):
    """The volume is in what a save writes (an object or a fake user has it)."""
    return volume.users > 0


def _played_here():
    return {_key(path) for volume in bpy.data.volumes if _saved(volume)
            for path in volume_datablock_files(volume)}


def _played_by_other_blends(directory):
    """({file: [.blend names]}, [unreadable .blend names]) for the other .blend files in
    ``directory``, read without touching the open file."""
    own = _key(bpy.data.filepath)
    played, unreadable = {}, []
    try:
        names = sorted(n for n in os.listdir(directory) if n.lower().endswith(".blend"))
    except OSError:
        return played, unreadable
    for name in names:
        path = os.path.join(directory, name)
        if _key(path) == own or not os.path.isfile(path):
            continue
        try:
            with bpy.data.temp_data() as temp:
                with temp.libraries.load(path, link=True) as (source, target):
                    target.volumes = list(source.volumes)
                for volume in temp.volumes:
                    if volume is None:
                        continue
                    for played_file in volume_datablock_files(volume, blend=path):
                        played.setdefault(_key(played_file), []).append(name)
        except (OSError, RuntimeError, ValueError) as error:
            unreadable.append(f"{name} ({error})")
    return played, unreadable


@dataclass
class Unused:
    """What Remove Unused would move: ``files`` (absolute paths), and what it keeps and why."""
    files: list = field(default_factory=list)
    other_blends: dict = field(default_factory=dict)   # file name -> [.blend names]
    not_owned: list = field(default_factory=list)      # file names not written for this file
    unreadable: list = field(default_factory=list)     # other .blend files that could not be read


def unused_files():
    """The files Remove Unused may move: written by the extension for this .blend, in its
    ``piv_volumes``, played by no volume a save of this file keeps and by no other .blend
    in the same folder. Empty for an unsaved session."""
    unused = Unused()
    if not bpy.data.filepath:
        return unused
    folder = project_folder()
    try:
        names = sorted(n for n in os.listdir(folder) if n.lower().endswith(".vdb"))
    except OSError:
        return unused
    owned = owned_names()
    here = _played_here()
    others = None
    for name in names:
        path = os.path.join(folder, name)
        if not _regular_file(path) or _key(path) in here:
            continue
        if name not in owned:
            unused.not_owned.append(name)
            continue
        if others is None:
            others, unused.unreadable = _played_by_other_blends(os.path.dirname(folder))
        if _key(path) in others:
            unused.other_blends[name] = sorted(set(others[_key(path)]))
            continue
        unused.files.append(path)
    return unused


# ------------------------------------------------------------------------------------------
# removing and bringing back

# Removals done in this process: batch folder -> the names it moved. Undo of a removal takes
# its batch out of the record; these say which files then go back.
_batches = {}


def removed_root(blend=None):
    return os.path.join(project_folder(blend), REMOVED)


def remove_unused(files):
    """Move ``files`` (from :func:`unused_files`) into a new batch folder
    ``piv_volumes/removed/<date_time>/``; returns (batch folder, moved names, failures)."""
    if not files:
        return None, [], []
    root = removed_root()
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    batch, count = stamp, 1
    while os.path.lexists(os.path.join(root, batch)):
        count += 1
        batch = f"{stamp}_{count}"
    target = os.path.join(root, batch)
    os.makedirs(target)
    moved, failed = [], []
    for path in files:
        name = os.path.basename(path)
        try:
            os.rename(path, os.path.join(target, name))    # same disk: a rename, no copy
            moved.append(name)
        except OSError as error:
            failed.append(f"{name} ({error.strerror or error})")
    record = read_record()
    record["removed"].append(batch)
    _write_record(record)
    _batches[_key(target)] = moved
    return target, moved, failed


def _batches_newest_first(root):
    try:
        return sorted((n for n in os.listdir(root)
                       if session_folder.real_directory(os.path.join(root, n))), reverse=True)
    except OSError:
        return []


def _move_back(source, destination):
    if os.path.lexists(destination) or not _regular_file(source):
        return False
    try:
        os.rename(source, destination)
        return True
    except OSError:
        return False


def restore_needed():
    """Files that volumes of the open file play and that a removal moved away come back
    into ``piv_volumes`` (newest removal first); returns their names."""
    if not bpy.data.filepath:
        return []
    root = removed_root()
    if not session_folder.real_directory(root):
        return []
    folder = _key(project_folder())
    batches = _batches_newest_first(root)
    restored = []
    for volume in bpy.data.volumes:
        if not _saved(volume):
            continue
        for path in volume_datablock_files(volume):
            if os.path.dirname(_key(path)) != folder or os.path.lexists(path):
                continue
            name = os.path.basename(path)
            for batch in batches:
                if _move_back(os.path.join(root, batch, name), path):
                    restored.append(name)
                    break
    return restored


def _reconcile_removals():
    """Undo of Remove Unused takes its batch out of the record: its files go back. Redo
    puts it back: the files that are still unused go again."""
    if not bpy.data.filepath or not _batches:
        return
    root = _key(removed_root())
    recorded = set(read_record()["removed"])
    folder = project_folder()
    for target, names in list(_batches.items()):
        if os.path.dirname(target) != root:
            continue
        if os.path.basename(target) not in recorded:
            for name in names:
                _move_back(os.path.join(target, name), os.path.join(folder, name))
        else:
            again = {os.path.basename(p) for p in unused_files().files} & set(names)
            for name in again:
                _move_back(os.path.join(folder, name), os.path.join(target, name))


# ------------------------------------------------------------------------------------------
# saving: the unsaved session's files move beside the .blend


@dataclass
class _Move:
    """A save under way: what save_pre changed, to finish or to undo."""
    filepath: str
    record: str                                         # the record's text before
    paths: list = field(default_factory=list)           # (volume, filepath before)
    files: list = field(default_factory=list)           # (original, placed copy)
    made_folders: list = field(default_factory=list)    # folders it made, deepest first


_move = None
# Files the first save moved: original -> new place. Undo to a step before that save gives a
# volume its old path back; it then plays the file where the save moved it.
_relocated = {}


def _movable(path):
    """A file of an unsaved session (this one's, or an ended one's: a recovered auto-save)
    that may move beside the .blend: a plain file directly in such a folder."""
    parent = session_folder.session_of(path)
    if parent is None or not _regular_file(path):
        return False
    return session_folder.is_own(parent) or session_folder.has_ended(parent)


def _renamed(name, token):
    """``name`` with ``token`` before its frame number (so a renamed sequence still
    numbers its frames) or before its extension."""
    parts = frame_parts(name)
    if parts is not None:
        _directory, prefix, digits, suffix, ext = parts
        return f"{prefix}{token}_{digits}{suffix}{ext}"
    stem, ext = os.path.splitext(name)
    return f"{stem}_{token}{ext}"


def _place(source, destination):
    """A copy of ``source`` at ``destination`` (a hard link on the same disk: no time, no
    space), the original left where it is."""
    try:
        os.link(source, destination, follow_symlinks=False)
    except FileExistsError:
        raise
    except (OSError, NotImplementedError):   # another disk, or no hard links there
        shutil.copy2(source, destination, follow_symlinks=False)


def _stage(move):
    """save_pre's work: the files the volumes play from an unsaved session's folder are
    placed beside the .blend being written (``move.filepath``) and the volumes point at
    them (relative paths); ``move`` notes each change as it is made."""
    filepath = move.filepath
    target = project_folder(filepath)
    placed = {}                                         # original key -> new name
    record = read_record()
    owner = _blend_name(filepath)
    for volume in bpy.data.volumes:
        if volume.library is not None or not volume.filepath:
            continue
        files = [p for p in volume_datablock_files(volume) if _movable(p)]
        if not files:
            continue
        if not os.path.isdir(target):
            folder = target
            while not os.path.lexists(folder):     # the folders made, deepest first
                move.made_folders.append(folder)
                folder = os.path.dirname(folder)
            os.makedirs(target)
        new = [placed.get(_key(p)) for p in files]
        todo = [p for p, n in zip(files, new) if n is None]
        token = None
        if any(os.path.lexists(os.path.join(target, os.path.basename(p))) for p in todo):
            token = "r" + uuid.uuid4().hex[:6]      # never over a file already there

        def new_name(path, token=token):
            name = os.path.basename(path)
            return name if token is None else _renamed(name, token)

        names = {p: new_name(p) for p in todo}
        for path in todo:
            destination = os.path.join(target, names[path])
            if os.path.lexists(destination):
                raise FileExistsError(destination)
            move.files.append((path, destination))     # first: a copy cut short goes too
            _place(path, destination)
            placed[_key(path)] = names[path]
            record["files"][names[path]] = owner
        first = bpy.path.abspath(volume.filepath)
        name = placed.get(_key(first))
        if name is None:      # a sequence whose named frame is missing: its run moved
            name = new_name(first)
        move.paths.append((volume, volume.filepath))
        volume.filepath = "//" + FOLDER + "/" + name
    for path, written_for in list(_written.items()):
        if written_for == owner and os.path.dirname(path) == _key(target):
            record["files"].setdefault(os.path.basename(path), owner)
    _write_record(record)


def _undo_stage(move):
    for volume, path in move.paths:
        volume.filepath = path
    for _original, placed in move.files:
        try:
            os.remove(placed)
        except OSError:
            pass
    for folder in move.made_folders:
        try:
            os.rmdir(folder)
        except OSError:
            break
    text = _record_text()
    if text is not None:
        text.from_string(move.record)


@bpy.app.handlers.persistent
def before_save(filepath, *_args):
    """save_pre: place the unsaved session's files beside the .blend being written."""
    global _move
    _move = None
    if not filepath:
        return
    text = _record_text()
    move = _Move(filepath, text.as_string() if text is not None else "")
    try:
        _stage(move)
        _move = move
    except OSError as error:
        _undo_stage(move)
        print(f"Pre-Integrated Volumes: could not place the volume files beside {filepath} "
              f"({error}); this save still points at the temporary folder, save again once "
              "the folder can be written")


@bpy.app.handlers.persistent
def after_save(filepath, *_args):
    """save_post: a save of this session: the originals go. "Save Copy" (the session keeps
    its own path): the copy keeps the placed files, the session its own."""
    global _move
    move, _move = _move, None
    if move is None:
        return
    owner = _blend_name(move.filepath)
    if bpy.data.filepath and _key(bpy.data.filepath) == _key(move.filepath):
        for original, placed in move.files:
            try:
                os.remove(original)
            except OSError:
                pass
            _relocated[_key(original)] = placed
            _written.pop(_key(original), None)
            _written[_key(placed)] = owner
    else:
        for volume, path in move.paths:
            volume.filepath = path
        text = _record_text()
        if text is not None:
            text.from_string(move.record)
        for _original, placed in move.files:
            _written[_key(placed)] = owner


@bpy.app.handlers.persistent
def after_failed_save(*_args):
    """save_post_fail: nothing was written, so the session goes on as before the save."""
    global _move
    move, _move = _move, None
    if move is not None:
        _undo_stage(move)


def _relink_relocated():
    """After undo past a save that moved files: volumes whose old path is gone play the
    files where the save put them."""
    if not _relocated:
        return
    for volume in bpy.data.volumes:
        if volume.library is not None or not volume.filepath:
            continue
        path = bpy.path.abspath(volume.filepath)
        if _key(path) in _relocated and not os.path.lexists(path):
            volume.filepath = link_path(_relocated[_key(path)])


@bpy.app.handlers.persistent
def after_undo(*_args):
    _relink_relocated()
    _reconcile_removals()
    restore_needed()


def _plays_from_own_folder():
    own = session_folder.folder(create=False)
    if own is None:
        return False
    own = _key(own)
    return any(os.path.dirname(_key(path)) == own for obj in bpy.data.objects
               for path in played_files(obj)) or any(
        os.path.dirname(_key(path)) == own for volume in bpy.data.volumes
        for path in volume_datablock_files(volume))


@bpy.app.handlers.persistent
def on_load_post(*_args):
    """Another file was opened: the unsaved session's files are unreachable (unless the
    opened file plays them: an auto-save of this session); files the opened file plays that
    a removal moved away come back."""
    if not _plays_from_own_folder():
        session_folder.discard()
    restored = restore_needed()
    if restored:
        print(f"Pre-Integrated Volumes: brought back {len(restored)} volume file(s) from "
              f"{removed_root()}: {', '.join(restored)}")


def _discard_at_exit():
    session_folder.discard()


_HANDLERS = (("save_pre", before_save), ("save_post", after_save),
             ("save_post_fail", after_failed_save), ("load_post", on_load_post),
             ("undo_post", after_undo), ("redo_post", after_undo))


def register():
    session_folder.remove_stale()
    for name, function in _HANDLERS:
        getattr(bpy.app.handlers, name).append(function)
    atexit.register(_discard_at_exit)


def unregister():
    for name, function in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if function in handlers:
            handlers.remove(function)
    atexit.unregister(_discard_at_exit)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the VDB files the extension writes (``api.add_volume``, NPY/RAW/NRRD/TIFF imports)
live, so a saved .blend finds them on any machine and nothing sits in a folder the
extension manager deletes.

- A saved .blend: ``//piv_volumes/`` beside it, linked by a relative path.
- An unsaved session: a per-process folder in the system temporary directory. On the first
  save (``save_pre``) its files referenced by a Volume move beside the .blend and their
  paths become relative, so the saved file never points into a temporary folder. The
  folder is removed when another file is opened and on exit: as with any unsaved data,
  what was never saved is gone.

Files beside a .blend are never deleted automatically (undo can bring back a deleted
volume); :func:`unused_files` lists those no Volume of the open file uses, for the operator
that removes them on request.
"""

import atexit
import os
import shutil
import tempfile

import bpy

FOLDER = "piv_volumes"


def unsaved_directory():
    return os.path.join(tempfile.gettempdir(), "preintegrated_volumes", f"unsaved-{os.getpid()}")


def output_directory():
    """Where a new generated VDB goes now (created if needed)."""
    if bpy.data.filepath:
        directory = os.path.join(os.path.dirname(bpy.data.filepath), FOLDER)
    else:
        directory = unsaved_directory()
    os.makedirs(directory, exist_ok=True)
    return directory


def link_path(path):
    """The path a Volume should store for ``path``: relative once the .blend is saved."""
    if bpy.data.filepath:
        try:
            return bpy.path.relpath(path)
        except ValueError:   # another drive on Windows
            return path
    return path


def _inside(path, directory):
    try:
        return os.path.commonpath([os.path.abspath(path), os.path.abspath(directory)]) == \
            os.path.abspath(directory)
    except ValueError:
        return False


_moved = {}   # volume name -> absolute new path, between save_pre and save_post


@bpy.app.handlers.persistent
def move_unsaved_files(filepath, *_args):
    """save_pre: files of the unsaved session move beside the .blend being written."""
    _moved.clear()
    source = unsaved_directory()
    if not filepath or not os.path.isdir(source):
        return
    target = os.path.join(os.path.dirname(os.path.abspath(filepath)), FOLDER)
    for volume in bpy.data.volumes:
        if volume.library is not None or not volume.filepath:
            continue
        path = bpy.path.abspath(volume.filepath)
        if not _inside(path, source) or not os.path.isfile(path):
            continue
        os.makedirs(target, exist_ok=True)
        destination = os.path.join(target, os.path.basename(path))
        shutil.move(path, destination)
        volume.filepath = "//" + FOLDER + "/" + os.path.basename(path)
        _moved[volume.name_full] = destination


@bpy.app.handlers.persistent
def after_save(*_args):
    """save_post: after "Save Copy" the session is still unsaved, so a relative path would
    resolve against nothing; it gets the moved file's absolute path (the copy keeps //)."""
    if not bpy.data.filepath:
        for name, destination in _moved.items():
            volume = bpy.data.volumes.get(name)
            if volume is not None:
                volume.filepath = destination
    _moved.clear()


def unused_files():
    """Generated VDB files in ``//piv_volumes`` that no Volume of the open file refers to."""
    if not bpy.data.filepath:
        return []
    folder = os.path.join(os.path.dirname(bpy.data.filepath), FOLDER)
    if not os.path.isdir(folder):
        return []
    used = {os.path.normcase(os.path.abspath(bpy.path.abspath(v.filepath)))
            for v in bpy.data.volumes if v.filepath}
    return sorted(os.path.join(folder, name) for name in os.listdir(folder)
                  if name.lower().endswith(".vdb")
                  and os.path.normcase(os.path.abspath(os.path.join(folder, name))) not in used)


def remove_unsaved_directory(*_args):
    shutil.rmtree(unsaved_directory(), ignore_errors=True)


@bpy.app.handlers.persistent
def on_load_post(*_args):
    """Another file was opened: the previous unsaved session's files are unreachable."""
    remove_unsaved_directory()


def register():
    bpy.app.handlers.save_pre.append(move_unsaved_files)
    bpy.app.handlers.save_post.append(after_save)
    bpy.app.handlers.load_post.append(on_load_post)
    atexit.register(remove_unsaved_directory)


def unregister():
    for handlers, function in ((bpy.app.handlers.save_pre, move_unsaved_files),
                               (bpy.app.handlers.save_post, after_save),
                               (bpy.app.handlers.load_post, on_load_post)):
        if function in handlers:
            handlers.remove(function)
    atexit.unregister(remove_unsaved_directory)

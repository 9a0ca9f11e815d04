# SPDX-License-Identifier: GPL-3.0-or-later
"""The private folder where an unsaved session's generated VDB files wait for the first
save (docs/design.md §6).

One folder per Blender process, made by ``tempfile.mkdtemp`` in the system temporary
directory: mode 0700 and an unguessable name, so no other user can take the name, plant a
link in it or read it. The process holds a lock on a file inside for as long as it runs
(the operating system drops it with the process, crash or not), so a folder whose lock can
be taken belongs to a session that has ended. Start-up removes those, except a folder whose
session left a Blender auto-save (File > Recover > Auto Save opens volumes in it; the first
save of the recovered file moves them beside it). The session's own folder goes when it
exits normally and when another file is opened. Nothing here follows a link: a folder
entry that is a link is neither used nor removed.
"""

import json
import os
import re
import shutil
import stat
import tempfile
import time

import bpy

PREFIX = "piv-unsaved-"
LOCK_NAME = ".lock"
MARKER_NAME = ".session.json"

_folder = None      # this process's folder, once made
_lock_fd = None     # held open (and locked) while the process runs


def _try_lock(fd):
    """Take an exclusive lock on ``fd`` without waiting; False when another process has it."""
    try:
        if os.name == "nt":
            import msvcrt
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        else:
            import fcntl
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


def _unlock(fd):
    try:
        if os.name == "nt":
            import msvcrt
            msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)
        else:
            import fcntl
            fcntl.flock(fd, fcntl.LOCK_UN)
    except OSError:
        pass


def _open_flags():
    return os.O_RDWR | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def real_directory(path):
    """``path`` is a directory itself, not a link to one."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def folder(create=True):
    """This session's folder (made on first use when ``create``), or None."""
    global _folder, _lock_fd
    if _folder is not None and real_directory(_folder):
        return _folder
    if not create:
        return None
    path = tempfile.mkdtemp(prefix=PREFIX)          # 0700, a fresh unguessable name
    fd = os.open(os.path.join(path, LOCK_NAME), _open_flags() | os.O_CREAT | os.O_EXCL, 0o600)
    _try_lock(fd)                                   # a new file: nobody else can hold it
    with open(os.path.join(path, MARKER_NAME), "x", encoding="utf-8") as marker:
        json.dump({"pid": os.getpid(), "created": time.time()}, marker)
    _folder, _lock_fd = path, fd
    return path


def _marker_pid(path):
    try:
        with open(os.path.join(path, MARKER_NAME), encoding="utf-8") as marker:
            pid = json.load(marker).get("pid")
        return pid if isinstance(pid, int) else None
    except (OSError, ValueError, AttributeError):
        return None


def session_of(path):
    """The session folder ``path`` lies directly in (one made by :func:`folder` in this or
    another process), or None."""
    parent = os.path.dirname(os.path.abspath(path))
    if (os.path.basename(parent).startswith(PREFIX)
            and os.path.dirname(parent) == os.path.abspath(tempfile.gettempdir())
            and real_directory(parent)):
        return parent
    return None


def is_own(path):
    """``path`` is this session's folder."""
    return _folder is not None and os.path.abspath(path) == os.path.abspath(_folder)


def has_ended(path):
    """The session that made folder ``path`` no longer runs (its lock can be taken); never
    true of this session's own folder."""
    if is_own(path):
        return False
    try:
        fd = os.open(os.path.join(path, LOCK_NAME), _open_flags())
    except FileNotFoundError:
        return True          # made and left before its lock was (or after it was removed)
    except OSError:
        return False         # a link, or not ours to open: leave it
    try:
        if not _try_lock(fd):
            return False
        _unlock(fd)
        return True
    finally:
        os.close(fd)


def _autosave_pids():
    """Processes whose Blender auto-save is still in Blender's temporary folder
    (``<pid>_autosave.blend``, ``<name>_<pid>_autosave.blend``)."""
    base = os.path.dirname(os.path.normpath(bpy.app.tempdir)) if bpy.app.tempdir else ""
    pids = set()
    try:
        names = os.listdir(base or tempfile.gettempdir())
    except OSError:
        return pids
    for name in names:
        match = re.fullmatch(r"(?:.*_)?(\d+)_autosave\.blend", name)
        if match:
            pids.add(int(match.group(1)))
    return pids


def remove_stale():
    """Remove the folders of ended sessions of this user (at start-up); returns them.
    A running session's folder, one whose session left an auto-save, links and other users'
    folders stay."""
    base = tempfile.gettempdir()
    try:
        entries = list(os.scandir(base))
    except OSError:
        return []
    autosaves = None
    removed = []
    for entry in entries:
        if not entry.name.startswith(PREFIX) or not real_directory(entry.path):
            continue
        if hasattr(os, "getuid") and entry.stat(follow_symlinks=False).st_uid != os.getuid():
            continue
        if not has_ended(entry.path):
            continue
        if autosaves is None:
            autosaves = _autosave_pids()
        if _marker_pid(entry.path) in autosaves:
            continue
        shutil.rmtree(entry.path, ignore_errors=True)     # removes links, never follows them
        removed.append(entry.path)
    return removed


def discard():
    """Remove this session's folder and what is in it (the session ended or another file
    was opened); the next unsaved file gets a new one."""
    global _folder, _lock_fd
    path, fd = _folder, _lock_fd
    _folder = _lock_fd = None
    if fd is not None:
        _unlock(fd)
        os.close(fd)
    if path is not None and real_directory(path):
        shutil.rmtree(path, ignore_errors=True)

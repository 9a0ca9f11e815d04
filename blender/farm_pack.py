# SPDX-License-Identifier: GPL-3.0-or-later
"""Pack for a farm: a copy of the open .blend and of every file its volumes play, in one
folder with relative paths, so the folder renders anywhere as it is (docs/design.md §6).

Blender Asset Tracer (what Flamenco packs with) copies the one file a Volume names, so a
VDB sequence arrives with its first frame alone. Here each volume's files are
``frame_files.played_files`` (a sequence whole); a fluid domain's cache folder is copied
whole (Blender's own engines read its config too). Files inside the .blend's folder keep
their place relative to it; others go under ``_outside_project/`` (BAT's layout). The .blend
is written by "Save Copy" with its volumes pointing into the pack for that one write (the
session's own paths are put back at once); its other relative paths are remapped as
Blender remaps them, so textures and libraries are found where they are (pack those with
BAT or File > External Data > Pack Resources)."""

import os
import shutil

import bpy

from .fluid_cache import fluid_modifier
from .frame_files import played_files

OUTSIDE = "_outside_project"


def _pack_path(path, project):
    """Where ``path`` goes in the pack, relative to its root."""
    absolute = os.path.normpath(os.path.abspath(path))
    try:
        relative = os.path.relpath(absolute, project)
    except ValueError:         # another drive
        relative = os.pardir
    if relative == os.pardir or relative.startswith(os.pardir + os.sep):
        drive, tail = os.path.splitdrive(absolute)
        relative = os.path.join(OUTSIDE, drive.strip(":\\/"), tail.lstrip("\\/"))
    return relative


def _cache_files(obj):
    """Every file of a fluid domain's cache folder."""
    settings = fluid_modifier(obj).domain_settings
    directory = bpy.path.abspath(settings.cache_directory, library=obj.library)
    found = []
    for root, _dirs, names in os.walk(directory):
        found += [os.path.join(root, name) for name in names]
    return directory, found


def plan():
    """(files {absolute path: pack-relative path}, missing files, warnings, repoint list of
    (datablock, attribute, new absolute path)) of the open file."""
    project = os.path.dirname(os.path.abspath(bpy.data.filepath))
    files, missing, warnings, repoint = {}, [], [], []
    volumes = set()
    for obj in bpy.data.objects:
        if obj.users == 0:
            continue
        if fluid_modifier(obj) is not None:
            settings = fluid_modifier(obj).domain_settings
            if obj.library is not None:
                warnings.append(f"{obj.name} comes from library {obj.library.filepath}: its "
                                "cache is not packed")
                continue
            directory, found = _cache_files(obj)
            for path in found:
                files[path] = _pack_path(path, project)
            missing += [p for p in played_files(obj) if not os.path.isfile(p)]
            repoint.append((settings, "cache_directory", _pack_path(directory, project)))
        elif obj.type == "VOLUME" and obj.data is not None:
            volumes.add(obj.data)
    for volume in bpy.data.volumes:
        if volume.users > 0 and volume.filepath:
            volumes.add(volume)
    for volume in sorted(volumes, key=lambda v: v.name_full):
        if volume.library is not None:
            warnings.append(f"Volume {volume.name} comes from library "
                            f"{volume.library.filepath}: its files are not packed")
            continue
        paths = played_files(volume)
        for path in paths:
            if os.path.isfile(path):
                files[path] = _pack_path(path, project)
            else:
                missing.append(path)
        repoint.append((volume, "filepath", _pack_path(paths[0], project)))
    if missing:
        warnings.append(f"{len(missing)} file(s) the volumes play are missing (the farm "
                        f"fails those frames): {', '.join(sorted(missing)[:5])}")
    return files, missing, warnings, repoint


def _other_paths(repoint):
    """Files the .blend uses besides its volumes' and fluid caches (images, libraries,
    sounds…)."""
    ours = {os.path.normcase(os.path.normpath(bpy.path.abspath(getattr(block, attribute))))
            for block, attribute, _relative in repoint}
    found = set()

    def visit(owner, path, _meta):
        absolute = os.path.normcase(os.path.normpath(
            bpy.path.abspath(path, library=owner.library)))
        if owner.id_type != "VOLUME" and absolute not in ours:
            found.add(absolute)

    bpy.data.file_path_foreach(visit)
    return sorted(found)


def pack(directory, progress=None):
    """Copy the open .blend and every file its volumes play into ``directory`` (new or
    empty). Returns {"blend": the packed .blend, "files": [pack-relative paths copied],
    "missing": [...], "warnings": [...]}."""
    if not bpy.data.filepath:
        raise ValueError("Save the .blend before packing it for a farm")
    directory = os.path.abspath(bpy.path.abspath(directory))
    project = os.path.dirname(os.path.abspath(bpy.data.filepath))
    if os.path.normcase(directory) == os.path.normcase(project):
        raise ValueError(f"{directory} is the project's own folder: choose an empty folder")
    if os.path.exists(directory) and (not os.path.isdir(directory) or os.listdir(directory)):
        raise ValueError(f"{directory} is not empty: choose an empty (or new) folder, so "
                         "that nothing there is replaced")
    files, missing, warnings, repoint = plan()
    others = _other_paths(repoint)
    if others:
        warnings.append(f"{len(others)} other file(s) the .blend uses (images, libraries…) "
                        "are not copied; pack them with BAT or File > External Data > Pack "
                        "Resources")
    os.makedirs(directory, exist_ok=True)
    for index, (source, relative) in enumerate(sorted(files.items())):
        destination = os.path.join(directory, relative)
        os.makedirs(os.path.dirname(destination), exist_ok=True)
        shutil.copy2(source, destination)
        if progress is not None:
            progress((index + 1) / (len(files) + 1))
    blend = os.path.join(directory, os.path.basename(bpy.data.filepath))
    before = [(block, attribute, getattr(block, attribute)) for block, attribute, _ in repoint]
    try:
        for block, attribute, relative in repoint:
            # Relative to the open .blend, so that Save Copy's remapping makes it relative
            # to the copy: //piv_volumes/… inside the pack.
            setattr(block, attribute, _relative_to_open(os.path.join(directory, relative)))
        bpy.ops.wm.save_as_mainfile(filepath=blend, copy=True, relative_remap=True)
    finally:
        for block, attribute, value in before:
            setattr(block, attribute, value)
    return {"blend": blend, "files": sorted(files.values()), "missing": sorted(missing),
            "warnings": warnings}


def _relative_to_open(path):
    try:
        return bpy.path.relpath(path)
    except ValueError:         # another drive: the copy keeps an absolute path
        return path

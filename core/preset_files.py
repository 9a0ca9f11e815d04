# SPDX-License-Identifier: GPL-3.0-or-later
"""Preset files and thumbnails from strangers, read with limits; the library scan (bpy-free).

Preset files and packs come from strangers, so every limit is stated and enforced before the
data is trusted: a file of at most ``MAX_FILE_BYTES``, UTF-8 JSON nested at most
``core.presets.MAX_NESTING`` deep, numbers finite (no NaN/Infinity literals, integers of at
most ``MAX_INTEGER_DIGITS`` digits), then ``core.presets.validate`` (ramps of at most 32
stops, names, descriptions and tags of printable text of bounded length, at most
``MAX_ISOSURFACES`` isosurfaces, its limits). A thumbnail is a PNG of at most ``MAX_THUMBNAIL_BYTES``
and ``MAX_THUMBNAIL_EDGE`` pixels a side. Any failure is a ``PresetError`` naming the file
(and the key): ``scan_library`` leaves that file out and reports it, and the rest of the
library works. Packs (.zip) are :mod:`core.preset_packs`; the schema :mod:`core.presets`.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import struct
from pathlib import Path

from .presets import MAX_NESTING, PresetError, validate

__all__ = ["MAX_FILE_BYTES", "MAX_THUMBNAIL_BYTES", "PNG_SIGNATURE", "load_preset",
           "parse_preset", "preset_files", "scan_library", "thumbnail_file_problem",
           "thumbnail_problem"]

MAX_FILE_BYTES = 256 * 1024          # a factory preset is about 1.5 KiB
MAX_INTEGER_DIGITS = 20
MAX_LIBRARY_FILES = 1000             # preset files read from one folder
MAX_FOLDER_DEPTH = 3                 # sub-folders below a library folder
MAX_THUMBNAIL_BYTES = 1024 * 1024
MAX_THUMBNAIL_EDGE = 512             # pixels: a small PNG may declare a huge image
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]')


def _refuse_constant(name):
    raise ValueError(f"{name} is not a finite number (JSON has no NaN or Infinity)")


def _parse_float(text):
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text[:40]} is not a finite number")
    return value


def _parse_int(text):
    digits = len(text.lstrip("-"))
    if digits > MAX_INTEGER_DIGITS:
        raise ValueError(f"an integer of {digits} digits (at most {MAX_INTEGER_DIGITS})")
    return int(text)


def parse_preset(data, source):
    """The validated preset in the bytes ``data`` of file (or pack member) ``source``: at most
    MAX_FILE_BYTES of UTF-8 JSON (a byte-order mark is allowed), nested at most MAX_NESTING
    deep, every number finite. PresetError naming ``source`` otherwise; nothing else
    escapes, whatever the bytes."""
    if len(data) > MAX_FILE_BYTES:
        raise PresetError(f"{source}: is {len(data)} bytes; a preset file holds at most "
                          f"{MAX_FILE_BYTES}", source)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise PresetError(f"{source}: not UTF-8 text (byte {data[error.start]:#04x} at "
                          f"{error.start}): save it as UTF-8", source) from None
    depth = deepest = 0
    for token in _TOKENS.finditer(text):
        mark = token.group()
        if mark in "[{":
            depth += 1
            deepest = max(deepest, depth)
            if deepest > MAX_NESTING:
                raise PresetError(f"{source}: nests deeper than {MAX_NESTING} levels", source)
        elif mark in "]}":
            depth -= 1
    try:
        parsed = json.loads(text, parse_float=_parse_float, parse_int=_parse_int,
                            parse_constant=_refuse_constant)
    except json.JSONDecodeError as error:
        raise PresetError(f"{source}: not JSON: {error}", source) from None
    except (ValueError, RecursionError) as error:
        raise PresetError(f"{source}: not JSON: {error}", source) from None
    try:
        return validate(parsed, str(source))
    except PresetError:
        raise
    except Exception as error:   # noqa: BLE001 - a bug here must not break the library
        raise PresetError(f"{source}: cannot be read as a preset ({type(error).__name__}: "
                          f"{error})", source) from None


def _read_regular_file(path, limit, what):
    """The bytes of the regular file ``path`` (links followed) if it holds at most ``limit``;
    PresetError otherwise (a broken link, a folder, a device or pipe, too big)."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise PresetError(f"{path}: cannot be read: a link to nothing (or gone)", path) \
            from None
    except OSError as error:
        raise PresetError(f"{path}: cannot be read: {error.strerror or error}", path) from None
    if not stat.S_ISREG(info.st_mode):
        raise PresetError(f"{path}: not a plain file", path)
    if info.st_size > limit:
        raise PresetError(f"{path}: is {info.st_size} bytes; a {what} holds at most {limit}",
                          path)
    try:
        with open(path, "rb") as stream:
            data = stream.read(limit + 1)
    except OSError as error:
        raise PresetError(f"{path}: cannot be read: {error.strerror or error}", path) from None
    if len(data) > limit:
        raise PresetError(f"{path}: is over {limit} bytes; a {what} holds at most {limit}",
                          path)
    return data


def thumbnail_file_problem(path):
    """``thumbnail_problem`` of the file at ``path`` (a link followed), also refusing one
    that is not a plain file of at most MAX_THUMBNAIL_BYTES; reads 24 bytes."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_THUMBNAIL_BYTES:
            return f"not a plain file of at most {MAX_THUMBNAIL_BYTES} bytes"
        with open(path, "rb") as stream:
            return thumbnail_problem(stream.read(24))
    except OSError as error:
        return f"cannot be read: {error.strerror or error}"


def load_preset(path):
    """The validated preset in the JSON file ``path`` (PresetError naming it otherwise)."""
    path = Path(path)
    return parse_preset(_read_regular_file(path, MAX_FILE_BYTES, "preset file"), path)


def preset_files(directory):
    """(paths of the ``*.json`` files under ``directory`` but ``_*.json`` (the library's own
    records, e.g. thumbnails) and hidden ones, sorted; [PresetError] of what could not be
    listed). At most MAX_FOLDER_DEPTH folders deep and MAX_LIBRARY_FILES files; links to
    folders are not followed (a link to / lists nothing)."""
    directory = Path(directory)
    found, errors = [], []
    root_depth = len(directory.parts)

    def unreadable(error):
        errors.append(PresetError(f"{error.filename}: cannot be listed: "
                                  f"{error.strerror or error}", error.filename))

    for folder, subfolders, files in os.walk(directory, onerror=unreadable):
        subfolders[:] = sorted(d for d in subfolders if not d.startswith("."))
        if len(Path(folder).parts) - root_depth >= MAX_FOLDER_DEPTH:
            subfolders[:] = []
        for name in sorted(files):
            if name.endswith(".json") and not name.startswith(("_", ".")):
                if len(found) == MAX_LIBRARY_FILES:
                    errors.append(PresetError(
                        f"{directory}: holds more than {MAX_LIBRARY_FILES} preset files; the "
                        "rest are left out", directory))
                    return found, errors
                found.append(Path(folder) / name)
    return found, errors


def scan_library(directories, labels=None):
    """{id: (preset, path, directory index)} of every preset file under ``directories``
    (``preset_files``), and the [PresetError] of the files left out: those that do not
    validate, and those whose id an earlier file already has (a later directory never
    replaces an earlier one's preset: a user file cannot change what a factory preset
    means). ``labels`` name the directories in those messages ("factory" ...)."""
    found, errors = {}, []
    for index, directory in enumerate(directories):
        directory = Path(directory)
        if not directory.is_dir():
            if directory.exists():
                errors.append(PresetError(f"{directory}: is not a folder", directory))
            continue
        paths, listing_errors = preset_files(directory)
        errors += listing_errors
        for path in paths:
            try:
                preset = load_preset(path)
            except PresetError as error:
                errors.append(error)
                continue
            first = found.get(preset["id"])
            if first is not None:
                owner = f"the {labels[first[2]]} preset" if labels else "the preset"
                errors.append(PresetError(
                    f"{path}: id: {preset['id']!r} is already {owner} {first[1]}; a preset "
                    "never replaces another: give this one its own id", path))
                continue
            found[preset["id"]] = (preset, path, index)
    return found, errors


def thumbnail_problem(data):
    """Why the bytes ``data`` (all of a thumbnail, or its first 24 bytes) are not a
    thumbnail to load (None when they are): a PNG of at most MAX_THUMBNAIL_EDGE pixels a
    side, as its header declares (a 1 KiB PNG may declare 60000 x 60000)."""
    if not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR" or len(data) < 24:
        return "not a PNG image"
    width, height = struct.unpack(">2L", data[16:24])
    if not (0 < width <= MAX_THUMBNAIL_EDGE and 0 < height <= MAX_THUMBNAIL_EDGE):
        return f"{width}x{height} pixels; a thumbnail is at most {MAX_THUMBNAIL_EDGE} a side"
    return None

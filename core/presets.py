# SPDX-License-Identifier: GPL-3.0-or-later
"""Effect presets as versioned JSON data, bpy-free: the schema, its validation and
migration, and the library of factory and user presets (docs/design.md §11).

A preset file is one JSON object (``SCHEMA_VERSION`` 1)::

    {"schema_version": 1, "id": "fire.campfire", "name": "Campfire", "category": "Fire",
     "tags": ["fire"], "description": "one line",
     "look": {"ramp": {"positions": [...], "colours": [[r, g, b, a], ...],
                       "interpolation": "LINEAR"},
              "colour_model": "tau_c", "blend": "EMISSIVE" | "ABSORBING",
              "extinction": {"optical_depth": 4.0} | {"per_unit": 2.5},
              "emission": {"grid": "flame", "strength": 1.0,
                           "blackbody": {"kelvin": [1200, 2600], "normalise": "physical"}
                           | "ramp": {...}},                                 (optional)
              "scattering": {"albedo": "ramp" | [r, g, b], "anisotropy": 0.2,
                             "world_light": true}},                           (optional)
     "render": {"technique": "RAYCAST", "classification": "PRE_INTEGRATED",
                "sampling_rate": 1.0},
     "isosurfaces": [{"value": 0.5, "colour": [r, g, b], "opacity": 0.5}],   (optional)
     "generator": {"name": "fireball", "parameters": {...}, "seed": 0,
                   "resolution": "low" | "medium" | "high",
                   "loop": 2.0}}                                              (optional)

Ramp colours are scene-linear Rec.709. ``extinction.optical_depth`` is scale-independent:
the optical depth across the object's largest extent at ramp alpha 1 (so the effect looks
the same at any size); ``per_unit`` is per Blender unit. ``generator.loop`` (seconds, within
``core.effects.LOOP_RANGE``; absent or null: no loop) makes the effect periodic in time with
that period, so its frames repeat seamlessly; one-shot generators (``effects.ONE_SHOT``: an
explosion) cannot loop. Only what a look needs is given:
no emission block, no emission; no scattering block, the ramp's colour is emitted.

``validate`` refuses anything else with the file and the key in the message (an unknown or
misspelled key, a missing one, a value out of range, a bad colour) and returns the preset
normalised; nothing is applied from a preset that does not validate. Older schema versions
are migrated (``MIGRATIONS``: version -> function to the next), never refused; a newer one
than this extension knows is refused.

Preset files and packs come from strangers, so every limit is stated and enforced before the
data is trusted: a file of at most ``MAX_FILE_BYTES``, UTF-8 JSON nested at most
``MAX_NESTING`` deep, numbers finite (no NaN/Infinity literals, integers of at most
``MAX_INTEGER_DIGITS`` digits), ramps of at most 32 stops (``core.ramp_stops``), names,
descriptions and tags of printable text of bounded length (no line breaks, control or
bidirectional-override characters), at most ``MAX_ISOSURFACES`` isosurfaces. A pack
(``read_pack``) is checked from its zip directory before anything is inflated: its size,
member count, member names (``<id>.json`` / ``<id>.png`` at the top level: no paths) and
declared sizes; members are read with a cap and refused when they inflate beyond what they
declare. Any failure is a ``PresetError`` naming the file (and the key): ``scan_library``
leaves that file out and reports it, and the rest of the library works.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import struct
import unicodedata
import zipfile
import zlib
from pathlib import Path

from .effects import RESOLUTIONS, check_loop, check_parameters
from .ramp_stops import check_stops, show

__all__ = ["CATEGORIES", "PresetError", "SCHEMA_VERSION", "load_preset", "migrate",
           "parse_preset", "read_pack", "scan_library", "thumbnail_file_problem",
           "thumbnail_problem", "to_json", "validate"]

SCHEMA_VERSION = 1
CATEGORIES = ("Fire", "Smoke", "Atmosphere", "Magic")
INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")
TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")
CLASSIFICATIONS = ("PRE_INTEGRATED", "POST_CLASSIFIED", "PRE_CLASSIFIED")
ID_PATTERN = re.compile(r"^[a-z0-9][a-z0-9_]*(\.[a-z0-9][a-z0-9_]*)*$")
MAX_COLOUR = 1000.0        # scene-linear emission colours above 1 are allowed, to a point

# Limits on files and packs from strangers (the module docstring).
MAX_FILE_BYTES = 256 * 1024          # a factory preset is about 1.5 KiB
MAX_NESTING = 16                     # a preset nests 6 deep
MAX_INTEGER_DIGITS = 20
MAX_ID = 64
MAX_NAME = 64
MAX_DESCRIPTION = 240
MAX_TAGS, MAX_TAG = 16, 32
MAX_GRID_NAME = 64
MAX_ISOSURFACES = 16
MAX_LIBRARY_FILES = 1000             # preset files read from one folder
MAX_FOLDER_DEPTH = 3                 # sub-folders below a library folder
MAX_PACK_BYTES = 16 * 1024 * 1024
MAX_PACK_MEMBERS = 256
MAX_THUMBNAIL_BYTES = 1024 * 1024
MAX_THUMBNAIL_EDGE = 512             # pixels: a small PNG may declare a huge image
MAX_PACK_INFLATED = 64 * 1024 * 1024
MAX_DIRECTORY_ENTRY = 1024           # bytes of one member's zip directory record, generously
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# version -> function turning a preset of that version into one of the next version
MIGRATIONS = {}


class PresetError(ValueError):
    """A preset file that does not validate: the message names the file and the key.
    ``path``: the file (or pack member) it is about."""

    def __init__(self, message, path=None):
        super().__init__(message)
        self.path = path


def _fail(source, key, problem):
    raise PresetError(f"{source}: {key}: {problem}", source)


def _keys(source, where, value, required, optional=()):
    if not isinstance(value, dict):
        _fail(source, where, f"must be an object, got {type(value).__name__}")
    for key in value:
        if key not in required and key not in optional:
            close = [k for k in (*required, *optional) if _similar(k, key)]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            _fail(source, f"{where}.{key}" if where else key, f"unknown key{hint}")
    for key in required:
        if key not in value:
            _fail(source, f"{where}.{key}" if where else key, "missing")


def _similar(a, b):
    """Whether ``b`` looks like a misspelling of ``a`` (one edit, or a case change)."""
    if a.lower() == b.lower():
        return True
    if abs(len(a) - len(b)) > 1:
        return False
    if len(a) == len(b):
        different = [i for i, (x, y) in enumerate(zip(a, b)) if x != y]
        swapped = (len(different) == 2 and different[1] == different[0] + 1
                   and a[different[0]] == b[different[1]] and a[different[1]] == b[different[0]])
        return len(different) <= 1 or swapped
    short, long_ = (a, b) if len(a) < len(b) else (b, a)
    return any(long_[:i] + long_[i + 1:] == short for i in range(len(long_)))


def _number(source, key, value, lo=-math.inf, hi=math.inf, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(source, key, f"must be a number, got {show(value)}")
    try:
        number = float(value)
    except OverflowError:
        _fail(source, key, f"{show(value)} is outside [{lo}, {hi}]")
    if integer and not number.is_integer():
        _fail(source, key, f"must be an integer, got {show(value)}")
    if not math.isfinite(number) or not lo <= number <= hi:
        _fail(source, key, f"{show(value)} is outside [{lo}, {hi}]")
    return int(number) if integer else number


def _choice(source, key, value, allowed):
    if not isinstance(value, str) or value not in allowed:
        _fail(source, key, f"{show(value)} is not one of {list(allowed)}")
    return value


def printable_problem(text, limit):
    """Why ``text`` is not a name a menu can show (None when it is): empty, longer than
    ``limit`` characters, or holding a line break, a control, format (bidirectional
    overrides, zero-width) or unpaired surrogate character."""
    if not isinstance(text, str) or not text.strip():
        return f"must be a non-empty string, got {show(text)}"
    if len(text) > limit:
        return f"is {len(text)} characters long; at most {limit}"
    for index, character in enumerate(text):
        category = unicodedata.category(character)
        if category[0] == "C" or category in ("Zl", "Zp"):
            return (f"holds character U+{ord(character):04X} at {index} (a line break, "
                    "control or formatting character): printable text only")
    return None


def _text(source, key, value, limit):
    problem = printable_problem(value, limit)
    if problem is not None:
        _fail(source, key, problem)
    return value


def _colour(source, key, value, size, alpha_at=None):
    if not isinstance(value, (list, tuple)) or len(value) != size:
        _fail(source, key, f"must be a list of {size} numbers, got {value!r}")
    out = []
    for i, channel in enumerate(value):
        hi = 1.0 if i == alpha_at else MAX_COLOUR
        out.append(_number(source, f"{key}[{i}]", channel, 0.0, hi))
    return out


def _ramp(source, where, ramp):
    _keys(source, where, ramp, ("positions", "colours"), ("interpolation",))
    positions, colours = ramp["positions"], ramp["colours"]
    if not isinstance(positions, list) or len(positions) < 1:
        _fail(source, f"{where}.positions", "must be a non-empty list")
    if not isinstance(colours, list):
        _fail(source, f"{where}.colours", "must be a list")
    try:       # what a ColorRamp holds: the one rule every path that sets a ramp asks
        checked, _rgba, interpolation = check_stops(
            positions, colours, ramp.get("interpolation", "LINEAR"), where)
    except ValueError as error:
        raise PresetError(f"{source}: {error}", source) from None
    return {"positions": checked,
            "colours": [_colour(source, f"{where}.colours[{i}]", c, 4, alpha_at=3)
                        for i, c in enumerate(colours)],
            "interpolation": interpolation}


def _emission(source, where, emission):
    _keys(source, where, emission, ("grid", "strength"), ("blackbody", "ramp"))
    out = {"grid": _text(source, f"{where}.grid", emission["grid"], MAX_GRID_NAME),
           "strength": _number(source, f"{where}.strength", emission["strength"], 0.0, 1e4)}
    if ("blackbody" in emission) == ("ramp" in emission):
        _fail(source, where, "needs exactly one of 'blackbody' and 'ramp'")
    if "ramp" in emission:
        out["ramp"] = _ramp(source, f"{where}.ramp", emission["ramp"])
    else:
        body = emission["blackbody"]
        _keys(source, f"{where}.blackbody", body, ("kelvin",), ("normalise",))
        kelvin = body["kelvin"]
        if not isinstance(kelvin, list) or len(kelvin) != 2:
            _fail(source, f"{where}.blackbody.kelvin", "must be [low, high]")
        lo = _number(source, f"{where}.blackbody.kelvin[0]", kelvin[0], 500.0, 40000.0)
        hi = _number(source, f"{where}.blackbody.kelvin[1]", kelvin[1], 500.0, 40000.0)
        if not hi > lo:
            _fail(source, f"{where}.blackbody.kelvin", "must increase")
        out["blackbody"] = {"kelvin": [lo, hi], "normalise": _choice(
            source, f"{where}.blackbody.normalise", body.get("normalise", "physical"),
            ("physical", "peak"))}
    return out


def _scattering(source, where, scattering):
    _keys(source, where, scattering, ("albedo",), ("anisotropy", "world_light"))
    albedo = scattering["albedo"]
    if albedo != "ramp":
        albedo = _colour(source, f"{where}.albedo", albedo, 3)
        if max(albedo) > 1.0:
            _fail(source, f"{where}.albedo", f"{albedo} exceeds 1 (albedo is a fraction)")
    world = scattering.get("world_light", True)
    if not isinstance(world, bool):
        _fail(source, f"{where}.world_light", f"must be true or false, got {world!r}")
    return {"albedo": albedo,
            "anisotropy": _number(source, f"{where}.anisotropy",
                                  scattering.get("anisotropy", 0.0), -0.95, 0.95),
            "world_light": world}


def nesting_problem(value, limit=MAX_NESTING):
    """Why Python data ``value`` (an override, a preset being built) cannot be a preset (None
    when it can): nested deeper than ``limit``. Iterative, so no depth overflows it."""
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list, tuple)):
            if depth > limit:
                return f"nests deeper than {limit} levels"
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return None


def migrate(data, source="preset"):
    """``data`` brought to SCHEMA_VERSION through MIGRATIONS (a copy); a version this
    extension does not know is refused."""
    if not isinstance(data, dict):
        _fail(source, "(file)", "a preset is one JSON object")
    problem = nesting_problem(data)
    if problem is not None:
        _fail(source, "(file)", problem)
    version = data.get("schema_version")
    if version is None:
        _fail(source, "schema_version", "missing")
    if (isinstance(version, bool) or not isinstance(version, int)
            or (version < 1 and version not in MIGRATIONS)):
        _fail(source, "schema_version", f"{show(version)} is not a schema version")
    if version > SCHEMA_VERSION:
        _fail(source, "schema_version", f"{version} is newer than this extension's "
                                        f"{SCHEMA_VERSION}: update the extension")
    try:
        data = json.loads(json.dumps(data))
    except (TypeError, ValueError) as error:       # a set, an object, a 5000-digit int ...
        _fail(source, "(file)", f"is not JSON data: {error}")
    while data["schema_version"] < SCHEMA_VERSION:
        step = MIGRATIONS.get(data["schema_version"])
        if step is None:
            _fail(source, "schema_version", f"no migration from {data['schema_version']}")
        data = step(data)
    return data


def validate(data, source="preset"):
    """The preset ``data`` migrated and checked whole (see the module); returns it
    normalised (defaults filled in). Raises PresetError naming ``source`` and the key."""
    data = migrate(data, source)
    _keys(source, "", data, ("schema_version", "id", "name", "category", "tags",
                             "description", "look", "render"), ("isosurfaces", "generator"))
    preset = {"schema_version": SCHEMA_VERSION}
    preset["id"] = _text(source, "id", data["id"], MAX_ID)
    if not ID_PATTERN.match(preset["id"]):
        _fail(source, "id", f"{preset['id']!r}: lower-case words joined by '.' or '_'")
    preset["name"] = _text(source, "name", data["name"], MAX_NAME)
    preset["category"] = _choice(source, "category", data["category"], CATEGORIES)
    tags = data["tags"]
    if not isinstance(tags, list) or len(tags) > MAX_TAGS:
        _fail(source, "tags", f"must be a list of at most {MAX_TAGS} names")
    preset["tags"] = [_text(source, f"tags[{i}]", tag, MAX_TAG) for i, tag in enumerate(tags)]
    preset["description"] = _text(source, "description", data["description"],
                                  MAX_DESCRIPTION)

    look = data["look"]
    _keys(source, "look", look, ("ramp", "colour_model", "blend", "extinction"),
          ("emission", "scattering"))
    extinction = look["extinction"]
    _keys(source, "look.extinction", extinction, (), ("optical_depth", "per_unit"))
    if len(extinction) != 1:
        _fail(source, "look.extinction", "needs exactly one of 'optical_depth' and 'per_unit'")
    (kind, value), = extinction.items()
    preset["look"] = {
        "ramp": _ramp(source, "look.ramp", look["ramp"]),
        "colour_model": _choice(source, "look.colour_model", look["colour_model"],
                                ("tau_c", "associated")),
        "blend": _choice(source, "look.blend", look["blend"], ("EMISSIVE", "ABSORBING")),
        "extinction": {kind: _number(source, f"look.extinction.{kind}", value, 0.0, 1e4)},
        "emission": (_emission(source, "look.emission", look["emission"])
                     if "emission" in look else None),
        "scattering": (_scattering(source, "look.scattering", look["scattering"])
                       if "scattering" in look else None),
    }
    render = data["render"]
    _keys(source, "render", render, ("technique", "classification"), ("sampling_rate",))
    preset["render"] = {
        "technique": _choice(source, "render.technique", render["technique"], TECHNIQUES),
        "classification": _choice(source, "render.classification", render["classification"],
                                  CLASSIFICATIONS),
        "sampling_rate": _number(source, "render.sampling_rate",
                                 render.get("sampling_rate", 1.0), 0.05, 16.0)}
    surfaces = data.get("isosurfaces", [])
    if not isinstance(surfaces, list) or len(surfaces) > MAX_ISOSURFACES:
        _fail(source, "isosurfaces", f"must be a list of at most {MAX_ISOSURFACES}")
    preset["isosurfaces"] = []
    for i, surface in enumerate(surfaces):
        where = f"isosurfaces[{i}]"
        _keys(source, where, surface, ("value", "colour", "opacity"))
        preset["isosurfaces"].append({
            "value": _number(source, f"{where}.value", surface["value"], 0.0, 1.0),
            "colour": _colour(source, f"{where}.colour", surface["colour"], 3),
            "opacity": _number(source, f"{where}.opacity", surface["opacity"], 0.0, 1.0)})
    generator = data.get("generator")
    if generator is not None:
        _keys(source, "generator", generator, ("name",),
              ("parameters", "seed", "resolution", "loop"))
        name = _text(source, "generator.name", generator["name"], MAX_ID)
        parameters = generator.get("parameters", {})
        if not isinstance(parameters, dict):
            _fail(source, "generator.parameters", "must be an object")
        try:
            check_parameters(name, parameters)
            check_loop(name, generator.get("loop"))
        except ValueError as error:
            raise PresetError(f"{source}: {error}", source) from None
        preset["generator"] = {
            "name": name, "parameters": dict(parameters),
            "seed": _number(source, "generator.seed", generator.get("seed", 0), 0, 2 ** 31,
                            integer=True),
            "resolution": _choice(source, "generator.resolution",
                                  generator.get("resolution", "medium"), tuple(RESOLUTIONS)),
            "loop": None if generator.get("loop") is None else float(generator["loop"])}
    else:
        preset["generator"] = None
    return preset


# ------------------------------------------------------------------ files from strangers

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


def to_json(preset):
    """The preset as the JSON text a file holds (stable key order, one value per line)."""
    data = {key: value for key, value in preset.items() if value not in (None, [])}
    look = {key: value for key, value in data["look"].items() if value is not None}
    data["look"] = look
    return json.dumps(data, indent=2) + "\n"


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


# ------------------------------------------------------------------ preset packs

# a member's name: a preset id (ID_PATTERN) and .json or .png, nothing else
_MEMBER = re.compile(f"^(?P<id>{ID_PATTERN.pattern[1:-1]})\\.(?P<ext>json|png)$")


def _directory_entries(stream):
    """(member count, directory bytes) the zip's end record declares (read before zipfile
    parses the central directory, so a pack of a million members costs nothing), None when
    there is no end record."""
    stream.seek(0, os.SEEK_END)
    size = stream.tell()
    stream.seek(max(0, size - 65557))          # the record, after at most a 64 KiB comment
    tail = stream.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        return None
    _sig, _disk, _cd_disk, _on_disk, total, cd_size, _cd_offset, _comment = \
        struct.unpack("<4s4H2LH", tail[at:at + 22])
    return total, cd_size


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


def _member_bytes(stream, member, source, pack_path):
    """The bytes of ``member`` inflated here with a cap at its declared size (zipfile only
    parses the directory): one that inflates beyond the size it declares, or to less, or
    fails its checksum, is refused; at most the declared size plus one byte is inflated."""
    stream.seek(member.header_offset)
    header = stream.read(30)
    if len(header) != 30 or header[:4] != b"PK\x03\x04":
        raise PresetError(f"{source}: its local header is missing", pack_path)
    name_length, extra_length = struct.unpack("<2H", header[26:30])
    stream.seek(member.header_offset + 30 + name_length + extra_length)
    raw = stream.read(member.compress_size)          # at most the pack's size
    if len(raw) != member.compress_size:
        raise PresetError(f"{source}: the pack is cut short", pack_path)
    if member.compress_type == zipfile.ZIP_STORED:
        data = raw
    else:
        inflater = zlib.decompressobj(-15)
        data = inflater.decompress(raw, member.file_size + 1)
        if len(data) > member.file_size or inflater.unconsumed_tail or not inflater.eof:
            raise PresetError(f"{source}: inflates beyond the {member.file_size} bytes it "
                              "declares", pack_path)
    if len(data) != member.file_size:
        raise PresetError(f"{source}: holds {len(data)} bytes, not the {member.file_size} it "
                          "declares", pack_path)
    if zlib.crc32(data) != member.CRC:
        raise PresetError(f"{source}: fails its checksum (a damaged pack)", pack_path)
    return data


def read_pack(path):
    """([preset], {id: thumbnail PNG bytes}) of the preset pack (a .zip) at ``path``, every
    preset validated; PresetError naming the pack (and the member) otherwise. Checked from
    the zip directory before anything is inflated: the pack's size (MAX_PACK_BYTES), its
    member count (MAX_PACK_MEMBERS), member names (``<id>.json`` and ``<id>.png`` at the top
    level, each once: no folders, no ``..``), methods (stored or deflated, unencrypted) and
    declared sizes (MAX_FILE_BYTES a preset, MAX_THUMBNAIL_BYTES a thumbnail,
    MAX_PACK_INFLATED in all). A member is inflated with a cap at its declared size
    (``_member_bytes``): one that inflates beyond it is cut off there and refuses the pack."""
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as error:
        raise PresetError(f"{path}: cannot be read: {error.strerror or error}", path) from None
    if not stat.S_ISREG(info.st_mode):
        raise PresetError(f"{path}: not a plain file", path)
    if info.st_size > MAX_PACK_BYTES:
        raise PresetError(f"{path}: is {info.st_size} bytes; a preset pack holds at most "
                          f"{MAX_PACK_BYTES}", path)
    presets, thumbnails = [], {}
    try:
        with open(path, "rb") as stream:
            declared = _directory_entries(stream)
            if declared is None:
                raise PresetError(f"{path}: not a preset pack (not a zip file)", path)
            entries, directory_bytes = declared
            if entries > MAX_PACK_MEMBERS:
                raise PresetError(f"{path}: has {entries} members; a pack holds at most "
                                  f"{MAX_PACK_MEMBERS}", path)
            if directory_bytes > MAX_PACK_MEMBERS * MAX_DIRECTORY_ENTRY:
                raise PresetError(f"{path}: its zip directory is {directory_bytes} bytes, "
                                  f"more than {MAX_PACK_MEMBERS} members need", path)
            stream.seek(0)
            with zipfile.ZipFile(stream) as pack:
                members = pack.infolist()
                if len(members) > MAX_PACK_MEMBERS:
                    raise PresetError(f"{path}: has {len(members)} members; a pack holds at "
                                      f"most {MAX_PACK_MEMBERS}", path)
                names, total = set(), 0
                for member in members:
                    source = f"{path}:{show(member.filename, 80)}"
                    match = _MEMBER.match(member.filename)
                    if match is None:
                        raise PresetError(f"{source}: a pack holds only <id>.json presets "
                                          "and <id>.png thumbnails, at its top level", path)
                    if member.filename in names:
                        raise PresetError(f"{source}: two members of this name", path)
                    names.add(member.filename)
                    if member.flag_bits & 0x1:
                        raise PresetError(f"{source}: encrypted", path)
                    if member.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                        raise PresetError(f"{source}: compression method "
                                          f"{member.compress_type} (stored or deflated only)",
                                          path)
                    limit = (MAX_FILE_BYTES if match["ext"] == "json"
                             else MAX_THUMBNAIL_BYTES)
                    if member.file_size > limit:
                        raise PresetError(f"{source}: declares {member.file_size} bytes; at "
                                          f"most {limit}", path)
                    total += member.file_size
                    if total > MAX_PACK_INFLATED:
                        raise PresetError(f"{path}: inflates to over {MAX_PACK_INFLATED} "
                                          "bytes", path)
                for member in members:
                    source = f"{path}:{member.filename}"
                    data = _member_bytes(stream, member, source, path)
                    pid, ext = _MEMBER.match(member.filename).group("id", "ext")
                    if ext == "png":
                        problem = thumbnail_problem(data)
                        if problem is not None:
                            raise PresetError(f"{source}: {problem}", path)
                        thumbnails[pid] = data
                        continue
                    preset = parse_preset(data, source)
                    if preset["id"] != pid:
                        raise PresetError(f"{source}: id {preset['id']!r} does not match the "
                                          f"member's name ({pid}.json)", path)
                    presets.append(preset)
    except PresetError:
        raise
    except (OSError, EOFError, RuntimeError, NotImplementedError, ValueError,
            zipfile.BadZipFile, zipfile.LargeZipFile) as error:
        raise PresetError(f"{path}: not a readable preset pack: {error}", path) from None
    except Exception as error:   # noqa: BLE001 - zlib.error and whatever a hostile zip raises
        raise PresetError(f"{path}: not a readable preset pack: {type(error).__name__}: "
                          f"{error}", path) from None
    orphans = sorted(set(thumbnails) - {preset["id"] for preset in presets})
    if orphans:
        raise PresetError(f"{path}:{orphans[0]}.png: a thumbnail of no preset in the pack",
                          path)
    return presets, thumbnails

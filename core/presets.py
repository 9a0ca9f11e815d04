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
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from .effects import RESOLUTIONS, check_loop, check_parameters

__all__ = ["CATEGORIES", "PresetError", "SCHEMA_VERSION", "load_preset", "migrate",
           "scan_library", "to_json", "validate"]

SCHEMA_VERSION = 1
CATEGORIES = ("Fire", "Smoke", "Atmosphere", "Magic")
INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")
TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")
CLASSIFICATIONS = ("PRE_INTEGRATED", "POST_CLASSIFIED", "PRE_CLASSIFIED")
ID_PATTERN = re.compile(r"^[a-z0-9][a-z0-9_]*(\.[a-z0-9][a-z0-9_]*)*$")
MAX_COLOUR = 1000.0        # scene-linear emission colours above 1 are allowed, to a point

# version -> function turning a preset of that version into one of the next version
MIGRATIONS = {}


class PresetError(ValueError):
    """A preset file that does not validate: the message names the file and the key."""


def _fail(source, key, problem):
    raise PresetError(f"{source}: {key}: {problem}")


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
        _fail(source, key, f"must be a number, got {value!r}")
    if integer and not float(value).is_integer():
        _fail(source, key, f"must be an integer, got {value!r}")
    if not math.isfinite(value) or not lo <= value <= hi:
        _fail(source, key, f"{value!r} is outside [{lo}, {hi}]")
    return int(value) if integer else float(value)


def _choice(source, key, value, allowed):
    if value not in allowed:
        _fail(source, key, f"{value!r} is not one of {list(allowed)}")
    return value


def _text(source, key, value, empty=False):
    if not isinstance(value, str) or (not empty and not value.strip()):
        _fail(source, key, f"must be {'a' if empty else 'a non-empty'} string, got {value!r}")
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
    if not isinstance(colours, list) or len(colours) != len(positions):
        _fail(source, f"{where}.colours", f"must list one colour per position "
                                         f"({len(positions)})")
    checked = [_number(source, f"{where}.positions[{i}]", p, 0.0, 1.0)
               for i, p in enumerate(positions)]
    if any(b < a for a, b in zip(checked, checked[1:])):
        _fail(source, f"{where}.positions", "must not decrease")
    return {"positions": checked,
            "colours": [_colour(source, f"{where}.colours[{i}]", c, 4, alpha_at=3)
                        for i, c in enumerate(colours)],
            "interpolation": _choice(source, f"{where}.interpolation",
                                     ramp.get("interpolation", "LINEAR"), INTERPOLATIONS)}


def _emission(source, where, emission):
    _keys(source, where, emission, ("grid", "strength"), ("blackbody", "ramp"))
    out = {"grid": _text(source, f"{where}.grid", emission["grid"]),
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


def migrate(data, source="preset"):
    """``data`` brought to SCHEMA_VERSION through MIGRATIONS (a copy); a version this
    extension does not know is refused."""
    if not isinstance(data, dict):
        _fail(source, "(file)", "a preset is one JSON object")
    version = data.get("schema_version")
    if version is None:
        _fail(source, "schema_version", "missing")
    if (isinstance(version, bool) or not isinstance(version, int)
            or (version < 1 and version not in MIGRATIONS)):
        _fail(source, "schema_version", f"{version!r} is not a schema version")
    if version > SCHEMA_VERSION:
        _fail(source, "schema_version", f"{version} is newer than this extension's "
                                        f"{SCHEMA_VERSION}: update the extension")
    data = json.loads(json.dumps(data))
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
    preset["id"] = _text(source, "id", data["id"])
    if not ID_PATTERN.match(preset["id"]):
        _fail(source, "id", f"{preset['id']!r}: lower-case words joined by '.' or '_'")
    preset["name"] = _text(source, "name", data["name"])
    preset["category"] = _choice(source, "category", data["category"], CATEGORIES)
    tags = data["tags"]
    if not isinstance(tags, list) or not all(isinstance(t, str) and t for t in tags):
        _fail(source, "tags", "must be a list of non-empty strings")
    preset["tags"] = list(tags)
    preset["description"] = _text(source, "description", data["description"])
    if "\n" in preset["description"]:
        _fail(source, "description", "must be one line")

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
    if not isinstance(surfaces, list):
        _fail(source, "isosurfaces", "must be a list")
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
        parameters = generator.get("parameters", {})
        if not isinstance(parameters, dict):
            _fail(source, "generator.parameters", "must be an object")
        try:
            check_parameters(generator["name"], parameters)
            check_loop(generator["name"], generator.get("loop"))
        except ValueError as error:
            raise PresetError(f"{source}: {error}") from None
        preset["generator"] = {
            "name": generator["name"], "parameters": dict(parameters),
            "seed": _number(source, "generator.seed", generator.get("seed", 0), 0, 2 ** 31,
                            integer=True),
            "resolution": _choice(source, "generator.resolution",
                                  generator.get("resolution", "medium"), tuple(RESOLUTIONS)),
            "loop": None if generator.get("loop") is None else float(generator["loop"])}
    else:
        preset["generator"] = None
    return preset


def load_preset(path):
    """The validated preset in the JSON file ``path`` (PresetError naming it otherwise)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise PresetError(f"{path}: cannot be read: {error}") from None
    except json.JSONDecodeError as error:
        raise PresetError(f"{path}: not JSON: {error}") from None
    return validate(data, str(path))


def to_json(preset):
    """The preset as the JSON text a file holds (stable key order, one value per line)."""
    data = {key: value for key, value in preset.items() if value not in (None, [])}
    look = {key: value for key, value in data["look"].items() if value is not None}
    data["look"] = look
    return json.dumps(data, indent=2) + "\n"


def scan_library(directories):
    """{id: (preset, path, directory index)} of every ``*.json`` but ``_*.json`` (the
    library's own records) under ``directories`` (in
    order; a later directory's preset of the same id replaces an earlier one, so user presets
    override factory ones), and the [PresetError] of files that did not validate."""
    found, errors = {}, []
    for index, directory in enumerate(directories):
        directory = Path(directory)
        if not directory.is_dir():
            continue
        for path in sorted(directory.rglob("*.json")):
            if path.name.startswith("_"):
                continue          # the library's own records (thumbnails), not presets
            try:
                preset = load_preset(path)
            except PresetError as error:
                errors.append(error)
                continue
            found[preset["id"]] = (preset, path, index)
    return found, errors


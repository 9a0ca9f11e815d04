# SPDX-License-Identifier: GPL-3.0-or-later
"""Effect presets as versioned JSON data, bpy-free: the schema, its validation and
migration (docs/design.md §11).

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

Reading preset files and thumbnails from strangers, with the limits that come before
``validate``, and the library scan: :mod:`core.preset_files`; preset packs (.zip):
:mod:`core.preset_packs`.
"""

from __future__ import annotations

import json
import math
import re
import unicodedata

from .effects import RESOLUTIONS, check_loop, check_parameters
from .ramp_stops import check_stops, show

__all__ = ["CATEGORIES", "PresetError", "SCHEMA_VERSION", "migrate", "nesting_problem",
           "printable_problem", "to_json", "validate"]

SCHEMA_VERSION = 1
CATEGORIES = ("Fire", "Smoke", "Atmosphere", "Magic")
INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")
TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")
CLASSIFICATIONS = ("PRE_INTEGRATED", "POST_CLASSIFIED", "PRE_CLASSIFIED")
ID_PATTERN = re.compile(r"^[a-z0-9][a-z0-9_]*(\.[a-z0-9][a-z0-9_]*)*$")
MAX_COLOUR = 1000.0        # scene-linear emission colours above 1 are allowed, to a point

# Limits on what a preset holds (files from strangers: core.preset_files).
MAX_NESTING = 16                     # a preset nests 6 deep
MAX_ID = 64
MAX_NAME = 64
MAX_DESCRIPTION = 240
MAX_TAGS, MAX_TAG = 16, 32
MAX_GRID_NAME = 64
MAX_ISOSURFACES = 16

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


def to_json(preset):
    """The preset as the JSON text a file holds (stable key order, one value per line)."""
    data = {key: value for key, value in preset.items() if value not in (None, [])}
    look = {key: value for key, value in data["look"].items() if value is not None}
    data["look"] = look
    return json.dumps(data, indent=2) + "\n"

# SPDX-License-Identifier: GPL-3.0-or-later
"""Effect presets on Blender data: the factory and user libraries, applying a preset to a
volume (whole or not at all), reading a volume's look back into a preset, and building an
effect volume from a preset's generator (docs/design.md §11)."""

import hashlib
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import bpy
from mathutils import Vector

from ..core import presets as core_presets
from ..core.preset_files import preset_files, scan_library
from ..core.blackbody import blackbody_rgb
from ..core.effects import LOOP_RANGE, ONE_SHOT, RESOLUTIONS, duration, generate
from .ramp import (BLACKBODY_SIGMA, RAMP_NODE, ensure_emission_ramp_node, ensure_ramp_node,
                   ramp_state, restore_ramp, set_ramp_stops, volume_ramp, working_space)

FACTORY_DIRECTORY = Path(__file__).resolve().parent.parent / "presets"
USER_FALLBACK = "piv_presets"      # outside the extension system (a checkout, the tests)
BLACKBODY_STOPS = 9


def user_directory(package, create=False):
    """Where user presets live: the extension's user folder (Blender keeps it when the
    extension is updated or disabled and deletes it when the extension is uninstalled; the
    extension's own folder is replaced by an update), or, when the add-on does not run as an
    installed extension, Blender's config folder."""
    try:
        return Path(bpy.utils.extension_path_user(package, path="presets", create=create))
    except ValueError:
        path = Path(bpy.utils.user_resource("CONFIG", path=USER_FALLBACK, create=create))
        return path


_library_cache = {}
SOURCES = ("factory", "user")


def _signature(directories):
    """What the library's files are now (paths, sizes, modification times): a directory
    listing, no file read; a file that cannot be looked at (a broken link) is listed as such."""
    entries = []
    for directory in directories:
        paths, errors = preset_files(directory) if Path(directory).is_dir() \
            else ([], [])
        for path in paths:
            try:
                info = path.stat()
                entries.append((str(path), info.st_size, info.st_mtime_ns, info.st_ino))
            except OSError as error:
                entries.append((str(path), type(error).__name__))
        entries += [str(error) for error in errors]
    return tuple(entries)


def library(package):
    """({id: (preset, path, "factory" | "user")}, [PresetError]) of the factory presets and
    the user's. A file that cannot be read, does not validate, or has an id another file
    already has (a factory preset's: a user file never changes what a factory preset means)
    is left out and named in the errors; the rest works. Read and validated again only when
    a file changed: menus and the panel ask for it on every redraw."""
    directories = [FACTORY_DIRECTORY, user_directory(package)]
    signature = _signature(directories)
    cached = _library_cache.get(package)
    if cached is None or cached[0] != signature:
        found, errors = scan_library(directories, labels=SOURCES)
        cached = (signature, ({pid: (preset, path, SOURCES[index])
                               for pid, (preset, path, index) in found.items()}, errors))
        _library_cache[package] = cached
    return cached[1]


def find(package, preset_id):
    presets, _errors = library(package)
    if preset_id not in presets:
        raise ValueError(f"no preset {preset_id!r}; known: {sorted(presets)}")
    return presets[preset_id]


def user_preset_named(found, name, other_than=None):
    """(id, path) of the user preset called ``name`` (case and surrounding blanks aside) in
    the library ``found``, but ``other_than``; None when there is none."""
    wanted = str(name).strip().casefold()
    for pid, (preset, path, source) in sorted(found.items()):
        if source == "user" and pid != other_than and \
                preset["name"].strip().casefold() == wanted:
            return pid, path
    return None


def free_id(found, directory, name):
    """A user preset id for ``name`` that nothing has: not a preset of the library, and no
    file of that name in the user folder, even one the library left out (``user.my_smoke``,
    then ``user.my_smoke_2`` ...): two names that slug alike never share a file."""
    slug = re.sub(r"[^a-z0-9_]+", "_", str(name).lower()).strip("_")[:40].strip("_")
    slug = slug or "preset"
    for number in range(1, 10000):
        pid = f"user.{slug}" if number == 1 else f"user.{slug}_{number}"
        if pid not in found and not os.path.lexists(Path(directory) / f"{pid}.json"):
            return pid
    raise ValueError(f"no free preset id for {name!r}")


def write_files(entries):
    """Write each (path, bytes, replace) whole or none of them: a new file is created only
    where nothing is (not even a link: never written through), a replaced one through a
    temporary file renamed over it (the entry, never a link's target). Should one fail, the
    files written so far are removed and the replaced ones get their bytes back."""
    done, temporary = [], None
    try:
        for path, data, replace in entries:
            path = Path(path)
            old = path.read_bytes() if replace and path.is_file() else None
            target = path.with_name(f".{path.name}.{os.getpid()}.tmp") if replace else path
            descriptor = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL |
                                 getattr(os, "O_NOFOLLOW", 0), 0o644)
            temporary = target if replace else None
            if not replace:
                done.append((path, None))
            with os.fdopen(descriptor, "wb") as stream:
                stream.write(data)
            if replace:
                os.replace(target, path)
                temporary = None
                done.append((path, old))
    except OSError:
        if temporary is not None:
            temporary.unlink(missing_ok=True)
        for path, old in reversed(done):
            if old is None:
                path.unlink(missing_ok=True)
            else:
                path.write_bytes(old)
        raise


def _merge(base, overrides):
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def with_overrides(preset, overrides, source):
    """``preset`` with ``overrides`` (nested keys) merged in, validated again."""
    if not overrides:
        return preset
    if not isinstance(overrides, dict):
        raise core_presets.PresetError(f"{source}: overrides must be a dict of preset keys, "
                                       f"got {type(overrides).__name__}")
    problem = core_presets.nesting_problem(overrides)
    if problem is not None:
        raise core_presets.PresetError(f"{source}: overrides {problem}")
    return core_presets.validate(_merge(json.loads(core_presets.to_json(preset)), overrides),
                                 source)


def blackbody_stops(kelvin, normalise):
    """(positions, rgba) of a blackbody emission ramp from ``kelvin[0]`` at position 0 to
    ``kelvin[1]`` at 1 (black below the low end's glow: position 0 is black). ``peak``: the
    hottest stop's brightest channel is 1 (strength sets the light); ``physical``: light per
    Blender unit (Stefan–Boltzmann x the Blackbody colour, as Principled Volume emits).
    The colours are in the file's working space (``working_space``)."""
    positions = np.linspace(0.0, 1.0, BLACKBODY_STOPS)
    temperatures = kelvin[0] + positions * (kelvin[1] - kelvin[0])
    colours = blackbody_rgb(temperatures, clip_negative=True, working_space=working_space())
    if normalise == "physical":
        colours *= (BLACKBODY_SIGMA * temperatures ** 4)[:, None]
    else:
        colours *= (temperatures / kelvin[1])[:, None] ** 4
        colours /= colours[-1].max()
    colours[0] = 0.0
    return [float(p) for p in positions], [(*map(float, c), 0.0) for c in colours]


def largest_extent(obj):
    """The object's largest world extent (its bounding box), what optical depths are across."""
    corners = np.array([obj.matrix_world @ Vector(c) for c in obj.bound_box])
    extent = float((corners.max(axis=0) - corners.min(axis=0)).max())
    return extent if extent > 0 else 1.0


def check_grids(owner, obj, preset):
    """ValueError, before anything changes, when the volume's file lacks the grid the
    preset's emission field names (an imported smoke given a fire preset)."""
    emission = preset["look"]["emission"]
    if emission is None or not isinstance(owner, bpy.types.Volume) or not owner.filepath:
        return
    from .vdb import list_grids
    from .frame_files import frame_file
    path = frame_file(obj)
    if not path or not os.path.exists(path):
        return                    # nothing to check yet (the frame has no file)
    names = [name for name, _type in list_grids(path)]
    if emission["grid"] not in names:
        raise ValueError(f"{obj.name} has no {emission['grid']!r} grid for preset "
                         f"{preset['id']!r}'s emission field (its grids: {names})")


_RAMP_TREES = ("ramp_tree", "emission_ramp_tree")
# Set first when putting a look back: their update reads the grid's range, which the
# saved range values then replace.
_FIRST = ("grid_name", "emission_grid")


def _look_state(owner):
    """What ``apply`` may change on ``owner``, to put back should it fail midway: every
    plain ``piv`` setting, the isosurfaces, and each ramp tree with its stops."""
    piv = owner.piv
    values = {}
    for prop in piv.bl_rna.properties:
        if prop.identifier in ("rna_type", "name") or prop.is_readonly or \
                prop.type in ("POINTER", "COLLECTION"):
            continue
        value = getattr(piv, prop.identifier)
        values[prop.identifier] = tuple(value) if getattr(prop, "is_array", False) else value
    surfaces = [(s.enabled, s.value, tuple(s.colour), s.opacity) for s in piv.isosurfaces]
    trees = {}
    for attribute in _RAMP_TREES:
        tree = getattr(piv, attribute)
        node = tree.nodes.get(RAMP_NODE) if tree is not None else None
        trees[attribute] = (tree, ramp_state(node.color_ramp) if node is not None else None)
    return values, surfaces, trees


def _restore_look(owner, state):
    values, surfaces, trees = state
    piv = owner.piv
    order = [key for key in _FIRST if key in values] + \
        [key for key in values if key not in _FIRST]
    for key in order:          # only what differs: an update runs even for the same value
        current = getattr(piv, key)
        if (tuple(current) if isinstance(values[key], tuple) else current) != values[key]:
            setattr(piv, key, values[key])
    piv.isosurfaces.clear()
    for enabled, value, colour, opacity in surfaces:
        item = piv.isosurfaces.add()
        item.enabled, item.value, item.colour, item.opacity = enabled, value, colour, opacity
    for attribute, (tree, ramp) in trees.items():
        current = getattr(piv, attribute)
        if current is not None and current != tree:      # made by the failed attempt
            setattr(piv, attribute, tree)
            if current.users == 0:
                bpy.data.node_groups.remove(current)
        if tree is not None and ramp is not None:
            restore_ramp(tree.nodes[RAMP_NODE].color_ramp, ramp)


def apply(owner, obj, preset):
    """Give volume ``owner`` (on object ``obj``) the look of a validated ``preset``: every
    setting it names, all or nothing (should Blender refuse something midway, the volume
    gets its look back and ValueError names the object), and remember where it came from."""
    check_grids(owner, obj, preset)
    emission = preset["look"]["emission"]
    emission_stops = None
    if emission is not None:          # computed before anything changes
        if "blackbody" in emission:
            emission_stops = (*blackbody_stops(emission["blackbody"]["kelvin"],
                                               emission["blackbody"]["normalise"]), "LINEAR")
        else:
            emission_stops = (emission["ramp"]["positions"],
                              [tuple(c) for c in emission["ramp"]["colours"]],
                              emission["ramp"]["interpolation"])
    state = _look_state(owner)
    try:
        _set_look(owner, obj, preset, emission_stops)
    except (RuntimeError, TypeError, ValueError, AttributeError) as error:
        _restore_look(owner, state)
        raise ValueError(f"{obj.name}: preset {preset['id']!r} could not be applied "
                         f"(nothing changed): {error}") from None


def _set_look(owner, obj, preset, emission_stops):
    look, piv = preset["look"], owner.piv
    extent = largest_extent(obj)
    ramp = look["ramp"]
    set_ramp_stops(ensure_ramp_node(owner).color_ramp, ramp["positions"],
                   [tuple(c) for c in ramp["colours"]], ramp["interpolation"],
                   f"{obj.name}: look.ramp")
    piv.ramp_source = "VOLUME"
    extinction = look["extinction"]
    piv.extinction = (extinction["optical_depth"] / extent if "optical_depth" in extinction
                      else extinction["per_unit"])
    piv.colour_model = look["colour_model"]
    emission = look["emission"]
    if emission is None:
        piv.emission_grid = ""
    else:
        piv.emission_grid = emission["grid"]    # reads its range (fitted to the data), ramp
        set_ramp_stops(ensure_emission_ramp_node(owner).color_ramp, *emission_stops,
                       what=f"{obj.name}: look.emission.ramp")
        piv.emission_strength = emission["strength"] / extent
    scattering = look["scattering"]
    piv.scattering = scattering is not None
    if scattering is not None:
        piv.albedo_source = "RAMP" if scattering["albedo"] == "ramp" else "COLOUR"
        if scattering["albedo"] != "ramp":
            piv.albedo = scattering["albedo"]
        piv.anisotropy, piv.world_ambient = scattering["anisotropy"], scattering["world_light"]
    render = preset["render"]
    piv.technique, piv.classification = render["technique"], render["classification"]
    piv.sampling_rate = render["sampling_rate"]
    piv.isosurfaces.clear()
    for surface in preset["isosurfaces"]:
        item = piv.isosurfaces.add()
        item.value, item.colour, item.opacity = (surface["value"], surface["colour"],
                                                 surface["opacity"])
    piv.mode = "MIXED" if preset["isosurfaces"] else "DVR"
    piv.enabled = True
    piv.preset_id, piv.preset_version = preset["id"], preset["schema_version"]
    piv.preset_digest = look_digest(owner)


def look_digest(owner):
    """A digest of the settings a preset sets, to tell whether the look was edited since."""
    piv = owner.piv
    ramp = volume_ramp(owner)
    stops = ([(e.position, tuple(e.color)) for e in ramp.elements] if ramp is not None else [])
    emission = []
    if piv.emission_grid and piv.emission_ramp_tree is not None:
        node = ensure_emission_ramp_node(owner)
        emission = [(e.position, tuple(e.color)) for e in node.color_ramp.elements]
    fields = (stops, piv.extinction, piv.colour_model, piv.emission_grid, emission,
              piv.emission_strength, piv.scattering, piv.albedo_source, tuple(piv.albedo),
              piv.anisotropy, piv.world_ambient, piv.technique, piv.classification,
              piv.sampling_rate, [(i.value, tuple(i.colour), i.opacity) for i in piv.isosurfaces])
    return hashlib.sha1(repr(fields).encode()).hexdigest()[:16]


def is_modified(owner):
    piv = owner.piv
    return bool(piv.preset_id) and look_digest(owner) != piv.preset_digest


def preset_of(owner, obj, preset_id, name, category="Smoke"):
    """The volume's current look as a preset (validated): its ramp, extinction as an optical
    depth across the object, emission field, scattering, render settings, isosurfaces."""
    piv = owner.piv
    extent = largest_extent(obj)
    ramp = volume_ramp(owner)
    elements = sorted(ramp.elements, key=lambda e: e.position) if ramp is not None else []
    look = {"ramp": {"positions": [e.position for e in elements],
                     "colours": [list(e.color) for e in elements],
                     "interpolation": ramp.interpolation if ramp is not None else "LINEAR"},
            "colour_model": piv.colour_model,
            "blend": "EMISSIVE" if piv.emission_grid or not piv.scattering else "ABSORBING",
            "extinction": {"optical_depth": piv.extinction * extent}}
    if piv.emission_grid:
        node = ensure_emission_ramp_node(owner)
        stops = sorted(node.color_ramp.elements, key=lambda e: e.position)
        look["emission"] = {"grid": piv.emission_grid,
                            "strength": piv.emission_strength * extent,
                            "ramp": {"positions": [e.position for e in stops],
                                     "colours": [list(e.color) for e in stops],
                                     "interpolation": node.color_ramp.interpolation}}
    if piv.scattering:
        look["scattering"] = {"albedo": "ramp" if piv.albedo_source == "RAMP"
                              else list(piv.albedo), "anisotropy": piv.anisotropy,
                              "world_light": piv.world_ambient}
    data = {"schema_version": core_presets.SCHEMA_VERSION, "id": preset_id, "name": name,
            "category": category, "tags": ["user"], "description": f"Saved from {obj.name}.",
            "look": look,
            "render": {"technique": piv.technique, "classification": piv.classification,
                       "sampling_rate": piv.sampling_rate},
            "isosurfaces": [{"value": i.value, "colour": list(i.colour), "opacity": i.opacity}
                            for i in piv.isosurfaces]}
    return core_presets.validate(data, f"the look of {obj.name}")


def write_effect_file(path, grids, voxel_size):
    """The generator's grids as one VDB file (every grid on one transform, so the density and
    the flame share voxels), through Blender's bundled OpenVDB."""
    from .vdb import openvdb_module
    openvdb = openvdb_module()
    written = []
    for name, array in grids.items():
        grid = openvdb.FloatGrid()
        grid.copyFromArray(np.ascontiguousarray(array, dtype=np.float32))
        v = float(voxel_size)
        t = (0.5 - array.shape[0] / 2.0) * v      # voxel centres centred on the origin
        grid.transform = openvdb.createLinearTransform(
            matrix=[[v, 0, 0, 0], [0, v, 0, 0], [0, 0, v, 0], [t, t, t, 1]])
        grid.name = name
        written.append(grid)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    openvdb.write(str(path), grids=written)
    return path


def effect_spec(preset, resolution=None, seed=None, frame_start=0):
    """The generator of ``preset`` resolved to voxels and a seed: what an effect volume
    records (``piv.effect_generator``) to regenerate any frame. ``loop``: its loop period in
    seconds (None: it does not loop); ``frame_start``: the frame at which its time is 0 (a
    one-shot starts there, a loop's first frame is there)."""
    generator = preset["generator"]
    if generator is None:
        raise ValueError(f"preset {preset['id']!r} has no generator: apply it to a volume "
                         "instead")
    tier = resolution or generator["resolution"]
    if isinstance(tier, str):
        if tier not in RESOLUTIONS:
            raise ValueError(f"resolution {tier!r} is not one of {sorted(RESOLUTIONS)} or a "
                             "number of voxels")
        tier = RESOLUTIONS[tier]
    return {"name": generator["name"], "parameters": dict(generator["parameters"]),
            "seed": generator["seed"] if seed is None else int(seed), "voxels": int(tier),
            "loop": generator.get("loop"), "frame_start": int(frame_start)}


def scene_fps(scene):
    return scene.render.fps / scene.render.fps_base


def loop_frames(spec, scene):
    """How many frames one loop of the effect lasts at the scene's frame rate (a whole
    number, at least 2), or None when it does not loop."""
    loop = spec.get("loop")
    return max(2, round(loop * scene_fps(scene))) if loop else None


def effect_time(spec, scene, frame):
    """(time in seconds, loop period in seconds or None) of the effect at ``frame``: frames
    count from its ``frame_start``; a loop lasts a whole number of frames (``loop_frames``)
    and its time wraps by whole frames, so frame start + loop_frames is frame start again,
    bit for bit."""
    fps = scene_fps(scene)
    offset = frame - spec.get("frame_start", 0)
    frames = loop_frames(spec, scene)
    if frames is None:
        return offset / fps, None
    return (offset % frames) / fps, frames / fps


def effect_frame(spec, scene, frame, velocity=False):
    """The grids of an effect ``spec`` (``effect_spec``) at the scene's ``frame``."""
    time, period = effect_time(spec, scene, frame)
    return generate(spec["name"], spec["voxels"], time, spec["seed"], spec["parameters"],
                    period, velocity)


def plays_once(spec):
    """Whether the effect is a one-shot (it shows only during its life, never repeats)."""
    return spec["name"] in ONE_SHOT


def effect_range(spec, scene):
    """(first, last) frame a bake of the effect covers by default: one loop, or a one-shot's
    whole life, from its ``frame_start``; an effect that goes on: the scene's range."""
    first = spec.get("frame_start", 0)
    frames = loop_frames(spec, scene)
    if frames is None:
        life = duration(spec["name"], spec["parameters"])
        if life is None:
            return scene.frame_start, scene.frame_end
        frames = max(1, math.ceil(life * scene_fps(scene)))
    return first, first + frames - 1


def fit_loop(spec, scene, frames):
    """``spec`` with its loop made to last a whole fraction of ``frames`` (the divisor of
    ``frames`` nearest to its loop's length, within ``LOOP_RANGE``), so a sequence of
    ``frames`` frames repeats seamlessly; unchanged when it does not loop, or when no
    divisor of ``frames`` makes a loop (a range shorter than the shortest loop)."""
    length = loop_frames(spec, scene)
    if length is None or frames % length == 0:
        return spec
    fps = scene_fps(scene)
    lo, hi = LOOP_RANGE
    divisors = [d for d in range(2, frames + 1) if frames % d == 0 and lo <= d / fps <= hi]
    if not divisors:
        return spec
    best = min(divisors, key=lambda d: (abs(d - length), d))
    return dict(spec, loop=best / fps)


def bake_effect(owner, directory, name, frame_start, frame_end, scene):
    """Write the effect of ``owner`` (its ``piv.effect_generator``) for every frame from
    ``frame_start`` to ``frame_end`` as a numbered VDB sequence ``<name>_0001.vdb …`` in
    ``directory`` and make the volume play it from ``frame_start`` (F12 animation and
    ``blender -b -a`` then render the motion). A looping effect's loop is first fitted to the
    range (``fit_loop``) and recorded, so the sequence repeats seamlessly and Regenerate Each
    Frame plays the same frames. Returns the first file."""
    if not owner.piv.effect_generator:
        raise ValueError(f"{owner.name} is not a generated effect (api.add_effect makes one)")
    if frame_end < frame_start:
        raise ValueError(f"frame_end {frame_end} is before frame_start {frame_start}")
    from .volume_files import claim
    spec = json.loads(owner.piv.effect_generator)
    fitted = fit_loop(spec, scene, frame_end - frame_start + 1)
    written = []
    try:
        for number, frame in enumerate(range(frame_start, frame_end + 1), start=1):
            path = os.path.join(directory, f"{name}_{number:04d}.vdb")
            write_effect_file(path, effect_frame(fitted, scene, frame), 2.0 / spec["voxels"])
            written.append(path)
    finally:
        claim(written)                 # the extension's files, even of a bake cut short
    if fitted is not spec:
        owner.piv.effect_generator = json.dumps(fitted, sort_keys=True)
    return written[0]

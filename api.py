# SPDX-License-Identifier: GPL-3.0-or-later
"""Scripting API: volumes and transfer functions for pre-integrated rendering.

    from bl_ext.user_default.preintegrated_volumes import api
    obj = api.add_volume(array, name="Smoke", voxel_size=0.05, value_range=(0.0, 1.0))
    api.set_ramp(obj, [0.0, 0.5, 1.0], [(0, 0, 0, 0), (1, 0.3, 0, 0.5), (1, 1, 1, 1)],
                 extinction=20.0)
"""

import os
import re
import uuid

import numpy as np
import bpy

from .blender.ramp import ensure_ramp_node, set_ramp_stops
from .blender.vdb import all_finite, write_vdb
from .blender.volume_files import link_path, output_directory
from .blender.volume_source import settings_owner
from .core.readers import data_range

PACKAGE = __package__


def cache_directory():
    """Where generated VDB files go: ``//piv_volumes`` beside a saved .blend, else a folder
    of this session that moves beside the .blend on its first save (never the extension's
    own or user folder, which the extension manager deletes)."""
    return output_directory()


def _file_name(name):
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "volume"
    return f"{safe}_{uuid.uuid4().hex[:8]}.vdb"


def add_volume(array, name="Volume", voxel_size=1.0, value_range=None):
    """A new Volume object from a numeric array indexed ``[x, y, z]``, linked to the active
    collection; ``value_range`` maps data values to the transfer-function scalar [0, 1].
    Without one, float data maps (0, 1) and integer or boolean data its min-max range, as
    File > Import does (a constant field maps to the end of the ramp, so it shows)."""
    array = np.asarray(array)
    if array.dtype.kind not in "biuf":
        raise ValueError(f"volume data must be real numbers (bool, int or float), got "
                         f"dtype {array.dtype}")
    if array.ndim != 3 or min(array.shape) < 1:
        raise ValueError(f"volume data must be a non-empty 3D array, got shape {array.shape}")
    if not all_finite(array):
        raise ValueError("volume data contains NaN or infinite values")
    if value_range is None:
        value_range = (0.0, 1.0) if array.dtype.kind == "f" else data_range(array)
    lo, hi = (float(v) for v in value_range)
    if not hi > lo:
        raise ValueError(f"value_range must be increasing, got {value_range}")
    if not np.all(np.asarray(voxel_size, dtype=float) > 0):
        raise ValueError(f"voxel_size must be positive, got {voxel_size}")

    path = write_vdb(array, os.path.join(cache_directory(), _file_name(name)), voxel_size)
    volume = bpy.data.volumes.new(name)
    volume.filepath = link_path(path)
    volume.piv.value_min, volume.piv.value_max = lo, hi
    volume.piv.grid_name = "density"
    volume.piv.enabled = True
    ensure_ramp_node(volume)
    obj = bpy.data.objects.new(name, volume)
    bpy.context.collection.objects.link(obj)
    return obj


def _volume_of(obj):
    """The settings owner of a Volume object (or datablock) or a fluid gas domain."""
    if isinstance(obj, bpy.types.Volume):
        return obj
    owner = settings_owner(obj) if isinstance(obj, bpy.types.Object) else None
    if owner is None:
        raise ValueError(f"{getattr(obj, 'name', obj)!r} is not a volume object or a fluid "
                         "smoke/fire domain")
    return owner


def set_ramp(obj, positions, rgba, extinction=None, colour_model="tau_c",
             interpolation="LINEAR"):
    """Set the volume's ColorRamp transfer function (stops at ``positions`` with scene-linear
    ``rgba``), and its extinction and colour model."""
    volume = _volume_of(obj)
    from .core.transfer import TransferFunction
    # Validate through the core before touching Blender data: bad input changes nothing.
    TransferFunction.from_ramp(positions, rgba, interpolation=interpolation,
                               extinction=1.0 if extinction is None else extinction,
                               colour_model=colour_model)
    node = ensure_ramp_node(volume)
    set_ramp_stops(node.color_ramp, positions, rgba, interpolation)
    if extinction is not None:
        volume.piv.extinction = extinction
    volume.piv.colour_model = colour_model
    return volume


def set_scattering(obj, enabled=True, albedo=None, anisotropy=0.0, world_light=True):
    """Light the volume as a scattering medium (or, ``enabled=False``, back to emission):
    ``albedo`` an RGB in [0, 1] (None: the ramp's colour is the albedo), Henyey–Greenstein
    ``anisotropy`` in [-0.95, 0.95], ``world_light``: the world colour scatters as ambient
    light. The scene's Sun, Point and Spot lights (up to core.scattering.MAX_LIGHTS) light
    it, each self-shadowed. Bad values raise ValueError and change nothing."""
    volume = _volume_of(obj)
    from .core.scattering import ScatteringMedium
    medium = ScatteringMedium(None if albedo is None else tuple(albedo), float(anisotropy))
    piv = volume.piv
    piv.scattering = bool(enabled)
    piv.albedo_source = "RAMP" if medium.albedo is None else "COLOUR"
    if medium.albedo is not None:
        piv.albedo = medium.albedo
    piv.anisotropy = medium.anisotropy
    piv.world_ambient = bool(world_light)
    return volume


# ------------------------------------------------------------------ the effects library

def list_presets():
    """Every factory and user preset: [{id, name, category, tags, description, source
    ("factory" | "user"), path, generator}] sorted by category and name. Preset files that do
    not validate are left out (``piv.presets_check`` / the panel name them)."""
    from .blender import presets
    found, _errors = presets.library(PACKAGE)
    rows = [{"id": pid, "name": p["name"], "category": p["category"], "tags": list(p["tags"]),
             "description": p["description"], "source": source, "path": str(path),
             "generator": p["generator"]["name"] if p["generator"] else None}
            for pid, (p, path, source) in found.items()]
    return sorted(rows, key=lambda row: (row["category"], row["name"]))


def apply_preset(obj, preset_id, overrides=None):
    """Give a volume (or smoke/fire domain) the look of preset ``preset_id``, with
    ``overrides`` (nested keys of the preset, e.g. ``{"look": {"extinction":
    {"optical_depth": 2}}}``) merged in first. The preset is validated whole before anything
    changes: a bad id or override raises ValueError and changes nothing."""
    from .blender import presets
    owner = _volume_of(obj)
    preset, path, _source = presets.find(PACKAGE, preset_id)
    preset = presets.with_overrides(preset, overrides, f"{path} with overrides")
    target = obj if isinstance(obj, bpy.types.Object) else next(
        o for o in bpy.data.objects if o.data == owner)
    presets.apply(owner, target, preset)
    return owner


def add_effect(preset_id, *, resolution=None, seed=0, frame=None, name=None,
               frame_start=None):
    """A new Volume object playing preset ``preset_id``'s procedural effect: its generator's
    grids (``resolution``: "low" | "medium" | "high" or voxels per edge; ``seed``; at
    ``frame``, default the current one) written as a VDB next to the .blend
    (``cache_directory``), in a 2-unit box at the 3D cursor, with the preset's look and a
    matching material, so Cycles and EEVEE render it too. The effect's time is 0 at
    ``frame_start`` (default the scene's first frame): a one-shot (an explosion) starts
    there, a looping preset repeats every loop from there. ``bake_effect`` writes it over its
    frames so it plays on the timeline. No UI context needed: ``blender --background
    --python`` scripts use it."""
    import json
    from .blender import presets
    preset, _path, _source = presets.find(PACKAGE, preset_id)
    scene = bpy.context.scene
    spec = presets.effect_spec(preset, resolution, seed,
                               scene.frame_start if frame_start is None else frame_start)
    frame = scene.frame_current if frame is None else frame
    grids = presets.effect_frame(spec, scene, frame)
    name = name or preset["name"]
    path = presets.write_effect_file(os.path.join(cache_directory(), _file_name(name)),
                                     grids, 2.0 / spec["voxels"])
    volume = bpy.data.volumes.new(name)
    volume.filepath = link_path(path)
    volume.piv.grid_name = "density"
    volume.piv.value_min, volume.piv.value_max = 0.0, 1.0
    volume.piv.effect_generator = json.dumps(spec, sort_keys=True)
    ensure_ramp_node(volume)
    obj = bpy.data.objects.new(name, volume)
    bpy.context.collection.objects.link(obj)
    obj.location = scene.cursor.location
    bpy.context.view_layer.update()
    presets.apply(volume, obj, preset)
    if volume.piv.emission_grid:              # generated grids are already 0 … 1
        volume.piv.emission_value_min, volume.piv.emission_value_max = 0.0, 1.0
    _give_matching_material(obj, volume)
    return obj


def _give_matching_material(obj, volume):
    """The Cycles/EEVEE material of the volume's look, sharing its ramp (what Create
    Matching Material makes)."""
    from .operators.volume_ops import build_matching_material
    material = build_matching_material(volume)
    obj.data.materials.append(material)
    volume.piv.ramp_source, volume.piv.ramp_material = "MATERIAL", material


def bake_effect(obj, frame_start=None, frame_end=None):
    """Write the effect volume ``obj`` (made by ``add_effect``) for every frame of a range as
    a VDB sequence next to the .blend, and make it play that sequence: F12 animation and
    ``blender -b file.blend -a`` render the motion. The default range is the effect's own:
    one loop of a looping effect (the sequence then repeats seamlessly: the frame after the
    last is the first), a one-shot's whole life (nothing shows outside it), or the scene's
    range for an effect that goes on. A loop baked over another range is fitted to it
    (``presets.fit_loop``). Returns the first file's path."""
    import json
    from .blender import presets
    owner = _volume_of(obj)
    if not isinstance(owner, bpy.types.Volume):
        raise ValueError(f"{owner.name} is a simulation domain, not a generated effect")
    if not owner.piv.effect_generator:
        raise ValueError(f"{owner.name} is not a generated effect (api.add_effect makes one)")
    scene = bpy.context.scene
    spec = json.loads(owner.piv.effect_generator)
    default_start, default_end = presets.effect_range(spec, scene)
    start = default_start if frame_start is None else int(frame_start)
    end = (default_end if frame_start is None else start + default_end - default_start) \
        if frame_end is None else int(frame_end)
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", owner.name).strip("_") or "effect"
    first = presets.bake_effect(owner, cache_directory(), f"{stem}_{uuid.uuid4().hex[:6]}",
                                start, end, scene)
    spec = json.loads(owner.piv.effect_generator)
    owner.filepath = link_path(first)
    owner.piv.effect_live = False              # the baked frames play
    owner.is_sequence = True
    owner.frame_start, owner.frame_duration = start, end - start + 1
    owner.frame_offset = 0
    owner.sequence_mode = "CLIP" if presets.plays_once(spec) else "REPEAT"
    bpy.context.view_layer.update()
    return first


def render_flipbook(obj=None, frames=None, columns=None, filepath=None, file_format="PNG"):
    """Render ``frames`` (default: the scene's range) from the scene camera with PIV_RENDER
    into one sprite sheet (``columns`` per row, rows as needed; premultiplied alpha, PNG or
    OPEN_EXR) at ``filepath``, plus ``<filepath>.json`` (frames, layout, frame rate, tile
    resolution). ``obj``: the effect to show alone (None: every visible volume). Returns the
    sidecar's data."""
    import json
    from .blender.flipbook import render_sheet
    scene = bpy.context.scene
    frames = list(range(scene.frame_start, scene.frame_end + 1) if frames is None else frames)
    if not frames:
        raise ValueError("a flipbook needs at least one frame")
    if file_format not in ("PNG", "OPEN_EXR"):
        raise ValueError(f"file_format must be PNG or OPEN_EXR, got {file_format!r}")
    if filepath is None:
        raise ValueError("render_flipbook needs a filepath")
    columns = columns or int(np.ceil(np.sqrt(len(frames))))
    hidden = []
    if obj is not None:
        for other in scene.objects:
            if other.type == "VOLUME" and other is not obj and not other.hide_render:
                other.hide_render = True
                hidden.append(other)
    try:
        sidecar = render_sheet(scene, frames, columns, bpy.path.abspath(filepath), file_format)
    finally:
        for other in hidden:
            other.hide_render = False
    with open(bpy.path.abspath(filepath) + ".json", "w", encoding="utf-8") as stream:
        json.dump(sidecar, stream, indent=2)
    return sidecar


def save_preset(obj, name, category="Smoke"):
    """Save the volume's current look as a user preset ``user.<name>`` in the extension's
    user folder (kept across extension updates); returns its path."""
    from .blender import presets
    from .core.presets import to_json
    owner = _volume_of(obj)
    target = obj if isinstance(obj, bpy.types.Object) else next(
        o for o in bpy.data.objects if o.data == owner)
    slug = re.sub(r"[^a-z0-9_]+", "_", str(name).lower()).strip("_")
    if not slug:
        raise ValueError(f"a preset name needs letters or digits, got {name!r}")
    preset = presets.preset_of(owner, target, f"user.{slug}", str(name), category)
    directory = presets.user_directory(PACKAGE, create=True)
    path = directory / f"{preset['id']}.json"
    path.write_text(to_json(preset), encoding="utf-8")
    owner.piv.preset_id, owner.piv.preset_version = preset["id"], preset["schema_version"]
    owner.piv.preset_digest = presets.look_digest(owner)
    return str(path)


def _user_preset(preset_id):
    from .blender import presets
    found, _errors = presets.library(PACKAGE)
    if preset_id not in found:
        raise ValueError(f"no preset {preset_id!r}")
    preset, path, source = found[preset_id]
    if source != "user":
        raise ValueError(f"{preset_id!r} is a factory preset: only user presets change")
    return preset, path


def remove_preset(preset_id):
    """Delete user preset ``preset_id`` (its file and thumbnail); factory presets stay."""
    _preset, path = _user_preset(preset_id)
    path.unlink()
    path.with_suffix(".png").unlink(missing_ok=True)


def rename_preset(preset_id, name):
    """Give user preset ``preset_id`` a new display name (its id, and so the volumes that
    came from it, stay)."""
    import json
    from .core.presets import to_json, validate
    preset, path = _user_preset(preset_id)
    renamed = validate(dict(json.loads(to_json(preset)), name=str(name)), str(path))
    path.write_text(to_json(renamed), encoding="utf-8")
    return renamed


def export_presets(filepath, preset_ids=None):
    """Write a preset pack: a .zip of the given presets (default: every user preset) as
    ``<id>.json`` with their thumbnails. Returns the ids written."""
    import zipfile
    from .blender import presets
    found, _errors = presets.library(PACKAGE)
    ids = ([pid for pid, (_p, _path, source) in found.items() if source == "user"]
           if preset_ids is None else list(preset_ids))
    unknown = [pid for pid in ids if pid not in found]
    if unknown:
        raise ValueError(f"no preset {unknown[0]!r}")
    with zipfile.ZipFile(bpy.path.abspath(filepath), "w", zipfile.ZIP_DEFLATED) as pack:
        for pid in ids:
            _preset, path, _source = found[pid]
            pack.write(path, f"{pid}.json")
            if path.with_suffix(".png").exists():
                pack.write(path.with_suffix(".png"), f"{pid}.png")
    return ids


def import_presets(filepath):
    """Add the presets of a pack (.zip of ``<id>.json``, thumbnails optional) to the user
    presets. Every preset is validated before any is written: one bad file refuses the pack,
    naming the file and the key. Returns the ids added."""
    import zipfile
    from .blender import presets
    from .core.presets import PresetError, to_json, validate
    import json
    path = bpy.path.abspath(filepath)
    try:
        pack = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path}: not a preset pack: {error}") from None
    with pack:
        checked, thumbnails = [], {}
        for member in pack.namelist():
            if member.endswith(".png"):
                thumbnails[member[:-4]] = pack.read(member)
                continue
            if not member.endswith(".json"):
                raise ValueError(f"{path}: {member}: a pack holds only .json presets and .png "
                                 "thumbnails")
            source = f"{path}:{member}"
            try:
                data = json.loads(pack.read(member).decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as error:
                raise PresetError(f"{source}: not JSON: {error}") from None
            checked.append(validate(data, source))
    directory = presets.user_directory(PACKAGE, create=True)
    for preset in checked:
        (directory / f"{preset['id']}.json").write_text(to_json(preset), encoding="utf-8")
        if preset["id"] in thumbnails:
            (directory / f"{preset['id']}.png").write_bytes(thumbnails[preset["id"]])
    return [preset["id"] for preset in checked]

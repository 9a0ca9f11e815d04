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
from .blender.vdb import write_vdb
from .blender.volume_files import claim, link_path, output_directory
from .blender.volume_source import object_name, object_of, settings_owner
from .core.ramp_stops import check_stops
from .core.readers import checked_value_range, data_range
from .core.vdb_file import check_float32_data, checked_voxel_size

PACKAGE = __package__


def cache_directory():
    """Where generated VDB files go: ``//piv_volumes`` beside a saved .blend, else a folder
    of this session that moves beside the .blend on its first save (never the extension's
    own or user folder, which the extension manager deletes)."""
    return output_directory()


# Bytes of the volume's name kept in its file name (Blender keeps 63 in the object's name;
# the file name stays far below the 255 a file system allows).
FILE_NAME_PART = 40


def _file_name(name):
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name)[:FILE_NAME_PART].strip("_.") or "volume"
    return f"{safe}_{uuid.uuid4().hex[:8]}.vdb"


def _checked_volume_arguments(array, name, voxel_size, value_range):
    """(array, voxel (3 floats), (lo, hi)) or ValueError naming the argument; nothing is
    written or made before every argument passed."""
    if not isinstance(name, str):
        raise ValueError(f"name must be a string, got {name!r}")
    array = np.asarray(array)
    if array.dtype.kind not in "biuf":
        raise ValueError(f"array (the volume data) must be real numbers (bool, int or float), "
                         f"got dtype {array.dtype}")
    if array.ndim != 3 or min(array.shape) < 1:
        raise ValueError(f"array (the volume data) must be a non-empty 3D array, got shape "
                         f"{array.shape}")
    # before the float32 cast, which turns values beyond float32 into inf in the file
    check_float32_data(array, "array (the volume data)")
    if value_range is None:
        value_range = (0.0, 1.0) if array.dtype.kind == "f" else data_range(array)
    lo, hi = checked_value_range(value_range, "value_range")
    voxel = checked_voxel_size(voxel_size, array.shape, "voxel_size")
    return array, voxel, (lo, hi)


def add_volume(array, name="Volume", voxel_size=1.0, value_range=None):
    """A new Volume object from a numeric array indexed ``[x, y, z]``, linked to the active
    collection; ``value_range`` maps data values to the transfer-function scalar [0, 1].
    Without one, float data maps (0, 1) and integer or boolean data its min-max range, as
    File > Import does (a constant field maps to the end of the ramp, so it shows).
    ``voxel_size``: a positive number or one per axis. Bad arguments raise ValueError naming
    the argument and change nothing: values beyond float32 (the file's type), a voxel size
    that is not finite and positive, a range that is not two finite numbers float32 can
    tell apart."""
    try:
        array, voxel_size, (lo, hi) = _checked_volume_arguments(array, name, voxel_size,
                                                                value_range)
    except ValueError as error:
        raise ValueError(f"add_volume: {error}") from None

    path = write_vdb(array, os.path.join(cache_directory(), _file_name(name)), voxel_size)
    claim([path])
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


def _object_for(obj, owner):
    """The object the user means by ``obj`` (an object, or a settings datablock)."""
    if isinstance(obj, bpy.types.Object):
        return obj
    target = object_of(owner)
    if target is None:
        raise ValueError(f"{owner.name} is used by no object")
    return target


def set_ramp(obj, positions, rgba, extinction=None, colour_model="tau_c",
             interpolation="LINEAR"):
    """Set the volume's ColorRamp transfer function (stops at ``positions`` with scene-linear
    ``rgba``), and its extinction and colour model. A ColorRamp holds at most 32 stops
    (``reduce_ramp`` fits a longer colour map within a stated error); bad input raises
    ValueError naming the object and changes nothing."""
    volume = _volume_of(obj)
    from .core.transfer import TransferFunction
    name = object_name(volume) if not isinstance(obj, bpy.types.Object) else obj.name
    # Validate before touching Blender data: what a ColorRamp holds, then what the core
    # renders (colours and alpha >= 0, the extinction, the colour model).
    positions, rgba, interpolation = check_stops(positions, rgba, interpolation,
                                                 f"{name}: ramp")
    try:
        TransferFunction.from_ramp(positions, rgba, interpolation=interpolation,
                                   extinction=1.0 if extinction is None else extinction,
                                   colour_model=colour_model)
    except ValueError as error:
        raise ValueError(f"{name}: {error}") from None
    node = ensure_ramp_node(volume)
    set_ramp_stops(node.color_ramp, positions, rgba, interpolation, f"{name}: ramp")
    if extinction is not None:
        volume.piv.extinction = extinction
    volume.piv.colour_model = colour_model
    return volume


def reduce_ramp(positions, rgba, max_stops=32):
    """(positions, rgba, error): at most ``max_stops`` (<= 32, what a ColorRamp holds) of the
    stops of a LINEAR ramp such as a 256-entry colour map, chosen so the curve changes least;
    ``error`` is the largest difference from the original curve anywhere, in any channel
    (exact). ``set_ramp(obj, positions, rgba)`` then takes them."""
    from .core.ramp_stops import reduce_stops
    return reduce_stops(positions, rgba, max_stops)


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
    ("factory" | "user"), path, generator}] sorted by category and name. Preset files that
    cannot be read or do not validate are left out: ``preset_errors`` (and the panel's
    Presets menu) name each with the reason."""
    from .blender import presets
    found, _errors = presets.library(PACKAGE)
    rows = [{"id": pid, "name": p["name"], "category": p["category"], "tags": list(p["tags"]),
             "description": p["description"], "source": source, "path": str(path),
             "generator": p["generator"]["name"] if p["generator"] else None}
            for pid, (p, path, source) in found.items()]
    return sorted(rows, key=lambda row: (row["category"], row["name"]))


def preset_errors():
    """The preset files the library left out: [{path, message}], the message naming the
    file and the reason (not JSON, a key out of range, too big, nested too deep, an id that
    another preset already has ...)."""
    from .blender import presets
    _found, errors = presets.library(PACKAGE)
    return [{"path": str(error.path) if getattr(error, "path", None) else "",
             "message": str(error)} for error in errors]


def apply_preset(obj, preset_id, overrides=None):
    """Give a volume (or smoke/fire domain) the look of preset ``preset_id``, with
    ``overrides`` (nested keys of the preset, e.g. ``{"look": {"extinction":
    {"optical_depth": 2}}}``) merged in first. The preset is validated whole before anything
    changes: a bad id or override raises ValueError and changes nothing."""
    from .blender import presets
    owner = _volume_of(obj)
    preset, path, _source = presets.find(PACKAGE, preset_id)
    preset = presets.with_overrides(preset, overrides, f"{path} with overrides")
    presets.apply(owner, _object_for(obj, owner), preset)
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
    claim([path])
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
    from .blender.materials import attach_matching_material, build_matching_material
    material = build_matching_material(volume)
    attach_matching_material(obj, material)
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


def pack_for_farm(directory):
    """Copy the open (saved) .blend and every file its volumes play — VDB sequences whole,
    fluid domain caches — into ``directory`` (new or empty), with relative paths, so that
    the folder renders on any machine as it is (``blender -b <directory>/scene.blend -a``).
    Files inside the .blend's folder keep their place; others go under
    ``_outside_project/``. Returns {"blend", "files" (relative to ``directory``),
    "missing", "warnings"}; the open file is not changed."""
    from .blender.farm_pack import pack
    return pack(directory)


def render_flipbook(obj=None, frames=None, columns=None, filepath=None, file_format="PNG",
                    passes=("colour",), alpha="premultiplied", motion_convention="unity",
                    frame_step=1, view_transform=None, power_of_two=True, padding=0,
                    tile=None, overwrite=False):
    """Render the frames of ``obj`` (the effect shown alone; None: every volume) from the
    scene camera with PIV_RENDER into sprite sheets of the chosen ``passes`` and a JSON
    sidecar ``<filepath>.json``; returns the sidecar's data (docs/design.md §11,
    README *Game effects*).

    - ``frames``: default a generated effect's own frames (one loop, or a one-shot's life),
      else the scene's range; every ``frame_step``-th.
    - ``passes``: any of ``"colour"``, ``"six_way"`` (Unity's two lightmaps), ``"motion"``
      (``motion_convention`` ``"unity"`` or ``"sidefx"``), ``"emission"``, ``"depth"``;
      the colour sheet is ``filepath``, the others beside it (``<stem>_sixway_A.png``…).
    - ``file_format``: ``"PNG"`` (8-bit) or ``"OPEN_EXR"`` (32-bit float);
      ``alpha``: ``"premultiplied"`` or ``"straight"``; ``view_transform``: None for the
      scene's colour management (what F12 shows), or ``"Standard"`` / ``"Raw"``.
    - Layout: ``columns`` (None: the squarest), ``power_of_two`` columns and rows (and
      tiles), ``padding`` pixels of edge-extended gutter per tile side, ``tile`` the tile
      size in pixels (an int or (w, h); None: the scene's output size).
    - ``filepath``: default ``//<effect>_flipbook.png`` beside the saved .blend (an unsaved
      file needs one); existing files are replaced only with ``overwrite=True``.
    Everything is checked before anything renders; the scene is put back after."""
    from .blender import flipbook
    scene = bpy.context.scene
    request = flipbook.plan(scene, obj, frames=frames, columns=columns, filepath=filepath,
                            file_format=file_format, passes=passes, alpha=alpha,
                            motion_convention=motion_convention, frame_step=frame_step,
                            view_transform=view_transform, power_of_two=power_of_two,
                            padding=padding, tile=tile, overwrite=overwrite)
    job = flipbook.Flipbook(scene, obj, request)
    for _progress in job.steps():
        pass
    return job.write()


def save_preset(obj, name, category="Smoke", overwrite=False):
    """Save the volume's current look as a user preset named ``name`` in the extension's
    user folder (kept across extension updates, removed by an uninstall: export a pack to
    keep it); returns its path. Its id comes from the name (``user.my_smoke``) and is never
    one something already has (``my-smoke!`` becomes ``user.my_smoke_2``). A user preset of
    that name exists: ValueError, unless ``overwrite=True`` replaces it."""
    from .blender import presets
    from .core.presets import to_json
    owner = _volume_of(obj)
    target = _object_for(obj, owner)
    name = str(name)
    found, _errors = presets.library(PACKAGE)
    existing = presets.user_preset_named(found, name)
    if existing is not None and not overwrite:
        raise ValueError(f"a user preset {name!r} exists ({existing[1]}): pass "
                         "overwrite=True to replace it")
    directory = presets.user_directory(PACKAGE, create=True)
    preset_id = existing[0] if existing else presets.free_id(found, directory, name)
    preset = presets.preset_of(owner, target, preset_id, name, category)
    path = existing[1] if existing else directory / f"{preset_id}.json"
    presets.write_files([(path, to_json(preset).encode("utf-8"), existing is not None)])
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
    came from it, stay); a name another user preset has is refused."""
    import json
    from .blender import presets
    from .core.presets import to_json, validate
    preset, path = _user_preset(preset_id)
    found, _errors = presets.library(PACKAGE)
    other = presets.user_preset_named(found, name, other_than=preset_id)
    if other is not None:
        raise ValueError(f"a user preset {str(name)!r} exists ({other[1]}): choose another "
                         "name")
    renamed = validate(dict(json.loads(to_json(preset)), name=str(name)), str(path))
    presets.write_files([(path, to_json(renamed).encode("utf-8"), True)])
    return renamed


def export_presets(filepath, preset_ids=None, overwrite=False):
    """Write a preset pack: a .zip of the given presets (default: every user preset) as
    ``<id>.json`` with their thumbnails (small PNGs only). An existing file at ``filepath``
    is replaced only with ``overwrite=True``. Returns the ids written."""
    import zipfile
    from .blender import presets
    from .core.preset_files import thumbnail_file_problem
    from .core.presets import to_json
    found, _errors = presets.library(PACKAGE)
    ids = ([pid for pid, (_p, _path, source) in found.items() if source == "user"]
           if preset_ids is None else list(preset_ids))
    unknown = [pid for pid in ids if pid not in found]
    if unknown:
        raise ValueError(f"no preset {unknown[0]!r}")
    target = bpy.path.abspath(filepath)
    if os.path.lexists(target) and not overwrite:
        raise ValueError(f"{target} exists: pass overwrite=True to replace it")
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as pack:
        for pid in ids:
            preset, _path, _source = found[pid]
            pack.writestr(f"{pid}.json", to_json(preset))      # what was validated
            thumbnail = _path.with_suffix(".png")
            if thumbnail.exists() and thumbnail_file_problem(thumbnail) is None:
                pack.write(thumbnail, f"{pid}.png")
    return ids


def import_presets(filepath, overwrite=False):
    """Add the presets of a pack (.zip of ``<id>.json``, thumbnails ``<id>.png`` optional)
    to the user presets; returns the ids added. The pack is checked whole before any file is
    written (``core.preset_packs.read_pack``: sizes and member names from its zip directory
    before anything is inflated, every preset validated): one bad member refuses it, naming
    the member and the key. Nothing is replaced silently: a preset the user has with another
    look is a conflict (refused, unless ``overwrite=True``), one with a factory preset's id
    and another look always is (it would change what the factory preset means); a copy of
    what is already there adds nothing."""
    from .blender import presets
    from .core.preset_packs import read_pack
    from .core.presets import to_json
    path = bpy.path.abspath(filepath)
    checked, thumbnails = read_pack(path)
    found, _errors = presets.library(PACKAGE)
    directory = presets.user_directory(PACKAGE, create=True)
    writes, added, conflicts = [], [], []
    for preset in checked:
        pid, text = preset["id"], to_json(preset)
        have = found.get(pid)
        target = directory / f"{pid}.json"
        if have is not None and to_json(have[0]) == text:
            continue                                    # already there, as it is
        if have is not None and have[2] == "factory":
            conflicts.append(f"{pid}: a factory preset has this id; a pack never replaces "
                             "one (give the pack's preset its own id)")
            continue
        if have is not None and not overwrite:
            conflicts.append(f"{pid}: you already have this preset ({have[1]}) with another "
                             "look; import with overwrite=True (Replace) to replace it")
            continue
        if have is None and os.path.lexists(target):
            conflicts.append(f"{pid}: {target} is there but is no preset of the library "
                             "(see preset_errors); move it away first")
            continue
        replace = have is not None
        target = have[1] if replace else target
        writes.append((target, text.encode("utf-8"), replace))
        thumbnail = target.with_suffix(".png")
        if pid in thumbnails and (replace or not os.path.lexists(thumbnail)):
            writes.append((thumbnail, thumbnails[pid], os.path.lexists(thumbnail)))
        added.append(pid)
    if conflicts:
        raise ValueError(f"{path}: nothing imported: " + "; ".join(conflicts))
    presets.write_files(writes)
    return added

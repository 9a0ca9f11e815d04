# SPDX-License-Identifier: GPL-3.0-or-later
"""Flipbooks for game engines: the frames of an effect rendered by ``PIV_RENDER`` into sprite
sheets of the passes a real-time engine reads, with a JSON sidecar saying how to read them
(docs/design.md §11, *Flipbooks*).

:func:`plan` checks a request whole before anything changes (frames, layout, passes, where
the files go and that none of them would replace a file without ``overwrite``);
:class:`Flipbook` runs it: :meth:`Flipbook.steps` renders one pass of one frame per step
(the operator's job calls it from a timer, so progress shows and Esc cancels; nothing is
written until every render is done), :meth:`Flipbook.write` builds the sheets and writes
them. While it runs only the effect shows (every other renderable object is hidden, the
lights and the camera stay), the film is transparent, the render region off and an effect
that is not baked plays its generator (*Regenerate Each Frame*); all of it is put back
after, whatever happens.

Each frame is rendered once for its colour and, for the other passes, again inside a
``blender.render_pass`` pass, always read back from the Render Result (saved as a 32-bit
EXR), so this needs nothing of the renderer but the engine's name:

- ``colour``: the frame; 8-bit PNG through the scene's view transform, look, exposure and
  gamma (``view_transform=None``, what F12 shows, applied by Blender's own colour
  management), or through ``"Standard"`` (sRGB) or ``"Raw"`` (linear); OpenEXR keeps
  scene-linear floats. Premultiplied alpha stores the view of the premultiplied colour (the
  pixel over black, which keeps a glow where alpha is 0); straight alpha the view of the
  colour divided by alpha, and the sidecar says how much light that loses.
- ``six_way``: Unity's layout (``core.six_way``): six renders under one sun of strength π
  from each side of the camera, world and emission off, and one with every light off for
  the emission; luminance per channel, premultiplied as rendered (or straight).
- ``motion``: one render of each voxel's screen motion (``blender.render_pass``), RG
  encoded in the ``unity`` or ``sidefx`` convention (``core.motion_vectors``), dilated past
  the medium's edge.
- ``emission``: the emission's luminance (the six-way emission render), ``depth``: the
  alpha-weighted view depth (the motion render's third channel), each with its range.
"""

from dataclasses import dataclass
import json
import math
import os
import tempfile

import numpy as np
import bpy

from ..core import motion_vectors, six_way, sprite_sheet
from ..core.render_pass import RenderPass
from ..core.scattering import Light
from . import render_pass as passes
from . import volume_source

PASSES = ("colour", "six_way", "motion", "emission", "depth")
ALPHA_MODES = ("premultiplied", "straight")
FILE_FORMATS = ("PNG", "OPEN_EXR")
VIEW_TRANSFORMS = (None, "Standard", "Raw")
EXTENSIONS = {"PNG": ".png", "OPEN_EXR": ".exr"}
# Where each pass's images go, beside the colour sheet: <stem><suffix><extension>.
SUFFIXES = {"six_way": ("_sixway_A", "_sixway_B"), "motion": ("_motion",),
            "emission": ("_emission",), "depth": ("_depth",)}
SIDECAR_VERSION = 1
MAX_TILES = 1024
MAX_TILE_EDGE = 4096


# ------------------------------------------------------------------------------ the request

@dataclass
class Request:
    """A checked flipbook request (:func:`plan`)."""
    frames: list
    step: int
    rows: int
    columns: int
    tile: tuple            # (width, height) of a tile in pixels
    padding: int
    passes: tuple
    alpha: str
    convention: str
    view_transform: object
    file_format: str
    filepath: str          # the colour sheet (and the sidecar's name)
    files: dict            # pass -> [absolute paths]
    sidecar: str
    loop: bool

    @property
    def inner(self):
        """The size a frame is rendered at: the tile less its padding on both sides."""
        return self.tile[0] - 2 * self.padding, self.tile[1] - 2 * self.padding

    @property
    def renders_per_frame(self):
        count = 1                                          # the colour render (its alpha)
        if "six_way" in self.passes:
            count += len(six_way.SIDES)
        if "six_way" in self.passes or "emission" in self.passes:
            count += 1
        if "motion" in self.passes or "depth" in self.passes:
            count += 1
        return count


def effect_spec(obj):
    """The generator record of a generated effect ``obj``, else None."""
    if obj is not None and obj.type == "VOLUME" and obj.data.piv.effect_generator:
        return json.loads(obj.data.piv.effect_generator)
    return None


def default_frames(scene, obj, step=1):
    """The effect's own frames (one loop, or a one-shot's life) for a generated effect, else
    the scene's range; every ``step``-th."""
    from .presets import effect_range
    spec = effect_spec(obj)
    first, last = effect_range(spec, scene) if spec else (scene.frame_start, scene.frame_end)
    return list(range(first, last + 1, step))


def loops(scene, obj, frames, step):
    """Whether the sheet loops: a looping effect whose frames are evenly ``step`` apart and
    span whole loops, so the tile after the last is the first."""
    from .presets import loop_frames
    spec = effect_spec(obj)
    length = loop_frames(spec, scene) if spec else None
    if length is None or len(frames) < 2:
        return False
    even = all(b - a == step for a, b in zip(frames, frames[1:]))
    return even and (len(frames) * step) % length == 0


def default_filepath(obj, file_format):
    """``//<effect>_flipbook.<ext>`` beside the saved .blend; None when it is unsaved."""
    if not bpy.data.filepath:
        return None
    name = bpy.path.clean_name(obj.name) if obj is not None else "flipbook"
    return bpy.path.abspath(f"//{name}_flipbook{EXTENSIONS[file_format]}")


def tile_size(scene, tile):
    """(width, height) of a tile: ``tile`` (an int for a square, or a pair), else the
    scene's output size."""
    if tile is None:
        scale = scene.render.resolution_percentage / 100.0
        return (max(1, int(scene.render.resolution_x * scale)),
                max(1, int(scene.render.resolution_y * scale)))
    if isinstance(tile, (int, np.integer)):
        tile = (tile, tile)
    width, height = (int(v) for v in tile)
    return width, height


def _files(filepath, file_format, chosen):
    stem, _extension = os.path.splitext(filepath)
    extension = EXTENSIONS[file_format]
    files = {}
    if "colour" in chosen:
        files["colour"] = [filepath]
    for name in chosen:
        if name in SUFFIXES:
            files[name] = [stem + suffix + extension for suffix in SUFFIXES[name]]
    return files


def plan(scene, obj=None, frames=None, columns=None, filepath=None, file_format="PNG",
         passes=("colour",), alpha="premultiplied", motion_convention="unity", frame_step=1,
         view_transform=None, power_of_two=True, padding=0, tile=None, overwrite=False):
    """The checked :class:`Request` (see ``api.render_flipbook``); ValueError naming what is
    wrong, before anything changes."""
    if file_format not in FILE_FORMATS:
        raise ValueError(f"file_format must be PNG or OPEN_EXR, got {file_format!r}")
    chosen = tuple(passes) if not isinstance(passes, str) else (passes,)
    unknown = [p for p in chosen if p not in PASSES]
    if unknown or not chosen:
        raise ValueError(f"unknown flipbook pass {unknown[0] if unknown else '(none)'!r}; "
                         f"choose from {PASSES}")
    chosen = tuple(p for p in PASSES if p in chosen)
    if alpha not in ALPHA_MODES:
        raise ValueError(f"alpha must be one of {ALPHA_MODES}, got {alpha!r}")
    if motion_convention not in motion_vectors.CONVENTIONS:
        raise ValueError(f"motion_convention must be one of {motion_vectors.CONVENTIONS}, "
                         f"got {motion_convention!r}")
    if view_transform not in VIEW_TRANSFORMS:
        raise ValueError(f"view_transform must be None (the scene's), 'Standard' or 'Raw', "
                         f"got {view_transform!r}")
    step = int(frame_step)
    if step < 1:
        raise ValueError(f"frame_step must be >= 1, got {frame_step}")
    if obj is not None and volume_source.settings_owner(obj) is None:
        raise ValueError(f"{obj.name} is not a volume the extension draws")
    frames = default_frames(scene, obj, step) if frames is None else [int(f) for f in frames]
    if not frames:
        raise ValueError("a flipbook needs at least one frame")
    if len(frames) > MAX_TILES:
        raise ValueError(f"{len(frames)} frames: a flipbook holds at most {MAX_TILES}")
    if scene.camera is None:
        raise ValueError("the scene has no camera to render the flipbook from")
    width, height = tile_size(scene, tile)
    padding = int(padding)
    if padding < 0 or 2 * padding >= min(width, height):
        raise ValueError(f"padding {padding} leaves nothing of a {width}x{height} tile")
    if max(width, height) > MAX_TILE_EDGE:
        raise ValueError(f"a {width}x{height} tile is over {MAX_TILE_EDGE} pixels a side")
    if power_of_two and not (sprite_sheet.is_power_of_two(width)
                             and sprite_sheet.is_power_of_two(height)):
        raise ValueError(f"a power-of-two sheet needs power-of-two tiles; the tile is "
                         f"{width}x{height}: give tile=128 (or 64, 256…), or "
                         "power_of_two=False")
    rows, columns = sprite_sheet.sheet_layout(len(frames), columns, power_of_two)
    if filepath is None:
        filepath = default_filepath(obj, file_format)
        if filepath is None:
            raise ValueError("the .blend is not saved, so there is no folder beside it for "
                             "the flipbook: save the file first or give a filepath")
    filepath = bpy.path.abspath(filepath)
    files = _files(filepath, file_format, chosen)
    sidecar = filepath + ".json"
    targets = [p for paths in files.values() for p in paths] + [sidecar]
    existing = [p for p in targets if os.path.lexists(p)]
    if existing and not overwrite:
        raise ValueError(f"{existing[0]} exists" + (f" (and {len(existing) - 1} more of the "
                         "flipbook's files)" if len(existing) > 1 else "")
                         + ": pass overwrite=True to replace them")
    if any(os.path.isdir(p) for p in existing):
        raise ValueError(f"{next(p for p in existing if os.path.isdir(p))} is a folder")
    return Request(frames, step, rows, columns, (width, height), padding, chosen, alpha,
                   motion_convention, view_transform, file_format, filepath, files, sidecar,
                   loops(scene, obj, frames, step))


# ------------------------------------------------------------------------- reading renders

def render_result_pixels(scene, path):
    """The last render (H, W, 4) float32, row 0 at the bottom, premultiplied linear: the
    Render Result saved as a 32-bit float EXR and read back through OpenEXR."""
    settings = scene.render.image_settings
    saved = (settings.file_format, settings.color_depth, settings.color_mode)
    settings.file_format, settings.color_depth, settings.color_mode = "OPEN_EXR", "32", "RGBA"
    try:
        result = bpy.data.images.get("Render Result")
        if result is None:
            raise RuntimeError("nothing was rendered")
        result.save_render(path, scene=scene)
    finally:
        settings.file_format, settings.color_depth, settings.color_mode = saved
    from ..core.exr import read_rgba_exr
    return read_rgba_exr(path)[::-1].astype(np.float32)


def _numpy_matrix(matrix):
    return np.array([list(row) for row in matrix], dtype=np.float64)


def _shown(scene, obj):
    """The objects a flipbook of ``obj`` (None: every volume) keeps visible: the effect (or
    every object the extension draws as a volume), the lights and the cameras."""
    for other in scene.objects:
        if other.type in ("LIGHT", "CAMERA"):
            continue
        if obj is not None and other is obj:
            continue
        if obj is None and volume_source.settings_owner(other) is not None:
            continue
        yield other


class Flipbook:
    """One flipbook being rendered: :meth:`steps`, then :meth:`write`."""

    def __init__(self, scene, obj, request):
        self.scene, self.obj, self.request = scene, obj, request
        self.tiles = {}          # render name -> [tile per frame]
        self.frame_info = []     # per frame: camera, pivot, reference depth
        self.done = 0
        self.total = len(request.frames) * request.renders_per_frame
        self._folder = None

    # ------------------------------------------------------------------ scene state
    def _isolate(self):
        scene, request = self.scene, self.request
        render = scene.render
        self._saved = dict(engine=render.engine, frame=scene.frame_current,
                           resolution=(render.resolution_x, render.resolution_y,
                                       render.resolution_percentage),
                           film=render.film_transparent, border=render.use_border)
        # an effect not baked yet plays its generator (Regenerate Each Frame) meanwhile
        self._live = None
        if effect_spec(self.obj) is not None:
            piv = self.obj.data.piv
            if not self.obj.data.is_sequence and not piv.effect_live:
                piv.effect_live = True
                self._live = piv
        self._hidden = []
        for other in _shown(scene, self.obj):
            if not other.hide_render:
                other.hide_render = True
                self._hidden.append(other)
        render.engine = "PIV_RENDER"
        render.film_transparent = True
        render.use_border = False
        render.resolution_x, render.resolution_y = request.inner
        render.resolution_percentage = 100

    def _restore(self):
        saved, render = self._saved, self.scene.render
        for other in self._hidden:
            try:
                other.hide_render = False
            except ReferenceError:       # removed meanwhile
                pass
        if self._live is not None:
            self._live.effect_live = False
        render.engine = saved["engine"]
        render.film_transparent, render.use_border = saved["film"], saved["border"]
        (render.resolution_x, render.resolution_y,
         render.resolution_percentage) = saved["resolution"]
        self.scene.frame_set(saved["frame"])

    # ------------------------------------------------------------------ rendering
    def _render(self, name, render_pass=None):
        bpy.ops.render.render()   # inside rendering(): the engine reads the pass
        pixels = render_result_pixels(self.scene, os.path.join(self._folder, "frame.exr"))
        self.tiles.setdefault(name, []).append(pixels)

    def _matrices(self, frames):
        """{frame: {object name: world matrix}} of the shown volumes at ``frames``."""
        found = {}
        kept = [o for o in self.scene.objects if volume_source.settings_owner(o) is not None
                and (self.obj is None or o is self.obj)]
        for frame in sorted(set(frames)):
            self.scene.frame_set(frame)
            found[frame] = {o.name: _numpy_matrix(o.matrix_world) for o in kept}
        return found

    def _camera(self):
        from ..core.camera import Camera
        scene = self.scene
        depsgraph = bpy.context.evaluated_depsgraph_get()
        camera = scene.camera.evaluated_get(depsgraph)
        width, height = self.request.inner
        projection = _numpy_matrix(camera.calc_matrix_camera(
            depsgraph, x=width, y=height, scale_x=scene.render.pixel_aspect_x,
            scale_y=scene.render.pixel_aspect_y))
        return Camera(_numpy_matrix(camera.matrix_world.inverted()), projection, width,
                      height)

    def steps(self):
        """Render everything, one pass of one frame per step; yields (renders done, total).
        Closing the generator early (a cancelled job) puts the scene back and keeps
        nothing."""
        request, scene = self.request, self.scene
        fps = scene.render.fps / scene.render.fps_base
        self._folder = tempfile.mkdtemp(prefix="piv_flipbook_")
        self._isolate()
        try:
            moving = "motion" in request.passes or "depth" in request.passes
            matrices = (self._matrices(request.frames + [f + request.step
                                                         for f in request.frames])
                        if moving else {})
            for frame in request.frames:
                scene.frame_set(frame)
                camera = self._camera()
                self.frame_info.append(self._frame_info(camera))
                self._render("colour")
                yield self._advance()
                if "six_way" in request.passes:
                    rotation = camera.camera_to_world[:3, :3]
                    for side in six_way.SIDES:
                        travel = -(rotation @ six_way.toward_light(side))
                        sun = Light("SUN", strength=six_way.SUN_STRENGTH, direction=travel)
                        with passes.rendering(RenderPass("LIGHT", light=sun)):
                            self._render(side)
                        yield self._advance()
                if "six_way" in request.passes or "emission" in request.passes:
                    with passes.rendering(RenderPass("DARK")):
                        self._render("dark")
                    yield self._advance()
                if moving:
                    later = frame + request.step
                    motion = {name: matrices[later][name] @ np.linalg.inv(matrix)
                              for name, matrix in matrices[frame].items()}
                    with passes.rendering(RenderPass(
                            "MOTION", object_motion=motion, seconds=request.step / fps,
                            frame=frame, step=request.step,
                            reference_depth=self.frame_info[-1]["reference_depth"])):
                        self._render("motion")
                    yield self._advance()
        finally:
            self._restore()
            _remove_folder(self._folder)

    def _advance(self):
        self.done += 1
        return self.done, self.total

    def _frame_info(self, camera):
        """The camera, the effect's pivot in the tile and its view depth this frame."""
        if self.obj is not None:
            origin = _numpy_matrix(self.obj.matrix_world)[:3, 3]
        else:
            shown = [o for o in self.scene.objects
                     if volume_source.settings_owner(o) is not None and not o.hide_render]
            origin = (np.mean([_numpy_matrix(o.matrix_world)[:3, 3] for o in shown], axis=0)
                      if shown else camera.eye + camera.forward)
        window = camera.project(origin)
        view = camera.view_matrix
        depth = float(-(view[2, :3] @ origin + view[2, 3]))
        return {"camera": camera, "pivot": window[:2], "reference_depth": depth}

    # ------------------------------------------------------------------ writing
    def write(self):
        """Build every pass's sheet, write the files (through temporary names, renamed
        together at the end) and the sidecar; returns the sidecar's data."""
        request = self.request
        if self.done < self.total:
            raise RuntimeError("the flipbook has not finished rendering")
        alpha = [t[..., 3] for t in self.tiles["colour"]]
        images, entries = {}, {}
        if "colour" in request.passes:
            images["colour"], entries["colour"] = self._colour(alpha)
        if "six_way" in request.passes:
            images["six_way"], entries["six_way"] = self._six_way(alpha)
        if "motion" in request.passes or "depth" in request.passes:
            motion, depth = self._motion_and_depth(alpha)
            if "motion" in request.passes:
                images["motion"], entries["motion"] = motion
            if "depth" in request.passes:
                images["depth"], entries["depth"] = depth
        if "emission" in request.passes:
            images["emission"], entries["emission"] = self._emission(alpha)
        sidecar = self._sidecar(entries)
        written = []
        try:
            for name, sheets in images.items():
                for path, (sheet, encode) in zip(request.files[name], sheets):
                    temporary = _temporary_beside(path)
                    written.append((temporary, path))
                    _write_image(temporary, sheet, request.file_format, encode, self.scene)
            temporary = _temporary_beside(request.sidecar)
            written.append((temporary, request.sidecar))
            with open(temporary, "w", encoding="utf-8") as stream:
                json.dump(sidecar, stream, indent=2)
            for temporary, path in written:
                os.replace(temporary, path)
        finally:
            for temporary, _path in written:
                if os.path.lexists(temporary):
                    os.remove(temporary)
        return sidecar

    def _sheet(self, tiles):
        """The sheet (top row first) of per-frame inner tiles (H, W, C), padded."""
        request = self.request
        padded = [sprite_sheet.padded_tile(t, request.padding) for t in tiles]
        sheet = sprite_sheet.place_tiles(padded, request.rows, request.columns)
        return sheet[::-1]

    def _colour(self, alpha):
        request = self.request
        tiles = self.tiles["colour"]
        loss = sprite_sheet.straight_loss(np.concatenate([t.reshape(-1, 4) for t in tiles]))
        if request.alpha == "straight":
            tiles = [np.concatenate([sprite_sheet.to_straight(t[..., :3], t[..., 3]),
                                     t[..., 3:]], axis=-1) for t in tiles]
        entry = {"image": os.path.basename(request.files["colour"][0]), "channels": "RGBA",
                 "alpha": request.alpha}
        if request.file_format == "OPEN_EXR":
            entry.update(colour_space="Linear Rec.709 (scene-linear)", view_transform=None)
            encode = "float"
        else:
            view = _view_of(self.scene, request.view_transform)
            entry.update(colour_space=f"sRGB display through Blender's {view['view_transform']}"
                                      " view" if view["view_transform"] != "Raw" else
                                      "linear (Raw view: no transform)", **view)
            encode = ("scene view" if request.view_transform is None
                      else request.view_transform)
        entry["blend"] = ("premultiplied: One, OneMinusSrcAlpha" if request.alpha ==
                          "premultiplied" else "straight: SrcAlpha, OneMinusSrcAlpha")
        if request.alpha == "straight":
            entry["light_lost_to_straight_alpha"] = round(loss, 4)
        return [(self._sheet(tiles), encode)], entry

    def _six_way(self, alpha):
        request = self.request
        lum = {side: [sprite_sheet.luminance(t[..., :3]) for t in self.tiles[side]]
               for side in six_way.SIDES}
        emission = [sprite_sheet.luminance(t[..., :3]) for t in self.tiles["dark"]]
        if request.alpha == "straight":
            for side in six_way.SIDES:
                lum[side] = [sprite_sheet.to_straight(v[..., None], a)[..., 0]
                             for v, a in zip(lum[side], alpha)]
        peak = max(max(float(np.max(v)) for v in lum[side]) for side in six_way.SIDES)
        peak_emission = max(float(np.max(v)) for v in emission)
        eight_bit = request.file_format == "PNG"
        multiplier = 1.0 / peak if eight_bit and peak > 1e-6 else 1.0
        emission_scale = 1.0 / peak_emission if eight_bit and peak_emission > 1e-6 else 1.0
        sheets = []
        for first, last in ((0, 3), (3, 6)):
            sides = six_way.SIDES[first:last]
            tiles = []
            for k in range(len(alpha)):
                channels = [lum[side][k] * multiplier for side in sides]
                channels.append(alpha[k] if first == 0 else emission[k] * emission_scale)
                tiles.append(np.stack(channels, axis=-1))
            sheets.append((self._sheet(tiles), "linear"))
        entry = {"images": [os.path.basename(p) for p in request.files["six_way"]],
                 "channels": [["right", "top", "back", "alpha"],
                              ["left", "bottom", "front", "emission"]],
                 "colour_space": "linear (import with sRGB off)",
                 "alpha": request.alpha if request.alpha == "premultiplied" else
                 "straight (the lighting channels; the emission stays as rendered)",
                 "directions": "camera space: right +X, top +Y, back -Z (behind the effect), "
                               "left -X, bottom -Y, front +Z (the camera's side)",
                 "light": "one sun of strength pi per side, world and emission off, "
                          "self-shadowed",
                 "multiplier": multiplier,
                 "decode": "lighting = value / multiplier (radiance per unit of light "
                           "intensity); emission = value * emission_range[1]",
                 "emission_range": [0.0, peak_emission if eight_bit else 1.0],
                 "lighting_peak": peak}
        return sheets, entry

    def _motion_and_depth(self, alpha):
        request = self.request
        motions, depths = [], []
        for tile, a, info in zip(self.tiles["motion"], alpha, self.frame_info):
            covered = a >= motion_vectors.COVERED
            weight = np.where(covered, a, 1.0)[..., None]
            values = np.where(covered[..., None], tile[..., :3] / weight, 0.0)
            motions.append(motion_vectors.to_convention(values[..., :2], request.convention))
            depths.append(np.where(covered, values[..., 2] + info["reference_depth"], np.nan))
        scale = max(motion_vectors.motion_scale(m, a) for m, a in zip(motions, alpha))
        width, height = request.inner
        rings = int(min(max(width, height) // 4,
                        math.ceil(scale * max(width, height)) + 2))
        tiles = []
        for m, a in zip(motions, alpha):
            rg = motion_vectors.encode(motion_vectors.dilate(m, a, rings), scale)
            tiles.append(np.concatenate([rg, np.zeros(a.shape + (1,)), a[..., None]], -1))
        motion = ([(self._sheet(tiles), "linear")],
                  {"image": os.path.basename(request.files.get("motion", [""])[0]),
                   "channels": "RG", "convention": request.convention,
                   "orientation": ("u right, v up (VFX Graph decodes it as it is)"
                                   if request.convention == "unity" else
                                   "u right, v down (Houdini/Unreal shaders flip green)"),
                   "scale": scale, "units": "tile UV per flipbook frame",
                   "encoding": "rg = motion / scale * 0.5 + 0.5 (0.5: still)",
                   "alpha": "A: the colour pass's alpha (coverage); B unused",
                   "colour_space": "linear (import with sRGB off, no compression that "
                                   "mixes channels)"})
        finite = np.concatenate([d[np.isfinite(d)] for d in depths])
        near, far = ((float(finite.min()), float(finite.max())) if finite.size
                     else (0.0, 1.0))
        span = max(far - near, 1e-6)
        tiles = []
        for d, a in zip(depths, alpha):
            value = np.where(np.isfinite(d), (d - near) / span, 0.0)
            tiles.append(np.stack([value, value, value, a], axis=-1))
        depth = ([(self._sheet(tiles), "linear")],
                 {"image": os.path.basename(request.files.get("depth", [""])[0]),
                  "channels": "R (G, B the same), A coverage", "range": [near, far],
                  "units": "Blender units along the camera's view axis, alpha-weighted",
                  "encoding": "depth = range[0] + value * (range[1] - range[0])",
                  "alpha": "straight depth; A: the colour pass's alpha (coverage)",
                  "colour_space": "linear (import with sRGB off)"})
        return motion, depth

    def _emission(self, alpha):
        request = self.request
        values = [sprite_sheet.luminance(t[..., :3]) for t in self.tiles["dark"]]
        peak = max(float(np.max(v)) for v in values)
        scale = 1.0 / peak if request.file_format == "PNG" and peak > 1e-6 else 1.0
        tiles = [np.stack([v * scale] * 3 + [a], axis=-1) for v, a in zip(values, alpha)]
        entry = {"image": os.path.basename(request.files["emission"][0]),
                 "channels": "R (G, B the same), A coverage",
                 "range": [0.0, peak if request.file_format == "PNG" else 1.0],
                 "units": "scene-linear luminance (Rec. 709 Y) of the emitted light, lights "
                          "and world off, as rendered (premultiplied)",
                 "encoding": "emission = value * range[1]",
                 "alpha": "premultiplied (as rendered); A: the colour pass's alpha",
                 "colour_space": "linear (import with sRGB off)"}
        return [(self._sheet(tiles), "linear")], entry

    def _sidecar(self, entries):
        request, scene = self.request, self.scene
        info = self.frame_info[0]
        camera = info["camera"]
        width, height = request.inner
        tile_w, tile_h = request.tile
        p = camera.projection_matrix
        depth = max(info["reference_depth"], 1e-9)
        if camera.is_orthographic:
            extent = (2.0 / p[0, 0], 2.0 / p[1, 1])
        else:
            extent = (2.0 * depth / p[0, 0], 2.0 * depth / p[1, 1])
        world_size = [extent[0] * tile_w / width, extent[1] * tile_h / height]
        pivot = info["pivot"] + request.padding
        fps = scene.render.fps / scene.render.fps_base
        sidecar = {
            "format_version": SIDECAR_VERSION,
            "written_by": "Pre-Integrated Volumes",
            "image": os.path.basename(request.files["colour"][0]) if "colour" in
            request.files else None,
            "format": request.file_format,
            "frames": list(request.frames), "frame_count": len(request.frames),
            "frame_rate": fps, "frame_step": request.step,
            "flipbook_rate": fps / request.step,
            "loop": request.loop,
            "rows": request.rows, "columns": request.columns,
            "empty_tiles": request.rows * request.columns - len(request.frames),
            "tile_width": tile_w, "tile_height": tile_h, "padding": request.padding,
            "sheet_width": tile_w * request.columns, "sheet_height": tile_h * request.rows,
            "origin": "top-left", "order": "row-major: left to right, top to bottom",
            "world_size": world_size,
            "pivot": [float(pivot[0] / tile_w), float(1.0 - pivot[1] / tile_h)],
            "pivot_note": "the effect's origin at the first frame in tile UV from the "
                          "top-left (u right, v down)",
            "camera": {"type": "ORTHO" if camera.is_orthographic else "PERSP",
                       "distance": info["reference_depth"]},
            "alpha": request.alpha,
            "passes": entries,
        }
        return sidecar


# ------------------------------------------------------------------------------- files

def _view_of(scene, view_transform):
    """The colour management a PNG colour sheet goes through, as the sidecar records it."""
    if view_transform is not None:
        return {"view_transform": view_transform, "look": "None", "exposure": 0.0,
                "gamma": 1.0, "display": "sRGB"}
    settings = scene.render.image_settings
    override = getattr(settings, "color_management", "FOLLOW_SCENE") == "OVERRIDE"
    view = settings.view_settings if override else scene.view_settings
    display = settings.display_settings if override else scene.display_settings
    return {"view_transform": view.view_transform, "look": view.look,
            "exposure": float(view.exposure), "gamma": float(view.gamma),
            "display": display.display_device, "curves": bool(view.use_curve_mapping)}


def _temporary_beside(path):
    folder = os.path.dirname(path) or "."
    os.makedirs(folder, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=".piv_", suffix=os.path.splitext(path)[1],
                                         dir=folder)
    os.close(handle)
    return temporary


def _remove_folder(folder):
    if folder and os.path.isdir(folder):
        for name in os.listdir(folder):
            os.remove(os.path.join(folder, name))
        os.rmdir(folder)


def display_encoded(rgb, scene):
    """``rgb`` (H, W, 3, top row first, scene-linear) through the scene's colour management
    for an 8-bit file, as Blender saves a render (view transform, look, exposure, gamma,
    curves, display; the output's own override when it has one), in [0, 1]: Blender's
    image writer does it, with dithering off."""
    height, width = rgb.shape[:2]
    image = bpy.data.images.new(".piv flipbook view", width, height, float_buffer=True,
                                alpha=False)
    folder = tempfile.mkdtemp(prefix="piv_view_")
    path = os.path.join(folder, "view.png")
    settings = scene.render.image_settings
    saved = (settings.file_format, settings.color_depth, settings.color_mode,
             scene.render.dither_intensity)
    try:
        rgba = np.concatenate([np.asarray(rgb, np.float32)[::-1],
                               np.ones((height, width, 1), np.float32)], axis=-1)
        image.pixels.foreach_set(rgba.ravel())
        settings.file_format, settings.color_depth, settings.color_mode = "PNG", "8", "RGB"
        scene.render.dither_intensity = 0.0
        image.save_render(path, scene=scene)
        stored = _read_png(path)
    finally:
        (settings.file_format, settings.color_depth, settings.color_mode,
         scene.render.dither_intensity) = saved
        bpy.data.images.remove(image)
        _remove_folder(folder)
    return stored[..., :3].astype(np.float64) / 255.0


def _read_png(path):
    bpy.utils.expose_bundled_modules()
    import OpenImageIO as oiio
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    buffer = oiio.ImageBuf(path, 0, 0, config)
    pixels = buffer.get_pixels(oiio.UINT8)
    if pixels is None or buffer.has_error:
        raise OSError(f"{path}: {buffer.geterror()}")
    return np.asarray(pixels).reshape(buffer.spec().height, buffer.spec().width, -1)


def _write_image(path, sheet, file_format, encode, scene):
    """``sheet`` (H, W, 4, top row first) to ``path``: EXR keeps the floats; a PNG holds
    8 bits per channel, linear (``encode`` "linear" or "Raw"), sRGB-encoded ("Standard"),
    or through the scene's view ("scene view"), alpha linear either way. Written directly
    (Blender's image writer would turn premultiplied floats into straight alpha)."""
    if file_format == "OPEN_EXR":
        from ..core.exr import write_rgba_exr
        write_rgba_exr(path, sheet)
        return
    rgb, alpha = sheet[..., :3], sheet[..., 3:4]
    if encode == "Standard":
        rgb = sprite_sheet.srgb_encode(rgb)
    elif encode == "scene view":
        rgb = display_encoded(rgb, scene)
    write_png(path, np.concatenate([np.clip(rgb, 0.0, 1.0), np.clip(alpha, 0.0, 1.0)], -1))


def write_png(path, rgba):
    """RGBA in [0, 1] (H, W, 4, top row first) as an 8-bit PNG, the values as they are (no
    conversion of associated alpha: a glow keeps its colour where alpha is 0)."""
    bpy.utils.expose_bundled_modules()
    import OpenImageIO as oiio
    height, width = rgba.shape[:2]
    spec = oiio.ImageSpec(width, height, 4, "uint8")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    buffer = oiio.ImageBuf(spec)
    buffer.set_pixels(oiio.ROI(), sprite_sheet.quantise(rgba))
    if not buffer.write(path):
        raise OSError(f"{path}: {buffer.geterror()}")

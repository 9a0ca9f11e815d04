# SPDX-License-Identifier: GPL-3.0-or-later
"""`make thumbnails`: render every factory preset's effect with the extension itself over its
frames, write a small thumbnail beside its file (presets/<category>/<id>.png), record which
version of the preset file and of the generators each thumbnail shows
(presets/_thumbnails.json), and write the README's contact sheet
(docs/effects_contact_sheet.png): a labelled strip of ``FRAMES`` frames per effect across its
duration (one loop, a one-shot's life, or two seconds), so its motion can be judged.

Every effect is seen the same way: the medium tier, a camera 4.2 units away, a sun and a dim
blue world, over a dark grey background. ``--only ID ...`` renders some presets into
``out/thumbnails/strips.png`` and leaves the library's files alone (for looking while
tuning a generator)."""

import argparse
import hashlib
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))

import numpy as np  # noqa: E402
import bpy  # noqa: E402

from addon_loader import REPO_ROOT, load_addon  # noqa: E402
import render_helpers as rh  # noqa: E402

PRESETS = REPO_ROOT / "presets"
RECORD = PRESETS / "_thumbnails.json"   # "_": a record, not a preset
SHEET = REPO_ROOT / "docs" / "effects_contact_sheet.png"
THUMBNAIL = 96
BACKGROUND = (0.03, 0.03, 0.035)
FRAMES = 6                # frames per strip
STRIPS_PER_ROW = 2
STRIP_FPS = 120           # frame rate the strips are rendered at (fine steps of time)
DEFAULT_SPAN = 2.0        # seconds a strip covers for an effect that neither loops nor ends
LABEL = 18                # pixels above each strip for its name


def file_digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def record_of(paths):
    """What the thumbnails show: the generators' source and each preset file, by digest."""
    from preintegrated_volumes.core.effects import source_digest
    return {"generators": source_digest(),
            "presets": {pid: file_digest(path) for pid, path in sorted(paths.items())}}


def _over(pixels):
    """Linear premultiplied RGBA (row 0 bottom) over the background: linear RGB."""
    return pixels[..., :3] + np.asarray(BACKGROUND) * (1.0 - pixels[..., 3:4])


def _save(pixels, path):
    """Linear RGBA (row 0 bottom) over the background, as an sRGB PNG."""
    rgba = np.concatenate([_over(pixels), np.ones_like(pixels[..., 3:4])], axis=-1)
    image = bpy.data.images.new(Path(path).stem, rgba.shape[1], rgba.shape[0], float_buffer=True)
    image.pixels.foreach_set(rgba.astype(np.float32).ravel())
    image.filepath_raw = str(path)
    image.file_format = "PNG"
    image.save()
    bpy.data.images.remove(image)


def stage():
    """The shared view: camera, sun, world."""
    rh.set_world_colour(bpy.context.scene, (0.04, 0.05, 0.07))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 4.0
    sun.rotation_euler = (0.9, 0.0, -0.6)
    bpy.context.collection.objects.link(sun)
    rh.place_camera((0.0, -4.2, 0.5), target=(0.0, 0.0, 0.0), lens=50.0)


def strip_frames(spec, scene, count=FRAMES):
    """The scene frames a strip shows: a loop's frames evenly over one loop (the next would be
    the first again), a one-shot's at the middles of ``count`` equal parts of its life, else
    ``DEFAULT_SPAN`` seconds."""
    from preintegrated_volumes.blender import presets
    start = spec["frame_start"]
    first, last = presets.effect_range(spec, scene)
    if presets.loop_frames(spec, scene):
        length = last - first + 1
        return [start + round(i * length / count) for i in range(count)]
    if presets.plays_once(spec):
        length = last - first + 1
        return [start + int((i + 0.5) * length / count) for i in range(count)]
    fps = presets.scene_fps(scene)
    return [start + round(i * DEFAULT_SPAN * fps / count) for i in range(count)]


def thumbnail_index(spec):
    """Which strip frame is the preset's thumbnail: a one-shot's second (grown, still hot),
    else the first."""
    from preintegrated_volumes.blender import presets
    return 1 if presets.plays_once(spec) else 0


def render_strips(size, resolution="medium", only=None):
    """{id: (row, [pixels per strip frame], thumbnail index)} of the factory presets (or
    ``only`` these ids), in the library's order, each regenerated per frame."""
    from preintegrated_volumes import api
    stage()
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = STRIP_FPS, 1.0
    strips = {}
    for row in api.list_presets():
        if row["source"] != "factory" or (only and row["id"] not in only):
            continue
        obj = api.add_effect(row["id"], resolution=resolution)
        obj.data.piv.effect_live = True
        spec = json.loads(obj.data.piv.effect_generator)
        frames = []
        for frame in strip_frames(spec, scene):
            scene.frame_set(frame)
            frames.append(rh.render(size, size)[0])
        strips[row["id"]] = (row, frames, thumbnail_index(spec))
        obj.hide_render = True
        print(f"  {row['id']}", flush=True)
    return strips


def contact_sheet(strips, size, path):
    """The strips side by side (``STRIPS_PER_ROW`` a row), each named above it."""
    from plotting import save_png_with_text
    from preintegrated_volumes.core.sprite_sheet import srgb_encode
    gap = size // 3
    strip_width = FRAMES * size
    width = STRIPS_PER_ROW * strip_width + (STRIPS_PER_ROW - 1) * gap
    rows = (len(strips) + STRIPS_PER_ROW - 1) // STRIPS_PER_ROW
    height = rows * (size + LABEL)
    sheet = np.empty((height, width, 3))
    sheet[:] = srgb_encode(np.asarray(BACKGROUND) * 0.6)
    texts = []
    for k, (pid, (row, frames, _thumb)) in enumerate(strips.items()):
        top = (k // STRIPS_PER_ROW) * (size + LABEL) + LABEL
        left = (k % STRIPS_PER_ROW) * (strip_width + gap)
        tiles = np.concatenate([_over(f)[::-1] for f in frames], axis=1)
        sheet[top:top + size, left:left + strip_width] = srgb_encode(np.clip(tiles, 0, 1))
        texts.append((left + 2, top - LABEL + 2, row["name"], 12, (0.85, 0.85, 0.85), "left"))
    save_png_with_text(sheet, texts, path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=THUMBNAIL, help="thumbnail edge (96)")
    parser.add_argument("--only", nargs="*", help="render these preset ids into "
                        "out/thumbnails/strips.png only")
    args = parser.parse_args(argv)
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        strips = render_strips(args.size, only=args.only)
        if args.only:
            out = REPO_ROOT / "out" / "thumbnails"
            out.mkdir(parents=True, exist_ok=True)
            contact_sheet(strips, args.size, out / "strips.png")
            print(f"wrote {out / 'strips.png'}")
            return 0
        paths = {}
        for pid, (row, frames, thumb) in strips.items():
            path = Path(row["path"])
            _save(frames[thumb], path.with_suffix(".png"))
            paths[pid] = path
        contact_sheet(strips, args.size, SHEET)
    finally:
        addon.unregister()
    RECORD.write_text(json.dumps(record_of(paths), indent=2, sort_keys=True) + "\n",
                      encoding="utf-8")
    print(f"wrote {len(paths)} thumbnails, {RECORD.relative_to(REPO_ROOT)}, "
          f"{SHEET.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

# SPDX-License-Identifier: GPL-3.0-or-later
"""`make thumbnails`: render every factory preset's effect with the extension itself into a
small thumbnail beside its file (presets/<category>/<id>.png), record which version of the
preset file each thumbnail shows (presets/_thumbnails.json: id -> sha256 of the JSON), and
write the README's contact sheet (docs/effects_contact_sheet.png).

Every effect is seen the same way: the medium tier, a camera 4.2 units away, a sun and a dim
blue world, over a dark grey background."""

import argparse
import hashlib
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import bpy  # noqa: E402

from addon_loader import REPO_ROOT, load_addon  # noqa: E402
import render_helpers as rh  # noqa: E402

PRESETS = REPO_ROOT / "presets"
RECORD = PRESETS / "_thumbnails.json"   # "_": a record, not a preset
SHEET = REPO_ROOT / "docs" / "effects_contact_sheet.png"
THUMBNAIL = 96
BACKGROUND = (0.03, 0.03, 0.035)
COLUMNS = 5


def file_digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _save(pixels, path):
    """Linear RGBA (row 0 bottom) over the background, as an sRGB PNG."""
    over = pixels[..., :3] + np.asarray(BACKGROUND) * (1.0 - pixels[..., 3:4])
    rgba = np.concatenate([over, np.ones_like(pixels[..., 3:4])], axis=-1)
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


def render_all(size, resolution="medium"):
    """{id: pixels} of every factory preset's effect, in the library's order."""
    from preintegrated_volumes import api
    stage()
    images = {}
    for row in api.list_presets():
        if row["source"] != "factory":
            continue
        obj = api.add_effect(row["id"], resolution=resolution)
        pixels, _camera = rh.render(size, size)
        images[row["id"]] = (row, pixels)
        obj.hide_render = True
    return images


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=THUMBNAIL, help="thumbnail edge (96)")
    args = parser.parse_args(argv)
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        images = render_all(args.size)
    finally:
        addon.unregister()
    record = {}
    tiles = []
    for pid, (row, pixels) in images.items():
        path = Path(row["path"])
        _save(pixels, path.with_suffix(".png"))
        record[pid] = file_digest(path)
        tiles.append(pixels)
    RECORD.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    blank = np.zeros_like(tiles[0])
    while len(tiles) % COLUMNS:
        tiles.append(blank)
    rows = [np.concatenate(tiles[i:i + COLUMNS], axis=1) for i in range(0, len(tiles), COLUMNS)]
    _save(np.concatenate(rows[::-1], axis=0), SHEET)
    print(f"wrote {len(record)} thumbnails, {RECORD.relative_to(REPO_ROOT)}, "
          f"{SHEET.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

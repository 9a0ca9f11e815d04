# SPDX-License-Identifier: GPL-3.0-or-later
"""Game-effect flipbooks: what a whole sheet with every pass costs, and the six-way maps
relit (docs/design.md §11, README *Game effects*).

*Cost*: the smoke plume preset (its medium tier, 64³) as a 64-frame 8 x 8 sheet of 128-px
tiles with every pass (colour, six-way, motion, emission, depth; PNG), through
``api.render_flipbook``: wall-clock time of the call, per frame and per render (nine renders
a frame: the colour, six suns, the dark render and the motion render), and how it splits
between rendering and building and writing the sheets. On this machine PIV_RENDER runs on
Mesa's llvmpipe: the figures are CPU times.

*Relit*: the plume's first frame as Unity's six-way model (``core.six_way.unity_lighting``)
evaluated from its two maps for three suns between the axes, beside direct renders under
those suns; the relative RMSE of each. ``six_way_relit.png`` (``--figure`` also writes it
where the README shows it).

Run ``.venv/bin/python bench/bench_flipbook.py`` (``--quick``: 16 frames of 32 px at the
low tier). Writes ``flipbook.json``, ``flipbook.md`` and ``six_way_relit.png`` into
``--out`` (default ``out/bench``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(HERE))

PASSES = ("colour", "six_way", "motion", "emission", "depth")
# toward the light, camera space: from the upper right behind, the lower left in front,
# and from above on the camera's side
DIRECTIONS = ((("upper right, behind"), (1.0, 1.0, -1.0)),
              (("lower left, in front"), (-1.0, -0.5, 1.0)),
              (("above, camera side"), (0.3, 1.0, 0.6)))


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="16 frames, 32 px, low tier")
    parser.add_argument("--out", help="output folder (default out/bench)")
    parser.add_argument("--figure", help="also write the relit figure here")
    return parser.parse_args(argv)


def _scene(args):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes import api
    obj = api.add_effect("smoke.smoke_plume", resolution="low" if args.quick else "medium")
    rh.place_camera((0.3, -4.6, 1.0), target=(0.0, 0.0, 0.35), lens=50.0)
    bpy.context.scene.render.fps = 24
    return obj


def measure_cost(args, folder):
    """Wall-clock seconds of a whole flipbook with every pass, and how they split."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import flipbook
    obj = _scene(args)
    frames, tile = (16, 32) if args.quick else (64, 128)
    renders = []
    original = flipbook.Flipbook._render

    def timed(self, name, render_pass=None):
        start = time.perf_counter()
        original(self, name, render_pass)
        renders.append((name, time.perf_counter() - start))
    flipbook.Flipbook._render = timed
    original_write = flipbook.Flipbook.write
    written = {}

    def timed_write(self):
        start = time.perf_counter()
        try:
            return original_write(self)
        finally:
            written["s"] = time.perf_counter() - start
    flipbook.Flipbook.write = timed_write
    try:
        start = time.perf_counter()
        sidecar = api.render_flipbook(obj, frames=list(range(1, frames + 1)), tile=tile,
                                      passes=PASSES, filepath=str(Path(folder) / "plume.png"))
        wall = time.perf_counter() - start
    finally:
        flipbook.Flipbook._render = original
        flipbook.Flipbook.write = original_write
    by_kind = {}
    for name, seconds in renders:
        kind = "six suns" if name in ("right", "top", "back", "left", "bottom", "front") \
            else name
        by_kind.setdefault(kind, []).append(seconds)
    return {"frames": frames, "tile": tile, "sheet": [sidecar["sheet_width"],
                                                      sidecar["sheet_height"]],
            "layout": [sidecar["rows"], sidecar["columns"]], "passes": list(PASSES),
            "renders": len(renders), "wall_s": round(wall, 1),
            "per_frame_s": round(wall / frames, 3),
            "render_s": round(sum(s for _n, s in renders), 1),
            "write_s": round(written.get("s", 0.0), 1),
            "per_render_ms": {k: round(1000 * float(np.median(v)), 1)
                              for k, v in by_kind.items()},
            "voxels": int(obj.data.piv.effect_generator and
                          json.loads(obj.data.piv.effect_generator)["voxels"])}


def measure_relit(args, folder, figure_paths):
    """The six-way model beside direct renders for ``DIRECTIONS``; writes the figure."""
    import bpy
    import render_helpers as rh
    from preintegrated_volumes import api
    from preintegrated_volumes.core import six_way
    from preintegrated_volumes.core.sprite_sheet import luminance, srgb_encode
    sys.path.insert(0, str(REPO_ROOT / "tests" / "blender"))
    from test_flipbook_passes import add_sun, lit_as_six_way, read_image, tile
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = _scene(args)
    size = 32 if args.quick else 128
    sidecar = api.render_flipbook(obj, frames=[1], tile=size, passes=("six_way",),
                                  file_format="OPEN_EXR",
                                  filepath=str(Path(folder) / "relit.exr"))
    entry = sidecar["passes"]["six_way"]
    map_a, map_b = (tile(read_image(Path(folder) / n), sidecar, 0) for n in entry["images"])
    obj.data.piv.effect_live = True
    lit_as_six_way(obj)
    rows, models, directs = [], [], []
    for label, toward in DIRECTIONS:
        sun = add_sun(toward)
        direct = luminance(rh.render(size, size)[0][..., :3])
        bpy.data.objects.remove(sun)
        model = six_way.unity_lighting(map_a, map_b, toward)
        error = float(np.sqrt(np.mean((model - direct) ** 2)) / direct.max())
        rows.append({"light": label, "toward_camera_space": list(toward),
                     "relative_rmse": round(error, 4)})
        models.append(model)
        directs.append(direct)
    exposure = 0.9 / max(float(np.max(directs)), 1e-6)

    zoom = max(1, 256 // size)

    def enlarged(image):
        return np.kron(image, np.ones((zoom, zoom, 1)))

    def shown(grey):
        return enlarged(np.repeat(srgb_encode(np.asarray(grey)[::-1] * exposure)[..., None],
                                  3, -1))
    maps = [enlarged(srgb_encode(np.clip(m[::-1, :, :3] * exposure, 0, 1)))
            for m in (map_a, map_b)]
    size *= zoom
    gap, label_h = size // 12, 22
    cells = [[maps[0], shown(models[0]), shown(models[1]), shown(models[2])],
             [maps[1], shown(directs[0]), shown(directs[1]), shown(directs[2])]]
    width = 4 * size + 3 * gap
    height = 2 * (size + label_h)
    canvas = np.full((height, width, 3), 0.12)
    texts = []
    titles = [["map A: right, top, back", "model, " + DIRECTIONS[0][0],
               "model, " + DIRECTIONS[1][0], "model, " + DIRECTIONS[2][0]],
              ["map B: left, bottom, front", "direct, " + DIRECTIONS[0][0],
               "direct, " + DIRECTIONS[1][0], "direct, " + DIRECTIONS[2][0]]]
    for r in range(2):
        top = r * (size + label_h) + label_h
        for c in range(4):
            left = c * (size + gap)
            canvas[top:top + size, left:left + size] = cells[r][c]
            text = titles[r][c] + (f" ({rows[c - 1]['relative_rmse']:.3f})" if r == 0 and c
                                   else "")
            texts.append((left + size // 2, top - label_h + 4, text, 12,
                          (0.9, 0.9, 0.9), "centre"))   # above the image (y down)
    from plotting import save_png_with_text
    for path in figure_paths:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        save_png_with_text(canvas, texts, path)
    return rows


def main(argv=None):
    args = parse_args(argv)
    import bpy
    from addon_loader import load_addon
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        with tempfile.TemporaryDirectory() as folder:
            cost = measure_cost(args, folder)
            print(f"flipbook: {cost['frames']} frames of {cost['tile']} px, every pass: "
                  f"{cost['wall_s']} s ({cost['per_frame_s']} s a frame, {cost['renders']} "
                  f"renders, median ms {cost['per_render_ms']}; sheets {cost['write_s']} s)",
                  flush=True)
            figures = [out / "six_way_relit.png"] + ([args.figure] if args.figure else [])
            relit = measure_relit(args, folder, figures)
            print("six-way model beside direct renders:", relit, flush=True)
    finally:
        addon.unregister()
    report = {"benchmark": "flipbook: a whole sheet with every pass, and the six-way relit",
              "quick": bool(args.quick), "blender": bpy.app.version_string,
              "cost": cost, "relit": relit}
    (out / "flipbook.json").write_text(json.dumps(report, indent=2))
    lines = ["# Flipbook", "",
             f"Smoke plume ({cost['voxels']}³), {cost['frames']} frames as a "
             f"{cost['layout'][0]} x {cost['layout'][1]} sheet of {cost['tile']}-px tiles "
             f"({cost['sheet'][0]} x {cost['sheet'][1]}), passes {', '.join(PASSES)}:",
             "", f"- wall time {cost['wall_s']} s ({cost['per_frame_s']} s a frame; "
             f"{cost['renders']} renders in {cost['render_s']} s, sheets {cost['write_s']} s)",
             f"- median per render (ms): {cost['per_render_ms']}", "",
             "Six-way model (Unity, from the two maps) against direct renders, relative RMSE:",
             ""] + [f"- {row['light']} {row['toward_camera_space']}: {row['relative_rmse']}"
                    for row in relit]
    (out / "flipbook.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

# SPDX-License-Identifier: GPL-3.0-or-later
"""Auto tables' "about a second" for any legal ramp (``make bench``; not a pass/fail test).

Per ramp (the curved ramps whose sampling used to explode at high extinction, and a LINEAR
one for comparison): the ramp -> transfer function conversion, its knot count, the Auto
planning (``table_plan.choose_table`` through the baker's choice cache), the exact stack's
bake, and F12 of a 24² frame of a 16³ volume with that ramp, every cache cleared first.

    .venv/bin/python bench/bench_planning.py [--quick] [--out out/bench]

Writes ``planning.json`` and ``planning.md`` to ``--out``.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))

import bpy  # noqa: E402

from addon_loader import load_addon  # noqa: E402

# A legal 4-stop EASE ramp (3 curved stop intervals): 12 289 knots at extinction 1e4 before
# the knot budget.
EASE4 = ([0.0, 0.3, 0.7, 1.0],
         [(0.0, 0.0, 0.0, 0.0), (1.0, 0.5, 0.2, 0.6), (0.2, 0.4, 1.0, 0.1), (1.0, 1.0, 1.0, 1.0)])


def alternating(stops=32):
    """The most a ramp can ask for: 32 stops, alpha alternating 0 and 1, colours random."""
    rng = np.random.default_rng(3)
    positions = np.linspace(0.0, 1.0, stops).tolist()
    rgba = [(*rng.random(3).tolist(), float(i % 2)) for i in range(stops)]
    return positions, rgba


def ramps(quick):
    rows = [("EASE, 4 stops", EASE4, "EASE", "RGB", 1e4),
            ("EASE, 4 stops", EASE4, "EASE", "RGB", 1e9),
            ("LINEAR, 4 stops", EASE4, "LINEAR", "RGB", 1e4)]
    if not quick:
        rows += [("EASE, 32 alternating stops", alternating(), "EASE", "RGB", 1e9),
                 ("B_SPLINE, 32 alternating stops", alternating(), "B_SPLINE", "RGB", 1e4),
                 ("HSV FAR, 32 alternating stops", alternating(), "LINEAR", "HSV", 1e4),
                 ("EASE, 32 alternating stops", alternating(), "EASE", "RGB", 1.0)]
    return rows


def clear_caches():
    from preintegrated_volumes.blender import ramp as ramp_module
    from preintegrated_volumes.core.table_cache import baker
    from preintegrated_volumes.renderer import resources
    baker.wait_idle(120.0)
    baker.choices.clear()
    baker.cache.clear()
    baker.forget()
    resources.cache.clear()
    ramp_module.forget()


def measure(obj, ramp, interpolation, colour_mode, extinction):
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import tables
    from preintegrated_volumes.core.table_cache import baker
    positions, rgba = ramp
    api.set_ramp(obj, positions, rgba, extinction=extinction, interpolation=interpolation)
    node = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
    node.color_mode = colour_mode
    if colour_mode != "RGB":
        node.hue_interpolation = "FAR"
    clear_caches()
    start = time.perf_counter()
    tf, first, last, size, method, rule = tables.table_request(obj)
    convert = time.perf_counter() - start
    start = time.perf_counter()
    choice = baker.choose(tf, first, last, size, method, rule)
    plan = time.perf_counter() - start
    start = time.perf_counter()
    baker.bake_now(obj.data.name_full, tf, first, last, size, method, rule)
    bake = time.perf_counter() - start
    clear_caches()
    start = time.perf_counter()
    bpy.ops.render.render()
    f12 = time.perf_counter() - start
    return dict(knots=int(tf.knots.size), size=choice.size, layers=choice.count,
                capped=bool(choice.capped), convert_s=round(convert, 3), plan_s=round(plan, 3),
                bake_s=round(bake, 3), plan_and_bake_s=round(plan + bake, 3),
                f12_s=round(f12, 3))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="three ramps only")
    parser.add_argument("--out", default=str(REPO_ROOT / "out" / "bench"))
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load_addon().register()
    import render_helpers as rh
    x, y, z = np.meshgrid(*(np.linspace(-1.0, 1.0, 16),) * 3, indexing="ij")
    field = np.exp(-2.0 * (x * x + y * y + z * z)).astype(np.float32)
    obj = rh.add_volume(field, voxel_size=0.125)
    rh.place_camera((0.0, -5.0, 0.5), lens=50)
    scene = bpy.context.scene
    scene.render.engine = "PIV_RENDER"
    scene.render.resolution_x = scene.render.resolution_y = 24
    scene.render.resolution_percentage = 100
    rows = []
    for name, ramp, interpolation, colour_mode, extinction in ramps(args.quick):
        row = dict(ramp=name, interpolation=interpolation, colour_mode=colour_mode,
                   extinction=extinction)
        row.update(measure(obj, ramp, interpolation, colour_mode, extinction))
        rows.append(row)
        print(f"  {name:<32} ext {extinction:<7g} {row['knots']:6d} knots  "
              f"{row['size']:4d}² x {row['layers']}  convert {row['convert_s']:6.3f} s  "
              f"plan {row['plan_s']:6.2f} s  bake {row['bake_s']:6.2f} s  "
              f"F12 {row['f12_s']:6.2f} s", flush=True)
    (out / "planning.json").write_text(json.dumps(rows, indent=1))
    lines = ["| ramp | extinction | knots | table | plan (s) | bake (s) | plan + bake (s) "
             "| F12 24² (s) |", "|---|---:|---:|---|---:|---:|---:|---:|"]
    lines += [f"| {r['ramp']} ({r['colour_mode']}) | {r['extinction']:g} | {r['knots']} | "
              f"{r['size']}² × {r['layers']}{' capped' if r['capped'] else ''} | "
              f"{r['plan_s']:.2f} | {r['bake_s']:.2f} | {r['plan_and_bake_s']:.2f} | "
              f"{r['f12_s']:.2f} |" for r in rows]
    (out / "planning.md").write_text("\n".join(lines) + "\n")
    print("median plan + bake: "
          f"{statistics.median(r['plan_and_bake_s'] for r in rows):.2f} s", flush=True)


if __name__ == "__main__":
    main()

# SPDX-License-Identifier: GPL-3.0-or-later
"""This checkout's frame times against another checkout's, frame by frame in one process
(docs/design.md §8): for a change of the shaders or the drawing code, the ratio measured
side by side, so a loaded machine slows both alike.

The other checkout (``--against DIR``, e.g. an export of the main branch) is imported under
another package name and its render engine registered as ``PIV_RENDER_AGAINST``; both
engines draw the same scene (this checkout's ``piv`` settings, which both read) and each
round renders every case with both, in alternating order. Cases, at the other benchmarks'
scenes:

- *ray caster*: the default ray caster (pre-integrated, voxel planes, midpoint split) on
  ``bench_renderer``'s field (``fields.spherical_harmonic``, random 24-stop ramp), 512²;
- *view slabs*: the same with view-aligned slabs;
- *interleaved*: ``bench_media``'s ball inside the fog box in one interleaved pass, Exact
  and Fast, and its fire with an Emission Field, 384²;
- *lit*: ``bench_lit``'s smoke scattering one sun, 384².

Per case: the median frame ms of each (``LastRender.frame_ms``), the median of the per-round
ratios this / other, the ratio of the fastest frames (the least disturbed by other load),
the ratio of the median CPU times of the render call (this process's, llvmpipe's threads
included: what a frame costs, less disturbed by other processes than wall time), and the
largest pixel difference between the two (0 when the change keeps every pixel). Run
``.venv/bin/python bench/bench_against.py --against DIR`` (``--quick``: 32³ and 3 rounds;
``--cases``: some of them); writes ``against.json`` and ``against.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(HERE))

import bench_renderer as br  # noqa: E402

OTHER = "piv_against"


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", required=True, help="the other checkout's root folder")
    parser.add_argument("--size", type=int, default=64, help="voxels per edge (64)")
    parser.add_argument("--rounds", type=int, default=9, help="rounds of every case (9)")
    parser.add_argument("--cases", help="comma list of case names' first words (default "
                                        "all: ray, view, interleaved, fire, lit)")
    parser.add_argument("--quick", action="store_true", help="32³, 3 rounds")
    parser.add_argument("--out", help="output folder (default out/bench)")
    args = parser.parse_args(argv)
    if args.quick:
        args.size, args.rounds = 32, 3
    return args


def other_engine(root):
    """The other checkout's render engine class and LastRender, imported as OTHER."""
    import bpy
    root = Path(root).resolve()
    spec = importlib.util.spec_from_file_location(
        OTHER, root / "__init__.py", submodule_search_locations=[str(root)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[OTHER] = module
    spec.loader.exec_module(module)
    engine = importlib.import_module(f"{OTHER}.renderer.engine")
    cls = type("PIV_RENDER_AGAINST", (engine.PIV_RENDER,),
               {"bl_idname": "PIV_RENDER_AGAINST", "bl_label": "PIV (against)"})
    bpy.utils.register_class(cls)
    return cls, engine.LastRender


def build_cases(size):
    """{case: (objects shown, overlap mode, frame edge)} and every object made."""
    import bpy
    import bench_lit
    import bench_media
    import render_helpers as rh
    from preintegrated_volumes.core import fields
    positions, rgba = fields.random_high_frequency_ramp(seed=br.RAMP_SEED, stops=br.RAMP_STOPS)
    field = rh.add_volume(fields.spherical_harmonic(size), voxel_size=br.BOX_EDGE / size,
                          ramp=(positions, rgba), extinction=br.EXTINCTION)
    slabs = rh.add_volume(fields.spherical_harmonic(size), voxel_size=br.BOX_EDGE / size,
                          ramp=(positions, rgba), extinction=br.EXTINCTION)
    slabs.data.piv.technique = "VIEW_SLABS"
    media = bench_media.build_scene(size)
    smoke = bench_lit.build_smoke(size, name="Lit")
    bench_lit.add_sun()
    objects = {"field": field, "slabs": slabs, "lit": smoke, **media}
    cases = {"ray caster": (("field",), "EXACT", 512, br.EYE, br.LENS),
             "view slabs": (("slabs",), "EXACT", 512, br.EYE, br.LENS),
             "interleaved ball + fog, Exact": (("ball", "fog"), "EXACT", 384,
                                               bench_media.EYE, bench_media.LENS),
             "interleaved ball + fog, Fast": (("ball", "fog"), "FAST", 384,
                                              bench_media.EYE, bench_media.LENS),
             "fire with an emission field": (("fire",), "EXACT", 384,
                                             bench_media.EYE, bench_media.LENS),
             "lit smoke, one sun": (("lit",), "EXACT", 384, bench_lit.EYE, bench_lit.LENS)}
    bpy.context.view_layer.update()
    return cases, objects


def measure(args, report):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.renderer.engine import LastRender
    _cls, other_last = other_engine(args.against)
    cases, objects = build_cases(args.size)
    scene = bpy.context.scene
    engines = {"this": ("PIV_RENDER", LastRender), "other": ("PIV_RENDER_AGAINST", other_last)}

    def render(case, which):
        shown, overlap, edge, eye, lens = cases[case]
        for name, obj in objects.items():
            obj.hide_render = name not in shown
        scene.piv_overlap = overlap
        rh.place_camera(eye, lens=lens)
        engine, last = engines[which]
        scene.render.engine = engine
        scene.render.resolution_x = scene.render.resolution_y = edge
        scene.render.resolution_percentage = 100
        scene.render.film_transparent = True
        cpu = time.process_time()
        bpy.ops.render.render()
        cpu_ms = (time.process_time() - cpu) * 1000.0
        return (last.frame_ms, cpu_ms), np.array(last.pixels)

    rows = []
    wanted = set(args.cases.split(",")) if args.cases else None
    for case in cases:
        if wanted is not None and case.split()[0] not in wanted:
            continue
        pixels = {which: render(case, which)[1] for which in ("this", "other")}  # warm-up
        times = {"this": [], "other": []}
        cpu = {"this": [], "other": []}
        for round_index in range(args.rounds):
            order = ("this", "other") if round_index % 2 == 0 else ("other", "this")
            for which in order:
                (wall, cpu_ms), _pixels = render(case, which)
                times[which].append(wall)
                cpu[which].append(cpu_ms)
        ratios = [a / b for a, b in zip(times["this"], times["other"])]
        row = {"case": case, "this_ms": statistics.median(times["this"]),
               "other_ms": statistics.median(times["other"]),
               "ratio": statistics.median(ratios),
               "ratio_of_fastest": min(times["this"]) / min(times["other"]),
               "cpu_ratio": statistics.median(cpu["this"]) / statistics.median(cpu["other"]),
               "this_ms_all": [round(t, 2) for t in times["this"]],
               "other_ms_all": [round(t, 2) for t in times["other"]],
               "max_abs_pixel_difference": float(np.abs(pixels["this"]
                                                        - pixels["other"]).max())}
        rows.append(row)
        print(f"  {case:<34} this {row['this_ms']:7.1f} ms  other {row['other_ms']:7.1f} ms  "
              f"ratio {row['ratio']:.3f} (fastest {row['ratio_of_fastest']:.3f}, CPU time "
              f"{row['cpu_ratio']:.3f})  max |pixel "
              f"difference| "
              f"{row['max_abs_pixel_difference']:.1e}", flush=True)
    scene.render.engine = "PIV_RENDER"
    report["rows"] = rows


def write_markdown(report, path):
    lines = ["# This checkout against another: frame time side by side", "",
             f"Created {report['created']} by `{report['command']}`.", "",
             f"- Against: `{report['against']}`. GPU: {report['gpu'].get('renderer', '?')}"
             + (" (software rasteriser: frame times are CPU times)"
                if report["gpu"].get("software_rasteriser") else "") + ".",
             f"- {report['size']}³ volumes, {report['rounds']} rounds of every case, both "
             "engines in alternating order after a warm-up each; the ratio is the median of "
             f"the rounds' ratios. Load average (1 min) {report['load_average_1min_start']} "
             f"at the start, {report['load_average_1min_end']} at the end.", "",
             "| case | this ms | other ms | this / other | fastest / fastest | CPU time "
             "this / other | max pixel difference |", "|---|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['case']} | {r['this_ms']:.1f} | {r['other_ms']:.1f} | {r['ratio']:.3f} "
              f"| {r['ratio_of_fastest']:.3f} | {r['cpu_ratio']:.3f} "
              f"| {r['max_abs_pixel_difference']:.1e} |" for r in report["rows"]]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"
    br.side_by_side_run("against", {"against": str(Path(args.against).resolve()),
                                    "size": args.size, "rounds": args.rounds},
                        lambda report: measure(args, report), write_markdown, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

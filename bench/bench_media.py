# SPDX-License-Identifier: GPL-3.0-or-later
"""Several media along one ray, frame time side by side (docs/design.md §5, issue 12).

Three questions, each answered by alternating frames of the cases through ``PIV_RENDER``
(one warm-up frame each for read, upload, compile and bake; ``--rounds`` rounds; the median
frame ms, ``LastRender.frame_ms``), so a loaded machine slows every case alike:

- *Overlapping volumes cost about the sum of each alone*: a dense ball (``--size``³) inside
  a fog box (``--size``³ over twice the extent), ray caster and view-aligned slabs: ball
  alone, fog alone, both (one interleaved pass, or shared planes). Ratio both / (ball + fog).
- *A two-field volume costs less than two volumes*: a fire as one volume with an Emission
  Field (density + flame) against the same two grids as two overlapping volumes (density,
  and flame as a pure emitter with the same ramp and strength) in the interleaved pass.
  Both integrate the same media, so their images agree (RMSE between them reported).
- Each frame's RMSE against the multi-media CPU reference
  (``core.reference_media.render_media``; ``tools/render_helpers.reference_scene``).

Run ``.venv/bin/python bench/bench_media.py`` (``--quick``: 32³, 3 rounds). Writes
``media.json`` and ``media.md`` into ``--out`` (default ``out/bench``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(HERE))

import bench_renderer as br  # noqa: E402  (GPU description, load average)

EYE, LENS = (2.2, -2.6, 1.6), 40.0


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=64, help="voxels per edge (64)")
    parser.add_argument("--resolution", type=int, default=384, help="frame edge (384)")
    parser.add_argument("--rounds", type=int, default=7,
                        help="alternating frames per case after the warm-up (7)")
    parser.add_argument("--error-resolution", type=int, default=96,
                        help="frame edge of the RMSE against the CPU reference (96)")
    parser.add_argument("--quick", action="store_true", help="32³, 3 rounds")
    parser.add_argument("--out", help="output folder (default out/bench)")
    args = parser.parse_args(argv)
    if args.quick:
        args.size, args.rounds, args.error_resolution = 32, 3, 48
    return args


def _grid(n):
    x = (np.arange(n) + 0.5) / n - 0.5
    return np.meshgrid(x, x, x, indexing="ij")


def build_scene(n):
    """{name: object}: ball, fog, fire (density + Emission Field), and the fire's two grids
    as separate volumes (smoke, flame)."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.ramp import default_emission_stops
    import render_helpers as rh
    X, Y, Z = _grid(n)
    ball = api.add_volume(np.exp(-(X ** 2 + Y ** 2 + Z ** 2) / (2 * 0.15 ** 2)),
                          name="Ball", voxel_size=1.0 / n)
    api.set_ramp(ball, [0.0, 0.3, 1.0], [(1.0, 0.3, 0.1, 0.0), (1.0, 0.3, 0.1, 0.5),
                                         (1.0, 0.8, 0.3, 1.0)], extinction=12.0)
    ball.location = (0.0, 0.0, 0.15)
    fog = api.add_volume(0.35 + 0.3 * np.sin(5 * X) * np.cos(4 * Y) * np.cos(3 * Z),
                         name="Fog", voxel_size=2.0 / n)
    api.set_ramp(fog, [0.0, 1.0], [(0.2, 0.4, 1.0, 0.2), (0.6, 0.8, 1.0, 0.8)],
                 extinction=1.5)
    density = np.exp(-(X ** 2 + Y ** 2 + Z ** 2) / (2 * 0.2 ** 2))
    flame = np.exp(-(X ** 2 + Y ** 2 + (Z + 0.1) ** 2) / (2 * 0.1 ** 2))
    soot = ([0.0, 1.0], [(0.05, 0.05, 0.05, 0.0), (0.1, 0.1, 0.1, 1.0)])
    strength = 1.0      # Blackbody Intensity 1 with the default (physical) ramp
    fire = api.add_volume(density, name="Fire", voxel_size=1.0 / n)
    api.set_ramp(fire, *soot, extinction=8.0)
    rh.add_flame_grid(fire, flame)
    piv = fire.data.piv
    piv.emission_value_min, piv.emission_value_max = 0.0, 1.0
    piv.emission_strength = strength
    smoke = api.add_volume(density, name="Smoke", voxel_size=1.0 / n)
    api.set_ramp(smoke, *soot, extinction=8.0)
    flame_volume = api.add_volume(flame, name="Flame", voxel_size=1.0 / n)
    api.set_ramp(flame_volume, *default_emission_stops(), extinction=strength,
                 colour_model="associated")
    return {"ball": ball, "fog": fog, "fire": fire, "smoke": smoke, "flame": flame_volume}


CASES = {
    "ball": ("ball",), "fog": ("fog",), "ball + fog": ("ball", "fog"),
    "ball + fog, Fast overlap": ("ball", "fog"),
    "fire, one volume with an emission field": ("fire",),
    "smoke + flame, two volumes": ("smoke", "flame"),
}
FAST = "ball + fog, Fast overlap"    # the scene's Overlapping Volumes: Fast


def measure(objects, technique, args, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.renderer.engine import LastRender
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    cases = {name: members for name, members in CASES.items()
             if technique == "RAYCAST" or name in ("ball", "fog", "ball + fog")}
    scene = bpy.context.scene
    for obj in objects.values():
        obj.data.piv.technique = technique

    def show(case):
        scene.piv_overlap = "FAST" if case == FAST else "EXACT"
        for name, obj in objects.items():
            obj.hide_render = name not in cases[case]
        bpy.context.view_layer.update()

    times = {name: [] for name in cases}
    size = args.resolution
    for name in cases:
        show(name)
        rh.render(size, size)
    for _ in range(args.rounds):
        for name in cases:
            show(name)
            rh.render(size, size)
            times[name].append(LastRender.frame_ms)
    rows, images = [], {}
    for name, members in cases.items():
        show(name)
        images[name], camera = rh.render(args.error_resolution, args.error_resolution)
        assert FrameStats.whole_object == (), FrameStats.warnings
        reference = rh.reference_scene([objects[m] for m in members], camera)
        rows.append({"technique": technique, "case": name, "frame_ms": statistics.median(
            times[name]), "frame_ms_all": [round(t, 2) for t in times[name]],
            "rmse": metrics.rmse(images[name], reference)})
        log(f"  {technique:<10} {name:<42} {rows[-1]['frame_ms']:7.1f} ms  "
            f"RMSE {rows[-1]['rmse']:.2e}")
    by_case = {row["case"]: row for row in rows}
    alone = by_case["ball"]["frame_ms"] + by_case["fog"]["frame_ms"]
    ratios = {"overlap / sum of each alone": by_case["ball + fog"]["frame_ms"] / alone}
    if FAST in by_case:
        ratios["Fast overlap / sum of each alone"] = by_case[FAST]["frame_ms"] / alone
    if technique == "RAYCAST":
        one, two = ("fire, one volume with an emission field", "smoke + flame, two volumes")
        ratios["two-field volume / two volumes"] = (by_case[one]["frame_ms"]
                                                    / by_case[two]["frame_ms"])
        ratios["RMSE two-field vs two volumes"] = metrics.rmse(images[one], images[two])
    for key, value in ratios.items():
        log(f"  {technique:<10} {key}: {value:.3g}")
    return rows, ratios


def write_markdown(report, path):
    lines = ["# Several media along one ray: frame time", "",
             f"Created {report['created']} by `{report['command']}`.", "",
             f"- GPU: {report['gpu'].get('renderer', '?')}"
             + (" (software rasteriser: frame times are CPU times)"
                if report["gpu"].get("software_rasteriser") else "") + ".",
             f"- {report['size']}³ volumes, {report['resolution']}² frames, {report['rounds']} "
             "alternating frames per case after a warm-up each, median; RMSE at "
             f"{report['error_resolution']}² against the multi-media CPU reference. Load "
             f"average (1 min) {report['load_average_1min_start']} at the start, "
             f"{report['load_average_1min_end']} at the end.", "",
             "| technique | case | frame ms | RMSE |", "|---|---|---:|---:|"]
    lines += [f"| {r['technique']} | {r['case']} | {r['frame_ms']:.1f} | {r['rmse']:.2e} |"
              for r in report["rows"]]
    lines += ["", "| technique | ratio | value |", "|---|---|---:|"]
    for technique, ratios in report["ratios"].items():
        lines += [f"| {technique} | {key} | {value:.3g} |" for key, value in ratios.items()]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv=None):
    import render_helpers as rh
    args = parse_args(argv)
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"

    def run(report):
        report["rows"], report["ratios"] = [], {}
        objects = build_scene(args.size)
        rh.place_camera(EYE, lens=LENS)
        for technique in ("RAYCAST", "VIEW_SLABS"):
            rows, ratios = measure(objects, technique, args, lambda m: print(m, flush=True))
            report["rows"] += rows
            report["ratios"][technique] = ratios

    br.side_by_side_run("media", {"size": args.size, "resolution": args.resolution,
                                  "rounds": args.rounds,
                                  "error_resolution": args.error_resolution},
                        run, write_markdown, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

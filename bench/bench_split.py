# SPDX-License-Identifier: GPL-3.0-or-later
"""The ray caster's midpoint split, side by side (docs/design.md §5, §8).

The default ray caster (``technique = RAYCAST``, ``ray_samples = VOXEL_PLANES``,
pre-integrated) integrates every segment between two voxel-centre planes as its two halves,
with the scalar sampled at the midpoint (``split_segments``, on by default). This script
measures it against the same ray caster without the split on the renderer benchmark's scene
(``bench_renderer.py``: ``fields.spherical_harmonic(n)`` in a box of edge 2, the random 24-stop
ramp, extinction 4, camera at (0.3, -4.5, 0.8), 50 mm), one sample per voxel (``--rate``),
through ``PIV_RENDER``:

- two volume objects with the same data, one split and one not, each with its own textures
  and tables, so the frames can alternate (``--rounds`` rounds of one frame each) without a
  rebake: a loaded machine then slows both alike. After one warm-up frame each (read,
  upload, compile, bake);
- frame ms median and minimum (``LastRender.frame_ms``); the ratio of the medians;
- RMSE of the premultiplied linear RGB against the converged CPU reference
  (``core.reference`` at ``--reference-step`` / 2, as ``bench_renderer.py``).

Run ``.venv/bin/python bench/bench_split.py`` (``--quick``: 16³ only, 5 rounds). Writes
``split.json`` and ``split.md`` into ``--out`` (default ``out/bench``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(HERE))

import bench_renderer as br  # noqa: E402  (the scene and the reference)

VARIANTS = (("unsplit", False), ("split", True))


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=br._ints, default=(16, 64),
                        help="volume edges in voxels (default 16,64)")
    parser.add_argument("--resolution", type=int, default=256, help="frame edge (256)")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="sampling rate, segments per voxel (default 1)")
    parser.add_argument("--rounds", type=int, default=15,
                        help="alternating frames per variant after the warm-up (default 15)")
    parser.add_argument("--reference-step", type=float, default=br.REFERENCE_STEP,
                        help="reference step in world units; rendered at half of it (1/512)")
    parser.add_argument("--quick", action="store_true", help="16³ only, 5 rounds")
    parser.add_argument("--out", help="output folder (default out/bench)")
    args = parser.parse_args(argv)
    if args.quick:
        args.sizes, args.rounds = (16,), 5
    return args


def measure_size(n, args, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.core import fields, metrics
    from preintegrated_volumes.renderer.engine import LastRender

    positions, rgba = fields.random_high_frequency_ramp(seed=br.RAMP_SEED, stops=br.RAMP_STOPS)
    field = fields.spherical_harmonic(n)
    objects = {}
    for name, split in VARIANTS:
        obj = rh.add_volume(field, voxel_size=br.BOX_EDGE / n, ramp=(positions, rgba),
                            extinction=br.EXTINCTION, technique="RAYCAST",
                            classification="PRE_INTEGRATED", sampling_rate=args.rate,
                            ray_samples="VOXEL_PLANES", split_segments=split)
        objects[name] = obj
    rh.place_camera(br.EYE, lens=br.LENS)

    def show(name):
        for other, obj in objects.items():
            obj.hide_render = other != name

    size = args.resolution
    times = {name: [] for name, _ in VARIANTS}
    pixels = {}
    for name, _ in VARIANTS:
        show(name)
        rh.render(size, size)  # warm-up: read, upload, compile, bake
    for _ in range(args.rounds):
        for name, _ in VARIANTS:
            show(name)
            pixels[name], camera = rh.render(size, size)
            times[name].append(LastRender.frame_ms)
    start = time.perf_counter()
    reference, convergence, _model = br.reference_images(objects["split"], camera,
                                                         args.reference_step, with_model=False)
    log(f"  {n}³ reference: {time.perf_counter() - start:.0f} s, "
        f"max change on halving {convergence['max_abs_change_rgba']:.2e}")
    rows = []
    for name, split in VARIANTS:
        row = {"size": n, "variant": name, "split_segments": split, "sampling_rate": args.rate,
               "frame_ms": statistics.median(times[name]), "frame_ms_min": min(times[name]),
               "frame_ms_all": [round(t, 2) for t in times[name]],
               "rmse": metrics.rmse(pixels[name], reference),
               "max_abs_rgba": metrics.max_abs(pixels[name], reference)}
        rows.append(row)
    base = rows[0]["frame_ms"]
    for row in rows:
        row["time_ratio"] = row["frame_ms"] / base
        log(f"  {n:>3}³ {row['variant']:<8} {row['frame_ms']:7.1f} ms (min "
            f"{row['frame_ms_min']:.1f}, x{row['time_ratio']:.2f})  RMSE {row['rmse']:.2e}")
    for obj in objects.values():
        volume = obj.data
        bpy.data.objects.remove(obj)
        bpy.data.volumes.remove(volume)
    bpy.context.view_layer.update()
    return rows, convergence


def write_markdown(report, path):
    lines = ["# Ray caster midpoint split, side by side", "",
             f"Created {report['created']} by `{report['command']}`.", "",
             f"- GPU: {report['gpu'].get('renderer', '?')}"
             + (" (software rasteriser: frame times are CPU times)"
                if report["gpu"].get("software_rasteriser") else "") + ".",
             f"- {report['resolution']}² pixels, {report['rate']:g} sample(s) per voxel, "
             f"{report['rounds']} "
             "alternating frames per variant after a warm-up each; load average (1 min) "
             f"{report['load_average_1min_start']} at the start, "
             f"{report['load_average_1min_end']} at the end.", "",
             "| size | variant | frame ms (median) | min | × unsplit | RMSE |",
             "|---|---|---:|---:|---:|---:|"]
    for row in report["rows"]:
        lines.append(f"| {row['size']}³ | {row['variant']} | {row['frame_ms']:.1f} | "
                     f"{row['frame_ms_min']:.1f} | {row['time_ratio']:.2f} | "
                     f"{row['rmse']:.2e} |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"

    def run(report):
        report["rows"], report["reference"] = [], {}
        for n in args.sizes:
            rows, convergence = measure_size(n, args, lambda m: print(m, flush=True))
            report["rows"] += rows
            report["reference"][str(n)] = convergence

    br.side_by_side_run("split", {"resolution": args.resolution, "rounds": args.rounds,
                                  "rate": args.rate}, run, write_markdown, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

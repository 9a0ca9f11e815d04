# SPDX-License-Identifier: GPL-3.0-or-later
"""Isosurface benchmark: frame time against the number of isosurfaces.

The paper's claim (§5.3): with an isosurface table the cost does not depend on the number of
surfaces, because every segment does one table lookup whatever the count. For 1, 4, 16 and
64 isosurfaces, with and without volume shading, in ISOSURFACES and MIXED mode, for each
technique, on 64³ and 256³ volumes (sphere distance field) at 512×512 it prints the median
frame ms of ``--repeats`` frames after a warm-up frame (uploads, table bakes, shader compile),
and the spread across counts (max/min) per configuration.

Without a GPU the frames run on Mesa llvmpipe (OpenGL on the CPU): absolute times are this
machine's CPU rasteriser; compare the ratios within one run.

    .venv/bin/python bench/bench_isosurfaces.py [--sizes 64 256] [--repeats 3] [--quick]
                                                [--out out/bench]
Writes ``isosurfaces.json`` and ``isosurfaces.md`` to ``--out``.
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

COUNTS = (1, 4, 16, 64)
TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")


def frame_ms(render, repeats):
    from preintegrated_volumes.renderer.engine import LastRender
    render()                                   # warm-up: uploads, bakes, compile
    times = []
    for _ in range(repeats):
        render()
        times.append(LastRender.frame_ms)
    return statistics.median(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--quick", action="store_true",
                        help="64³ only, ray caster only, 128×128, 1 repeat")
    parser.add_argument("--out", default=str(REPO_ROOT / "out" / "bench"))
    args = parser.parse_args(argv)
    techniques = TECHNIQUES
    if args.quick:
        args.sizes, args.repeats, args.resolution, techniques = [64], 1, 128, ("RAYCAST",)

    import bpy
    import render_helpers as rh
    from addon_loader import load_addon
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    from preintegrated_volumes.core import fields

    rows = []
    start = time.perf_counter()
    for size in args.sizes:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        obj = rh.add_volume(fields.sphere_distance(size, 0.5), voxel_size=2.0 / size,
                            ramp=([0.0, 0.5, 1.0], [(0.1, 0.3, 1.0, 0.0),
                                                    (0.1, 0.3, 1.0, 0.2), (1, 1, 1, 0.6)]),
                            extinction=1.0)
        rh.place_camera((2.5, -3.5, 2.0), lens=50)
        piv = obj.data.piv
        for technique in techniques:
            for mode in ("ISOSURFACES", "MIXED"):
                for shading in (False, True):
                    for count in COUNTS:
                        piv.isosurfaces.clear()
                        for value in np.linspace(0.05, 0.95, count):
                            iso = piv.isosurfaces.add()
                            iso.value, iso.opacity = float(value), 0.3
                        piv.technique, piv.mode, piv.shading = technique, mode, shading
                        ms = frame_ms(lambda: rh.render(args.resolution, args.resolution),
                                      args.repeats)
                        rows.append(dict(size=size, technique=technique, mode=mode,
                                         shading=shading, isosurfaces=count, frame_ms=ms))
                        print(f"{size:4d}³ {technique:12s} {mode:11s} shading={shading!s:5s} "
                              f"{count:3d} isosurfaces: {ms:8.1f} ms", flush=True)
    addon.unregister()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "isosurfaces.json").write_text(json.dumps(
        dict(resolution=args.resolution, repeats=args.repeats, rows=rows,
             seconds=time.perf_counter() - start), indent=2))
    lines = [f"# Frame ms against isosurface count ({args.resolution}², median of "
             f"{args.repeats}, Mesa llvmpipe when no GPU)", "",
             "| size | technique | mode | shading | " + " | ".join(f"{c} iso" for c in COUNTS)
             + " | max/min |", "|" + "---|" * (5 + len(COUNTS))]
    keys = sorted({(r["size"], r["technique"], r["mode"], r["shading"]) for r in rows},
                  key=lambda k: (k[0], TECHNIQUES.index(k[1]), k[2], k[3]))
    for key in keys:
        times = [next(r["frame_ms"] for r in rows if (r["size"], r["technique"], r["mode"],
                                                       r["shading"]) == key and
                      r["isosurfaces"] == count) for count in COUNTS]
        lines.append(f"| {key[0]}³ | {key[1]} | {key[2]} | {'on' if key[3] else 'off'} | "
                     + " | ".join(f"{t:.1f}" for t in times)
                     + f" | {max(times) / min(times):.2f} |")
    (out / "isosurfaces.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {out / 'isosurfaces.json'} and {out / 'isosurfaces.md'}")


if __name__ == "__main__":
    main()

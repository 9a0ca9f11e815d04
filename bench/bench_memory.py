# SPDX-License-Identifier: GPL-3.0-or-later
"""Memory benchmark (docs/design.md §9): peak process memory and times of a large shaded volume.

In a fresh process per run (peak memory is per process) it builds an n³ float32 field (a
radial ramp inside a sphere, zero in the box's corners), calls ``api.add_volume`` on it, switches volume shading on
and renders through ``PIV_RENDER`` twice: the first frame (VDB read, texture upload, shader
compile, table bake, draw) and a second one (the draw alone). It records wall seconds of
each step and the process's resident memory: after each step and its peak (``VmHWM``), the
field array the script holds included, as a user's script would hold it. Without a GPU the
"GPU" is Mesa llvmpipe, whose textures live in the process's memory, so the peak includes
them: on a GPU they would be device memory.

    .venv/bin/python bench/bench_memory.py [--quick] [--size N] [--resolution R]
                                           [--budget-gib G] [--out DIR]

Default 512³ at 256×256 (about 1 min and 2.5 GiB here); ``--quick`` 256³. Writes
``memory.json`` to ``--out`` (default out/bench, quick: out/bench/quick). Exit status 1 when
the peak exceeds ``--budget-gib`` (default 3): the memory budget is checked here, in
``make bench``, not in the pass/fail tests.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
GIB = 2.0 ** 30


def _status_bytes(field):
    """A ``kB`` field of /proc/self/status (VmRSS, VmHWM) in bytes, None off Linux."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def rss():
    value = _status_bytes("VmRSS")
    if value is None:   # not Linux: the peak so far is the best there is
        import resource
        scale = 1 if sys.platform == "darwin" else 1024
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale
    return value


def peak_rss():
    value = _status_bytes("VmHWM")
    if value is None:
        return rss()
    return value


def radial_field(n):
    """``clip(1 - r / 0.9, 0, 1)`` at n³ voxel centres (r in box half-edges), float32, one
    slice at a time: no temporaries of the field's size."""
    import numpy as np
    axis = (np.arange(n, dtype=np.float32) + 0.5) / n * 2.0 - 1.0
    field = np.empty((n, n, n), dtype=np.float32)
    plane = axis[:, None] ** 2 + axis[None, :] ** 2
    for i in range(n):
        slice_ = np.sqrt(axis[i] ** 2 + plane)
        np.clip(1.0 - slice_ / 0.9, 0.0, 1.0, out=field[i])
    return field


def measure(n, resolution):
    """The measurements of one run, in this process."""
    sys.path.insert(0, str(REPO_ROOT / "tools"))
    import bpy
    import render_helpers as rh
    from addon_loader import load_addon
    bpy.ops.wm.read_factory_settings(use_empty=True)
    load_addon().register()
    from preintegrated_volumes import api
    from preintegrated_volumes.renderer.engine import LastRender
    from preintegrated_volumes.renderer.scene_draw import FrameStats

    row = {"size": n, "resolution": resolution, "rss_start_gib": rss() / GIB}
    start = time.perf_counter()
    field = radial_field(n)
    row["field_s"] = time.perf_counter() - start
    row["rss_field_gib"] = rss() / GIB

    start = time.perf_counter()
    obj = api.add_volume(field, name="Bench", voxel_size=2.0 / n)
    row["add_volume_s"] = time.perf_counter() - start
    row["rss_add_volume_gib"] = rss() / GIB
    row["vdb_file_mib"] = os.path.getsize(bpy.path.abspath(obj.data.filepath)) / 2 ** 20

    obj.data.piv.shading = True
    obj.data.piv.extinction = 2.0
    rh.place_camera((0.3, -4.5, 0.8), lens=50)
    start = time.perf_counter()
    rh.render(resolution, resolution)
    row["first_frame_s"] = time.perf_counter() - start
    row["first_frame_engine_ms"] = LastRender.frame_ms
    row["rss_first_frame_gib"] = rss() / GIB
    row["gpu_texture_mib"] = FrameStats.gpu_bytes / 2 ** 20

    rh.render(resolution, resolution)
    row["second_frame_ms"] = LastRender.frame_ms
    row["rss_end_gib"] = rss() / GIB
    row["peak_rss_gib"] = peak_rss() / GIB
    del field
    return row


def run_child(n, resolution):
    """One run in a fresh process (its own peak memory); the row it prints as JSON."""
    done = subprocess.run([sys.executable, __file__, "--child", str(n), str(resolution)],
                          cwd=REPO_ROOT, capture_output=True, text=True)
    for line in reversed(done.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    sys.stderr.write(done.stdout[-4000:] + done.stderr[-4000:])
    raise RuntimeError(f"benchmark run at {n}³ failed (exit {done.returncode})")


def report_lines(row, budget_gib):
    n = row["size"]
    within = row["peak_rss_gib"] <= budget_gib
    return [
        f"{n}³ float32 field ({n ** 3 * 4 / GIB:.2f} GiB), shaded, {row['resolution']}² frame:",
        f"  api.add_volume        {row['add_volume_s']:7.2f} s   "
        f"(VDB {row['vdb_file_mib']:.0f} MiB)",
        f"  first shaded frame    {row['first_frame_s']:7.2f} s   "
        f"(engine {row['first_frame_engine_ms'] / 1000:.2f} s; textures "
        f"{row['gpu_texture_mib']:.0f} MiB)",
        f"  second frame          {row['second_frame_ms'] / 1000:7.2f} s",
        f"  resident memory       start {row['rss_start_gib']:.2f}, field "
        f"{row['rss_field_gib']:.2f}, after add_volume {row['rss_add_volume_gib']:.2f}, "
        f"after the first frame {row['rss_first_frame_gib']:.2f} GiB",
        f"  peak resident memory  {row['peak_rss_gib']:7.2f} GiB   "
        f"({'within' if within else 'OVER'} the {budget_gib:g} GiB budget)",
    ]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        print(json.dumps(measure(int(argv[1]), int(argv[2]))), flush=True)
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run: 256³")
    parser.add_argument("--size", type=int, help="volume edge in voxels (default 512)")
    parser.add_argument("--resolution", type=int, default=256, help="frame edge (256)")
    parser.add_argument("--budget-gib", type=float, default=3.0,
                        help="peak resident memory allowed (default 3 GiB)")
    parser.add_argument("--out", help="output folder (default out/bench, quick: out/bench/quick)")
    args = parser.parse_args(argv)
    size = args.size or (256 if args.quick else 512)
    out = Path(args.out) if args.out else (
        REPO_ROOT / "out" / "bench" / ("quick" if args.quick else ""))
    row = run_child(size, args.resolution)
    row["budget_gib"] = args.budget_gib
    print("\n".join(report_lines(row, args.budget_gib)))
    out.mkdir(parents=True, exist_ok=True)
    path = out / "memory.json"
    path.write_text(json.dumps(row, indent=1), encoding="utf-8")
    print(f"wrote {path}")
    return 0 if row["peak_rss_gib"] <= args.budget_gib else 1


if __name__ == "__main__":
    sys.exit(main())

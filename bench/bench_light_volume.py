# SPDX-License-Identifier: GPL-3.0-or-later
"""What a light-transmittance volume costs (``core.light_volume``, docs/design.md §10).

The CPU time (process time, the least of ``--repeats``) of ``light_transmittance`` and of
``with_face_texels`` (the texture's layout) for a smooth blob at 64³ (the viewport's light
volume, ``gpu_shaders.features.lights.INTERACTIVE_LIGHT_EDGE``) and 128³, under an oblique
sun and a point light outside the box. ``--against DIR``: the same measured, interleaved run by run, with
the ``core`` of another checkout of the repository (a baseline such as the main branch),
so that a change to the sweep is judged by a ratio measured side by side. Exit status 1
when a 128³ sun takes a second or more (an accidental per-voxel Python loop).

    .venv/bin/python bench/bench_light_volume.py [--quick] [--repeats N] [--against DIR]
                                                 [--out DIR]

numpy alone (no bpy). Writes ``light_volume.json`` and ``light_volume.md`` to ``--out``
(default out/bench).
"""

import argparse
import importlib
import json
import sys
import time
import types
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
LIMIT_S = 1.0          # a 128³ sun: ~0.04 s here; a per-voxel Python loop would take minutes


def load_core(name, root):
    """``core.light_volume``, ``core.scattering`` and ``core.volume`` of the checkout at
    ``root``, imported as package ``name`` (so that two checkouts live side by side)."""
    package = types.ModuleType(name)
    package.__path__ = [str(root)]
    sys.modules[name] = package
    return tuple(importlib.import_module(f"{name}.core.{module}")
                 for module in ("light_volume", "scattering", "volume"))


class BlobTF:
    """Extinction 4 x the field (a ramp from clear to dense)."""

    def extinction_at(self, s):
        return 4.0 * np.asarray(s, dtype=np.float64)


def blob(n):
    x = np.linspace(-1.0, 1.0, n)
    return np.exp(-4.0 * (x[:, None, None] ** 2 + x[None, :, None] ** 2
                          + x[None, None, :] ** 2))


def lights(scattering):
    return {"sun": scattering.Light("SUN", direction=(0.3, -0.5, -0.8)),
            "point": scattering.Light("POINT", position=(1.5, 1.0, 2.0))}


def cpu_seconds(function):
    start = time.process_time()
    function()
    return time.process_time() - start


def measure(cores, sizes, repeats):
    """{size: {light: {checkout: least seconds}}}, plus the face texels of the first."""
    results = {}
    for n in sizes:
        data = blob(n)
        results[n] = {}
        for kind in ("sun", "point"):
            best = {}
            runs = repeats if kind == "sun" or n <= 64 else max(1, repeats // 2)
            for run in range(runs):
                # each checkout first in turn (whichever runs second finds the memory the
                # first freed: measured up to 1.4x on a point light at 64³)
                tags = list(cores)[::1 if run % 2 == 0 else -1]
                for tag in tags:
                    light_volume, scattering, volume = cores[tag]
                    grid = volume.VolumeGrid(data, voxel_size=2.0 / n)
                    light = lights(scattering)[kind]
                    seconds = cpu_seconds(
                        lambda: light_volume.light_transmittance(grid, BlobTF(), light))
                    best[tag] = min(best.get(tag, np.inf), seconds)
            results[n][kind] = best
        light_volume, scattering, volume = cores["this"]
        grid = volume.VolumeGrid(data, voxel_size=2.0 / n)
        light = lights(scattering)["sun"]
        transmittance = light_volume.light_transmittance(grid, BlobTF(), light)
        entry = light_volume.entry_faces(grid, light)
        results[n]["face_texels"] = {"this": min(
            cpu_seconds(lambda: light_volume.with_face_texels(transmittance, entry))
            for _ in range(repeats))}
    return results


def write_markdown(report, path):
    against = report["against"]
    lines = ["# Light-transmittance volumes: what a sweep costs", "",
             f"`{report['command']}`; CPU (process) time, the least of {report['repeats']} "
             "runs, interleaved" + (f" with the checkout at `{against}`" if against else "")
             + ".", "", "| volume | light | this checkout (ms) |"
             + (" against (ms) | ratio |" if against else ""),
             "|---|---|---:|" + ("---:|---:|" if against else "")]
    for n, row in report["results"].items():
        for kind, best in row.items():
            line = f"| {n}³ | {kind.replace('_', ' ')} | {best['this'] * 1000:.1f} |"
            if against and "against" in best:
                line += (f" {best['against'] * 1000:.1f} | "
                         f"{best['this'] / best['against']:.2f} |")
            elif against:
                line += " – | – |"
            lines.append(line)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="64³ only, 3 repeats")
    parser.add_argument("--repeats", type=int, default=7, help="runs per figure (7)")
    parser.add_argument("--against", help="root of another checkout to compare with")
    parser.add_argument("--out", help="output folder (default out/bench)")
    args = parser.parse_args(argv)
    sizes = (64,) if args.quick else (64, 128)
    repeats = 3 if args.quick else args.repeats
    cores = {"this": load_core("piv_this", REPO_ROOT)}
    if args.against:
        cores["against"] = load_core("piv_against", Path(args.against).resolve())
    results = measure(cores, sizes, repeats)
    for n, row in results.items():
        for kind, best in row.items():
            text = ", ".join(f"{tag} {seconds * 1000:.1f} ms" for tag, seconds in best.items())
            ratio = (f" (ratio {best['this'] / best['against']:.2f})"
                     if "against" in best else "")
            print(f"{n}³ {kind}: {text}{ratio}", flush=True)
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    report = {"command": " ".join(["bench/bench_light_volume.py"] + (argv or sys.argv[1:])),
              "repeats": repeats, "against": args.against,
              "results": {str(n): row for n, row in results.items()}}
    (out / "light_volume.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    write_markdown(report, out / "light_volume.md")
    slow = 128 in results and results[128]["sun"]["this"] >= LIMIT_S
    if slow:
        print(f"a 128³ sun took {results[128]['sun']['this']:.2f} s (limit {LIMIT_S} s)")
    return 1 if slow else 0


if __name__ == "__main__":
    sys.exit(main())

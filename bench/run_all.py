# SPDX-License-Identifier: GPL-3.0-or-later
"""`make bench`: every benchmark of ``BENCHMARKS`` in its own process, then where the outputs
went. Each is skipped with ``--skip-<name>``.

    .venv/bin/python bench/run_all.py [--quick] [--out DIR] [--skip-tables] ...

Options are handed to each benchmark only where its ``--help`` lists them, so a script with
other options still runs with its defaults: ``--quick`` as ``--quick`` (or ``--repeats 1``),
the output folder as ``--out DIR`` (or ``--json DIR/<name>.json``). Exit status: non-zero
when a benchmark that ran failed.
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent


def accepted_options(script):
    """Options a benchmark script lists in its --help (empty when --help fails)."""
    try:
        text = subprocess.run([sys.executable, str(script), "--help"], cwd=REPO_ROOT,
                              capture_output=True, text=True, timeout=300).stdout
    except (OSError, subprocess.SubprocessError):
        return set()
    return {option for option in ("--quick", "--out", "--json", "--repeats") if option in text}


def run_benchmark(name, script, args, out):
    if not script.exists():
        print(f"[{name}] {script.relative_to(REPO_ROOT)} not found: skipped", flush=True)
        return None
    command = [sys.executable, str(script)]
    options = accepted_options(script)
    if args.quick and "--quick" in options:
        command.append("--quick")
    elif args.quick and "--repeats" in options:
        command += ["--repeats", "1"]
    elif args.quick:
        print(f"[{name}] has no --quick option: running its default", flush=True)
    if "--out" in options:
        command += ["--out", str(out)]
    elif "--out" not in options and "--json" in options:
        out.mkdir(parents=True, exist_ok=True)
        command += ["--json", str(out / f"{name}.json")]
    print(f"[{name}] {' '.join(command)}", flush=True)
    start = time.perf_counter()
    status = subprocess.run(command, cwd=REPO_ROOT).returncode
    elapsed = time.perf_counter() - start
    print(f"[{name}] exit {status} after {elapsed:.0f} s", flush=True)
    return status, elapsed


# (name, script, outputs it writes into --out, what it measures)
BENCHMARKS = (
    ("tables", "bench_tables.py", ("tables.json",), "pre-integration table bakes"),
    ("interactive", "bench_interactive.py", ("interactive.json", "interactive.md"),
     "what an artist meets at the defaults: Auto tables, edits, first frame, camera changes"),
    ("planning", "bench_planning.py", ("planning.json", "planning.md"),
     "Auto's plan + bake and F12 for the ramps that used to explode (knot budget)"),
    ("renderer", "bench_renderer.py", ("renderer.json", "renderer.md", "error_vs_time.png"),
     "frame time against error, every technique x classification x rate"),
    ("split", "bench_split.py", ("split.json", "split.md"),
     "the ray caster's midpoint split side by side"),
    ("media", "bench_media.py", ("media.json", "media.md"),
     "overlapping volumes and two-field fire: frame time against each alone"),
    ("lit", "bench_lit.py", ("lit.json", "lit.md", "lit_vs_cycles.png"),
     "lit smoke beside Cycles (single scattering, one sun), and what lighting costs"),
    ("light_volume", "bench_light_volume.py", ("light_volume.json", "light_volume.md"),
     "the light-transmittance sweep's CPU time (sun, point; 64^3 and 128^3)"),
    ("effects", "bench_effects.py", ("effects.json", "effects.md"),
     "procedural effects: a frame of each generator at 64^3 and 128^3"),
    ("flipbook", "bench_flipbook.py", ("flipbook.json", "flipbook.md", "six_way_relit.png"),
     "a 64-frame 8x8 flipbook of 128-px tiles with every pass, and the six-way maps relit"),
    ("isosurfaces", "bench_isosurfaces.py", ("isosurfaces.json", "isosurfaces.md"),
     "frame time against the number of isosurfaces"),
    ("memory", "bench_memory.py", ("memory.json",),
     "peak memory, add_volume and the first shaded frame at 512^3"),
    ("peers", "bench_peers.py", ("peers.json", "peers.md", "peers_error_vs_time.png"),
     "beside Cycles and EEVEE (~13 min full, ~2 min quick on the 2-core machine)"),
    ("fire", "bench_fire.py", ("fire_vs_cycles.json", "fire_vs_cycles.md",
                               "fire_vs_cycles.png"),
     "the real Mantaflow fire at its defaults beside Cycles' Principled Volume"),
)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke runs")
    parser.add_argument("--out", help="output folder handed to each benchmark")
    for name, _script, _outputs, about in BENCHMARKS:
        parser.add_argument(f"--skip-{name}", action="store_true", help=f"skip {about}")
    args = parser.parse_args(argv)

    out = Path(args.out).resolve() if args.out else REPO_ROOT / "out" / "bench"
    if args.quick and not args.out:
        out = out / "quick"  # smoke runs never overwrite the full run's outputs
    results = {}
    for name, script, _outputs, _about in BENCHMARKS:
        if not getattr(args, f"skip_{name}"):
            results[name] = run_benchmark(name, HERE / script, args, out)

    print("\nbenchmarks:")
    failed = False
    for name, script, outputs, _about in BENCHMARKS:
        if name not in results:
            continue
        result = results[name]
        if result is None:
            print(f"  {name:<12} skipped (script not present)")
            continue
        status, elapsed = result
        failed |= status != 0
        print(f"  {name:<12} {'ok' if status == 0 else f'FAILED (exit {status})'} "
              f"in {elapsed:.0f} s")
        for file_name in outputs:
            path = out / file_name
            print(f"    {path}{'' if path.exists() else '  (missing)'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

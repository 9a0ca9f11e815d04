"""`make bench`: the table benchmark (bench/bench_tables.py, when present), the renderer
benchmark (bench/bench_renderer.py), the isosurface-count benchmark
(bench/bench_isosurfaces.py) and the memory benchmark (bench/bench_memory.py: peak memory,
``api.add_volume`` and first shaded frame at 512³, 256³ with ``--quick``; it fails when the
peak exceeds its budget), each in its own process, then where the outputs went.

    .venv/bin/python bench/run_all.py [--quick] [--out DIR] [--skip-tables] [--skip-renderer]
                                      [--skip-isosurfaces] [--skip-memory]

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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke runs")
    parser.add_argument("--out", help="output folder handed to each benchmark")
    parser.add_argument("--skip-tables", action="store_true")
    parser.add_argument("--skip-renderer", action="store_true")
    parser.add_argument("--skip-isosurfaces", action="store_true")
    parser.add_argument("--skip-memory", action="store_true")
    args = parser.parse_args(argv)

    out = Path(args.out).resolve() if args.out else REPO_ROOT / "out" / "bench"
    if args.quick and not args.out:
        out = out / "quick"  # smoke runs never overwrite the full run's outputs
    results = {}
    if not args.skip_tables:
        results["tables"] = run_benchmark("tables", HERE / "bench_tables.py", args, out)
    if not args.skip_renderer:
        results["renderer"] = run_benchmark("renderer", HERE / "bench_renderer.py", args, out)
    if not args.skip_isosurfaces:
        results["isosurfaces"] = run_benchmark("isosurfaces", HERE / "bench_isosurfaces.py",
                                               args, out)
    if not args.skip_memory:
        results["memory"] = run_benchmark("memory", HERE / "bench_memory.py", args, out)

    out_renderer = out
    print("\nbenchmarks:")
    failed = False
    for name, result in results.items():
        if result is None:
            print(f"  {name:<9} skipped (script not present)")
            continue
        status, elapsed = result
        failed |= status != 0
        print(f"  {name:<9} {'ok' if status == 0 else f'FAILED (exit {status})'} "
              f"in {elapsed:.0f} s")
    if results.get("renderer"):
        for file_name in ("renderer.json", "renderer.md", "error_vs_time.png"):
            path = out_renderer / file_name
            print(f"  {path}{'' if path.exists() else '  (missing)'}")
    if results.get("isosurfaces"):
        for file_name in ("isosurfaces.json", "isosurfaces.md"):
            path = out / file_name
            print(f"  {path}{'' if path.exists() else '  (missing)'}")
    if results.get("memory"):
        path = out / "memory.json"
        print(f"  {path}{'' if path.exists() else '  (missing)'}")
    if results.get("tables"):
        tables_json = out / "tables.json"
        print(f"  {tables_json}" if tables_json.exists()
              else "  table benchmark: printed above (it wrote no JSON here)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

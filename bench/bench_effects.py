# SPDX-License-Identifier: GPL-3.0-or-later
"""Procedural effects: how long a frame of each generator takes (docs/design.md §11, issue
14's targets on this 2-core machine: a 64³ frame within 0.3 s, a 128³ one within 2 s).

``core.effects.generate`` for every generator at 64³ and 128³ (looping every 2 s where it
can loop, as the factory presets do), the grids alone and with the ``velocity`` grid, the
median of ``--repeats`` runs after one warm-up (numpy only, no Blender needed): wall-clock
time and this process's CPU time, on one core: numpy's BLAS is held to one thread (unless
``OPENBLAS_NUM_THREADS`` says otherwise), as the generators' matrix products are small and a
threaded BLAS on a shared machine spins (a 160³ fBm measured 95 ms on one thread, 0.4–5 s
on two beside other jobs); the CPU time is what a frame costs with a core to itself. Writes ``effects.json`` and ``effects.md`` into ``--out``
(default ``out/bench``); ``--quick``: 32³ and 64³, 1 repeat.
"""

import argparse
import json
import os
import statistics
import sys
import time
import types
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")     # before numpy loads (see above)

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
TARGETS_S = {64: 0.3, 128: 2.0}


def _core():
    """core.effects as part of the package (the repository root is the package)."""
    if "preintegrated_volumes" not in sys.modules:
        package = types.ModuleType("preintegrated_volumes")
        package.__path__ = [str(REPO_ROOT)]
        sys.modules["preintegrated_volumes"] = package
    from preintegrated_volumes.core import effects
    return effects


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    sizes = (32, 64) if args.quick else (64, 128)
    repeats = 1 if args.quick else args.repeats
    effects = _core()
    rows = []
    for name in effects.GENERATORS:
        loop = None if name in effects.ONE_SHOT else 2.0
        for n in sizes:
            for velocity in (False, True):
                effects.generate(name, n, 0.05, 0, None, loop, velocity)
                walls, cpus = [], []
                for k in range(repeats):
                    start, cpu = time.perf_counter(), time.process_time()
                    effects.generate(name, n, 0.1 * (k + 1) + 0.33, 0, None, loop, velocity)
                    walls.append(time.perf_counter() - start)
                    cpus.append(time.process_time() - cpu)
                seconds, cpu = statistics.median(walls), statistics.median(cpus)
                target = TARGETS_S.get(n)
                rows.append({"generator": name, "voxels": n, "velocity": velocity,
                             "seconds": seconds, "cpu_seconds": cpu, "target_s": target,
                             "within": None if target is None else cpu <= target})
                print(f"  {name:<13} {n:>4}³{' +velocity' if velocity else '          '} "
                      f"{seconds * 1000:8.1f} ms wall {cpu * 1000:8.1f} ms CPU"
                      + (f"  (target {target:g} s)" if target else ""), flush=True)
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "effects.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")
    lines = ["# Procedural effects: time per frame", "",
             f"`{Path(sys.executable).name} {' '.join(sys.argv)}`; median of {repeats} "
             "after a warm-up; numpy on this machine; the target is checked on CPU time.", "",
             "| generator | voxels | velocity | wall ms | CPU ms | target |",
             "|---|---:|---|---:|---:|---|"]
    lines += [f"| {r['generator']} | {r['voxels']}³ | {'yes' if r['velocity'] else 'no'} | "
              f"{r['seconds'] * 1000:.1f} | {r['cpu_seconds'] * 1000:.1f} | "
              + ("–" if r["target_s"] is None else
                 f"{r['target_s']:g} s {'met' if r['within'] else 'MISSED'}") + " |"
              for r in rows]
    (out / "effects.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {out / 'effects.json'}\nwrote {out / 'effects.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

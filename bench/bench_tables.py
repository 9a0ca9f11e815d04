# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the pre-integration tables (``make bench``; not a pass/fail test).

Prints median wall times of several repeats beside the paper's figures for a 256^2 table
(Engel/Kraus/Ertl 2001, 650 MHz Athlon: 20 s with self-attenuation, 0.3 s with integral
functions) and the issue's targets.  ``--json PATH`` also writes the numbers.

    .venv/bin/python bench/bench_tables.py [--repeats 7] [--json out/bench_tables.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

# run from anywhere: the repository root (parent of bench/) holds the ``core`` package
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.isotable import build_iso_table  # noqa: E402
from core.preintegration import affected_blocks, build_table, update_table  # noqa: E402
from core.colorramp import blender_ramp_evaluate  # noqa: E402
from core.transfer import TransferFunction  # noqa: E402

PAPER = {"exact": 20.0, "integral": 0.3}  # seconds for 256^2 (paper §3.5 / §6)
# tools/demo.py FIRE_RAMP (that module needs bpy)
FIRE_RAMP = ([0.0, 0.2, 0.34, 0.36, 0.38, 0.5, 0.6, 0.62, 0.64, 0.8, 1.0],
             [(0.0, 0.0, 0.0, 0.0), (0.02, 0.02, 0.03, 0.03), (0.3, 0.02, 0.0, 0.05),
              (1.0, 0.25, 0.02, 0.9), (0.3, 0.02, 0.0, 0.05), (0.5, 0.05, 0.01, 0.1),
              (1.0, 0.4, 0.05, 0.2), (1.0, 0.8, 0.2, 1.0), (1.0, 0.5, 0.05, 0.25),
              (1.0, 0.85, 0.4, 0.6), (1.0, 1.0, 0.9, 1.0)])


def ramp(stops, interpolation="LINEAR", seed=0):
    rng = np.random.default_rng(seed)
    return TransferFunction.from_ramp(np.sort(rng.random(stops)), rng.random((stops, 4)),
                                      interpolation, extinction=5.0)


def median_time(fn, repeats, setup=None):
    times = []
    fn() if setup is None else (setup(), fn())  # warm-up
    for _ in range(repeats):
        if setup is not None:
            setup()
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", type=Path, default=None, help="also write results here")
    args = parser.parse_args(argv)
    rep = max(1, args.repeats)

    results = []

    def record(name, seconds, target=None, paper=None, note=""):
        med, best = seconds
        results.append({"name": name, "median_s": med, "min_s": best, "target_s": target,
                        "paper_s": paper, "note": note})
        tgt = f"target <= {target * 1e3:.0f} ms" if target else ""
        pap = f"paper {paper:g} s (x{paper / med:,.0f})" if paper else ""
        print(f"{name:<44} {med * 1e3:9.2f} ms  (min {best * 1e3:8.2f})  {tgt:<18} {pap}"
              f"{'  ' + note if note else ''}")

    print(f"Pre-integration table benchmark: median of {rep} runs, python "
          f"{platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs")
    tf8, tf24 = ramp(8), ramp(24, seed=1)
    record("exact    256^2, 8 stops", median_time(lambda: build_table(tf8, 1.0, 256), rep),
           0.100, PAPER["exact"])
    record("exact    256^2, 24 stops", median_time(lambda: build_table(tf24, 1.0, 256), rep),
           0.300, PAPER["exact"])
    record("exact   1024^2, 8 stops", median_time(lambda: build_table(tf8, 1.0, 1024),
                                                  max(1, rep // 2)))
    ease = ramp(8, "EASE", seed=2)
    record(f"exact    256^2, 8 stops EASE ({ease.knots.size} knots)",
           median_time(lambda: build_table(ease, 1.0, 256), max(1, rep // 2)))
    record("integral 256^2, 8 stops",
           median_time(lambda: build_table(tf8, 1.0, 256, "integral"), rep),
           0.010, PAPER["integral"])
    record("integral 256^2, 24 stops",
           median_time(lambda: build_table(tf24, 1.0, 256, "integral"), rep), 0.010)
    record("integral 1024^2, 8 stops",
           median_time(lambda: build_table(tf8, 1.0, 1024, "integral"), max(1, rep // 2)))
    record("from_ramp 8 stops EASE (sampling)",
           median_time(lambda: ramp(8, "EASE", seed=2), rep))

    # The demo's fire ramp in RGB and HSV colour mode (NEAR hue), extinction 6 as in the demo.
    # "1025 samples" is the former HSV conversion (ColorRamp.evaluate sampled uniformly).
    fire_rgb = TransferFunction.from_ramp(*FIRE_RAMP, extinction=6.0)
    fire_hsv = TransferFunction.from_ramp(*FIRE_RAMP, extinction=6.0, color_mode="HSV")
    s = np.linspace(0.0, 1.0, 1025)
    fire_dense = TransferFunction.from_knots(
        s, blender_ramp_evaluate(*FIRE_RAMP, "LINEAR", s, "HSV"), extinction=6.0)
    for label, tf, reps in (("RGB", fire_rgb, rep), ("HSV", fire_hsv, rep),
                            ("HSV former", fire_dense, max(1, rep // 3))):
        record(f"exact    256^2, fire {label} ({tf.knots.size} knots)",
               median_time(lambda t=tf: build_table(t, 1.0, 256), reps))
    record("from_ramp fire HSV (sampling)",
           median_time(lambda: TransferFunction.from_ramp(*FIRE_RAMP, extinction=6.0,
                                                          color_mode="HSV"), rep))

    # local update after editing one stop whose neighbours bracket a 10% range
    for lo, hi in ((0.9, 1.0), (0.45, 0.55)):
        rng = np.random.default_rng(3)
        others = rng.random(5)
        others = others[(others < lo) | (others > hi)]
        pos = np.sort(np.concatenate([others, [lo, 0.5 * (lo + hi), hi]]))
        rgba = rng.random((pos.size, 4))
        tf_a = TransferFunction.from_ramp(pos, rgba, extinction=5.0)
        rgba_b = rgba.copy()
        rgba_b[np.argmin(np.abs(pos - 0.5 * (lo + hi)))] = 0.3
        tf_b = TransferFunction.from_ramp(pos, rgba_b, extinction=5.0)
        rng_lo, rng_hi = tf_a.changed_range(tf_b)
        frac = sum((r.stop - r.start) * (c.stop - c.start)
                   for r, c in affected_blocks(256, rng_lo, rng_hi)) / 256 ** 2
        for method, target in (("exact", None), ("integral", None)):
            table = build_table(tf_a, 1.0, 256, method)
            record(f"{method} update [{rng_lo:.2f}, {rng_hi:.2f}] 256^2",
                   median_time(lambda t=table, b=tf_b, a=rng_lo, z=rng_hi, m=method:
                               update_table(t, b, 1.0, a, z, m), rep),
                   target, note=f"{frac:.0%} of entries recomputed")
    for k in (1, 32):
        rng = np.random.default_rng(k)
        iso, col, op = rng.random(k), rng.random((k, 3)), rng.random(k)
        record(f"iso table 256^2, {k} isovalue{'s' if k > 1 else ''}",
               median_time(lambda: build_iso_table(iso, col, op, 256), rep))

    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"repeats": rep, "numpy": np.__version__,
                                         "cpus": os.cpu_count(), "results": results},
                                        indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

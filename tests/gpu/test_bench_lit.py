# SPDX-License-Identifier: GPL-3.0-or-later
"""bench/bench_lit.py at its quick size: the add-on's lit smoke matches the shadow-ray
reference, Cycles (8 samples, direct light only) agrees with both to its noise, and the
cost figures are there (timings are reported, never asserted)."""

import sys
import tempfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.gpu

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))


@pytest.mark.slow
def test_lit_bench_agrees_with_cycles_and_the_reference(addon):
    import bench_lit
    args = bench_lit.parse_args(["--quick"])
    with tempfile.TemporaryDirectory() as folder:
        peer = bench_lit.measure_peers(args, folder, Path(folder), lambda _m: None)
        assert (Path(folder) / "lit_vs_cycles.png").exists()
    errors = peer["errors"]
    assert errors["piv_vs_reference"]["rmse"] < 2e-3          # measured 1.8e-4
    assert errors["cycles_vs_reference"]["rmse"] < 1e-2       # measured 2.9e-3 (8 samples)
    assert errors["piv_vs_cycles"]["rmse"] < 1e-2
    ratio = errors["piv_vs_cycles"]["mean_rgb_ratio"]
    assert 0.9 < ratio < 1.1                                  # the same brightness

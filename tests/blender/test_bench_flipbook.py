# SPDX-License-Identifier: GPL-3.0-or-later
"""bench/bench_flipbook.py at its quick size: a whole flipbook with every pass is written and
timed, and the six-way relit figure is made with the model's errors (timings are reported,
never asserted)."""

import json
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.gpu

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))


@pytest.mark.slow
def test_flipbook_bench_writes_its_report_and_figure(tmp_path):
    import bench_flipbook
    assert bench_flipbook.main(["--quick", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "flipbook.json").read_text())
    cost = report["cost"]
    assert cost["renders"] == cost["frames"] * 9 and cost["wall_s"] > 0
    assert cost["layout"] == [4, 4] and cost["passes"] == list(bench_flipbook.PASSES)
    assert (tmp_path / "six_way_relit.png").exists() and (tmp_path / "flipbook.md").exists()
    assert all(row["relative_rmse"] < 0.12 for row in report["relit"])

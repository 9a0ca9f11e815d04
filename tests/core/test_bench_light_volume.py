# SPDX-License-Identifier: GPL-3.0-or-later
"""bench/bench_light_volume.py at its quick size runs, compares two checkouts side by side
and writes its report (the figures themselves belong to make bench)."""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_light_volume_bench_runs_and_writes_its_report(tmp_path):
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import bench_light_volume
    finally:
        sys.path.remove(str(ROOT / "bench"))
    status = bench_light_volume.main(["--quick", "--against", str(ROOT), "--out", str(tmp_path)])
    report = json.loads((tmp_path / "light_volume.json").read_text())
    assert status == 0
    assert set(report["results"]["64"]) == {"sun", "point", "face_texels"}
    assert set(report["results"]["64"]["sun"]) == {"this", "against"}
    assert "| 64³ | sun |" in (tmp_path / "light_volume.md").read_text()

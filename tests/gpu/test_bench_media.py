# SPDX-License-Identifier: GPL-3.0-or-later
"""bench/bench_media.py at a tiny size: every case renders without a whole-object fallback
and matches the multi-media CPU reference, and a fire as one volume with an Emission Field
draws the same picture as its two grids as two overlapping volumes (the same media)."""

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.gpu

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))


@pytest.mark.slow
def test_media_bench_cases_match_the_reference(addon):
    import bench_media
    import render_helpers as rh
    args = bench_media.parse_args(["--size", "16", "--resolution", "32", "--rounds", "1",
                                   "--error-resolution", "32"])
    objects = bench_media.build_scene(args.size)
    rh.place_camera(bench_media.EYE, lens=bench_media.LENS)
    rows, ratios = bench_media.measure(objects, "RAYCAST", args, lambda _m: None)
    assert len(rows) == len(bench_media.CASES)
    for row in rows:       # measured <= 3.2e-4 (the ball in fog)
        assert row["rmse"] < 2e-3, row
    # measured 3.2e-5: the same media, cut at the same planes
    assert ratios["RMSE two-field vs two volumes"] < 5e-4
    assert all(value > 0 for value in ratios.values())

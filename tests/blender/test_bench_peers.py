# SPDX-License-Identifier: GPL-3.0-or-later
"""The peer benchmark's plumbing (bench/bench_peers.py), not its timings: the scene builder,
one Cycles render read back as linear float, and the error against the CPU reference.

If a unit, colour-management, filter or boundary setting went wrong, Cycles would not
agree with the add-on's reference. Measured at 16x16 (biased ray marching, 4 steps per
voxel, 64 samples; about 1.5 s): RMSE 9.9e-4 and ΔE00 mean 0.10 against the reference,
mean RGB within 0.1 %; the tolerances are five times that. A Box pixel filter (whole-pixel
average) gives RMSE 0.02, the plain material on the unpadded grid 0.10 (Cycles fades the
field to 0 at the box faces), a wrong extinction unit more."""

import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import bench_peers as bp  # noqa: E402
import bench_renderer as br  # noqa: E402

RES = 16


def test_pareto_front_keeps_only_non_dominated_points():
    points = [(1.0, 0.5), (2.0, 0.1), (2.0, 0.2), (3.0, 0.1), (0.5, 0.9), (4.0, 0.01)]
    assert bp.pareto_front(points) == [0, 1, 4, 5]
    assert bp.pareto_front([(1.0, 1.0), (1.0, 1.0)]) == [0, 1]   # ties dominate neither


def test_annotate_ratios_against_cycles_one_sample():
    rows = [{"group": "cycles_r1", "settings": {"samples": 1}, "status": "ok",
             "frame_s": 2.0, "rmse": 0.1},
            {"group": "piv", "status": "ok", "frame_s": 0.5, "rmse": 0.01},
            {"group": "eevee_default", "status": "failed"}]
    bp.annotate({"scenes": {"s": {"rows": rows}}})
    assert rows[1]["time_vs_cycles_1spp"] == pytest.approx(0.25)
    assert rows[1]["rmse_vs_cycles_1spp"] == pytest.approx(0.1)
    assert rows[1]["pareto"] and not rows[0]["pareto"] and "pareto" not in rows[2]


def test_cycles_render_of_the_scene_agrees_with_the_reference(addon):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.renderer.engine import LastRender

    setup = bp.Scene("harmonic16")
    try:
        assert setup.plain_material.node_tree.nodes.get("PIV Ramp") is not None
        assert setup.peer is not setup.obj and setup.peer.data.piv.enabled is False
        rh.render(RES, RES)
        reference, _convergence, _model = br.reference_images(
            setup.obj, LastRender.camera, 1.0 / 256.0, with_model=False)
        scene = bpy.context.scene
        settings = bp.cycles_settings(samples=64, biased=True, step_rate=0.25)
        with tempfile.TemporaryDirectory() as folder:
            setup.show("PEER")
            bp.apply_settings(scene, "CYCLES", settings)
            pixels, seconds = bp.render_frame(scene, RES, folder)
            assert pixels.shape == (RES, RES, 4) and pixels.dtype == np.float32
            errors = bp.image_errors(pixels, reference)
            assert errors["rmse"] < 5e-3, errors
            assert errors["ciede2000_mean"] < 0.5, errors
            assert abs(errors["mean_rgb_ratio"] - 1.0) < 0.01, errors
            assert metrics.max_abs(pixels, reference, "alpha") < 0.05
            setup.show("PLAIN")      # the matching material as created: Cycles' boundary
            plain, _seconds = bp.render_frame(scene, RES, folder)
            assert metrics.rmse(plain, reference) > 10 * errors["rmse"]
    finally:
        setup.remove()
    assert not any(o.name.startswith(("PIV harmonic16", "Peer harmonic16"))
                   for o in bpy.data.objects)

# SPDX-License-Identifier: GPL-3.0-or-later
"""The fire benchmark (bench/bench_fire.py) and the default it checks: a fire's Emission
Field emits what Cycles' Principled Volume emits on a Mantaflow domain.

- The default emission ramp is Blender's fire: ``blackbody_emission(flame_kelvin(flame))``
  (Stefan–Boltzmann × the Blackbody colour, T = 1000 K × (ignition + flame·(max − ignition))
  above flame 0.01), within 1.5e-3 of its peak between the ramp's stops (16 stops: 1e-3
  measured), for the volume's emission range and its domain's flame temperatures.
- ``blackbody_emission`` is what Cycles renders: Principled Volume (Density 0, Blackbody
  Intensity 1, Temperature T) on unit-thick boxes, one pixel each, against it, 800–12000 K.
  Measured (Blender 5.2.3): within 4.2e-4 of the pixel's brightest channel from 1900 K,
  1.4e-3 at 800 K (the Blackbody fit), tolerance 3e-3; Principled Volume leaves negative
  channels unclamped (blue below ~1900 K), the ramp clamps them.
- The benchmark's core on frame 16 at 24² (Cycles 16 samples at half-voxel steps):
  RMSE against Cycles 1.50e-2 measured (1.41e-2 before the domain kept a voxel of
  background around its grids, 5e-2 with the old 1000–2500 K ramp), bound 3e-2; the Cycles
  twin (padded by that voxel) sits on the domain's cells (placement RMSE 2e-7, bound
  1e-5); Cycles'
  model (the add-on's media, pre-classified, on padded grids: 5.7e-3, Cycles' noise at 16
  samples) is closer to Cycles than the add-on is. About 1 s.
"""

import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import bench_fire as bf  # noqa: E402

RES = 24


def _flame_volume(addon, value_min, value_max):
    import bpy
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.grid_choice import quiet
    obj = api.add_volume(np.zeros((4, 4, 4), np.float32), name="Flame ramp")
    piv = obj.data.piv
    piv.emission_value_min, piv.emission_value_max = value_min, value_max
    with quiet():        # no file to read the range from: keep the one set above
        piv.emission_grid = "flame"
    bpy.context.view_layer.update()
    return obj


@pytest.mark.parametrize("value_range", [(0.0, 1.0), (0.0, 0.9526), (0.3, 0.8)])
def test_default_emission_ramp_is_principled_volumes_fire(addon, value_range):
    from preintegrated_volumes.blender.ramp import (FLAME_THRESHOLD, blackbody_emission,
                                                    emission_ramp, emission_transfer_function,
                                                    flame_kelvin)
    lo, hi = value_range
    obj = _flame_volume(addon, lo, hi)
    ramp = emission_ramp(obj.data)
    assert ramp is not None and len(ramp.elements) <= 32
    s = np.linspace(0.0, 1.0, 2001)
    flame = lo + s * (hi - lo)
    expected = blackbody_emission(flame_kelvin(flame))
    peak = float(expected.max())
    # away from the jump at the threshold (a rise 1e-5 of the ramp wide)
    steady = np.abs(flame - FLAME_THRESHOLD) > 2e-5 * (hi - lo)
    evaluated = np.array([ramp.evaluate(float(x))[:3] for x in s])
    assert np.abs(evaluated - expected)[steady].max() < 1.5e-3 * peak
    assert np.all(evaluated[flame < FLAME_THRESHOLD - 1e-4] == 0.0)
    # what the renderer draws: strength 1 = Blackbody Intensity 1, a pure emitter
    tf = emission_transfer_function(obj.data)
    rgba = tf.classify(s)
    assert np.all(rgba[:, 3] == 0.0)
    assert np.abs(rgba[:, :3] - expected)[steady].max() < 1.5e-3 * peak
    if hi == 1.0:
        assert evaluated[-1] == pytest.approx(blackbody_emission(3000.0), rel=1e-5)


def test_fire_domain_ramp_follows_the_domains_flame_temperatures(addon):
    """Use Pre-Integrated Display on a fire domain: the ramp is built for the range it read
    and the domain's own flame temperatures."""
    import bpy
    from preintegrated_volumes.blender.ramp import blackbody_emission, emission_ramp
    with tempfile.TemporaryDirectory() as folder:
        import shutil
        shutil.copytree(bf.CACHE, Path(folder) / "cache")
        domain = bf.fire_domain(Path(folder) / "cache", flame_ignition=1.2,
                                flame_max_temp=2.5)
        bpy.context.view_layer.objects.active = domain
        assert bpy.ops.piv.volume_enable() == {"FINISHED"}
        piv = domain.data.piv
        assert piv.emission_grid == "flame" and piv.emission_strength == 1.0
        hi = piv.emission_value_max
        last = emission_ramp(domain.data).elements[-1]
        assert last.position == pytest.approx(1.0)
        kelvin = 1000.0 * (1.2 + hi * (2.5 - 1.2))
        assert last.color[:3] == pytest.approx(tuple(blackbody_emission(kelvin)), rel=1e-5)


KELVIN = (800.0, 1000.0, 1500.0, 1900.0, 2000.0, 2500.0, 3000.0, 4000.0, 6000.0, 12000.0)


def test_blackbody_emission_is_what_cycles_principled_volume_emits(addon):
    """Unit-thick boxes of Principled Volume (no density, Blackbody Intensity 1, a fixed
    Temperature), one per pixel, seen orthographically: each pixel is the emission per
    Blender unit. Principled Volume does not clamp the Blackbody colour (the Blackbody node
    does), so below about 1900 K its blue (and below 960 K its green) is negative: -0.0059
    at 1500 K beside red 0.298. A ColorRamp holds no negative colour, so the default ramp
    clamps there; the unclamped value is what Cycles renders."""
    import bpy
    import bench_peers as bp
    from preintegrated_volumes.blender.ramp import BLACKBODY_SIGMA, blackbody_emission
    from preintegrated_volumes.core.blackbody import blackbody_rgb
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    columns = 4
    rows = max(4, math.ceil(len(KELVIN) / columns))
    for index, kelvin in enumerate(KELVIN):
        column, row = index % columns, index // columns
        bpy.ops.mesh.primitive_cube_add(size=1.0, location=(column - (columns - 1) / 2,
                                                            row - (rows - 1) / 2, 0.0))
        cube = bpy.context.object
        cube.scale = (0.9, 0.9, 1.0)          # 1 unit along the view
        material = bpy.data.materials.new(f"fire {kelvin:g}")
        material.use_nodes = True
        nodes = material.node_tree.nodes
        nodes.clear()
        node = nodes.new("ShaderNodeVolumePrincipled")
        node.inputs["Density"].default_value = 0.0
        node.inputs["Blackbody Intensity"].default_value = 1.0
        node.inputs["Temperature"].default_value = kelvin
        node.inputs["Temperature Attribute"].default_value = ""
        output = nodes.new("ShaderNodeOutputMaterial")
        material.node_tree.links.new(node.outputs["Volume"], output.inputs["Volume"])
        cube.data.materials.append(material)
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    camera.data.type, camera.data.ortho_scale = "ORTHO", float(columns)
    camera.location = (0.0, 0.0, 5.0)
    scene.collection.objects.link(camera)
    scene.camera = camera
    bp.apply_settings(scene, "CYCLES", bp.cycles_settings(4, True, 0.25))
    with tempfile.TemporaryDirectory() as folder:
        pixels, _seconds = bp.render_frame(scene, columns, folder)
    assert pixels.shape[:2] == (rows, columns)
    for index, kelvin in enumerate(KELVIN):
        column, row = index % columns, index // columns
        found = pixels[row, column, :3]
        unclamped = BLACKBODY_SIGMA * kelvin ** 4 * blackbody_rgb(kelvin)
        assert found == pytest.approx(tuple(unclamped), abs=3e-3 * unclamped.max()), kelvin
        assert blackbody_emission(kelvin) == pytest.approx(np.maximum(unclamped, 0.0))


def test_bench_fire_core_on_one_frame(addon, tmp_path):
    args = bf.parse_args(["--frames", "16", "--resolution", str(RES), "--samples", "16",
                          "--step-rate", "0.5", "--repeats", "1", "--out", str(tmp_path)])
    report, images = bf.measure(args, log=lambda _message: None)
    [row] = report["frames"]
    assert row["status"] == "ok", row.get("traceback")
    paths = bf.write_outputs(report, images, tmp_path)
    for name in ("fire_vs_cycles.png", "fire_frame_0016.png", "fire_vs_cycles.md",
                 "fire_vs_cycles.json"):
        assert (tmp_path / name).is_file() and (tmp_path / name) in paths
    assert images[16]["piv"].shape == images[16]["cycles"].shape == (RES, RES, 4)
    assert report["defaults"]["emission_grid"] == "flame"
    rmse = row["vs_cycles_rmse"]
    assert math.isfinite(rmse) and 0.0 < rmse < 3e-2, row
    assert row["placement_rmse"] < 1e-5, row
    assert row["cycles_model_vs_cycles_rmse"] < rmse, row
    assert 0.8 < row["vs_cycles_mean_rgb_ratio"] < 1.25, row
    assert "What differs and why" in (tmp_path / "fire_vs_cycles.md").read_text()

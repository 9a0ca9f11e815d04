# SPDX-License-Identifier: GPL-3.0-or-later
"""Lit media beside Cycles, and what lighting costs (docs/design.md §10, issue 13).

*Peer check*: the same smoke grid (a smooth ``--size``³ field in a 2-unit box; the ramp's
alpha = the field, extinction ``EXTINCTION`` per Blender unit), albedo 0.8 grey,
Henyey–Greenstein g = 0.3, one sun (strength 3, tilted), black world, rendered

- by the add-on (*Scatter Light*, albedo colour, no world light; ray caster at the
  defaults, 1 sample per voxel);
- by Cycles on the CPU with a Volume Scatter (colour 0.8, density, anisotropy g) plus a
  Volume Absorption (colour 0.8: absorption density x (1 - 0.8)) on the same ``density``
  grid, so extinction and albedo are the add-on's; direct light only (no bounces: single
  scattering), ``--samples`` per pixel, volume step rate 0.25;
- by the CPU reference (``render_media`` with shadow rays; view steps of 1/8 voxel, shadow
  steps of 1/4).

RMSE (premultiplied linear RGB) and CIEDE2000 of each against the reference and of the
add-on against Cycles; frame times (the add-on's median of 3 frames after a warm-up that
builds the light-transmittance volume; Cycles one render). ``lit_vs_cycles.png``: add-on |
Cycles | reference | |add-on - Cycles| x 10.

*Cost* at ``--cost-size``³, 384² frames: the light-transmittance volume's build time, the
emission-absorption frame, the lit frame (one sun) and their ratio, and the
emission-absorption frame again after lighting was switched off.

Run ``.venv/bin/python bench/bench_lit.py`` (``--quick``: 24³, 32² pixels, 8 samples, cost
at 48³). Writes ``lit.json``, ``lit.md`` and ``lit_vs_cycles.png`` into ``--out``
(default ``out/bench``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(HERE))

import bench_renderer as br  # noqa: E402
import bench_peers as peers  # noqa: E402  (Cycles settings, render and read-back)

EXTINCTION = 8.0
ALBEDO = (0.8, 0.8, 0.8)
ANISOTROPY = 0.3
SUN_STRENGTH = 3.0
SUN_ROTATION = (0.6, 0.35, 0.4)
EYE, LENS = (2.6, -3.0, 1.4), 50.0


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=48, help="smoke voxels per edge (48)")
    parser.add_argument("--resolution", type=int, default=96, help="frame edge (96)")
    parser.add_argument("--samples", type=int, default=128, help="Cycles samples (128)")
    parser.add_argument("--cost-size", type=int, default=128,
                        help="voxels per edge of the cost measurement (128)")
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    parser.add_argument("--out", help="output folder (default out/bench)")
    args = parser.parse_args(argv)
    if args.quick:
        args.size, args.resolution, args.samples, args.cost_size = 24, 32, 8, 48
    return args


def smoke_field(n, seed=3):
    """A smooth, lumpy smoke field in [0, 1] that is 0 at the box faces."""
    rng = np.random.default_rng(seed)
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    field = np.zeros((n, n, n))
    for _ in range(7):
        centre = rng.uniform(-0.2, 0.2, 3)
        width = rng.uniform(0.08, 0.16)
        field += rng.uniform(0.4, 1.0) * np.exp(
            -((X - centre[0]) ** 2 + (Y - centre[1]) ** 2 + (Z - centre[2]) ** 2)
            / (2 * width ** 2))
    field *= np.clip(1.0 - (np.maximum.reduce([abs(X), abs(Y), abs(Z)]) / 0.5) ** 8, 0, 1)
    return (field / field.max()).astype(np.float32)


def build_smoke(n, name="Smoke"):
    from preintegrated_volumes import api
    obj = api.add_volume(smoke_field(n), name=name, voxel_size=2.0 / n)
    api.set_ramp(obj, [0.0, 1.0], [(1.0, 1.0, 1.0, 0.0), (1.0, 1.0, 1.0, 1.0)],
                 extinction=EXTINCTION)
    api.set_scattering(obj, albedo=ALBEDO, anisotropy=ANISOTROPY, world_light=False)
    obj.data.render.precision = "FULL"
    obj.data.render.clipping = 0.0
    return obj


def add_sun():
    import bpy
    light = bpy.data.lights.new("Sun", "SUN")
    light.energy = SUN_STRENGTH
    sun = bpy.data.objects.new("Sun", light)
    bpy.context.collection.objects.link(sun)
    sun.rotation_euler = SUN_ROTATION
    bpy.context.view_layer.update()
    return sun


def cycles_material(obj):
    """Volume Scatter + Volume Absorption on the ``density`` grid: extinction = EXTINCTION x
    density, albedo ALBEDO, anisotropy ANISOTROPY."""
    import bpy
    material = bpy.data.materials.new("Lit smoke (Cycles)")
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    output = nodes.new("ShaderNodeOutputMaterial")
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = "density"
    density = nodes.new("ShaderNodeMath")
    density.operation = "MULTIPLY"
    density.inputs[1].default_value = EXTINCTION
    links.new(attribute.outputs["Fac"], density.inputs[0])
    scatter = nodes.new("ShaderNodeVolumeScatter")
    scatter.inputs["Color"].default_value = (*ALBEDO, 1.0)
    scatter.inputs["Anisotropy"].default_value = ANISOTROPY
    absorb = nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Color"].default_value = (*ALBEDO, 1.0)
    links.new(density.outputs[0], scatter.inputs["Density"])
    links.new(density.outputs[0], absorb.inputs["Density"])
    add = nodes.new("ShaderNodeAddShader")
    links.new(scatter.outputs[0], add.inputs[0])
    links.new(absorb.outputs[0], add.inputs[1])
    links.new(add.outputs[0], output.inputs["Volume"])
    obj.data.materials.clear()
    obj.data.materials.append(material)
    return material


def measure_peers(args, folder, out, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.renderer.engine import LastRender
    scene = bpy.context.scene
    obj = build_smoke(args.size)
    add_sun()
    cycles_material(obj)
    rh.place_camera(EYE, lens=LENS)
    rh.set_world_colour(scene, (0.0, 0.0, 0.0))
    size = args.resolution
    rh.render(size, size)                       # warm-up: read, upload, bake, light volume
    times = []
    for _ in range(3):
        ours, camera = rh.render(size, size)
        times.append(LastRender.frame_ms)
    start = time.perf_counter()
    voxel = 2.0 / args.size
    reference = rh.reference_scene((obj,), camera, step=voxel / 8, shadow_step=voxel / 4)
    reference_s = time.perf_counter() - start
    settings = peers.cycles_settings(args.samples, biased=False, step_rate=0.25)
    peers.apply_settings(scene, "CYCLES", settings)
    cycles, cycles_s = peers.render_frame(scene, size, folder)
    errors = {"piv_vs_reference": peers.image_errors(ours, reference),
              "cycles_vs_reference": peers.image_errors(cycles, reference),
              "piv_vs_cycles": peers.image_errors(ours, cycles)}
    result = {"piv_frame_ms": statistics.median(times), "cycles_s": cycles_s,
              "cycles_settings": settings, "reference_s": reference_s,
              "time_ratio_cycles_over_piv": cycles_s * 1000.0 / statistics.median(times),
              "errors": errors}
    for key, value in errors.items():
        log(f"  {key:<22} RMSE {value['rmse']:.2e}  dE00 mean {value['ciede2000_mean']:.2f}")
    log(f"  add-on {result['piv_frame_ms']:.1f} ms, Cycles {cycles_s:.1f} s "
        f"({result['time_ratio_cycles_over_piv']:.0f}x)")
    difference = np.abs(ours - cycles) * 10.0
    difference[..., 3] = 1.0
    panel = np.concatenate([ours, cycles, reference, difference], axis=1)
    rh.save_png(np.kron(panel, np.ones((2, 2, 1))) if size < 96 else panel,
                str(out / "lit_vs_cycles.png"), background=0.0)
    scene.render.engine = "PIV_RENDER"
    return result


def measure_cost(args, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.renderer import resources
    from preintegrated_volumes.renderer.engine import LastRender
    obj = build_smoke(args.cost_size, name="Cost")
    rh.place_camera(EYE, lens=LENS)
    for other in bpy.data.objects:
        if other.type == "VOLUME" and other is not obj:
            other.hide_render = True
    bpy.context.view_layer.update()
    size = 384

    def frames(scattering):
        obj.data.piv.scattering = scattering
        rh.render(size, size)
        found = []
        for _ in range(3):
            rh.render(size, size)
            found.append(LastRender.frame_ms)
        return statistics.median(found)

    emission = frames(False)
    lit = frames(True)
    light_ms = resources.cache.textures_for(obj.data.name_full).light_bake_ms
    after = frames(False)
    result = {"size": args.cost_size, "resolution": size, "emission_frame_ms": emission,
              "lit_frame_ms": lit, "lit_over_emission": lit / emission,
              "light_volume_ms": light_ms, "emission_frame_after_ms": after}
    log(f"  {args.cost_size}³ at {size}²: emission {emission:.1f} ms, lit {lit:.1f} ms "
        f"(x{lit / emission:.2f}), light volume {light_ms:.0f} ms, emission again "
        f"{after:.1f} ms")
    return result


def write_markdown(report, path):
    peer, cost = report["peer"], report["cost"]
    lines = ["# Lit media beside Cycles, and what lighting costs", "",
             f"Created {report['created']} by `{report['command']}`.", "",
             f"- GPU: {report['gpu'].get('renderer', '?')}"
             + (" (software rasteriser: frame times are CPU times)"
                if report["gpu"].get("software_rasteriser") else "") + ".",
             f"- Smoke {report['size']}³ in a 2-unit box, extinction {EXTINCTION}, albedo "
             f"{ALBEDO[0]}, g = {ANISOTROPY}, one sun (strength {SUN_STRENGTH}), black world, "
             f"{report['resolution']}²; Cycles {peer['cycles_settings']['samples']} samples, "
             "direct light only (no bounces), step rate 0.25.", "",
             "| image | against | RMSE | ΔE00 mean | ΔE00 p95 |", "|---|---|---:|---:|---:|"]
    for key, value in peer["errors"].items():
        image, against = key.split("_vs_")
        lines.append(f"| {image} | {against} | {value['rmse']:.2e} | "
                     f"{value['ciede2000_mean']:.2f} | {value['ciede2000_p95']:.2f} |")
    lines += ["", f"Add-on frame {peer['piv_frame_ms']:.1f} ms; Cycles {peer['cycles_s']:.1f} s "
              f"({peer['time_ratio_cycles_over_piv']:.0f}× the add-on's time); the CPU "
              f"reference {peer['reference_s']:.0f} s. Image: `lit_vs_cycles.png` (add-on | "
              "Cycles | reference | |add-on − Cycles| × 10).", "",
              f"Cost at {cost['size']}³, {cost['resolution']}²: light-transmittance volume "
              f"{cost['light_volume_ms']:.0f} ms; emission-absorption frame "
              f"{cost['emission_frame_ms']:.1f} ms, lit frame {cost['lit_frame_ms']:.1f} ms "
              f"(×{cost['lit_over_emission']:.2f}); emission-absorption again after switching "
              f"lighting off {cost['emission_frame_after_ms']:.1f} ms."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.out) if args.out else REPO_ROOT / "out" / "bench"
    log = lambda message: print(message, flush=True)   # noqa: E731

    def measure(report):
        with tempfile.TemporaryDirectory() as folder:
            report["peer"] = measure_peers(args, folder, out, log)
        report["cost"] = measure_cost(args, log)

    br.side_by_side_run("lit", {"size": args.size, "resolution": args.resolution}, measure,
                        write_markdown, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

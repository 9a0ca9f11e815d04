# SPDX-License-Identifier: GPL-3.0-or-later
"""Peer benchmark (docs/design.md §8): the add-on beside Cycles and EEVEE, speed against error.

One process renders each scene with every renderer a user would choose between, on the same
field, ramp, extinction units, camera and resolution, and measures each frame against the
same converged CPU reference (``core.reference.render_reference`` at a fine step, as
``bench_renderer.py`` does):

- the add-on (``PIV_RENDER``): every technique x classification x sampling rate that the
  renderer benchmark measures (``bench_renderer.measure_row``);
- Cycles (CPU device) with the volume's matching material (*Create Matching Material*:
  emission + absorption driven by the same ColorRamp): biased ray marching at 1, 4 and 16
  samples per pixel with one step per voxel (``volume_step_rate`` 1, the counterpart of the
  add-on's one sample per voxel) and with four steps per voxel (0.25), Blender 5's default
  unbiased null scattering at 1 and 4 samples, and a converged render (biased, fine step,
  many samples) whose agreement with the reference shows that Cycles renders the same model;
- EEVEE (``BLENDER_EEVEE``, on the same OpenGL as the add-on) at its default settings and at
  high volumetric settings (1-pixel froxel tiles, 256 depth slices spread evenly over the
  volume's depth range, 8 render samples: at 256² each costs ~10 s here, and 4 gave the
  same error as 1).

What makes the peers render the same model (each was measured; ``peers.md`` reports it):

- extinction units: the matching material's absorption density and emission strength are
  ``extinction * alpha`` per Blender unit (black absorption colour), the add-on's ``tau``;
  Volume render precision Full and clipping 0 (the defaults Half and 0.001 round the scalar
  and drop faint voxels);
- pixels: Cycles' Gaussian pixel filter of 0.01 px and EEVEE's filter size 0, so every
  renderer point-samples pixel centres as the reference does (Cycles' Box filter ignores its
  width and averages the whole pixel: RMSE 0.02 against the reference on the 16³ scene);
- the box boundary: the add-on and the reference clamp the field to its edge voxels inside
  the box and draw nothing outside it; Cycles and EEVEE blend towards the background value
  0 past the outer voxel centres, and their box is about a voxel larger. Where the field
  is not 0 at the faces (the 16³ scene) the peers render a copy of the grid padded by one
  edge-replicated voxel with the material multiplied by a box mask (object-space
  max(|x|, |y|, |z|) < 1, the add-on's box): exactly the add-on's field. Cycles' render of
  the plain matching material on the unpadded grid is reported beside it (the difference
  is this boundary rule alone). The fireball is 0 at its faces and uses the plain material;
- colour: Standard view transform, transparent film, black world; frames are read back as
  32-bit float EXR (scene-linear, premultiplied) and compared as premultiplied linear RGB
  over black; no scattering (``volume_bounces`` 0), no denoising, no adaptive sampling.

Frame seconds: the wall time of ``bpy.ops.render.render()`` for every renderer (Cycles' and
EEVEE's scene sync are part of it; for the add-on ``frame_ms``, its own part, is in the
JSON), the median of the repeats of frames under 5 s, one frame otherwise, after a warm-up
frame per engine (kernel load, shader compile). **On this machine every renderer runs on the
CPU**: Cycles on its CPU device, the add-on and EEVEE on Mesa llvmpipe (OpenGL rasterised
on the CPU), so all times are CPU times, not GPU times; other processes on the machine slow
them down (the 1-minute load average is recorded per row).

Run ``.venv/bin/python bench/bench_peers.py`` (``make bench`` runs it through
``bench/run_all.py``); ``--quick`` for a smoke run (32x32, no EEVEE high); ``--from-json
FILE`` re-writes the Markdown and the plot. Outputs in ``--out`` (default ``out/bench``,
``out/bench/quick`` with ``--quick``): ``peers.json``, ``peers.md``,
``peers_error_vs_time.png``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import statistics
import sys
import tempfile
import time
import traceback
from pathlib import Path
from types import SimpleNamespace

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
for _folder in (REPO_ROOT / "tools", HERE):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))

import bench_renderer as br  # noqa: E402  (shared measuring and metrics)
import plotting  # noqa: E402  (the plotting kit)

BOX_HALF_EDGE = br.BOX_EDGE / 2.0
FIREBALL_VOXELS = 96  # tools/demo.py's default
REPEATS_BELOW_S = 5.0  # frames faster than this are repeated, slower ones rendered once


# --------------------------------------------------------------------------- scenes

def _harmonic_scene():
    from preintegrated_volumes.core import fields
    positions, rgba = fields.random_high_frequency_ramp(seed=br.RAMP_SEED, stops=br.RAMP_STOPS)
    return dict(field=fields.spherical_harmonic(16), ramp=(positions, rgba),
                extinction=br.EXTINCTION, eye=br.EYE, lens=br.LENS)


def _fireball_scene():
    import demo
    from preintegrated_volumes.core import fields
    return dict(field=fields.demo_field(FIREBALL_VOXELS), ramp=demo.FIRE_RAMP,
                extinction=demo.FIRE_EXTINCTION, eye=demo.FIRE_EYE, lens=demo.FIRE_LENS)


SCENES = {
    "harmonic16": dict(
        make=_harmonic_scene, voxels=16, clamp_boundary=True,
        converged=dict(samples=256, step_rate=0.25),
        label="16³ spherical harmonic, random 24-stop ramp (the renderer benchmark's scene)",
        description=f"core.fields.spherical_harmonic(16) in a box of edge {br.BOX_EDGE:g}, "
                    f"random_high_frequency_ramp(seed={br.RAMP_SEED}, stops={br.RAMP_STOPS}), "
                    f"extinction {br.EXTINCTION:g} per Blender unit, camera {br.EYE} → origin, "
                    f"{br.LENS:g} mm; the field is 0.5 at the box corners, so the boundary "
                    "rule matters"),
    "fireball96": dict(
        make=_fireball_scene, voxels=FIREBALL_VOXELS, clamp_boundary=False,
        converged=dict(samples=128, step_rate=0.5),
        label=f"demo fireball, {FIREBALL_VOXELS}³ (tools/demo.py)",
        description=f"core.fields.demo_field({FIREBALL_VOXELS}) in a box of edge 2, "
                    "tools/demo.py's FIRE_RAMP (two sharp glowing shells, transparent at 0), "
                    "extinction 6 per Blender unit, camera (2.6, -3.4, 1.6) → origin, 50 mm; "
                    "the field is 0 at the box faces, so the plain matching material renders "
                    "the add-on's field"),
}


def add_box_mask(material, half_edge=BOX_HALF_EDGE):
    """Multiply the matching material's extinction (absorption density and, in the tau_c
    model, emission strength) by 1 inside the object-space box max(|x|, |y|, |z|) <
    half_edge and by 0 outside, so a grid padded beyond the box renders only inside it."""
    tree = material.node_tree
    nodes, links = tree.nodes, tree.links
    extinction = next(n for n in nodes if n.type == "MATH" and n.operation == "MULTIPLY")
    consumers = [link.to_socket for link in extinction.outputs[0].links]
    coords = nodes.new("ShaderNodeTexCoord")
    split = nodes.new("ShaderNodeSeparateXYZ")
    links.new(coords.outputs["Object"], split.inputs[0])
    largest = None
    for output in split.outputs[:3]:
        absolute = nodes.new("ShaderNodeMath")
        absolute.operation = "ABSOLUTE"
        links.new(output, absolute.inputs[0])
        if largest is not None:
            maximum = nodes.new("ShaderNodeMath")
            maximum.operation = "MAXIMUM"
            links.new(largest.outputs[0], maximum.inputs[0])
            links.new(absolute.outputs[0], maximum.inputs[1])
            absolute = maximum
        largest = absolute
    inside = nodes.new("ShaderNodeMath")
    inside.operation = "LESS_THAN"
    links.new(largest.outputs[0], inside.inputs[0])
    inside.inputs[1].default_value = half_edge
    masked = nodes.new("ShaderNodeMath")
    masked.operation = "MULTIPLY"
    masked.label = "PIV box mask"
    links.new(extinction.outputs[0], masked.inputs[0])
    links.new(inside.outputs[0], masked.inputs[1])
    for socket in consumers:
        links.new(masked.outputs[0], socket)
    return masked


class Scene:
    """A benchmark scene in the current Blender session (add-on registered).

    ``obj``: the add-on's volume, with the plain matching material made by *Create Matching
    Material*. ``peer``: what Cycles and EEVEE render: ``obj`` itself where the field is 0
    at the box faces, else a copy of the grid padded by one edge voxel, drawn only by the
    peers (``piv.enabled`` off), with the material times the box mask."""

    def __init__(self, name):
        import bpy
        import render_helpers as rh
        from preintegrated_volumes import api
        spec = SCENES[name]
        self.name, self.spec = name, spec
        built = spec["make"]()
        field = built["field"]
        self.voxel_size = br.BOX_EDGE / field.shape[0]
        self.extinction, self.eye, self.lens = built["extinction"], built["eye"], built["lens"]
        self.obj = api.add_volume(field, name=f"PIV {name}", voxel_size=self.voxel_size)
        api.set_ramp(self.obj, *built["ramp"][:2], extinction=self.extinction)
        rh.place_camera(self.eye, lens=self.lens)
        # The user's path: Create Matching Material on the active volume.
        bpy.context.view_layer.objects.active = self.obj
        if bpy.ops.piv.material_create() != {"FINISHED"}:
            raise RuntimeError("Create Matching Material failed")
        self.plain_material = self.obj.data.materials[0]
        if spec["clamp_boundary"]:
            padded = np.pad(field, 1, mode="edge")
            self.peer = api.add_volume(padded, name=f"Peer {name}", voxel_size=self.voxel_size)
            self.peer.data.piv.enabled = False        # PIV_RENDER draws only self.obj
            self.peer_material = self.plain_material.copy()
            self.peer_material.name = f"Peer {name} (box mask)"
            add_box_mask(self.peer_material)
            self.peer.data.materials.append(self.peer_material)
            del padded
        else:
            self.peer, self.peer_material = self.obj, self.plain_material
        for obj in self.objects():
            obj.data.render.precision = "FULL"
            obj.data.render.clipping = 0.0
        del field
        self.show("PIV")

    def objects(self):
        return [self.obj] if self.peer is self.obj else [self.obj, self.peer]

    def show(self, what):
        """Which object final renders see: "PIV" or "PLAIN" (the add-on's volume, with the
        plain matching material for Cycles and EEVEE) or "PEER" (what the peers render)."""
        import bpy
        self.obj.hide_render = what == "PEER" and self.peer is not self.obj
        if self.peer is not self.obj:
            self.peer.hide_render = what != "PEER"
        bpy.context.view_layer.update()

    def remove(self):
        import bpy
        from preintegrated_volumes.blender import volume_source
        from preintegrated_volumes.blender.frame_files import frame_file
        for obj in self.objects():
            volume = obj.data
            path = frame_file(obj)
            bpy.data.objects.remove(obj)
            bpy.data.volumes.remove(volume)
            if path and os.path.exists(path):
                os.remove(path)
        for material in ([self.plain_material] if self.peer is self.obj
                         else [self.plain_material, self.peer_material]):
            bpy.data.materials.remove(material)
        bpy.context.view_layer.update()
        volume_source.forget()

    def info(self):
        return {"label": self.spec["label"], "description": self.spec["description"],
                "voxels": self.spec["voxels"], "voxel_size": self.voxel_size,
                "extinction_per_blender_unit": self.extinction, "camera_eye": list(self.eye),
                "camera_target": [0.0, 0.0, 0.0], "lens_mm": self.lens,
                "peer_volume": (f"{self.spec['voxels'] + 2}³: the field padded by one "
                                "edge-replicated voxel, matching material x box mask "
                                f"(object-space max(|x|,|y|,|z|) < {BOX_HALF_EDGE:g})"
                                if self.spec["clamp_boundary"] else
                                "the add-on's volume with its plain matching material")}


# --------------------------------------------------------------------------- peer renderers

COMMON_SETTINGS = {
    "render.film_transparent": True, "world": "black (colour 0, strength 1)",
    "view_settings.view_transform": "Standard", "view_settings.look": "None",
    "view_settings.exposure": 0.0, "view_settings.gamma": 1.0,
    "output": "OpenEXR 32-bit float RGBA (scene-linear, premultiplied), read as float",
    "volume.render.precision": "FULL", "volume.render.clipping": 0.0,
    "render.threads_mode": "AUTO",
}


def cycles_settings(samples, biased, step_rate, seed=0):
    """Cycles settings of one row (scene.cycles names), recorded as given."""
    return {"device": "CPU", "samples": int(samples), "use_adaptive_sampling": False,
            "use_denoising": False, "volume_biased": bool(biased),
            "volume_step_rate": float(step_rate), "volume_max_steps": 65536,
            "max_bounces": 0, "volume_bounces": 0, "transparent_max_bounces": 8,
            "pixel_filter_type": "GAUSSIAN", "filter_width": 0.01, "seed": int(seed),
            "sample_clamp_direct": 0.0, "sample_clamp_indirect": 0.0}


def eevee_default():
    """EEVEE's defaults in Blender 5.2 (what a new scene has), with the pixel filter that
    point-samples pixel centres."""
    return {"taa_render_samples": 64, "volumetric_tile_size": "8", "volumetric_samples": 64,
            "volumetric_sample_distribution": 0.8, "use_volume_custom_range": False,
            "volumetric_ray_depth": 16, "render.filter_size": 0.0}


def eevee_high(depth_range, taa_samples=8):
    """High volumetric settings: 1-pixel froxel tiles, the most depth slices (256) spread
    evenly (distribution 0) over ``depth_range`` (the box's view-depth range)."""
    return {"taa_render_samples": int(taa_samples), "volumetric_tile_size": "1",
            "volumetric_samples": 256, "volumetric_sample_distribution": 0.0,
            "use_volume_custom_range": True, "volumetric_start": round(depth_range[0], 4),
            "volumetric_end": round(depth_range[1], 4), "volumetric_ray_depth": 16,
            "render.filter_size": 0.0}


def apply_settings(scene, engine, settings):
    """Select ``engine`` with ``settings`` (scene.cycles / scene.eevee names, ``render.X``
    for scene.render) on top of COMMON_SETTINGS."""
    import render_helpers as rh
    scene.render.engine = engine
    scene.render.film_transparent = True
    scene.render.threads_mode = "AUTO"
    rh.set_world_colour(scene, (0.0, 0.0, 0.0))
    view = scene.view_settings
    view.view_transform, view.look, view.exposure, view.gamma = "Standard", "None", 0.0, 1.0
    target = scene.cycles if engine == "CYCLES" else scene.eevee
    for key, value in settings.items():
        if key.startswith("render."):
            setattr(scene.render, key[len("render."):], value)
        else:
            setattr(target, key, value)


def box_depth_range(camera, half_edge=BOX_HALF_EDGE, margin=0.02):
    """Nearest and farthest view depth (along the camera axis) of the volume box corners."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
                       dtype=np.float64) * half_edge
    depth = (corners - camera.eye) @ camera.forward
    return max(float(depth.min() - margin), 1e-3), float(depth.max() + margin)


def read_render_result(scene, folder):
    """The last render as float32 (H, W, 4), row 0 at the bottom, premultiplied linear."""
    import bpy
    image_settings = scene.render.image_settings
    image_settings.file_format = "OPEN_EXR"
    image_settings.color_depth = "32"
    image_settings.color_mode = "RGBA"
    path = Path(folder) / "frame.exr"
    bpy.data.images["Render Result"].save_render(str(path), scene=scene)
    image = bpy.data.images.load(str(path))
    try:
        width, height = image.size
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
        os.remove(path)
    return pixels.reshape(height, width, 4)


def render_frame(scene, resolution, folder):
    """Render the current settings: (pixels, wall seconds of ``bpy.ops.render.render``)."""
    import bpy
    scene.render.resolution_x = scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    start = time.perf_counter()
    bpy.ops.render.render()
    seconds = time.perf_counter() - start
    return read_render_result(scene, folder), seconds


def image_errors(pixels, reference):
    from preintegrated_volumes.core import metrics
    mean_ref = float(np.mean(reference[..., :3]))
    found = {"rmse": metrics.rmse(pixels, reference),
             "max_abs_rgba": metrics.max_abs(pixels, reference),
             "mean_rgb_ratio": float(np.mean(pixels[..., :3])) / mean_ref if mean_ref else None}
    found["ciede2000_mean"], found["ciede2000_p95"] = br.ciede2000_stats(pixels, reference)
    return found


# --------------------------------------------------------------------------- the rows

def peer_rows(quick, depth_range, converged):
    """(group, label, engine, settings) of every peer row of a scene."""
    rows = []
    for samples in (1, 4, 16):
        rows.append(("cycles_r1", f"Cycles biased, {samples} spp, 1 step/voxel", "CYCLES",
                     cycles_settings(samples, True, 1.0)))
    for samples in (1, 4, 16):
        rows.append(("cycles_r4", f"Cycles biased, {samples} spp, 4 steps/voxel", "CYCLES",
                     cycles_settings(samples, True, 0.25)))
    for samples in (1, 4):
        rows.append(("cycles_unbiased", f"Cycles default (null scattering), {samples} spp",
                     "CYCLES", cycles_settings(samples, False, 1.0)))
    samples, rate = converged["samples"], converged["step_rate"]
    rows.append(("cycles_converged", f"Cycles converged: biased, {samples} spp, "
                 f"{1 / rate:g} steps/voxel", "CYCLES", cycles_settings(samples, True, rate)))
    rows.append(("eevee_default", "EEVEE, default settings", "BLENDER_EEVEE", eevee_default()))
    if not quick:
        rows.append(("eevee_high", "EEVEE, high volumetric settings", "BLENDER_EEVEE",
                     eevee_high(depth_range)))
    return rows


def warm_up(scene, engine, settings, folder):
    """One tiny frame: Cycles loads its kernels, EEVEE compiles the material's shaders."""
    quick_settings = dict(settings)
    if engine == "CYCLES":
        quick_settings["samples"] = 1
    else:
        quick_settings["taa_render_samples"] = 1
    apply_settings(scene, engine, quick_settings)
    render_frame(scene, 16, folder)


def measure_peer(scene, engine, settings, resolution, repeats, reference, folder):
    apply_settings(scene, engine, settings)
    row = {"load_average_1min": br._load_average()}
    pixels, seconds = render_frame(scene, resolution, folder)
    times = [seconds]
    while seconds < REPEATS_BELOW_S and len(times) < repeats:
        _pixels, seconds = render_frame(scene, resolution, folder)
        times.append(seconds)
    row["frame_s"] = statistics.median(times)
    row["frame_s_all"] = [round(t, 3) for t in times]
    row.update(image_errors(pixels, reference))
    return row, pixels


def measure_scene(name, args, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.renderer.engine import LastRender

    started = time.perf_counter()
    scene = bpy.context.scene
    setup = Scene(name)
    res = args.resolution
    info = {"scene": setup.info(), "rows": []}
    rows = info["rows"]
    with tempfile.TemporaryDirectory(prefix="piv_peers_") as folder:
        try:
            setup.obj.data.piv.technique = "RAYCAST"
            setup.obj.data.piv.classification = "PRE_INTEGRATED"
            rh.render(res, res)
            camera = LastRender.camera
            start = time.perf_counter()
            reference, convergence, model = br.reference_images(
                setup.obj, camera, args.reference_step, with_model=True)
            info["reference"] = convergence
            info["reference_s"] = round(time.perf_counter() - start, 1)
            log(f"  reference {res}² at step {args.reference_step / 2:.3g} world: "
                f"{info['reference_s']:.0f} s, RMSE of its change on halving "
                f"{convergence['rmse_change_rgb']:.1e}")

            # The add-on: every technique x classification x rate of the renderer benchmark.
            piv_args = SimpleNamespace(resolution=res, repeats=args.repeats,
                                       error_resolution=res)
            for technique in br.TECHNIQUES:
                for classification in br.CLASSIFICATIONS:
                    for rate in args.rates:
                        row = {"group": "piv", "engine": "PIV_RENDER",
                               "label": f"{br.SHORT[technique]}, {br.SHORT[classification]}, "
                                        f"{rate:g}/voxel",
                               "technique": technique, "classification": classification,
                               "sampling_rate": rate}
                        try:
                            measured = br.measure_row(setup.obj, technique, classification,
                                                      rate, piv_args, reference, model)
                            row.update(measured)
                            row["frame_s"] = measured["render_call_ms"] / 1000.0
                            row["status"] = "ok"
                        except Exception as error:  # noqa: BLE001 - record, keep going
                            row.update(status="failed", reason=f"{type(error).__name__}: "
                                       f"{error}", traceback=traceback.format_exc(limit=6))
                        rows.append(row)
                        _log_row(log, row)

            # The peers.
            setup.show("PEER")
            depth_range = box_depth_range(camera)
            warmed = set()
            images = {}
            for group, label, engine, settings in peer_rows(args.quick, depth_range,
                                                            setup.spec["converged"]):
                row = {"group": group, "engine": engine, "label": label,
                       "settings": settings}
                try:
                    if engine not in warmed or engine == "BLENDER_EEVEE":
                        warm_up(scene, engine, settings, folder)
                        warmed.add(engine)
                    measured, pixels = measure_peer(scene, engine, settings, res,
                                                    args.repeats, reference, folder)
                    row.update(measured, status="ok")
                    images[group] = pixels
                except Exception as error:  # noqa: BLE001
                    row.update(status="failed", reason=f"{type(error).__name__}: {error}",
                               traceback=traceback.format_exc(limit=6))
                rows.append(row)
                _log_row(log, row)

            # Agreement: the converged Cycles render against the reference, and the plain
            # matching material on the unpadded grid (Cycles' own boundary rule).
            converged = next((r for r in rows if r["group"] == "cycles_converged"
                              and r["status"] == "ok"), None)
            agreement = {}
            if converged is not None:
                agreement["converged"] = {k: converged[k] for k in (
                    "label", "frame_s", "rmse", "ciede2000_mean", "ciede2000_p95",
                    "max_abs_rgba", "mean_rgb_ratio")}
                agreement["converged"]["vs_preclassified_model_rmse"] = _rmse(
                    images["cycles_converged"], model)
                agreement["reference_vs_preclassified_model_rmse"] = _rmse(reference, model)
                # A quarter of the samples: if its error is the same, the residual is not noise.
                fewer = dict(converged["settings"], samples=max(converged["settings"]
                                                                ["samples"] // 4, 1))
                measured, _pixels = measure_peer(scene, "CYCLES", fewer, res, 1, reference,
                                                 folder)
                agreement["quarter_samples"] = {
                    "label": f"the same with {fewer['samples']} spp", **measured}
                if setup.peer is not setup.obj:  # its error is large: fewer samples do
                    setup.show("PLAIN")
                    measured, _pixels = measure_peer(scene, "CYCLES", fewer, res, 1,
                                                     reference, folder)
                    agreement["plain_material"] = {
                        "label": f"the same with {fewer['samples']} spp, plain matching "
                                 "material on the unpadded grid", **measured}
                    setup.show("PEER")
                log(f"  agreement: converged Cycles vs reference RMSE "
                    f"{agreement['converged']['rmse']:.2e}, ΔE00 "
                    f"{agreement['converged']['ciede2000_mean']:.3f}/"
                    f"{agreement['converged']['ciede2000_p95']:.3f}"
                    + (f"; plain material RMSE {agreement['plain_material']['rmse']:.2e}"
                       if "plain_material" in agreement else ""))
            info["agreement"] = agreement
        finally:
            setup.remove()
    info["scene_s"] = round(time.perf_counter() - started, 1)
    return info


def _rmse(a, b):
    from preintegrated_volumes.core import metrics
    return metrics.rmse(a, b)


def _log_row(log, row):
    if row["status"] == "ok":
        log(f"    {row['label']:<52} {row['frame_s']:8.3f} s  RMSE {row['rmse']:.2e}  "
            f"ΔE00 {row['ciede2000_mean']:.2f}/{row['ciede2000_p95']:.2f}")
    else:
        log(f"    {row['label']:<52} {row['status'].upper()}: {row.get('reason')}")


# --------------------------------------------------------------------------- derived figures

def pareto_front(points):
    """Indices of the non-dominated (time, error) points: none other is at least as fast
    and at least as accurate while better in one of the two."""
    front = []
    for i, (t_i, e_i) in enumerate(points):
        dominated = any((t_j <= t_i and e_j <= e_i) and (t_j < t_i or e_j < e_i)
                        for j, (t_j, e_j) in enumerate(points) if j != i)
        if not dominated:
            front.append(i)
    return front


def annotate(report):
    """Ratios against Cycles 1 spp (1 step/voxel) and Pareto membership, per scene."""
    for info in report.get("scenes", {}).values():
        rows = [r for r in info.get("rows", []) if r.get("status") == "ok"]
        base = next((r for r in rows if r["group"] == "cycles_r1"
                     and r["settings"]["samples"] == 1), None)
        for row in rows:
            row["time_vs_cycles_1spp"] = row["frame_s"] / base["frame_s"] if base else None
            row["rmse_vs_cycles_1spp"] = row["rmse"] / base["rmse"] if base else None
            row["pareto"] = False
        for index in pareto_front([(r["frame_s"], r["rmse"]) for r in rows]):
            rows[index]["pareto"] = True
    return report


# --------------------------------------------------------------------------- Markdown

def _fmt(value, spec, none="–"):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return none
    return format(value, spec)


def settings_text(row):
    if row["engine"] == "PIV_RENDER":
        return (f"{row['technique']}, {row['classification']}, "
                f"sampling_rate {row['sampling_rate']:g}")
    s = row["settings"]
    if row["engine"] == "CYCLES":
        return (f"samples {s['samples']}, volume_biased {s['volume_biased']}, "
                f"volume_step_rate {s['volume_step_rate']:g}")
    text = (f"taa_render_samples {s['taa_render_samples']}, volumetric_tile_size "
            f"{s['volumetric_tile_size']}, volumetric_samples {s['volumetric_samples']}, "
            f"volumetric_sample_distribution {s['volumetric_sample_distribution']:g}")
    if s.get("use_volume_custom_range"):
        text += f", custom range {s['volumetric_start']:g}–{s['volumetric_end']:g}"
    return text


def write_markdown(report, path, png_name, text_drawn):
    machine, gpu = report.get("machine", {}), report.get("gpu", {})
    settings = report["settings"]
    res = settings["resolution"]
    lines = [
        "# Peer benchmark: the add-on beside Cycles and EEVEE",
        "",
        f"Created {report['created']} by `{report['command']}`; total {report['wall_s']:.0f} s.",
        "",
        f"**Every time below is a CPU time on this machine** ({machine.get('cpu_count', '?')} "
        f"cores of {machine.get('cpu', '?')}): Cycles on its CPU device; the add-on and EEVEE "
        f"on {gpu.get('renderer', '?').split(' (')[0]}"
        + (" (OpenGL rasterised on the CPU)" if gpu.get("software_rasteriser") else "")
        + ". On a real GPU the add-on and EEVEE gain far more than Cycles on a CPU does; "
        "compare within this table, not with GPU figures.",
        "",
        f"- Blender {report.get('blender', {}).get('version', '?')} (bpy module), commit "
        f"`{(machine.get('git', {}).get('commit') or '?')[:12]}`; load average (1 min) "
        f"{report.get('load_average_1min_start')} at the start, "
        f"{report.get('load_average_1min_end')} at the end (per row in the JSON).",
        f"- Every renderer: {res}×{res} pixels, the same camera, field, ramp and extinction "
        "(per Blender unit); errors against the CPU reference "
        "(`core.reference.render_reference`, continuous classification) at "
        f"step {settings['reference_step_world']:.4g} world units: RMSE of premultiplied "
        "linear RGB over black, CIEDE2000 mean and 95th percentile (`core.metrics`).",
        "- Frame s: wall time of `bpy.ops.render.render()` (the same call for every renderer; "
        "Cycles' and EEVEE's scene sync included), "
        + (f"median of up to {settings['repeats']} frames when one takes under "
           f"{REPEATS_BELOW_S:g} s" if settings["repeats"] > 1 else "one frame")
        + ", after a warm-up frame per engine. ×time and ×RMSE are ratios to Cycles biased 1 spp "
        "(1 step/voxel). ★ marks the Pareto front over all rows of the scene (no other row "
        "is both at least as fast and at least as accurate).",
        "- The add-on's rows: every technique × classification × sampling rate (per voxel) of "
        "the renderer benchmark (`bench_renderer.measure_row`).",
        "- Cycles: the volume's *Create Matching Material* (emission + absorption from the "
        "same ColorRamp); `volume_step_rate` 1 = one step per voxel (Cycles' automatic step "
        "is the voxel size), 0.25 = four. EEVEE high: 1-pixel froxels, 256 slices spread "
        "evenly over the box's depth range.",
        "- Common settings: " + ", ".join(f"`{k}` {v}" for k, v in settings["common"].items())
        + "; Cycles: Gaussian pixel filter 0.01 px, no adaptive sampling, no denoising, 0 "
        "bounces; EEVEE: `render.filter_size` 0 (pixel centres, like the reference).",
        "",
        "## Do the peers render the same model?",
        "",
    ]
    for name, info in report.get("scenes", {}).items():
        agreement = info.get("agreement", {})
        ref = info.get("reference", {})
        lines.append(f"**{info['scene']['label']}**: reference change on halving its step: "
                     f"RMSE {_fmt(ref.get('rmse_change_rgb'), '.1e')}, max "
                     f"{_fmt(ref.get('max_abs_change_rgba'), '.1e')}.")
        lines.append("")
        lines.append("| render | frame s | RMSE | ΔE00 mean | ΔE00 p95 | max abs | mean RGB / "
                     "reference |")
        lines.append("|---|---:|---:|---:|---:|---:|---:|")
        for key in ("converged", "quarter_samples", "plain_material"):
            a = agreement.get(key)
            if a:
                lines.append(f"| {a['label']} | {a['frame_s']:.1f} | {a['rmse']:.2e} | "
                             f"{a['ciede2000_mean']:.3f} | {a['ciede2000_p95']:.3f} | "
                             f"{a['max_abs_rgba']:.2e} | {_fmt(a.get('mean_rgb_ratio'), '.4f')} |")
        if "converged" in agreement:
            lines.append(f"| (pre-classified model, for scale) | | "
                         f"{agreement['reference_vs_preclassified_model_rmse']:.2e} | | | | |")
        lines.append("")
    lines += [
        "The converged Cycles render agrees with the reference to the RMSE and ΔE00 above "
        "(a ΔE00 below 1 is not visible). Where the render with a quarter of the samples "
        "has about the same error, the residual is not Monte Carlo noise; it did not fall "
        "with finer steps either while this benchmark was built (16³ scene at 32²: RMSE "
        "1.13e-3 at 4 steps/voxel, 1.11e-3 at 16, 1024 spp). The plain material on the "
        "unpadded grid differs by Cycles' boundary rule (the field fades to 0 past the "
        "outer voxel centres, and the box grows by about a voxel), which the padded, masked "
        "copy removes.",
        "",
        "## Error against frame time",
        "",
        f"![error against frame time]({png_name})",
        "",
        "Log–log; one panel per scene. The add-on: colour = classification (red "
        "pre-classified, blue post-classified, green pre-integrated), marker = technique "
        "(circle ray caster, square view slabs, triangle object slabs), size = sampling rate. "
        "Cycles orange (circles 1 step/voxel, squares 4 steps/voxel, size = samples; "
        "diamonds the default null scattering; the large diamond the converged render), "
        "EEVEE purple triangles (small default, large high). Black rings and the black "
        "staircase: the Pareto front. Grey dashes: the reference's own convergence."
        + ("" if text_drawn else " (The PNG has no text: the font could not be drawn.)"),
        "",
    ]
    for name, info in report.get("scenes", {}).items():
        lines += [f"## {info['scene']['label']}", "", info["scene"]["description"] + ".",
                  f"Peers render: {info['scene']['peer_volume']}. Scene time "
                  f"{info.get('scene_s', 0):.0f} s.", "",
                  "| renderer | settings | frame s | RMSE | ΔE00 mean | ΔE00 p95 | ×time | "
                  "×RMSE | front |",
                  "|---|---|---:|---:|---:|---:|---:|---:|:-:|"]
        for row in info.get("rows", []):
            who = "add-on: " if row["engine"] == "PIV_RENDER" else ""
            if row.get("status") != "ok":
                lines.append(f"| {who}{row['label']} | | **{row.get('status')}** | "
                             f"{str(row.get('reason', ''))[:80]} | | | | | |")
                continue
            lines.append(
                f"| {who}{row['label']} | {settings_text(row)} | {row['frame_s']:.3f} | "
                f"{row['rmse']:.2e} | {row['ciede2000_mean']:.2f} | {row['ciede2000_p95']:.2f} "
                f"| {_fmt(row.get('time_vs_cycles_1spp'), '.2f')} "
                f"| {_fmt(row.get('rmse_vs_cycles_1spp'), '.3f')} "
                f"| {'★' if row.get('pareto') else ''} |")
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")


# --------------------------------------------------------------------------- plot

PEER_STYLE = {  # group: (shape, colour, line dash or None, connect the series)
    "cycles_r1": ("circle", (0.95, 0.55, 0.10), None),
    "cycles_r4": ("square", (0.95, 0.55, 0.10), (7.0, 4.0)),
    "cycles_unbiased": ("diamond", (0.60, 0.35, 0.10), (2.0, 3.0)),
    "cycles_converged": ("diamond", (0.95, 0.55, 0.10), None),
    "eevee_default": ("triangle", (0.55, 0.25, 0.75), None),
    "eevee_high": ("triangle", (0.55, 0.25, 0.75), None),
}


def _peer_radius(row):
    if row["group"] == "cycles_converged":
        return 9.0
    if row["engine"] == "CYCLES":
        return 3.0 + 1.6 * math.log2(row["settings"]["samples"] + 1)
    return 6.0 if row["group"] == "eevee_default" else 9.0


def plot_error_vs_time(report, path):
    """One panel per scene: RMSE against frame time for every row, the Pareto front marked.
    Drawn with bench/plotting.py; returns whether text was drawn."""
    scenes = [(name, info) for name, info in report.get("scenes", {}).items()
              if any(r.get("status") == "ok" for r in info.get("rows", []))]
    if not scenes:
        return False
    all_rows = [r for _, info in scenes for r in info["rows"]
                if r.get("status") == "ok" and r["frame_s"] > 0 and r["rmse"] > 0]
    floors = [info.get("reference", {}).get("rmse_change_rgb", 0) for _, info in scenes]
    x_lo, x_hi = plotting.decades([r["frame_s"] * 1000.0 for r in all_rows])
    y_lo, y_hi = plotting.decades([r["rmse"] for r in all_rows] + [f for f in floors if f > 0])

    panel_w, panel_h = 520, 420
    left, top, gap, right, bottom = 78, 56, 70, 28, 150
    width = max(left + len(scenes) * panel_w + (len(scenes) - 1) * gap + right, 1216)
    canvas = plotting.Canvas(width, top + panel_h + bottom)
    texts = []
    grey, dark, light = (0.55, 0.55, 0.55), (0.1, 0.1, 0.1), (0.88, 0.88, 0.88)

    def to_px(px0, seconds, err):
        fx = (math.log10(seconds * 1000.0) - x_lo) / (x_hi - x_lo)
        fy = (math.log10(err) - y_lo) / (y_hi - y_lo)
        return px0 + fx * panel_w, top + (1.0 - fy) * panel_h

    res = report["settings"]["resolution"]
    texts.append((left, 12, f"Error against frame time, {res}×{res}: the add-on, Cycles and "
                  "EEVEE (all CPU times on this machine)", 17, dark, "left"))
    for k, (name, info) in enumerate(scenes):
        px0 = left + k * (panel_w + gap)
        for e in range(x_lo, x_hi + 1):
            for m in range(1, 10):
                if e == x_hi and m > 1:
                    break
                x, _ = to_px(px0, m * 10.0 ** e / 1000.0, 10.0 ** y_lo)
                canvas.rect(x - 0.5, top, x + 0.5, top + panel_h, light if m == 1 else (0.95,) * 3)
                canvas.rect(x - 0.5, top + panel_h, x + 0.5, top + panel_h + (7 if m == 1 else 4),
                            dark)
            x, _ = to_px(px0, 10.0 ** e / 1000.0, 10.0 ** y_lo)
            texts.append((x, top + panel_h + 10, plotting.tick_label(e, "ms"), 12, dark, "centre"))
        for e in range(y_lo, y_hi + 1):
            for m in range(1, 10):
                if e == y_hi and m > 1:
                    break
                _, y = to_px(px0, 10.0 ** x_lo / 1000.0, m * 10.0 ** e)
                canvas.rect(px0, y - 0.5, px0 + panel_w, y + 0.5, light if m == 1 else (0.95,) * 3)
                canvas.rect(px0 - (7 if m == 1 else 4), y - 0.5, px0, y + 0.5, dark)
            _, y = to_px(px0, 10.0 ** x_lo / 1000.0, 10.0 ** e)
            texts.append((px0 - 9, y - 7, plotting.tick_label(e, "err"), 12, dark, "right"))
        floor = info.get("reference", {}).get("rmse_change_rgb", 0)
        if floor > 0:
            _, y = to_px(px0, 10.0 ** x_lo / 1000.0, floor)
            canvas.line(px0, y, px0 + panel_w, y, grey, 1.5, dash=(2.0, 3.0))
        for x0, y0, x1, y1 in ((px0, top, px0 + panel_w, top + 1.2),
                               (px0, top + panel_h - 1.2, px0 + panel_w, top + panel_h),
                               (px0, top, px0 + 1.2, top + panel_h),
                               (px0 + panel_w - 1.2, top, px0 + panel_w, top + panel_h)):
            canvas.rect(x0, y0, x1, y1, dark)
        texts.append((px0 + panel_w / 2, top - 22, info["scene"]["label"].split(" (")[0], 15,
                      dark, "centre"))
        texts.append((px0 + panel_w / 2, top + panel_h + 28, "frame time (render call)", 13,
                      dark, "centre"))
        rows = [r for r in info["rows"] if r.get("status") == "ok"
                and r["frame_s"] > 0 and r["rmse"] > 0]
        # Pareto staircase underneath everything.
        front = sorted((r for r in rows if r.get("pareto")), key=lambda r: r["frame_s"])
        if front:
            steps = []
            for a, b in zip(front[:-1], front[1:]):
                steps += [to_px(px0, a["frame_s"], a["rmse"]), to_px(px0, b["frame_s"], a["rmse"])]
            steps.append(to_px(px0, front[-1]["frame_s"], front[-1]["rmse"]))
            canvas.polyline(steps, dark, 1.6)
        # The add-on's series (as in the renderer benchmark's plot).
        for technique in br.TECHNIQUES:
            shape, dash = br.TECH_STYLE[technique]
            for classification in br.CLASSIFICATIONS:
                series = sorted((r for r in rows if r["group"] == "piv"
                                 and r["technique"] == technique
                                 and r["classification"] == classification),
                                key=lambda r: r["sampling_rate"])
                if not series:
                    continue
                colour = br.CLASS_COLOURS[classification]
                points = [to_px(px0, r["frame_s"], r["rmse"]) for r in series]
                canvas.polyline(points, colour, 1.6, dash)
                for r, (x, y) in zip(series, points):
                    radius = 2.5 + 1.6 * math.log2(max(r["sampling_rate"], 0.25) / 0.5 + 1)
                    if r.get("pareto"):
                        canvas.marker(x, y, "circle", radius + 3.5, dark, edge=0.0)
                    canvas.marker(x, y, shape, radius, colour)
        # The peers.
        for group, (shape, colour, dash) in PEER_STYLE.items():
            series = [r for r in rows if r["group"] == group]
            if not series:
                continue
            points = [to_px(px0, r["frame_s"], r["rmse"]) for r in series]
            if len(points) > 1:
                canvas.polyline(points, colour, 2.0, dash)
            for r, (x, y) in zip(series, points):
                radius = _peer_radius(r)
                if r.get("pareto"):
                    canvas.marker(x, y, "circle", radius + 3.5, dark, edge=0.0)
                canvas.marker(x, y, shape, radius, colour)
    texts.append((14, top - 22, "RMSE (linear RGB)", 13, dark, "left"))

    ly = top + panel_h + 58
    texts.append((left, ly - 2, "add-on, classification:", 13, dark, "left"))
    x = left + 175
    for classification in br.CLASSIFICATIONS:
        canvas.rect(x, ly, x + 22, ly + 12, br.CLASS_COLOURS[classification])
        texts.append((x + 28, ly - 2, br.SHORT[classification], 13, dark, "left"))
        x += 145
    texts.append((x + 10, ly - 2, "technique: ○ ray caster, □ view slabs, △ object slabs; "
                  "size = samples per voxel", 13, dark, "left"))
    ly += 28
    x = left
    for group, name in (("cycles_r1", "Cycles biased 1 step/voxel"),
                        ("cycles_r4", "4 steps/voxel (size = spp)"),
                        ("cycles_unbiased", "Cycles default (null scattering)"),
                        ("cycles_converged", "Cycles converged"),
                        ("eevee_default", "EEVEE default / high")):
        shape, colour, dash = PEER_STYLE[group]
        canvas.line(x, ly + 6, x + 30, ly + 6, colour, 2.0, dash)
        canvas.marker(x + 15, ly + 6, shape, 5.5, colour)
        texts.append((x + 38, ly - 2, name, 13, dark, "left"))
        x += 38 + 7.0 * len(name) + 24
    ly += 28
    canvas.marker(left + 15, ly + 6, "circle", 9.0, dark, edge=0.0)
    canvas.marker(left + 15, ly + 6, "circle", 5.5, (0.6, 0.6, 0.6))
    canvas.line(left + 40, ly + 6, left + 74, ly + 6, dark, 1.6)
    texts.append((left + 82, ly - 2, "Pareto front (not dominated in time and error)", 13, dark,
                  "left"))
    canvas.line(left + 420, ly + 6, left + 454, ly + 6, grey, 1.5, dash=(2.0, 3.0))
    texts.append((left + 462, ly - 2, "reference convergence (RMSE of its change on halving "
                  "the step)", 13, dark, "left"))
    return plotting.save_png_with_text(canvas.finish(), texts, path)


# --------------------------------------------------------------------------- main

DEFAULTS = dict(resolution=256, repeats=3, reference_step=br.REFERENCE_STEP,
                rates=(0.5, 1.0, 2.0, 4.0), scenes=tuple(SCENES), out="out/bench")
QUICK = dict(resolution=32, repeats=1, reference_step=1.0 / 256.0, rates=(1.0, 4.0),
             scenes=tuple(SCENES), out="out/bench/quick")


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: 32x32, rates 1 and 4, 1 repeat, no EEVEE high")
    parser.add_argument("--resolution", type=int, help="frame edge in pixels (256)")
    parser.add_argument("--repeats", type=int, help="frames per row under 5 s (default 3)")
    parser.add_argument("--scenes", help=f"comma list of {', '.join(SCENES)} (default all)")
    parser.add_argument("--out", help="output folder (default out/bench, quick: out/bench/quick)")
    parser.add_argument("--from-json", help="only re-write peers.md and the plot from this "
                        "peers.json")
    args = parser.parse_args(argv)
    base = QUICK if args.quick else DEFAULTS
    args.out_given = args.out is not None
    args.scenes = tuple(args.scenes.split(",")) if args.scenes else None
    for key, value in base.items():
        if getattr(args, key, None) is None:
            setattr(args, key, value)
    unknown = set(args.scenes) - set(SCENES)
    if unknown:
        parser.error(f"unknown scene(s) {sorted(unknown)}")
    return args


def run(args):
    import bpy
    from addon_loader import load_addon

    def log(message):
        print(message, flush=True)

    started = time.perf_counter()
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    report = {
        "benchmark": "peers: the add-on, Cycles and EEVEE, frame time against error",
        "created": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "quick": bool(args.quick),
        "settings": {"resolution": args.resolution, "repeats": args.repeats,
                     "repeats_below_s": REPEATS_BELOW_S, "rates": list(args.rates),
                     "reference_step_world": args.reference_step / 2.0,
                     "common": COMMON_SETTINGS,
                     "frame_s": "wall time of bpy.ops.render.render(), median of up to "
                                "`repeats` frames when a frame takes under repeats_below_s, "
                                "after a warm-up frame per engine; CPU times on this machine"},
        "load_average_1min_start": br._load_average(),
    }
    try:
        report["blender"] = {"version": bpy.app.version_string}
        report["machine"] = br.machine_info()
        report["gpu"] = br.gpu_info()
        log(f"OpenGL: {report['gpu'].get('renderer', '?')}; Cycles on the CPU: "
            "every time is a CPU time on this machine")
        report["scenes"] = {}
        for name in args.scenes:
            log(f"{SCENES[name]['label']}:")
            report["scenes"][name] = measure_scene(name, args, log)
    finally:
        addon.unregister()
    report["load_average_1min_end"] = br._load_average()
    report["wall_s"] = round(time.perf_counter() - started, 1)
    return report


def write_outputs(report, out_dir):
    out_dir.mkdir(parents=True, exist_ok=True)
    annotate(report)
    json_path, md_path = out_dir / "peers.json", out_dir / "peers.md"
    png_path = out_dir / "peers_error_vs_time.png"
    try:
        text_drawn = plot_error_vs_time(report, png_path)
    except Exception:  # noqa: BLE001 - never lose the measurements to a plotting bug
        traceback.print_exc()
        text_drawn = False
    report.setdefault("outputs", {})["plot_has_text"] = text_drawn
    json_path.write_text(json.dumps(report, indent=1), encoding="utf-8")
    write_markdown(report, md_path, png_path.name, text_drawn)
    return json_path, md_path, png_path


def summary(report):
    out = []
    for info in report.get("scenes", {}).values():
        out.append(info["scene"]["label"] + ":")
        for row in info.get("rows", []):
            if row.get("status") == "ok" and (row["engine"] != "PIV_RENDER" or row.get("pareto")
                                              or (row["technique"] == "RAYCAST"
                                                  and row["sampling_rate"] == 1.0)):
                out.append(f"  {'★' if row.get('pareto') else ' '} {row['label']:<52} "
                           f"{row['frame_s']:8.3f} s  RMSE {row['rmse']:.2e}  ×time "
                           f"{_fmt(row.get('time_vs_cycles_1spp'), '.2f')}")
    return "\n".join(out)


def main(argv=None):
    args = parse_args(argv)
    out_dir = Path(args.out)
    if not out_dir.is_absolute():
        out_dir = (Path.cwd() if args.out_given else REPO_ROOT) / out_dir
    if args.from_json:
        import bpy  # noqa: F401 - images and fonts for the plot
        report = json.loads(Path(args.from_json).read_text(encoding="utf-8"))
        if not args.out_given:
            out_dir = Path(args.from_json).resolve().parent
    else:
        report = run(args)
    paths = write_outputs(report, out_dir)
    print(summary(report))
    rows = [r for info in report.get("scenes", {}).values() for r in info.get("rows", [])]
    failed = sum(r.get("status") == "failed" for r in rows)
    print(f"{len(rows)} rows ({failed} failed) in {report.get('wall_s', 0):.0f} s; "
          "times are CPU times on this machine")
    for p in paths:
        print(f"wrote {p}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

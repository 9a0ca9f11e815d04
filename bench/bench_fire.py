# SPDX-License-Identifier: GPL-3.0-or-later
"""Fire benchmark (issue 12): the real Mantaflow smoke + fire cache rendered by the add-on at
its defaults for a fire domain, side by side with Cycles' Principled Volume on the same
grids, frames 1, 8 and 16.

The scene is what an artist has: *Quick Smoke* (style Smoke + Fire) on a 0.4-scaled cube,
the domain's cache pointed at ``tests/data/mantaflow_fire_r40`` (copied to a temporary
folder; Blender cannot bake in background mode here), *Use Pre-Integrated Display* on the
domain. Quick Smoke's material is Principled Volume with Density 5 and Blackbody
Intensity 1; with its Color set to black it scatters nothing (no scattering is the
add-on's model), which leaves its extinction as it was (``(color + absorption) · density``
with absorption ``(1 − color)·(1 − √absorption_color)``: Density × the density grid).

**What Cycles renders for a fire domain** (Blender's conventions, from its source):

- extinction per Blender unit ``σ_t = Density · density`` (Principled Volume, Color black,
  Absorption Color black);
- emission per Blender unit ``ε = σ_SB·10⁻⁶/π · mix(1, T⁴, Blackbody Intensity) ·
  Blackbody(T)`` (Cycles ``svm_node_principled_volume``: Stefan–Boltzmann with σ_SB =
  5.670373e-8, the Blackbody node's colour of luminance 1), where ``T = Temperature ×
  temperature attribute`` (Temperature 1000 K by default);
- the domain's ``temperature`` attribute is not Mantaflow's heat but
  ``FluidDomainSettings.temperature_grid`` ("range 0 to 1 represents 0 to 1000K"), derived
  from the flame: ``flame_ignition + flame·(flame_max_temp − flame_ignition)`` where
  ``flame > 0.01``, else 0 (``rna_FluidModifier_temperature_grid_get``; defaults 1.5 and
  3.0, so 1500–3000 K). Cycles' smoke loader feeds exactly that grid for a domain;
- Principled Volume reads the grids by stochastic trilinear filtering, so on average it
  interpolates each voxel's emission (see "What differs and why" in the report).

The add-on's default Emission Field ramp is that emission (``blender/ramp.py``
``default_emission_stops``: black to flame 0.01, then ``blackbody_emission`` of Blender's
flame temperature, built for the range and the domain's flame temperatures when the grid
is named), so emission strength 1 is Blackbody Intensity 1.

The bpy wheel's Mantaflow cannot evaluate the domain, so Cycles renders a Volume object
holding the same grids: ``density`` and ``flame`` copied from the cache and ``temperature``
derived per voxel as above (float32, as the RNA getter), placed on the domain's cell
mapping (cell i spans bounds_min + i·cell in the domain's object space, as Blender and the
add-on map a domain), with the domain's own material. That placement is checked by
rendering the Volume object with the add-on too (``placement_rmse``: the domain and the
Volume object through the same renderer; the twin padded by a voxel of ≈ 0, since the add-on
keeps a voxel of background around a domain's grids, as Cycles interpolates them).

**The add-on's side**: *Use Pre-Integrated Display* gives density's range over the
animation, the Emission Field ``flame`` with its range, its default emission ramp and
strength. Only the main field's ramp is set, to Principled Volume's no-scattering
absorber: black, alpha rising linearly with density, ``extinction = Density ·
value_max`` (an alpha of ``value_min/value_max`` at the ramp's start, so ``τ = Density ·
density`` over the whole range); the add-on's own default is a white ramp (emission
``τ·c``, its stand-in for lit smoke) of extinction 1. Default technique (ray casting,
pre-integrated, one segment per voxel with the midpoint split).

Common settings (``bench_peers``): Standard view transform, transparent film, black world,
Gaussian pixel filter 0.01 px (pixel centres), Volume precision Full and clipping 0, no
bounces, biased ray marching (``volume_step_rate`` = steps per voxel⁻¹), no denoising or
adaptive sampling, frames read back as linear float EXR. Errors: RMSE of premultiplied
linear RGB over black (``core.metrics``), CIEDE2000 mean and 95th percentile over black.
Cycles' own convergence is reported: the same frame with half the step and with a quarter
of the samples. The add-on's converged CPU reference of its own model
(``core.reference_media.render_media``) separates its discretisation from the difference
in model. Frame seconds: wall time of ``bpy.ops.render.render()``, after a warm-up frame per
engine; every renderer runs on the CPU here (Cycles on its CPU device, the add-on on Mesa
llvmpipe).

Run ``.venv/bin/python bench/bench_fire.py`` (``make bench`` runs it through
``bench/run_all.py``); ``--quick`` for a smoke run. Outputs in ``--out`` (default
``out/bench``, ``out/bench/quick`` with ``--quick``): ``fire_vs_cycles.png`` (every frame:
add-on | Cycles | |difference| × k), ``fire_frame_NNNN.png`` per frame,
``fire_vs_cycles.md`` and ``fire_vs_cycles.json``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import shutil
import statistics
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
for _folder in (REPO_ROOT / "tools", HERE):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))

import bench_peers as bp  # noqa: E402  (Cycles settings, EXR read-back, image errors)
import bench_renderer as br  # noqa: E402  (machine information, load average)
import plotting  # noqa: E402  (PNG with text)

CACHE = REPO_ROOT / "tests" / "data" / "mantaflow_fire_r40"
CACHE_FRAMES = (1, 16)
FRAMES = (1, 8, 16)
# Cycles' Principled Volume: sigma in svm_node_principled_volume (the 1e-6 scales the
# temperature's 4th power; /pi turns exitance into radiance).
STEFAN_BOLTZMANN = 5.670373e-8
FLAME_THRESHOLD = 0.01          # rna_FluidModifier_temperature_grid_get: no temperature below
KELVIN_PER_UNIT = 1000.0        # "range 0 to 1 represents 0 to 1000K"
PAD_VALUE = 1e-20               # an active voxel that is 0 for every purpose
CAMERA_EYE = (2.6, -6.4, 1.9)
CAMERA_TARGET = (0.0, 0.0, 0.35)
CAMERA_LENS = 85.0
DISPLAY_BACKGROUND = 0.18       # linear grey the PNGs composite over (errors are over black)
DIFFERENCE_GAIN = 4.0
REPEATS_BELOW_S = 5.0


# --------------------------------------------------------------------------- the scene

def fire_domain(cache_directory, **domain_settings):
    """The shared cache's fire domain without the factory light
    (``render_helpers.fluid_domain``)."""
    import render_helpers as rh
    return rh.fluid_domain(cache_directory, CACHE_FRAMES, remove_lights=True,
                           **domain_settings)


def principled_node(material):
    return next(n for n in material.node_tree.nodes if n.type == "PRINCIPLED_VOLUME")


def principled_settings(material):
    """The Principled Volume inputs that matter here, as plain values."""
    node = principled_node(material)

    def value(name):
        v = node.inputs[name].default_value
        return v if isinstance(v, (str, float, int)) else [round(float(c), 6) for c in v]
    return {name: value(name) for name in (
        "Color", "Density", "Density Attribute", "Absorption Color", "Emission Strength",
        "Blackbody Intensity", "Blackbody Tint", "Temperature", "Temperature Attribute")}


def set_no_scattering(material):
    """Principled Volume with Color black: no scattering closure, the same extinction."""
    principled_node(material).inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)


def match_main_field(volume, density):
    """The add-on's main field as Principled Volume's no-scattering absorber of Density
    ``density``: black ramp, tau = density × the grid's value over the whole data range."""
    from preintegrated_volumes import api
    piv = volume.piv
    lo, hi = float(piv.value_min), float(piv.value_max)
    if not (0.0 <= lo < hi):
        raise ValueError(f"unexpected density range {lo} … {hi}")
    extinction = density * hi
    api.set_ramp(_objects_with(volume)[0], [0.0, 1.0],
                 [(0.0, 0.0, 0.0, lo / hi), (0.0, 0.0, 0.0, 1.0)], extinction=extinction)
    return extinction


def _objects_with(data):
    import bpy
    return [o for o in bpy.data.objects if o.data == data]


def domain_cell_matrix(domain, frame, grid_matrix):
    """World matrix of a Volume object whose VDB grids have ``grid_matrix`` (index to the
    file's space) so that voxel i lands on the domain's cell i of cache frame ``frame``, as
    the add-on (and Blender) map a domain: domain world × (domain index matrix) ×
    grid_matrix⁻¹."""
    from preintegrated_volumes.blender.fluid_cache import fluid_frame
    fluid = fluid_frame(domain, frame)
    index = fluid.index_matrix(fluid.data, "density")
    world = np.array(domain.matrix_world, dtype=np.float64)
    return world @ index @ np.linalg.inv(grid_matrix)


def flame_temperature_grid(flame, ignition, max_temp):
    """Blender's domain ``temperature`` attribute from the flame (float32, as the RNA)."""
    flame = np.asarray(flame, dtype=np.float32)
    offset, scale = np.float32(ignition), np.float32(max_temp - ignition)
    return np.where(flame > np.float32(FLAME_THRESHOLD), offset + flame * scale,
                    np.float32(0.0)).astype(np.float32)


def write_cycles_file(cache_file, path, ignition, max_temp, pad=False):
    """``density`` and ``flame`` of ``cache_file`` and the derived ``temperature`` into
    ``path``; returns the grids' index-to-file matrix (all three share it). ``pad``: density
    and flame get a ring of active voxels of value PAD_VALUE (≈ 0) around their active box,
    so a renderer that draws the active box (the add-on) interpolates towards 0 past the
    outer voxel centres, as Cycles does (the temperature is left as it is)."""
    from preintegrated_volumes.blender import vdb
    openvdb = vdb.openvdb_module()
    grids = {}
    matrix = None
    for name in ("density", "flame"):
        values, origin, grid_matrix = vdb.read_dense(str(cache_file), name)
        if matrix is not None and not np.allclose(grid_matrix, matrix):
            raise ValueError("density and flame grids of the cache have different transforms")
        matrix = grid_matrix
        if pad:
            values = np.pad(values, 1, constant_values=PAD_VALUE)
            origin = np.asarray(origin) - 1
        grid = openvdb.FloatGrid()
        grid.copyFromArray(np.ascontiguousarray(values, dtype=np.float32),
                           ijk=tuple(int(v) for v in origin))
        grid.transform = openvdb.read(str(cache_file), name).transform
        grid.name = name
        grids[name] = (grid, values, origin)
    flame_grid, flame_values, flame_origin = grids["flame"]
    temperature = openvdb.FloatGrid()
    temperature.copyFromArray(flame_temperature_grid(flame_values, ignition, max_temp),
                              ijk=tuple(int(v) for v in flame_origin))
    temperature.transform = flame_grid.transform
    temperature.name = "temperature"
    openvdb.write(str(path), grids=[grids["density"][0], flame_grid, temperature])
    return matrix


def threshold_after_interpolation(material, ignition, max_temp):
    """A copy of the Principled Volume material whose temperature is computed from the
    interpolated ``flame`` attribute (1000 K × (ignition + flame·(max − ignition)) where
    flame > 0.01) instead of read from the per-voxel ``temperature`` grid: the add-on's
    order (map after interpolation), rendered by Cycles."""
    copy = material.copy()
    copy.name = material.name + " (flame → T after interpolation)"
    tree = copy.node_tree
    nodes, links = tree.nodes, tree.links
    node = principled_node(copy)
    node.inputs["Temperature Attribute"].default_value = ""
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = "flame"
    attribute.attribute_type = "GEOMETRY"

    def math(operation, a, b):
        m = nodes.new("ShaderNodeMath")
        m.operation = operation
        for socket, value in zip(m.inputs[:2], (a, b)):
            if isinstance(value, float):
                socket.default_value = value
            else:
                links.new(value, socket)
        return m.outputs[0]
    kelvin = math("MULTIPLY_ADD", attribute.outputs["Fac"], float(max_temp - ignition))
    kelvin.node.inputs[2].default_value = float(ignition)
    kelvin = math("MULTIPLY", kelvin, KELVIN_PER_UNIT)
    hot = math("GREATER_THAN", attribute.outputs["Fac"], FLAME_THRESHOLD)
    links.new(math("MULTIPLY", kelvin, hot), node.inputs["Temperature"])
    return copy


class FireScene:
    """The domain drawn by the add-on and its twin Volume object drawn by Cycles."""

    def __init__(self, folder, principled_density=None):
        import bpy
        from preintegrated_volumes.blender.ramp import emission_ramp
        self.folder = Path(folder)
        cache = self.folder / "cache"
        shutil.copytree(CACHE, cache)
        self.domain = fire_domain(cache)
        self.settings = next(m for m in self.domain.modifiers
                             if m.type == "FLUID").domain_settings
        bpy.context.view_layer.objects.active = self.domain
        if bpy.ops.piv.volume_enable() != {"FINISHED"}:
            raise RuntimeError("Use Pre-Integrated Display failed on the fire domain")
        self.volume = self.domain.data
        piv = self.volume.piv
        piv.scattering = False          # the no-scattering comparison (Color black below)
        if piv.emission_grid != "flame":
            raise RuntimeError(f"a fire domain's Emission Field is {piv.emission_grid!r}")
        ramp = emission_ramp(self.volume)
        self.defaults = {
            "grid": piv.grid_name, "value_range": [piv.value_min, piv.value_max],
            "extinction": piv.extinction, "colour_model": piv.colour_model,
            "technique": piv.technique, "classification": piv.classification,
            "sampling_rate": piv.sampling_rate, "emission_grid": piv.emission_grid,
            "emission_range": [piv.emission_value_min, piv.emission_value_max],
            "emission_strength": piv.emission_strength,
            "emission_ramp": [[round(e.position, 5), [round(c, 5) for c in e.color[:3]]]
                              for e in ramp.elements],
            "flame_ignition": self.settings.flame_ignition,
            "flame_max_temp": self.settings.flame_max_temp,
        }
        self.material = self.domain.active_material
        self.principled_defaults = principled_settings(self.material)
        set_no_scattering(self.material)
        if principled_density is not None:
            principled_node(self.material).inputs["Density"].default_value = principled_density
        self.principled = principled_settings(self.material)
        self.extinction = match_main_field(self.volume, self.principled["Density"])
        # Cycles' twin: a Volume object with the same grids on the domain's cells.
        self.cycles_volume = bpy.data.volumes.new("Cycles fire")
        self.cycles_volume.materials.append(self.material)
        self.cycles_volume.render.precision = "FULL"
        self.cycles_volume.render.clipping = 0.0
        self.cycles_obj = bpy.data.objects.new("Cycles fire", self.cycles_volume)
        bpy.context.scene.collection.objects.link(self.cycles_obj)
        self.threshold_after = threshold_after_interpolation(
            self.material, self.settings.flame_ignition, self.settings.flame_max_temp)
        self.files = {}
        self.frame = None
        self.twin_copied = False

    def twin_file(self, frame, padded):
        """The twin's file for ``frame`` (written once) and its world matrix."""
        key = (frame, padded)
        if key not in self.files:
            source = self.folder / "cache" / "data" / f"fluid_data_{frame:04d}.vdb"
            path = self.folder / f"twin_{'padded_' if padded else ''}{frame:04d}.vdb"
            matrix = write_cycles_file(source, path, self.settings.flame_ignition,
                                       self.settings.flame_max_temp, pad=padded)
            self.files[key] = (path, domain_cell_matrix(self.domain, frame, matrix))
        return self.files[key]

    def set_frame(self, frame):
        """Scene frame ``frame`` (the domain reads its cache file)."""
        import bpy
        bpy.context.scene.frame_set(frame)
        self.frame = frame

    def show(self, what):
        """What final renders see: "PIV" the domain, drawn by the add-on (Cycles would see
        its cube as uniform fog); "CYCLES" the twin Volume object with the domain's
        material; "CYCLES_AFTER" the same with the temperature mapped after interpolation;
        "TWIN_PIV" / "TWIN_PIV_PADDED" the twin (its grids padded by a voxel of ≈ 0)
        drawn by the add-on with the domain's settings."""
        import bpy
        from mathutils import Matrix
        self.domain.hide_render = what != "PIV"
        self.cycles_obj.hide_render = what == "PIV"
        path, matrix = self.twin_file(self.frame, what == "TWIN_PIV_PADDED")
        if self.cycles_volume.filepath != str(path):
            self.cycles_volume.filepath = str(path)
        self.cycles_obj.matrix_world = Matrix(matrix.tolist())
        self.cycles_volume.materials[0] = (self.threshold_after if what == "CYCLES_AFTER"
                                           else self.material)
        twin = self.cycles_volume.piv
        twin.enabled = what.startswith("TWIN_PIV")
        if twin.enabled and not self.twin_copied:
            copy_drawing_settings(self.volume, self.cycles_volume)
            self.twin_copied = True
        bpy.context.view_layer.update()


def copy_drawing_settings(source, target):
    """The add-on's settings and ramps of ``source`` onto ``target`` (the placement check)."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.grid_choice import quiet
    from preintegrated_volumes.blender.ramp import (emission_ramp, ensure_emission_ramp_node,
                                                    set_ramp_stops, volume_ramp)
    a, b = source.piv, target.piv
    with quiet():
        b.grid_name = a.grid_name
        b.emission_grid = a.emission_grid
    for name in ("value_min", "value_max", "emission_value_min", "emission_value_max",
                 "emission_strength", "technique", "classification", "sampling_rate",
                 "colour_model"):
        setattr(b, name, getattr(a, name))

    def stops(ramp):
        elements = sorted(ramp.elements, key=lambda e: e.position)
        return [e.position for e in elements], [tuple(e.color) for e in elements]
    obj = _objects_with(target)[0]
    api.set_ramp(obj, *stops(volume_ramp(source)), extinction=a.extinction)
    set_ramp_stops(ensure_emission_ramp_node(target).color_ramp, *stops(emission_ramp(source)))


# --------------------------------------------------------------------------- rendering

def render_piv(scene, resolution):
    """(pixels (H, W, 4) row 0 bottom, seconds of the render call, core Camera)."""
    import bpy
    from preintegrated_volumes.renderer.engine import LastRender
    scene.render.engine = "PIV_RENDER"
    scene.render.film_transparent = True
    scene.render.resolution_x = scene.render.resolution_y = resolution
    LastRender.pixels = None
    start = time.perf_counter()
    bpy.ops.render.render()
    seconds = time.perf_counter() - start
    if LastRender.pixels is None:
        raise RuntimeError("PIV_RENDER wrote no frame")
    return np.array(LastRender.pixels, dtype=np.float32), seconds, LastRender.camera


def timed(render, repeats):
    """First result and the median seconds of up to ``repeats`` calls (frames over
    REPEATS_BELOW_S are rendered once)."""
    pixels, seconds, *rest = render()
    times = [seconds]
    while seconds < REPEATS_BELOW_S and len(times) < repeats:
        _pixels, seconds, *_rest = render()
        times.append(seconds)
    return pixels, statistics.median(times), [round(t, 3) for t in times], rest


def cycles_render(scene, settings, resolution, folder):
    bp.apply_settings(scene, "CYCLES", settings)
    pixels, seconds = bp.render_frame(scene, resolution, folder)
    return pixels, seconds


def errors(a, b):
    found = bp.image_errors(a, b)
    return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in found.items()}


def measure_frame(fire, frame, args, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.blender.volume_source import load_object_data
    from preintegrated_volumes.core.reference_media import render_media
    scene = bpy.context.scene
    res = args.resolution
    row = {"frame": frame, "load_average_1min": br._load_average()}
    fire.set_frame(frame)
    fire.show("PIV")
    data = load_object_data(fire.domain)
    row["dense_box_voxels"] = list(data.scalar.shape)
    ours, row["piv_frame_s"], row["piv_frame_s_all"], (camera,) = timed(
        lambda: render_piv(scene, res), args.repeats)
    row["piv_frame_s"] = round(row["piv_frame_s"], 4)

    fire.show("CYCLES")
    settings = bp.cycles_settings(args.samples, True, args.step_rate, seed=frame)
    cycles, seconds = cycles_render(scene, settings, res, args.folder)
    row["cycles_frame_s"] = round(seconds, 3)
    row["cycles_settings"] = {k: settings[k] for k in ("samples", "volume_biased",
                                                       "volume_step_rate")}
    row["time_ratio_cycles_over_piv"] = round(row["cycles_frame_s"] / row["piv_frame_s"], 1)
    row.update({f"vs_cycles_{k}": v for k, v in errors(ours, cycles).items()})
    row["alpha_max_abs"] = round(float(np.max(np.abs(ours[..., 3] - cycles[..., 3]))), 6)
    row["peak_rgb_cycles"] = round(float(cycles[..., :3].max()), 4)
    row["peak_rgb_piv"] = round(float(ours[..., :3].max()), 4)
    images = {"piv": ours, "cycles": cycles}

    if args.diagnose:
        # Where the difference comes from, one cause at a time.
        fire.show("TWIN_PIV_PADDED")
        padded, _s, _c = render_piv(scene, res)
        row["placement_rmse"] = _rmse(padded, ours)
        row["padded_vs_cycles_rmse"] = _rmse(padded, cycles)
        if args.reference:
            # Cycles' model: its Principled Volume reads grids by stochastic trilinear
            # filtering (one voxel per sample, picked with the trilinear weights), so on
            # average it interpolates each voxel's emission, not the flame: the add-on's
            # two media, pre-classified, on the padded grids.
            start = time.perf_counter()
            _grid, media, _settings = rh._media_of(fire.cycles_obj)
            model = render_media(media, camera, classification="pre_classified")
            row["cycles_model_s"] = round(time.perf_counter() - start, 1)
            row["cycles_model_vs_cycles_rmse"] = _rmse(model, cycles)
        fire.show("CYCLES_AFTER")
        after, _s = cycles_render(scene, settings, res, args.folder)
        row["padded_vs_cycles_after_rmse"] = _rmse(padded, after)
        row["cycles_after_vs_cycles_rmse"] = _rmse(after, cycles)
        # Cycles' own error: half the step, a quarter of the samples (another seed).
        fire.show("CYCLES")
        finer = dict(settings, volume_step_rate=args.step_rate / 2.0)
        fewer = dict(settings, samples=max(args.samples // 4, 1), seed=frame + 100)
        fine, fine_s = cycles_render(scene, finer, res, args.folder)
        noisy, _s = cycles_render(scene, fewer, res, args.folder)
        row["cycles_half_step_rmse"] = _rmse(fine, cycles)
        row["cycles_half_step_frame_s"] = round(fine_s, 3)
        row["cycles_quarter_samples_rmse"] = _rmse(noisy, cycles)
        row["cycles_quarter_samples"] = fewer["samples"]
        fire.show("PIV")
    if args.reference:
        start = time.perf_counter()
        reference = rh.reference(fire.domain, camera)
        row["reference_s"] = round(time.perf_counter() - start, 1)
        row["piv_vs_reference_rmse"] = _rmse(ours, reference)
        row["reference_vs_cycles_rmse"] = _rmse(reference, cycles)
    log(f"  frame {frame:2d}: RMSE {row['vs_cycles_rmse']:.2e}, ΔE00 "
        f"{row['vs_cycles_ciede2000_mean']:.2f}/{row['vs_cycles_ciede2000_p95']:.2f}, "
        f"mean RGB ours/Cycles {row['vs_cycles_mean_rgb_ratio']:.3f}; add-on "
        f"{row['piv_frame_s']:.3f} s, Cycles {row['cycles_frame_s']:.1f} s"
        + "".join(f"; {label} {row[key]:.2e}" for key, label in DIAGNOSES if key in row))
    return row, images


DIAGNOSES = (  # (row key, what it compares), in the order they peel the difference off
    ("piv_vs_reference_rmse", "add-on vs its CPU reference"),
    ("reference_vs_cycles_rmse", "CPU reference vs Cycles"),
    ("placement_rmse", "placement check (twin vs domain, both add-on)"),
    ("padded_vs_cycles_rmse", "add-on, grids padded by a voxel of 0, vs Cycles"),
    ("padded_vs_cycles_after_rmse", "the same vs Cycles with T mapped after interpolation"),
    ("cycles_after_vs_cycles_rmse", "Cycles: T after vs before interpolation"),
    ("cycles_model_vs_cycles_rmse", "CPU reference, padded, emission interpolated per voxel "
                                    "(Cycles' model) vs Cycles"),
    ("cycles_half_step_rmse", "Cycles: half the step vs this"),
    ("cycles_quarter_samples_rmse", "Cycles: a quarter of the samples vs this"),
)


def _rmse(a, b):
    from preintegrated_volumes.core import metrics
    return round(metrics.rmse(a, b), 7)


# --------------------------------------------------------------------------- pictures

def srgb(linear):
    """Standard view transform: the sRGB curve of clipped linear values."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def display(pixels, background=DISPLAY_BACKGROUND):
    """Premultiplied linear RGBA (row 0 bottom) over a grey, as sRGB with row 0 on top."""
    over = pixels[..., :3] + background * (1.0 - pixels[..., 3:4])
    return srgb(over)[::-1]


def difference(a, b, gain=DIFFERENCE_GAIN):
    """|a − b| of the premultiplied linear RGB, × gain, as sRGB (row 0 on top)."""
    return srgb(np.abs(a[..., :3] - b[..., :3]) * gain)[::-1]


def panels(images, scale):
    row = [display(images["piv"]), display(images["cycles"]),
           difference(images["piv"], images["cycles"])]
    return [np.kron(p, np.ones((scale, scale, 1))) for p in row]


def write_pictures(rows, images, out_dir, resolution):
    """One PNG per frame and the combined one; returns their paths."""
    scale = max(1, math.ceil(240 / resolution))
    edge, gap, top, label_h = resolution * scale, 8, 30, 22
    titles = ("add-on (PIV_RENDER, defaults)", "Cycles, Principled Volume",
              f"|difference| × {DIFFERENCE_GAIN:g}")
    dark = (0.08, 0.08, 0.08)
    paths = []

    def sheet(frame_rows):
        height = top + len(frame_rows) * (edge + label_h + gap)
        width = 3 * edge + 4 * gap
        canvas = np.ones((height, width, 3), np.float32)
        texts = [(gap + i * (edge + gap) + edge / 2, 8, t, 14, dark, "centre")
                 for i, t in enumerate(titles)]
        for k, row in enumerate(frame_rows):
            y0 = top + k * (edge + label_h + gap)
            for i, panel in enumerate(panels(images[row["frame"]], scale)):
                x0 = gap + i * (edge + gap)
                canvas[y0:y0 + edge, x0:x0 + edge] = panel
            texts.append((gap, y0 + edge + 3,
                          f"frame {row['frame']}: RMSE {row['vs_cycles_rmse']:.2e}, ΔE00 mean "
                          f"{row['vs_cycles_ciede2000_mean']:.2f}; add-on "
                          f"{row['piv_frame_s']:.2f} s, Cycles {row['cycles_frame_s']:.1f} s",
                          13, dark, "left"))
        return canvas, texts

    for row in rows:
        path = out_dir / f"fire_frame_{row['frame']:04d}.png"
        plotting.save_png_with_text(*sheet([row]), path)
        paths.append(path)
    path = out_dir / "fire_vs_cycles.png"
    plotting.save_png_with_text(*sheet(rows), path)
    return [path] + paths


# --------------------------------------------------------------------------- report

WHAT_DIFFERS = """\
- **Where the emission is interpolated (most of the difference).** Cycles' Principled
  Volume reads its grids by stochastic trilinear filtering (`interp_stochastic` in
  Cycles' kernel: each shading sample reads one of the 8 neighbouring voxels, picked with
  its trilinear weight), so on average it interpolates every voxel's *emission*: the T⁴ of
  Stefan–Boltzmann and the flame threshold are applied per voxel. The add-on interpolates
  the flame and maps each point through its emission ramp (continuous classification,
  integrated over each segment by pre-integration). Inside the fire the two differ by
  T⁴'s curvature over a voxel (Cycles a little brighter); at the flame's edge Blender's
  temperature falls from at least 1500 K to 0 within one voxel, so Cycles' emission fades
  linearly to 0 there, while the add-on's stays near that of 1500 K until the interpolated
  flame itself drops to 0.01 (the add-on brighter: the bright rims of the difference image).
  Cycles alone changes by about the whole difference when its temperature is computed
  from the interpolated flame (an Attribute node, which reads the interpolated value), and
  the add-on's own two media pre-classified (each voxel classified, then interpolated) on
  the padded grids reproduce Cycles to its noise.
- **Grid boundary.** The add-on draws a grid's active bounding box, clamping the field to
  its edge voxels inside and drawing nothing outside; Cycles (like Blender's domain loader,
  whose grids span the whole domain) fades the field to the background 0 past the outer
  voxel centres. Where density or flame are not 0 on the box's faces (frame 1: the
  emitter's voxels are all active, density ≥ 0.36 and flame ≥ 0.68 on its faces) the
  add-on has a hard edge half a voxel out and Cycles a soft one a voxel wide. Padding the
  grids by one voxel of 0 removes it, but alone makes the match worse, since the flame's
  hard edge had hidden part of the emission the add-on adds at the flame's edge.
- **Negative blackbody channels.** Principled Volume does not clamp its blackbody colour
  (the Blackbody node does): below about 1900 K its blue emission is negative (-0.0059
  per unit at 1500 K beside red 0.298), so Cycles takes a little blue light away. A
  ColorRamp holds no negative colour, so the default ramp is 0 there.
- **Integration and noise.** The add-on against its converged CPU reference is its own
  discretisation (ray segments on the voxel planes and their midpoints, the table's
  resolution, two media combined per segment by their optical depths: `core/media.py`);
  Cycles' half-step and quarter-sample rows are its own. The emission ramp is piecewise
  linear in flame (16 stops, within 1e-3 of its peak of the continuous curve).
- **Resolution.** `flame`'s active box is smaller than `density`'s (frames 8 and 16);
  both renderers place it by index on the same voxels, so it costs nothing beyond the
  boundary rule (the flame is about 0 at its box's faces there).
"""


def write_markdown(report, path, image_names):
    s = report["settings"]
    lines = [
        "# Fire: the add-on beside Cycles' Principled Volume (real Mantaflow cache)",
        "",
        f"Created {report['created']} by `{report['command']}`; total "
        f"{report.get('wall_s', 0):.0f} s. Every time is a CPU time on this machine "
        f"({report.get('machine', {}).get('cpu_count', '?')} cores; the add-on on "
        f"{report.get('gpu', {}).get('renderer', '?').split(' (')[0]}, Cycles on its CPU "
        "device).",
        "",
        f"{s['resolution']}×{s['resolution']} pixels, frames "
        f"{', '.join(str(f) for f in s['frames'])} of `tests/data/mantaflow_fire_r40` (Quick "
        "Smoke, Smoke + Fire, resolution 40). Cycles: biased ray marching, "
        f"{s['samples']} samples, `volume_step_rate` {s['step_rate']:g}. RMSE: premultiplied "
        "linear RGB over black; ΔE00 over black (mean / 95th percentile).",
        "",
        f"![fire vs Cycles]({image_names[0]})",
        "",
        "Columns: the add-on at its fire-domain defaults, Cycles' Principled Volume, their "
        f"absolute difference × {DIFFERENCE_GAIN:g}; over a linear grey of "
        f"{DISPLAY_BACKGROUND:g}, Standard view transform.",
        "",
        "| frame | RMSE | ΔE00 mean | ΔE00 p95 | max abs | mean RGB ours/Cycles | alpha max abs "
        "| add-on s | Cycles s | Cycles/add-on time |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in report["frames"]:
        if row.get("status") != "ok":
            lines.append(f"| {row['frame']} | **failed**: {row.get('reason', '')[:80]} "
                         "| | | | | | | | |")
            continue
        lines.append(
            f"| {row['frame']} | {row['vs_cycles_rmse']:.2e} | "
            f"{row['vs_cycles_ciede2000_mean']:.2f} | {row['vs_cycles_ciede2000_p95']:.2f} | "
            f"{row['vs_cycles_max_abs_rgba']:.3f} | {row['vs_cycles_mean_rgb_ratio']:.3f} | "
            f"{row['alpha_max_abs']:.3f} | {row['piv_frame_s']:.3f} | "
            f"{row['cycles_frame_s']:.1f} | {row['time_ratio_cycles_over_piv']:.0f} |")
    lines.append("")
    extra = [r for r in report["frames"] if r.get("status") == "ok"
             and any(key in r for key, _label in DIAGNOSES)]
    if extra:
        lines += ["Where the difference comes from (RMSE, premultiplied linear RGB):", "",
                  "| comparison | " + " | ".join(f"frame {r['frame']}" for r in extra) + " |",
                  "|---|" + "---:|" * len(extra)]
        for key, label in DIAGNOSES:
            if any(key in r for r in extra):
                lines.append(f"| {label} | " + " | ".join(_fmt(r.get(key)) for r in extra)
                             + " |")
        lines += ["", "- *CPU reference*: `core.reference_media.render_media` of the add-on's "
                  "own two media (density absorbs, flame emits) at a fine step: the converged "
                  "image of the add-on's model, so *add-on vs reference* is the add-on's "
                  "discretisation and *reference vs Cycles* the difference of model (plus "
                  "Cycles' noise).",
                  "- *Placement*: the Cycles Volume object drawn by the add-on against the "
                  "domain drawn by the add-on; 0 when the twin sits on the domain's cells.",
                  "- *Padded*: the twin's density and flame grids with one more ring of active "
                  f"voxels of value {PAD_VALUE:g} (0 for every purpose), so the add-on's box "
                  "ends a voxel further out and its field fades to 0 past the outer voxel "
                  "centres, as Cycles' does: the boundary rule removed.",
                  "- *T after interpolation*: Cycles with the temperature computed from the "
                  "interpolated flame (an Attribute node `flame` and Math nodes into "
                  "Temperature: the add-on's order) instead of read from Blender's per-voxel "
                  "temperature grid.",
                  "- *Cycles' model*: Cycles' Principled Volume reads its grids by "
                  "stochastic trilinear filtering (`interp_stochastic`: each sample takes one "
                  "of the 8 voxels with its trilinear weight), so its expected emission is "
                  "the trilinear interpolation of each voxel's emission, and only the "
                  "Attribute node read above interpolates the value itself. The CPU "
                  "reference of the add-on's media on the padded grids with "
                  "`classification=\"pre_classified\"` (each voxel classified, then "
                  "interpolated) is that model.",
                  "- *Half the step*, *a quarter of the samples*: Cycles' own discretisation "
                  "and noise, against the frame of the main table.", ""]
    d, p = report["defaults"], report["principled"]
    lines += [
        "## The model each renders",
        "",
        f"- Principled Volume (Quick Smoke's material; Color set to black): Density "
        f"{p['Density']:g} × `{p['Density Attribute']}`, Blackbody Intensity "
        f"{p['Blackbody Intensity']:g}, Temperature {p['Temperature']:g} K × "
        f"`{p['Temperature Attribute']}`, where the domain's `temperature` = "
        f"{d['flame_ignition']:g} + flame × ({d['flame_max_temp']:g} − "
        f"{d['flame_ignition']:g}) for flame > {FLAME_THRESHOLD:g}, else 0 (Blender's "
        "`temperature_grid`, 1 = 1000 K): emission per unit = σ_SB·1e-6/π · T⁴ · "
        "Blackbody(T).",
        f"- The add-on, *Use Pre-Integrated Display* defaults: grid `{d['grid']}` over "
        f"{d['value_range'][0]:.4g} … {d['value_range'][1]:.4g}, Emission Field "
        f"`{d['emission_grid']}` over {d['emission_range'][0]:.4g} … "
        f"{d['emission_range'][1]:.4g}, strength {d['emission_strength']:g}, its default "
        f"ramp ({len(d['emission_ramp'])} stops: black to flame {FLAME_THRESHOLD:g}, then "
        "Principled Volume's emission at Blackbody Intensity 1 for the domain's flame "
        f"temperatures, up to {max(max(c) for _p, c in d['emission_ramp']):.3g} per unit); "
        f"{d['technique']}, {d['classification']}, "
        f"{d['sampling_rate']:g} segment per voxel. Main field set to the no-scattering "
        f"absorber: black ramp, extinction {report['extinction']:.4g} "
        f"(= Density × {d['value_range'][1]:.4g}); its own default is a white τ·c ramp of "
        f"extinction {d['extinction']:g}.",
        "",
        "## What differs and why",
        "",
        WHAT_DIFFERS,
    ]
    path.write_text("\n".join(lines), encoding="utf-8")


def _fmt(value, spec=".2e"):
    return "–" if value is None else format(value, spec)


# --------------------------------------------------------------------------- main

DEFAULTS = dict(resolution=160, frames=FRAMES, samples=256, step_rate=0.25, repeats=3,
                reference=True, diagnose=True, out="out/bench")
QUICK = dict(resolution=64, frames=FRAMES, samples=32, step_rate=0.5, repeats=1,
             reference=False, diagnose=False, out="out/bench/quick")


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: 64x64, 32 samples at half-voxel steps, no reference "
                             "or diagnosis rows")
    parser.add_argument("--resolution", type=int, help="frame edge in pixels (160)")
    parser.add_argument("--frames", help="comma list of cache frames (1,8,16)")
    parser.add_argument("--samples", type=int, help="Cycles samples per pixel (256)")
    parser.add_argument("--step-rate", type=float, dest="step_rate",
                        help="Cycles volume_step_rate, voxels per step (0.25)")
    parser.add_argument("--repeats", type=int, help="add-on frames timed per row (3)")
    parser.add_argument("--no-reference", dest="reference", action="store_false",
                        default=None, help="skip the CPU reference of the add-on's model")
    parser.add_argument("--no-diagnosis", dest="diagnose", action="store_false",
                        default=None, help="skip the renders that take the difference apart "
                                           "(padded grids, T after interpolation, Cycles' "
                                           "convergence)")
    parser.add_argument("--out", help="output folder (default out/bench, quick: out/bench/quick)")
    args = parser.parse_args(argv)
    base = QUICK if args.quick else DEFAULTS
    args.out_given = args.out is not None
    if args.frames:
        args.frames = tuple(int(f) for f in args.frames.split(","))
    for key, value in base.items():
        if getattr(args, key, None) is None:
            setattr(args, key, value)
    bad = [f for f in args.frames if not CACHE_FRAMES[0] <= f <= CACHE_FRAMES[1]]
    if bad:
        parser.error(f"frames {bad} are outside the cache's {CACHE_FRAMES}")
    return args


def measure(args, log=print):
    """Every frame of ``args`` in the current session (the add-on registered): the report
    without the outputs, and the images by frame."""
    import bpy
    report = {
        "benchmark": "fire: the add-on's fire-domain defaults beside Cycles' Principled Volume",
        "created": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "quick": bool(args.quick),
        "settings": {"resolution": args.resolution, "frames": list(args.frames),
                     "samples": args.samples, "step_rate": args.step_rate,
                     "repeats": args.repeats, "common": bp.COMMON_SETTINGS,
                     "camera": {"eye": CAMERA_EYE, "target": CAMERA_TARGET,
                                "lens_mm": CAMERA_LENS}},
        "load_average_1min_start": br._load_average(),
        "blender": {"version": bpy.app.version_string},
        "machine": br.machine_info(),
    }
    started = time.perf_counter()
    images = {}
    with tempfile.TemporaryDirectory(prefix="piv_fire_") as folder:
        import render_helpers as rh
        args.folder = folder
        fire = FireScene(folder)
        report["defaults"] = fire.defaults
        report["principled_quick_smoke"] = fire.principled_defaults
        report["principled"] = fire.principled
        report["extinction"] = fire.extinction
        rh.place_camera(CAMERA_EYE, target=CAMERA_TARGET, lens=CAMERA_LENS)
        scene = bpy.context.scene
        scene.render.resolution_percentage = 100
        # Warm-up per engine: shaders and tables, Cycles' kernels.
        fire.set_frame(args.frames[0])
        fire.show("PIV")
        render_piv(scene, 16)
        report["gpu"] = br.gpu_info()
        fire.show("CYCLES")
        cycles_render(scene, bp.cycles_settings(1, True, 1.0), 16, folder)
        report["frames"] = []
        for frame in args.frames:
            try:
                row, frame_images = measure_frame(fire, frame, args, log)
                row["status"] = "ok"
                images[frame] = frame_images
            except Exception as error:  # noqa: BLE001 - record it, keep going
                row = {"frame": frame, "status": "failed",
                       "reason": f"{type(error).__name__}: {error}",
                       "traceback": traceback.format_exc(limit=8)}
                log(f"  frame {frame}: FAILED {row['reason']}")
            report["frames"].append(row)
    report["load_average_1min_end"] = br._load_average()
    report["wall_s"] = round(time.perf_counter() - started, 1)
    return report, images


def write_outputs(report, images, out_dir):
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [r for r in report["frames"] if r.get("status") == "ok"]
    pictures = write_pictures(rows, images, out_dir, report["settings"]["resolution"]) \
        if rows else []
    report["outputs"] = [p.name for p in pictures]
    json_path, md_path = out_dir / "fire_vs_cycles.json", out_dir / "fire_vs_cycles.md"
    json_path.write_text(json.dumps(report, indent=1), encoding="utf-8")
    write_markdown(report, md_path, report["outputs"] or ["(no image)"])
    return [json_path, md_path, *pictures]


def run(args, register=True):
    import bpy
    from addon_loader import load_addon

    def log(message):
        print(message, flush=True)

    addon = load_addon()
    if register:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        addon.register()
    try:
        return measure(args, log)
    finally:
        if register:
            addon.unregister()


def main(argv=None):
    args = parse_args(argv)
    out_dir = Path(args.out)
    if not out_dir.is_absolute():
        out_dir = (Path.cwd() if args.out_given else REPO_ROOT) / out_dir
    report, images = run(args)
    paths = write_outputs(report, images, out_dir)
    failed = sum(r.get("status") != "ok" for r in report["frames"])
    for row in report["frames"]:
        if row.get("status") == "ok":
            print(f"frame {row['frame']:2d}: RMSE {row['vs_cycles_rmse']:.2e}  add-on "
                  f"{row['piv_frame_s']:.3f} s  Cycles {row['cycles_frame_s']:.1f} s  "
                  f"(×{row['time_ratio_cycles_over_piv']:.0f})")
    print(f"{len(report['frames'])} frames ({failed} failed) in {report['wall_s']:.0f} s; "
          "times are CPU times on this machine")
    for p in paths:
        print(f"wrote {p}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

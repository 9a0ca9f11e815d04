# SPDX-License-Identifier: GPL-3.0-or-later
"""Renderer benchmark (docs/design.md §8): frame time against error.

For each volume size (16³, 64³, 256³) × technique × classification × sampling rate
(0.5, 1, 2, 4 samples or slabs per voxel) it renders a 512×512 frame through the add-on's
render engine ``PIV_RENDER`` and records

- frame ms: the median of ``--repeats`` frames (``LastRender.frame_ms``: target set-up, draw
  and read-back of the float image) after one warm-up frame that absorbs the VDB read, the
  texture uploads, the shader compile and the table bake (the bake is reported on its own);
- error against a converged CPU reference (``core.reference``, same camera): RMSE of the
  premultiplied linear RGB (over black), CIEDE2000 mean and 95th percentile (colour-science).

The scene is the paper's Fig. 10 case scaled to each size: ``fields.spherical_harmonic(n)``
(the same continuous Legendre field, generated at n³ voxel centres) in a box of edge 2 world
units, the random 24-stop ``fields.random_high_frequency_ramp(seed=0)``, extinction 4 per
world unit, perspective camera at (0.3, -4.5, 0.8) looking at the centre, 50 mm lens. The
world-space image is the same at every size, so a sampling rate of r per voxel is r·n
samples across the box: larger volumes are sampled more densely in world space.

Without a GPU the "GPU" is Mesa llvmpipe (OpenGL rasterised on the CPU); frame times are
then CPU-rasteriser times on this machine, and they are disturbed by anything else running
on it (the 1-minute load average is recorded per row).

Run ``.venv/bin/python bench/bench_renderer.py`` (``make bench`` runs it through
``bench/run_all.py``); ``--quick`` for a smoke run; ``--from-json FILE`` re-writes the
Markdown and the plot from an earlier ``renderer.json`` without rendering.
Outputs in ``--out`` (default ``out/bench``; ``out/bench/quick`` with ``--quick``):
``renderer.json``, ``renderer.md``, ``error_vs_time.png``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(HERE))

from plotting import Canvas, decades, save_png_with_text, tick_label  # noqa: E402

TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")
ALL_TECHNIQUES = ("RAYCAST", "RAYCAST_UNSPLIT", "RAYCAST_FIXED", "VIEW_SLABS", "OBJECT_SLABS")
# Bench names that are a technique plus a setting: the ray caster's default samples end on
# voxel-centre planes (``ray_samples = VOXEL_PLANES``) and, pre-integrated, are split at their
# midpoints (``split_segments``); RAYCAST_UNSPLIT is the same without the split (the ray
# caster before it), RAYCAST_FIXED its fixed-step option. (technique, ray_samples, split)
VARIANTS = {"RAYCAST": ("RAYCAST", "VOXEL_PLANES", True),
            "RAYCAST_UNSPLIT": ("RAYCAST", "VOXEL_PLANES", False),
            "RAYCAST_FIXED": ("RAYCAST", "RAY", True)}
CLASSIFICATIONS = ("PRE_CLASSIFIED", "POST_CLASSIFIED", "PRE_INTEGRATED")
SHORT = {"RAYCAST": "ray caster", "RAYCAST_UNSPLIT": "ray caster, unsplit",
         "RAYCAST_FIXED": "ray caster, fixed steps",
         "VIEW_SLABS": "view slabs", "OBJECT_SLABS": "object slabs",
         "PRE_CLASSIFIED": "pre-classified", "POST_CLASSIFIED": "post-classified",
         "PRE_INTEGRATED": "pre-integrated"}

# Scene (Fig. 10 framing, box edge 2 world units at every size).
BOX_EDGE = 2.0
EXTINCTION = 4.0
RAMP_SEED, RAMP_STOPS = 0, 24
EYE, LENS = (0.3, -4.5, 0.8), 50.0

# Reference: the image at REFERENCE_STEP / 2 is the reference; its change from the image at
# REFERENCE_STEP is recorded as its convergence. World units (1/512 = 1/64 voxel at 16³,
# 1/16 at 64³, 1/4 at 256³: the ramp, not the voxel, sets the frequency of the integrand).
REFERENCE_STEP = 1.0 / 512.0

DEFAULTS = dict(sizes=(16, 64, 256), rates=(0.5, 1.0, 2.0, 4.0), repeats=3, resolution=512,
                error_resolution=None, reference_step=REFERENCE_STEP, out="out/bench")
QUICK = dict(sizes=(16, 64), rates=(1.0, 4.0), repeats=1, resolution=512,
             error_resolution=128, reference_step=1.0 / 256.0, out="out/bench/quick")


# --------------------------------------------------------------------------- arguments

def _floats(text):
    return tuple(float(v) for v in text.replace(",", " ").split())


def _ints(text):
    return tuple(int(v) for v in text.replace(",", " ").split())


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=_ints, help="volume edges in voxels (default 16,64,256)")
    parser.add_argument("--rates", type=_floats, help="samples per voxel (default 0.5,1,2,4)")
    parser.add_argument("--repeats", type=int, help="timed frames per row after the warm-up "
                        "(default 3)")
    parser.add_argument("--resolution", type=int, help="timed frame edge in pixels (512)")
    parser.add_argument("--error-resolution", type=int, help="edge of the frame the error is "
                        "measured on (default: the timed frame itself)")
    parser.add_argument("--reference-step", type=float, help="reference step in world units; "
                        "the reference is rendered at half of it (default 1/512)")
    parser.add_argument("--techniques", help="comma list of RAYCAST, RAYCAST_UNSPLIT (no "
                        "midpoint split), RAYCAST_FIXED, VIEW_SLABS, "
                        "OBJECT_SLABS (default RAYCAST,VIEW_SLABS,OBJECT_SLABS)")
    parser.add_argument("--fixed-step-raycaster", action="store_true",
                        help="add RAYCAST_FIXED: the ray caster with ray_samples = RAY "
                        "(about +2 min on the full run)")
    parser.add_argument("--classifications", help="comma list (default all)")
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: 16³ and 64³, rates 1 and 4, 1 repeat, error at 128²")
    parser.add_argument("--out", help="output folder (default out/bench, quick: out/bench/quick)")
    parser.add_argument("--from-json", help="only re-write renderer.md and the plot from this "
                        "renderer.json")
    args = parser.parse_args(argv)
    base = QUICK if args.quick else DEFAULTS
    args.out_given = args.out is not None
    for key, value in base.items():
        if getattr(args, key, None) is None:
            setattr(args, key, value)
    if args.error_resolution is None:
        args.error_resolution = args.resolution
    args.techniques = tuple(args.techniques.split(",")) if args.techniques else TECHNIQUES
    if args.fixed_step_raycaster and "RAYCAST_FIXED" not in args.techniques:
        args.techniques = tuple(t for t in ALL_TECHNIQUES
                                if t in args.techniques or t == "RAYCAST_FIXED")
    unknown = set(args.techniques) - set(ALL_TECHNIQUES)
    if unknown:
        parser.error(f"unknown technique(s) {sorted(unknown)}")
    args.classifications = (tuple(args.classifications.split(","))
                            if args.classifications else CLASSIFICATIONS)
    return args


# --------------------------------------------------------------------------- machine info

def machine_info():
    info = {"python": platform.python_version(), "platform": platform.platform(),
            "cpu_count": os.cpu_count(), "numpy": np.__version__}
    try:
        with open("/proc/cpuinfo") as handle:
            models = [line.split(":", 1)[1].strip() for line in handle
                      if line.startswith("model name")]
        info["cpu"] = models[0] if models else platform.processor()
    except OSError:
        info["cpu"] = platform.processor()
    try:
        with open("/proc/meminfo") as handle:
            total_kb = int(handle.readline().split()[1])
        info["memory_gib"] = round(total_kb / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    for variable in ("LP_NUM_THREADS", "GALLIUM_DRIVER", "MESA_GL_VERSION_OVERRIDE"):
        if variable in os.environ:
            info[variable] = os.environ[variable]
    try:
        import colour  # noqa: F401  (version only)
        info["colour_science"] = colour.__version__
    except Exception:  # noqa: BLE001 - informational
        pass
    info["git"] = git_info()
    return info


def git_info():
    """Commit and whether the checkout differs from it (read-only git calls)."""
    def git(*args):
        return subprocess.run(["git", "--no-optional-locks", *args], cwd=REPO_ROOT,
                              capture_output=True, text=True, timeout=20).stdout.strip()
    exported = os.environ.get("PIV_SOURCE_COMMIT")  # a tree exported with `git archive`
    if exported:
        return {"commit": exported, "modified_renderer_files": [],
                "source": "exported tree (PIV_SOURCE_COMMIT)"}
    try:
        commit = git("rev-parse", "HEAD")
        changed = [line[3:] for line in git("status", "--porcelain").splitlines()
                   if line[3:].startswith(("renderer/", "gpu_shaders/", "core/"))]
        return {"commit": commit or None, "modified_renderer_files": changed}
    except Exception:  # noqa: BLE001 - not a git checkout (an installed extension)
        return {"commit": None}


def gpu_info():
    """``gpu.platform`` strings, read inside a render engine's GPU context."""
    import bpy

    class PIV_BENCH_INFO(bpy.types.RenderEngine):
        bl_idname = "PIV_BENCH_INFO"
        bl_label = "PIV benchmark GPU info"
        bl_use_gpu_context = True
        found = {}

        def render(self, depsgraph):
            import gpu
            found = type(self).found
            for key in ("vendor", "renderer", "version", "backend_type", "device_type"):
                try:
                    found[key] = str(getattr(gpu.platform, f"{key}_get")())
                except Exception as error:  # noqa: BLE001 - older/newer Blender
                    found[key] = f"unavailable ({error})"
            try:
                found["max_texture_size"] = gpu.capabilities.max_texture_size_get()
                found["max_3d_texture_size"] = gpu.capabilities.max_texture_3d_size_get()
            except Exception:  # noqa: BLE001
                pass
            scene = depsgraph.scene
            result = self.begin_result(0, 0, scene.render.resolution_x, scene.render.resolution_y)
            self.end_result(result)

    import render_helpers as rh
    bpy.utils.register_class(PIV_BENCH_INFO)
    scene = bpy.context.scene
    rh.ensure_camera(scene)  # Blender will not render without one
    saved = (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y)
    try:
        scene.render.engine = PIV_BENCH_INFO.bl_idname
        scene.render.resolution_x = scene.render.resolution_y = 4
        bpy.ops.render.render()
    except Exception as error:  # noqa: BLE001
        PIV_BENCH_INFO.found["error"] = str(error)
    finally:
        scene.render.engine, scene.render.resolution_x, scene.render.resolution_y = saved
        bpy.utils.unregister_class(PIV_BENCH_INFO)
    info = dict(PIV_BENCH_INFO.found)
    renderer = info.get("renderer", "").lower()
    info["software_rasteriser"] = any(name in renderer for name in ("llvmpipe", "softpipe",
                                                                    "swrast", "lavapipe"))
    return info


# --------------------------------------------------------------------------- measuring

def _load_average():
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def side_by_side_run(name, argv_fields, measure, write_markdown, out):
    """The frame of the side-by-side benchmarks (bench_split, bench_media, bench_lit): the
    add-on registered in a factory-empty session, a report with when, the command, the GPU
    and the load average around ``measure(report)`` (which fills it in), then
    ``<out>/<name>.json`` and ``<name>.md`` (``write_markdown(report, path)``)."""
    import bpy
    from addon_loader import load_addon
    out.mkdir(parents=True, exist_ok=True)
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    report = {"created": _dt.datetime.now().isoformat(timespec="seconds"),
              "command": " ".join([Path(sys.executable).name, *sys.argv]), **argv_fields,
              "load_average_1min_start": _load_average()}
    try:
        report["gpu"] = gpu_info()
        measure(report)
    finally:
        addon.unregister()
    report["load_average_1min_end"] = _load_average()
    (out / f"{name}.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    write_markdown(report, out / f"{name}.md")
    print(f"wrote {out / (name + '.json')}\nwrote {out / (name + '.md')}")
    return report


def reference_images(obj, camera, step, with_model=True):
    """(reference at step/2, convergence dict, pre-classified model reference or None)."""
    from preintegrated_volumes.core.reference import render_reference
    from preintegrated_volumes.core.volume import VolumeGrid
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    from preintegrated_volumes.blender.volume_source import load_object_data
    from preintegrated_volumes.core import metrics
    data = load_object_data(obj)
    grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size,
                      object_matrix=np.array(obj.matrix_world, dtype=np.float64))
    tf = volume_transfer_function(obj.data)
    timings = {}
    start = time.perf_counter()
    coarse = render_reference(grid, tf, camera, step=step)
    timings["coarse_s"] = time.perf_counter() - start
    start = time.perf_counter()
    fine = render_reference(grid, tf, camera, step=step / 2.0)
    timings["fine_s"] = time.perf_counter() - start
    voxel = float(min(data.voxel_size))
    convergence = {
        "resolution": [camera.width, camera.height],
        "step_world": step / 2.0,
        "step_voxels": step / 2.0 / voxel,
        "halving_measured": f"step {step:.6g} -> {step / 2:.6g} world units",
        "max_abs_change_rgba": metrics.max_abs(coarse, fine),
        "rmse_change_rgb": metrics.rmse(coarse, fine),
        "ciede2000_mean_change": metrics.ciede2000_stats(coarse, fine)[0],
        "note": "the reference is the finer image; with the midpoint rule's second order its "
                "own error is about a third of the change",
        **{key: round(value, 2) for key, value in timings.items()},
    }
    model = None
    if with_model:
        start = time.perf_counter()
        model = render_reference(grid, tf, camera, step=step, classification="pre_classified")
        convergence["preclassified_model_s"] = round(time.perf_counter() - start, 2)
    return fine, convergence, model


class Infeasible(Exception):
    """A row this version of the add-on cannot render (recorded, not dropped)."""


def set_row(obj, technique, classification, rate):
    piv = obj.data.piv
    base, ray_samples, split = VARIANTS.get(technique, (technique, None, True))
    if base == "RAYCAST":
        if hasattr(piv, "ray_samples"):
            piv.ray_samples = ray_samples
        elif ray_samples != "VOXEL_PLANES":
            raise Infeasible("this version of the add-on has no ray_samples setting "
                             "(its ray caster has only one sampling)")
    if hasattr(piv, "split_segments"):
        piv.split_segments = split
    elif not split:
        raise Infeasible("this version of the add-on has no split_segments setting "
                         "(its ray caster never splits)")
    piv.technique, piv.classification, piv.sampling_rate = base, classification, rate


def volume_settings(obj):
    """The volume's PIV settings that shape a frame (for the JSON)."""
    piv = obj.data.piv
    names = ("technique", "classification", "sampling_rate", "table_size", "table_method",
             "ray_samples", "split_segments", "jitter", "mode", "shading", "extinction",
             "colour_model", "value_min", "value_max")
    return {name: getattr(piv, name) for name in names if hasattr(piv, name)}


def slab_info():
    """Slab count / segment count of the last frame's plan (internal, best effort)."""
    try:
        from preintegrated_volumes.renderer import resources
        entry = next(iter(resources.cache._entries.values()))
        plan = entry.plan
        found = {"slab_count": int(plan.slab_count), "max_segments": int(plan.max_segments),
                 "table_lengths": int(entry.table_lengths.count) if entry.table_lengths else 0}
        if getattr(entry, "table_size", None):
            found["table_size_used"] = int(entry.table_size)
        return found
    except Exception:  # noqa: BLE001
        return {}


def ciede2000_stats(image, reference):
    """``metrics.ciede2000_stats`` computed only where the pixels differ.

    Identical pixels have ΔE00 = 0 exactly, so the mean and 95th percentile over all pixels
    are unchanged; the background around the box then costs nothing (the colour-science
    ΔE00 is ~2 µs a pixel, 0.5 s for 512²)."""
    from preintegrated_volumes.core import metrics
    differ = np.any(image != reference, axis=-1)
    if differ.all():
        return metrics.ciede2000_stats(image, reference)
    delta = np.zeros(differ.shape, dtype=np.float64)
    if differ.any():
        delta[differ] = metrics.ciede2000(image[differ][None], reference[differ][None]).ravel()
    return float(np.mean(delta)), float(np.percentile(delta, 95.0))


def measure_row(obj, technique, classification, rate, args, reference, model, check=False):
    import render_helpers as rh
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.renderer.engine import LastRender
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    row = {"technique": technique, "classification": classification, "sampling_rate": rate,
           "status": "ok", "load_average_1min": _load_average()}
    set_row(obj, technique, classification, rate)
    size = args.resolution
    start = time.perf_counter()
    rh.render(size, size)
    row["warmup_ms"] = LastRender.frame_ms
    row["table_bake_ms"] = (FrameStats.table_bake_ms if classification == "PRE_INTEGRATED"
                            else None)
    row["warnings"] = list(FrameStats.warnings)
    times, calls, pixels = [], [], None
    for _ in range(args.repeats):
        call_start = time.perf_counter()
        pixels, _camera = rh.render(size, size)
        calls.append((time.perf_counter() - call_start) * 1000.0)
        times.append(LastRender.frame_ms)
    row["frame_ms_all"] = [round(t, 2) for t in times]
    row["render_call_ms"] = statistics.median(calls)
    row["frame_ms"] = statistics.median(times)
    row["frame_ms_min"], row["frame_ms_max"] = min(times), max(times)
    row.update(slab_info())
    if args.error_resolution != size or pixels is None:
        pixels, _camera = rh.render(args.error_resolution, args.error_resolution)
    row["rmse"] = metrics.rmse(pixels, reference)
    row["ciede2000_mean"], row["ciede2000_p95"] = ciede2000_stats(pixels, reference)
    if check:  # once per size: the shortcut equals the full computation
        full = metrics.ciede2000_stats(pixels, reference)
        row["ciede2000_shortcut_check"] = max(abs(full[0] - row["ciede2000_mean"]),
                                              abs(full[1] - row["ciede2000_p95"]))
    row["max_abs_rgba"] = metrics.max_abs(pixels, reference)
    if model is not None and classification == "PRE_CLASSIFIED":
        row["rmse_vs_preclassified_model"] = metrics.rmse(pixels, model)
    row["row_s"] = round(time.perf_counter() - start, 2)
    return row


def run_size(n, args, log):
    import bpy
    import render_helpers as rh
    from preintegrated_volumes.core import fields
    from preintegrated_volumes.renderer.engine import LastRender
    from preintegrated_volumes.blender import volume_source
    from preintegrated_volumes.blender.frame_files import frame_file

    size_start = time.perf_counter()
    positions, rgba = fields.random_high_frequency_ramp(seed=RAMP_SEED, stops=RAMP_STOPS)
    start = time.perf_counter()
    field = fields.spherical_harmonic(n)
    obj = rh.add_volume(field, voxel_size=BOX_EDGE / n, ramp=(positions, rgba),
                        extinction=EXTINCTION)
    del field
    setup_s = time.perf_counter() - start
    rh.place_camera(EYE, lens=LENS)
    info = {"size": n, "voxel_size": BOX_EDGE / n, "setup_s": round(setup_s, 2)}
    rows = []
    try:
        # The camera of a frame at the error resolution (the same for every row).
        obj.data.piv.technique, obj.data.piv.classification = "RAYCAST", "POST_CLASSIFIED"
        rh.render(args.error_resolution, args.error_resolution)
        camera = LastRender.camera
        info["volume_settings_defaults"] = volume_settings(obj)
        start = time.perf_counter()
        reference, convergence, model = reference_images(
            obj, camera, args.reference_step, with_model="PRE_CLASSIFIED" in args.classifications)
        info["reference"] = convergence
        info["reference_s"] = round(time.perf_counter() - start, 2)
        log(f"  {n}³ reference {args.error_resolution}² at step {args.reference_step / 2:.3g} "
            f"world ({convergence['step_voxels']:.3g} voxel): {info['reference_s']:.0f} s, "
            f"max change on halving {convergence['max_abs_change_rgba']:.2e}")
        for technique in args.techniques:
            for classification in args.classifications:
                for rate in args.rates:
                    try:
                        row = measure_row(obj, technique, classification, rate, args,
                                          reference, model, check=not rows)
                    except Infeasible as error:
                        row = {"technique": technique, "classification": classification,
                               "sampling_rate": rate, "status": "infeasible",
                               "reason": str(error)}
                    except Exception as error:  # noqa: BLE001 - record, keep going
                        row = {"technique": technique, "classification": classification,
                               "sampling_rate": rate, "status": "failed",
                               "reason": f"{type(error).__name__}: {error}",
                               "traceback": traceback.format_exc(limit=6)}
                    row["size"] = n
                    rows.append(row)
                    if row["status"] == "ok":
                        log(f"  {n:>3}³ {technique:<13} {classification:<15} rate {rate:<4g} "
                            f"{row['frame_ms']:8.1f} ms  RMSE {row['rmse']:.2e}  "
                            f"ΔE00 {row['ciede2000_mean']:.2f}/{row['ciede2000_p95']:.2f}")
                    else:
                        log(f"  {n:>3}³ {technique:<13} {classification:<15} rate {rate:<4g} "
                            f"{row['status'].upper()}: {row['reason']}")
    finally:
        volume = obj.data
        path = frame_file(obj)
        bpy.data.objects.remove(obj)
        bpy.data.volumes.remove(volume)
        bpy.context.view_layer.update()  # the depsgraph handler frees the GPU textures
        volume_source.forget()
        if path and os.path.exists(path):
            os.remove(path)  # our generated VDB (64 MiB at 256³)
    info["size_s"] = round(time.perf_counter() - size_start, 1)
    return rows, info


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
        "benchmark": "renderer: frame time and error per size x technique x classification x rate",
        "created": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "quick": bool(args.quick),
        "settings": {
            "sizes": list(args.sizes), "rates": list(args.rates), "repeats": args.repeats,
            "techniques": list(args.techniques), "classifications": list(args.classifications),
            "timing_resolution": [args.resolution, args.resolution],
            "error_resolution": [args.error_resolution, args.error_resolution],
            "reference_step_world": args.reference_step / 2.0,
            "scene": {"field": "core.fields.spherical_harmonic(n) (l=4, m=3)",
                      "box_edge_world": BOX_EDGE, "voxel_size": f"{BOX_EDGE}/n",
                      "ramp": f"core.fields.random_high_frequency_ramp(seed={RAMP_SEED}, "
                              f"stops={RAMP_STOPS})",
                      "extinction_per_world_unit": EXTINCTION, "camera_eye": list(EYE),
                      "camera_target": [0, 0, 0], "lens_mm": LENS, "film": "transparent",
                      "error_background": "black (premultiplied RGB)"},
            "frame_ms": "PIV_RENDER LastRender.frame_ms: render-target set-up, clear, draw and "
                        "read-back of the RGBA32F image; median of the repeats after one "
                        "warm-up frame (VDB read, uploads, shader compile, table bake)",
        },
        "load_average_1min_start": _load_average(),
    }
    try:
        import bpy as _bpy
        report["blender"] = {"version": _bpy.app.version_string,
                             "build_hash": _bpy.app.build_hash.decode(errors="replace")
                             if isinstance(_bpy.app.build_hash, bytes) else str(_bpy.app.build_hash)}
        report["machine"] = machine_info()
        report["gpu"] = gpu_info()
        gpu_name = report["gpu"].get("renderer", "?")
        log(f"GPU: {gpu_name}" + ("  (software rasteriser: frame times are CPU times)"
                                  if report["gpu"]["software_rasteriser"] else ""))
        rows, sizes = [], {}
        for n in args.sizes:
            log(f"{n}³ voxels:")
            size_rows, info = run_size(n, args, log)
            rows.extend(size_rows)
            sizes[str(n)] = info
        report["rows"] = rows
        report["sizes"] = sizes
    finally:
        addon.unregister()
    report["load_average_1min_end"] = _load_average()
    report["wall_s"] = round(time.perf_counter() - started, 1)
    return report


# --------------------------------------------------------------------------- Markdown

def _fmt(value, spec):
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else format(value, spec)


def write_markdown(report, path, png_name, text_drawn):
    settings = report["settings"]
    gpu = report.get("gpu", {})
    machine = report.get("machine", {})
    timing_res = "×".join(map(str, settings["timing_resolution"]))
    error_res = "×".join(map(str, settings["error_resolution"]))
    lines = [
        "# Renderer benchmark: frame time against error",
        "",
        f"Created {report['created']} by `{report['command']}`; total {report['wall_s']:.0f} s.",
        "",
        f"- GPU: **{gpu.get('renderer', '?')}** ({gpu.get('vendor', '?')}, "
        f"{gpu.get('version', '?')}, {gpu.get('backend_type', '?')}).",
    ]
    if gpu.get("software_rasteriser"):
        lines.append("  **Software rasteriser: every frame time below is a CPU time** "
                     f"(Mesa llvmpipe on {machine.get('cpu_count', '?')} cores of "
                     f"{machine.get('cpu', '?')}), not a GPU time.")
    git = machine.get("git", {})
    lines += [
        f"- Blender {report.get('blender', {}).get('version', '?')} (bpy module), Python "
        f"{machine.get('python', '?')}, numpy {machine.get('numpy', '?')}; commit "
        f"`{(git.get('commit') or '?')[:12]}`"
        + (f" with local changes in {', '.join(git['modified_renderer_files'])}"
           if git.get("modified_renderer_files") else "") + ".",
        f"- Load average (1 min) {report.get('load_average_1min_start')} at the start, "
        f"{report.get('load_average_1min_end')} at the end (other processes on the machine "
        "slow the frames down; the per-row value is in the JSON).",
        f"- Scene: {settings['scene']['field']} at n³ voxels in a box of edge "
        f"{settings['scene']['box_edge_world']} world units (voxel {settings['scene']['voxel_size']}), "
        f"{settings['scene']['ramp']}, extinction {settings['scene']['extinction_per_world_unit']} "
        "per world unit, perspective camera at "
        f"{tuple(settings['scene']['camera_eye'])} → origin, {settings['scene']['lens_mm']:g} mm; "
        "the same world-space image at every size (a rate of r per voxel is r·n samples across "
        "the box).",
        "- Techniques: `RAYCAST` is the ray caster with its default `ray_samples = "
        "VOXEL_PLANES` (segments end on the voxel-centre planes of the axis facing the view; "
        "pre-integrated, each is split at its midpoint: `split_segments`)"
        + (", `RAYCAST_UNSPLIT` the same without the midpoint split"
           if "RAYCAST_UNSPLIT" in settings["techniques"] else "")
        + (", `RAYCAST_FIXED` the same ray caster with `ray_samples = RAY` (fixed-length "
           "segments from the box entry)" if "RAYCAST_FIXED" in settings["techniques"]
           else " (its fixed-step option is measured with `--fixed-step-raycaster`)")
        + "; `VIEW_SLABS`, `OBJECT_SLABS` as named. Other settings at their defaults "
        "(`volume_settings_defaults` per size in the JSON).",
        f"- Frame ms: {settings['frame_ms']}; {settings['repeats']} repeats, "
        f"{timing_res} pixels. Table bake (pre-integrated rows) is the warm-up frame's bake.",
    ]
    overheads = [r["render_call_ms"] - r["frame_ms"] for r in report.get("rows", [])
                 if r.get("status") == "ok" and "render_call_ms" in r]
    if overheads:
        lines.append(f"- Blender's `bpy.ops.render.render()` call takes a median "
                     f"{statistics.median(overheads):.0f} ms more than the frame ms (render "
                     "result hand-over after the frame; `render_call_ms` per row in the JSON).")
    if settings["error_resolution"] == settings["timing_resolution"]:
        lines.append(f"- Error: measured on the timed {timing_res} frame against the CPU "
                     "reference of the same camera.")
    else:
        lines.append(f"- Error: measured on a separate {error_res} frame with the same camera "
                     f"framing (timing at {timing_res}); the per-pixel integral does not "
                     "depend on the resolution, only the set of pixels does.")
    lines += [
        "  RMSE of premultiplied linear RGB over black; CIEDE2000 (ΔE00) mean and 95th "
        "percentile via colour-science (linear sRGB clipped to [0, 1], D65). Pre-classified "
        "rows also give the RMSE against the converged *pre-classified model* (its own "
        "limit), which separates model error from sampling error.",
        "",
        "## Reference convergence",
        "",
        "| size | reference step (world / voxels) | resolution | max change on halving (RGBA) "
        "| RMSE of the change | time (both steps) | pre-classified model (same view) |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, info in report.get("sizes", {}).items():
        ref = info.get("reference")
        if not ref:
            lines.append(f"| {n}³ | – | – | – | – | – | – |")
            continue
        lines.append(
            f"| {n}³ | {ref['step_world']:.4g} / {ref['step_voxels']:.3g} | "
            f"{ref['resolution'][0]}² | {ref['max_abs_change_rgba']:.2e} | "
            f"{ref['rmse_change_rgb']:.2e} | {ref['coarse_s'] + ref['fine_s']:.0f} s | "
            + (f"step {2 * ref['step_world']:.4g}, {ref['preclassified_model_s']:.0f} s |"
               if "preclassified_model_s" in ref else "– |"))
    lines += ["", "The change is measured between the reference and the image at twice its "
              "step; the reference's own error is about a third of it (second-order "
              "midpoint rule).", ""]

    lines += ["## Error against frame time", "", f"![error against frame time]({png_name})", ""]
    lines += [
        "Log–log axes: x = frame ms (median), y = RMSE (linear RGB); one panel per volume size. "
        "Colour = classification (red pre-classified, blue post-classified, green "
        "pre-integrated); marker and line = technique (circle/solid ray caster with its "
        "default samples on voxel-centre planes, "
        + ("circle/short dashes ray caster without the midpoint split, "
           if "RAYCAST_UNSPLIT" in settings["techniques"] else "")
        + ("diamond/long dashes ray caster with fixed steps, "
           if "RAYCAST_FIXED" in settings["techniques"] else "")
        + "square/dashed view-aligned slabs, triangle/dotted object-aligned slabs); markers "
        "grow with the sampling rate (0.5, 1, 2, 4 per voxel) along each line. The grey "
        "dotted line is the reference's convergence (RMSE of the change on halving its "
        "step): errors near it are not resolved."
        + ("" if text_drawn else " (The PNG has no text: the font could not be drawn here.)"),
        "",
    ]

    rows = report.get("rows", [])
    for n in settings["sizes"]:
        size_rows = [r for r in rows if r.get("size") == n]
        if not size_rows:
            continue
        lines += [f"## {n}³ voxels", "",
                  "| technique | classification | rate | frame ms (median) | min–max | bake ms (table) "
                  "| RMSE | ΔE00 mean | ΔE00 p95 | RMSE vs own model |",
                  "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in size_rows:
            head = f"| {SHORT[r['technique']]} | {SHORT[r['classification']]} | {r['sampling_rate']:g} "
            if r["status"] != "ok":
                lines.append(head + f"| **{r['status']}** | {r.get('reason', '')[:80]} "
                             "| | | | | |")
                continue
            lines.append(
                head + f"| {r['frame_ms']:.1f} | {r['frame_ms_min']:.0f}–{r['frame_ms_max']:.0f} "
                f"| {_fmt(r.get('table_bake_ms'), '.0f')}"
                + (f" ({r['table_size_used']}²)" if r.get("table_bake_ms") is not None
                   and r.get("table_size_used") else "")
                + f" | {r['rmse']:.2e} "
                f"| {r['ciede2000_mean']:.2f} | {r['ciede2000_p95']:.2f} "
                f"| {_fmt(r.get('rmse_vs_preclassified_model'), '.2e')} |")
        lines.append("")
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["## Rows that could not be measured", ""]
        lines += [f"- {r['size']}³ {r['technique']} {r['classification']} rate "
                  f"{r['sampling_rate']:g}: {r['status']}: {r.get('reason')}" for r in failed]
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")


# --------------------------------------------------------------------------- plot
# (the drawing itself lives in bench/plotting.py)

CLASS_COLOURS = {"PRE_CLASSIFIED": (0.84, 0.24, 0.16), "POST_CLASSIFIED": (0.16, 0.42, 0.85),
                 "PRE_INTEGRATED": (0.10, 0.62, 0.27)}
TECH_STYLE = {"RAYCAST": ("circle", None), "RAYCAST_UNSPLIT": ("circle", (3.0, 2.0)),
              "RAYCAST_FIXED": ("diamond", (12.0, 3.0)),
              "VIEW_SLABS": ("square", (7.0, 4.0)),
              "OBJECT_SLABS": ("triangle", (2.0, 3.0))}


def plot_error_vs_time(report, path):
    """Draw the plot into ``path`` (PNG); returns True when the text could be drawn."""
    rows = [r for r in report.get("rows", []) if r.get("status") == "ok"
            and r.get("frame_ms", 0) > 0 and r.get("rmse", 0) > 0]
    sizes = [n for n in report["settings"]["sizes"] if any(r["size"] == n for r in rows)]
    techniques = [t for t in ALL_TECHNIQUES if any(r["technique"] == t for r in rows)]
    if not rows:
        return False
    floors = {int(n): info["reference"]["rmse_change_rgb"]
              for n, info in report.get("sizes", {}).items() if info.get("reference")}
    ms_values = [r["frame_ms"] for r in rows]
    err_values = [r["rmse"] for r in rows] + [v for v in floors.values() if v > 0]
    x_lo, x_hi = decades(ms_values)
    y_lo, y_hi = decades(err_values)

    panel_w, panel_h = 430, 380
    left, top, gap, right, bottom = 78, 56, 64, 28, 150
    # at least wide enough for the title and the legend rows when only one size is plotted
    width = max(left + len(sizes) * panel_w + (len(sizes) - 1) * gap + right, 1040)
    height = top + panel_h + bottom
    canvas = Canvas(width, height)
    texts = []  # (x, y_top, text, size, colour, align)
    grey, dark, light = (0.55, 0.55, 0.55), (0.1, 0.1, 0.1), (0.88, 0.88, 0.88)

    def to_px(px0, ms, err):
        fx = (math.log10(ms) - x_lo) / (x_hi - x_lo)
        fy = (math.log10(err) - y_lo) / (y_hi - y_lo)
        return px0 + fx * panel_w, top + (1.0 - fy) * panel_h

    title = ("Error against frame time, " + "×".join(map(str, report["settings"]
                                                           ["timing_resolution"])))
    if report.get("gpu", {}).get("software_rasteriser"):
        title += f"  ({report['gpu'].get('renderer', '').split('(')[0].strip()}: CPU times)"
    texts.append((left, 12, title, 17, dark, "left"))

    for k, n in enumerate(sizes):
        px0 = left + k * (panel_w + gap)
        # grid: minor and major decades
        for e in range(x_lo, x_hi + 1):
            for m in range(1, 10):
                if e == x_hi and m > 1:
                    break
                x, _ = to_px(px0, m * 10.0 ** e, 10.0 ** y_lo)
                canvas.rect(x - 0.5, top, x + 0.5, top + panel_h, light if m == 1 else (0.95,) * 3)
                canvas.rect(x - 0.5, top + panel_h, x + 0.5,
                            top + panel_h + (7 if m == 1 else 4), dark)
            x, _ = to_px(px0, 10.0 ** e, 10.0 ** y_lo)
            texts.append((x, top + panel_h + 10, tick_label(e, "ms"), 12, dark, "centre"))
        for e in range(y_lo, y_hi + 1):
            for m in range(1, 10):
                if e == y_hi and m > 1:
                    break
                _, y = to_px(px0, 10.0 ** x_lo, m * 10.0 ** e)
                canvas.rect(px0, y - 0.5, px0 + panel_w, y + 0.5, light if m == 1 else (0.95,) * 3)
                canvas.rect(px0 - (7 if m == 1 else 4), y - 0.5, px0, y + 0.5, dark)
            _, y = to_px(px0, 10.0 ** x_lo, 10.0 ** e)
            texts.append((px0 - 9, y - 7, tick_label(e, "err"), 12, dark, "right"))
        # reference floor
        floor = floors.get(n)
        if floor and floor > 0:
            _, y = to_px(px0, 10.0 ** x_lo, floor)
            canvas.line(px0, y, px0 + panel_w, y, grey, 1.5, dash=(2.0, 3.0))
        # frame
        for x0, y0, x1, y1 in ((px0, top, px0 + panel_w, top + 1.2),
                               (px0, top + panel_h - 1.2, px0 + panel_w, top + panel_h),
                               (px0, top, px0 + 1.2, top + panel_h),
                               (px0 + panel_w - 1.2, top, px0 + panel_w, top + panel_h)):
            canvas.rect(x0, y0, x1, y1, dark)
        texts.append((px0 + panel_w / 2, top - 22, f"{n}³ voxels", 15, dark, "centre"))
        texts.append((px0 + panel_w / 2, top + panel_h + 28, "frame time (ms, median)", 13,
                      dark, "centre"))
        # data
        for technique in techniques:
            shape, dash = TECH_STYLE[technique]
            for classification in CLASSIFICATIONS:
                series = sorted((r for r in rows if r["size"] == n
                                 and r["technique"] == technique
                                 and r["classification"] == classification),
                                key=lambda r: r["sampling_rate"])
                if not series:
                    continue
                colour = CLASS_COLOURS[classification]
                points = [to_px(px0, r["frame_ms"], r["rmse"]) for r in series]
                canvas.polyline(points, colour, 2.0, dash)
                for r, (x, y) in zip(series, points):
                    radius = 2.5 + 1.6 * math.log2(max(r["sampling_rate"], 0.25) / 0.5 + 1)
                    canvas.marker(x, y, shape, radius, colour)
    texts.append((14, top - 22, "RMSE (linear RGB)", 13, dark, "left"))

    # legend: one row per encoding
    ly = top + panel_h + 58
    texts.append((left, ly - 2, "classification (colour):", 13, dark, "left"))
    x = left + 190
    for classification in CLASSIFICATIONS:
        canvas.rect(x, ly, x + 22, ly + 12, CLASS_COLOURS[classification])
        texts.append((x + 28, ly - 2, SHORT[classification], 13, dark, "left"))
        x += 150
    ly += 28
    texts.append((left, ly - 2, "technique (marker, line):", 13, dark, "left"))
    x = left + 190
    for technique in techniques:
        shape, dash = TECH_STYLE[technique]
        canvas.line(x, ly + 6, x + 34, ly + 6, (0.35, 0.35, 0.35), 2.0, dash)
        canvas.marker(x + 17, ly + 6, shape, 5.0, (0.6, 0.6, 0.6))
        texts.append((x + 42, ly - 2, SHORT[technique], 13, dark, "left"))
        x += 42 + 7.2 * len(SHORT[technique]) + 26
    ly += 28
    texts.append((left, ly - 2, "sampling rate per voxel (size):", 13, dark, "left"))
    x = left + 220
    for rate in (0.5, 1.0, 2.0, 4.0):
        radius = 2.5 + 1.6 * math.log2(rate / 0.5 + 1)
        canvas.marker(x + 8, ly + 6, "circle", radius, (0.6, 0.6, 0.6))
        texts.append((x + 22, ly - 2, f"{rate:g}", 13, dark, "left"))
        x += 56
    x += 30
    canvas.line(x, ly + 6, x + 34, ly + 6, grey, 1.5, dash=(2.0, 3.0))
    texts.append((x + 42, ly - 2, "reference convergence (RMSE of its change on halving "
                  "the step)", 13, dark, "left"))

    image = canvas.finish()
    return save_png_with_text(image, texts, path)


def summary(report):
    """A compact console table: 64³ (or the middle size) at rates 1 and 4."""
    rows = [r for r in report.get("rows", []) if r.get("status") == "ok"]
    if not rows:
        return ""
    sizes = sorted({r["size"] for r in rows})
    n = 64 if 64 in sizes else sizes[len(sizes) // 2]
    rates = [rate for rate in (1.0, 4.0) if any(r["sampling_rate"] == rate for r in rows)]
    out = [f"{n}³, {report['settings']['timing_resolution'][0]}²:  "
           + "   ".join(f"rate {rate:g}: ms / RMSE" for rate in rates)]
    for technique in ALL_TECHNIQUES:
        for classification in CLASSIFICATIONS:
            cells = []
            for rate in rates:
                match = [r for r in rows if r["size"] == n and r["technique"] == technique
                         and r["classification"] == classification
                         and r["sampling_rate"] == rate]
                cells.append(f"{match[0]['frame_ms']:7.1f} / {match[0]['rmse']:.2e}"
                             if match else "      – / –      ")
            if any("–" not in c for c in cells):
                out.append(f"  {SHORT[technique]:<25}{SHORT[classification]:<16}"
                           + "   ".join(cells))
    return "\n".join(out)


def write_outputs(report, out_dir):
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / "renderer.json"
    md_path = out_dir / "renderer.md"
    png_path = out_dir / "error_vs_time.png"
    try:
        text_drawn = plot_error_vs_time(report, png_path)
    except Exception:  # noqa: BLE001 - never lose the measurements to a plotting bug
        traceback.print_exc()
        text_drawn = False
    report.setdefault("outputs", {})["plot_has_text"] = text_drawn
    json_path.write_text(json.dumps(report, indent=1), encoding="utf-8")
    write_markdown(report, md_path, png_path.name, text_drawn)
    return json_path, md_path, png_path


def main(argv=None):
    args = parse_args(argv)
    out_dir = Path(args.out)
    if not out_dir.is_absolute():  # the default lives in the repository, a given one in cwd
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
    failed = sum(r.get("status") == "failed" for r in report.get("rows", []))
    infeasible = sum(r.get("status") == "infeasible" for r in report.get("rows", []))
    print(f"{len(report.get('rows', []))} rows ({failed} failed, {infeasible} infeasible) "
          f"in {report.get('wall_s', 0):.0f} s")
    for p in paths:
        print(f"wrote {p}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

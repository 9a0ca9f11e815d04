# SPDX-License-Identifier: GPL-3.0-or-later
"""Cycles as the oracle: render the scene as it is with Cycles and with PIV_RENDER, read both
back as premultiplied scene-linear float RGBA (row 0 at the bottom) and measure how alike they
are (`core.metrics.like_figures`: coverage overlap, alpha centroid, total opacity, relative
RMSE). For tests and benchmarks of simulations, lights and materials, which Cycles renders
natively from the scene's own data (fluid domains from their cache, Principled Volume).

Cycles reads a fluid domain's cache through Blender's Mantaflow bindings, which this bpy
wheel ships broken; `render_cycles` repairs them in-process first (`tools/manta_fix.py`,
test tooling only) whenever the scene has a fluid domain.
"""

import os
import tempfile
from pathlib import Path

import bpy
import numpy as np

CYCLES_SAMPLES = 64


def _has_fluid_domain(scene):
    return any(m.type == "FLUID" and m.fluid_type == "DOMAIN"
               for obj in scene.objects for m in obj.modifiers)


def repair_mantaflow():
    """Make Cycles (and bakes) able to read Mantaflow caches in this process."""
    import manta_fix
    manta_fix.apply()


def _common(scene, size, transparent=True):
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = transparent
    scene.render.use_border = False
    view = scene.view_settings
    view.view_transform, view.look, view.exposure, view.gamma = "Standard", "None", 0.0, 1.0


def read_render_result(scene):
    """The last render as float32 (H, W, 4), row 0 at the bottom, premultiplied linear."""
    image_settings = scene.render.image_settings
    image_settings.file_format = "OPEN_EXR"
    image_settings.color_depth = "32"
    image_settings.color_mode = "RGBA"
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "frame.exr")
        bpy.data.images["Render Result"].save_render(path, scene=scene)
        image = bpy.data.images.load(path)
        try:
            width, height = image.size
            pixels = np.empty(width * height * 4, dtype=np.float32)
            image.pixels.foreach_get(pixels)
        finally:
            bpy.data.images.remove(image)
    return pixels.reshape(height, width, 4)


def render_cycles(scene, size, samples=CYCLES_SAMPLES, transparent=True, seed=0, **cycles):
    """Render ``scene`` with Cycles at ``size``² (``cycles``: extra scene.cycles settings);
    a point-like pixel filter, as the extension samples pixel centres."""
    if _has_fluid_domain(scene):
        repair_mantaflow()
    engine = scene.render.engine
    scene.render.engine = "CYCLES"
    _common(scene, size, transparent)
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.seed = seed
    scene.cycles.pixel_filter_type = "GAUSSIAN"
    scene.cycles.filter_width = 0.01
    for key, value in cycles.items():
        setattr(scene.cycles, key, value)
    try:
        bpy.ops.render.render()
        return read_render_result(scene)
    finally:
        scene.render.engine = engine


def render_piv(scene, size, transparent=True):
    """Render ``scene`` with PIV_RENDER at ``size``²: premultiplied float RGBA, row 0 bottom."""
    from preintegrated_volumes.renderer.engine import LastRender
    engine = scene.render.engine
    scene.render.engine = "PIV_RENDER"
    _common(scene, size, transparent)
    LastRender.pixels = None
    try:
        bpy.ops.render.render()
    finally:
        scene.render.engine = engine
    if LastRender.pixels is None:
        raise RuntimeError("PIV_RENDER wrote no frame")
    return np.array(LastRender.pixels, dtype=np.float32)


def compare(piv, cycles, threshold=0.05):
    """`core.metrics.like_figures` of the extension's render against Cycles'."""
    from preintegrated_volumes.core.metrics import like_figures
    return like_figures(piv, cycles, threshold)


def assert_like(figures, overlap=0.9, centroid_px=0.5, opacity=0.10, relative_rmse=None,
                what="render"):
    """The simulation bounds: coverage overlap ≥ ``overlap``, centroid within ``centroid_px``,
    total opacity within ``opacity`` (relative), relative RMSE ≤ ``relative_rmse`` if given."""
    problems = []
    if not figures["overlap"] >= overlap:
        problems.append(f"coverage overlap {figures['overlap']:.3f} < {overlap}")
    if not figures["centroid_px"] <= centroid_px:
        problems.append(f"centroid off by {figures['centroid_px']:.2f} px > {centroid_px}")
    if not abs(figures["opacity_ratio"] - 1.0) <= opacity:
        problems.append(f"total opacity ratio {figures['opacity_ratio']:.3f} not within {opacity}")
    if relative_rmse is not None and not figures["relative_rmse"] <= relative_rmse:
        problems.append(f"relative RMSE {figures['relative_rmse']:.4f} > {relative_rmse}")
    assert not problems, f"{what} beside Cycles: " + "; ".join(problems) + f" ({figures})"


def side_by_side_png(piv, cycles, path, background=0.18):
    """Both renders (extension left, Cycles right) over grey as one sRGB PNG to look at."""
    def display(pixels):
        over = pixels[..., :3] + background * (1.0 - pixels[..., 3:4])
        return np.clip(over, 0.0, 1.0)
    sheet = np.concatenate([display(piv), display(cycles)], axis=1)
    rgba = np.concatenate([sheet, np.ones_like(sheet[..., :1])], axis=-1).astype(np.float32)
    image = bpy.data.images.new(Path(path).name, rgba.shape[1], rgba.shape[0], float_buffer=True)
    try:
        image.pixels.foreach_set(rgba.ravel())
        image.filepath_raw = str(path)
        image.file_format = "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)

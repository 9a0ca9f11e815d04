# SPDX-License-Identifier: GPL-3.0-or-later
"""core.blackbody against Blender's own Blackbody node, measured by a Cycles render (a peer,
not a copied table): one orthographic render, one pixel per temperature, each pixel a plane
whose Emission (strength 1) takes its colour from a ShaderNodeBlackbody. Standard view
transform, 1 sample, Gaussian filter 0.01 px (pixel centres), linear float EXR.

Blender's node (intern/cycles/kernel/svm/math_util.h ``svm_math_blackbody_color_rec709``,
coefficients in kernel/tables.h) is a piecewise fit of Rec.709 colours with luminance 1
over 800–12000 K (constant outside), converted by ``rec709_to_rgb`` to the scene-linear
space and clamped at 0 (kernel/svm/blackbody.h). It is compared with
``blackbody_rgb(T, clip_negative=True)`` (exact Planck integral, 1 nm CIE 1931 2° CMFs over
360–830 nm); the difference is the fit's own error. Measured (Blender 5.2.3, 119
temperatures, about 1 s): at most 1.2e-3 per channel from 1000 K to 12000 K; below 1000 K
the fit drifts in red, whose value is 4.6–5.4 there: 2.2e-3 at 965 K, 3.0e-3 at 900 K,
6.9e-3 at 800 K (1.3e-3 of the channel). Integrating the CMFs at 5 nm over 380–780 nm
instead agrees worse (8.6e-3), so the residual is the fit, not our integration. Hence the
tolerance: 2e-3 absolute from 1000 K, 2e-3 relative to the channel where it exceeds 1
below."""

import tempfile
from pathlib import Path

import numpy as np
import bpy

# Every 100 K over the node's fitted range, plus the fit's segment boundaries.
TEMPERATURES = np.unique(np.concatenate([
    np.arange(800.0, 12000.0 + 1.0, 100.0),
    [965.0, 1167.0, 1449.0, 1902.0, 3315.0, 6365.0, 6500.0]]))
TOLERANCE = 2e-3
TOLERANCE_FROM = 1000.0   # K: below it, TOLERANCE relative to channels above 1


def _patch_material(kelvin):
    material = bpy.data.materials.new(f"blackbody {kelvin:g}")
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    blackbody = nodes.new("ShaderNodeBlackbody")
    blackbody.inputs["Temperature"].default_value = float(kelvin)
    emission = nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 1.0
    output = nodes.new("ShaderNodeOutputMaterial")
    links.new(blackbody.outputs["Color"], emission.inputs["Color"])
    links.new(emission.outputs["Emission"], output.inputs["Surface"])
    return material


def render_blackbody_node(temperatures, folder):
    """Linear RGB of Blender's Blackbody node at each temperature, rendered by Cycles."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    # One pixel per patch on a grid of at least 4 x 4 (Blender renders no fewer pixels).
    n = len(temperatures)
    columns = max(4, int(np.ceil(np.sqrt(n))))
    rows = max(4, -(-n // columns))
    for index, kelvin in enumerate(temperatures):
        column, row = index % columns, index // columns
        # Pixel (column, row)'s centre on the orthographic camera below.
        location = (column - (columns - 1) / 2, row - (rows - 1) / 2, 0.0)
        bpy.ops.mesh.primitive_plane_add(size=0.9, location=location)
        bpy.context.object.data.materials.append(_patch_material(kelvin))
    camera_data = bpy.data.cameras.new("camera")
    camera_data.type, camera_data.ortho_scale = "ORTHO", float(max(columns, rows))
    camera = bpy.data.objects.new("camera", camera_data)
    camera.location = (0.0, 0.0, 5.0)
    scene.collection.objects.link(camera)
    scene.camera = camera
    scene.world = None   # black

    render = scene.render
    render.engine = "CYCLES"
    render.resolution_x, render.resolution_y = columns, rows
    render.resolution_percentage = 100
    render.film_transparent = False
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.samples, cycles.use_adaptive_sampling, cycles.use_denoising = 1, False, False
    cycles.pixel_filter_type, cycles.filter_width = "GAUSSIAN", 0.01
    cycles.max_bounces = 0
    view = scene.view_settings
    view.view_transform, view.look, view.exposure, view.gamma = "Standard", "None", 0.0, 1.0
    settings = render.image_settings
    settings.file_format, settings.color_depth, settings.color_mode = "OPEN_EXR", "32", "RGB"

    bpy.ops.render.render()
    path = Path(folder) / "blackbody.exr"
    bpy.data.images["Render Result"].save_render(str(path), scene=scene)
    image = bpy.data.images.load(str(path))
    try:
        width, height = image.size
        pixels = np.empty(width * height * image.channels, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        channels = image.channels
    finally:
        bpy.data.images.remove(image)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert (width, height) == (columns, rows), image.size[:]
    grid = pixels.reshape(rows, columns, channels)[..., :3]   # row 0 at the bottom
    return grid.reshape(-1, 3)[:n].astype(np.float64)


def test_blackbody_rgb_matches_blenders_node_rendered_by_cycles():
    from preintegrated_volumes.core.blackbody import blackbody_rgb
    with tempfile.TemporaryDirectory() as folder:
        node = render_blackbody_node(TEMPERATURES, folder)
    ours = blackbody_rgb(TEMPERATURES, clip_negative=True)
    difference = np.abs(node - ours)
    worst = np.unravel_index(np.argmax(difference), difference.shape)
    print(f"max |node - ours| = {difference.max():.3e} at {TEMPERATURES[worst[0]]:g} K, "
          f"channel {'RGB'[worst[1]]}")
    # The render itself: luminance 1 (Rec.709 weights) where nothing was clamped.
    unclamped = blackbody_rgb(TEMPERATURES).min(axis=1) >= 0
    luminance = node @ np.array([0.2126, 0.7152, 0.0722])
    assert np.allclose(luminance[unclamped], 1.0, atol=2e-3)
    upper = TEMPERATURES >= TOLERANCE_FROM
    assert difference[upper].max() <= TOLERANCE
    scaled = difference / np.maximum(1.0, np.abs(node))
    assert scaled.max() <= TOLERANCE, (TEMPERATURES[worst[0]], node[worst[0]], ours[worst[0]])

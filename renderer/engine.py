# SPDX-License-Identifier: GPL-3.0-or-later
"""``PIV_RENDER``: final renders and ``blender --background`` through the GPU drawing core.

``bl_use_gpu_context`` is what gives background mode a GPU context at all (Mesa llvmpipe via
EGL on machines without a GPU), so this engine is also what the GPU tests render through.
"""

import time
import traceback

import numpy as np
import bpy

from ..properties import preferences

from .offscreen import render_to_array
from . import scene_draw


class LastRender:
    """Pixels and timing of the latest frame, for the statistics panel and for tests
    (background mode gives no access to the Render Result image's pixels)."""

    pixels = None
    camera = None  # core.camera.Camera of the frame, so tests can render the same view
    frame_ms = 0.0


def render_size(render_settings):
    scale = render_settings.resolution_percentage / 100.0
    return (max(1, int(render_settings.resolution_x * scale)),
            max(1, int(render_settings.resolution_y * scale)))


def render_region(render_settings, width, height):
    """(x, y, w, h) of the pixels Blender asks the engine for in a ``width`` x ``height``
    frame, row 0 at the bottom: the Render Region (``use_border``) as Blender's render
    pipeline computes it (``int(border * size)`` in single precision), else the whole
    frame. With or without Crop to Render Region the engine renders this rectangle; Blender
    places it in the full frame itself when it does not crop."""
    if not render_settings.use_border:
        return 0, 0, width, height
    f32 = np.float32
    x0, x1 = (int(f32(b) * f32(width)) for b in (render_settings.border_min_x,
                                                 render_settings.border_max_x))
    y0, y1 = (int(f32(b) * f32(height)) for b in (render_settings.border_min_y,
                                                  render_settings.border_max_y))
    return x0, y0, max(x1 - x0, 0), max(y1 - y0, 0)


def world_background(scene):
    """Premultiplied RGBA behind the volumes: transparent film, else the world colour."""
    if scene.render.film_transparent or scene.world is None:
        return (0.0, 0.0, 0.0, 0.0) if scene.render.film_transparent else (0.0, 0.0, 0.0, 1.0)
    world = scene.world
    colour = tuple(world.color)
    tree = getattr(world, "node_tree", None)
    if tree is not None:
        for node in tree.nodes:
            if node.type == "BACKGROUND":
                rgba = node.inputs["Color"].default_value
                strength = node.inputs["Strength"].default_value
                colour = tuple(c * strength for c in rgba[:3])
                break
    return (*colour[:3], 1.0)


class RenderFailed(RuntimeError):
    """PIV_RENDER could not render the frame (reported to Blender as an error)."""


class MissingVolumeError(RenderFailed):
    """A frame cannot show every volume the scene asks for."""


def exits_on_render_error():
    """True inside the Blender program in background mode (``blender -b … -f/-a``), where an
    engine error would otherwise still end with exit status 0. The ``bpy`` module's
    ``bpy.ops.render.render`` raises instead, which a script sees."""
    return bpy.app.background and bool(bpy.app.binary_path)


def fail_render(engine, message, error_class=RenderFailed):
    """Report ``message`` as the render's error and abort: no frame is written,
    ``bpy.ops.render.render`` raises RuntimeError, and a farm's ``blender -b`` exits with 1
    (an engine error alone would leave it at 0)."""
    message = f"Pre-Integrated Volumes: {message}"
    engine.report({"ERROR"}, message)
    if exits_on_render_error():
        print(message, flush=True)
        raise SystemExit(1)   # Blender's error printer exits the process with this status
    raise error_class(message)


def fail_frame(engine, scene, missing):
    """A frame that cannot show its volumes fails (see :func:`fail_render`)."""
    fail_render(engine, f"frame {scene.frame_current}: {len(missing)} volume(s) cannot be "
                        "drawn: " + "; ".join(missing) + " (Preferences > Add-ons > "
                        "Pre-Integrated Volumes > Render Without Missing Volumes allows such "
                        "frames)", MissingVolumeError)


class PIV_RENDER(bpy.types.RenderEngine):
    bl_idname = "PIV_RENDER"
    bl_label = "Pre-Integrated Volumes"
    bl_use_gpu_context = True
    bl_use_preview = False
    # Rendered viewport shading shows EEVEE for the scene; the draw handler adds the volumes.
    bl_use_eevee_viewport = True

    def render(self, depsgraph):
        """Any failure fails the render loudly: Blender only logs an exception raised
        here, finishes "successfully" and writes the empty frame."""
        try:
            self._render(depsgraph)
        except RenderFailed:
            raise   # already reported
        except Exception as error:
            traceback.print_exc()
            fail_render(self, f"frame {depsgraph.scene.frame_current}: render failed: "
                              f"{type(error).__name__}: {error}")

    def _render(self, depsgraph):
        scene = depsgraph.scene
        width, height = render_size(scene.render)
        region = render_region(scene.render, width, height)
        start = time.perf_counter()
        frame = {}

        def draw(targets):
            frame["camera"], frame["missing"] = scene_draw.draw_for_render(self, depsgraph,
                                                                           targets)

        pixels = render_to_array(width, height, draw, clear_colour=world_background(scene),
                                 region=region)
        missing = frame.get("missing", ())
        if missing:
            if not preferences().render_missing_volumes:
                fail_frame(self, scene, missing)
            for message in missing:
                self.report({"WARNING"}, f"rendered without: {message}")
        LastRender.pixels = pixels
        LastRender.camera = frame.get("camera")
        LastRender.frame_ms = (time.perf_counter() - start) * 1000.0

        # Blender's result is the region (coordinates relative to it), whatever is asked.
        result = self.begin_result(0, 0, region[2], region[3])
        try:
            if (result.resolution_x, result.resolution_y) != region[2:]:
                raise RuntimeError(f"Blender asked for a {result.resolution_x}x"
                                   f"{result.resolution_y} result, the engine drew the "
                                   f"{region[2]}x{region[3]} region {region}")
            # foreach_set copies the buffer in ~1 ms; assigning .rect goes through Python
            # sequences and costs ~0.6 s at 512².
            result.layers[0].passes["Combined"].rect.foreach_set(pixels.ravel())
        except Exception:
            self.end_result(result, cancel=True)
            raise
        self.end_result(result)


def compatible_panels():
    """Panels of other engines that make sense here (output, format, dimensions, film)."""
    wanted = {"RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_output",
              "RENDER_PT_encoding", "RENDER_PT_color_management", "RENDER_PT_film",
              "DATA_PT_lens", "DATA_PT_camera", "DATA_PT_context_volume",
              "DATA_PT_volume_file", "DATA_PT_volume_grids"}
    return [panel for name in wanted if (panel := getattr(bpy.types, name, None)) is not None]


classes = (PIV_RENDER,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    for panel in compatible_panels():
        panel.COMPAT_ENGINES.add(PIV_RENDER.bl_idname)


def unregister():
    for panel in compatible_panels():
        panel.COMPAT_ENGINES.discard(PIV_RENDER.bl_idname)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    LastRender.pixels = None

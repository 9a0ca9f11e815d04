# SPDX-License-Identifier: GPL-3.0-or-later
"""Run a function with a live GPU context in background mode.

Outside a RenderEngine, ``gpu`` drawing raises "not available in background mode". A tiny
test-only engine with ``bl_use_gpu_context = True`` runs the queued function inside
``render()``, where Blender has made an (EGL / llvmpipe) context current.
"""

import bpy

from render_helpers import ensure_camera


class PIV_TEST_GPU_ENGINE(bpy.types.RenderEngine):
    bl_idname = "PIV_TEST_GPU"
    bl_label = "PIV test GPU context"
    bl_use_gpu_context = True

    job = None
    outcome = None

    def render(self, depsgraph):
        cls = type(self)
        try:
            cls.outcome = ("ok", cls.job())
        except BaseException as error:  # re-raised in the caller's frame
            cls.outcome = ("error", error)
        # An empty result keeps Blender's render pipeline happy.
        scene = depsgraph.scene
        result = self.begin_result(0, 0, scene.render.resolution_x, scene.render.resolution_y)
        self.end_result(result)


def run_with_gpu(function):
    """Call ``function()`` with a GPU context and return its result (exceptions propagate)."""
    if not PIV_TEST_GPU_ENGINE.is_registered:
        bpy.utils.register_class(PIV_TEST_GPU_ENGINE)
    scene = bpy.context.scene
    saved = (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
             scene.render.resolution_percentage)
    ensure_camera(scene)
    PIV_TEST_GPU_ENGINE.job = function
    PIV_TEST_GPU_ENGINE.outcome = None
    try:
        scene.render.engine = PIV_TEST_GPU_ENGINE.bl_idname
        scene.render.resolution_x = scene.render.resolution_y = 4
        scene.render.resolution_percentage = 100
        bpy.ops.render.render()
    finally:
        (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
         scene.render.resolution_percentage) = saved
        PIV_TEST_GPU_ENGINE.job = None
    if PIV_TEST_GPU_ENGINE.outcome is None:
        raise RuntimeError("the GPU job did not run (render engine not called)")
    kind, value = PIV_TEST_GPU_ENGINE.outcome
    if kind == "error":
        raise value
    return value


def unregister_harness():
    if PIV_TEST_GPU_ENGINE.is_registered:
        bpy.utils.unregister_class(PIV_TEST_GPU_ENGINE)

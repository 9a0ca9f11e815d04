# SPDX-License-Identifier: GPL-3.0-or-later
"""Draw into a float offscreen buffer and read the pixels back as numpy.

Shared by the render engine and the GPU test harness so both exercise the same path.
Needs a live GPU context: inside a RenderEngine with ``bl_use_gpu_context = True`` or in a
viewport draw callback.
"""

import numpy as np
import gpu

# Float targets only: an 8-bit target loses faint volumes (DESIGN §3).
OFFSCREEN_FORMAT = "RGBA32F"


def render_to_array(width, height, draw, clear_colour=(0.0, 0.0, 0.0, 0.0)):
    """Clear a ``width``×``height`` RGBA32F offscreen, call ``draw(offscreen)`` while it is
    bound, and return its pixels as float32 ``(height, width, 4)``, row 0 at the bottom."""
    if width < 1 or height < 1:
        raise ValueError(f"offscreen size must be positive, got {width}x{height}")
    offscreen = gpu.types.GPUOffScreen(width, height, format=OFFSCREEN_FORMAT)
    try:
        with offscreen.bind():
            framebuffer = gpu.state.active_framebuffer_get()
            framebuffer.clear(color=tuple(clear_colour), depth=1.0)
            draw(offscreen)
        pixels = np.asarray(offscreen.texture_color.read(), dtype=np.float32)
    finally:
        offscreen.free()
    return pixels.reshape(height, width, 4).copy()

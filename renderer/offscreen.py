# SPDX-License-Identifier: GPL-3.0-or-later
"""Float render targets and read-back to numpy.

Shared by the render engine and the GPU test harness so both exercise the same path.
Needs a live GPU context: inside a RenderEngine with ``bl_use_gpu_context = True`` or in a
viewport draw callback.
"""

import numpy as np
import gpu

# Float targets only: an 8-bit target loses faint volumes (DESIGN §3).
COLOUR_FORMAT = "RGBA32F"


class FrameTargets:
    """Colour + depth textures with two framebuffers: ``opaque`` (colour and depth, for
    meshes) and ``transparent`` (colour only, so volume shaders can sample the depth)."""

    def __init__(self, width, height):
        if width < 1 or height < 1:
            raise ValueError(f"render target size must be positive, got {width}x{height}")
        self.width, self.height = width, height
        self.colour = gpu.types.GPUTexture((width, height), format=COLOUR_FORMAT)
        self.depth = gpu.types.GPUTexture((width, height), format="DEPTH_COMPONENT32F")
        self.opaque = gpu.types.GPUFrameBuffer(depth_slot=self.depth, color_slots=(self.colour,))
        self.transparent = gpu.types.GPUFrameBuffer(color_slots=(self.colour,))

    def clear(self, colour):
        with self.opaque.bind():
            self.opaque.clear(color=tuple(colour), depth=1.0)

    def read(self):
        """Colour as float32 ``(height, width, 4)``, row 0 at the bottom."""
        pixels = np.asarray(self.colour.read(), dtype=np.float32)
        return pixels.reshape(self.height, self.width, 4).copy()


def render_to_array(width, height, draw, clear_colour=(0.0, 0.0, 0.0, 0.0)):
    """Clear fresh targets, call ``draw(targets)`` and return the colour pixels."""
    targets = FrameTargets(width, height)
    targets.clear(clear_colour)
    draw(targets)
    return targets.read()

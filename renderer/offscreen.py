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

    def restrict(self, region):
        """Draw only the pixels of ``region`` = (x, y, width, height) from now on: a scissor
        on both framebuffers (each keeps its own once bound), so a Render Region costs its
        own pixels while every pixel is computed exactly as in the full frame."""
        for framebuffer in (self.opaque, self.transparent):
            with framebuffer.bind():
                gpu.state.scissor_set(*region)
                gpu.state.scissor_test_set(True)

    def read(self):
        """Colour as float32 ``(height, width, 4)``, row 0 at the bottom."""
        pixels = np.asarray(self.colour.read(), dtype=np.float32)
        return pixels.reshape(self.height, self.width, 4).copy()


def render_to_array(width, height, draw, clear_colour=(0.0, 0.0, 0.0, 0.0), region=None):
    """Clear fresh ``width`` x ``height`` targets, call ``draw(targets)`` and return the
    colour pixels; with ``region`` = (x, y, w, h) (pixels, row 0 at the bottom) only those
    are drawn and returned, (h, w, 4), equal to that part of the whole frame."""
    targets = FrameTargets(width, height)
    targets.clear(clear_colour)
    if region is not None:
        targets.restrict(region)
    draw(targets)
    pixels = targets.read()
    if region is not None:
        x, y, w, h = region
        pixels = pixels[y:y + h, x:x + w].copy()
    return pixels

# SPDX-License-Identifier: GPL-3.0-or-later
"""GLSL sources (``*.glsl`` beside this file) and the create-info builders that compile them.

Shaders are built with ``gpu.shader.create_from_info`` only, every varying declared through
``GPUStageInterfaceInfo`` so the same code runs on OpenGL, Metal and Vulkan. Compiled shaders
are cached by name and variant; ``clear_cache`` drops them on unregister.
"""

from functools import lru_cache
from pathlib import Path

_DIRECTORY = Path(__file__).resolve().parent
_shader_cache = {}


@lru_cache(maxsize=None)
def source(name):
    """Text of ``gpu_shaders/<name>.glsl``."""
    path = _DIRECTORY / f"{name}.glsl"
    return path.read_text(encoding="utf-8")


def cached_shader(key, build):
    """Compile once per ``key``: compiling under llvmpipe takes tens of milliseconds."""
    shader = _shader_cache.get(key)
    if shader is None:
        shader = _shader_cache[key] = build()
    return shader


def clear_cache():
    _shader_cache.clear()


def slice_preview_shader():
    """Draws one depth slice of a 3D scalar texture over a screen quad: a debugging view of the
    uploaded volume and the test that pins down upload order and linear filtering."""
    import gpu

    def build():
        interface = gpu.types.GPUStageInterfaceInfo("piv_slice_preview_iface")
        interface.smooth("VEC2", "uv")
        info = gpu.types.GPUShaderCreateInfo()
        info.vertex_in(0, "VEC2", "position")
        info.vertex_out(interface)
        info.sampler(0, "FLOAT_3D", "volume_texture")
        info.push_constant("FLOAT", "slice_depth")
        info.fragment_out(0, "VEC4", "out_colour")
        info.vertex_source(source("slice_preview_vert"))
        info.fragment_source(source("slice_preview_frag"))
        return gpu.shader.create_from_info(info)

    return cached_shader("slice_preview", build)

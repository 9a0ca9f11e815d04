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


def _screen_quad_shader(name, samplers, push_constants, fragment_sources):
    """A helper shader over a screen quad (``slice_preview_vert`` gives ``uv``):
    ``samplers`` [(type, name)] in slot order, ``push_constants`` [(type, name)]."""
    import gpu

    def build():
        interface = gpu.types.GPUStageInterfaceInfo(f"piv_{name}_iface")
        interface.smooth("VEC2", "uv")
        info = gpu.types.GPUShaderCreateInfo()
        info.vertex_in(0, "VEC2", "position")
        info.vertex_out(interface)
        for slot, (kind, sampler) in enumerate(samplers):
            info.sampler(slot, kind, sampler)
        for kind, constant in push_constants:
            info.push_constant(kind, constant)
        info.fragment_out(0, "VEC4", "out_colour")
        info.vertex_source(source("slice_preview_vert"))
        info.fragment_source("\n".join(source(part) for part in fragment_sources))
        return gpu.shader.create_from_info(info)

    return cached_shader(name, build)


def slice_preview_shader():
    """Draws one depth slice of a 3D scalar texture over a screen quad: a debugging view of the
    uploaded volume and the test that pins down upload order and linear filtering."""
    return _screen_quad_shader("slice_preview", [("FLOAT_3D", "volume_texture")],
                               [("FLOAT", "slice_depth")],
                               ("volume_axes", "slice_preview_frag"))


def gradient_probe_shader():
    """Writes the shader gradient (gradient.glsl) of a 3D scalar texture at the texture
    coordinates stored per pixel in ``probe_points`` (RGBA32F, xyz): the test that pins the
    volume shaders' gradient to ``core.shading.gradient_grid``."""
    return _screen_quad_shader("gradient_probe",
                               [("FLOAT_3D", "volume_texture"), ("FLOAT_2D", "probe_points")],
                               [("VEC3", "box_size")],
                               ("volume_axes", "gradient", "gradient_probe_frag"))


def _volume_program(name, defines, uniform_blocks, samplers, fragment_source):
    """A volume program over the screen rectangle (volume_vert gives ``slab_index``)."""
    import gpu
    from .variants import glsl_struct

    interface = gpu.types.GPUStageInterfaceInfo(f"piv_volume_iface_{name}")
    interface.flat("INT", "slab_index")
    info = gpu.types.GPUShaderCreateInfo()
    for define, value in defines.items():
        info.define(define, value)
    info.typedef_source(glsl_struct())
    for slot, block in enumerate(uniform_blocks):
        info.uniform_buf(slot, "VolumeParams", block)
    info.push_constant("INT", "slab_base")
    info.vertex_in(0, "VEC2", "position")
    info.vertex_out(interface)
    for sampler in samplers:
        info.sampler(sampler.slot, sampler.glsl_type, sampler.name)
    info.fragment_out(0, "VEC4", "out_colour")
    info.vertex_source(source("volume_vert"))
    info.fragment_source(fragment_source)
    return gpu.shader.create_from_info(info)


def volume_shader(variant):
    """The compiled program of a :class:`gpu_shaders.variants.VolumeVariant`: each variant
    its own, so a scene pays only for the features it uses; the variant says its defines,
    samplers and sources."""
    return cached_shader(variant.cache_key, lambda: _volume_program(
        variant.fragment_body, variant.defines(), ["params"], variant.samplers(),
        "\n".join(source(name) for name in variant.fragment_sources())))


def interleaved_shader(variant):
    """The compiled program of a :class:`gpu_shaders.variants.InterleavedVariant`: several
    ray-cast volumes marched in one pass, each with its own uniform block ``params_s<i>``."""
    from .variants import slot_suffix
    return cached_shader(variant.cache_key, lambda: _volume_program(
        "interleaved", variant.defines(),
        ["params" + slot_suffix(i) for i in range(len(variant.slots))],
        [bound.sampler for bound in variant.samplers()], variant.fragment_source(source)))

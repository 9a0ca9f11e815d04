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
        info.fragment_source(source("volume_axes") + "\n" + source("slice_preview_frag"))
        return gpu.shader.create_from_info(info)

    return cached_shader("slice_preview", build)


def gradient_probe_shader():
    """Writes the shader gradient (gradient.glsl) of a 3D scalar texture at the texture
    coordinates stored per pixel in ``probe_points`` (RGBA32F, xyz): the test that pins the
    volume shaders' gradient to ``core.shading.gradient_grid``."""
    import gpu

    def build():
        interface = gpu.types.GPUStageInterfaceInfo("piv_gradient_probe_iface")
        interface.smooth("VEC2", "uv")
        info = gpu.types.GPUShaderCreateInfo()
        info.vertex_in(0, "VEC2", "position")
        info.vertex_out(interface)
        info.sampler(0, "FLOAT_3D", "volume_texture")
        info.sampler(1, "FLOAT_2D", "probe_points")
        info.push_constant("VEC3", "box_size")
        info.fragment_out(0, "VEC4", "out_colour")
        info.vertex_source(source("slice_preview_vert"))
        info.fragment_source("\n".join(source(name) for name in
                                       ("volume_axes", "gradient", "gradient_probe_frag")))
        return gpu.shader.create_from_info(info)

    return cached_shader("gradient_probe", build)


TECHNIQUES = ("OBJECT_SLABS", "VIEW_SLABS", "RAYCAST")
CLASSIFICATIONS = ("PRE_CLASSIFIED", "POST_CLASSIFIED", "PRE_INTEGRATED")

MODES = ("DVR", "ISOSURFACES", "MIXED")

# Mirrors the struct in volume_params.glsl: 2 mat4 + 11 vec4, all std140-aligned.
PARAMS_FLOATS = 2 * 16 + 11 * 4


def volume_shader(technique, classification, mode="DVR", shading=False, split=False):
    """The volume shader for one technique, classification, mode and shading switch: each a
    compiled variant, so a scene pays only for the features it uses. ``split`` (ray caster,
    pre-integrated, not isosurface mode): every segment is integrated as its two halves, with
    the midpoint sampled (``raycast_frag.glsl``, ``core.render_plan.plan_frame``)."""
    import gpu
    if technique not in TECHNIQUES:
        raise ValueError(f"unknown technique {technique!r}; expected one of {TECHNIQUES}")
    if classification not in CLASSIFICATIONS:
        raise ValueError(f"unknown classification {classification!r}")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
    shading = bool(shading) and mode != "ISOSURFACES"
    uses_gradients = shading or mode != "DVR"
    # Gradients are central differences of the scalar texture (gradient.glsl).
    uses_scalar = classification != "PRE_CLASSIFIED" or uses_gradients
    split = (bool(split) and technique == "RAYCAST" and classification == "PRE_INTEGRATED"
             and mode != "ISOSURFACES")

    body = "raycast_frag" if technique == "RAYCAST" else "slab_frag"

    def build():
        interface = gpu.types.GPUStageInterfaceInfo(f"piv_volume_iface_{body}")
        interface.flat("INT", "slab_index")
        info = gpu.types.GPUShaderCreateInfo()
        info.define("CLASSIFICATION", str(CLASSIFICATIONS.index(classification)))
        info.define("MODE", str(MODES.index(mode)))
        info.define("SHADING", "1" if shading else "0")
        info.define("SPLIT_SEGMENTS", "1" if split else "0")
        info.typedef_source(source("volume_params"))
        info.uniform_buf(0, "VolumeParams", "params")
        info.vertex_in(0, "VEC2", "position")
        info.vertex_out(interface)
        info.sampler(0, "DEPTH_2D", "scene_depth")
        if uses_scalar:
            info.sampler(1, "FLOAT_3D", "volume_texture")
        if mode != "ISOSURFACES":
            if classification == "PRE_CLASSIFIED":
                info.sampler(2, "FLOAT_3D", "classified_volume")
            elif classification == "PRE_INTEGRATED":
                info.sampler(2, "FLOAT_2D_ARRAY", "preintegration_table")
            else:
                info.sampler(2, "FLOAT_2D", "transfer_function")
        if mode != "DVR":
            info.sampler(4, "FLOAT_2D", "iso_table")
            info.sampler(5, "FLOAT_2D", "iso_weight")
        info.fragment_out(0, "VEC4", "out_colour")
        info.vertex_source(source("volume_vert"))
        parts = ["volume_axes"] + (["gradient"] if uses_gradients else []) + ["volume_common", body]
        info.fragment_source("\n".join(source(name) for name in parts))
        return gpu.shader.create_from_info(info)

    # Both slab stacks share one fragment program; only their plane function differs.
    return cached_shader(("volume", body, classification, mode, shading, split), build)

# SPDX-License-Identifier: GPL-3.0-or-later
"""GLSL sources (``*.glsl`` beside this file) and the create-info builders that compile them.

Shaders are built with ``gpu.shader.create_from_info`` only, every varying declared through
``GPUStageInterfaceInfo`` so the same code runs on OpenGL, Metal and Vulkan. Compiled shaders
are cached by name and variant; ``clear_cache`` drops them on unregister.

Each volume GLSL file says at its top what it needs: ``Requires:`` the files that must come
before it (``name.glsl``, or ``name.glsl when CONDITION`` on the variant's defines;
``nothing``) and ``Reads:`` the defines it tests. The loader reads them: :func:`ordered`
puts a variant's files in an order that satisfies every requirement and refuses a variant
that lacks a required file or a define a file reads.
"""

import re
from functools import lru_cache
from pathlib import Path

_DIRECTORY = Path(__file__).resolve().parent
_shader_cache = {}


@lru_cache(maxsize=None)
def source(name):
    """Text of ``gpu_shaders/<name>.glsl``."""
    path = _DIRECTORY / f"{name}.glsl"
    return path.read_text(encoding="utf-8")


_COMMENT_HEAD = re.compile(r"(?:\s*/\*.*?\*/)+", re.S)
_CLAUSE = re.compile(r"\b(Requires|Reads):(.*?)\.(?=\s|$)", re.S)


@lru_cache(maxsize=None)
def header(name):
    """(requires, reads) of ``<name>.glsl`` from its leading comments: requires a tuple of
    (file name, condition or None), reads a tuple of define names; None for a clause the
    file does not have."""
    match = _COMMENT_HEAD.match(source(name))
    text = re.sub(r"^\s*\*(?!/) ?", " ", match.group(0) if match else "", flags=re.M)
    clauses = {kind: " ".join(body.split()) for kind, body in _CLAUSE.findall(text)}
    requires = reads = None
    if "Requires" in clauses:
        requires = []
        for item in clauses["Requires"].split(","):
            item = item.strip()
            if item == "nothing":
                continue
            file, _when, condition = item.partition(" when ")
            if not file.endswith(".glsl"):
                raise ValueError(f"{name}.glsl: Requires names {file!r}, not a .glsl file")
            requires.append((file[:-len(".glsl")], condition.strip() or None))
        requires = tuple(requires)
    if "Reads" in clauses:
        reads = tuple(item.strip() for item in clauses["Reads"].split(",") if item.strip())
    return requires, reads


_IDENTIFIER = re.compile(r"\b[A-Za-z_]\w*\b")


def evaluate(condition, defines):
    """A GLSL preprocessor condition (identifiers, integers, == != < > <= >=, && || !,
    parentheses) on ``defines`` {name: integer text}; an undefined name is an error, as in
    GLSL."""
    def value(match):
        name = match.group(0)
        if name not in defines:
            raise ValueError(f"{name} is not defined (in {condition!r})")
        return f"({int(defines[name])})"
    python = _IDENTIFIER.sub(value, condition)
    python = python.replace("&&", " and ").replace("||", " or ")
    python = re.sub(r"!(?!=)", " not ", python)
    return bool(eval(python, {"__builtins__": {}}, {}))   # only the tokens above remain


def ordered(names, defines):
    """``names`` (GLSL files without .glsl) in an order where each comes after the files
    it requires (otherwise in the order given); ValueError when a file lacks a
    ``Requires:`` clause, requires a file that is not in ``names`` or reads a define that is
    not in ``defines``."""
    names = list(dict.fromkeys(names))
    placed = []

    def visit(name, chain):
        if name in placed:
            return
        if name in chain:
            raise ValueError(f"GLSL files require each other: {' -> '.join(chain + [name])}")
        requires, reads = header(name)
        if requires is None:
            raise ValueError(f"{name}.glsl has no 'Requires:' clause at its top")
        for needed in reads or ():
            if needed not in defines:
                raise ValueError(f"{name}.glsl reads {needed}, which the variant does not define")
        for required, condition in requires:
            if required in names:
                visit(required, chain + [name])
            elif condition is None or evaluate(condition, defines):
                raise ValueError(f"{name}.glsl requires {required}.glsl, which the variant "
                                 f"does not include")
        placed.append(name)

    for name in names:
        visit(name, [])
    return placed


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


def _volume_program(name, defines, typedefs, uniform_blocks, samplers, fragment_source):
    """A volume program over the screen rectangle (volume_vert gives ``slab_index``):
    ``typedefs`` the generated structs, ``uniform_blocks`` [(struct name, block name)]."""
    import gpu

    interface = gpu.types.GPUStageInterfaceInfo(f"piv_volume_iface_{name}")
    interface.flat("INT", "slab_index")
    info = gpu.types.GPUShaderCreateInfo()
    for define, value in defines.items():
        info.define(define, value)
    info.typedef_source(typedefs)
    for slot, (struct, block) in enumerate(uniform_blocks):
        info.uniform_buf(slot, struct, block)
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
        variant.fragment_body, variant.defines(), variant.typedefs(),
        [("VolumeParams", "params")], variant.samplers(),
        "\n".join(source(name) for name in variant.fragment_sources())))


def interleaved_shader(variant):
    """The compiled program of a :class:`gpu_shaders.variants.InterleavedVariant`: several
    ray-cast volumes marched in one pass, each with its own uniform block ``params_s<i>``."""
    from .variants import slot_suffix
    blocks = [("VolumeParams" + slot_suffix(i), "params" + slot_suffix(i))
              for i in range(len(variant.slots))]
    return cached_shader(variant.cache_key, lambda: _volume_program(
        "interleaved", variant.defines(), variant.typedefs(), blocks,
        [bound.sampler for bound in variant.samplers()], variant.fragment_source(source)))

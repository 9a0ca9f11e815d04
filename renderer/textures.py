# SPDX-License-Identifier: GPL-3.0-or-later
"""numpy arrays to GPU textures, with the axis order and formats the shaders expect.

Texture data is always uploaded as a FLOAT ``gpu.types.Buffer`` (the GPU converts to the
internal format), C-order with the texture's first axis fastest. A Buffer made from a
C-contiguous float32 array wraps the array's memory, so such data is uploaded without a
copy; 3D textures take the ``[x, y, z]`` array as it is (see :func:`volume_texture`).
"""

import numpy as np
import gpu


def float_buffer(data):
    """The FLOAT Buffer of ``data`` in C order: a copy only where ``data`` is not already
    C-contiguous float32 (the Buffer then wraps the array; it must stay unchanged until the
    texture is made)."""
    flat = np.ascontiguousarray(data, dtype=np.float32).reshape(-1)
    return gpu.types.Buffer("FLOAT", flat.size, flat)


def float_texture(size, data, format, filtered=True, layers=0):
    """A texture of ``size`` (2 or 3 ints) from C-order float data, its first axis fastest."""
    texture = gpu.types.GPUTexture(tuple(size), layers=layers, format=format,
                                   data=float_buffer(data))
    texture.filter_mode(filtered)
    texture.extend_mode("EXTEND")
    return texture


def volume_texture(data, format="R16F", filtered=True):
    """A 3D texture from an array indexed ``[x, y, z]`` or ``[x, y, z, channel]``.

    The texture holds the array in its C order, unchanged: its width runs along the data's z
    (fastest in memory), its height along y, its depth along x, so a C-contiguous float32
    array (what ``volume_source`` keeps) is uploaded without a copy, and a 512³ field needs
    no 512 MiB transposed copy. Shaders swap the coordinates back (``volume_axes`` in
    gpu_shaders/volume_axes.glsl): data coordinate u maps to voxel index ``u * n - 0.5``
    (texel centres).
    """
    data = np.asarray(data, dtype=np.float32)
    if data.ndim not in (3, 4):
        raise ValueError(f"volume data must be 3D (+ channels), got shape {data.shape}")
    return float_texture(data.shape[2::-1], data, format, filtered)


def table_texture(table, format="RGBA32F", filtered=True):
    """A 2D texture from ``table[i_f, i_b, ...]``: x = back index, y = front index, so a
    lookup is ``texture(table, (vec2(sb, sf) * (N-1) + 0.5) / N)`` (texel centres)."""
    table = np.asarray(table, dtype=np.float32)
    return float_texture((table.shape[1], table.shape[0]), table, format, filtered)


def table_stack_texture(stack):
    """2D array texture from (layers, N_front, N_back, 4), one layer per segment length."""
    layers, size_f, size_b, _ = stack.shape
    return float_texture((size_b, size_f), stack, "RGBA32F", True, layers=layers)

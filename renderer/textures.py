# SPDX-License-Identifier: GPL-3.0-or-later
"""numpy arrays to GPU textures, with the axis order and formats the shaders expect.

Texture data is always uploaded as a FLOAT ``gpu.types.Buffer`` (the GPU converts to the
internal format), C-order with the texture's x axis fastest.
"""

import numpy as np
import gpu


def float_texture(size, data, format, filtered=True, layers=0):
    """A texture of ``size`` (2 or 3 ints) from C-order float data, x fastest."""
    flat = np.ascontiguousarray(data, dtype=np.float32).ravel()
    texture = gpu.types.GPUTexture(tuple(size), layers=layers, format=format,
                                   data=gpu.types.Buffer("FLOAT", flat.size, flat))
    texture.filter_mode(filtered)
    texture.extend_mode("EXTEND")
    return texture


def volume_texture(data, format="R16F", filtered=True):
    """A 3D texture from an array indexed ``[x, y, z]`` or ``[x, y, z, channel]``.

    OpenGL wants x fastest in memory, so the C-order buffer is the array transposed to
    ``[z, y, x]``. Texture coordinate u maps to voxel index ``u * n - 0.5`` (texel centres).
    """
    data = np.asarray(data, dtype=np.float32)
    if data.ndim not in (3, 4):
        raise ValueError(f"volume data must be 3D (+ channels), got shape {data.shape}")
    axes = (2, 1, 0) if data.ndim == 3 else (2, 1, 0, 3)
    return float_texture(data.shape[:3], data.transpose(axes), format, filtered)


def table_texture(table, format="RGBA32F", filtered=True):
    """A 2D texture from ``table[i_f, i_b, ...]``: x = back index, y = front index, so a
    lookup is ``texture(table, (vec2(sb, sf) * (N-1) + 0.5) / N)`` (texel centres)."""
    table = np.asarray(table, dtype=np.float32)
    return float_texture((table.shape[1], table.shape[0]), table, format, filtered)


def table_stack_texture(stack):
    """2D array texture from (layers, N_front, N_back, 4), one layer per segment length."""
    layers, size_f, size_b, _ = stack.shape
    return float_texture((size_b, size_f), stack, "RGBA32F", True, layers=layers)

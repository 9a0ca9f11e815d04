# SPDX-License-Identifier: GPL-3.0-or-later
"""numpy arrays to GPU textures, with the axis order and formats the shaders expect."""

import numpy as np
import gpu


def volume_texture(data, format="R16F", filtered=True):
    """A 3D texture from a scalar array indexed ``[x, y, z]``.

    OpenGL wants x fastest in memory, so the C-order buffer is the array transposed to
    ``[z, y, x]``. Texture coordinate u maps to voxel index ``u * n - 0.5`` (texel centres).
    """
    data = np.asarray(data, dtype=np.float32)
    if data.ndim != 3:
        raise ValueError(f"volume data must be 3D, got shape {data.shape}")
    flat = np.ascontiguousarray(data.transpose(2, 1, 0)).ravel()
    buffer = gpu.types.Buffer("FLOAT", flat.size, flat)
    texture = gpu.types.GPUTexture(data.shape, format=format, data=buffer)
    texture.filter_mode(filtered)
    texture.extend_mode("EXTEND")
    return texture


def table_texture(table, format="RGBA32F"):
    """A 2D RGBA texture from ``table[i_f, i_b, 4]``: x = back index, y = front index, so a
    lookup is ``texture(table, vec2(sb, sf) * (N-1)/N + 0.5/N)`` (texel centres)."""
    table = np.asarray(table, dtype=np.float32)
    if table.ndim != 3 or table.shape[2] != 4:
        raise ValueError(f"table must be (N, N, 4), got {table.shape}")
    size_f, size_b = table.shape[:2]
    flat = np.ascontiguousarray(table).ravel()
    buffer = gpu.types.Buffer("FLOAT", flat.size, flat)
    texture = gpu.types.GPUTexture((size_b, size_f), format=format, data=buffer)
    texture.filter_mode(True)
    texture.extend_mode("EXTEND")
    return texture

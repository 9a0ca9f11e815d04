# SPDX-License-Identifier: GPL-3.0-or-later
"""Mantaflow's per-frame cache configuration (``<cache>/config/config_####.uni``): where the
frame's grids sit in the domain. numpy only.

Blender writes it beside every baked frame (``MANTA::writeConfiguration``): gzip of the
domain's state as raw little-endian fields, in this order: active fields (int), resolution
(3 int), dx, dt (float), p0, p1, dp0 (3 float each: the domain's mesh bounds in object space
at the bake), shift (3 int), object shift (3 float), the object's world matrix at the bake
(16 float, column-major), base resolution, adaptive min and max cell (3 int each), active
colour (3 float), total time (4 bytes) and the cache version (4 characters, "C01\\0").

An adaptive domain's frame covers cells ``res_min … res_max`` of the base grid; Blender (and
Cycles, which reads the evaluated mesh's texture space) place it on the box
``p0 + cell·res_min … p0 + cell·res_max`` with ``cell = (p1 - p0) / base_res``, shifted back
to where the domain was at the bake when it has moved since. The file is untrusted: its
size, counts and numbers are checked.
"""

from dataclasses import dataclass
import gzip
import os
import struct

import numpy as np

from .readers import VolumeReadError

# The layout above; 204 bytes once decompressed.
_LAYOUT = "<i3i2f3f3f3f3i3f16f3i3i3i3f4s4s"
_SIZE = struct.calcsize(_LAYOUT)
# Larger files are not a configuration (a 204-byte record compresses to ~100 bytes).
MAX_FILE_BYTES = 64 * 1024
# Grid edges beyond this are not a simulation this extension can draw (nor Blender).
MAX_RESOLUTION = 1 << 14


@dataclass(frozen=True)
class MantaConfig:
    """The fields of a frame's configuration that place its grids."""
    resolution: tuple      # the frame's grid size (adaptive: res_max - res_min)
    base_resolution: tuple
    res_min: tuple
    res_max: tuple
    p0: tuple              # domain mesh bounds at the bake, object space
    p1: tuple
    object_matrix: np.ndarray   # 4x4, the domain's world matrix at the bake
    dt: float = 0.0        # the frame's length in Mantaflow time (velocity: cells per unit)

    def adaptive_box(self, cell=None):
        """(low, high) object-space box of this frame's cells: cells ``res_min … res_max``
        from ``p0``. ``cell``: the cell size Blender uses now (:func:`domain_cell_size`),
        by default the bake's, ``(p1 - p0) / base_res``."""
        p0, p1 = np.asarray(self.p0), np.asarray(self.p1)
        if cell is None:
            cell = (p1 - p0) / np.asarray(self.base_resolution, dtype=np.float64)
        cell = np.asarray(cell, dtype=np.float64)
        return (p0 + cell * np.asarray(self.res_min), p0 + cell * np.asarray(self.res_max))


def domain_base_resolution(mesh_size, object_scale, resolution_max):
    """The base grid Blender derives from a domain as it is now (``fluid.cc``,
    ``manta_set_domain_from_mesh``): ``resolution_max`` cells along the longest side of the
    scaled mesh, the others in proportion (rounded, at least 4)."""
    size = np.abs(np.asarray(mesh_size, dtype=np.float64) * np.asarray(object_scale))
    longest = int(np.argmax(size))        # the first of equal sides, as Blender tests them
    scale = resolution_max / size[longest] if size[longest] > 0 else 0.0
    base = [max(int(side * scale + 0.5), 4) for side in size]
    base[longest] = int(resolution_max)
    return tuple(base)


def domain_cell_size(mesh_size, object_scale, resolution_max):
    """The object-space cell size Blender places an adaptive domain's cells with: the mesh
    size over :func:`domain_base_resolution` of the domain as it is *now*. After a
    non-uniform scale that is not the bake's cell size (Blender re-derives it from the scaled
    domain but keeps the baked cell indices), and Cycles draws the frame there."""
    base = np.asarray(domain_base_resolution(mesh_size, object_scale, resolution_max))
    return np.asarray(mesh_size, dtype=np.float64) / base


def read_config(path):
    """The :class:`MantaConfig` of ``path``; :class:`VolumeReadError` naming it when the file
    is missing, not gzip, too short or holds impossible values."""
    try:
        size = os.path.getsize(path)
    except OSError:
        raise VolumeReadError(path, "Mantaflow cache configuration not found") from None
    if size > MAX_FILE_BYTES:
        raise VolumeReadError(path, f"not a Mantaflow cache configuration ({size} bytes)")
    try:
        with gzip.open(path, "rb") as stream:
            raw = stream.read(MAX_FILE_BYTES + 1)
    except (OSError, EOFError, gzip.BadGzipFile) as error:
        raise VolumeReadError(path, f"unreadable Mantaflow cache configuration ({error})") \
            from None
    if len(raw) < _SIZE:
        raise VolumeReadError(path, f"truncated Mantaflow cache configuration ({len(raw)} of "
                                    f"{_SIZE} bytes)")
    fields = struct.unpack_from(_LAYOUT, raw)
    resolution, p0, p1 = fields[1:4], fields[6:9], fields[9:12]
    matrix = np.array(fields[21:37], dtype=np.float64).reshape(4, 4).T
    base, res_min, res_max = fields[37:40], fields[40:43], fields[43:46]
    counts = np.array(resolution + base)
    if not (np.all(counts >= 1) and np.all(counts <= MAX_RESOLUTION)):
        raise VolumeReadError(path, f"impossible grid resolution {resolution} / {base}")
    if not (np.all(np.abs(res_min) <= MAX_RESOLUTION) and np.all(np.abs(res_max) <= MAX_RESOLUTION)
            and np.all(np.subtract(res_max, res_min) == np.asarray(resolution))):
        raise VolumeReadError(path, f"inconsistent adaptive cells {res_min}–{res_max} for "
                                    f"resolution {resolution}")
    if not (np.all(np.isfinite(p0 + p1)) and np.all(np.isfinite(matrix))
            and np.all(np.asarray(p1) > np.asarray(p0))):
        raise VolumeReadError(path, f"impossible domain bounds {p0} – {p1}")
    dt = float(fields[5])
    if not (np.isfinite(dt) and dt >= 0.0):
        raise VolumeReadError(path, f"impossible frame length {dt}")
    return MantaConfig(tuple(resolution), tuple(base), tuple(res_min), tuple(res_max),
                       tuple(p0), tuple(p1), matrix, dt)

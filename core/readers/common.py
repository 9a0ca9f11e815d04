# SPDX-License-Identifier: GPL-3.0-or-later
"""What every volume reader shares: the error type, :class:`VolumeFile`, element types
(NRRD / C names and numpy dtypes), file checks, and the one float32 conversion that checks
values are finite. bpy-free (numpy and the standard library only)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .processing import _factors, downsample

_TILE = 32  # tile edge for transposing copies


class VolumeReadError(ValueError):
    """A volume file could not be read. ``path`` is the file at fault; the message names it."""

    def __init__(self, path, message: str):
        self.path = os.fspath(path)
        super().__init__(f"{self.path}: {message}")


def _err(where, message: str) -> VolumeReadError:
    """An error for ``where``: a path, or ``(path, prefix)`` for a file a header names."""
    if isinstance(where, tuple):
        return VolumeReadError(where[0], where[1] + message)
    return VolumeReadError(where, message)


@dataclass(eq=False)
class VolumeFile:
    """A volume read from a file.

    data        float32 C-contiguous array indexed ``[x, y, z]`` (see the module docstring
                for how each format's axis order maps to x, y, z); all values finite.
    voxel_size  (vx, vy, vz): spacing of the voxel centres in file units (NRRD: the norms of
                the ``space directions`` vectors, or ``spacings``; 1.0 when the file says
                nothing).
    source      the path the data was read from (for NRRD: the header file), as given.
    value_range (min, max) of ``data`` as Python floats (may be equal for constant data; use
                :func:`data_range` for a mapping range that is never empty).
    metadata    format-specific details: always ``format``, ``dtype`` (the file's element
                type) and ``shape``; NRRD adds ``fields``, ``key_values``, ``space``,
                ``space_directions``, ``space_origin``, ``encoding``, ``data_files``.
    """

    data: np.ndarray
    voxel_size: tuple
    source: str
    value_range: tuple
    metadata: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple:
        """``(nx, ny, nz)``."""
        return tuple(self.data.shape)

    @property
    def extent(self) -> tuple:
        """Edge lengths of the volume box, ``n * voxel_size`` per axis."""
        return tuple(float(n * v) for n, v in zip(self.data.shape, self.voxel_size))

    def downsampled(self, factor) -> "VolumeFile":
        """A box-filtered copy (see :func:`downsample`).

        The box extent is kept exactly: the new voxel size is ``extent / new_n`` per axis (equal
        to ``voxel_size * factor`` when the factor divides the size).
        """
        data = downsample(self.data, factor)
        voxel = tuple(float(n * v / m) for n, v, m in zip(self.data.shape, self.voxel_size, data.shape))
        meta = dict(self.metadata)
        meta["downsample"] = _factors(factor)
        meta["original_shape"] = tuple(self.data.shape)
        return VolumeFile(data, voxel, self.source, (float(data.min()), float(data.max())), meta)


# ------------------------------------------------------------------------------------------
# dtypes

_C_TYPE_NAMES = (
    (("signed char", "int8", "int8_t"), "i1"),
    (("uchar", "unsigned char", "uint8", "uint8_t"), "u1"),
    (("short", "short int", "signed short", "signed short int", "int16", "int16_t"), "i2"),
    (("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"), "u2"),
    (("int", "signed int", "int32", "int32_t"), "i4"),
    (("uint", "unsigned int", "uint32", "uint32_t"), "u4"),
    (("longlong", "long long", "long long int", "signed long long", "signed long long int",
      "int64", "int64_t"), "i8"),
    (("ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"), "u8"),
    (("float",), "f4"),
    (("double",), "f8"),
)
#: NRRD ``type:`` spellings (and the C names RAW headers use) -> numpy type code.
NRRD_TYPES = {name: code for names, code in _C_TYPE_NAMES for name in names}


def _norm_words(text: str) -> str:
    return " ".join(text.lower().split())


def parse_dtype(dtype) -> np.dtype:
    """A numpy dtype from a numpy dtype-like or a C / NRRD type name.

    Strings are looked up as C / NRRD names first, so ``"float"`` is float32, ``"int"`` int32
    and ``"double"`` float64 (C meaning, not numpy's); anything else goes to ``np.dtype``
    (``"uint16"``, ``"<f4"``, ``np.int16`` ...). Only bool, integer and float types are
    accepted. Raises ``ValueError`` for anything else.
    """
    if isinstance(dtype, str) and _norm_words(dtype) in NRRD_TYPES:
        return np.dtype(NRRD_TYPES[_norm_words(dtype)])
    try:
        dt = np.dtype(dtype)
    except TypeError as exc:
        raise ValueError(f"unknown data type {dtype!r}") from exc
    if dt.kind not in "biuf" or dt.fields is not None or dt.subdtype is not None:
        raise ValueError(f"unsupported data type {dtype!r} (need bool, integer or float)")
    return dt


def _with_endianness(dt: np.dtype, endianness: str, path) -> np.dtype:
    e = str(endianness).lower()
    if e not in ("little", "big"):
        raise VolumeReadError(path, f"endianness must be 'little' or 'big', got {endianness!r}")
    if dt.itemsize == 1:
        return dt
    target = dt.newbyteorder("<" if e == "little" else ">")
    if dt.byteorder in "<>" and dt != target:
        raise VolumeReadError(
            path, f"data type {dt.str!r} has an explicit byte order that contradicts endianness={e!r}")
    return target



# ------------------------------------------------------------------------------------------
# shared helpers


def _check_file(path) -> str:
    p = os.fspath(path)
    if not os.path.exists(p):
        raise VolumeReadError(p, "file not found")
    if not os.path.isfile(p):
        raise VolumeReadError(p, "not a regular file")
    return p


def _file_size(path) -> int:
    try:
        return os.path.getsize(path)
    except OSError as exc:
        raise VolumeReadError(path, f"cannot read file: {exc}") from exc


def _shape3(shape, path) -> tuple:
    try:
        dims = tuple(int(n) for n in shape)
        ok = len(dims) == 3 and all(int(n) == n for n in shape)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise VolumeReadError(path, f"shape must be three integers (nx, ny, nz), got {shape!r}")
    if min(dims) < 1:
        raise VolumeReadError(path, f"shape {dims} has a zero or negative size")
    return dims


def _voxel3(spacing, path) -> tuple:
    try:
        v = tuple(float(s) for s in spacing)
    except (TypeError, ValueError):
        v = ()
    if len(v) != 3 or not all(math.isfinite(s) and s > 0 for s in v):
        raise VolumeReadError(path, f"spacing must be three positive finite numbers, got {spacing!r}")
    return v


def _to_float32(array, path) -> tuple:
    """One C-contiguous float32 copy of ``array`` (any layout), checked finite; (data, range)."""
    out = np.empty(array.shape, dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):
        if array.flags.c_contiguous or array.ndim != 3:
            np.copyto(out, array, casting="unsafe")
        else:  # a transposed view: copy in tiles, which keeps both sides in cache
            b = _TILE
            for i in range(0, array.shape[0], b):
                for j in range(0, array.shape[1], b):
                    np.copyto(out[i:i + b, j:j + b], array[i:i + b, j:j + b], casting="unsafe")
        lo, hi = float(out.min()), float(out.max())
    if not (math.isfinite(lo) and math.isfinite(hi)):
        bad = int(np.count_nonzero(~np.isfinite(out)))
        extra = ", or values beyond the float32 range" if array.dtype.kind == "f" and array.dtype.itemsize > 4 else ""
        raise VolumeReadError(path, f"data contains {bad} non-finite value(s) (NaN or inf{extra})")
    return out, (lo, hi)


def _memmap(path, dtype, offset, count, label):
    try:
        return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=(count,))
    except (OSError, ValueError) as exc:
        raise _err(label, f"cannot map data: {exc}") from exc

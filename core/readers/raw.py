# SPDX-License-Identifier: GPL-3.0-or-later
"""Headerless (or fixed-header) binary RAW volumes: shape, type, byte order and axis order
come from the caller, since the file says nothing about them."""

from __future__ import annotations

from .common import (VolumeFile, VolumeReadError, _check_file, _file_size, _memmap, _shape3,
                     _to_float32, _voxel3, _with_endianness, parse_dtype)


def read_raw(path, shape, dtype, *, endianness: str = "little", header_bytes: int = 0,
             spacing=(1.0, 1.0, 1.0), order: str = "C") -> VolumeFile:
    """Read a headerless (or fixed-header) binary volume.

    shape         ``(nx, ny, nz)``, always in x, y, z order whatever ``order`` is.
    dtype         numpy dtype-like or C name (:func:`parse_dtype`: ``"uint8"``, ``"uint16"``,
                  ``"float"`` = float32, ``"double"`` ...).
    endianness    ``"little"`` or ``"big"`` byte order of multi-byte values (a dtype with an
                  explicit contradicting byte order such as ``">u2"`` with ``"little"`` is an
                  error).
    header_bytes  bytes to skip at the start of the file; ``-1`` means the data is the last
                  ``nx*ny*nz*itemsize`` bytes of the file, whatever precedes it.
    spacing       voxel size (vx, vy, vz).
    order         ``"C"`` (default): x fastest, the file is a C array ``[nz][ny][nx]``;
                  ``"F"``: z fastest, the file is a C array ``[nx][ny][nz]``.

    The file size must be exactly ``header_bytes + nx*ny*nz*itemsize`` (with ``-1``: at
    least the data size); otherwise the error names the file, the expected and the actual
    byte count.
    """
    p = _check_file(path)
    dims = _shape3(shape, p)
    try:
        dt = parse_dtype(dtype)
    except ValueError as exc:
        raise VolumeReadError(p, str(exc)) from exc
    dt = _with_endianness(dt, endianness, p)
    voxel = _voxel3(spacing, p)
    o = str(order).upper()
    if o not in ("C", "F"):
        raise VolumeReadError(p, f"order must be 'C' (x fastest) or 'F' (z fastest), got {order!r}")
    try:
        header = int(header_bytes)
    except (TypeError, ValueError):
        header = None
    if header is None or header < -1 or header != header_bytes:
        raise VolumeReadError(p, f"header_bytes must be an integer >= 0 (or -1), got {header_bytes!r}")

    count = dims[0] * dims[1] * dims[2]
    nbytes = count * dt.itemsize
    size = _file_size(p)
    if header == -1:
        if size < nbytes:
            raise VolumeReadError(
                p, f"file too small: expected at least {nbytes} bytes of data "
                   f"({dims[0]}x{dims[1]}x{dims[2]} x {dt.itemsize} bytes), actual size {size} bytes")
        offset = size - nbytes
    else:
        offset = header
        expected = header + nbytes
        if size != expected:
            what = "truncated" if size < expected else "larger than expected"
            raise VolumeReadError(
                p, f"file size mismatch ({what}): expected {expected} bytes (header {header} + "
                   f"{dims[0]}x{dims[1]}x{dims[2]} x {dt.itemsize} bytes), actual size {size} bytes")

    flat = _memmap(p, dt, offset, count, p)
    view = flat.reshape(dims[::-1]).transpose(2, 1, 0) if o == "C" else flat.reshape(dims)
    data, vrange = _to_float32(view, p)
    del view, flat
    meta = {"format": "raw", "dtype": dt.str, "shape": dims, "endianness": str(endianness).lower(),
            "header_bytes": offset, "order": o}
    return VolumeFile(data, voxel, p, vrange, meta)

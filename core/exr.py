# SPDX-License-Identifier: GPL-3.0-or-later
"""EXR export/import of pre-integration tables (OpenEXR 3.x Python API), bpy-free.

Image layout: one RGBA scanline image of ``size x size`` pixels, pixel ``(x = i_b, y = i_f)``
(row = front index, column = back index, ``s = i/(size-1)``), premultiplied scene-linear RGBA,
FLOAT (32-bit) or HALF channels, ZIP compression (lossless: the round trip is bit-exact).
In a game engine: ``u = (sb*(size-1) + 0.5)/size``, ``v = (sf*(size-1) + 0.5)/size`` with
``v`` measured from the top row (EXR y grows downwards; flip ``v`` for bottom-up APIs).

Header attributes (all prefixed ``piv_``):

============================  ==================================================
``piv_size``                  int, table size N
``piv_segment_length``        float (32-bit EXR attribute, for tools)
``piv_segment_length_exact``  string, ``repr`` of the float64 length (exact)
``piv_method``                ``exact`` / ``integral``
``piv_colour_model``          ``tau_c`` / ``associated``
``piv_tf_digest``             hex digest of the transfer function
``piv_layout``                human-readable layout description
``piv_format_version``        int, 1
============================  ==================================================
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["write_table_exr", "read_table_exr", "FORMAT_VERSION"]

FORMAT_VERSION = 1
_LAYOUT = ("table[y=i_front, x=i_back] = premultiplied RGBA of a segment, "
           "s = i/(size-1), scene-linear")
_HALF_MAX = float(np.finfo(np.float16).max)


def _openexr():
    try:
        import OpenEXR  # noqa: PLC0415 -- optional dependency, imported on use
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("OpenEXR (pip package 'OpenEXR' >= 3.3) is needed for EXR I/O") \
            from exc
    return OpenEXR


def write_table_exr(path, table, *, segment_length, method, colour_model, tf_digest,
                    half=False, extra=None):
    """Write ``table`` (``(N, N, 4)``) to ``path`` as an RGBA EXR with ``piv_*`` metadata.

    half=False stores FLOAT channels (the float32 table bit-exactly); half=True stores HALF
    channels (``table.astype(float16)`` bit-exactly; values beyond the half range raise).
    ``extra``: optional ``{name: str | int | float}`` header attributes (stored as given).
    """
    openexr = _openexr()
    arr = np.asarray(table)
    if arr.ndim != 3 or arr.shape[0] != arr.shape[1] or arr.shape[2] != 4:
        raise ValueError(f"table must have shape (N, N, 4), got {arr.shape}")
    if arr.shape[0] < 2:
        raise ValueError("table size must be >= 2")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"table must be floating point, got {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("table contains NaN or inf")
    d = float(segment_length)
    if not (math.isfinite(d) and d > 0.0):
        raise ValueError(f"segment_length must be > 0, got {segment_length!r}")
    for name, value in (("method", method), ("colour_model", colour_model),
                        ("tf_digest", tf_digest)):
        if not isinstance(value, str) or not value:
            raise ValueError(f"{name} must be a non-empty string, got {value!r}")
    if half:
        if np.any(np.abs(arr) > _HALF_MAX):
            raise ValueError("table values exceed the half-float range; use half=False")
        pixels = np.ascontiguousarray(arr, dtype=np.float16)
    else:
        pixels = np.ascontiguousarray(arr, dtype=np.float32)
    header = {
        "compression": openexr.ZIP_COMPRESSION,
        "type": openexr.scanlineimage,
        "piv_size": int(arr.shape[0]),
        "piv_segment_length": d,
        "piv_segment_length_exact": repr(d),
        "piv_method": method,
        "piv_colour_model": colour_model,
        "piv_tf_digest": tf_digest,
        "piv_layout": _LAYOUT,
        "piv_format_version": FORMAT_VERSION,
    }
    for key, value in (extra or {}).items():
        if not isinstance(key, str) or key in header:
            raise ValueError(f"bad or reserved extra attribute name {key!r}")
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise ValueError(f"extra attribute {key!r} must be str, int or float")
        header[key] = value
    path = os.fspath(path)
    with openexr.File(header, {"RGBA": pixels}) as exr_file:
        exr_file.write(path)
    return path


def read_table_exr(path):
    """Read a table written by :func:`write_table_exr`.

    Returns ``(table, metadata)``: the ``(N, N, 4)`` array in the stored precision (float32,
    or float16 for half files) and ``{"size", "segment_length", "method", "colour_model",
    "tf_digest", "half", "format_version", "header"}`` (``header``: all raw attributes).
    """
    openexr = _openexr()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    with openexr.File(path) as exr_file:
        header = dict(exr_file.header())
        channels = exr_file.channels()
        if "RGBA" in channels:
            table = np.array(channels["RGBA"].pixels)
        elif all(c in channels for c in "RGBA"):
            table = np.stack([np.asarray(channels[c].pixels) for c in "RGBA"], axis=-1)
        else:
            raise ValueError(f"{path}: no RGBA channels (found {sorted(channels)})")
    if "piv_size" not in header:
        raise ValueError(f"{path}: not a pre-integration table (no piv_size attribute)")
    exact = header.get("piv_segment_length_exact")
    seg = float(exact) if isinstance(exact, str) else float(header.get("piv_segment_length"))
    size = int(header["piv_size"])
    if table.shape != (size, size, 4):
        raise ValueError(f"{path}: pixel data {table.shape} does not match piv_size {size}")
    meta = {
        "size": size,
        "segment_length": seg,
        "method": header.get("piv_method"),
        "colour_model": header.get("piv_colour_model"),
        "tf_digest": header.get("piv_tf_digest"),
        "half": table.dtype == np.float16,
        "format_version": int(header.get("piv_format_version", 0)),
        "header": header,
    }
    return table, meta


def write_rgba_exr(path, rgba):
    """An RGBA float32 image ``(H, W, 4)``, top row first, as a plain EXR (ZIP)."""
    openexr = _openexr()
    pixels = np.ascontiguousarray(rgba, dtype=np.float32)
    if pixels.ndim != 3 or pixels.shape[2] != 4:
        raise ValueError(f"rgba must have shape (H, W, 4), got {pixels.shape}")
    header = {"compression": openexr.ZIP_COMPRESSION, "type": openexr.scanlineimage}
    with openexr.File(header, {"RGBA": pixels}) as exr_file:
        exr_file.write(os.fspath(path))
    return path


def read_rgba_exr(path):
    """An EXR's RGBA channels as float32 (H, W, 4), top row first (A = 1 where absent)."""
    openexr = _openexr()
    with openexr.File(os.fspath(path)) as exr_file:
        channels = exr_file.channels()
        if "RGBA" in channels:
            return np.array(channels["RGBA"].pixels, dtype=np.float32)
        if "RGB" in channels:
            rgb = np.array(channels["RGB"].pixels, dtype=np.float32)
            return np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,), np.float32)], axis=-1)
        planes = [np.asarray(channels[c].pixels, dtype=np.float32) if c in channels else None
                  for c in "RGBA"]
        if any(p is None for p in planes[:3]):
            raise ValueError(f"{path}: no RGB(A) channels (found {sorted(channels)})")
        if planes[3] is None:
            planes[3] = np.ones_like(planes[0])
        return np.stack(planes, axis=-1)


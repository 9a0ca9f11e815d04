# SPDX-License-Identifier: GPL-3.0-or-later
"""NumPy ``.npy`` volumes: the stored array is taken as already indexed ``[x, y, z]``."""

from __future__ import annotations

import numpy as np

from .common import VolumeFile, VolumeReadError, _check_file, _to_float32, _voxel3, parse_dtype


def read_npy(path, *, mmap: bool = True, spacing=(1.0, 1.0, 1.0)) -> VolumeFile:
    """Read a 3D NumPy ``.npy`` array, taken as already indexed ``[x, y, z]``.

    ``mmap`` maps the file instead of loading it (one in-memory copy: the float32 result).
    ``spacing`` is the voxel size (the format stores none). Pickled/object, structured,
    complex and string arrays are refused, as are non-3D and zero-size arrays.
    """
    p = _check_file(path)
    voxel = _voxel3(spacing, p)
    try:
        arr = np.load(p, mmap_mode="r" if mmap else None, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise VolumeReadError(p, f"not a readable .npy file ({exc})") from exc
    if not isinstance(arr, np.ndarray):  # an .npz archive
        close = getattr(arr, "close", None)
        if close:
            close()
        raise VolumeReadError(p, "not a .npy array (an .npz archive?)")
    try:
        dt = parse_dtype(arr.dtype)
    except ValueError as exc:
        raise VolumeReadError(p, str(exc)) from exc
    if arr.ndim != 3:
        raise VolumeReadError(p, f"expected a 3D array, got shape {arr.shape}")
    if arr.size == 0:
        raise VolumeReadError(p, f"array has a zero-size axis, shape {arr.shape}")
    data, vrange = _to_float32(arr, p)
    meta = {"format": "npy", "dtype": dt.str, "shape": tuple(arr.shape),
            "fortran_order": bool(arr.flags.f_contiguous and not arr.flags.c_contiguous)}
    del arr
    return VolumeFile(data, voxel, p, vrange, meta)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Volume file readers: NumPy ``.npy``, headerless RAW and NRRD (``.nrrd`` / ``.nhdr``).

bpy-free (numpy and the standard library only); the import operator turns a
:class:`VolumeFile` into a Blender Volume (docs/design.md §3, §6) and maps its data range to the scalar
``s`` in [0, 1] with :func:`data_range` / :func:`normalise` (docs/design.md §2).

Axis conventions
----------------
``VolumeFile.data`` is a C-contiguous float32 array indexed ``data[x, y, z]`` (the convention
of :class:`core.volume.VolumeGrid` and :mod:`core.fields`). How each format's file order maps
to ``x, y, z``:

* **NRRD**: the first axis of ``sizes`` is the fastest in the file and becomes ``x``, the
  second ``y``, the third (slowest) ``z``. ``sizes: 4 3 2`` gives ``data.shape == (4, 3, 2)``.
* **RAW**: ``shape`` is always given as ``(nx, ny, nz)``. With the default ``order="C"`` the
  file is x-fastest (x varies fastest, then y, then z), i.e. the file holds a C-order array of
  shape ``(nz, ny, nx)``: the layout of nearly every RAW volume dump, of VTK and of NRRD. It
  is what ``np.ascontiguousarray(data_xyz.transpose(2, 1, 0)).tofile(path)`` writes.
  ``order="F"`` is the other way round: z fastest, the file holds a C-order array of shape
  ``(nx, ny, nz)``, i.e. what ``data_xyz.tofile(path)`` writes from a C-contiguous ``[x, y, z]``
  numpy array.
* **.npy**: the stored array is taken as already indexed ``[x, y, z]`` (its own C/Fortran
  flag is honoured by numpy, so ``np.save(path, data_xyz)`` round-trips exactly).

Values are converted to float32 (integers above 2**24 lose precision, float64 is rounded).
``value_range`` is the (min, max) of the float32 data; data containing NaN or inf (including
float64 values beyond the float32 range) is rejected, never silently repaired.

Errors
------
Every problem with a file (missing, truncated, longer than the header says, a wrong or
malformed header, an unsupported type/encoding/dimension, non-finite values, a zero-size or
non-3D array) raises :class:`VolumeReadError`, a :class:`ValueError` whose message starts
with the file's path. A reader either returns a complete :class:`VolumeFile` or raises:
there are no partial results.

Memory
------
Readers hold at most about two copies of the data: RAW (and raw-encoded NRRD) data is
memory-mapped at its offset and converted once into the float32 result; ``.npy`` files are
memory-mapped by default; compressed NRRD data is streamed in bounded chunks into one
preallocated array of the file's type and then converted.

Modules
-------
One module per format (:mod:`.npy`, :mod:`.raw`, :mod:`.nrrd`); :mod:`.registry` maps
format names and file extensions to their readers and holds the dispatcher
:func:`read_volume`; :mod:`.common` holds what the readers share (:class:`VolumeFile`,
:class:`VolumeReadError`, element types, the checked float32 conversion);
:mod:`.processing` what is done with the data afterwards (:func:`data_range`,
:func:`normalise`, :func:`downsample`). Every public name is importable from
``core.readers``.
"""

from .common import NRRD_TYPES, VolumeFile, VolumeReadError, parse_dtype
from .npy import read_npy
from .nrrd import read_nrrd
from .processing import (checked_value_range, constant_range, data_range, downsample,
                         downsample_factor_for, downsample_factors, normalise)
from .raw import read_raw
from .registry import (EXTENSIONS, FORMATS, READERS, SUPPORTED_EXTENSIONS, VolumeFormat,
                       format_of, read_volume)

__all__ = [
    "VolumeFile",
    "VolumeReadError",
    "SUPPORTED_EXTENSIONS",
    "read_volume",
    "read_npy",
    "read_raw",
    "read_nrrd",
    "parse_dtype",
    "data_range",
    "normalise",
    "downsample",
    "downsample_factor_for",
    "downsample_factors",
    "constant_range",
    "checked_value_range",
    "NRRD_TYPES",
    "VolumeFormat",
    "FORMATS",
    "READERS",
    "EXTENSIONS",
    "format_of",
]

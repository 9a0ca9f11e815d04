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
"""

from __future__ import annotations

import bz2
import gzip
import math
import os
import re
import zlib
from dataclasses import dataclass, field

import numpy as np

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
]

#: File extensions :func:`read_volume` dispatches on (lower case, with the dot).
SUPPORTED_EXTENSIONS = (".npy", ".raw", ".nrrd", ".nhdr")

_CHUNK = 1 << 20  # bytes per streamed read of compressed data (bounds the temporaries)
_TILE = 32  # tile edge for transposing copies
_MAX_HEADER_LINE = 1 << 20
_MAX_HEADER_BYTES = 16 << 20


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


# ------------------------------------------------------------------------------------------
# .npy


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


# ------------------------------------------------------------------------------------------
# RAW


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


# ------------------------------------------------------------------------------------------
# NRRD

_NRRD_MAGIC = re.compile(r"^NRRD000[1-9]$")
_ENCODINGS = {"raw": "raw", "txt": "ascii", "text": "ascii", "ascii": "ascii", "hex": "hex",
              "gz": "gzip", "gzip": "gzip", "bz2": "bzip2", "bzip2": "bzip2"}
_VECTOR = re.compile(r"\(([^()]*)\)|(none)", re.IGNORECASE)


def _field_key(name: str) -> str:
    """NRRD field names may be written with or without spaces ("byte skip" / "byteskip")."""
    return "".join(name.lower().split())


def _read_nrrd_header(f, path):
    """Parse the header from the open binary file ``f``.

    Returns (fields, key_values, data_lines, data_offset). ``fields`` maps normalised field
    names to (original name, value); ``data_lines`` are the file names that follow a
    ``data file: LIST`` line; ``data_offset`` is the byte just after the blank line that ends
    the header, or None when the header ends at the end of the file.
    """
    magic = f.readline(64).rstrip(b"\r\n")
    if not _NRRD_MAGIC.match(magic.decode("latin-1")):
        raise VolumeReadError(path, f"not a NRRD file (magic {magic[:16]!r}, expected 'NRRD000X')")
    fields, key_values, data_lines = {}, {}, []
    in_list = False
    total = len(magic)
    lineno = 1
    while True:
        raw = f.readline(_MAX_HEADER_LINE)
        lineno += 1
        total += len(raw)
        if not raw:
            return fields, key_values, data_lines, None
        if len(raw) >= _MAX_HEADER_LINE or total > _MAX_HEADER_BYTES:
            raise VolumeReadError(path, f"header line {lineno} is too long (binary data in the header?)")
        line = raw.decode("utf-8", errors="replace").rstrip("\r\n")
        if not line.strip():
            return fields, key_values, data_lines, f.tell()
        if in_list:
            data_lines.append(line.strip())
            continue
        if line.startswith("#"):
            continue
        kv, fd = line.find(":="), line.find(": ")
        if kv != -1 and (fd == -1 or kv < fd):
            key_values[line[:kv]] = line[kv + 2:]
            continue
        if fd == -1:  # tolerate "field:value" and "field:" (empty value)
            fd = line.find(":")
            if fd == -1:
                raise VolumeReadError(path, f"malformed header line {lineno}: {line[:80]!r}")
        name, value = line[:fd].strip(), line[fd + 1:].strip()
        key = _field_key(name)
        if not key:
            raise VolumeReadError(path, f"malformed header line {lineno}: {line[:80]!r}")
        if key in fields:
            raise VolumeReadError(path, f"header field {name!r} given twice (line {lineno})")
        fields[key] = (name, value)
        if key == "datafile" and value.split()[:1] and value.split()[0].upper() == "LIST":
            in_list = True


def _ints(text, what, path):
    try:
        return [int(t) for t in text.split()]
    except ValueError:
        raise VolumeReadError(path, f"bad {what} {text!r} (expected integers)") from None


def _vectors(text, what, path):
    """Parse "(a,b,c) (d,e,f) none ..." into a list of tuples or None."""
    out, pos = [], 0
    text = text.strip()
    for m in _VECTOR.finditer(text):
        if text[pos:m.start()].strip():
            raise VolumeReadError(path, f"bad {what} {text!r}")
        pos = m.end()
        if m.group(2):
            out.append(None)
            continue
        try:
            out.append(tuple(float(t) for t in m.group(1).split(",")))
        except ValueError:
            raise VolumeReadError(path, f"bad {what} {text!r}") from None
    if text[pos:].strip() or not out:
        raise VolumeReadError(path, f"bad {what} {text!r}")
    return out


def _data_files(value, extra_lines, header_path, dim, sizes):
    """(list of data file paths, elements per file) for a ``data file:`` value."""
    base = os.path.dirname(os.path.abspath(header_path))

    def resolve(name):
        return os.path.normpath(name if os.path.isabs(name) else os.path.join(base, name))

    tokens = value.split()
    subdim = None
    if tokens and tokens[0].upper() == "LIST":
        if len(tokens) > 2:
            raise VolumeReadError(header_path, f"bad data file field {value!r}")
        if len(tokens) == 2:
            subdim = _ints(tokens[1], "data file subdimension", header_path)[0]
        names = [n for n in extra_lines if n]
        if not names:
            raise VolumeReadError(header_path, "data file LIST names no files")
    elif len(tokens) in (4, 5) and "%" in tokens[0]:
        nums = _ints(" ".join(tokens[1:]), "data file range", header_path)
        start, stop, step = nums[:3]
        subdim = nums[3] if len(nums) == 4 else None
        if step == 0:
            raise VolumeReadError(header_path, f"data file step is 0 in {value!r}")
        idx = range(start, stop + (1 if step > 0 else -1), step)
        try:
            names = [tokens[0] % i for i in idx]
        except (TypeError, ValueError):
            raise VolumeReadError(header_path, f"bad data file format {tokens[0]!r}") from None
        if not names:
            raise VolumeReadError(header_path, f"data file range {value!r} names no files")
    else:
        if not value:
            raise VolumeReadError(header_path, "empty data file field")
        return [resolve(value)], math.prod(sizes)

    total = math.prod(sizes)
    if subdim is None:
        subdim = dim - 1
    if not 1 <= subdim <= dim:
        raise VolumeReadError(header_path, f"data file subdimension {subdim} outside 1..{dim}")
    per_file = math.prod(sizes[:subdim])
    if per_file * len(names) != total:
        raise VolumeReadError(
            header_path, f"{len(names)} data files of {per_file} samples each do not make up "
                         f"the {total} samples of sizes {' '.join(map(str, sizes))}")
    return [resolve(n) for n in names], per_file


def _skip_lines(f, n, label):
    for _ in range(n):
        if not f.readline():
            raise _err(label, f"file ends within the {n} skipped lines (line skip)")


def _stream_into(stream, out, byte_skip, label, what):
    """Fill ``out`` (a 1-D array) from a decompressing stream, after skipping ``byte_skip``
    decompressed bytes; the stream must then be exhausted."""
    view = memoryview(out.view(np.uint8).reshape(-1))
    n = len(view)
    try:
        remaining = byte_skip
        while remaining > 0:
            got = len(stream.read(min(remaining, _CHUNK)))
            if not got:
                raise _err(label, f"{what} data ends within the byte skip")
            remaining -= got
        pos = 0
        while pos < n:
            got = stream.readinto(view[pos:min(n, pos + _CHUNK)])
            if not got:
                raise _err(
                    label, f"truncated {what} data: expected {n} bytes after decompression, got {pos}")
            pos += got
        if stream.read(1):
            raise _err(label, f"{what} data is longer than the header's sizes "
                                         f"(expected {n} bytes after decompression)")
    except (OSError, EOFError, zlib.error, ValueError) as exc:
        if isinstance(exc, VolumeReadError):
            raise
        raise _err(label, f"corrupt {what} data ({exc})") from exc
    finally:
        view.release()


def _read_text_values(f, count, label, hexadecimal, dtype):
    text = f.read().decode("latin-1")
    if hexadecimal:
        digits = "".join(text.split())
        try:
            raw = bytes.fromhex(digits)
        except ValueError:
            raise _err(label, "bad hex data") from None
        if len(raw) != count * dtype.itemsize:
            raise _err(
                label, f"hex data has {len(raw)} bytes, expected {count * dtype.itemsize}")
        return np.frombuffer(raw, dtype=dtype)
    tokens = text.replace(",", " ").split()
    if len(tokens) != count:
        raise _err(label, f"ascii data has {len(tokens)} values, expected {count}")
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not _is_number(t))
        raise _err(label, f"bad ascii value {bad[:32]!r}") from None


def _is_number(t):
    try:
        float(t)
        return True
    except ValueError:
        return False


def _read_segment(fname, start, encoding, dtype, count, line_skip, byte_skip, out, label):
    """Read ``count`` samples of one data segment (a whole data file, or the data after an
    attached header at byte ``start``) into ``out``; or return a memmap (when ``out`` is None,
    raw encoding only)."""
    try:
        f = open(fname, "rb")
    except OSError as exc:
        raise _err(label, f"cannot open data: {exc}") from exc
    with f:
        size = os.fstat(f.fileno()).st_size
        nbytes = count * dtype.itemsize
        if encoding == "raw" and byte_skip == -1:
            if size - start < nbytes:
                raise _err(
                    label, f"truncated data: expected at least {nbytes} bytes, "
                           f"file has {max(size - start, 0)} after the header")
            offset = size - nbytes
        else:
            f.seek(start)
            _skip_lines(f, line_skip, label)
            if encoding in ("raw", "ascii", "hex"):
                f.seek(byte_skip, os.SEEK_CUR)
            offset = f.tell()
        if encoding == "raw":
            if byte_skip != -1 and size != offset + nbytes:
                what = "truncated data" if size < offset + nbytes else "data longer than the header's sizes"
                raise _err(
                    label, f"{what}: expected {offset + nbytes} bytes ({offset} before the data + "
                           f"{count} samples x {dtype.itemsize} bytes), actual size {size} bytes")
            if out is None:
                return _memmap(fname, dtype, offset, count, label)
            f.seek(offset)
            _stream_into(f, out, 0, label, "raw")
            return out
        if encoding in ("ascii", "hex"):
            out[...] = _read_text_values(f, count, label, encoding == "hex", dtype)
            return out
        if encoding == "gzip":
            stream = gzip.GzipFile(fileobj=f, mode="rb")
        else:
            stream = bz2.BZ2File(f, mode="rb")
        with stream:
            _stream_into(stream, out, byte_skip, label, encoding)
        return out


def read_nrrd(path) -> VolumeFile:
    """Read a NRRD volume: attached (``.nrrd``) or detached (``.nhdr`` + data file) header.

    Supported: ``dimension: 3`` (or 4 with a leading or trailing size-1 axis, squeezed);
    types (u)int8/16/32/64, float, double in all NRRD spellings; encodings raw, gzip/gz,
    bzip2/bz2, ascii/text/txt and hex; ``endian``; ``line skip`` and ``byte skip`` (after
    decompression for compressed encodings; ``-1`` = data at the end of the file, raw only);
    ``data file`` relative to the header's folder (single file, ``LIST`` or the
    ``<format> <min> <max> <step> [<subdim>]`` form). Voxel size = norms of the
    ``space directions`` vectors, else ``|spacings|``, else 1 (a NaN spacing also gives 1).
    The first (fastest) axis becomes x. ``space``, ``space directions`` (rows = x, y, z
    axes) and ``space origin`` are kept in ``metadata`` for placing the volume.
    """
    p = _check_file(path)
    try:
        with open(p, "rb") as f:
            fields, key_values, data_lines, data_offset = _read_nrrd_header(f, p)
    except OSError as exc:
        raise VolumeReadError(p, f"cannot read file: {exc}") from exc

    def get(key, default=None):
        return fields[key][1] if key in fields else default

    for req in ("type", "dimension", "sizes", "encoding"):
        if req not in fields:
            raise VolumeReadError(p, f"header has no {req!r} field")
    tname = _norm_words(get("type"))
    if tname not in NRRD_TYPES:
        raise VolumeReadError(p, f"unsupported NRRD type {get('type')!r}")
    dtype = np.dtype(NRRD_TYPES[tname])
    ename = get("encoding").strip().lower()
    if ename not in _ENCODINGS:
        raise VolumeReadError(p, f"unsupported NRRD encoding {get('encoding')!r}")
    encoding = _ENCODINGS[ename]
    dim = _ints(get("dimension"), "dimension", p)
    if len(dim) != 1:
        raise VolumeReadError(p, f"bad dimension {get('dimension')!r}")
    dim = dim[0]
    sizes = _ints(get("sizes"), "sizes", p)
    if len(sizes) != dim:
        raise VolumeReadError(p, f"sizes {get('sizes')!r} has {len(sizes)} entries for dimension {dim}")
    if sizes and min(sizes) < 1:
        raise VolumeReadError(p, f"sizes {get('sizes')!r} has a zero or negative size")
    if dim == 3:
        spatial = [0, 1, 2]
    elif dim == 4 and (sizes[0] == 1 or sizes[3] == 1):
        spatial = [1, 2, 3] if sizes[0] == 1 else [0, 1, 2]
    else:
        raise VolumeReadError(
            p, f"unsupported dimension {dim} with sizes {' '.join(map(str, sizes))} "
               "(need 3, or 4 with a leading or trailing size-1 axis)")

    if dtype.itemsize > 1 and encoding not in ("ascii",):
        endian = get("endian")
        if endian is None:
            raise VolumeReadError(p, f"header has no 'endian' field (needed for type {get('type')!r})")
        if endian.strip().lower() not in ("little", "big"):
            raise VolumeReadError(p, f"bad endian {endian!r}")
        dtype = dtype.newbyteorder("<" if endian.strip().lower() == "little" else ">")

    line_skip = _ints(get("lineskip", "0"), "line skip", p)
    byte_skip = _ints(get("byteskip", "0"), "byte skip", p)
    if len(line_skip) != 1 or line_skip[0] < 0:
        raise VolumeReadError(p, f"bad line skip {get('lineskip')!r}")
    if len(byte_skip) != 1 or byte_skip[0] < -1:
        raise VolumeReadError(p, f"bad byte skip {get('byteskip')!r}")
    line_skip, byte_skip = line_skip[0], byte_skip[0]
    if byte_skip == -1 and encoding != "raw":
        raise VolumeReadError(p, f"byte skip -1 needs raw encoding, not {ename!r}")

    # Voxel size and orientation.
    directions = None
    if "spacedirections" in fields:
        vecs = _vectors(get("spacedirections"), "space directions", p)
        if len(vecs) != dim:
            raise VolumeReadError(p, f"space directions has {len(vecs)} entries for dimension {dim}")
        directions = [vecs[a] for a in spatial]
        if any(v is None for v in directions) or len({len(v) for v in directions}) != 1:
            raise VolumeReadError(p, f"bad space directions {get('spacedirections')!r} for the spatial axes")
        voxel = tuple(float(np.linalg.norm(v)) for v in directions)
        if not all(math.isfinite(v) and v > 0 for v in voxel):
            raise VolumeReadError(p, f"space directions {get('spacedirections')!r} has a zero or non-finite vector")
    elif "spacings" in fields:
        try:
            sp = [float(t) for t in get("spacings").split()]
        except ValueError:
            raise VolumeReadError(p, f"bad spacings {get('spacings')!r}") from None
        if len(sp) != dim:
            raise VolumeReadError(p, f"spacings has {len(sp)} entries for dimension {dim}")
        voxel = []
        for a in spatial:
            s = abs(sp[a])
            if math.isnan(s):
                s = 1.0
            if not (math.isfinite(s) and s > 0):
                raise VolumeReadError(p, f"spacings {get('spacings')!r} has a zero or infinite spacing")
            voxel.append(s)
        voxel = tuple(voxel)
    else:
        voxel = (1.0, 1.0, 1.0)
    origin = None
    if "spaceorigin" in fields:
        o = _vectors(get("spaceorigin"), "space origin", p)
        if len(o) != 1 or o[0] is None:
            raise VolumeReadError(p, f"bad space origin {get('spaceorigin')!r}")
        origin = o[0]

    # Data.
    total = math.prod(sizes)
    if "datafile" in fields:
        files, per_file = _data_files(get("datafile"), data_lines, p, dim, sizes)
        start = 0
    else:
        if data_offset is None:
            raise VolumeReadError(p, "header is not followed by a blank line and data (truncated file?)")
        files, per_file, start = [p], total, data_offset

    def label_for(fname):
        return p if fname == p else (p, f"data file {fname}: ")

    for fname in files:
        if not os.path.isfile(fname):
            raise VolumeReadError(p, f"data file {fname} not found")

    if encoding == "raw" and len(files) == 1:
        flat = _read_segment(files[0], start, encoding, dtype, total, line_skip, byte_skip, None,
                             label_for(files[0]))
    else:
        flat = np.empty(total, dtype=np.float64 if encoding == "ascii" else dtype)
        for k, fname in enumerate(files):
            _read_segment(fname, start, encoding, dtype, per_file, line_skip, byte_skip,
                          flat[k * per_file:(k + 1) * per_file], label_for(fname))

    # File order: axis 0 fastest -> C shape reversed(sizes); transposing gives [a0, a1, a2(, a3)].
    view = flat.reshape(sizes[::-1]).transpose(tuple(range(dim - 1, -1, -1)))
    if dim == 4:
        view = view[0] if spatial[0] == 1 else view[..., 0]
    data, vrange = _to_float32(view, p)
    del view, flat

    meta = {
        "format": "nrrd",
        "dtype": dtype.str,
        "shape": tuple(data.shape),
        "encoding": encoding,
        "fields": {name: value for name, value in fields.values()},
        "key_values": key_values,
        "space": get("space"),
        "space_directions": [list(v) for v in directions] if directions else None,
        "space_origin": list(origin) if origin else None,
        "data_files": files,
    }
    return VolumeFile(data, voxel, p, vrange, meta)


# ------------------------------------------------------------------------------------------
# dispatch


def read_volume(path, **options) -> VolumeFile:
    """Read a volume file, dispatching on its extension (case-insensitive).

    ``.npy`` -> :func:`read_npy`, ``.raw`` -> :func:`read_raw` (``shape`` and ``dtype`` are
    required options), ``.nrrd`` / ``.nhdr`` -> :func:`read_nrrd`. ``options`` are passed to
    the reader (an option the reader does not take is a ``TypeError``).
    """
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    if ext == ".npy":
        return read_npy(p, **options)
    if ext == ".raw":
        missing = [k for k in ("shape", "dtype") if k not in options]
        if missing:
            raise VolumeReadError(p, f"a RAW file needs {' and '.join(missing)} (no header to read them from)")
        return read_raw(p, **options)
    if ext in (".nrrd", ".nhdr"):
        return read_nrrd(p, **options)
    raise VolumeReadError(
        p, f"unsupported file type {ext or '(no extension)'!r}; supported: {', '.join(SUPPORTED_EXTENSIONS)}")


# ------------------------------------------------------------------------------------------
# data range, normalisation, downsampling

_PERCENTILE_SAMPLES = 1 << 24


def data_range(data, mode: str = "minmax", low: float = 0.5, high: float = 99.5) -> tuple:
    """The (lo, hi) data range to map to the scalar s in [0, 1]; always ``lo < hi``.

    ``mode="minmax"``: min and max. ``mode="percentile"``: the ``low`` and ``high``
    percentiles (0 <= low < high <= 100), estimated from a regular subsample of at most
    2**24 values for large arrays; when they coincide (mostly-constant data) the min/max
    range is used instead. Non-finite values are ignored. Constant data follows
    :func:`constant_range`. Raises ``ValueError`` for an empty or
    all-non-finite array or bad arguments. Returns Python floats.
    """
    a = np.asarray(data)
    if a.size == 0:
        raise ValueError("data_range: empty data")
    if a.dtype.kind not in "biuf":
        raise ValueError(f"data_range: unsupported data type {a.dtype}")
    if a.dtype.kind == "b":
        a = a.view(np.uint8)
    if mode not in ("minmax", "percentile"):
        raise ValueError(f"data_range: mode must be 'minmax' or 'percentile', got {mode!r}")
    with np.errstate(invalid="ignore"):
        lo, hi = float(a.min()), float(a.max())
    if not (math.isfinite(lo) and math.isfinite(hi)):
        a = a[np.isfinite(a)]
        if a.size == 0:
            raise ValueError("data_range: no finite values")
        lo, hi = float(a.min()), float(a.max())
    if mode == "percentile":
        low, high = float(low), float(high)
        if not (0.0 <= low < high <= 100.0):
            raise ValueError(f"data_range: need 0 <= low < high <= 100, got {low}, {high}")
        flat = a.reshape(-1)
        if flat.size > _PERCENTILE_SAMPLES:
            flat = flat[:: -(-flat.size // _PERCENTILE_SAMPLES)]
        if not np.isfinite(flat).all():
            flat = flat[np.isfinite(flat)]
        plo, phi = (float(v) for v in np.percentile(flat, [low, high]))
        if plo < phi:
            lo, hi = plo, phi
    if not lo < hi:
        lo, hi = constant_range(lo)
    return lo, hi


def constant_range(value: float) -> tuple:
    """The range for a constant field ``value``: a positive constant (a uniform fog) maps to
    the end of the ramp, s = 1, so it shows; zero (an empty field) stays at s = 0, and so
    does a negative constant."""
    value = float(value)
    if value > 0.0:
        return 0.0, value
    return value, value + max(1.0, abs(value) * 2.0 ** -20)


def normalise(data, lo: float, hi: float, *, out=None) -> np.ndarray:
    """``clip((data - lo) / (hi - lo), 0, 1)`` as float32 (``lo < hi``). ``out`` may be
    ``data`` itself (float32) to normalise in place."""
    lo, hi = float(lo), float(hi)
    if not hi > lo:
        raise ValueError(f"normalise: need lo < hi, got {lo}, {hi}")
    a = np.asarray(data)
    if out is None:
        out = np.empty(a.shape, dtype=np.float32)
    np.subtract(a, lo, out=out, casting="unsafe")
    np.multiply(out, 1.0 / (hi - lo), out=out, casting="unsafe")
    np.clip(out, 0.0, 1.0, out=out)
    return out


def _factors(factor) -> tuple:
    vals = (factor,) * 3 if np.isscalar(factor) else tuple(factor)
    try:
        ok = len(vals) == 3 and all(int(f) == f and int(f) >= 1 for f in vals)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"downsample factor must be a positive integer or three of them, got {factor!r}")
    return tuple(int(f) for f in vals)


def downsample(data, factor) -> np.ndarray:
    """Integer box filter of a 3D array: the mean of each ``f x f x f`` block (float32).

    ``factor`` is an int or a per-axis 3-tuple. The output has ``ceil(n / f)`` voxels per
    axis; an axis not divisible by its factor is padded by replicating its last slice (edge
    padding), so the last block averages real voxels with copies of the edge. Factor 1 on all
    axes returns the data as C-contiguous float32 (no copy when it already is). Memory: the passes are
    separable, one temporary of at most ``size / f`` values.
    """
    fx, fy, fz = _factors(factor)
    a = np.asarray(data)
    if a.ndim != 3 or a.size == 0:
        raise ValueError(f"downsample needs a non-empty 3D array, got shape {a.shape}")
    a = a.astype(np.float32, copy=False)
    for axis, f in enumerate((fx, fy, fz)):
        if f == 1:
            continue
        n = a.shape[axis]
        m = -(-n // f)
        base = np.arange(m) * f
        acc = np.take(a, np.minimum(base, n - 1), axis=axis)
        for i in range(1, f):
            acc += np.take(a, np.minimum(base + i, n - 1), axis=axis)
        acc /= f
        a = acc
    return np.ascontiguousarray(a)


def downsample_factor_for(shape, max_edge: int) -> int:
    """The smallest integer factor ``f >= 1`` with ``ceil(n / f) <= max_edge`` on every axis."""
    max_edge = int(max_edge)
    if max_edge < 1:
        raise ValueError(f"max_edge must be >= 1, got {max_edge}")
    dims = [int(n) for n in shape]
    if not dims or min(dims) < 1:
        raise ValueError(f"shape must be positive sizes, got {shape!r}")
    return max(1, -(-max(dims) // max_edge))

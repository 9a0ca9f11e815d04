# SPDX-License-Identifier: GPL-3.0-or-later
"""NRRD volumes: attached (``.nrrd``) and detached (``.nhdr`` + data files) headers, raw,
gzip, bzip2, ascii and hex encodings. Compressed data is streamed in bounded chunks."""

from __future__ import annotations

import bz2
import gzip
import math
import os
import re
import zlib

import numpy as np

from .common import (NRRD_TYPES, VolumeFile, VolumeReadError, _check_file, _err, _memmap,
                     _norm_words, _to_float32)

_CHUNK = 1 << 20  # bytes per streamed read of compressed data (bounds the temporaries)
_MAX_HEADER_LINE = 1 << 20
_MAX_HEADER_BYTES = 16 << 20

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

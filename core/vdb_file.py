# SPDX-License-Identifier: GPL-3.0-or-later
"""Writing a dense float grid as an OpenVDB file (``.vdb``), uncompressed, with numpy only.

OpenVDB's own writer (``openvdb.write``) compresses every 8³ leaf with Blosc and holds the
GIL while it does: 2-3 s of one core for a 512³ field, most of ``api.add_volume``. This
writer lays the same tree out with numpy in a fraction of that and no compression, which
also makes reading the file back (Blender, Cycles, this extension) faster. The file is a
standard OpenVDB file any OpenVDB reader opens; files from other tools are still read with
Blender's bundled ``openvdb`` (``blender/vdb.py``).

What is written, in the order ``io::Archive::write`` writes it (file format version 224,
``COMPRESS_NONE``): the header (magic, versions, UUID), no file metadata, one grid
descriptor (name, ``Tree_float_5_4_3``, stream offsets), the grid's compression flags,
metadata (the caller's entries plus the statistics ``file_bbox_min``/``max``,
``file_voxel_count``, ``file_mem_bytes``, ``file_compression``), a ``ScaleTranslateMap``
transform, the tree topology (root → 32³ internal nodes → 16³ internal nodes → leaf value
masks) and the leaf buffers. The tree is that of ``FloatGrid.copyFromArray`` with tolerance
0: a voxel is active where its value is not the background 0 (-0 included), a leaf exists
where it holds an active voxel, internal nodes where they hold a leaf; inactive voxels of a
leaf keep their value.
"""

from __future__ import annotations

import os
import struct
import uuid

import numpy as np

MAGIC = 0x56444220
FILE_VERSION = 224          # OPENVDB_FILE_VERSION_MULTIPASS_IO: read by OpenVDB >= 4
LIBRARY_VERSION = (13, 0)   # informational: the writer's library version
COMPRESS_NONE = 0
NO_MASK_AND_ALL_VALS = 6    # per-node flag: every value follows, uncompressed
GRID_TYPE = "Tree_float_5_4_3"

LEAF = 8                    # leaf edge (voxels)
INTERNAL1 = 16              # leaves per edge of a lower internal node (128 voxels)
INTERNAL2 = 32              # lower internal nodes per edge of an upper one (4096 voxels)
NODE1_EDGE = LEAF * INTERNAL1
NODE2_EDGE = NODE1_EDGE * INTERNAL2

FLOAT32_MAX = float(np.finfo(np.float32).max)
# OpenVDB's ScaleTranslateMap refuses a voxel of smaller volume (a near-singular transform).
MIN_VOXEL_VOLUME = 3e-15


def check_float32_data(array, name="array"):
    """ValueError naming ``name`` when a real ``array`` holds values the float32 file cannot
    (NaN, ±inf, or beyond ±3.4e38, which the cast turns into ±inf); two reductions, no
    temporary of the data's size."""
    a = np.asarray(array)
    if a.dtype.kind != "f" or a.size == 0:
        return
    low, high = float(a.min()), float(a.max())   # NaN propagates through both
    if not (np.isfinite(low) and np.isfinite(high)):
        raise ValueError(f"{name} contains NaN or infinite values")
    if max(-low, high) > FLOAT32_MAX:
        raise ValueError(f"{name} holds values up to {max(-low, high):.3g} in magnitude, beyond "
                         f"the float32 range (±{FLOAT32_MAX:.3g}) a VDB file stores")


def checked_voxel_size(voxel_size, shape, name="voxel_size"):
    """``voxel_size`` (a positive number, or one per axis) as three floats for a grid of
    ``shape``, or ValueError naming ``name``: finite, > 0, a voxel volume OpenVDB takes
    (>= MIN_VOXEL_VOLUME) and a box within the float32 range Blender places objects in."""
    expected = "a positive number or three of them (x, y, z)"
    if voxel_size is None or isinstance(voxel_size, (str, bytes)):
        raise ValueError(f"{name} must be {expected}, got {voxel_size!r}")
    try:
        voxel = np.asarray(voxel_size, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {expected}, got {voxel_size!r}") from None
    if voxel.ndim == 0:
        voxel = np.repeat(voxel, 3)
    if voxel.shape != (3,):
        raise ValueError(f"{name} must be {expected}, got {voxel.size} values")
    if not (np.all(np.isfinite(voxel)) and np.all(voxel > 0.0)):
        raise ValueError(f"{name} must be finite and > 0, got {tuple(voxel.tolist())}")
    if float(np.prod(voxel)) < MIN_VOXEL_VOLUME:
        raise ValueError(f"{name} {tuple(voxel.tolist())} is too small: OpenVDB needs a voxel "
                         f"volume of at least {MIN_VOXEL_VOLUME:g}")
    extent = voxel * np.asarray(shape, dtype=np.float64)
    if float(extent.max()) > FLOAT32_MAX:
        raise ValueError(f"{name} {tuple(voxel.tolist())} makes a box {extent.max():.3g} "
                         f"across, beyond the float32 range (±{FLOAT32_MAX:.3g})")
    return tuple(float(v) for v in voxel)



def _string(text):
    data = text.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def _meta(name, type_name, payload):
    return _string(name) + _string(type_name) + struct.pack("<I", len(payload)) + payload


def metadata_entry(name, value):
    """One grid metadata entry: str -> string, bool -> bool, int -> int64, float -> double,
    3 ints -> vec3i, 3 floats -> vec3d."""
    if isinstance(value, str):
        return _meta(name, "string", value.encode("utf-8"))
    if isinstance(value, bool):
        return _meta(name, "bool", struct.pack("<?", value))
    if isinstance(value, (int, np.integer)):
        return _meta(name, "int64", struct.pack("<q", int(value)))
    if isinstance(value, (float, np.floating)):
        return _meta(name, "double", struct.pack("<d", float(value)))
    values = tuple(value)
    if len(values) == 3 and all(isinstance(v, (int, np.integer)) for v in values):
        return _meta(name, "vec3i", struct.pack("<3i", *(int(v) for v in values)))
    if len(values) == 3:
        return _meta(name, "vec3d", struct.pack("<3d", *(float(v) for v in values)))
    raise TypeError(f"metadata {name!r}: unsupported value {value!r}")


def _scale_translate_map(scale, translation):
    scale = np.asarray(scale, dtype=np.float64)
    if abs(float(np.prod(scale))) < MIN_VOXEL_VOLUME:
        raise ValueError(f"voxel size must be non-zero, got {tuple(scale)}")
    inverse = 1.0 / scale
    parts = (translation, scale, np.abs(scale), inverse, inverse * inverse, inverse / 2)
    return _string("ScaleTranslateMap") + b"".join(
        struct.pack("<3d", *(float(v) for v in part)) for part in parts)


def _pack_mask(bits):
    """``(k, n)`` booleans -> ``(k, n / 8)`` bytes: OpenVDB's NodeMask words (bit i of the
    node in 64-bit little-endian word i >> 6, bit i & 63)."""
    return np.packbits(bits, axis=-1, bitorder="little")


def _leaf_view(block):
    """A lower-internal-node block ``(128, 128, 128)`` as a ``(16, 16, 16, 8, 8, 8)`` view:
    leaves in OpenVDB order (offset ``x << 8 | y << 4 | z``), voxels in a leaf likewise
    (``x << 6 | y << 3 | z``)."""
    grid = block.reshape(INTERNAL1, LEAF, INTERNAL1, LEAF, INTERNAL1, LEAF)
    return grid.transpose(0, 2, 4, 1, 3, 5)


def _node_block(array, origin):
    """The lower-internal-node block at ``origin`` (zero padded past the array's edge)."""
    x, y, z = origin
    part = array[x:x + NODE1_EDGE, y:y + NODE1_EDGE, z:z + NODE1_EDGE]
    if part.shape == (NODE1_EDGE,) * 3:
        return part
    block = np.zeros((NODE1_EDGE,) * 3, dtype=np.float32)
    block[:part.shape[0], :part.shape[1], :part.shape[2]] = part
    return block


class _Node1:
    """A lower internal node that holds active voxels: its leaves' offsets and masks."""

    def __init__(self, origin, leaves, masks):
        self.origin, self.leaves, self.masks = origin, leaves, masks

    def child_mask(self):
        bits = np.zeros(INTERNAL1 ** 3, dtype=bool)
        bits[self.leaves] = True
        return _pack_mask(bits)


def _scan(array):
    """Pass 1 over the data: the lower internal nodes that hold active voxels grouped by
    upper node (both in OpenVDB order) with their leaves' value masks, and the active
    voxels' count and bounding box."""
    counts = [-(-n // NODE1_EDGE) for n in array.shape]
    uppers = {}
    voxels = 0
    low = np.full(3, np.iinfo(np.int32).max, dtype=np.int64)
    high = np.full(3, np.iinfo(np.int32).min, dtype=np.int64)
    for bx in range(counts[0]):
        for by in range(counts[1]):
            for bz in range(counts[2]):
                origin = (bx * NODE1_EDGE, by * NODE1_EDGE, bz * NODE1_EDGE)
                active = _node_block(array, origin) != 0.0
                count = int(np.count_nonzero(active))
                if not count:
                    continue
                voxels += count
                for axis in range(3):
                    others = tuple(a for a in range(3) if a != axis)
                    hits = np.flatnonzero(active.any(axis=others))
                    low[axis] = min(low[axis], origin[axis] + hits[0])
                    high[axis] = max(high[axis], origin[axis] + hits[-1])
                leaf_bits = _leaf_view(active).reshape(INTERNAL1 ** 3, LEAF ** 3)
                leaves = np.flatnonzero(leaf_bits.any(axis=1))
                masks = _pack_mask(leaf_bits if len(leaves) == INTERNAL1 ** 3
                                   else leaf_bits[leaves])
                key = (bx // INTERNAL2, by // INTERNAL2, bz // INTERNAL2)
                uppers.setdefault(key, []).append(_Node1(origin, leaves, masks))
    return uppers, voxels, (tuple(int(v) for v in low), tuple(int(v) for v in high))


def _node1_offset(node):
    x, y, z = (o // NODE1_EDGE % INTERNAL2 for o in node.origin)
    return (x * INTERNAL2 + y) * INTERNAL2 + z


def _topology(uppers):
    """Tree topology: buffer count, root (background 0, no tiles), internal nodes with
    their child masks and (zero) tile values, each leaf's value mask."""
    parts = [struct.pack("<ifII", 1, 0.0, 0, len(uppers))]
    empty2 = np.zeros(INTERNAL2 ** 3 // 8, dtype=np.uint8).tobytes()
    empty1 = np.zeros(INTERNAL1 ** 3 // 8, dtype=np.uint8).tobytes()
    tiles2 = struct.pack("<b", NO_MASK_AND_ALL_VALS) + bytes(4 * INTERNAL2 ** 3)
    tiles1 = struct.pack("<b", NO_MASK_AND_ALL_VALS) + bytes(4 * INTERNAL1 ** 3)
    for key in sorted(uppers):
        nodes = uppers[key]
        children = np.zeros(INTERNAL2 ** 3, dtype=bool)
        children[[_node1_offset(node) for node in nodes]] = True
        parts += [struct.pack("<3i", *(k * NODE2_EDGE for k in key)),
                  _pack_mask(children).tobytes(), empty2, tiles2]
        for node in nodes:
            parts += [node.child_mask().tobytes(), empty1, tiles1, node.masks.tobytes()]
    return b"".join(parts)


_RECORD = np.dtype([("mask", np.uint8, 64), ("flag", np.int8),
                    ("values", "<f4", LEAF ** 3)])     # packed: 2113 bytes, as in the file


def _write_buffers(stream, array, uppers):
    """Pass 2: each leaf's value mask, flag and 512 float32 values, in tree order. A node
    whose every leaf exists is copied into its records in one strided copy."""
    full = np.empty(INTERNAL1 ** 3, dtype=_RECORD)
    full["flag"] = NO_MASK_AND_ALL_VALS
    for key in sorted(uppers):
        for node in uppers[key]:
            leaves = _leaf_view(_node_block(array, node.origin))
            if len(node.leaves) == INTERNAL1 ** 3:
                records = full
                np.copyto(records["values"].reshape(leaves.shape), leaves)
            else:
                records = np.empty(len(node.leaves), dtype=_RECORD)
                records["flag"] = NO_MASK_AND_ALL_VALS
                records["values"] = leaves.reshape(INTERNAL1 ** 3, LEAF ** 3)[node.leaves]
            records["mask"] = node.masks
            stream.write(records.data)


def write_dense_float_grid(path, array, voxel_size, translation, name="density",
                           metadata=None):
    """Write ``array[x, y, z]`` (float32) as the float grid ``name`` of a new VDB file at
    ``path``: index ``(i, j, k)`` maps to ``(i, j, k) * voxel_size + translation``;
    ``metadata`` holds extra grid metadata (see :func:`metadata_entry`). The background is
    0. Returns ``path``."""
    array = np.ascontiguousarray(array, dtype=np.float32)
    if array.ndim != 3 or min(array.shape) < 1:
        raise ValueError(f"need a non-empty 3D array, got shape {array.shape}")
    scale = np.broadcast_to(np.asarray(voxel_size, dtype=np.float64), (3,))
    translation = np.broadcast_to(np.asarray(translation, dtype=np.float64), (3,))
    uppers, voxels, (low, high) = _scan(array)
    leaves = sum(len(node.leaves) for nodes in uppers.values() for node in nodes)
    nodes1 = sum(len(nodes) for nodes in uppers.values())
    entries = dict(metadata or {})
    entries.update({
        "name": name,
        "file_bbox_min": low,
        "file_bbox_max": high,
        "file_voxel_count": voxels,
        # what OpenVDB's memUsage would report, near enough: node buffers and masks
        "file_mem_bytes": leaves * (4 * LEAF ** 3 + 80)
        + nodes1 * (8 * INTERNAL1 ** 3 + 1100) + len(uppers) * (8 * INTERNAL2 ** 3 + 8300),
        "file_compression": "none",
    })
    grid_meta = struct.pack("<i", len(entries)) + b"".join(
        metadata_entry(key, entries[key]) for key in sorted(entries))
    head = (struct.pack("<qIIIb", MAGIC, FILE_VERSION, *LIBRARY_VERSION, 1)
            + str(uuid.uuid4()).upper().encode("ascii")
            + struct.pack("<ii", 0, 1)                        # file metadata, grid count
            + _string(name) + _string(GRID_TYPE) + _string(""))
    grid_pos = len(head) + 24
    grid_head = (struct.pack("<I", COMPRESS_NONE) + grid_meta
                 + _scale_translate_map(scale, translation))
    topology = _topology(uppers)
    block_pos = grid_pos + len(grid_head) + len(topology)
    end_pos = block_pos + leaves * _RECORD.itemsize
    with open(path, "wb") as stream:
        stream.write(head + struct.pack("<qqq", grid_pos, block_pos, end_pos))
        stream.write(grid_head)
        stream.write(topology)
        _write_buffers(stream, array, uppers)
        if stream.tell() != end_pos:
            raise AssertionError(f"VDB writer: wrote {stream.tell()} bytes, planned {end_pos}")
    return os.fspath(path)


def declared_end(path):
    """The byte offset where a VDB file's last grid ends, from its grid descriptors (the
    offsets ``io::File`` records), or None when the file has no offsets or a header this
    does not parse. A file shorter than this is truncated: OpenVDB reads uncompressed leaf
    buffers past the end of a truncated file without an error."""
    def take(stream, size):
        data = stream.read(size)
        if len(data) != size:
            raise EOFError
        return data

    def number(stream, fmt):
        return struct.unpack("<" + fmt, take(stream, struct.calcsize(fmt)))[0]

    def string(stream):
        return take(stream, number(stream, "I"))

    try:
        with open(path, "rb") as stream:
            magic, version, _major, _minor, offsets = struct.unpack("<qIIIb", take(stream, 21))
            if magic != MAGIC or not offsets or version < 218:
                return None
            take(stream, 36)                                  # UUID
            for _ in range(number(stream, "i")):              # file metadata
                string(stream), string(stream), take(stream, number(stream, "I"))
            end = None
            for _ in range(number(stream, "i")):              # grid descriptors
                string(stream), string(stream), string(stream)
                _grid, _block, grid_end = struct.unpack("<qqq", take(stream, 24))
                end = grid_end if end is None else max(end, grid_end)
                stream.seek(grid_end)
            return end
    except (OSError, EOFError, struct.error, MemoryError):
        return None

# SPDX-License-Identifier: GPL-3.0-or-later
"""Volume file readers (bpy-free): .npy, RAW, NRRD/NHDR, data range, downsampling.

Every file is generated here in ``tmp_path`` with hand-written headers. The reference array
``XYZ`` is indexed [x, y, z] with distinct values, so any axis mix-up shows. ``xfast(a)`` is
the byte layout with x varying fastest (NRRD's and RAW's default order).
"""

import bz2
import gzip
import math
import os
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

from preintegrated_volumes.core import readers
from preintegrated_volumes.core.readers import (
    VolumeFile,
    VolumeReadError,
    data_range,
    downsample,
    downsample_factor_for,
    downsample_factors,
    normalise,
    read_npy,
    read_nrrd,
    read_raw,
    read_volume,
)

NX, NY, NZ = 4, 3, 2
XYZ = (np.arange(NX * NY * NZ, dtype=np.float64).reshape(NX, NY, NZ) * 7 % 23) + 1.0
XYZ[1, 2, 1] = 40.0  # a unique maximum at a non-symmetric position


def xfast(a, dtype):
    """Bytes of ``a[x, y, z]`` with x varying fastest."""
    return np.asarray(a, dtype=dtype).tobytes(order="F")


def nrrd_bytes(lines, data=b"", magic="NRRD0004"):
    return (magic + "\n" + "".join(l + "\n" for l in lines) + "\n").encode() + data


def write(path, content):
    path.write_bytes(content)
    return path


def base_lines(type_="float", sizes=(NX, NY, NZ), encoding="raw", endian="little", dim=None):
    lines = [f"type: {type_}", f"dimension: {dim or len(sizes)}",
             "sizes: " + " ".join(map(str, sizes)), f"encoding: {encoding}"]
    if endian:
        lines.append(f"endian: {endian}")
    return lines


def assert_xyz(vf, expected=XYZ):
    assert isinstance(vf, VolumeFile)
    assert vf.data.dtype == np.float32 and vf.data.flags.c_contiguous
    assert vf.data.shape == expected.shape
    np.testing.assert_array_equal(vf.data, expected.astype(np.float32))
    assert vf.value_range == (float(expected.min()), float(expected.max()))


def raises_naming(path, *match):
    """Context: a ValueError whose message names ``path`` (and contains each ``match``)."""

    class _Ctx:
        def __enter__(self):
            self.cm = pytest.raises(ValueError)
            self.info = self.cm.__enter__()
            return self.info

        def __exit__(self, *exc):
            handled = self.cm.__exit__(*exc)
            msg = str(self.info.value)
            assert os.path.basename(os.fspath(path)) in msg, msg
            for m in match:
                assert m in msg, msg
            return handled

    return _Ctx()


# ------------------------------------------------------------------------------------------
# .npy


@pytest.mark.parametrize("mmap", [True, False])
@pytest.mark.parametrize("dtype", ["<f4", ">f8", "<u2", ">i2", "u1"])
def test_npy_round_trip(tmp_path, dtype, mmap):
    p = tmp_path / "vol.npy"
    np.save(p, XYZ.astype(dtype))
    vf = read_npy(p, mmap=mmap)
    assert_xyz(vf)
    assert vf.voxel_size == (1.0, 1.0, 1.0)
    assert vf.source == os.fspath(p)
    assert vf.metadata["format"] == "npy" and vf.metadata["shape"] == (NX, NY, NZ)


def test_npy_fortran_order_and_spacing(tmp_path):
    p = tmp_path / "f.npy"
    np.save(p, np.asfortranarray(XYZ))
    vf = read_npy(p, spacing=(0.5, 2, 3))
    assert_xyz(vf)
    assert vf.voxel_size == (0.5, 2.0, 3.0)


@pytest.mark.parametrize(
    "array, match",
    [
        (np.zeros((4, 4)), "3D"),
        (np.zeros((2, 2, 2, 2)), "3D"),
        (np.zeros((3, 0, 2)), "zero-size"),
        (np.zeros((2, 2, 2), dtype=np.complex64), "unsupported"),
        (np.array([[["a"]]]), "unsupported"),
    ],
)
def test_npy_bad_arrays(tmp_path, array, match):
    p = tmp_path / "bad.npy"
    np.save(p, array)
    with raises_naming(p, match):
        read_npy(p)


@pytest.mark.parametrize("mmap", [True, False])
def test_npy_truncated_and_garbage(tmp_path, mmap):
    p = tmp_path / "trunc.npy"
    np.save(p, XYZ)
    p.write_bytes(p.read_bytes()[:-8])
    with raises_naming(p):
        read_npy(p, mmap=mmap)
    g = write(tmp_path / "garbage.npy", b"this is not numpy data at all\n" * 4)
    with raises_naming(g):
        read_npy(g, mmap=mmap)


def test_npy_object_and_npz_refused(tmp_path):
    p = tmp_path / "obj.npy"
    np.save(p, np.array([[[None]]], dtype=object), allow_pickle=True)
    with raises_naming(p):
        read_npy(p)
    z = tmp_path / "arch.npy"
    with open(z, "wb") as f:
        np.savez(f, a=XYZ)
    with raises_naming(z, ".npz"):
        read_npy(z)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_npy_non_finite_rejected(tmp_path, bad):
    a = XYZ.copy()
    a[2, 1, 0] = bad
    p = tmp_path / "nan.npy"
    np.save(p, a)
    with raises_naming(p, "non-finite", "1 "):
        read_npy(p)


def test_float64_beyond_float32_range_rejected(tmp_path):
    a = XYZ.copy()
    a[0, 0, 0] = 1e300
    p = tmp_path / "huge.npy"
    np.save(p, a)
    with raises_naming(p, "float32 range"):
        read_npy(p)


def test_missing_file_and_directory(tmp_path):
    for fn in (read_npy, read_nrrd, lambda p: read_raw(p, (1, 1, 1), "u1")):
        with raises_naming(tmp_path / "nope.xyz", "not found"):
            fn(tmp_path / "nope.xyz")
    d = tmp_path / "folder.nrrd"
    d.mkdir()
    with raises_naming(d, "not a regular file"):
        read_nrrd(d)


# ------------------------------------------------------------------------------------------
# RAW


@pytest.mark.parametrize("endianness", ["little", "big"])
@pytest.mark.parametrize("dtype", ["uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64"])
def test_raw_round_trip_x_fastest(tmp_path, dtype, endianness):
    dt = np.dtype(dtype).newbyteorder("<" if endianness == "little" else ">")
    p = write(tmp_path / "vol.raw", xfast(XYZ, dt))
    vf = read_raw(p, (NX, NY, NZ), dtype, endianness=endianness, spacing=(0.25, 0.5, 2.0))
    assert_xyz(vf)
    assert vf.voxel_size == (0.25, 0.5, 2.0)
    assert vf.metadata["order"] == "C" and vf.metadata["shape"] == (NX, NY, NZ)


def test_raw_layout_is_c_array_zyx(tmp_path):
    """order='C': the file is the C-order bytes of a (nz, ny, nx) array."""
    zyx = np.ascontiguousarray(XYZ.transpose(2, 1, 0)).astype("<u2")
    p = write(tmp_path / "zyx.raw", zyx.tobytes())
    vf = read_raw(p, (NX, NY, NZ), "uint16")
    assert_xyz(vf)
    assert vf.data[1, 2, 1] == 40.0  # x=1, y=2, z=1


def test_raw_order_f_is_z_fastest(tmp_path):
    p = tmp_path / "xyz.raw"
    XYZ.astype("<f4").tofile(p)  # C-order [x, y, z]: z fastest
    assert_xyz(read_raw(p, (NX, NY, NZ), "float32", order="F"))


def test_raw_header_offset_and_c_type_names(tmp_path):
    header = b"H" * 37
    p = write(tmp_path / "hdr.raw", header + xfast(XYZ, ">i2"))
    assert_xyz(read_raw(p, (NX, NY, NZ), "short", endianness="big", header_bytes=37))
    # header_bytes=-1: the data is the tail of the file
    assert_xyz(read_raw(p, (NX, NY, NZ), ">i2", endianness="big", header_bytes=-1))
    # "float" is C's float (float32), "double" float64
    q = write(tmp_path / "f.raw", xfast(XYZ, "<f4"))
    assert read_raw(q, (NX, NY, NZ), "float").metadata["dtype"] == "<f4"


@pytest.mark.parametrize("delta", [-1, -9, 1, 5])
def test_raw_size_mismatch_names_expected_and_actual(tmp_path, delta):
    good = b"\x00" * 11 + xfast(XYZ, "<u2")
    content = good[:delta] if delta < 0 else good + b"\x01" * delta
    p = write(tmp_path / "mismatch.raw", content)
    expected = 11 + NX * NY * NZ * 2
    with raises_naming(p, f"expected {expected} bytes", f"actual size {len(content)} bytes"):
        read_raw(p, (NX, NY, NZ), "uint16", header_bytes=11)


def test_raw_tail_too_small(tmp_path):
    p = write(tmp_path / "small.raw", b"\x00" * 10)
    with raises_naming(p, "at least 24", "actual size 10"):
        read_raw(p, (NX, NY, NZ), "uint8", header_bytes=-1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(shape=(4, 0, 2), dtype="u1"), "zero"),
        (dict(shape=(4, -3, 2), dtype="u1"), "zero"),
        (dict(shape=(4, 6), dtype="u1"), "three integers"),
        (dict(shape=(2, 2, 2, 3), dtype="u1"), "three integers"),
        (dict(shape=(4, 3.5, 2), dtype="u1"), "three integers"),
        (dict(shape=(4, 3, 2), dtype="complex64"), "unsupported"),
        (dict(shape=(4, 3, 2), dtype="no-such-type"), "unknown"),
        (dict(shape=(4, 3, 2), dtype=">u2", endianness="little"), "contradicts"),
        (dict(shape=(4, 3, 2), dtype="u2", endianness="middle"), "endianness"),
        (dict(shape=(4, 3, 2), dtype="u1", order="Z"), "order"),
        (dict(shape=(4, 3, 2), dtype="u1", header_bytes=-2), "header_bytes"),
        (dict(shape=(4, 3, 2), dtype="u1", spacing=(1, 0, 1)), "spacing"),
        (dict(shape=(4, 3, 2), dtype="u1", spacing=(1, 1)), "spacing"),
    ],
)
def test_raw_bad_arguments(tmp_path, kwargs, match):
    p = write(tmp_path / "args.raw", b"\x00" * 48)
    with raises_naming(p, match):
        read_raw(p, **kwargs)


def test_raw_nan_rejected(tmp_path):
    a = XYZ.copy()
    a[3, 0, 1] = np.nan
    p = write(tmp_path / "nan.raw", xfast(a, "<f4"))
    with raises_naming(p, "non-finite"):
        read_raw(p, (NX, NY, NZ), "float32")


# ------------------------------------------------------------------------------------------
# NRRD


NRRD_TYPES = [
    ("uchar", "u1"), ("unsigned char", "u1"), ("uint8_t", "u1"),
    ("signed char", "i1"), ("int8", "i1"),
    ("short", "i2"), ("signed short int", "i2"), ("int16_t", "i2"),
    ("ushort", "u2"), ("unsigned short", "u2"), ("uint16", "u2"),
    ("int", "i4"), ("signed int", "i4"), ("int32_t", "i4"),
    ("uint", "u4"), ("unsigned int", "u4"),
    ("float", "f4"), ("double", "f8"),
]


@pytest.mark.parametrize("endian", ["little", "big"])
@pytest.mark.parametrize("type_, code", NRRD_TYPES)
def test_nrrd_attached_raw_types(tmp_path, type_, code, endian):
    dt = np.dtype(code).newbyteorder("<" if endian == "little" else ">")
    p = write(tmp_path / "vol.nrrd", nrrd_bytes(base_lines(type_, endian=endian), xfast(XYZ, dt)))
    vf = read_nrrd(p)
    assert_xyz(vf)
    assert vf.voxel_size == (1.0, 1.0, 1.0)
    assert vf.metadata["dtype"] == dt.str and vf.metadata["encoding"] == "raw"


def test_nrrd_first_axis_is_x(tmp_path):
    """sizes 4 3 2: the first (fastest) axis becomes x, data.shape == (4, 3, 2)."""
    flat = np.arange(24, dtype="u1")  # file order
    p = write(tmp_path / "order.nrrd", nrrd_bytes(base_lines("uchar", endian=None), flat.tobytes()))
    d = read_nrrd(p).data
    assert d.shape == (4, 3, 2)
    assert d[1, 0, 0] == 1 and d[0, 1, 0] == 4 and d[0, 0, 1] == 12 and d[3, 2, 1] == 23


def test_nrrd_spacings_and_key_values(tmp_path):
    lines = base_lines("short") + ["spacings: 0.5 -0.75 2", "# a comment", "content: test",
                                   "my key:=my value: with colon", "space: left-posterior-superior"]
    p = write(tmp_path / "sp.nrrd", nrrd_bytes(lines, xfast(XYZ, "<i2")))
    vf = read_nrrd(p)
    assert_xyz(vf)
    assert vf.voxel_size == (0.5, 0.75, 2.0)
    assert vf.metadata["key_values"] == {"my key": "my value: with colon"}
    assert vf.metadata["fields"]["content"] == "test"
    assert vf.metadata["space"] == "left-posterior-superior"


def test_nrrd_space_directions_norms_and_origin(tmp_path):
    c, s = math.cos(0.3), math.sin(0.3)
    lines = base_lines("float", endian="big") + [
        "space dimension: 3",
        f"space directions: ({2 * c!r},{2 * s!r},0) ({-3 * s!r}, {3 * c!r}, 0) (0,0,0.5)",
        "space origin: (10,-20,30.5)",
        "spacings: 9 9 9",  # ignored when space directions are present
    ]
    p = write(tmp_path / "dir.nrrd", nrrd_bytes(lines, xfast(XYZ, ">f4")))
    vf = read_nrrd(p)
    assert_xyz(vf)
    np.testing.assert_allclose(vf.voxel_size, (2.0, 3.0, 0.5), rtol=1e-12)
    assert vf.metadata["space_origin"] == [10.0, -20.0, 30.5]
    np.testing.assert_allclose(vf.metadata["space_directions"][0], (2 * c, 2 * s, 0))


def test_nrrd_4d_leading_size_one_is_squeezed(tmp_path):
    lines = base_lines("ushort", sizes=(1, NX, NY, NZ)) + [
        "space directions: none (0.5,0,0) (0,0.25,0) (0,0,4)", "kinds: scalar domain domain domain"]
    p = write(tmp_path / "four.nrrd", nrrd_bytes(lines, xfast(XYZ, "<u2")))
    vf = read_nrrd(p)
    assert_xyz(vf)
    assert vf.voxel_size == (0.5, 0.25, 4.0)
    lines = base_lines("ushort", sizes=(NX, NY, NZ, 1)) + ["spacings: 2 3 4 nan"]
    q = write(tmp_path / "four_t.nrrd", nrrd_bytes(lines, xfast(XYZ, "<u2")))
    vf = read_nrrd(q)
    assert_xyz(vf)
    assert vf.voxel_size == (2.0, 3.0, 4.0)


def test_nrrd_gzip_attached_with_line_and_byte_skip(tmp_path):
    payload = b"SKIPME" + xfast(XYZ, ">u2")  # byte skip applies after decompression
    comp = gzip.compress(payload)
    lines = base_lines("ushort", encoding="gzip", endian="big") + ["line skip: 2", "byte skip: 6"]
    p = write(tmp_path / "gz.nrrd", nrrd_bytes(lines, b"junk line 1\nline 2\n" + comp))
    vf = read_nrrd(p)
    assert_xyz(vf)
    assert vf.metadata["encoding"] == "gzip"


@pytest.mark.parametrize("spelling", ["gz", "gzip", "bz2", "bzip2"])
def test_nrrd_compressed_detached(tmp_path, spelling):
    raw = xfast(XYZ, "<f8")
    comp = gzip.compress(raw) if spelling.startswith("g") else bz2.compress(raw)
    (tmp_path / "data").mkdir()
    write(tmp_path / "data" / "vol.raw.gz", comp)
    lines = base_lines("double", encoding=spelling) + ["data file: data/vol.raw.gz"]
    p = write(tmp_path / "vol.nhdr", nrrd_bytes(lines))
    assert_xyz(read_nrrd(p))


def test_nhdr_detached_relative_to_header_not_cwd(tmp_path, monkeypatch):
    sub = tmp_path / "hdr"
    sub.mkdir()
    write(sub / "vol.img", b"PGM\n3 lines\nheader\n" + b"\xff" * 5 + xfast(XYZ, "<i4"))
    lines = base_lines("int") + ["datafile: ./vol.img", "lineskip: 3", "byte skip: 5"]
    p = write(sub / "vol.nhdr", nrrd_bytes(lines))
    monkeypatch.chdir(tmp_path)
    vf = read_nrrd(p)
    assert_xyz(vf)
    assert vf.metadata["data_files"] == [os.path.join(str(sub), "vol.img")]
    # absolute data file path and byte skip -1 (data at the end of the file)
    lines = base_lines("int") + [f"data file: {sub / 'vol.img'}", "byte skip: -1"]
    q = write(tmp_path / "abs.nhdr", nrrd_bytes(lines)[:-1])  # header may end at EOF
    assert_xyz(read_nrrd(q))


def test_nrrd_ascii_and_hex(tmp_path):
    vals = "\n".join(" ".join(f"{v:g}" for v in row) for row in XYZ.reshape(-1, order="F").reshape(-1, 4))
    for enc in ("ascii", "text", "txt"):
        p = write(tmp_path / f"{enc}.nrrd", nrrd_bytes(base_lines("float", encoding=enc, endian=None),
                                                       vals.encode() + b"\n"))
        assert_xyz(read_nrrd(p))
    hx = xfast(XYZ, ">i2").hex()
    hx = "\n".join(hx[i:i + 16] for i in range(0, len(hx), 16))
    p = write(tmp_path / "hex.nrrd", nrrd_bytes(base_lines("short", encoding="hex", endian="big"), hx.encode()))
    assert_xyz(read_nrrd(p))


def test_nrrd_multi_file_list_and_format(tmp_path):
    slices = [XYZ[:, :, z] for z in range(NZ)]
    for z, sl in enumerate(slices):
        write(tmp_path / f"sl{z:03d}.raw", xfast(sl, "<f4"))
    lines = base_lines("float") + ["data file: LIST", "sl000.raw", "sl001.raw"]
    assert_xyz(read_nrrd(write(tmp_path / "list.nhdr", nrrd_bytes(lines))))
    lines = base_lines("float") + ["data file: sl%03d.raw 0 1 1 2"]
    assert_xyz(read_nrrd(write(tmp_path / "fmt.nhdr", nrrd_bytes(lines))))
    # files that do not add up to the sizes
    lines = base_lines("float") + ["data file: sl%03d.raw 0 0 1"]
    p = write(tmp_path / "short.nhdr", nrrd_bytes(lines))
    with raises_naming(p, "do not make up"):
        read_nrrd(p)


def test_nrrd_crlf_header_and_colon_without_space(tmp_path):
    text = nrrd_bytes(base_lines("uchar", endian=None)).replace(b"\n", b"\r\n").replace(b"type: ", b"type:")
    p = write(tmp_path / "crlf.nrrd", text + xfast(XYZ, "u1"))
    assert_xyz(read_nrrd(p))


GOOD_U2 = base_lines("ushort")


def _broken_cases():
    d = xfast(XYZ, "<u2")
    gz = gzip.compress(d)
    return {
        "bad_magic": b"NRRX0004\n" + nrrd_bytes(GOOD_U2, d)[9:],
        "not_nrrd": b"\x89PNG\r\n\x1a\n" + b"\x00" * 64,
        "empty": b"",
        "no_type": nrrd_bytes(GOOD_U2[1:], d),
        "no_sizes": nrrd_bytes([l for l in GOOD_U2 if not l.startswith("sizes")], d),
        "no_encoding": nrrd_bytes([l for l in GOOD_U2 if not l.startswith("encoding")], d),
        "no_endian": nrrd_bytes(GOOD_U2[:-1], d),
        "bad_endian": nrrd_bytes(GOOD_U2[:-1] + ["endian: middle"], d),
        "block_type": nrrd_bytes(base_lines("block") + ["block size: 2"], d),
        "unknown_type": nrrd_bytes(base_lines("quaternion"), d),
        "unknown_encoding": nrrd_bytes(base_lines("ushort", encoding="zrl"), d),
        "dimension_2": nrrd_bytes(base_lines("ushort", sizes=(12, 2)), d),
        "dimension_4": nrrd_bytes(base_lines("ushort", sizes=(2, 2, 3, 2)), d),
        "dimension_5": nrrd_bytes(base_lines("ushort", sizes=(1, 4, 3, 2, 1)), d),
        "sizes_count": nrrd_bytes(base_lines("ushort", sizes=(4, 3, 2), dim=4), d),
        "zero_size": nrrd_bytes(base_lines("ushort", sizes=(4, 0, 2)), b""),
        "negative_size": nrrd_bytes(base_lines("ushort", sizes=(4, -3, 2)), d),
        "sizes_text": nrrd_bytes(GOOD_U2[:2] + ["sizes: 4 three 2"] + GOOD_U2[3:], d),
        "duplicate": nrrd_bytes(GOOD_U2 + ["type: float"], d),
        "malformed_line": nrrd_bytes(GOOD_U2 + ["this line has no colon"], d),
        "truncated": nrrd_bytes(GOOD_U2, d[:-3]),
        "too_long": nrrd_bytes(GOOD_U2, d + b"\x00\x00"),
        "header_only": nrrd_bytes(GOOD_U2)[:-1],
        "no_data": nrrd_bytes(GOOD_U2),
        "gzip_truncated": nrrd_bytes(base_lines("ushort", encoding="gzip"), gz[: len(gz) // 2]),
        "gzip_corrupt": nrrd_bytes(base_lines("ushort", encoding="gzip"), gz[:10] + b"\xde\xad" * 20 + gz[50:]),
        "gzip_not_gzip": nrrd_bytes(base_lines("ushort", encoding="gzip"), d),
        "gzip_too_much": nrrd_bytes(base_lines("ushort", encoding="gzip"), gzip.compress(d + b"\x00\x00")),
        "gzip_too_little": nrrd_bytes(base_lines("ushort", encoding="gzip"), gzip.compress(d[:-2])),
        "bz2_corrupt": nrrd_bytes(base_lines("ushort", encoding="bzip2"), b"BZh9" + b"\x00" * 40),
        "byteskip_minus_one_gzip": nrrd_bytes(base_lines("ushort", encoding="gzip") + ["byte skip: -1"], gz),
        "byteskip_bad": nrrd_bytes(GOOD_U2 + ["byte skip: -7"], d),
        "lineskip_past_end": nrrd_bytes(GOOD_U2 + ["line skip: 99"], b"\n" + d),
        "spacings_count": nrrd_bytes(GOOD_U2 + ["spacings: 1 1"], d),
        "spacings_zero": nrrd_bytes(GOOD_U2 + ["spacings: 1 0 1"], d),
        "spacings_text": nrrd_bytes(GOOD_U2 + ["spacings: 1 x 1"], d),
        "directions_count": nrrd_bytes(GOOD_U2 + ["space directions: (1,0,0) (0,1,0)"], d),
        "directions_zero": nrrd_bytes(GOOD_U2 + ["space directions: (1,0,0) (0,0,0) (0,0,1)"], d),
        "directions_junk": nrrd_bytes(GOOD_U2 + ["space directions: (1,0,0) x (0,1,0) (0,0,1)"], d),
        "directions_none": nrrd_bytes(GOOD_U2 + ["space directions: (1,0,0) none (0,0,1)"], d),
        "directions_mixed_len": nrrd_bytes(GOOD_U2 + ["space directions: (1,0,0) (0,1) (0,0,1)"], d),
        "origin_bad": nrrd_bytes(GOOD_U2 + ["space origin: 1 2 3"], d),
        "ascii_too_few": nrrd_bytes(base_lines("float", encoding="ascii", endian=None), b"1 2 3\n"),
        "ascii_bad_value": nrrd_bytes(base_lines("float", encoding="ascii", endian=None),
                                      (" ".join(["1"] * 23) + " oops").encode()),
        "hex_bad": nrrd_bytes(base_lines("uchar", encoding="hex", endian=None), b"zz" * 24),
        "hex_short": nrrd_bytes(base_lines("uchar", encoding="hex", endian=None), b"00" * 23),
        "nan_float": nrrd_bytes(base_lines("float"), np.full(24, np.nan, "<f4").tobytes()),
        "inf_double": nrrd_bytes(base_lines("double"), np.r_[np.zeros(23), np.inf].astype("<f8").tobytes()),
    }


@pytest.mark.parametrize("case", sorted(_broken_cases()))
def test_nrrd_broken_files_raise_naming_the_file(tmp_path, case):
    p = write(tmp_path / f"{case}.nrrd", _broken_cases()[case])
    with raises_naming(p) as info:
        read_nrrd(p)
    assert isinstance(info.value, VolumeReadError) and info.value.path == os.fspath(p)


def test_nrrd_truncated_message_has_byte_counts(tmp_path):
    d = xfast(XYZ, "<u2")
    p = write(tmp_path / "cut.nrrd", nrrd_bytes(GOOD_U2, d[:-3]))
    header_len = len(nrrd_bytes(GOOD_U2))
    with raises_naming(p, "truncated", f"expected {header_len + 48} bytes", f"actual size {header_len + 45}"):
        read_nrrd(p)


def test_nhdr_detached_data_problems_name_both_files(tmp_path):
    lines = base_lines("ushort") + ["data file: missing.raw"]
    p = write(tmp_path / "miss.nhdr", nrrd_bytes(lines))
    with raises_naming(p, "missing.raw", "not found"):
        read_nrrd(p)
    write(tmp_path / "short.raw", xfast(XYZ, "<u2")[:-2])
    lines = base_lines("ushort") + ["data file: short.raw"]
    p = write(tmp_path / "short.nhdr", nrrd_bytes(lines))
    with raises_naming(p, "short.raw", "truncated"):
        read_nrrd(p)
    write(tmp_path / "broken.gz", b"\x1f\x8b" + b"\x00" * 30)
    lines = base_lines("ushort", encoding="gzip") + ["data file: broken.gz"]
    p = write(tmp_path / "broken.nhdr", nrrd_bytes(lines))
    with raises_naming(p, "broken.gz"):
        read_nrrd(p)
    lines = base_lines("ushort") + ["data file: LIST"]
    p = write(tmp_path / "emptylist.nhdr", nrrd_bytes(lines))
    with raises_naming(p, "LIST"):
        read_nrrd(p)


# ------------------------------------------------------------------------------------------
# dispatch


def test_read_volume_dispatch(tmp_path):
    np.save(tmp_path / "a.npy", XYZ)
    write(tmp_path / "b.RAW", xfast(XYZ, "<u2"))
    write(tmp_path / "c.nrrd", nrrd_bytes(GOOD_U2, xfast(XYZ, "<u2")))
    write(tmp_path / "d.raw", xfast(XYZ, "<u2"))
    write(tmp_path / "e.nhdr", nrrd_bytes(GOOD_U2 + ["data file: d.raw", "spacings: 1 2 3"]))
    assert_xyz(read_volume(tmp_path / "a.npy", mmap=False))
    assert_xyz(read_volume(tmp_path / "b.RAW", shape=(NX, NY, NZ), dtype="uint16"))
    assert_xyz(read_volume(tmp_path / "c.nrrd"))
    vf = read_volume(str(tmp_path / "e.nhdr"))
    assert_xyz(vf)
    assert vf.voxel_size == (1.0, 2.0, 3.0)
    assert readers.SUPPORTED_EXTENSIONS == (".npy", ".raw", ".nrrd", ".nhdr")



def test_registry_maps_extensions_and_names_to_readers():
    assert readers.READERS == {"npy": read_npy, "raw": read_raw, "nrrd": read_nrrd}
    assert readers.EXTENSIONS == {".npy": "npy", ".raw": "raw", ".nrrd": "nrrd", ".nhdr": "nrrd"}
    assert tuple(readers.EXTENSIONS) == readers.SUPPORTED_EXTENSIONS
    assert [f.name for f in readers.FORMATS] == list(readers.READERS)
    for path, name in (("a.NPY", "npy"), ("/d/b.raw", "raw"), ("c.nhdr", "nrrd"),
                       ("c.Nrrd", "nrrd"), ("x.vdb", None), ("noext", None)):
        assert readers.format_of(path) == name, path


def test_every_public_name_importable_from_the_package():
    """``core.readers`` is a package; what callers import from it stays where it was."""
    for name in readers.__all__:
        assert hasattr(readers, name), name
    from preintegrated_volumes.core.readers import constant_range, parse_dtype, NRRD_TYPES  # noqa: F401
    assert readers.read_volume.__module__.endswith("core.readers.registry")


def test_read_volume_errors(tmp_path):
    p = write(tmp_path / "vol.vdb", b"x")
    with raises_naming(p, "unsupported file type"):
        read_volume(p)
    r = write(tmp_path / "vol.raw", b"x")
    with raises_naming(r, "shape"):
        read_volume(r, dtype="u1")
    with pytest.raises(TypeError):
        read_volume(write(tmp_path / "c.nrrd", nrrd_bytes(GOOD_U2, xfast(XYZ, "<u2"))), shape=(1, 1, 1))


# ------------------------------------------------------------------------------------------
# memory: at most ~2 copies of the data


def _peak_bytes(fn):
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("kind", ["raw", "nrrd_raw", "nrrd_gzip", "npy"])
def test_reading_holds_at_most_two_copies(tmp_path, kind, monkeypatch):
    monkeypatch.setattr(readers.nrrd, "_CHUNK", 64 << 10)  # streamed chunks small against the data
    n = (96, 80, 64)
    rng = np.random.default_rng(1)
    a = rng.integers(0, 60000, size=n).astype(np.float32)
    f32 = a.nbytes
    if kind == "raw":
        p = write(tmp_path / "m.raw", xfast(a, "<f4"))
        fn = lambda: read_raw(p, n, "float32")  # noqa: E731
    elif kind == "npy":
        p = tmp_path / "m.npy"
        np.save(p, a)
        fn = lambda: read_npy(p)  # noqa: E731
    else:
        enc = "gzip" if kind == "nrrd_gzip" else "raw"
        body = xfast(a, "<f4")
        body = gzip.compress(body, compresslevel=1) if enc == "gzip" else body
        p = write(tmp_path / "m.nrrd", nrrd_bytes(base_lines("float", sizes=n, encoding=enc), body))
        fn = lambda: read_nrrd(p)  # noqa: E731
    del a
    peak = _peak_bytes(fn)
    assert peak < 2.3 * f32, (kind, peak / f32)


# ------------------------------------------------------------------------------------------
# data range and normalisation


def test_data_range_minmax_and_percentile():
    a = np.linspace(0.0, 100.0, 1001).astype(np.float32)
    assert data_range(a) == (0.0, 100.0)
    lo, hi = data_range(a, "percentile", 1, 99)
    assert lo == pytest.approx(1.0) and hi == pytest.approx(99.0)
    b = a.copy()
    b[0] = -1e6  # an outlier moves minmax, not the percentiles
    assert data_range(b)[0] == -1e6
    assert data_range(b, "percentile")[0] == pytest.approx(data_range(a, "percentile")[0], abs=0.2)


def test_data_range_never_empty():
    # A positive constant (uniform fog) maps to the end of the ramp, so it shows; zero (an
    # empty field) and negative constants map to the start.
    for v, expected in ((0.0, 0.0), (-3.5, 0.0), (1e12, 1.0), (7, 1.0)):
        lo, hi = data_range(np.full((3, 3, 3), v, dtype=np.float32))
        assert hi > lo and float(np.float32(v)) in (lo, hi)
        s = normalise(np.full(4, v, np.float32), lo, hi)
        assert np.all(s == expected), (v, s)
    sparse = np.zeros((10, 10, 10), np.float32)
    sparse[0, 0, 0] = 50.0  # both percentiles are 0: falls back to min/max
    assert data_range(sparse, "percentile") == (0.0, 50.0)
    assert data_range(np.zeros((2, 2, 2), bool)) == (0.0, 1.0)


def test_data_range_ignores_non_finite_and_checks_arguments():
    a = np.array([np.nan, 1.0, np.inf, 3.0, -np.inf])
    assert data_range(a) == (1.0, 3.0)
    assert data_range(a, "percentile", 0, 100) == (1.0, 3.0)
    with pytest.raises(ValueError):
        data_range(np.array([np.nan]))
    with pytest.raises(ValueError):
        data_range(np.zeros(0))
    with pytest.raises(ValueError):
        data_range(a, "median")
    with pytest.raises(ValueError):
        data_range(a, "percentile", 60, 40)
    with pytest.raises(ValueError):
        normalise(a, 1.0, 1.0)


def test_normalise_maps_range_to_unit_interval_in_place():
    d = np.array([-5.0, 0.0, 5.0, 10.0, 20.0], np.float32)
    out = normalise(d, 0.0, 10.0, out=d)
    assert out is d
    np.testing.assert_allclose(d, [0.0, 0.0, 0.5, 1.0, 1.0])
    assert normalise(np.arange(3, dtype=np.uint16), 0, 2).dtype == np.float32


# ------------------------------------------------------------------------------------------
# downsampling


def _reference_box(a, f):
    f = (f,) * 3 if np.isscalar(f) else f
    m = [-(-n // k) for n, k in zip(a.shape, f)]
    pad = [(0, mm * k - n) for n, k, mm in zip(a.shape, f, m)]
    p = np.pad(a.astype(np.float64), pad, mode="edge")
    return p.reshape(m[0], f[0], m[1], f[1], m[2], f[2]).mean(axis=(1, 3, 5))


@pytest.mark.parametrize("factor", [1, 2, 3, (2, 1, 3), (5, 5, 5)])
def test_downsample_matches_edge_padded_box_filter(factor):
    rng = np.random.default_rng(3)
    a = rng.random((7, 6, 5)).astype(np.float32)
    d = downsample(a, factor)
    ref = _reference_box(a, factor)
    assert d.dtype == np.float32 and d.flags.c_contiguous and d.shape == ref.shape
    np.testing.assert_allclose(d, ref, rtol=1e-6, atol=1e-6)


def test_downsample_exact_blocks_and_errors():
    a = np.zeros((4, 4, 4))
    a[:2, :2, :2] = 8.0
    d = downsample(a, 2)
    assert d.shape == (2, 2, 2) and d[0, 0, 0] == 8.0 and d.sum() == 8.0
    assert downsample(XYZ.astype(np.float32), 1).tobytes() == XYZ.astype(np.float32).tobytes()
    for bad in (0, -1, 1.5, (2, 2), "2"):
        with pytest.raises(ValueError):
            downsample(a, bad)
    with pytest.raises(ValueError):
        downsample(np.zeros((4, 4)), 2)


def test_downsample_factor_for():
    assert downsample_factor_for((256, 256, 256), 256) == 1
    assert downsample_factor_for((257, 10, 10), 256) == 2
    assert downsample_factor_for((100, 1000, 30), 128) == 8
    for shape, m in [((513, 200, 7), 100), ((64, 64, 64), 7)]:
        f = downsample_factor_for(shape, m)
        assert max(-(-n // f) for n in shape) <= m < max(-(-n // (f - 1)) for n in shape) if f > 1 else True
    with pytest.raises(ValueError):
        downsample_factor_for((4, 4, 4), 0)



def test_downsample_factors_per_axis_keep_thin_axes_whole():
    assert downsample_factors((2048, 300, 4), 1024) == (2, 1, 1)
    assert downsample_factors((1024, 1025, 1), 1024) == (1, 2, 1)
    assert downsample_factors((5, 9, 100), 4) == (2, 3, 25)
    for shape, m in [((513, 200, 7), 100), ((64, 64, 64), 7), ((1, 1, 1), 1)]:
        factors = downsample_factors(shape, m)
        assert all(-(-n // f) <= m for n, f in zip(shape, factors))
        assert all(f == 1 or -(-n // (f - 1)) > m for n, f in zip(shape, factors))  # smallest
        assert max(factors) == downsample_factor_for(shape, m)
    for bad_shape, bad_edge in (((4, 4, 4), 0), ((4, 0, 4), 2), ((), 2)):
        with pytest.raises(ValueError):
            downsample_factors(bad_shape, bad_edge)


def test_downsample_to_a_texture_limit_per_axis():
    """What the renderer does for an oversized grid: per-axis factors, then the box filter;
    every edge ends within the limit, thin axes untouched, the input left as it was."""
    rng = np.random.default_rng(11)
    dense = rng.random((37, 5, 12)).astype(np.float32)
    before = dense.copy()
    factors = downsample_factors(dense.shape, 8)
    assert factors == (5, 1, 2)
    small = downsample(dense, factors)
    assert small.shape == (8, 5, 6) and small.dtype == np.float32 and small.flags.c_contiguous
    np.testing.assert_allclose(small, _reference_box(dense, factors), rtol=1e-6, atol=1e-6)
    assert np.array_equal(dense, before)
    # Any layout and element type gives the same float32 result.
    np.testing.assert_allclose(downsample(np.asfortranarray(dense.astype(np.float64)), factors),
                               small, rtol=1e-6, atol=1e-7)
    # Values stay within the input's range (a mean of real voxels and edge copies).
    assert dense.min() <= small.min() and small.max() <= dense.max()


def test_volume_file_downsampled_keeps_extent(tmp_path):
    p = write(tmp_path / "v.raw", xfast(XYZ, "<f4"))
    vf = read_raw(p, (NX, NY, NZ), "float32", spacing=(1.0, 2.0, 0.5))
    small = vf.downsampled(2)
    assert small.shape == (2, 2, 1)
    np.testing.assert_allclose(small.extent, vf.extent)
    assert small.voxel_size == (2.0, 3.0, 1.0)
    assert small.value_range == (float(small.data.min()), float(small.data.max()))
    assert small.metadata["downsample"] == (2, 2, 2) and small.metadata["original_shape"] == (4, 3, 2)



# ------------------------------------------------------------------------------------------
# names of numbered files (core/file_sequence.py, used by File > Import)


def test_display_name_of_files_folders_and_sequences(tmp_path):
    from preintegrated_volumes.core.file_sequence import display_name
    assert display_name("/data/ct_scan.npy") == "ct_scan"
    assert display_name("/data/smoke_0042.vdb") == "smoke_0042"
    assert display_name("/data/smoke_0042.vdb", strip_frame=True) == "smoke"
    assert display_name("/data/fire.v2-0007.vdb", strip_frame=True) == "fire.v2"
    assert display_name("/data/0042.vdb", strip_frame=True) == "0042"  # nothing else left
    assert display_name("/data/__0042.vdb", strip_frame=True) == "__0042"
    assert display_name("/data/plain.vdb", strip_frame=True) == "plain"  # no number
    folder = tmp_path / "slices.v1"
    folder.mkdir()
    assert display_name(str(folder) + os.sep) == "slices.v1"  # a folder keeps its dots
    assert display_name(str(tmp_path / "stack.tif")) == "stack"
    assert display_name("/") == "Volume"


# ------------------------------------------------------------------------------------------


def test_readers_module_is_bpy_free():
    code = "import sys, core.readers; assert not {'bpy', 'gpu'} & set(sys.modules), sorted(sys.modules)"
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for core.exr: bit-exact EXR round trip of pre-integration tables with metadata."""

import numpy as np
import pytest

OpenEXR = pytest.importorskip("OpenEXR")

from preintegrated_volumes.core.exr import read_table_exr, write_table_exr  # noqa: E402
from preintegrated_volumes.core.preintegration import build_table  # noqa: E402
from preintegrated_volumes.core.transfer import TransferFunction  # noqa: E402


@pytest.fixture(scope="module")
def tf():
    rng = np.random.default_rng(0)
    return TransferFunction.from_ramp(np.sort(rng.random(6)), rng.random((6, 4)),
                                      extinction=4.0)


def write(path, table, tf, **kw):
    return write_table_exr(path, table, segment_length=0.123456789, method="exact",
                           colour_model=tf.colour_model, tf_digest=tf.digest(), **kw)


def test_float32_round_trip_is_bit_exact(tmp_path, tf):
    table = build_table(tf, 0.123456789, 64)
    # add awkward float32 values: subnormal, tiny, zero, one
    table[0, 1] = [np.float32(1e-45), np.float32(1e-38), 0.0, 1.0]
    path = tmp_path / "table.exr"
    write(path, table, tf)
    back, meta = read_table_exr(path)
    assert back.dtype == np.float32 and back.shape == (64, 64, 4)
    np.testing.assert_array_equal(back.view(np.uint32), table.view(np.uint32))
    assert meta["size"] == 64
    assert meta["segment_length"] == 0.123456789  # exact float64 via the string attribute
    assert meta["method"] == "exact"
    assert meta["colour_model"] == "tau_c"
    assert meta["tf_digest"] == tf.digest()
    assert meta["half"] is False and meta["format_version"] == 1
    header = meta["header"]
    assert header["piv_size"] == 64
    assert abs(header["piv_segment_length"] - 0.123456789) < 1e-7  # float32 attribute
    assert "piv_layout" in header


def test_half_round_trip_is_bit_exact(tmp_path, tf):
    table = build_table(tf, 0.5, 32, "integral")
    path = tmp_path / "table_half.exr"
    write(path, table, tf, half=True)
    back, meta = read_table_exr(path)
    assert back.dtype == np.float16
    np.testing.assert_array_equal(back.view(np.uint16), table.astype(np.float16).view(np.uint16))
    assert meta["half"] is True


def test_extra_attributes(tmp_path, tf):
    table = build_table(tf, 0.5, 8)
    path = tmp_path / "extra.exr"
    write(path, table, tf, extra={"piv_note": "fire preset", "piv_stops": 6})
    _, meta = read_table_exr(path)
    assert meta["header"]["piv_note"] == "fire preset"
    assert meta["header"]["piv_stops"] == 6


@pytest.mark.parametrize("table, kw, message", [
    (np.zeros((8, 9, 4), np.float32), {}, "shape"),
    (np.zeros((8, 8, 3), np.float32), {}, "shape"),
    (np.full((8, 8, 4), np.nan, np.float32), {}, "NaN"),
    (np.full((8, 8, 4), 1e6, np.float32), {"half": True}, "half"),
    (np.zeros((8, 8, 4), np.int32), {}, "floating"),
    (np.zeros((8, 8, 4), np.float32), {"segment_length": 0.0}, "segment_length"),
    (np.zeros((8, 8, 4), np.float32), {"method": ""}, "method"),
])
def test_write_validation(tmp_path, table, kw, message):
    args = dict(segment_length=1.0, method="exact", colour_model="tau_c", tf_digest="abc")
    args.update(kw)
    with pytest.raises(ValueError, match=message):
        write_table_exr(tmp_path / "bad.exr", table, **args)


def test_read_rejects_foreign_files(tmp_path):
    path = tmp_path / "plain.exr"
    pixels = np.zeros((4, 4, 4), np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGBA": pixels}) as f:
        f.write(str(path))
    with pytest.raises(ValueError, match="piv_size"):
        read_table_exr(path)
    with pytest.raises(FileNotFoundError):
        read_table_exr(tmp_path / "missing.exr")

# SPDX-License-Identifier: GPL-3.0-or-later
"""Mantaflow's per-frame cache configuration (core/mantaflow_config.py), read from real caches
(tests/data/i20_fluid) and from damaged copies: an untrusted file fails naming itself."""

import gzip
import struct
from pathlib import Path

import numpy as np
import pytest

from preintegrated_volumes.core.mantaflow_config import MAX_FILE_BYTES, read_config
from preintegrated_volumes.core.readers import VolumeReadError

CASES = Path(__file__).parents[1] / "data" / "i20_fluid"


def test_a_domain_and_an_adaptive_frame_are_read_as_blender_wrote_them():
    plain = read_config(CASES / "smoke" / "cache" / "config" / "config_0005.uni")
    # The Quick Smoke domain: a 1.3 x 1.3 x 2.3 scaled cube at (0, 0, 1), resolution 24.
    assert plain.resolution == plain.base_resolution == (14, 14, 24)
    assert plain.res_min == (0, 0, 0) and plain.res_max == (14, 14, 24)
    assert plain.p0 == (-1.0, -1.0, -1.0) and plain.p1 == (1.0, 1.0, 1.0)
    np.testing.assert_allclose(plain.object_matrix,
                               [[1.3, 0, 0, 0], [0, 1.3, 0, 0], [0, 0, 2.3, 1], [0, 0, 0, 1]],
                               atol=1e-6)
    low, high = plain.adaptive_box()
    np.testing.assert_allclose([low, high], [[-1, -1, -1], [1, 1, 1]])
    # An adaptive frame: its cells res_min..res_max of the 18 x 18 x 32 base grid.
    first = read_config(CASES / "adaptive" / "cache" / "config" / "config_0001.uni")
    assert first.base_resolution == (18, 18, 32)
    assert np.all(np.subtract(first.res_max, first.res_min) == first.resolution)
    low, high = first.adaptive_box()
    cell = 2.0 / np.array([18, 18, 32])
    np.testing.assert_allclose(low, -1.0 + cell * np.array(first.res_min))
    np.testing.assert_allclose(high, -1.0 + cell * np.array(first.res_max))


def _fields(path):
    return bytearray(gzip.decompress(Path(path).read_bytes()))


@pytest.mark.parametrize("damage, match", [
    ("missing", "not found"),
    ("not gzip", "unreadable"),
    ("truncated", "truncated"),
    ("huge", "not a Mantaflow cache configuration"),
    ("zero resolution", "impossible grid resolution"),
    ("inconsistent cells", "inconsistent adaptive cells"),
    ("nan bounds", "impossible domain bounds"),
])
def test_a_damaged_configuration_fails_naming_the_file(tmp_path, damage, match):
    raw = _fields(CASES / "adaptive" / "cache" / "config" / "config_0005.uni")
    path = tmp_path / "config_0005.uni"
    if damage == "not gzip":
        path.write_bytes(b"not a gzip file at all")
    elif damage == "truncated":
        path.write_bytes(gzip.compress(bytes(raw[:100])))
    elif damage == "huge":
        path.write_bytes(b"\0" * (MAX_FILE_BYTES + 1))
    elif damage != "missing":
        if damage == "zero resolution":
            struct.pack_into("<3i", raw, 4, 0, 18, 18)
        elif damage == "inconsistent cells":
            struct.pack_into("<3i", raw, 4 * 43, 99, 18, 18)       # res_max
        elif damage == "nan bounds":
            struct.pack_into("<f", raw, 4 * 6, float("nan"))       # p0.x
        path.write_bytes(gzip.compress(bytes(raw)))
    with pytest.raises(VolumeReadError, match=match) as info:
        read_config(path)
    assert str(path) in str(info.value)

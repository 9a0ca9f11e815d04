# SPDX-License-Identifier: GPL-3.0-or-later
"""The core's checks of values a writer stores in float32 (data range, voxel size, data)."""

import numpy as np
import pytest

from preintegrated_volumes.core.readers import checked_value_range, constant_range, data_range
from preintegrated_volumes.core.vdb_file import check_float32_data, checked_voxel_size


@pytest.mark.parametrize("value", [0.0, 1e-30, 0.7, -3.0, -1e30, 2.5e38, -3.3e38, 1e6])
def test_every_range_the_readers_choose_passes_the_range_check(value):
    lo, hi = constant_range(value)
    assert checked_value_range((lo, hi)) == (lo, hi)
    data = np.array([value, value * 0.5 + 1.0], np.float32).reshape(1, 1, 2)
    checked_value_range(data_range(data))


def test_checks_name_the_argument():
    with pytest.raises(ValueError, match="^span \\(0, 1e-300\\) is too narrow"):
        checked_value_range((0.0, 1e-300), "span")
    with pytest.raises(ValueError, match="^size must be"):
        checked_voxel_size([1.0, 1.0], (2, 2, 2), "size")
    with pytest.raises(ValueError, match="^data holds values up to 1e\\+39"):
        check_float32_data(np.array([0.0, -1e39]), "data")
    assert checked_voxel_size(np.float32(0.5), (4, 4, 4)) == (0.5, 0.5, 0.5)
    check_float32_data(np.arange(8, dtype=np.int64))   # integers always fit float32's range

# SPDX-License-Identifier: GPL-3.0-or-later
"""``api.add_volume`` refuses what would write a broken file or draw a black frame, before
anything is made, with a message naming the argument (not numpy's or the OS's words)."""

import os

import numpy as np
import pytest
import bpy

NAN, INF = float("nan"), float("inf")
GOOD = np.linspace(0.0, 1.0, 64, dtype=np.float32).reshape(4, 4, 4)

BAD = {
    # values the float32 file cannot hold: they would become inf in it
    "float64 beyond float32": (dict(array=np.full((4, 4, 4), 1e39)), "array", "float32"),
    "negative beyond float32": (dict(array=np.full((4, 4, 4), -1e300)), "array", "float32"),
    "voxel_size inf": (dict(voxel_size=INF), "voxel_size", None),
    "voxel_size nan": (dict(voxel_size=NAN), "voxel_size", None),
    "voxel_size 2 values": (dict(voxel_size=(1.0, 2.0)), "voxel_size", "three"),
    "voxel_size 4 values": (dict(voxel_size=(1.0, 2.0, 3.0, 4.0)), "voxel_size", "three"),
    "voxel_size text": (dict(voxel_size="abc"), "voxel_size", None),
    "voxel_size none": (dict(voxel_size=None), "voxel_size", None),
    "voxel_size zero": (dict(voxel_size=(1.0, 0.0, 1.0)), "voxel_size", None),
    "voxel_size tiny": (dict(voxel_size=1e-300), "voxel_size", None),
    "voxel_size huge": (dict(voxel_size=1e38), "voxel_size", "float32"),
    "value_range to inf": (dict(value_range=(0.0, INF)), "value_range", None),
    "value_range subnormal": (dict(value_range=(0.0, 1e-300)), "value_range", None),
    "value_range beyond float32": (dict(value_range=(0.0, 1e39)), "value_range", "float32"),
    "value_range span overflows": (dict(value_range=(-3e38, 3e38)), "value_range", None),
    "value_range too narrow": (dict(value_range=(1e6, 1e6 + 1e-3)), "value_range", None),
    "value_range nan": (dict(value_range=(NAN, 1.0)), "value_range", None),
    "value_range 3 values": (dict(value_range=(0.0, 1.0, 2.0)), "value_range", "two"),
    "value_range 1 value": (dict(value_range=(0.0,)), "value_range", "two"),
    "value_range number": (dict(value_range=5.0), "value_range", "two"),
    "value_range text": (dict(value_range="ab"), "value_range", None),
    "value_range decreasing": (dict(value_range=(1.0, 0.0)), "value_range", None),
    "name none": (dict(name=None), "name", None),
    "name number": (dict(name=5), "name", None),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_add_volume_refuses_naming_the_argument_and_changes_nothing(addon, case):
    from preintegrated_volumes import api
    arguments, argument, detail = BAD[case]
    arguments = dict(dict(array=GOOD), **arguments)
    folder = api.cache_directory()
    files = set(os.listdir(folder))
    counts = (len(bpy.data.objects), len(bpy.data.volumes), len(bpy.data.node_groups))
    with pytest.raises(ValueError) as info:
        api.add_volume(**arguments)
    message = str(info.value)
    assert message.startswith(f"add_volume: {argument}"), message
    if detail is not None:
        assert detail in message, message
    for raw in ("broadcast", "unpack", "File name too long", "NaN to integer",
                "could not convert", "not iterable"):
        assert raw not in message, message
    assert (len(bpy.data.objects), len(bpy.data.volumes), len(bpy.data.node_groups)) == counts
    assert set(os.listdir(folder)) == files


def test_add_volume_takes_what_is_legal(addon):
    """A long or odd name (Blender shortens the object's name; the file name stays short),
    a 3-vector voxel size, float64 data inside float32, a narrow but usable range."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.volume_source import load_object_data
    obj = api.add_volume(GOOD.astype(np.float64) * 3e38, name="Smoke " * 60 + "\n",
                         voxel_size=(0.5, 0.25, 1e-4 * 4), value_range=(0.0, 3e38))
    path = bpy.path.abspath(obj.data.filepath)
    assert os.path.isfile(path) and len(os.path.basename(path)) <= 80
    data = load_object_data(obj)
    np.testing.assert_allclose(data.voxel_size, (0.5, 0.25, 4e-4), rtol=1e-6)
    assert data.scalar.max() == pytest.approx(1.0, abs=1e-6)
    narrow = api.add_volume(GOOD + 1e6, value_range=(1e6, 1e6 + 1.0))
    assert (narrow.data.piv.value_min, narrow.data.piv.value_max) == (1e6, 1e6 + 1.0)

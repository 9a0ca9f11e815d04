# SPDX-License-Identifier: GPL-3.0-or-later
"""core.vdb_file, the numpy VDB writer, against Blender's bundled OpenVDB: every file it writes
must read back bit for bit with the tree, statistics and transform that
``FloatGrid.copyFromArray`` (tolerance 0) and ``createLinearTransform`` give, and Blender must
load it as a Volume."""

import numpy as np
import pytest



def _vdb():
    import bpy
    bpy.utils.expose_bundled_modules()
    import openvdb
    return openvdb


def _write(tmp_path, array, voxel=(0.1, 0.2, 0.3), translation=(1.0, -2.0, 0.5), **kw):
    from preintegrated_volumes.core.vdb_file import write_dense_float_grid
    path = tmp_path / "grid.vdb"
    write_dense_float_grid(path, array, voxel, translation, **kw)
    return _vdb().read(str(path), kw.get("name", "density")), path


def _reference(array):
    grid = _vdb().FloatGrid()
    grid.copyFromArray(np.ascontiguousarray(array, dtype=np.float32))
    return grid


def _dense(grid, shape):
    out = np.full(shape, -7.0, dtype=np.float32)   # every voxel must be overwritten
    grid.copyToArray(out, ijk=(0, 0, 0))
    return out


SHAPES = [(10, 9, 8), (1, 1, 1), (129, 3, 130), (300, 140, 5), (4097, 2, 1)]


@pytest.mark.parametrize("shape", SHAPES)
def test_round_trip_matches_copy_from_array(tmp_path, shape):
    """Sparse random data over node and upper-node borders (4097 crosses two upper nodes),
    with -0.0, which is inactive like +0: values bit for bit, and the same active voxels,
    bounding box and leaves as OpenVDB's own tree."""
    rng = np.random.default_rng(sum(shape))
    array = rng.standard_normal(shape).astype(np.float32)
    array[rng.random(shape) < 0.6] = 0.0
    array.flat[::7] = -0.0
    grid, _ = _write(tmp_path, array)
    reference = _reference(array)
    np.testing.assert_array_equal(_dense(grid, shape), array)
    assert grid.activeVoxelCount() == reference.activeVoxelCount()
    assert grid.evalActiveVoxelBoundingBox() == reference.evalActiveVoxelBoundingBox()
    assert grid.leafCount() == reference.leafCount()
    assert grid.background == 0.0 and grid.name == "density"
    meta = grid.metadata
    assert meta["file_voxel_count"] == reference.activeVoxelCount()
    low, high = reference.evalActiveVoxelBoundingBox()
    assert tuple(meta["file_bbox_min"]) == tuple(low)
    assert tuple(meta["file_bbox_max"]) == tuple(high)
    assert meta["file_compression"] == "none"


def test_empty_and_dense_grids(tmp_path):
    grid, _ = _write(tmp_path, np.zeros((5, 6, 7), np.float32))
    assert grid.activeVoxelCount() == 0 and grid.leafCount() == 0
    np.testing.assert_array_equal(_dense(grid, (5, 6, 7)), 0.0)
    dense = np.random.default_rng(2).random((20, 17, 9)).astype(np.float32) + 0.5
    grid, _ = _write(tmp_path, dense)
    np.testing.assert_array_equal(_dense(grid, dense.shape), dense)
    assert grid.activeVoxelCount() == dense.size


def test_transform_and_metadata(tmp_path):
    """Index (i, j, k) maps to (i, j, k) * voxel + translation, as createLinearTransform's
    map does; caller metadata keeps its type."""
    vdb = _vdb()
    voxel, translation = (0.1, 0.25, 0.3), (1.0, -2.0, 0.5)
    grid, _ = _write(tmp_path, np.ones((3, 3, 3), np.float32), voxel, translation,
                     name="smoke", metadata={"piv_shape": (3.0, 3.0, 3.0), "label": "x",
                                             "count": 7, "ratio": 0.5, "flag": True})
    expected = vdb.createLinearTransform([[voxel[0], 0, 0, 0], [0, voxel[1], 0, 0],
                                          [0, 0, voxel[2], 0], [*translation, 1.0]])
    for ijk in ((0, 0, 0), (1, 2, 3), (-4, 5, 6)):
        np.testing.assert_allclose(grid.transform.indexToWorld(ijk),
                                   expected.indexToWorld(ijk), rtol=1e-15, atol=1e-15)
    meta = grid.metadata
    assert grid.name == "smoke"
    assert tuple(meta["piv_shape"]) == (3.0, 3.0, 3.0) and meta["label"] == "x"
    assert meta["count"] == 7 and meta["ratio"] == 0.5 and meta["flag"] is True
    with pytest.raises(ValueError):
        _write(tmp_path, np.ones((2, 2, 2), np.float32), voxel=(0.1, 0.0, 0.1))


def test_blender_loads_the_file(tmp_path):
    """A Volume datablock reads the grid, its type and its transform from the file."""
    import bpy
    array = np.zeros((16, 8, 4), np.float32)
    array[3:9, 2:5, 1:3] = 0.75
    _grid, path = _write(tmp_path, array, voxel=(0.5, 0.5, 0.5), translation=(0.0, 0.0, 0.0))
    volume = bpy.data.volumes.new("written")
    try:
        volume.filepath = str(path)
        assert volume.grids.load(), volume.grids.error_message
        grid = volume.grids["density"]
        assert grid.data_type == "FLOAT"
        matrix = np.array(grid.matrix_object)
        np.testing.assert_allclose(np.diag(matrix)[:3], 0.5)
    finally:
        bpy.data.volumes.remove(volume)


def test_declared_end_is_the_file_size(tmp_path):
    """The grid offsets say where a file must end (how a truncated uncompressed file is
    caught: OpenVDB reads past its end without an error); also for OpenVDB's own files."""
    from preintegrated_volumes.core.vdb_file import declared_end
    array = np.random.default_rng(5).random((40, 30, 20)).astype(np.float32)
    _grid, path = _write(tmp_path, array)
    assert declared_end(path) == path.stat().st_size
    vdb = _vdb()
    grid = _reference(array)
    grid.name = "density"
    theirs = tmp_path / "theirs.vdb"
    vdb.write(str(theirs), grids=[grid])
    assert declared_end(theirs) == theirs.stat().st_size
    other = tmp_path / "not.vdb"
    other.write_bytes(b"not a volume")
    assert declared_end(other) is None

# SPDX-License-Identifier: GPL-3.0-or-later
"""File > Import > Volume for Pre-Integrated Rendering (operators/import_volume.py).

Every importer on small generated files: the voxels that come back through the renderer's
reader (``blender.volume_source.load_object_data``) equal the file's, mapped by the stored
data range; spacing gives the box size. Broken, truncated and mismatched files report an
error naming the file and change nothing: bpy.data and the VDB cache directory are as before.
"""

import gzip
import os

import numpy as np
import pytest
import bpy


# ------------------------------------------------------------------------------------------
# helpers


@pytest.fixture
def mod(addon):
    from preintegrated_volumes.operators import import_volume
    return import_volume


@pytest.fixture
def cache_dir(addon, tmp_path, monkeypatch):
    """VDBs written by imports go here (the real cache location depends on the session)."""
    from preintegrated_volumes import api
    directory = tmp_path / "cache"
    directory.mkdir()
    monkeypatch.setattr(api, "cache_directory", lambda: str(directory))
    return directory


def _state(cache_dir):
    data = bpy.data
    return {"objects": len(data.objects), "volumes": len(data.volumes),
            "meshes": len(data.meshes), "images": len(data.images),
            "node_groups": len(data.node_groups), "cache": sorted(os.listdir(cache_dir))}


def _import(*args, **kwargs):
    return bpy.ops.piv.import_volume(*args, **kwargs)


def _fails(path, cache_dir, match=None, **kwargs):
    """The import fails with an error naming ``path`` and leaves everything unchanged."""
    before = _state(cache_dir)
    with pytest.raises(RuntimeError) as info:
        _import(**kwargs)
    message = str(info.value)
    assert os.path.basename(str(path)) in message, message
    if match:
        assert match in message, message
    assert _state(cache_dir) == before
    return message


def _scalar(volume):
    from preintegrated_volumes.blender.volume_source import load_object_data
    return load_object_data(next(o for o in bpy.data.objects if o.data == volume))


def _assert_volume(obj, expected, voxel):
    """The imported object's voxels are ``expected`` mapped by its data range."""
    volume = obj.data
    lo, hi = volume.piv.value_min, volume.piv.value_max
    np.testing.assert_allclose((lo, hi), (expected.min(), expected.max()), rtol=1e-6)
    data = _scalar(volume)
    assert data.scalar.shape == expected.shape
    np.testing.assert_allclose(data.scalar, (expected - lo) / (hi - lo), atol=1e-6)
    np.testing.assert_allclose(data.box_size, np.asarray(expected.shape) * np.asarray(voxel),
                               rtol=1e-6)


def _rand(shape, seed=0):
    return np.random.default_rng(seed).random(shape, dtype=np.float32) * 3.0 + 0.5


def _oiio():
    bpy.utils.expose_bundled_modules()
    import OpenImageIO
    return OpenImageIO


def _write_image(path, pixels, fmt):
    oiio = _oiio()
    h, w = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, channels, fmt))
    # always (height, width, channels): OpenImageIO misreads some 2D arrays
    assert out.write_image(np.ascontiguousarray(pixels.reshape(h, w, channels)))
    out.close()


def _write_pages(path, pages, fmt):
    oiio = _oiio()
    h, w = pages[0].shape
    spec = oiio.ImageSpec(w, h, 1, fmt)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), [spec] * len(pages))
    for k, page in enumerate(pages):
        if k:
            out.open(str(path), spec, "AppendSubimage")
        assert out.write_image(np.ascontiguousarray(page[..., None]))
    out.close()


def _stack(pages):
    """Volume ``[x, y, z]`` of image pages (rows top to bottom): z = page, y up."""
    return np.stack(pages, axis=-1)[::-1].transpose(1, 0, 2).astype(np.float32)


def _write_nrrd(path, data, encoding="gzip", spacings=(1, 1, 1), detached=None):
    body = np.ascontiguousarray(data.transpose(2, 1, 0), dtype="<f4").tobytes()
    header = ["NRRD0004", "type: float", "dimension: 3",
              "sizes: " + " ".join(map(str, data.shape)),
              "spacings: " + " ".join(map(str, spacings)),
              f"encoding: {encoding}", "endian: little"]
    if detached:
        header.append(f"data file: {detached}")
    text = ("\n".join(header) + "\n\n").encode()
    if detached:
        path.write_bytes(text)
        (path.parent / detached).write_bytes(body)
    else:
        path.write_bytes(text + (gzip.compress(body) if encoding == "gzip" else body))


def _vdb_two_grids(path, density, temperature, voxel):
    """A VDB written by api.write_vdb, then a second grid added next to 'density'."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.vdb import openvdb_module
    vdb = openvdb_module()
    api.write_vdb(density, str(path), voxel)
    first = vdb.read(str(path), "density")
    second = vdb.FloatGrid()
    second.copyFromArray(temperature)
    second.name = "temperature"
    second.transform = first.transform
    velocity = vdb.Vec3SGrid()
    velocity.name = "velocity"
    vdb.write(str(path), grids=[first, second, velocity])


# ------------------------------------------------------------------------------------------
# NumPy, RAW, NRRD


def test_npy_import_keeps_data_spacing_and_places_at_cursor(cache_dir, tmp_path):
    a = _rand((6, 5, 4))
    path = tmp_path / "ct_scan.npy"
    np.save(path, a)
    bpy.context.scene.cursor.location = (1.0, -2.0, 3.0)
    assert _import(filepath=str(path), spacing=(0.5, 0.25, 2.0)) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    assert obj.type == 'VOLUME' and obj.name == "ct_scan" and obj.select_get()
    assert tuple(obj.location) == (1.0, -2.0, 3.0)
    assert obj.data.piv.grid_name == "density"
    assert obj.data.piv.ramp_tree is not None
    _assert_volume(obj, a, (0.5, 0.25, 2.0))
    assert len(os.listdir(cache_dir)) == 1  # one VDB written for it


@pytest.mark.parametrize("order", ["C", "F"])
def test_raw_big_endian_with_header_offset(cache_dir, tmp_path, order):
    a = np.random.default_rng(1).integers(0, 60000, (5, 4, 3)).astype(np.uint16)
    path = tmp_path / "scan.raw"
    body = (a.transpose(2, 1, 0) if order == "C" else a).astype(">u2").tobytes()
    path.write_bytes(b"H" * 37 + body)
    assert _import(filepath=str(path), raw_dimensions=(5, 4, 3), raw_dtype="uint16",
                   raw_endianness="big", raw_header_bytes=37, raw_axis_order=order,
                   spacing=(1.0, 2.0, 3.0)) == {'FINISHED'}
    _assert_volume(bpy.context.active_object, a.astype(np.float32), (1.0, 2.0, 3.0))


def test_raw_size_mismatch_names_file_and_expected_size(cache_dir, tmp_path):
    path = tmp_path / "short.raw"
    path.write_bytes(bytes(100))
    message = _fails(path, cache_dir, filepath=str(path), raw_dimensions=(5, 5, 5),
                     raw_dtype="uint8")
    assert "expected 125 bytes" in message and "100 bytes" in message


def test_nrrd_gzip_keeps_header_spacing(cache_dir, tmp_path):
    a = _rand((4, 6, 5), seed=2)
    path = tmp_path / "head.nrrd"
    _write_nrrd(path, a, "gzip", spacings=(0.5, 1.5, 2.0))
    assert _import(filepath=str(path), spacing=(9.0, 9.0, 9.0)) == {'FINISHED'}
    _assert_volume(bpy.context.active_object, a, (0.5, 1.5, 2.0))


def test_nhdr_detached_data(cache_dir, tmp_path):
    a = _rand((3, 4, 5), seed=3)
    path = tmp_path / "brain.nhdr"
    _write_nrrd(path, a, "raw", spacings=(1.0, 1.0, 0.5), detached="brain.raw")
    assert _import(filepath=str(path)) == {'FINISHED'}
    _assert_volume(bpy.context.active_object, a, (1.0, 1.0, 0.5))


def test_nhdr_with_short_data_file_and_corrupt_nrrd_fail_cleanly(cache_dir, tmp_path):
    a = _rand((3, 4, 5), seed=3)
    path = tmp_path / "brain.nhdr"
    _write_nrrd(path, a, "raw", detached="brain.raw")
    data_file = tmp_path / "brain.raw"
    data_file.write_bytes(data_file.read_bytes()[:-8])
    _fails(path, cache_dir, filepath=str(path))
    gz = tmp_path / "cut.nrrd"
    _write_nrrd(gz, a, "gzip")
    gz.write_bytes(gz.read_bytes()[:-40])
    _fails(gz, cache_dir, filepath=str(gz))
    junk = tmp_path / "junk.nrrd"
    junk.write_bytes(b"not a nrrd file at all\n")
    _fails(junk, cache_dir, match="NRRD", filepath=str(junk))


def test_corrupt_npy_and_unsupported_type(cache_dir, tmp_path):
    path = tmp_path / "broken.npy"
    np.save(path, _rand((4, 4, 4)))
    path.write_bytes(path.read_bytes()[:-20])
    _fails(path, cache_dir, filepath=str(path))
    flat = tmp_path / "flat.npy"
    np.save(flat, np.zeros((4, 4), np.float32))
    _fails(flat, cache_dir, match="3D", filepath=str(flat))
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    _fails(other, cache_dir, match="unsupported", filepath=str(other))
    missing = tmp_path / "missing.npy"
    _fails(missing, cache_dir, match="not found", filepath=str(missing))


def test_percentile_range_and_downsample(cache_dir, tmp_path):
    from preintegrated_volumes.core.readers import data_range, downsample
    a = _rand((8, 6, 4), seed=4)
    path = tmp_path / "d.npy"
    np.save(path, a)
    assert _import(filepath=str(path), range_mode="PERCENTILE", percentile_low=10.0,
                   percentile_high=90.0, downsample=2, spacing=(0.5, 0.5, 0.5)) == {'FINISHED'}
    volume = bpy.context.active_object.data
    small = downsample(a, 2)
    lo, hi = data_range(small, "percentile", 10.0, 90.0)
    assert (volume.piv.value_min, volume.piv.value_max) == pytest.approx((lo, hi), rel=1e-6)
    data = _scalar(volume)
    np.testing.assert_allclose(data.scalar, np.clip((small - lo) / (hi - lo), 0, 1), atol=1e-6)
    np.testing.assert_allclose(data.box_size, (4.0, 3.0, 2.0), rtol=1e-6)  # box kept


def test_texture_limit_warns_and_auto_downsamples(cache_dir, tmp_path, mod, monkeypatch, capfd):
    monkeypatch.setattr(mod, "MAX_TEXTURE_EDGE", 4)
    a = _rand((9, 5, 4), seed=5)
    path = tmp_path / "big.npy"
    np.save(path, a)
    assert _import(filepath=str(path)) == {'FINISHED'}
    out = capfd.readouterr().out
    assert "texture limit" in out and "Downsample 3" in out and "big.npy" in out
    assert _import(filepath=str(path), downsample_auto=True) == {'FINISHED'}
    assert "texture limit" not in capfd.readouterr().out
    data = _scalar(bpy.context.active_object.data)
    assert data.scalar.shape == (3, 2, 2)
    np.testing.assert_allclose(data.box_size, (9.0, 5.0, 4.0), rtol=1e-6)


def test_memory_error_is_reported_not_raised(cache_dir, tmp_path, mod, monkeypatch):
    path = tmp_path / "huge.npy"
    np.save(path, _rand((4, 4, 4)))

    def out_of_memory(*_args, **_kwargs):
        raise MemoryError()

    monkeypatch.setattr(mod, "read_volume", out_of_memory)
    _fails(path, cache_dir, match="not enough memory", filepath=str(path))


def test_failure_after_a_written_volume_removes_it(cache_dir, tmp_path):
    """Several files are one transaction: the VDB of the good file is deleted again."""
    good, bad = tmp_path / "a_good.npy", tmp_path / "b_bad.npy"
    np.save(good, _rand((4, 4, 4)))
    bad.write_bytes(b"\x93NUMPY garbage")
    before = _state(cache_dir)
    with pytest.raises(RuntimeError, match="b_bad.npy"):
        _import(directory=str(tmp_path), files=[{"name": good.name}, {"name": bad.name}])
    assert _state(cache_dir) == before


# ------------------------------------------------------------------------------------------
# OpenVDB


def test_vdb_is_linked_with_grid_choice(cache_dir, tmp_path, mod):
    density, temperature = _rand((5, 4, 6), seed=6), _rand((5, 4, 6), seed=7) * 10 + 2
    path = tmp_path / "fire.vdb"
    _vdb_two_grids(path, density, temperature, 0.1)
    ids = [item[0] for item in mod.grid_enum_items(str(path))]
    assert ids == [mod._AUTO_GRID, "density", "temperature"]  # the vector grid is left out

    assert _import(filepath=str(path)) == {'FINISHED'}
    obj = bpy.context.active_object
    assert bpy.path.abspath(obj.data.filepath) == str(path)  # linked, not copied
    assert os.listdir(cache_dir) == []
    assert obj.data.piv.grid_name == "density" and not obj.data.is_sequence
    _assert_volume(obj, density, (0.1, 0.1, 0.1))

    assert _import(filepath=str(path), grid="temperature") == {'FINISHED'}
    assert bpy.context.active_object.data.piv.grid_name == "temperature"
    np.testing.assert_allclose((bpy.context.active_object.data.piv.value_min,
                                bpy.context.active_object.data.piv.value_max),
                               (temperature.min(), temperature.max()), rtol=1e-6)
    assert _import(filepath=str(path), grid_name="temperature") == {'FINISHED'}
    _assert_volume(bpy.context.active_object, temperature, (0.1, 0.1, 0.1))



def test_scalar_grids_and_default_grid_are_one_rule(addon):
    from preintegrated_volumes.blender import vdb
    grids = [("velocity", "vec3s"), ("temperature", "float"), ("density", "double"),
             ("flags", "int32")]
    assert vdb.scalar_grids(grids) == [("temperature", "float"), ("density", "double")]
    assert vdb.default_grid(grids) == "density"
    assert vdb.default_grid(grids[:2]) == "temperature"  # no density: first scalar grid
    assert vdb.default_grid([("density", "vec3s")]) is None  # a vector 'density' is no field


def test_vdb_percentile_range(cache_dir, tmp_path):
    density = np.arange(1, 5 * 4 * 6 + 1, dtype=np.float32).reshape(5, 4, 6)
    path = tmp_path / "ramp.vdb"
    _vdb_two_grids(path, density, density, 1.0)
    assert _import(filepath=str(path), range_mode="PERCENTILE", percentile_low=10.0,
                   percentile_high=90.0) == {'FINISHED'}
    piv = bpy.context.active_object.data.piv
    assert (piv.value_min, piv.value_max) == pytest.approx(np.percentile(density, [10, 90]))


def test_vdb_sequence_follows_frames(cache_dir, tmp_path):
    from preintegrated_volumes import api
    for frame in (3, 4, 5):
        api.write_vdb(np.full((3, 3, 3), frame, np.float32),
                      str(tmp_path / f"smoke_{frame:04d}.vdb"))
    (tmp_path / "smoke_0009.vdb").write_bytes(b"not contiguous, not part of the run")
    assert _import(filepath=str(tmp_path / "smoke_0004.vdb")) == {'FINISHED'}
    volume = bpy.context.active_object.data
    assert bpy.context.active_object.name == "smoke"
    assert volume.is_sequence and volume.frame_duration == 3
    # Blender's own convention: the first file plays at frame_start (1).
    assert (volume.frame_start, volume.frame_offset) == (1, 2)
    assert bpy.path.abspath(volume.filepath) == str(tmp_path / "smoke_0003.vdb")
    bpy.context.scene.frame_set(2)
    evaluated = bpy.context.active_object.evaluated_get(bpy.context.evaluated_depsgraph_get())
    assert evaluated.data.grids.frame_filepath == str(tmp_path / "smoke_0004.vdb")
    # Selecting all frames imports one sequence, not three objects.
    count = len(bpy.data.objects)
    assert _import(directory=str(tmp_path), files=[{"name": f"smoke_{f:04d}.vdb"}
                                                   for f in (3, 4, 5)]) == {'FINISHED'}
    assert len(bpy.data.objects) == count + 1
    assert _import(filepath=str(tmp_path / "smoke_0004.vdb"), use_sequence=False) == {'FINISHED'}
    assert not bpy.context.active_object.data.is_sequence


@pytest.mark.parametrize("fraction", [0.3, 0.8, 0.97])
def test_truncated_vdb_fails_cleanly(cache_dir, tmp_path, fraction):
    path = tmp_path / "cut.vdb"
    _vdb_two_grids(path, _rand((8, 8, 8)), _rand((8, 8, 8)), 1.0)
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * fraction)])
    _fails(path, cache_dir, filepath=str(path), grid_name="temperature")


def test_bad_vdb_and_wrong_grid_fail_cleanly(cache_dir, tmp_path):
    junk = tmp_path / "junk.vdb"
    junk.write_bytes(b"hello" * 20)
    _fails(junk, cache_dir, match="OpenVDB", filepath=str(junk))
    path = tmp_path / "grids.vdb"
    _vdb_two_grids(path, _rand((4, 4, 4)), _rand((4, 4, 4)), 1.0)
    _fails(path, cache_dir, match="no grid named 'smoke'", filepath=str(path), grid_name="smoke")
    _fails(path, cache_dir, match="vec3s", filepath=str(path), grid_name="velocity")


# ------------------------------------------------------------------------------------------
# TIFF stacks and image folders (OpenImageIO)


def test_multipage_tiff_stack(cache_dir, tmp_path):
    rng = np.random.default_rng(8)
    pages = [rng.integers(1, 60000, (4, 5)).astype(np.uint16) for _ in range(3)]
    path = tmp_path / "stack.tif"
    _write_pages(path, pages, "uint16")
    assert _import(filepath=str(path), spacing=(0.2, 0.3, 0.5)) == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj.name == "stack"
    _assert_volume(obj, _stack(pages), (0.2, 0.3, 0.5))  # stored 16-bit values kept


def test_folder_of_png_slices_and_selected_tiff_slices(cache_dir, tmp_path):
    rng = np.random.default_rng(9)
    folder = tmp_path / "slices"
    folder.mkdir()
    pages = [rng.integers(1, 255, (6, 4)).astype(np.uint8) for _ in range(11)]
    for k, page in enumerate(pages):  # natural order: slice_2 before slice_10
        _write_image(folder / f"slice_{k}.png", page, "uint8")
    assert _import(filepath=str(folder) + os.sep) == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj.name == "slices"
    _assert_volume(obj, _stack(pages), (1.0, 1.0, 1.0))

    # Several TIFF slices chosen in the file browser (RGB: luminance or first channel).
    rgb = [rng.random((3, 5, 3), dtype=np.float32) + 0.1 for _ in range(4)]
    names = []
    for k, page in enumerate(rgb):
        names.append(f"rgb_{k:02d}.tif")
        _write_image(tmp_path / names[-1], page, "float")
    assert _import(directory=str(tmp_path), files=[{"name": n} for n in reversed(names)]) \
        == {'FINISHED'}
    luminance = [p @ np.array([0.2126, 0.7152, 0.0722], np.float32) for p in rgb]
    _assert_volume(bpy.context.active_object, _stack(luminance), (1.0, 1.0, 1.0))
    assert _import(directory=str(tmp_path), files=[{"name": n} for n in names],
                   image_channel="FIRST") == {'FINISHED'}
    _assert_volume(bpy.context.active_object, _stack([p[..., 0] for p in rgb]), (1, 1, 1))
    # One numbered slice stands for its run.
    assert _import(filepath=str(tmp_path / names[1])) == {'FINISHED'}
    assert _scalar(bpy.context.active_object.data).scalar.shape == (5, 3, 4)


def test_mismatched_or_truncated_slices_fail_cleanly(cache_dir, tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    for k in range(3):
        _write_image(folder / f"s{k}.png", np.full((4, 4), 10 * k + 1, np.uint8), "uint8")
    _write_image(folder / "s3.png", np.full((5, 4), 1, np.uint8), "uint8")
    _fails(folder / "s3.png", cache_dir, match="must match", filepath=str(folder) + os.sep)

    cut = tmp_path / "cut"
    cut.mkdir()
    for k in range(3):
        _write_image(cut / f"c{k}.png", np.random.default_rng(k).integers(0, 255, (64, 64))
                     .astype(np.uint8), "uint8")
    (cut / "c1.png").write_bytes((cut / "c1.png").read_bytes()[:300])
    _fails(cut / "c1.png", cache_dir, filepath=str(cut) + os.sep)

    single = tmp_path / "photo.tif"
    _write_image(single, np.ones((4, 4), np.uint8), "uint8")
    _fails(single, cache_dir, match="single 2D image", filepath=str(single))
    empty = tmp_path / "empty"
    empty.mkdir()
    _fails(empty, cache_dir, match="no image slices", filepath=str(empty) + os.sep)



def test_image_stack_reader_orientation_channels_and_progress(addon, tmp_path):
    """blender/image_stack.py on its own: page order is z, row 0 is the top (largest y)."""
    from preintegrated_volumes.blender import image_stack
    pages = [np.arange(12, dtype=np.uint8).reshape(3, 4) + 20 * k for k in range(2)]
    path = tmp_path / "pages.tif"
    _write_pages(path, pages, "uint8")
    assert image_stack.image_stack_paths(str(path)) == [str(path)]  # multi-page: itself
    calls = []
    vf = image_stack.read_image_stack([path], (0.5, 1.0, 2.0), "FIRST",
                                      progress=lambda d, t: calls.append((d, t)))
    np.testing.assert_array_equal(vf.data, _stack(pages))
    assert vf.data[0, 2, 0] == pages[0][0, 0]  # top-left pixel: x = 0, largest y
    assert vf.voxel_size == (0.5, 1.0, 2.0) and vf.value_range == (0.0, 31.0)
    assert vf.metadata["format"] == "image_stack" and vf.metadata["files"] == [str(path)]
    assert calls == [(1, 2), (2, 2)]
    for k in (2, 10, 1):  # numbered slices: the run, in natural order
        _write_image(tmp_path / f"s_{k}.png", np.full((2, 2), k, np.uint8), "uint8")
    assert image_stack.image_stack_paths(str(tmp_path / "s_2.png")) == \
        [str(tmp_path / f"s_{k}.png") for k in (1, 2)]
    assert image_stack.is_folder(str(tmp_path)) and image_stack.is_folder("nowhere/")
    assert not image_stack.is_folder(str(path)) and not image_stack.is_folder("")


# ------------------------------------------------------------------------------------------
# drag and drop, undo, UI, registration


def test_file_handler_and_dropped_files(cache_dir, tmp_path):
    handler = bpy.types.PIV_FH_volume
    assert issubclass(handler, bpy.types.FileHandler)
    assert handler.bl_import_operator == "piv.import_volume"
    assert set(handler.bl_file_extensions.split(";")) == {
        ".vdb", ".nrrd", ".nhdr", ".npy", ".raw", ".tif", ".tiff"}
    assert not handler.poll_drop(bpy.context)  # no area in background mode
    areas = [a for w in bpy.context.window_manager.windows for a in w.screen.areas]
    view3d = next((a for a in areas if a.type == 'VIEW_3D'), None)
    if view3d is not None:
        with bpy.context.temp_override(area=view3d):
            assert handler.poll_drop(bpy.context)
    # A drop invokes the operator with filepath, or with directory + files for several.
    for name in ("a.npy", "b.npy"):
        np.save(tmp_path / name, _rand((3, 3, 3)))
    assert _import('INVOKE_DEFAULT', filepath=str(tmp_path / "a.npy")) == {'FINISHED'}
    assert _import('INVOKE_DEFAULT', directory=str(tmp_path),
                   files=[{"name": "a.npy"}, {"name": "b.npy"}]) == {'FINISHED'}
    assert len(bpy.data.objects) == 3
    assert {o.name for o in bpy.context.selected_objects} == {"a.001", "b"}



def test_operator_accepts_exactly_the_core_reader_formats(mod):
    from preintegrated_volumes.core import readers
    assert set(mod.READER_EXTENSIONS) == set(readers.SUPPORTED_EXTENSIONS)
    for ext in readers.SUPPORTED_EXTENSIONS:
        assert mod.file_kind("/d/x" + ext.upper()) == "READER"


def test_undo_removes_the_imported_volume(cache_dir, tmp_path):
    """Runs through Blender's undo stack in background mode: the operator is called with
    undo=True (positional), which is what pushes its undo step from Python."""
    path = tmp_path / "u.npy"
    np.save(path, _rand((4, 4, 4)))
    bpy.ops.ed.undo_push(message="empty")
    bpy.data.meshes.new("marker")  # only in the second step: tells the two steps apart
    bpy.ops.ed.undo_push(message="marker")
    assert _import('EXEC_DEFAULT', True, filepath=str(path)) == {'FINISHED'}
    assert len(bpy.data.volumes) == 1 and len(bpy.data.objects) == 1
    bpy.ops.ed.undo()
    assert len(bpy.data.volumes) == 0 and len(bpy.data.objects) == 0
    assert len(bpy.data.node_groups) == 0
    assert "marker" in bpy.data.meshes  # back to the step just before the import
    bpy.ops.ed.redo()
    assert len(bpy.data.volumes) == 1


class _Layout:
    """Records ``prop`` calls of a draw function."""

    def __init__(self, log, names):
        self.log, self.names = log, names
        self.use_property_split = self.use_property_decorate = self.enabled = True

    def panel(self, idname, default_closed=False):
        return _Layout(self.log, self.names), _Layout(self.log, self.names)

    def row(self, **_kw):
        return _Layout(self.log, self.names)

    column = row

    def label(self, **_kw):
        pass

    def prop(self, _data, name, **_kw):
        assert name in self.names, name
        self.log.append(name)


@pytest.mark.parametrize("filename, shown, hidden", [
    ("x.vdb", {"grid", "grid_name", "use_sequence", "range_mode"},
     {"raw_dimensions", "downsample", "spacing"}),
    ("x.raw", {"raw_dimensions", "raw_dtype", "raw_endianness", "raw_header_bytes",
               "raw_axis_order", "spacing", "downsample"}, {"grid"}),
    ("x.nrrd", {"range_mode", "downsample"}, {"spacing", "raw_dimensions", "grid"}),
    ("x.tif", {"image_channel", "spacing"}, {"raw_dtype", "grid"}),
])
def test_dialog_draws_the_options_of_the_file_type(mod, filename, shown, hidden):
    from types import SimpleNamespace
    names = set(bpy.ops.piv.import_volume.get_rna_type().properties.keys())
    op = SimpleNamespace(filepath="/nonexistent/" + filename, directory="", files=[],
                         range_mode="PERCENTILE", downsample_auto=False)
    log = []
    mod.draw_options(_Layout(log, names), op)
    assert shown <= set(log) and not hidden & set(log)
    assert {"percentile_low", "percentile_high"} <= set(log)


def test_register_unregister_leaves_nothing_behind(addon, mod):
    def entries():
        return [f for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
                if f is mod.menu_func_import]

    assert len(entries()) == 1
    addon.unregister()
    try:
        assert entries() == []
        assert not hasattr(bpy.types, "PIV_FH_volume")
        assert not hasattr(bpy.types, "PIV_OT_import_volume")
    finally:
        addon.register()  # the fixture unregisters once more
    assert len(entries()) == 1

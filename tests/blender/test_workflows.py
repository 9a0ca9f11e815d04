# SPDX-License-Identifier: GPL-3.0-or-later
"""Users' paths end to end on real data: a Mantaflow cache imported as a sequence and as a
fluid domain, grids with rotated or mirrored transforms, the grid/range rule, missing data
at render time, table Images and generated files across saving. Pixels are compared with
the CPU reference or a closed form; frames of the animation are written to out/ to look at."""

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

CACHE = Path(__file__).parents[1] / "data" / "mantaflow_fire_r40"
SMOKE_RAMP = ([0.0, 0.05, 1.0], [(0.0, 0.0, 0.0, 0.0), (0.6, 0.6, 0.6, 0.2),
                                 (1.0, 1.0, 1.0, 1.0)])


def _frame_file(frame):
    return str(CACHE / "data" / f"fluid_data_{frame:04d}.vdb")


def _coverage(pixels, threshold=0.01):
    return int((pixels[..., 3] > threshold).sum())


def _centroid(pixels):
    """Alpha-weighted (x, y) pixel centroid."""
    alpha = pixels[..., 3]
    ys, xs = np.mgrid[0:alpha.shape[0], 0:alpha.shape[1]]
    total = alpha.sum()
    return float((xs * alpha).sum() / total), float((ys * alpha).sum() / total)


def _import_cache():
    from preintegrated_volumes import api
    assert bpy.ops.piv.import_volume(filepath=_frame_file(1)) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    obj.location = (0.0, 0.0, 0.0)
    api.set_ramp(obj, *SMOKE_RAMP, extinction=6.0)
    return obj


def test_imported_sequence_renders_each_frames_file(addon):
    """Frame N renders file N: the plume grows, the GPU texture follows the frame, and frame
    16 matches the CPU reference of file 16 (not of file 1)."""
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.blender.vdb import openvdb_module
    obj = _import_cache()
    piv = obj.data.piv
    assert obj.data.is_sequence and obj.data.frame_duration == 16
    assert piv.grid_name == "density"
    # One range over all 16 frames, not frame 1's: the sparse grids' background (0) and the
    # largest value of any frame.
    grids = [openvdb_module().read(_frame_file(f), "density") for f in range(1, 17)]
    assert {g.background for g in grids} == {0.0}
    high = max(g.evalMinMax()[1] for g in grids)
    assert high > grids[0].evalMinMax()[1]
    assert (piv.value_min, piv.value_max) == pytest.approx((0.0, high))
    rh.place_camera((0.0, -9.0, 2.4), target=(1.4, 1.4, 2.4), ortho_scale=5.5)
    scene = bpy.context.scene
    coverage, images = {}, {}
    for frame in (1, 8, 16):
        scene.frame_set(frame)
        images[frame], camera = rh.render(40, 40)
        coverage[frame] = _coverage(images[frame])
    assert coverage[1] < coverage[8] < coverage[16], coverage
    reference = rh.reference(obj, camera)
    assert metrics.rmse(images[16], reference) < 5e-3
    scene.frame_set(1)
    assert metrics.rmse(rh.render(40, 40)[0], images[1]) < 1e-6   # back to file 1


def test_animation_render_writes_the_growing_plume(addon, tmp_path):
    """bpy.ops.render.render(animation=True), what `blender -b -a` runs: every frame file is
    written and shows that frame's data (contact sheet in out/ to look at)."""
    _import_cache()
    rh.place_camera((0.0, -9.0, 2.4), target=(1.4, 1.4, 2.4), ortho_scale=5.5)
    scene = bpy.context.scene
    rh.png_output(scene, 64, tmp_path / "frame_####")
    scene.frame_start, scene.frame_end = 1, 16
    bpy.ops.render.render(animation=True)
    frames = []
    for frame in range(1, 17):
        image = bpy.data.images.load(str(tmp_path / f"frame_{frame:04d}.png"))
        frames.append(np.array(image.pixels[:], np.float32).reshape(64, 64, 4))
        bpy.data.images.remove(image)
    covered = [_coverage(f, 2 / 255) for f in frames]
    assert covered[0] < covered[7] < covered[15], covered
    assert sum(b >= a for a, b in zip(covered, covered[1:])) >= 13, covered
    sheet = np.concatenate([np.concatenate(frames[r * 8:(r + 1) * 8], axis=1)
                            for r in range(2)][::-1], axis=0)
    out = bpy.data.images.new("sheet", sheet.shape[1], sheet.shape[0], alpha=True)
    out.pixels.foreach_set(sheet.ravel())
    out.filepath_raw = str(rh.output_path("mantaflow_sequence_frames.png"))
    out.file_format = "PNG"
    out.save()


def _write_grid(path, values, matrix, name="density", extra=()):
    from preintegrated_volumes.blender.vdb import openvdb_module
    vdb = openvdb_module()
    grid = vdb.FloatGrid()
    grid.copyFromArray(np.ascontiguousarray(values, np.float32))
    grid.name = name
    grid.transform = vdb.createLinearTransform(np.asarray(matrix).T.tolist())
    vdb.write(str(path), grids=[*extra, grid])


@pytest.mark.parametrize("linear", [
    np.diag([-0.1, 0.1, 0.1]),                                       # mirrored x
    np.array([[0.0, -0.1, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.1]]),   # rotated 90° about z
])
def test_grid_transform_places_data_where_blender_does(addon, tmp_path, linear):
    """A blob at world x = +0.5 is drawn at +0.5 (index-to-world applied whole), and the
    image matches the reference of the same placement."""
    from preintegrated_volumes.core import metrics
    values = np.zeros((10, 10, 10), np.float32)
    values[2:6, 3:7, 3:7] = 1.0
    centre_index = np.array([3.5, 4.5, 4.5])
    matrix = np.eye(4)
    matrix[:3, :3] = linear
    matrix[:3, 3] = np.array([0.5, 0.0, 0.0]) - linear @ centre_index
    path = tmp_path / "blob.vdb"
    _write_grid(path, values, matrix)
    assert bpy.ops.piv.import_volume(filepath=str(path)) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    obj.location = (0.0, 0.0, 0.0)
    obj.data.piv.extinction = 20.0
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=4.0)
    pixels, camera = rh.render(40, 40)
    x, y = _centroid(pixels)
    # ortho 4 units over 40 px: world x = (px + 0.5) / 10 - 2
    assert (x + 0.5) / 10 - 2 == pytest.approx(0.5, abs=0.05)
    assert (y + 0.5) / 10 - 2 == pytest.approx(0.0, abs=0.05)
    assert metrics.rmse(pixels, rh.reference(obj, camera)) < 1e-2


def test_grid_rule_is_shared_by_import_and_enable(addon, tmp_path):
    """No 'density': the first *scalar* grid (a vec3 first grid is skipped), the same grid and
    range from File > Import and from Use Pre-Integrated Display; another grid chosen in the
    panel reads its own range."""
    from preintegrated_volumes.blender.vdb import openvdb_module
    vdb = openvdb_module()
    velocity = vdb.Vec3SGrid()
    velocity.copyFromArray(np.ones((4, 4, 4, 3), np.float32))
    velocity.name = "velocity"
    heat = np.linspace(2.0, 10.0, 64, dtype=np.float32).reshape(4, 4, 4)
    path = tmp_path / "fire.vdb"
    flame = vdb.FloatGrid()
    flame.copyFromArray(np.full((4, 4, 4), 0.25, np.float32) + heat / 100)
    flame.name = "flame"
    _write_grid(path, heat, np.diag([0.1, 0.1, 0.1, 1.0]), name="heat",
                extra=(velocity, flame))
    assert bpy.ops.piv.import_volume(filepath=str(path)) == {"FINISHED"}
    imported = bpy.context.view_layer.objects.active.data.piv
    volume = bpy.data.volumes.new("Existing")
    volume.filepath = str(path)
    obj = bpy.data.objects.new("Existing", volume)
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    # File order is velocity (vec3), flame, heat.
    assert volume.piv.grid_name == imported.grid_name == "flame"
    assert (volume.piv.value_min, volume.piv.value_max) == pytest.approx(
        (imported.value_min, imported.value_max)) == (0.27, 0.35)
    volume.piv.grid_name = "heat"
    assert (volume.piv.value_min, volume.piv.value_max) == pytest.approx((2.0, 10.0))


def test_bad_grids_fail_with_a_message(addon, tmp_path):
    from preintegrated_volumes.blender.vdb import openvdb_module
    vdb = openvdb_module()
    nan = vdb.FloatGrid()
    nan.copyFromArray(np.ones((4, 4, 4), np.float32))
    nan.getAccessor().setValueOn((1, 1, 1), float("nan"))   # copyFromArray skips NaN
    nan.name = "density"
    vdb.write(str(tmp_path / "nan.vdb"), grids=[nan])
    with pytest.raises(RuntimeError, match="non-finite"):
        bpy.ops.piv.import_volume(filepath=str(tmp_path / "nan.vdb"))
    empty = vdb.FloatGrid()
    empty.name = "density"
    vdb.write(str(tmp_path / "empty.vdb"), grids=[empty])
    with pytest.raises(RuntimeError, match="no active voxels"):
        bpy.ops.piv.import_volume(filepath=str(tmp_path / "empty.vdb"))
    assert not bpy.data.volumes


def test_constant_field_imports_visible_and_integer_ranges_match(addon, tmp_path):
    from preintegrated_volumes import api
    np.save(tmp_path / "fog.npy", np.full((6, 6, 6), 0.7, np.float32))
    assert bpy.ops.piv.import_volume(filepath=str(tmp_path / "fog.npy")) == {"FINISHED"}
    fog = bpy.context.view_layer.objects.active
    assert (fog.data.piv.value_min, fog.data.piv.value_max) == pytest.approx((0.0, 0.7))
    fog.data.piv.extinction = 0.1
    rh.place_camera((0.0, 0.0, 20.0), ortho_scale=16.0)
    pixels, _ = rh.render(16, 16)
    assert pixels[8, 8, 3] == pytest.approx(1 - math.exp(-0.1 * 6.0), abs=1e-3)
    scan = (np.arange(64, dtype=np.uint8).reshape(4, 4, 4) * 3 + 10)
    np.save(tmp_path / "scan.npy", scan)
    assert bpy.ops.piv.import_volume(filepath=str(tmp_path / "scan.npy")) == {"FINISHED"}
    imported = bpy.context.view_layer.objects.active.data.piv
    scripted = api.add_volume(scan, name="Scripted").data.piv
    assert (scripted.value_min, scripted.value_max) == (imported.value_min,
                                                        imported.value_max) == (10.0, 199.0)
    for bad in (np.zeros((2, 2, 2), np.complex64), np.empty((2, 2, 2), object)):
        with pytest.raises(ValueError, match="real numbers"):
            api.add_volume(bad)


def test_missing_or_corrupt_data_fails_the_render(addon, tmp_path):
    """A frame that cannot show its volumes is not a frame: the render raises naming the
    object and the file, and writes nothing; the preference allows it with a warning."""
    from preintegrated_volumes.properties import preferences
    obj = rh.add_volume(np.full((4, 4, 4), 0.5, np.float32), ramp=rh.linear_ramp())
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=4.0)
    good = rh.render(16, 16)[0]
    assert good[8, 8, 3] > 0.1
    broken = tmp_path / "broken.vdb"
    shutil.copy(bpy.path.abspath(obj.data.filepath), broken)
    # Truncated mid-data. (Cut inside the header, openvdb itself takes ~50 s to give up.)
    broken.write_bytes(broken.read_bytes()[:int(broken.stat().st_size * 0.8)])
    for path in (str(tmp_path / "gone.vdb"), str(broken)):
        obj.data.filepath = path
        with pytest.raises(RuntimeError) as info:
            rh.render(16, 16)
        message = str(info.value)
        assert obj.name in message and os.path.basename(path) in message, message
    prefs = preferences()
    if hasattr(prefs, "bl_rna"):      # registered as an add-on: the user can opt in
        prefs.render_missing_volumes = True
        try:
            pixels = rh.render(16, 16)[0]
            assert pixels[..., 3].max() == 0.0
        finally:
            prefs.render_missing_volumes = False


def test_clipped_sequence_frame_is_empty_not_an_error(addon):
    """Outside a CLIP sequence Blender shows nothing; so does the render, without failing."""
    _import_cache()
    rh.place_camera((0.0, -9.0, 2.4), target=(1.4, 1.4, 2.4), ortho_scale=5.5)
    bpy.context.scene.frame_set(40)
    assert rh.render(16, 16)[0][..., 3].max() == 0.0


def _fluid_domain(cache_directory):
    return rh.fluid_domain(cache_directory)


def test_fluid_domain_draws_its_cache(addon, tmp_path):
    """The artist's object: the domain itself is enabled from the panel, drawn from its
    cache for the current frame on the domain's transform (frame 1's emitter sits at the
    cube's place, the world origin), never as an opaque box."""
    from preintegrated_volumes import api
    from preintegrated_volumes.core import metrics
    shutil.copytree(CACHE, tmp_path / "cache")
    domain = _fluid_domain(tmp_path / "cache")
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    piv = domain.data.piv
    assert piv.grid_name == "density" and piv.enabled
    from preintegrated_volumes.renderer import scene_draw
    assert not bpy.data.volumes and scene_draw.any_enabled()   # the viewport handler draws
    api.set_ramp(domain, *SMOKE_RAMP, extinction=6.0)
    scene = bpy.context.scene
    rh.place_camera((0.0, -12.0, 1.0), target=(0.0, 0.0, 1.0), ortho_scale=6.0)
    scene.frame_set(1)
    first, camera = rh.render(60, 60)
    x, y = _centroid(first)
    # ortho 6 units over 60 px, centred on (x 0, z 1): world = (px + 0.5) / 10 - 3 (+1 in z)
    assert (x + 0.5) / 10 - 3 == pytest.approx(0.0, abs=0.1)
    assert (y + 0.5) / 10 - 3 + 1 == pytest.approx(0.0, abs=0.1)
    assert first[59, 30, 3] == 0.0 and first[30, 2, 3] == 0.0   # no box drawn around it
    scene.frame_set(16)
    last, camera = rh.render(60, 60)
    assert _coverage(last) > 2 * _coverage(first)
    rh.save_png(np.concatenate([first, last], axis=1), "fluid_domain_frames_1_16.png",
                background=0.5)
    # The same cache imported as a Volume, placed by the domain's mapping, matches.
    from preintegrated_volumes.blender.volume_source import load_object_data
    data = load_object_data(domain)
    reference = rh.reference(domain, camera)
    assert metrics.rmse(last, reference) < 5e-3, data.box_min


def test_volume_only_material_mesh_is_not_an_opaque_box(addon):
    """A fog box with a Principled Volume material does not hide what is behind it: it is
    drawn as the medium it is (the node's defaults: Density 1, Color 0.5, so extinction 1
    per unit; 3 units deep, opacity 1 − e⁻³ to 1e-4 where nothing else is, more over the
    volume inside it); a mesh with a surface material still is an opaque solid."""
    obj = rh.add_volume(np.full((4, 4, 4), 0.5, np.float32), ramp=rh.linear_ramp())
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=4.0)
    alone = rh.render(16, 16)[0]
    bpy.ops.mesh.primitive_cube_add(size=3.0, location=(0.0, 0.0, 0.0))
    fog = bpy.context.active_object
    material = bpy.data.materials.new("Fog")
    tree = material.node_tree
    if tree is None:
        material.use_nodes = True
        tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    volume = tree.nodes.new("ShaderNodeVolumePrincipled")
    tree.links.new(volume.outputs["Volume"], output.inputs["Volume"])
    fog.data.materials.append(material)
    foggy = rh.render(16, 16)[0]
    # pixel (2, 2): world (-1.25, -1.25), inside the fog's 3-unit box, outside the volume's
    assert alone[2, 2, 3] == 0.0
    assert foggy[2, 2, 3] == pytest.approx(-np.expm1(-3.0), abs=1e-4)
    assert alone[8, 8, 3] < foggy[8, 8, 3] < 1.0 - 1e-3
    fog.data.materials[0] = bpy.data.materials.new("Solid")
    assert rh.render(16, 16)[0][8, 8, 3] == pytest.approx(1.0)
    del obj


def test_table_images_have_a_user_and_follow_renames(addon, tmp_path):
    """The hidden ramp trees and table Images are named after the object the user knows
    and follow its rename (issue 19, item 20); renaming the data alone changes nothing."""
    obj = rh.add_volume(np.full((4, 4, 4), 0.5, np.float32), ramp=rh.linear_ramp())
    bpy.context.view_layer.objects.active = obj
    iso = obj.data.piv.isosurfaces.add()
    iso.value = 0.5
    obj.data.piv.mode = "MIXED"
    assert bpy.ops.piv.table_bake() == {"FINISHED"}
    piv = obj.data.piv
    # saved with its volume (the volume's pointer is its user), gone with it (no fake user)
    assert piv.table_image.users == 1 and not piv.table_image.use_fake_user
    assert piv.table_image.packed_file is not None
    piv.emission_grid = "flame"                     # creates the emission ramp tree
    assert piv.emission_ramp_tree is not None
    obj.name = "Renamed"
    bpy.context.view_layer.update()
    names = {piv.ramp_tree.name, piv.emission_ramp_tree.name, piv.table_image.name,
             piv.iso_table_image.name}
    assert names == {".PIV Ramp Renamed", ".PIV Emission Ramp Renamed", "PIV Table Renamed",
                     "PIV Iso Table Renamed"}
    assert not any("TestVolume" in b.name for b in [*bpy.data.images, *bpy.data.node_groups])
    obj.data.name = "volume_data"
    bpy.context.view_layer.update()
    assert {piv.ramp_tree.name, piv.table_image.name} == {".PIV Ramp Renamed",
                                                          "PIV Table Renamed"}


def test_table_bake_needs_no_voxel_file(addon):
    """A table depends on the ramp and the segment length only: baking works while the VDB
    is missing (the length then comes from the object's size)."""
    obj = rh.add_volume(np.full((4, 4, 4), 0.5, np.float32), ramp=rh.linear_ramp())
    obj.data.filepath = "/nonexistent/volume.vdb"
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.piv.table_bake() == {"FINISHED"}
    assert obj.data.piv.table_image is not None


def test_generated_files_move_beside_the_blend_on_first_save(addon, tmp_path):
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import volume_files
    obj = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Fog")
    first = bpy.path.abspath(obj.data.filepath)
    assert first.startswith(volume_files.unsaved_directory())
    assert "extensions" not in first
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot" / "scene.blend"))
    assert obj.data.filepath == "//piv_volumes/" + os.path.basename(first)
    assert os.path.isfile(tmp_path / "shot" / "piv_volumes" / os.path.basename(first))
    assert not os.path.exists(first)
    second = api.add_volume(np.zeros((2, 2, 2), np.float32), name="Next")
    assert second.data.filepath.startswith("//piv_volumes/")


@pytest.mark.parametrize("mode", ["CLIP", "EXTEND", "REPEAT", "PING_PONG"])
def test_sequence_frame_rule_matches_blender(addon, mode):
    """Blender leaves the frame's path empty when its file is missing, so the extension
    computes the file itself to tell "missing" from "outside the clip": the same file as
    Blender's wherever Blender has one."""
    from preintegrated_volumes.blender.frame_files import frame_file
    obj = _import_cache()
    volume = obj.data
    volume.sequence_mode = mode
    volume.frame_start, volume.frame_offset, volume.frame_duration = 3, 2, 12
    scene = bpy.context.scene
    for frame in range(-2, 40):
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        blender = obj.evaluated_get(depsgraph).data.grids.frame_filepath
        ours = frame_file(obj, depsgraph)
        if blender:
            assert ours == blender, (mode, frame)
        else:
            assert ours is None or not os.path.exists(ours), (mode, frame, ours)


def test_isosurface_values_are_in_data_units(addon):
    """A CT in Hounsfield-like units: the surface is set and shown in data units, not as a
    silently clamped 0–1 ramp position; one outside the range is kept but not drawn."""
    from preintegrated_volumes import api
    obj = api.add_volume(np.linspace(-1000, 1000, 64, dtype=np.float32).reshape(4, 4, 4),
                         value_range=(-1000.0, 1000.0))
    iso = obj.data.piv.isosurfaces.add()
    iso.data_value = 500.0
    assert iso.value == pytest.approx(0.75) and iso.data_value == pytest.approx(500.0)
    iso.data_value = 3000.0                    # beyond the data: stored, not clamped
    assert iso.data_value == pytest.approx(3000.0)
    assert obj.data.piv.enabled_isosurfaces() == []


def test_unused_generated_files_are_removed_on_request(addon, tmp_path):
    from preintegrated_volumes import api
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    keep = api.add_volume(np.zeros((2, 2, 2), np.float32), name="Keep")
    gone = api.add_volume(np.zeros((2, 2, 2), np.float32), name="Gone")
    gone_file = bpy.path.abspath(gone.data.filepath)
    volume = gone.data
    bpy.data.objects.remove(gone)
    bpy.data.volumes.remove(volume)
    assert bpy.ops.piv.volume_files_clean("EXEC_DEFAULT") == {"FINISHED"}
    assert not os.path.exists(gone_file)
    assert os.path.exists(bpy.path.abspath(keep.data.filepath))


FLAME_RAMP_STRENGTH = 8.0


def test_fluid_fire_emits_where_its_flame_is(addon, tmp_path):
    """The real Mantaflow fire with emission_grid = "flame": its colour grows exactly where
    the cache's flame projects (the flame grid shares the density grid's voxels), and where
    no flame lies along the view the picture is the smoke-only one. Writes
    out/fluid_fire_emission.png (smoke only | smoke + flame)."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import vdb
    from preintegrated_volumes.blender.volume_source import load_object_data
    shutil.copytree(CACHE, tmp_path / "cache")
    domain = _fluid_domain(tmp_path / "cache")
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    piv = domain.data.piv
    assert piv.emission_grid == "flame"    # a fire's flame glows by default
    piv.emission_grid = ""                 # the smoke alone first
    api.set_ramp(domain, *SMOKE_RAMP, extinction=6.0)
    scene = bpy.context.scene
    rh.place_camera((0.0, -12.0, 1.0), target=(0.0, 0.0, 1.0), ortho_scale=6.0)
    scene.frame_set(16)
    smoke, _camera = rh.render(60, 60)
    flame_max = float(vdb.read_dense(_frame_file(16), "flame")[0].max())
    assert flame_max > 0.0
    piv.emission_grid = "flame"
    # naming the grid reads its range over the whole cache, as the main grid's is read
    assert piv.emission_value_min == pytest.approx(0.0, abs=1e-6)
    assert piv.emission_value_max >= flame_max * (1 - 1e-6)
    piv.emission_value_min, piv.emission_value_max = 0.0, flame_max
    piv.emission_strength = FLAME_RAMP_STRENGTH
    fire, _camera = rh.render(60, 60)
    rh.save_png(np.kron(np.concatenate([smoke, fire], axis=1), np.ones((4, 4, 1))),
                "fluid_fire_emission.png", background=0.5)
    # Where the flame projects: splat its voxels (box space -> world -> pixel).
    data = load_object_data(domain)
    assert data.emission is not None and data.emission.max() == pytest.approx(1.0)
    world = np.array(domain.matrix_world, dtype=np.float64)
    matrix = data.object_matrix(world)
    cells = np.argwhere(data.emission > 0.05)
    points = np.asarray(data.box_min) + (cells + 0.5) * np.asarray(data.voxel_size)
    points = points @ matrix[:3, :3].T + matrix[:3, 3]
    px = np.floor((points[:, 0] + 3.0) * 10.0).astype(int)
    py = np.floor((points[:, 2] - 1.0 + 3.0) * 10.0).astype(int)
    flame_mask = np.zeros((60, 60), bool)
    inside = (px >= 0) & (px < 60) & (py >= 0) & (py < 60)
    flame_mask[py[inside], px[inside]] = True
    near = flame_mask.copy()   # the flame's footprint grown by 2 px (trilinear, voxel size)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            near |= np.roll(np.roll(flame_mask, dy, axis=0), dx, axis=1)
    glow = fire[..., 0] - smoke[..., 0]
    assert flame_mask.sum() > 10
    assert np.median(glow[flame_mask]) > 0.05 and glow.max() > 0.2
    assert np.abs(fire - smoke)[~near].max() < 1e-4
    # emission adds colour, not opacity (the flame absorbs nothing)
    assert np.abs(fire[..., 3] - smoke[..., 3]).max() < 1e-5


@pytest.mark.slow
def test_a_fluid_domain_gets_principled_volumes_smoke(addon, tmp_path):
    """Use Pre-Integrated Display on the real smoke+fire domain: the smoke is what Blender's
    Quick Smoke material gives it, Principled Volume at Density 5 and grey Color: extinction
    5 x the density range, scattering with albedo 0.5, lit by the scene (here a sun: the lit
    smoke is brighter where the sun reaches it than the unlit one, and matches the shadow-ray
    reference to RMSE 5e-3, measured 8.7e-4)."""
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.blender.look import QUICK_SMOKE
    shutil.copytree(CACHE, tmp_path / "cache")
    domain = _fluid_domain(tmp_path / "cache")
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    piv = domain.data.piv
    density = QUICK_SMOKE.extinction[0]     # Quick Smoke's material: Density 5
    assert density == pytest.approx(5.0)
    assert piv.extinction == pytest.approx(density * (piv.value_max - piv.value_min))
    assert piv.scattering and piv.albedo_source == "COLOUR"
    assert tuple(piv.albedo) == pytest.approx((0.5, 0.5, 0.5))
    piv.emission_grid = ""                 # the smoke alone
    scene = bpy.context.scene
    for obj in [o for o in scene.objects if o.type == "LIGHT"]:   # the factory light
        bpy.data.objects.remove(obj)
    rh.set_world_colour(scene, (0.0, 0.0, 0.0))
    rh.place_camera((0.0, -12.0, 1.0), target=(0.0, 0.0, 1.0), ortho_scale=6.0)
    scene.frame_set(16)
    dark, _camera = rh.render(40, 40)
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    light.data.energy = 4.0
    scene.collection.objects.link(light)
    light.rotation_euler = (0.5, 0.3, 0.0)
    bpy.context.view_layer.update()
    lit, camera = rh.render(40, 40)
    assert dark[..., :3].max() < 1e-6 and lit[..., :3].max() > 0.05
    np.testing.assert_allclose(lit[..., 3], dark[..., 3], atol=1e-6)   # same extinction
    error = metrics.rmse(lit, rh.reference(domain, camera))
    print(f"Principled smoke lit by a sun: RMSE {error:.2e}")
    assert error < 5e-3

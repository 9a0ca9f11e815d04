# SPDX-License-Identifier: GPL-3.0-or-later
"""Mantaflow domains as artists bake them (tests/data/i20_fluid: real caches and the .blend
each was baked in): which domains Use Pre-Integrated Display takes, which grids glow, what a
frame with nothing in it draws (nothing, not an error), what is refused and how. The domain is
opened from its own file, as the artist has it; the render is PIV_RENDER's.

Cycles beside each of these kinds: tests/blender/test_fluid_cycles.py."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

CASES = Path(__file__).parents[1] / "data" / "i20_fluid"


def open_case(kind, tmp_path):
    """The baked scene of ``kind`` opened from a copy (Blender may free a domain's cache when
    its settings change, which deletes the files), its emitters hidden from renders (the
    Quick Smoke emitter is a solid cube in both engines); returns the domain. This wheel's
    Mantaflow bindings are repaired first: Blender's own evaluation of an adaptive domain
    aborts the process without it. The extension reads the cache itself and needs no repair
    (test_a_fresh_blender_without_the_repair_renders_the_same)."""
    from cycles_oracle import repair_mantaflow
    repair_mantaflow()
    work = tmp_path / kind
    shutil.copytree(CASES / kind, work)
    bpy.ops.wm.open_mainfile(filepath=str(work / "scene.blend"))
    domain = bpy.data.objects["Smoke Domain"]
    for obj in bpy.context.scene.objects:
        if obj.type == "MESH" and obj is not domain:
            obj.hide_render = True
    bpy.context.view_layer.objects.active = domain
    return domain


def frame_plume(domain, local_box=((-1.0, 1.0), (-1.0, 1.0), (-1.0, 0.1))):
    """An orthographic camera looking along +y at the part of the domain the plume fills
    (``local_box``, domain-local), wherever the domain has been moved, turned or scaled."""
    import itertools
    from mathutils import Vector
    corners = np.array([tuple(domain.matrix_world @ Vector(c))
                        for c in itertools.product(*local_box)])
    low, high = corners.min(axis=0), corners.max(axis=0)
    centre = 0.5 * (low + high)
    extent = 1.05 * max(high[0] - low[0], high[2] - low[2])
    return rh.place_camera((centre[0], low[1] - 10.0, centre[2]), target=tuple(centre),
                           ortho_scale=extent, clip=(0.1, 100.0))


def render(size=32):
    return rh.render(size, size)[0]


def enable(domain):
    result = bpy.ops.piv.volume_enable()
    assert result == {"FINISHED"}, result
    return domain.data.piv


# ------------------------------------------------------------------------------------------
# empty grids: no emission, nothing to draw


def test_default_quick_smoke_renders_as_smoke_without_an_emission_field(addon, tmp_path):
    """Object > Quick Effects > Quick Smoke (style Smoke, the menu's default): the cache has a
    'flame' grid with no voxels in any frame. The flow makes no fire, so there is no Emission
    Field, and every frame renders."""
    domain = open_case("smoke", tmp_path)
    piv = enable(domain)
    assert piv.grid_name == "density" and piv.emission_grid == ""
    frame_plume(domain)
    for frame in (1, 5, 10):
        bpy.context.scene.frame_set(frame)
        pixels = render()
        assert pixels[..., 3].max() > 0.2, frame


@pytest.mark.parametrize("kind", ["fire", "smoke_fire"])
def test_a_flow_that_burns_makes_the_flame_glow(addon, tmp_path, kind):
    """Fire and Smoke + Fire flows: the flame is the Emission Field, with its range."""
    domain = open_case(kind, tmp_path)
    piv = enable(domain)
    assert piv.grid_name == "density" and piv.emission_grid == "flame"
    assert piv.emission_value_max > piv.emission_value_min >= 0.0
    frame_plume(domain)
    bpy.context.scene.frame_set(8)
    pixels = render()
    assert pixels[..., :3].max() > 0.2


def test_emission_follows_the_cache_when_the_emitter_is_gone(addon, tmp_path):
    """A domain whose emitter was deleted after the bake: the cache says whether it burns
    (a flame grid with voxels in some frame), not the grid's mere presence."""
    for kind, glows in (("smoke", False), ("smoke_fire", True)):
        domain = open_case(kind, tmp_path / kind)
        for obj in [o for o in bpy.data.objects if o is not domain and o.type == "MESH"]:
            bpy.data.objects.remove(obj)
        piv = enable(domain)
        assert (piv.emission_grid == "flame") is glows, kind


def test_the_material_says_whether_a_fire_glows_the_simulation_whether_there_is_one(
        addon, tmp_path):
    """Quick Fire's material (Blackbody Intensity 1) left on the default smoke-only Quick
    Smoke: the cache's flame grid is empty in every frame, Cycles' temperature is 0: no
    Emission Field and nothing noted as unfollowed. Without a material, a smoke-only domain
    gets Quick Smoke's look and a burning one Quick Fire's. A fire whose material has
    Blackbody Intensity 0 does not glow."""
    domain = open_case("smoke", tmp_path / "smoke")
    node = domain.active_material.node_tree.nodes["Principled Volume"]
    node.inputs["Blackbody Intensity"].default_value = 1.0
    piv = enable(domain)
    assert piv.emission_grid == "" and piv.material_notes == "", piv.material_notes
    domain.data.materials.clear()
    piv = enable(domain)
    assert piv.emission_grid == "" and piv.material_notes == "", piv.material_notes
    fire = open_case("fire", tmp_path / "fire")
    fire.data.materials.clear()
    piv = enable(fire)
    assert piv.emission_grid == "flame" and piv.emission_strength == pytest.approx(1.0)
    fire = open_case("fire", tmp_path / "fire_off")
    fire.active_material.node_tree.nodes["Principled Volume"].inputs[
        "Blackbody Intensity"].default_value = 0.0
    assert enable(fire).emission_grid == ""


def test_an_imported_smoke_only_frame_gets_the_smoke_look(addon, tmp_path):
    """File > Import of the smoke-only cache's frames: their flame grid is empty in every
    file, so there is no fire: Quick Smoke's look, nothing noted; the fire's frames get
    Quick Fire's."""
    for kind, glows in (("smoke", False), ("fire", True)):
        work = tmp_path / kind
        shutil.copytree(CASES / kind / "cache", work)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        assert bpy.ops.piv.import_volume(
            filepath=str(work / "data" / "fluid_data_0001.vdb")) == {"FINISHED"}
        piv = bpy.context.view_layer.objects.active.data.piv
        assert (piv.emission_grid == "flame") is glows, kind
        assert piv.material_notes == "", (kind, piv.material_notes)


def test_an_emitter_that_starts_late_draws_nothing_until_it_starts(addon, tmp_path):
    """The flow is keyed on at frame 4: frames 1-3 hold empty grids. The domain is enabled at
    frame 1 (its range read from the frames that have smoke), frames 1-3 render nothing
    without failing, and frame 6 renders the smoke."""
    domain = open_case("late", tmp_path)
    scene = bpy.context.scene
    scene.frame_set(1)
    piv = enable(domain)
    assert piv.grid_name == "density" and piv.value_max > piv.value_min
    frame_plume(domain)
    for frame in (1, 2, 3):
        scene.frame_set(frame)
        assert render()[..., 3].max() == 0.0, frame
    scene.frame_set(6)
    assert render()[..., 3].max() > 0.2


def test_a_replay_cache_played_to_a_frame_is_enabled_and_drawn(addon, tmp_path):
    """Blender's default cache type: the timeline simulated frames 1-8 of a 1-250 range.
    The domain is enabled over the frames that exist, frame 8 draws; frame 20, which Blender
    does not simulate when jumped to (frame 19 is not there either), fails the render
    naming the domain and the file."""
    domain = open_case("replay", tmp_path)
    settings = domain.modifiers["Fluid"].domain_settings
    assert settings.cache_type == "REPLAY" and settings.cache_frame_end == 250
    scene = bpy.context.scene
    assert scene.frame_current == 8
    piv = enable(domain)
    assert piv.value_max > piv.value_min
    frame_plume(domain)
    assert render()[..., 3].max() > 0.2
    scene.frame_set(20)
    with pytest.raises(RuntimeError) as info:
        render()
    assert "Smoke Domain" in str(info.value) and "fluid_data_0020.vdb" in str(info.value)


def test_a_sequence_with_empty_frames_imports_and_plays(addon, tmp_path):
    """File > Import of the late emitter's fluid_data_0001.vdb (empty): the sequence is
    imported, its range read from the frames with smoke; empty frames render nothing."""
    work = tmp_path / "late"
    shutil.copytree(CASES / "late" / "cache", work)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.piv.import_volume(
        filepath=str(work / "data" / "fluid_data_0001.vdb")) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    assert obj.data.is_sequence and obj.data.frame_duration == 10
    piv = obj.data.piv
    assert piv.grid_name == "density" and piv.value_max > 0.5
    obj.location = (0.0, 0.0, 0.0)
    piv.extinction = 6.0
    rh.place_camera((1.3, -10.0, 1.3), target=(1.3, 0.0, 1.3), ortho_scale=3.0)
    scene = bpy.context.scene
    scene.frame_set(1)
    assert render()[..., 3].max() == 0.0
    scene.frame_set(6)
    assert render()[..., 3].max() > 0.2


def test_a_sequence_with_nothing_in_any_frame_is_refused(addon, tmp_path):
    """Every frame empty: there is no range to read; refused, nothing imported."""
    work = tmp_path / "late"
    (work / "data").mkdir(parents=True)
    for frame in (1, 2, 3):
        name = f"fluid_data_{frame:04d}.vdb"
        shutil.copy(CASES / "late" / "cache" / "data" / name, work / "data" / name)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with pytest.raises(RuntimeError, match="no active voxels in any of the 3 files"):
        bpy.ops.piv.import_volume(filepath=str(work / "data" / "fluid_data_0001.vdb"))
    assert not bpy.data.volumes and not bpy.data.objects


# ------------------------------------------------------------------------------------------
# missing data still fails loudly; what is refused says why


def test_a_missing_or_corrupt_frame_of_a_domain_fails_the_render(addon, tmp_path):
    domain = open_case("smoke", tmp_path)
    enable(domain)
    frame_plume(domain)
    data = tmp_path / "smoke" / "cache" / "data"
    os.remove(data / "fluid_data_0005.vdb")
    broken = data / "fluid_data_0006.vdb"
    broken.write_bytes(broken.read_bytes()[:int(broken.stat().st_size * 0.6)])
    for frame, name in ((5, "fluid_data_0005.vdb"), (6, "fluid_data_0006.vdb")):
        bpy.context.scene.frame_set(frame)
        with pytest.raises(RuntimeError) as info:
            render()
        message = str(info.value)
        assert "Smoke Domain" in message and name in message, message


def test_a_uni_cache_is_refused_with_the_reason(addon, tmp_path):
    """Cache > Format Volumes = Uni Cache: Mantaflow's own format, not OpenVDB. Use
    Pre-Integrated Display refuses the domain, says why and what to do, and changes
    nothing; a render that asks for it fails saying the same."""
    domain = open_case("uni", tmp_path)
    assert domain.modifiers["Fluid"].domain_settings.cache_data_format == "UNI"
    with pytest.raises(RuntimeError) as info:
        bpy.ops.piv.volume_enable()
    message = str(info.value)
    assert "Smoke Domain" in message and "Uni" in message and "OpenVDB" in message, message
    piv = domain.data.piv
    assert not piv.enabled and piv.grid_name in ("", "density")
    domain.data.piv.enabled = True          # enabled by a script regardless
    frame_plume(domain)
    bpy.context.scene.frame_set(2)
    with pytest.raises(RuntimeError) as info:
        render()
    message = str(info.value)
    assert "Smoke Domain" in message and "Uni" in message and "OpenVDB" in message, message


# ------------------------------------------------------------------------------------------
# which frame, which file, which resolution


def test_cache_offset_plays_the_simulation_later_and_replay_ignores_it(addon, tmp_path):
    """Cache > Offset 3 on an All cache: scene frame f draws cache frame f - 3 (what
    Blender's fluid modifier reads), nothing before the cache's first frame; a Replay cache
    has no offset. The frame drawn is the same voxels as the cache frame without offset."""
    from preintegrated_volumes.blender.volume_source import load_object_data
    domain = open_case("smoke", tmp_path)
    enable(domain)
    scene = bpy.context.scene
    settings = domain.modifiers["Fluid"].domain_settings
    scene.frame_set(6)
    plain = load_object_data(domain).scalar.copy()
    settings.cache_frame_offset = 3
    scene.frame_set(9)
    shifted = load_object_data(domain)
    np.testing.assert_array_equal(shifted.scalar, plain)
    scene.frame_set(3)
    assert load_object_data(domain) is None                   # cache frame 0: nothing yet
    scene.frame_set(13)
    assert load_object_data(domain) is not None               # cache frame 10, the last
    scene.frame_set(14)
    assert load_object_data(domain) is None
    replay = open_case("replay", tmp_path / "replay")
    enable(replay)
    replay.modifiers["Fluid"].domain_settings.cache_frame_offset = 3
    scene = bpy.context.scene
    scene.frame_set(6)
    a = load_object_data(replay).scalar.copy()
    replay.modifiers["Fluid"].domain_settings.cache_frame_offset = 0
    assert np.array_equal(load_object_data(replay).scalar, a)


def test_a_domain_with_noise_draws_its_noise_grids(addon, tmp_path):
    """Noise 2 on a 14 x 14 x 24 domain: the drawn density is density_noise at 28 x 28 x 48
    cells over the same box (half the cell size), its range read from the noise grids."""
    from preintegrated_volumes.blender import vdb
    from preintegrated_volumes.blender.vdb import MissingVolumeData
    from preintegrated_volumes.blender.volume_source import load_object_data
    domain = open_case("noise", tmp_path)
    bpy.context.scene.frame_set(8)
    piv = enable(domain)
    noise = tmp_path / "noise" / "cache" / "noise" / "fluid_noise_0008.vdb"
    values = vdb.read_dense(str(noise), "density_noise")[0]
    assert piv.value_max == pytest.approx(
        max(vdb.read_dense(str(tmp_path / "noise" / "cache" / "noise" / f"fluid_noise_{f:04d}.vdb"),
                           "density_noise")[0].max() for f in range(1, 11)))
    data = load_object_data(domain)
    cell = np.array([2.0, 2.0, 2.0]) / np.array([28, 28, 48])     # the mesh is the unit cube
    np.testing.assert_allclose(data.voxel_size, cell, rtol=1e-6)
    assert data.scalar.shape == tuple(n + 2 for n in values.shape)  # and a voxel of margin
    os.remove(noise)                          # Noise on, its bake gone
    with pytest.raises(MissingVolumeData) as info:
        load_object_data(domain)
    message = str(info.value)
    assert "Smoke Domain" in message and "fluid_noise_0008.vdb" in message, message
    assert "bake its noise, or turn Noise off" in message


def test_a_coloured_domain_with_noise_colours_its_noise_density(addon, tmp_path):
    """A coloured smoke (0.9, 0.2, 0.1) with Noise 2, its material's Color Attribute
    'color': the per-voxel colour is read from color_*_noise over density_noise at the noise
    resolution, in the drawn box (its voxel of margin included): A is the noise density and
    RGB / A the noise colour grids' values, voxel for voxel."""
    from preintegrated_volumes.blender import vdb
    from preintegrated_volumes.blender.volume_source import load_object_data
    domain = open_case("noise_colour", tmp_path)
    domain.active_material.node_tree.nodes["Principled Volume"].inputs[
        "Color Attribute"].default_value = "color"
    bpy.context.scene.frame_set(5)
    piv = enable(domain)
    assert piv.colour_grid == "color" and piv.material_notes == "", piv.material_notes
    data = load_object_data(domain)
    noise = str(tmp_path / "noise_colour" / "cache" / "noise" / "fluid_noise_0005.vdb")
    density, origin, _matrix = vdb.read_dense(noise, "density_noise", margin=1)
    assert data.colour.shape == density.shape + (4,) == data.scalar.shape + (4,)
    np.testing.assert_allclose(data.colour[..., 3], density, rtol=1e-6)
    inside = density > 0.05 * density.max()
    for channel, name in enumerate(("color_r_noise", "color_g_noise", "color_b_noise")):
        values, grid_origin, _m = vdb.read_dense(noise, name)
        placed = np.zeros_like(density)
        at = np.subtract(grid_origin, origin)
        placed[tuple(slice(a, a + n) for a, n in zip(at, values.shape))] = values
        np.testing.assert_allclose(data.colour[..., channel][inside] / density[inside],
                                   placed[inside], rtol=1e-5, atol=1e-6)
    hue = data.colour[..., 0][inside] / data.colour[..., 1][inside]
    assert np.median(hue) == pytest.approx(0.9 / 0.2, rel=0.05)      # the flow's colour


def test_an_adaptive_frame_without_its_config_fails_naming_it(addon, tmp_path):
    from preintegrated_volumes.blender.vdb import MissingVolumeData
    from preintegrated_volumes.blender.volume_source import load_object_data
    domain = open_case("adaptive", tmp_path)
    enable(domain)
    bpy.context.scene.frame_set(8)
    assert load_object_data(domain).scalar.max() > 0.2
    os.remove(tmp_path / "adaptive" / "cache" / "config" / "config_0007.uni")
    bpy.context.scene.frame_set(7)
    with pytest.raises(MissingVolumeData, match="Smoke Domain: adaptive domain.*config_0007"):
        load_object_data(domain)


def test_the_files_a_domain_plays_are_its_data_noise_and_config(addon, tmp_path):
    """played_files (what Pack for Farm, Remove Unused and the first save ask) of a domain
    with Noise and Cache > Offset 3: every cache frame's data, noise and config file, all
    present; each frame drawn at any scene frame reads only files among them; Pack for Farm
    names none missing, and names the noise file once it is gone."""
    from preintegrated_volumes.blender import farm_pack
    from preintegrated_volumes.blender.fluid_cache import fluid_cache_frame, fluid_frame
    from preintegrated_volumes.blender.frame_files import played_files
    domain = open_case("noise", tmp_path)
    domain.modifiers["Fluid"].domain_settings.cache_frame_offset = 3
    bpy.ops.wm.save_mainfile()
    cache = tmp_path / "noise" / "cache"
    played = played_files(domain)
    expected = [str(cache / kind / f"{stem}_{f:04d}.{ext}") for f in range(1, 11)
                for kind, stem, ext in (("data", "fluid_data", "vdb"),
                                        ("noise", "fluid_noise", "vdb"),
                                        ("config", "config", "uni"))]
    assert [os.path.normpath(p) for p in played] == expected
    for scene_frame in range(1, 20):
        cache_frame = fluid_cache_frame(domain, scene_frame)
        if cache_frame is not None:
            frame = fluid_frame(domain, cache_frame, placed=False)
            assert {frame.data, frame.noise, frame.config} <= set(played), scene_frame
    assert farm_pack.plan()[1] == []
    os.remove(cache / "noise" / "fluid_noise_0004.vdb")
    assert [os.path.basename(p) for p in farm_pack.plan()[1]] == ["fluid_noise_0004.vdb"]


FRESH = """
import sys, os
sys.path.insert(0, {tools!r})
import numpy as np
import bpy
from addon_loader import load_addon
load_addon().register()
import render_helpers as rh
bpy.ops.wm.open_mainfile(filepath={blend!r})
domain = bpy.data.objects["Smoke Domain"]
bpy.context.view_layer.objects.active = domain
if {enable!r}:
    assert bpy.ops.piv.volume_enable() == {{"FINISHED"}}
    bpy.ops.wm.save_mainfile()
bpy.context.scene.frame_set(8)
assert "manta_fix" not in sys.modules       # Blender's own bindings as the wheel ships them
np.save({out!r}, rh.render(32, 32)[0])
sys.stdout.flush()
os._exit(0)
"""


@pytest.mark.slow
def test_a_fresh_blender_without_the_repair_renders_the_same(addon, tmp_path):
    """The artist's default Quick Smoke, enabled and saved in a fresh Blender whose Mantaflow
    bindings are not repaired (the extension reads the cache itself), then reopened in
    another: frame 8 renders the same pixels as here."""
    import subprocess
    import sys
    from addon_loader import REPO_ROOT
    domain = open_case("smoke", tmp_path / "here")
    frame_plume(domain)
    bpy.ops.wm.save_mainfile()              # the artist's file with a camera, not enabled
    fresh = tmp_path / "fresh"
    shutil.copytree(tmp_path / "here" / "smoke", fresh)
    enable(domain)
    bpy.context.scene.frame_set(8)
    here = render()
    for enable_it, out in ((True, tmp_path / "enabled.npy"), (False, tmp_path / "reopened.npy")):
        script = FRESH.format(tools=str(REPO_ROOT / "tools"), blend=str(fresh / "scene.blend"),
                              enable=enable_it, out=str(out))
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=300, cwd=str(tmp_path))
        assert out.exists(), done.stdout[-2000:] + done.stderr[-2000:]
        np.testing.assert_allclose(np.load(out), here, atol=2e-6)
    assert here[..., 3].max() > 0.2


def test_a_flame_without_smoke_glows_and_a_frame_without_flame_does_not(addon, tmp_path):
    """A fire whose flow makes no smoke (Flame Smoke 0): the density grid is empty and the
    flame glows alone; a frame whose flame is empty draws the smoke without emission."""
    from preintegrated_volumes.blender import vdb
    from preintegrated_volumes.blender.grid_choice import quiet
    openvdb = vdb.openvdb_module()
    flame = np.zeros((8, 8, 8), np.float32)
    flame[2:6, 2:6, 2:6] = 0.8

    def write(path, density, flame):
        grids = []
        for name, values in (("density", density), ("flame", flame)):
            grid = openvdb.FloatGrid()
            grid.copyFromArray(values)
            grid.transform = openvdb.createLinearTransform(0.25)
            grid.name = name
            grids.append(grid)
        openvdb.write(str(path), grids=grids)
    write(tmp_path / "fire_0001.vdb", np.zeros_like(flame), flame)   # flame, no smoke
    write(tmp_path / "fire_0002.vdb", flame, np.zeros_like(flame))   # smoke, no flame
    assert bpy.ops.piv.import_volume(filepath=str(tmp_path / "fire_0001.vdb")) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    obj.location = (0.0, 0.0, 0.0)
    piv = obj.data.piv
    with quiet():
        piv.emission_grid = "flame"
    piv.emission_value_min, piv.emission_value_max = 0.0, 0.8
    piv.extinction = 4.0
    rh.place_camera((1.0, 1.0, 10.0), target=(1.0, 1.0, 0.0), ortho_scale=3.0)
    scene = bpy.context.scene
    scene.frame_set(1)
    glow = render()
    assert glow[..., :3].max() > 0.1 and glow[..., 3].max() == 0.0   # emits, absorbs nothing
    scene.frame_set(2)
    smoke = render()
    assert smoke[..., 3].max() > 0.5

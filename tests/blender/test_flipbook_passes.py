# SPDX-License-Identifier: GPL-3.0-or-later
"""Flipbook passes against what they stand for, read back from the files a game engine
imports: six-way channels against direct renders under a real Blender sun from each side
of the camera; Unity's six-way model from the two maps against direct renders for lights
between the axes; motion vectors of volumes moving at a known screen speed (the object's
animation, a Volume's velocity grid) in both conventions; VFX Graph's motion blend on a real
Mantaflow simulation against the true in-between frame (docs/design.md §11)."""

import math

import numpy as np
import pytest
import bpy
from mathutils import Vector

import render_helpers as rh

pytestmark = pytest.mark.gpu


def read_image(path):
    """A flipbook file as stored: (H, W, 4) float, top row first (PNG bytes / 255)."""
    if str(path).endswith(".exr"):
        from preintegrated_volumes.core.exr import read_rgba_exr
        return read_rgba_exr(path).astype(np.float64)
    bpy.utils.expose_bundled_modules()
    import OpenImageIO
    config = OpenImageIO.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    stored = OpenImageIO.ImageBuf(str(path), 0, 0, config).get_pixels(OpenImageIO.UINT8)
    return np.asarray(stored, dtype=np.float64) / 255.0


def tile(sheet, sidecar, index):
    """Tile ``index`` of a sheet (top row first), flipped to row 0 at the bottom as renders
    are."""
    w, h = sidecar["tile_width"], sidecar["tile_height"]
    row, column = divmod(index, sidecar["columns"])
    return sheet[row * h:(row + 1) * h, column * w:(column + 1) * w][::-1]


def add_sun(toward_camera_space, strength=math.pi, name="Direct Sun"):
    """A Blender sun whose light comes from ``toward_camera_space`` (camera space, the
    scene camera's), of strength ``strength``."""
    camera = bpy.context.scene.camera
    toward = camera.matrix_world.to_3x3() @ Vector(toward_camera_space).normalized()
    light = bpy.data.lights.new(name, "SUN")
    light.energy = strength
    sun = bpy.data.objects.new(name, light)
    bpy.context.collection.objects.link(sun)
    # a sun shines along its local -Z: point -Z away from the light's side
    sun.rotation_euler = (-toward).to_track_quat("-Z", "Y").to_euler()
    bpy.context.view_layer.update()
    return sun


def lit_as_six_way(obj):
    """The volume set up as the six-way maps light it: scattering (its own, or the ramp's
    colour as albedo, isotropic), no world light, no Emission Field."""
    piv = obj.data.piv
    if not piv.scattering:
        piv.scattering, piv.albedo_source, piv.anisotropy = True, "RAMP", 0.0
    piv.world_ambient = False
    piv.emission_grid = ""
    bpy.context.view_layer.update()


def luminance(pixels):
    from preintegrated_volumes.core.sprite_sheet import luminance as y
    return y(pixels[..., :3])


SIZE = 32


@pytest.mark.slow
@pytest.mark.parametrize("preset_id", ("smoke.smoke_plume", "fire.campfire"))
def test_six_way_channels_are_direct_renders_under_a_sun_from_each_side(
        addon, user_presets, tmp_path, preset_id):
    """Each of the six lighting channels (decoded: value / multiplier) equals a direct
    render of that frame under one Blender sun of strength π from that side of the camera,
    with the world and the Emission Field off (a flame's soot lit with its ramp's colour as
    albedo, as the maps light it): within 3 % of the tile's peak at frames 1 and 5. A.A is
    the colour pass's alpha; B.A (decoded by the emission range) is the frame's emission
    with every light off."""
    from preintegrated_volumes import api
    from preintegrated_volumes.core import six_way
    scene = bpy.context.scene
    obj = api.add_effect(preset_id, resolution="low")
    rh.place_camera((0.4, -4.5, 1.2), target=(0.0, 0.0, 0.3), lens=50.0)
    frames = [1, 5]
    sidecar = api.render_flipbook(obj, frames=frames, tile=SIZE, passes=("colour", "six_way"),
                                  filepath=str(tmp_path / "fx.png"), view_transform="Standard")
    assert not obj.data.piv.effect_live            # put back after the flipbook
    obj.data.piv.effect_live = True                 # what the flipbook of an unbaked effect plays
    entry = sidecar["passes"]["six_way"]
    maps = [read_image(tmp_path / name) for name in entry["images"]]
    colour_alpha = {}
    for index, frame in enumerate(frames):
        scene.frame_set(frame)
        colour_alpha[frame] = rh.render(SIZE, SIZE)[0][..., 3]
    glow = {}
    if preset_id == "fire.campfire":
        piv = obj.data.piv
        piv.scattering, piv.albedo_source, piv.anisotropy, piv.world_ambient = (
            True, "RAMP", 0.0, False)
        for frame in frames:
            scene.frame_set(frame)
            glow[frame] = luminance(rh.render(SIZE, SIZE)[0])
    lit_as_six_way(obj)
    worst = {}
    for k, side in enumerate(six_way.SIDES):
        sun = add_sun(six_way.toward_light(side))
        for index, frame in enumerate(frames):
            scene.frame_set(frame)
            direct = luminance(rh.render(SIZE, SIZE)[0])
            stored = tile(maps[k // 3], sidecar, index)[..., k % 3] / entry["multiplier"]
            peak = max(direct.max(), 1e-4)
            worst[(side, frame)] = np.abs(stored - direct).max() / peak
        bpy.data.objects.remove(sun)
    print({key: f"{v:.3f}" for key, v in worst.items()})
    assert max(worst.values()) <= 0.03, worst
    for index, frame in enumerate(frames):
        assert np.abs(tile(maps[0], sidecar, index)[..., 3] - colour_alpha[frame]).max() \
            <= 1.0 / 255 + 1e-6
        stored = tile(maps[1], sidecar, index)[..., 3] * entry["emission_range"][1]
        if glow:
            assert np.abs(stored - glow[frame]).max() <= 0.03 * glow[frame].max()
            assert glow[frame].max() > 0.05            # the fire glows
        else:
            assert stored.max() == 0.0                  # smoke emits nothing


# Lights between the axes, camera space (toward the light): upper right behind, lower left
# in front, and a grazing light from above the camera's side.
BETWEEN = ((1.0, 1.0, -1.0), (-1.0, -0.5, 1.0), (0.3, 1.0, 0.6))


@pytest.mark.slow
def test_unity_six_way_model_relights_the_maps_close_to_direct_renders(addon, user_presets,
                                                                      tmp_path):
    """Unity's Six-way Smoke Lit (``dot(L², L >= 0 ? A : B)``, core.six_way) evaluated in
    numpy from the two maps of the smoke plume, for suns between the axes, against direct
    renders under those suns: the model is an approximation (a volume's response to a
    light between two axes is not the squared-cosine blend of the two), so the error is
    stated, not bounded tight: RMSE relative to the direct render's peak per direction,
    measured 0.044, 0.035, 0.056; with back and front exchanged (a map read from the wrong
    side) 0.10, 0.30, 0.22, so the bound 0.12 and the ratio over 1.5 catch a swapped side."""
    from preintegrated_volumes import api
    from preintegrated_volumes.core import six_way
    obj = api.add_effect("smoke.smoke_plume", resolution="low")
    rh.place_camera((0.4, -4.5, 1.2), target=(0.0, 0.0, 0.3), lens=50.0)
    sidecar = api.render_flipbook(obj, frames=[1], tile=SIZE, passes=("six_way",),
                                  filepath=str(tmp_path / "plume.exr"),
                                  file_format="OPEN_EXR")
    entry = sidecar["passes"]["six_way"]
    map_a, map_b = (tile(read_image(tmp_path / name), sidecar, 0) for name in entry["images"])
    obj.data.piv.effect_live = True
    lit_as_six_way(obj)
    errors, swapped = {}, {}
    for toward in BETWEEN:
        sun = add_sun(toward)
        direct = luminance(rh.render(SIZE, SIZE)[0])
        bpy.data.objects.remove(sun)
        model = six_way.unity_lighting(map_a, map_b, toward)
        wrong = six_way.unity_lighting(map_a[..., [0, 1, 2]], map_b, (toward[0], toward[1],
                                                                      -toward[2]))
        peak = direct.max()
        errors[toward] = float(np.sqrt(np.mean((model - direct) ** 2)) / peak)
        swapped[toward] = float(np.sqrt(np.mean((wrong - direct) ** 2)) / peak)
    print("six-way model relative RMSE", {k: f"{v:.3f}" for k, v in errors.items()},
          "swapped back/front", {k: f"{v:.3f}" for k, v in swapped.items()})
    assert max(errors.values()) < 0.12, errors
    assert min(swapped[k] / errors[k] for k in errors) > 1.5, (errors, swapped)


def _fog_box(n=16, voxel=0.1, extinction=6.0):
    """A homogeneous grey fog box 1.6 units across (a ramp of constant alpha), extinction 6
    per unit."""
    from preintegrated_volumes import api
    obj = api.add_volume(np.full((n, n, n), 0.5, np.float32), name="Fog", voxel_size=voxel)
    api.set_ramp(obj, *rh.linear_ramp((0.6, 0.6, 0.6)), extinction=extinction)
    return obj


def _decoded_motion(tmp_path, sidecar, index, convention):
    entry = sidecar["passes"]["motion"]
    assert entry["convention"] == convention
    stored = tile(read_image(tmp_path / entry["image"]), sidecar, index)
    from preintegrated_volumes.core.motion_vectors import decode
    return decode(stored[..., :2], entry["scale"]), stored[..., 3]


def _mean_motion(motion, alpha):
    weight = np.where(alpha > 0.3, alpha, 0.0)
    return (motion * weight[..., None]).sum(axis=(0, 1)) / weight.sum()


@pytest.mark.parametrize("convention", ("unity", "sidefx"))
def test_motion_of_an_animated_volume_decodes_to_its_screen_speed(addon, tmp_path,
                                                                  convention):
    """A fog box keyframed to move 0.125 units right and 0.05 up per frame, seen by an
    orthographic camera 4 units wide over a 32-px tile: its motion decodes to (1/32, 1/80)
    of the tile per frame (v up in unity, down in sidefx) within 10 % (measured: u exact, v
    1 % off, one 8-bit step); its depth pass to
    the alpha-weighted depth of a homogeneous box, front face + 1/σ - L e^(-σL) / (1 -
    e^(-σL)), within 0.02 (the tint is held at the first voxel centre over the half voxel
    in front of it)."""
    from bpy_extras import anim_utils
    from preintegrated_volumes import api
    obj = _fog_box()
    for frame, x, z in ((1, -0.5, -0.2), (9, 0.5, 0.2)):
        obj.location = (x, 0.0, z)
        obj.keyframe_insert("location", frame=frame)
    animation = obj.animation_data
    for curve in anim_utils.action_get_channelbag_for_slot(animation.action,
                                                           animation.action_slot).fcurves:
        for point in curve.keyframe_points:
            point.interpolation = "LINEAR"
    rh.place_camera((0.0, -5.0, 0.0), ortho_scale=4.0)
    sidecar = api.render_flipbook(obj, frames=[3, 4, 5, 6], tile=SIZE,
                                  passes=("motion", "depth"), motion_convention=convention,
                                  filepath=str(tmp_path / "fog.png"))
    sign = 1.0 if convention == "unity" else -1.0
    for index in range(4):
        motion, alpha = _decoded_motion(tmp_path, sidecar, index, convention)
        np.testing.assert_allclose(_mean_motion(motion, alpha),
                                   (0.125 / 4.0, sign * 0.05 / 4.0), rtol=0.1)
    depth = tile(read_image(tmp_path / sidecar["passes"]["depth"]["image"]), sidecar, 0)
    near, far = sidecar["passes"]["depth"]["range"]
    found = near + depth[SIZE // 2, SIZE // 2, 0] * (far - near)
    sigma, length = 6.0, 1.6
    expected = 5.0 - 0.8 + 1 / sigma - length * math.exp(-sigma * length) / -math.expm1(
        -sigma * length)
    assert found == pytest.approx(expected, abs=0.02), (found, expected)
    assert sidecar["passes"]["motion"]["units"] == "tile UV per flipbook frame"


def _with_velocity_grid(obj, velocity):
    """Rewrite ``obj``'s file with a uniform ``velocity`` vector grid on its density's
    transform (as a simulation's cache holds one)."""
    from preintegrated_volumes.blender import vdb
    openvdb = vdb.openvdb_module()
    path = bpy.path.abspath(obj.data.filepath)
    density = openvdb.read(path, "density")
    shape = tuple(int(v) for v in density["piv_shape"])      # the file's recorded box
    grid = openvdb.Vec3SGrid()
    grid.copyFromArray(np.broadcast_to(np.asarray(velocity, np.float32), shape + (3,)).copy())
    grid.transform = density.transform
    grid.name = "velocity"
    new_path = path[:-4] + "_moving.vdb"
    openvdb.write(new_path, grids=[density, grid])
    obj.data.filepath = new_path
    bpy.context.view_layer.update()


@pytest.mark.parametrize("convention", ("unity", "sidefx"))
def test_motion_of_a_velocity_grid_decodes_to_its_screen_speed(addon, tmp_path, convention):
    """A still fog box whose file holds a uniform velocity grid of (1.2, 0, -0.6) (the
    Volume's Velocity settings, read as Cycles reads them: the grid "velocity", per second
    or per frame): at 24 fps and 4 units across a tile, (1.2/96, -0.6/96) of the tile per
    frame, and 24 times that per frame, within 10 % (measured 0.4 %)."""
    from preintegrated_volumes import api
    obj = _fog_box()
    _with_velocity_grid(obj, (1.2, 0.0, -0.6))
    obj.data.velocity_unit = "SECOND"
    bpy.context.scene.render.fps = 24
    rh.place_camera((0.0, -5.0, 0.0), ortho_scale=4.0)
    sign = 1.0 if convention == "unity" else -1.0
    for unit, per_frame in (("SECOND", 1.0 / 96.0), ("FRAME", 1.0 / 4.0)):
        obj.data.velocity_unit = unit
        sidecar = api.render_flipbook(obj, frames=[1, 2], tile=SIZE, passes=("motion",),
                                      motion_convention=convention, overwrite=True,
                                      filepath=str(tmp_path / "moving.png"))
        motion, alpha = _decoded_motion(tmp_path, sidecar, 0, convention)
        np.testing.assert_allclose(_mean_motion(motion, alpha),
                                   (1.2 * per_frame, sign * -0.6 * per_frame), rtol=0.1)


MANTAFLOW_CACHE = __import__("pathlib").Path(__file__).parents[1] / "data" / \
    "mantaflow_fire_r40"


@pytest.mark.slow
def test_motion_blend_of_a_real_simulation_is_closer_to_the_true_frame_than_a_crossfade(
        addon, tmp_path):
    """The repository's Mantaflow cache (its smoke with the domain's own look; the flame not
    drawn) as a flipbook of every other frame (6, 8, … 16) with motion vectors: VFX Graph's
    Flipbook Motion Blend (core.motion_vectors.flipbook_blend, the formula of
    VFXCommon.hlsl) at blend ½ between neighbouring tiles comes closer to the true render of
    the frame between them than a plain crossfade (RMSE of the premultiplied colour relative
    to the true frame's peak; measured: motion blend 0.0075, 0.0080, 0.0080, 0.0106, 0.0114,
    mean 0.0091; crossfade 0.0075, 0.0083, 0.0120, 0.0168, 0.0201, mean 0.0129). Before the
    motion was scaled by the share of each frame's change it explains (``seen_share``), the
    cache's last frame moved at Mantaflow's full rate and the last pair was 0.0335."""
    import shutil
    from preintegrated_volumes import api
    from preintegrated_volumes.core.motion_vectors import decode, flipbook_blend
    shutil.copytree(MANTAFLOW_CACHE, tmp_path / "cache")
    domain = rh.fluid_domain(tmp_path / "cache")
    bpy.context.view_layer.objects.active = domain
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    domain.data.piv.emission_grid = ""
    scene = bpy.context.scene
    rh.place_camera((0.0, -12.0, 1.0), target=(0.0, 0.0, 1.0), ortho_scale=2.4)
    size = 128
    frames = list(range(6, 17, 2))
    sidecar = api.render_flipbook(domain, frames=frames, tile=size, frame_step=2,
                                  passes=("colour", "motion"), file_format="OPEN_EXR",
                                  filepath=str(tmp_path / "smoke.exr"))
    assert sidecar["frame_step"] == 2 and sidecar["flipbook_rate"] == pytest.approx(12.0)
    colour = read_image(tmp_path / "smoke.exr")
    motion_sheet = read_image(tmp_path / sidecar["passes"]["motion"]["image"])
    scale = sidecar["passes"]["motion"]["scale"]
    blended, faded = [], []
    for k in range(len(frames) - 1):
        scene.frame_set(frames[k] + 1)
        truth = rh.render(size, size)[0]
        a, b = tile(colour, sidecar, k), tile(colour, sidecar, k + 1)
        ma = decode(tile(motion_sheet, sidecar, k), scale)
        mb = decode(tile(motion_sheet, sidecar, k + 1), scale)
        peak = truth[..., :3].max()
        blend = flipbook_blend(a, b, ma, mb, 0.5)
        fade = flipbook_blend(a, b, None, None, 0.5)
        blended.append(float(np.sqrt(np.mean((blend - truth)[..., :3] ** 2)) / peak))
        faded.append(float(np.sqrt(np.mean((fade - truth)[..., :3] ** 2)) / peak))
    print("motion blend", [f"{e:.4f}" for e in blended], f"mean {np.mean(blended):.4f}",
          "crossfade", [f"{e:.4f}" for e in faded], f"mean {np.mean(faded):.4f}")
    assert np.mean(blended) < 0.8 * np.mean(faded), (blended, faded)
    assert max(m - f for m, f in zip(blended, faded)) < 5e-4, (blended, faded)

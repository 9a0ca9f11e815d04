# SPDX-License-Identifier: GPL-3.0-or-later
"""The numpy side of the flipbook passes: sheet layout and padding, alpha modes, motion
vectors (projection, conventions, encoding, VFX Graph's motion blend), Unity's six-way
model, and what each render pass changes of a volume's settings."""

import math

import numpy as np
import pytest

from preintegrated_volumes.core import motion_vectors as mv
from preintegrated_volumes.core import six_way, sprite_sheet
from preintegrated_volumes.core.camera import Camera
from preintegrated_volumes.core.render_pass import (RAMP_ALBEDO, RenderPass, pass_settings,
                                                    white_transfer_function)
from preintegrated_volumes.core.scattering import Light, ScatteringMedium
from preintegrated_volumes.core.seen_motion import box_sum, sample_grid, seen_share
from preintegrated_volumes.core.transfer import TransferFunction
from preintegrated_volumes.core.volume_settings import VolumeSettings


@pytest.mark.parametrize("count, expected", [(1, (1, 1)), (2, (1, 2)), (5, (2, 4)),
                                             (16, (4, 4)), (24, (4, 8)), (64, (8, 8)),
                                             (65, (8, 16))])
def test_power_of_two_sheets_hold_every_frame_squarest_and_wider(count, expected):
    rows, columns = sprite_sheet.sheet_layout(count)
    assert (rows, columns) == expected and rows * columns >= count
    assert sprite_sheet.is_power_of_two(rows) and sprite_sheet.is_power_of_two(columns)


def test_sheet_layout_options():
    assert sprite_sheet.sheet_layout(24, power_of_two=False) == (5, 5)   # the old 320x320
    assert sprite_sheet.sheet_layout(24, columns=4) == (8, 4)
    assert sprite_sheet.sheet_layout(5, columns=4) == (2, 4)
    assert sprite_sheet.sheet_layout(5, columns=3, power_of_two=False) == (2, 3)
    with pytest.raises(ValueError, match="power of two"):
        sprite_sheet.sheet_layout(5, columns=3)
    with pytest.raises(ValueError, match="at least one"):
        sprite_sheet.sheet_layout(0)


def test_tiles_read_from_the_top_left_in_rows_and_padding_extends_the_border():
    tiles = [np.full((2, 3, 1), i, np.float32) for i in range(5)]
    sheet = sprite_sheet.place_tiles(tiles, 2, 4)          # row 0 at the bottom
    top_first = sheet[::-1, :, 0]
    assert top_first[0, 0] == 0 and top_first[0, 3] == 1 and top_first[0, 11] == 3
    assert top_first[2, 0] == 4 and top_first[2, 3] == 0   # empty tiles are 0
    inner = np.arange(4, dtype=np.float32).reshape(2, 2, 1)
    padded = sprite_sheet.padded_tile(inner, 2)
    assert padded.shape == (6, 6, 1)
    assert np.array_equal(padded[2:4, 2:4], inner)
    assert np.all(padded[:2, 2, 0] == inner[0, 0, 0]) and np.all(padded[-1, -3:, 0] == 3)


def test_straight_alpha_divides_where_covered_and_reports_the_light_it_cannot_hold():
    rgba = np.array([[[0.2, 0.1, 0.0, 0.5], [0.3, 0.3, 0.3, 0.0]]])
    straight = sprite_sheet.to_straight(rgba[..., :3], rgba[..., 3])
    assert np.allclose(straight[0, 0], [0.4, 0.2, 0.0]) and np.all(straight[0, 1] == 0)
    lum = sprite_sheet.luminance(rgba[..., :3])[0]
    assert sprite_sheet.straight_loss(rgba) == pytest.approx(lum[1] / lum.sum())
    assert sprite_sheet.luminance([1.0, 1.0, 1.0]) == pytest.approx(1.0)


def test_screen_motion_of_a_translation_is_its_closed_form():
    camera = Camera.orthographic((0, -5, 0), (0, 0, 0), (0, 0, 1), 4.0, 64, 32)
    points = np.array([[0.0, 0.0, 0.0], [0.5, 1.0, -0.3]])
    moved = mv.moved_points(points, velocity=np.array([[0.8, 0.0, 0.4]] * 2), seconds=0.5)
    motion = mv.screen_motion(points, moved, camera)
    # ortho height 4 over 32 px, width 8 over 64 px: 0.4 units right = 0.05 of the width
    assert np.allclose(motion, [[0.05, 0.05]] * 2)
    shift = np.eye(4)
    shift[:3, 3] = (0.0, 0.0, -1.0)
    down = mv.screen_motion(points, mv.moved_points(points, object_motion=shift), camera)
    assert np.allclose(down, [[0.0, -0.25]] * 2)


def test_conventions_and_encoding_round_trip():
    motion = np.array([[0.01, -0.03], [0.0, 0.02]])
    sidefx = mv.to_convention(motion, "sidefx")
    assert np.allclose(sidefx[:, 1], -motion[:, 1]) and np.allclose(sidefx[:, 0], motion[:, 0])
    assert np.allclose(mv.to_convention(sidefx, "sidefx"), motion)
    assert np.array_equal(mv.to_convention(motion, "unity"), motion)
    scale = mv.motion_scale(motion, np.ones(2))
    assert scale == pytest.approx(0.03)
    rg = mv.encode(motion, scale)
    assert rg.min() >= 0 and rg.max() <= 1 and np.allclose(mv.encode(0 * motion, scale), 0.5)
    assert np.allclose(mv.decode(rg, scale), motion)
    with pytest.raises(ValueError, match="convention"):
        mv.to_convention(motion, "unreal")


def _blob(centre, size=48, sigma=4.0):
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64)
    a = np.exp(-((xs - centre[0]) ** 2 + (ys - centre[1]) ** 2) / (2 * sigma ** 2))
    return np.stack([a, a, a, a], axis=-1)


def test_vfx_motion_blend_of_a_moving_blob_beats_a_crossfade():
    """A blob moving 8 px right and 4 px up per frame: VFX Graph's formula with its exact
    motion (dilated past the blob's edge) lands on the true middle frame (RMSE < 0.01),
    a crossfade leaves two half blobs (RMSE > 0.05)."""
    size, step = 48, np.array([8.0, 4.0])
    a, b, middle = _blob((16, 20)), _blob((24, 24)), _blob((20, 22))
    motion = np.broadcast_to(step / size, (size, size, 2))
    alpha = a[..., 3]
    mask = alpha > 0.05
    sparse = np.where(mask[..., None], motion, 0.0)
    dilated_a = mv.dilate(sparse, np.where(mask, alpha, 0.0), rings=16)
    assert np.allclose(dilated_a[mask], motion[mask])
    assert np.allclose(dilated_a[20, 16 + 12], motion[0, 0])      # filled outside the blob
    blended = mv.flipbook_blend(a, b, motion, motion, 0.5)
    fade = mv.flipbook_blend(a, b, None, None, 0.5)
    error, fade_error = (np.sqrt(np.mean((x - middle) ** 2)) for x in (blended, fade))
    assert error < 0.01 < 0.05 < fade_error, (error, fade_error)
    assert np.allclose(mv.flipbook_blend(a, b, motion, motion, 0.0), a)


def test_unity_six_way_model_reads_each_axis_and_squared_cosines_between():
    h, w = 2, 2
    a = np.random.default_rng(1).uniform(size=(h, w, 3))
    b = np.random.default_rng(2).uniform(size=(h, w, 3))
    for k, side in enumerate(six_way.SIDES):
        expected = (a if k < 3 else b)[..., k % 3]
        assert np.allclose(six_way.unity_lighting(a, b, six_way.toward_light(side)), expected)
    between = six_way.unity_lighting(a, b, (1.0, 1.0, -1.0))      # right, top, back
    assert np.allclose(between, a.sum(axis=-1) / 3.0)
    assert np.allclose(six_way.unity_lighting(a, b, (-1.0, 0.0, 1.0)),
                       0.5 * (b[..., 0] + b[..., 2]))            # left and front
    assert six_way.SUN_STRENGTH == pytest.approx(math.pi)


def test_render_passes_change_the_lighting_never_the_data():
    fire = VolumeSettings(emission=True, shading=True)
    sun = Light("SUN", strength=math.pi, direction=(0.0, 0.0, -1.0))
    lit = pass_settings(fire, RenderPass("LIGHT", light=sun))
    assert lit.scattering == RAMP_ALBEDO and lit.lights == (sun,) and not lit.emission
    assert lit.scene_lighting.ambient == (0.0, 0.0, 0.0) and not lit.shaded
    smoke = VolumeSettings(scattering=ScatteringMedium((0.9, 0.9, 0.9), 0.3))
    assert pass_settings(smoke, RenderPass("LIGHT", light=sun)).scattering == smoke.scattering
    dark = pass_settings(fire, RenderPass("DARK"))
    assert dark.emission and dark.lights == () and dark.scattering is not None
    motion = pass_settings(fire, RenderPass("MOTION"))
    assert motion.colour and not motion.emission and motion.scattering is None
    assert not motion.shaded and motion.drawn_mode == "DVR"
    assert pass_settings(fire, None) is fire
    with pytest.raises(ValueError, match="needs its light"):
        RenderPass("LIGHT")


def test_the_white_ramp_keeps_extinction_and_emits_its_extinction():
    tf = TransferFunction.from_knots([0.0, 0.4, 1.0], [[0.2, 0.1, 0.0, 0.0],
                                                       [3.0, 0.5, 0.5, 0.6],
                                                       [0.1, 0.1, 0.9, 1.0]],
                                     extinction=7.0, colour_model="associated")
    white = white_transfer_function(tf)
    s = np.linspace(0, 1, 11)
    assert np.allclose(white.extinction_at(s), tf.extinction_at(s))
    assert np.allclose(white.emission_at(s), white.extinction_at(s)[:, None] * np.ones(3))


def test_grids_sample_trilinearly_and_the_seen_share_finds_what_moves():
    """A blob carried 0.6 voxels by a flow the solver says moves it 2 (share 0.3), beside a
    steady blob the same flow streams through (share 0): the local least-squares share
    tells them apart."""
    n = 32
    x = np.arange(n, dtype=np.float64)
    grid = np.broadcast_to(x[:, None, None], (n, n, n))
    matrix = np.diag([0.5, 0.5, 0.5, 1.0])
    matrix[:3, 3] = (-3.0, 0.0, 0.0)
    points = np.array([[-3.0 + 0.5 * 2.25, 1.0, 1.0], [100.0, 0.0, 0.0]])
    assert np.allclose(sample_grid(grid, matrix, points), [2.25, 0.0])
    assert box_sum(np.ones((4, 5, 6)), 1)[0, 0, 0] == 8 and box_sum(np.ones((4, 5, 6)),
                                                                     1)[1, 2, 3] == 27
    xs, ys, zs = np.meshgrid(x, x, x, indexing="ij")

    def blob(cx, cz):
        return np.exp(-((xs - cx) ** 2 + (ys - 16) ** 2 + (zs - cz) ** 2) / 8.0)
    now = blob(8, 8) + blob(8, 24)
    later = blob(8.6, 8) + blob(8, 24)             # the first moves, the second holds still
    flow = np.zeros((n, n, n, 3))
    flow[..., 0] = 2.0
    share = seen_share([now], [later], flow, (1.0, 1.0, 1.0))
    assert share[8, 16, 8] == pytest.approx(0.3, abs=0.05)
    assert share[8, 16, 24] == pytest.approx(0.0, abs=0.02)
    assert seen_share([np.ones((4, 4, 4))], [np.ones((4, 4, 4))], np.ones((4, 4, 4, 3)),
                      (1, 1, 1)) is None

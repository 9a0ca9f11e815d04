# SPDX-License-Identifier: GPL-3.0-or-later
"""The multi-media CPU reference (``core.reference_media``), bpy-free.

Tolerances: closed forms of piecewise-homogeneous media 1e-6 (exact up to float32 output
rounding at any step, because steps are cut at every box face); the same scene described
differently (media order, transforms, padding) 1e-6; one medium against
``render_reference``: equal bit for bit; convergence on halving the default step < 1e-3.
"""

import numpy as np
import pytest

from preintegrated_volumes.core import fields
from preintegrated_volumes.core.camera import Camera
from preintegrated_volumes.core.reference import render_reference
from preintegrated_volumes.core.reference_media import Medium, co_located, media_pieces, render_media
from preintegrated_volumes.core.volume import VolumeGrid
from core_helpers import ConstantTF, RampTF, SOFT_RAMP, rotation

EXACT_TOL = 1e-6
CONVERGENCE_TOL = 1e-3


def _translated(t, m=None):
    m = np.eye(4) if m is None else np.array(m, dtype=np.float64)
    m[:3, 3] = t
    return m


def _box(centre, half, tf, n=4):
    """Homogeneous axis-aligned box ``centre ± half`` (per axis) as a medium."""
    half = np.broadcast_to(np.asarray(half, dtype=np.float64), (3,))
    vol = VolumeGrid(fields.homogeneous(n, 0.5), voxel_size=2.0 * half / n, object_matrix=_translated(centre))
    return Medium(vol, tf)


def _top_ortho(size=16, height=4.0):
    """Orthographic camera looking down -Z; rays start on the near plane z = 4.9."""
    return Camera.orthographic((0, 0, 5), (0, 0, 0), (0, 1, 0), height, size, size, near=0.1, far=20.0)


def _closed_form_down_z(boxes, x, y, z_stop=-np.inf):
    """Premultiplied RGBA of a ray down -Z at (x, y) through homogeneous boxes
    ``(centre, half, tau, colour)`` (tau_c model), stopping at ``z_stop``: the ray is cut at
    every face into segments of constant summed extinction ``tau`` and emission ``E``, each
    contributing ``T_before * E (1 - exp(-tau l)) / tau``."""
    spans = []
    for centre, half, tau, colour in boxes:
        c, h = np.asarray(centre, float), np.broadcast_to(np.asarray(half, float), (3,))
        if abs(x - c[0]) < h[0] and abs(y - c[1]) < h[1]:
            spans.append((c[2] + h[2], max(c[2] - h[2], z_stop), tau, np.asarray(colour, float)))
    cuts = sorted({z for top, bottom, *_ in spans for z in (top, bottom)}, reverse=True)
    rgb, optical_depth = np.zeros(3), 0.0
    for z_hi, z_lo in zip(cuts[:-1], cuts[1:]):
        inside = [(tau, col) for top, bottom, tau, col in spans if top >= z_hi and z_lo >= bottom]
        if not inside or z_hi <= z_lo:
            continue
        tau = sum(t for t, _ in inside)
        emission = sum(t * col for t, col in inside)
        length = z_hi - z_lo
        rgb += np.exp(-optical_depth) * emission * -np.expm1(-tau * length) / tau
        optical_depth += tau * length
    return np.concatenate([rgb, [-np.expm1(-optical_depth)]])


# 1. Overlapping homogeneous boxes: Beer–Lambert with the summed extinction ---------------
BOXES = [  # (centre, half, tau, colour)
    ((0.0, 0.0, 0.0), 1.0, 0.7, (0.9, 0.5, 0.2)),           # A: [-1, 1]^3
    ((0.6, 0.0, 0.4), 1.0, 1.3, (0.1, 0.4, 1.0)),           # B: overlaps A, x in [-0.4, 1.6]
    ((-0.5, 0.0, -2.5), (0.5, 1.0, 0.5), 0.4, (0.3, 1.0, 0.3)),  # C: behind A, a gap between
]


@pytest.mark.parametrize("z_stop", [None, 0.1])
def test_overlapping_homogeneous_boxes_closed_form(z_stop):
    media = [_box(c, h, ConstantTF(tau, col)) for c, h, tau, col in BOXES]
    cam = _top_ortho()
    depth = None if z_stop is None else np.full((16, 16), 4.9 - z_stop)  # ortho t from the near plane
    image = render_media(media, cam, step=0.37, depth=depth)  # coarse, steps straddle nothing
    assert image.dtype == np.float32 and image.shape == (16, 16, 4)
    origins, _ = cam.rays()
    stop = -np.inf if z_stop is None else z_stop
    expected = np.array([[_closed_form_down_z(BOXES, o[0], o[1], stop) for o in row] for row in origins])
    np.testing.assert_allclose(image, expected, atol=EXACT_TOL, rtol=0)
    # One pixel by hand: x = -0.125 crosses B alone (0.4), A and B (1.6), A alone (0.4), then C
    # (1.0) after a gap: T = exp(-(2 tau_A + 2 tau_B + tau_C)).
    row, col = 8, 7
    assert origins[row, col, 0] == pytest.approx(-0.125) and origins[row, col, 1] == pytest.approx(0.125)
    if z_stop is None:
        ta, tb, tc = 0.7, 1.3, 0.4
        assert image[row, col, 3] == pytest.approx(1.0 - np.exp(-(2 * ta + 2 * tb + tc)), abs=EXACT_TOL)
        ea, eb, ec = (ta * np.array(BOXES[i][3]) for i, ta in ((0, ta), (1, tb), (2, tc)))
        seg = lambda e, tau, l: e * -np.expm1(-tau * l) / tau  # noqa: E731
        rgb = (seg(eb, tb, 0.4)
               + np.exp(-tb * 0.4) * seg(ea + eb, ta + tb, 1.6)
               + np.exp(-tb * 0.4 - (ta + tb) * 1.6) * seg(ea, ta, 0.4)
               + np.exp(-2 * ta - 2 * tb) * seg(ec, tc, 1.0))
        np.testing.assert_allclose(image[row, col, :3], rgb, atol=EXACT_TOL)
    # Sanity: the overlap really sums (not A alone over B alone in some order).
    assert np.abs(image - render_media(media[:1], cam, step=0.37, depth=depth)).max() > 0.1


def test_media_pieces_cut_at_every_face():
    # ray 0: [0, 2] and [1, 3] overlap; ray 1: [0, 1] and [2, 3] with a gap; ray 2: one miss.
    start = np.array([[0.0, 0.0, 0.5], [1.0, 2.0, 9.0]])
    end = np.array([[2.0, 1.0, 1.5], [3.0, 3.0, 8.0]])
    a, b, covers = media_pieces(start, end)
    assert a.shape == (3, 3) and covers.shape == (2, 3, 3)
    np.testing.assert_array_equal(a[:, 0], [0, 1, 2]) and np.testing.assert_array_equal(b[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(covers[:, :, 0], [[1, 1, 0], [0, 1, 1]])
    np.testing.assert_array_equal(covers[:, :, 1], [[1, 0, 0], [0, 0, 1]])
    assert b[1, 1] == a[1, 1]  # the gap is an empty piece
    np.testing.assert_array_equal(covers[:, :, 2], [[1, 0, 0], [0, 0, 0]])
    assert (a[0, 2], b[0, 2]) == (0.5, 1.5) and not (b[1:, 2] > a[1:, 2]).any()


# 2. Ball in a fog box: the image depends on what occupies space, not on the description ----
BALL_N, BALL_VOXEL, STEP = 16, 1.0 / 16.0, 1.0 / 64.0


def _fog_data():
    return (0.2 + 0.5 * np.random.default_rng(4).random((4, 4, 4))).astype(np.float32)


FOG_TF = RampTF([0.0, 1.0], [[0.2, 0.3, 0.5, 0.0], [0.6, 0.7, 0.9, 1.0]], extinction=0.8)
BALL_TF = RampTF(*SOFT_RAMP, extinction=8.0)
# Every box face lies a whole number of STEPs below the fog's top (z = 1), so the pieces'
# step grids coincide with one global grid in both descriptions below.
BALL_CENTRE = (0.2, -0.1, 0.125)  # ball box z in [-0.375, 0.625]


def _ball_in_fog():
    fog = VolumeGrid(_fog_data(), voxel_size=0.5)  # [-1, 1]^3
    ball = VolumeGrid(fields.sphere_distance(BALL_N, 0.45), voxel_size=BALL_VOXEL,
                      object_matrix=_translated(BALL_CENTRE))
    return [Medium(fog, FOG_TF), Medium(ball, BALL_TF)]


def _ball_in_fog_described_differently(pad=2):
    """The same occupied space: the fog mirrored in z with its data flipped and a scaled
    transform; the ball grid padded with ``pad`` empty slices on top, its origin moved
    up the view axis by half of them; listed in the other order."""
    fog = VolumeGrid(_fog_data()[:, :, ::-1], voxel_size=0.25, object_matrix=np.diag([2.0, 2.0, -2.0, 1.0]))
    ball_data = np.concatenate([fields.sphere_distance(BALL_N, 0.45),
                                np.zeros((BALL_N, BALL_N, pad), np.float32)], axis=2)
    centre = np.array(BALL_CENTRE) + (0.0, 0.0, 0.5 * pad * BALL_VOXEL)
    ball = VolumeGrid(ball_data, voxel_size=BALL_VOXEL, object_matrix=_translated(centre))
    return [Medium(ball, BALL_TF), Medium(fog, FOG_TF)]


def test_ball_in_fog_independent_of_order_and_transforms():
    ball = fields.sphere_distance(BALL_N, 0.45)
    assert ball[[0, -1]].max() == ball[:, [0, -1]].max() == ball[:, :, [0, -1]].max() == 0.0  # empty rim
    cam = _top_ortho(size=24, height=1.9)  # inside the fog's footprint
    image = render_media(_ball_in_fog(), cam, step=STEP)
    fog_only = render_media(_ball_in_fog()[:1], cam, step=STEP)
    assert fog_only[..., 3].min() > 0.3 and np.abs(image - fog_only).max() > 0.3  # both in view
    swapped = render_media(_ball_in_fog()[::-1], cam, step=STEP)
    other = render_media(_ball_in_fog_described_differently(), cam, step=STEP)
    assert np.abs(swapped - image).max() <= EXACT_TOL
    assert np.abs(other - image).max() <= EXACT_TOL


def _perspective(size=32):
    return Camera.perspective((2.5, -3.5, 2.0), (0, 0, 0), (0, 0, 1), 40.0, size, size, near=0.1, far=20.0)


def test_ball_in_fog_converged_at_default_step():
    """Change on halving the default step (1/32 ball voxel): see the module docstring."""
    media, cam = _ball_in_fog(), _perspective()
    step = 1.0 / 32.0 * BALL_VOXEL
    image = render_media(media, cam)  # the default is the smallest medium's default step
    np.testing.assert_array_equal(image, render_media(media, cam, step=step))
    half = render_media(media, cam, step=step / 2)
    assert 0.0 < np.abs(half - image).max() < CONVERGENCE_TOL


# 3. An emitter behind a pure absorber is attenuated by exactly its transmittance ---------
def test_emitter_behind_absorber_attenuated_by_its_transmittance():
    tau_a = 1.7
    emitter = Medium(VolumeGrid(fields.sphere_distance(16, 0.45), voxel_size=0.125), RampTF(*SOFT_RAMP, extinction=6.0))
    absorber = _box((0.0, 0.0, 1.75), (0.5, 0.5, 0.5), ConstantTF(tau_a, (0.0, 0.0, 0.0)))  # z in [1.25, 2.25]
    cam = _top_ortho(size=16, height=2.4)
    step = 1.0 / 128.0
    alone = render_reference(emitter.volume, emitter.tf, cam, step=step).astype(np.float64)
    both = render_media([emitter, absorber], cam, step=step).astype(np.float64)
    origins, _ = cam.rays()
    behind = np.all(np.abs(origins[..., :2]) < 0.5, axis=-1)
    transmittance = np.where(behind, np.exp(-tau_a * 1.0), 1.0)
    assert behind.any() and (~behind).any() and alone[behind, 3].min() > 0.1
    np.testing.assert_allclose(both[..., :3], transmittance[..., None] * alone[..., :3], atol=EXACT_TOL, rtol=0)
    np.testing.assert_allclose(both[..., 3], 1.0 - transmittance * (1.0 - alone[..., 3]), atol=EXACT_TOL, rtol=0)


# 4. One medium is render_reference --------------------------------------------------------
def _rotated_scene():
    data = np.random.default_rng(0).random((8, 8, 8)).astype(np.float32)
    m = _translated((0.2, -0.1, 0.3), rotation((1, 2, 3), 30))
    return VolumeGrid(data, voxel_size=0.25, object_matrix=m), RampTF(*SOFT_RAMP, extinction=3.0)


@pytest.mark.parametrize("classification", ["continuous", "pre_classified"])
def test_one_medium_equals_render_reference(classification):
    vol, tf = _rotated_scene()
    cam = Camera.perspective((3, -4, 2), (0, 0, 0), (0, 0, 1), 40, 24, 20, near=0.1, far=20)
    depth = np.full((20, 24), np.inf)
    depth[:10] = 5.0
    kwargs = dict(step=0.02, classification=classification, depth=depth, background=(0.1, 0.2, 0.3))
    expected = render_reference(vol, tf, cam, **kwargs)
    assert np.abs(expected[..., :3] - (0.1, 0.2, 0.3)).max() > 0.05
    np.testing.assert_array_equal(render_media([Medium(vol, tf)], cam, **kwargs), expected)
    np.testing.assert_array_equal(render_media([(vol, tf)], cam), render_reference(vol, tf, cam))


# Fields of one volume ----------------------------------------------------------------------
class _Part:
    """Only the absorption or only the emission of a transfer function."""

    def __init__(self, tf, absorbs):
        self.tf, self.absorbs = tf, absorbs

    def extinction_at(self, s):
        tau = self.tf.extinction_at(s)
        return tau if self.absorbs else np.zeros(np.shape(tau))

    def emission_at(self, s):
        e = self.tf.emission_at(s)
        return np.zeros(np.shape(e)) if self.absorbs else e


def test_fields_of_one_volume_split_one_tf():
    """Density absorbs, flame emits: with flame = density the two media are the whole TF."""
    vol, tf = _rotated_scene()
    flame = co_located(vol, vol.data)
    cam = Camera.perspective((3, -4, 2), (0, 0, 0), (0, 0, 1), 40, 16, 16, near=0.1, far=20)
    image = render_media([Medium(vol, _Part(tf, True)), Medium(flame, _Part(tf, False))], cam, step=0.02)
    np.testing.assert_allclose(image, render_reference(vol, tf, cam, step=0.02), atol=EXACT_TOL, rtol=0)
    # a flame grid of another resolution fills the same box
    fine = co_located(vol, np.zeros((16, 12, 8)))
    np.testing.assert_allclose(fine.corners_world(), vol.corners_world(), atol=1e-12)
    np.testing.assert_allclose(fine.box_size, vol.box_size, atol=1e-12)


def test_bad_arguments():
    vol, tf = _rotated_scene()
    cam = _top_ortho(size=4)
    with pytest.raises(ValueError):
        render_media([], cam)
    with pytest.raises(ValueError):
        render_media([Medium(vol, None)], cam)
    with pytest.raises(TypeError):
        render_media([Medium(np.zeros((2, 2, 2)), tf)], cam)
    with pytest.raises(ValueError):
        render_media([Medium(vol, tf)], cam, step=0.0)
    with pytest.raises(ValueError):
        render_media([Medium(vol, tf)], cam, classification="nearest")

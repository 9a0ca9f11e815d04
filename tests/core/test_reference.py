# SPDX-License-Identifier: GPL-3.0-or-later
"""VolumeGrid sampling and the CPU reference renderer (bpy-free).

Closed forms (Beer–Lambert boxes) are checked to 1e-4, convergence on halving the default
step to < 1e-3. The transfer functions here are small stand-ins implementing the renderer's
duck-typed protocol; the tests at the end use ``core.transfer`` when it exists.
"""

import numpy as np
import pytest

from preintegrated_volumes.core import fields
from preintegrated_volumes.core.camera import Camera
from preintegrated_volumes.core.reference import beer_lambert_box, render_reference
from preintegrated_volumes.core.reference_march import default_step, ray_box_interval
from preintegrated_volumes.core.volume import VolumeGrid
from core_helpers import ConstantTF, RampTF, SOFT_RAMP, rotation as _rotation

CLOSED_FORM_TOL = 1e-4
CONVERGENCE_TOL = 1e-3


def _top_ortho(size=32, height=3.0):
    """Orthographic camera above the origin looking down -Z; near plane at z = 4.9."""
    return Camera.orthographic((0, 0, 5), (0, 0, 0), (0, 1, 0), height, size, size, near=0.1, far=20.0)


# --- VolumeGrid -----------------------------------------------------------------------------
def test_volume_box_and_texture_transforms():
    vol = VolumeGrid(np.zeros((4, 6, 8)), voxel_size=(0.5, 1.0, 0.25))
    np.testing.assert_allclose(vol.box_min, [-1.0, -3.0, -1.0])
    np.testing.assert_allclose(vol.box_max, [1.0, 3.0, 1.0])
    np.testing.assert_allclose(vol.world_to_texture_points(vol.box_min), [0, 0, 0])
    np.testing.assert_allclose(vol.world_to_texture_points(vol.box_max), [1, 1, 1])
    np.testing.assert_allclose(vol.voxel_centres_object()[0, 0, 0], [-0.75, -2.5, -0.875])
    m = _rotation((1, 2, 3), 40) @ np.diag([2.0, 1.0, 0.5, 1.0])
    m[:3, 3] = (1, -2, 3)
    vol = VolumeGrid(np.zeros((4, 6, 8)), voxel_size=(0.5, 1.0, 0.25), object_matrix=m)
    pts = np.random.default_rng(1).normal(size=(10, 3))
    np.testing.assert_allclose(vol.texture_to_world_points(vol.world_to_texture_points(pts)), pts)
    np.testing.assert_allclose(vol.world_voxel_size, [1.0, 1.0, 0.125])


def test_sampling_exact_at_voxel_centres_any_transform():
    rng = np.random.default_rng(0)
    data = rng.random((5, 4, 3)).astype(np.float32)
    m = _rotation((0.3, -1, 0.2), 70) @ np.diag([1.5, 0.7, 1.2, 1.0])
    m[:3, 3] = (0.4, 2.0, -1.0)
    vol = VolumeGrid(data, voxel_size=(0.3, 0.5, 0.7), object_matrix=m)
    centres = vol.voxel_centres_object() @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(vol.sample(centres), data, atol=1e-6)


def test_sampling_linear_between_centres():
    rng = np.random.default_rng(2)
    data = rng.random((4, 4, 4))
    vol = VolumeGrid(data, voxel_size=0.5)
    c = vol.voxel_centres_object()
    for f in (0.25, 0.5, 0.9):
        p = (1 - f) * c[1, 2, 1] + f * c[2, 2, 1]
        assert vol.sample(p) == pytest.approx((1 - f) * data[1, 2, 1] + f * data[2, 2, 1], abs=1e-6)
    # trilinear inside a cell: the cell centre is the mean of its 8 corners
    p = 0.5 * (c[0, 0, 0] + c[1, 1, 1])
    assert vol.sample(p) == pytest.approx(data[:2, :2, :2].mean(), abs=1e-6)


def test_clamp_to_edge():
    data = np.zeros((4, 3, 3))
    data[:, :, :] = np.array([0.1, 0.4, 0.6, 0.9])[:, None, None]  # varies along x only
    vol = VolumeGrid(data, voxel_size=1.0)
    # box spans x in [-2, 2]; the outer half voxel (|x| > 1.5) and beyond hold the edge value
    for x, expected in [(-2.0, 0.1), (-1.7, 0.1), (-5.0, 0.1), (2.0, 0.9), (1.6, 0.9), (9.0, 0.9)]:
        assert vol.sample([x, 0.0, 0.0]) == pytest.approx(expected, abs=1e-6)
    assert vol.sample_texture([0.0, 0.5, 0.5]) == pytest.approx(0.1, abs=1e-6)
    assert vol.sample_texture([1.0, 0.5, 0.5]) == pytest.approx(0.9, abs=1e-6)
    # texel centre of voxel 1 at u = 1.5 / 4
    assert vol.sample_texture([1.5 / 4, 0.5, 0.5]) == pytest.approx(0.4, abs=1e-6)


def test_single_voxel_axes_and_channels():
    vol = VolumeGrid(np.full((1, 1, 2), 0.0, dtype=np.float32))
    vol.data[0, 0, 1] = 1.0
    assert vol.sample([5.0, -3.0, 0.0]) == pytest.approx(0.5)
    channels = np.stack([vol.data, 2 * vol.data], axis=-1)
    np.testing.assert_allclose(vol.sample_texture([0.5, 0.5, 0.5], data=channels), [0.5, 1.0])


def test_ray_box_interval_matches_brute_force():
    m = _rotation((1, 1, 0), 33) @ np.diag([1.0, 2.0, 0.5, 1.0])
    vol = VolumeGrid(np.zeros((4, 4, 4)), voxel_size=0.5, object_matrix=m)
    rng = np.random.default_rng(3)
    origins = rng.normal(size=(20, 3)) * 0.4 + np.array([0.0, 0.0, 4.0])
    dirs = np.array([0.0, 0.0, -1.0]) + rng.normal(size=(20, 3)) * 0.2
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    t0, t1 = ray_box_interval(vol, origins, dirs)
    ts = np.linspace(0, 8, 80001)
    for o, d, a, b in zip(origins, dirs, t0, t1):
        inside = vol.contains_world(o + ts[:, None] * d)
        if inside.any():
            assert ts[inside][0] == pytest.approx(a, abs=2e-4)
            assert ts[inside][-1] == pytest.approx(b, abs=2e-4)
        else:
            assert b <= a
    # rays parallel to faces, inside and outside a slab
    t0, t1 = ray_box_interval(VolumeGrid(np.zeros((2, 2, 2))), [[0.5, 0.0, 5.0], [1.5, 0.0, 5.0]], [[0, 0, -1.0]] * 2)
    assert (t0[0], t1[0]) == (4.0, 6.0)
    assert t1[1] <= t0[1]


# --- reference renderer: closed forms ---------------------------------------------------------
TAU, COLOUR = 0.7, (0.9, 0.5, 0.2)


def _check_beer_lambert(image, chord):
    alpha = 1.0 - np.exp(-TAU * chord)
    np.testing.assert_allclose(image[..., 3], alpha, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(image[..., :3], np.multiply.outer(alpha, COLOUR), atol=CLOSED_FORM_TOL)


def test_beer_lambert_axis_aligned_ortho():
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25)  # box [-1, 1]^3
    cam = _top_ortho()
    image = render_reference(vol, ConstantTF(TAU, COLOUR), cam, step=0.3)  # 2 / 0.3: partial step
    assert image.dtype == np.float32 and image.shape == (32, 32, 4)
    origins, _ = cam.rays()
    inside = np.all(np.abs(origins[..., :2]) <= 1.0, axis=-1)
    _check_beer_lambert(image, np.where(inside, 2.0, 0.0))
    np.testing.assert_allclose(image, beer_lambert_box(vol, cam, TAU, COLOUR), atol=CLOSED_FORM_TOL)


def test_beer_lambert_rotated_box_ortho():
    # Box of edge 2 rotated 45° about y, seen along -z: a diamond of half-width sqrt(2);
    # the vertical chord at lateral offset x is 2 * (sqrt(2) - |x|).
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25, object_matrix=_rotation((0, 1, 0), 45))
    cam = _top_ortho(size=40, height=3.2)
    image = render_reference(vol, ConstantTF(TAU, COLOUR), cam)
    origins, _ = cam.rays()
    x, y = origins[..., 0], origins[..., 1]
    chord = np.where(np.abs(y) <= 1.0, np.clip(2.0 * (np.sqrt(2.0) - np.abs(x)), 0.0, None), 0.0)
    _check_beer_lambert(image, chord)


def test_beer_lambert_general_transform_perspective():
    m = _rotation((1, 2, -1), 37) @ np.diag([1.2, 0.8, 1.0, 1.0])
    m[:3, 3] = (0.2, -0.1, 0.3)
    vol = VolumeGrid(fields.homogeneous((6, 8, 5), 0.3), voxel_size=(0.3, 0.25, 0.4), object_matrix=m)
    cam = Camera.perspective((3, -4, 2.5), (0, 0, 0), (0, 0, 1), 35.0, 32, 24, near=0.1, far=30.0)
    tf = ConstantTF(TAU, COLOUR)
    image = render_reference(vol, tf, cam, step=0.37)
    expected = beer_lambert_box(vol, cam, TAU, COLOUR)
    assert expected[..., 3].max() > 0.5  # the box is actually in view
    np.testing.assert_allclose(image, expected, atol=CLOSED_FORM_TOL)


@pytest.mark.parametrize("clip", [True, False])
def test_camera_inside_box(clip):
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25)  # box [-1, 1]^3
    near = 0.05
    cam = Camera.perspective((0, 0, 0), (0, 0, -1), (0, 1, 0), 60.0, 24, 24, near=near, far=10.0)
    image = render_reference(vol, ConstantTF(TAU, COLOUR), cam, clip_to_frustum=clip)
    _, d = cam.rays()
    cos = -d[..., 2]  # every ray leaves through the z = -1 face (tan 30° < 1)
    chord = ((1.0 - near) if clip else 1.0) / cos
    _check_beer_lambert(image, chord)


def test_orthographic_camera_inside_box():
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25)  # box [-1, 1]^3
    cam = Camera.orthographic((0, 0, 0), (0, 0, -1), (0, 1, 0), 1.0, 16, 16, near=0.05, far=10.0)
    image = render_reference(vol, ConstantTF(TAU, COLOUR), cam)
    _check_beer_lambert(image, np.full((16, 16), 0.95))  # from the near plane to z = -1


def test_depth_stops_rays():
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25)
    cam = _top_ortho()
    # ray origins on z = 4.9, box top at z = 1 -> entry at distance 3.9
    depth = np.full((32, 32), np.inf)
    depth[:, :16] = 3.9 + 0.5  # mesh inside the box: half chord
    depth[:8, 16:] = 2.0  # mesh in front: hides the volume
    image = render_reference(vol, ConstantTF(TAU, COLOUR), cam, depth=depth)
    origins, _ = cam.rays()
    inside = np.all(np.abs(origins[..., :2]) <= 1.0, axis=-1)
    chord = np.where(inside, 2.0, 0.0)
    chord[:, :16] = np.where(inside[:, :16], 0.5, 0.0)
    chord[:8, 16:] = 0.0
    _check_beer_lambert(image, chord)
    np.testing.assert_allclose(image, beer_lambert_box(vol, cam, TAU, COLOUR, depth=depth), atol=CLOSED_FORM_TOL)


def test_background_composited_behind():
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25)
    cam = _top_ortho()
    tf = ConstantTF(TAU, COLOUR)
    bg = np.array([0.05, 0.1, 0.3])
    plain = render_reference(vol, tf, cam).astype(np.float64)
    over = render_reference(vol, tf, cam, background=bg).astype(np.float64)
    np.testing.assert_allclose(over[..., :3], plain[..., :3] + (1 - plain[..., 3:]) * bg, atol=1e-6)
    np.testing.assert_allclose(over[..., 3], 1.0, atol=1e-6)  # opaque world behind
    # a premultiplied RGBA background keeps the result premultiplied
    bg4 = np.array([0.02, 0.04, 0.1, 0.4])
    over4 = render_reference(vol, tf, cam, background=bg4).astype(np.float64)
    np.testing.assert_allclose(over4, plain + (1 - plain[..., 3:]) * bg4, atol=1e-6)
    np.testing.assert_allclose(
        over4, beer_lambert_box(vol, cam, TAU, COLOUR, background=bg4), atol=CLOSED_FORM_TOL
    )


# --- reference renderer: general properties ----------------------------------------------------
def _fig10_setup(size=48, extinction=1.0):
    pos, rgba = fields.random_high_frequency_ramp(seed=0, stops=24)
    vol = VolumeGrid(fields.spherical_harmonic(16), voxel_size=1.0)
    cam = Camera.perspective((5, -20, 3), (0, 0, 0), (0, 0, 1), 40.0, size, size, near=0.1, far=100.0)
    return vol, RampTF(pos, rgba, extinction), cam


def test_row_zero_is_bottom():
    data = np.zeros((8, 8, 8), dtype=np.float32)
    data[:, :, 5:] = 1.0  # only the upper part (z > 0) is dense
    vol = VolumeGrid(data, voxel_size=0.25)
    tf = RampTF([0, 1], [[0, 0, 0, 0], [1, 1, 1, 1]], extinction=3.0)
    cam = Camera.orthographic((0, -5, 0), (0, 0, 0), (0, 0, 1), 3.0, 16, 16, near=0.1, far=20)
    image = render_reference(vol, tf, cam)
    # row 4 looks through z = -0.66 (empty), row 11 through z = +0.66 (dense)
    assert image[4, 8, 3] == 0.0 and image[11, 8, 3] > 0.99


def test_zero_transfer_function_gives_zero_image():
    vol, _, cam = _fig10_setup(size=16)
    tf = RampTF([0, 1], [[0.7, 0.2, 0.1, 0.0], [0.3, 0.9, 0.5, 0.0]])
    image = render_reference(vol, tf, cam, step=0.25)
    assert not image.any()


def test_alpha_in_unit_interval_and_colour_premultiplied():
    vol, _, cam = _fig10_setup(size=24)
    pos, rgba = fields.random_high_frequency_ramp(seed=3, stops=32)
    tf = RampTF(pos, rgba, extinction=50.0)  # very dense: alpha saturates
    image = render_reference(vol, tf, cam, step=0.1)
    assert image[..., 3].min() >= 0.0 and image[..., 3].max() <= 1.0
    assert image[..., 3].max() > 0.999
    # tau_c with c <= 1: premultiplied colour never exceeds alpha
    assert np.all(image[..., :3] <= image[..., 3:] + 1e-6)
    assert np.all(np.isfinite(image))


def test_halving_default_step_converges_smooth():
    vol = VolumeGrid(fields.sphere_distance(16, 0.5), voxel_size=1.0)
    cam = Camera.perspective((9, -16, 8), (0, 0, 0), (0, 0, 1), 40.0, 32, 32, near=0.1, far=100.0)
    tf = RampTF(*SOFT_RAMP, extinction=1.0)
    dt = default_step(vol)
    assert dt == pytest.approx(1.0 / 32)
    coarse = render_reference(vol, tf, cam, step=4 * dt).astype(np.float64)
    mid = render_reference(vol, tf, cam, step=2 * dt).astype(np.float64)
    fine = render_reference(vol, tf, cam).astype(np.float64)
    finer = render_reference(vol, tf, cam, step=dt / 2).astype(np.float64)
    assert np.abs(finer - fine).max() < CONVERGENCE_TOL / 10
    # second order: each halving shrinks the change by about 4
    assert np.abs(coarse - mid).max() > 3.0 * np.abs(mid - fine).max()


def test_halving_default_step_converges_fig10():
    vol, tf, cam = _fig10_setup(size=32)
    fine = render_reference(vol, tf, cam).astype(np.float64)
    finer = render_reference(vol, tf, cam, step=default_step(vol) / 2).astype(np.float64)
    assert np.abs(finer - fine).max() < CONVERGENCE_TOL


def test_pre_classified_equals_continuous_for_linear_tf():
    # tau and emission linear in s: interpolating classified voxels changes nothing
    vol, _, cam = _fig10_setup(size=16)
    tf = RampTF([0, 1], [[0.5, 0.2, 0.1, 0.0], [0.5, 0.2, 0.1, 1.0]], extinction=0.8)
    a = render_reference(vol, tf, cam, step=0.2)
    b = render_reference(vol, tf, cam, step=0.2, classification="pre_classified")
    np.testing.assert_allclose(a, b, atol=1e-6)
    # ... but not for the high-frequency ramp
    _, hf, _ = _fig10_setup()
    a = render_reference(vol, hf, cam, step=0.2)
    b = render_reference(vol, hf, cam, step=0.2, classification="PRE_CLASSIFIED")
    assert np.abs(a - b).max() > 0.05


def test_bad_arguments():
    vol, tf, cam = _fig10_setup(size=4)
    with pytest.raises(ValueError):
        render_reference(vol, tf, cam, classification="pre_integrated")
    with pytest.raises(ValueError):
        render_reference(vol, tf, cam, step=0.0)
    with pytest.raises(ValueError):
        render_reference(vol, tf, cam, depth=np.ones((3, 3)))


# --- with the real transfer function, once core/transfer.py exists ----------------------------
def _transfer():
    return pytest.importorskip("preintegrated_volumes.core.transfer")


def test_real_tf_beer_lambert_box():
    transfer = _transfer()
    rgba = [COLOUR + (0.35,), COLOUR + (0.35,)]
    tf = transfer.TransferFunction.from_ramp([0.0, 1.0], rgba, extinction=2.0)  # tau = 0.7
    vol = VolumeGrid(fields.homogeneous(8, 0.5), voxel_size=0.25, object_matrix=_rotation((0, 1, 0), 45))
    cam = _top_ortho(size=40, height=3.2)
    image = render_reference(vol, tf, cam)
    origins, _ = cam.rays()
    x, y = origins[..., 0], origins[..., 1]
    chord = np.where(np.abs(y) <= 1.0, np.clip(2.0 * (np.sqrt(2.0) - np.abs(x)), 0.0, None), 0.0)
    _check_beer_lambert(image, chord)


def test_real_tf_matches_stand_in_ramp():
    transfer = _transfer()
    pos, rgba = fields.random_high_frequency_ramp(seed=0, stops=24)
    real = transfer.TransferFunction.from_ramp(pos, rgba, interpolation="LINEAR", extinction=1.0)
    s = np.linspace(0, 1, 1001)
    stand_in = RampTF(pos, rgba, 1.0)
    np.testing.assert_allclose(real.extinction_at(s), stand_in.extinction_at(s), atol=1e-6)
    np.testing.assert_allclose(real.emission_at(s), stand_in.emission_at(s), atol=1e-6)
    vol, _, cam = _fig10_setup(size=16)
    np.testing.assert_allclose(
        render_reference(vol, real, cam, step=0.1), render_reference(vol, stand_in, cam, step=0.1), atol=1e-5
    )

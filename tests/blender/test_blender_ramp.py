# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender ColorRamp -> core TransferFunction: what Blender evaluates is what gets
pre-integrated, for every interpolation and colour mode."""

import numpy as np
import pytest
import bpy


def _ramp():
    tree = bpy.data.node_groups.new(".test ramp", "ShaderNodeTree")
    node = tree.nodes.new("ShaderNodeValToRGB")
    ramp = node.color_ramp
    ramp.elements[0].position, ramp.elements[0].color = 0.1, (0.0, 0.2, 0.9, 0.0)
    ramp.elements[1].position, ramp.elements[1].color = 0.8, (1.0, 0.6, 0.0, 1.0)
    middle = ramp.elements.new(0.45)
    middle.color = (0.9, 0.1, 0.3, 0.4)
    return ramp


@pytest.mark.parametrize("interpolation, tolerance", [
    ("LINEAR", 1e-6), ("CONSTANT", 1e-6), ("EASE", 5e-4), ("CARDINAL", 5e-4),
    ("B_SPLINE", 5e-4)])
def test_rgb_ramp_matches_blender_evaluate(addon, interpolation, tolerance):
    """LINEAR/CONSTANT are exact; the curved interpolations are sampled piecewise-linearly
    (core.transfer states a 2e-4 bound; tolerance here includes Blender's float math)."""
    from preintegrated_volumes.blender.ramp import transfer_function_from_ramp
    ramp = _ramp()
    ramp.interpolation = interpolation
    tf = transfer_function_from_ramp(ramp, extinction=2.0)
    s = np.linspace(0.0, 1.0, 2001)
    s = s[np.abs(s[:, None] - np.array([0.1, 0.45, 0.8])[None, :]).min(axis=1) > 1e-3]
    blender = np.array([ramp.evaluate(float(x)) for x in s])
    ours = tf.classify(s)
    assert np.abs(ours - blender).max() < tolerance
    np.testing.assert_allclose(tf.extinction_at(s), 2.0 * blender[:, 3], atol=2 * tolerance)


FIRE_RAMP = ([0.0, 0.2, 0.34, 0.36, 0.38, 0.5, 0.6, 0.62, 0.64, 0.8, 1.0],  # tools/demo.py
             [(0.0, 0.0, 0.0, 0.0), (0.02, 0.02, 0.03, 0.03), (0.3, 0.02, 0.0, 0.05),
              (1.0, 0.25, 0.02, 0.9), (0.3, 0.02, 0.0, 0.05), (0.5, 0.05, 0.01, 0.1),
              (1.0, 0.4, 0.05, 0.2), (1.0, 0.8, 0.2, 1.0), (1.0, 0.5, 0.05, 0.25),
              (1.0, 0.85, 0.4, 0.6), (1.0, 1.0, 0.9, 1.0)])
HUES = ("NEAR", "FAR", "CW", "CCW")


def _ramp_with(positions, rgba, mode="RGB", hue="NEAR", interpolation="LINEAR"):
    from preintegrated_volumes.blender.ramp import set_ramp_stops
    ramp = _ramp()
    set_ramp_stops(ramp, positions, rgba, interpolation)
    ramp.color_mode = mode
    ramp.hue_interpolation = hue
    return ramp


def _stops(ramp):
    elements = sorted(ramp.elements, key=lambda e: e.position)
    return [e.position for e in elements], [tuple(e.color) for e in elements]


def _evaluate(ramp, s):
    return np.array([ramp.evaluate(float(x)) for x in s])


def _test_ramps():
    rng = np.random.default_rng(3)
    tied = np.sort(rng.random(6))
    tied[3] = tied[2]
    hdr = rng.random((5, 4))
    hdr[1, :3] *= 3.0  # scene-linear colours above 1
    grey = rng.random((4, 4))
    grey[2, :3] = 0.4  # no hue
    return {"three": None, "fire": FIRE_RAMP, "tied": (tied, rng.random((6, 4))),
            "hdr": (np.sort(rng.random(5)), hdr), "grey": (np.sort(rng.random(4)), grey)}


@pytest.mark.parametrize("mode", ["HSV", "HSL"])
@pytest.mark.parametrize("hue", HUES)
def test_core_hue_blending_is_blenders(addon, mode, hue):
    """core.transfer reimplements Blender's HSV/HSL ColorRamp blending: it matches
    ramp.evaluate to 1e-6 (relative above 1) for every hue interpolation and every
    interpolation setting (which Blender ignores in these colour modes)."""
    from preintegrated_volumes.core.colorramp import blender_ramp_evaluate
    s = np.linspace(0.0, 1.0, 2049)
    for name, stops in _test_ramps().items():
        ramp = _ramp() if stops is None else _ramp_with(*stops)
        ramp.color_mode = mode
        ramp.hue_interpolation = hue
        positions, colours = _stops(ramp)
        for interpolation in ("LINEAR", "EASE", "CONSTANT", "B_SPLINE", "CARDINAL"):
            ramp.interpolation = interpolation
            blender = _evaluate(ramp, s)
            ours = blender_ramp_evaluate(positions, colours, interpolation, s, mode, hue)
            err = np.abs(ours - blender) / np.maximum(1.0, np.abs(blender))
            assert err.max() <= 1e-6, (name, interpolation, err.max())


@pytest.mark.parametrize("mode, hue", [("HSV", h) for h in HUES] + [("HSL", h) for h in HUES])
@pytest.mark.parametrize("name", ["three", "fire"])
def test_hsv_and_hsl_ramps_are_few_knots_within_tolerance(addon, mode, hue, name):
    """The TF of an HSV/HSL ramp is within its stated tolerance of ramp.evaluate at 4097
    points: colour 1e-3 (ramp units), alpha 1e-3 / max(1, extinction * 1 unit)."""
    from preintegrated_volumes.blender.ramp import transfer_function_from_ramp
    ramp = _ramp() if name == "three" else _ramp_with(*FIRE_RAMP)
    ramp.color_mode = mode
    ramp.hue_interpolation = hue
    extinction = 6.0
    tf = transfer_function_from_ramp(ramp, extinction=extinction)
    assert tf.color_mode == mode  # the conversion, not the dense fallback
    s = np.linspace(0.0, 1.0, 4097)
    err = np.abs(tf.classify(s) - _evaluate(ramp, s)).max(axis=0)
    assert np.all(err[:3] <= 1e-3 + 1e-5), err  # + Blender's float32
    assert err[3] <= 1e-3 / extinction + 1e-5
    assert tf.sampling_error <= 1e-3
    intervals = len(ramp.elements) - 1
    # NEAR/CW keep the fire ramp in its reds; FAR/CCW turn round the hue circle per interval
    limit = 16 if hue in ("NEAR", "CW") else 32
    assert tf.knots.size < limit * intervals


@pytest.mark.parametrize("mode", ["HSV", "HSL"])
def test_constant_hsv_ramp_blends_like_blender_and_ties_keep_their_jump(addon, mode):
    """Blender ignores CONSTANT in HSV/HSL mode (it blends); stops at one position still
    make a jump, kept as two knots."""
    from preintegrated_volumes.blender.ramp import transfer_function_from_ramp
    ramp = _ramp_with([0.2, 0.5, 0.5, 0.9], [(1, 0, 0, 0.2), (0, 1, 0, 0.9), (0, 0, 1, 0.1),
                                              (1, 1, 0, 0.5)], mode, "NEAR", "CONSTANT")
    tf = transfer_function_from_ramp(ramp, extinction=3.0)
    s = np.linspace(0.0, 1.0, 4097)
    assert np.abs(tf.classify(s) - _evaluate(ramp, s)).max() <= 1e-3 + 1e-5
    jumps = tf.knots[np.nonzero(np.diff(tf.knots) == 0.0)[0]]
    np.testing.assert_array_equal(jumps, [np.float32(0.5)])
    below = np.float32(0.5) - np.float32(1e-7)
    np.testing.assert_allclose(tf.classify([below, 0.5]), _evaluate(ramp, [below, 0.5]),
                               atol=1e-5)
    assert abs(ramp.evaluate(float(below))[1] - ramp.evaluate(0.5)[1]) > 0.5  # a real jump


def test_blender_stays_the_authority_for_hue_ramps(addon, monkeypatch, capfd):
    """A conversion that disagrees with ramp.evaluate (a Blender whose HSV blending changed)
    is replaced by dense sampling, with a message."""
    from preintegrated_volumes.blender import ramp as ramp_module
    from preintegrated_volumes.core.transfer import TransferFunction
    ramp = _ramp_with(*FIRE_RAMP, mode="HSV")
    real = TransferFunction.from_ramp

    def wrong(*args, **kwargs):  # pretend Blender blends some other way
        kwargs["hue_interpolation"] = "FAR"
        return real(*args, **kwargs)

    monkeypatch.setattr(TransferFunction, "from_ramp", staticmethod(wrong))
    tf = ramp_module.transfer_function_from_ramp(ramp)
    assert tf.knots.size == ramp_module.EVALUATE_SAMPLES and tf.interpolation == "KNOTS"
    assert "sampling it at 1025 points" in capfd.readouterr().out


def test_hsv_fire_table_matches_the_densely_sampled_one(addon):
    """The exact table of the few-knot HSV fire ramp is within the bound its TF difference
    gives of the table of the former 1025-sample conversion (128^2): with ec, ea the max
    colour / alpha difference of the two TFs (at the union of their knots, where the
    difference of two piecewise-linear functions peaks), |dalpha| <= d*ext*ea and
    |dC| <= ec + max(c)*d*ext*ea for a segment of length d."""
    from preintegrated_volumes.blender.ramp import (sampled_transfer_function,
                                                    transfer_function_from_ramp)
    from preintegrated_volumes.core.preintegration import build_table
    ramp = _ramp_with(*FIRE_RAMP, mode="HSV")
    extinction, d = 6.0, 0.05
    tf = transfer_function_from_ramp(ramp, extinction=extinction)
    dense = sampled_transfer_function(ramp, extinction=extinction)
    assert tf.knots.size < dense.knots.size / 10
    x = np.union1d(tf.knots, dense.knots)
    diff = np.abs(tf.classify(x) - dense.classify(x)).max(axis=0)
    ec, ea = diff[:3].max(), diff[3]
    few = build_table(tf, d, 128, "exact")
    many = build_table(dense, d, 128, "exact")
    cmax = max(tf.knot_rgba[:, :3].max(), dense.knot_rgba[:, :3].max())
    alpha_bound = d * extinction * ea
    assert np.abs(few[..., 3] - many[..., 3]).max() <= alpha_bound + 1e-6
    assert np.abs(few[..., :3] - many[..., :3]).max() <= ec + cmax * alpha_bound + 1e-6


def test_api_set_ramp_validates_before_changing_anything(addon):
    from preintegrated_volumes import api
    obj = api.add_volume(np.zeros((4, 4, 4), np.float32))
    api.set_ramp(obj, [0.0, 1.0], [(1, 0, 0, 0.5), (0, 0, 1, 1)], extinction=3.0)
    before = [(e.position, tuple(e.color)) for e in
              obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp.elements]
    with pytest.raises(ValueError, match="alpha|negative"):
        api.set_ramp(obj, [0.0, 1.0], [(1, 0, 0, -0.5), (0, 0, 1, 1)], extinction=5.0)
    after = [(e.position, tuple(e.color)) for e in
             obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp.elements]
    assert before == after and obj.data.piv.extinction == 3.0


def test_api_add_volume_rejects_bad_arrays_without_side_effects(addon):
    from preintegrated_volumes import api
    objects, volumes = len(bpy.data.objects), len(bpy.data.volumes)
    for bad, message in ((np.zeros((4, 4)), "3D"), (np.full((2, 2, 2), np.nan), "NaN"),
                         (np.zeros((0, 2, 2)), "non-empty")):
        with pytest.raises(ValueError, match=message):
            api.add_volume(bad)
    with pytest.raises(ValueError, match="value_range"):
        api.add_volume(np.zeros((2, 2, 2)), value_range=(1.0, 1.0))
    assert (len(bpy.data.objects), len(bpy.data.volumes)) == (objects, volumes)


def test_add_volume_box_is_centred_with_voxel_centres_as_documented(addon):
    """Voxel (i, j, k) sits at ((i+0.5)·vs - n·vs/2, ...): the VDB written by api.add_volume
    reads back as the same array on the same box."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.volume_source import load_object_data
    data = np.random.default_rng(1).random((5, 4, 3)).astype(np.float32)
    data[0, 0, 0] = 0.0  # VDB does not store background voxels: the box must still hold
    obj = api.add_volume(data, voxel_size=0.5, value_range=(0.0, 2.0))
    loaded = load_object_data(obj)
    np.testing.assert_allclose(loaded.scalar, data / 2.0, atol=1e-7)
    np.testing.assert_allclose(loaded.box_min, (-1.25, -1.0, -0.75))
    np.testing.assert_allclose(loaded.box_size, (2.5, 2.0, 1.5))

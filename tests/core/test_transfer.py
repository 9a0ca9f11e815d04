# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for core.transfer: ColorRamp -> piecewise-linear transfer function (bpy-free)."""

import numpy as np
import pytest

from preintegrated_volumes.core.colorramp import (INTERPOLATIONS, MAX_KNOT_INTERVALS,
                                                  alpha_tolerance, blender_ramp_evaluate)
from preintegrated_volumes.core.piecewise_fit import fit_piecewise_linear
from preintegrated_volumes.core.transfer import COLOUR_MODELS, TransferFunction

SIX_POS = [0.09375, 0.25, 0.40625, 0.5, 0.78125, 0.90625]
SIX_RGBA = [[0.9, 0.1, 0.0, 0.05], [1.0, 0.6, 0.2, 0.8], [0.2, 0.9, 0.3, 0.3],
            [0.0, 0.3, 1.0, 1.0], [0.7, 0.7, 0.7, 0.0], [0.1, 0.0, 0.4, 0.6]]
TIE_POS = [0.25, 0.5, 0.5, 0.75]
TIE_RGBA = [[1.0, 0.0, 0.0, 0.2], [0.0, 1.0, 0.0, 0.9], [0.0, 0.0, 1.0, 0.1],
            [1.0, 1.0, 0.0, 0.5]]
S16 = np.arange(17) / 16.0

# ColorRamp.evaluate() of Blender 5.2 (bpy) at s = k/16, k = 0..16, RGB colour mode.
BLENDER_SIX = {
    "LINEAR": [
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.920000, 0.200000, 0.040000, 0.200000),
        (0.960000, 0.400000, 0.120000, 0.500000),
        (1.000000, 0.600000, 0.200000, 0.800000),
        (0.680000, 0.720000, 0.240000, 0.600000),
        (0.360000, 0.840000, 0.280000, 0.400000),
        (0.133333, 0.700000, 0.533333, 0.533333),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.155556, 0.388889, 0.933333, 0.777778),
        (0.311111, 0.477778, 0.866667, 0.555556),
        (0.466667, 0.566667, 0.800000, 0.333333),
        (0.622222, 0.655556, 0.733333, 0.111111),
        (0.550000, 0.525000, 0.625000, 0.150000),
        (0.250000, 0.175000, 0.475000, 0.450000),
        (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000),
    ],
    "CONSTANT": [
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.900000, 0.100000, 0.000000, 0.050000),
        (1.000000, 0.600000, 0.200000, 0.800000),
        (1.000000, 0.600000, 0.200000, 0.800000),
        (1.000000, 0.600000, 0.200000, 0.800000),
        (0.200000, 0.900000, 0.300000, 0.300000),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.700000, 0.700000, 0.700000, 0.000000),
        (0.700000, 0.700000, 0.700000, 0.000000),
        (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000),
    ],
    "EASE": [
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.910400, 0.152000, 0.020800, 0.128000),
        (0.964800, 0.424000, 0.129600, 0.536000),
        (1.000000, 0.600000, 0.200000, 0.800000),
        (0.718400, 0.705600, 0.235200, 0.624000),
        (0.283200, 0.868800, 0.289600, 0.352000),
        (0.148148, 0.744444, 0.481481, 0.481481),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.088340, 0.350480, 0.962140, 0.873800),
        (0.291907, 0.466804, 0.874897, 0.582990),
        (0.518519, 0.596296, 0.777778, 0.259259),
        (0.675995, 0.686283, 0.710288, 0.034294),
        (0.606250, 0.590625, 0.653125, 0.093750),
        (0.193750, 0.109375, 0.446875, 0.506250),
        (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000),
    ],
    "CARDINAL": [
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.889481, 0.047407, 0.000000, 0.000000),
        (0.935392, 0.179264, 0.032160, 0.190480),
        (1.000000, 0.376288, 0.112560, 0.561560),
        (1.000000, 0.600000, 0.200000, 0.800000),
        (0.714992, 0.807840, 0.211344, 0.635928),
        (0.358176, 0.914240, 0.223712, 0.339504),
        (0.016667, 0.723407, 0.544593, 0.518296),
        (0.000000, 0.300000, 1.000000, 1.000000),
        (0.133336, 0.339572, 1.000000, 0.856074),
        (0.332812, 0.470700, 0.960604, 0.584938),
        (0.534296, 0.617333, 0.861926, 0.285556),
        (0.673657, 0.703424, 0.750804, 0.056889),
        (0.636203, 0.583969, 0.603203, 0.033844),
        (0.256984, 0.169281, 0.456859, 0.433031),
        (0.036889, 0.000000, 0.368445, 0.663111),
        (0.100000, 0.000000, 0.400000, 0.600000),
    ],
    "B_SPLINE": [
        (0.900000, 0.100000, 0.000000, 0.050000),
        (0.904938, 0.124691, 0.009877, 0.087037),
        (0.927333, 0.242400, 0.056933, 0.262333),
        (0.928667, 0.398133, 0.118533, 0.463000),
        (0.850000, 0.566667, 0.183333, 0.591667),
        (0.654000, 0.703200, 0.242800, 0.567800),
        (0.410000, 0.762933, 0.331067, 0.500733),
        (0.168519, 0.661728, 0.556790, 0.582099),
        (0.150000, 0.466667, 0.833333, 0.716667),
        (0.223754, 0.465295, 0.854915, 0.647394),
        (0.317810, 0.490261, 0.838089, 0.530384),
        (0.408025, 0.518519, 0.793827, 0.401852),
        (0.470256, 0.527023, 0.733105, 0.298011),
        (0.460156, 0.449479, 0.625781, 0.260938),
        (0.288802, 0.221354, 0.496094, 0.411979),
        (0.129630, 0.034568, 0.414815, 0.570370),
        (0.100000, 0.000000, 0.400000, 0.600000),
    ],
}
BLENDER_TIE = {
    "LINEAR": [
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (0.750000, 0.250000, 0.000000, 0.375000),
        (0.500000, 0.500000, 0.000000, 0.550000),
        (0.250000, 0.750000, 0.000000, 0.725000),
        (0.000000, 0.000000, 1.000000, 0.100000),
        (0.250000, 0.250000, 0.750000, 0.200000),
        (0.500000, 0.500000, 0.500000, 0.300000),
        (0.750000, 0.750000, 0.250000, 0.400000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
    ],
    "CONSTANT": [
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (0.000000, 0.000000, 1.000000, 0.100000),
        (0.000000, 0.000000, 1.000000, 0.100000),
        (0.000000, 0.000000, 1.000000, 0.100000),
        (0.000000, 0.000000, 1.000000, 0.100000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.500000),
    ],
    "CARDINAL": [
        (1.000000, 0.000000, 0.000000, 0.200000),
        (1.000000, 0.000000, 0.000000, 0.176703),
        (1.000000, 0.000000, 0.000000, 0.137875),
        (1.000000, 0.000000, 0.000000, 0.130109),
        (1.000000, 0.000000, 0.000000, 0.200000),
        (0.777188, 0.256094, 0.000000, 0.382594),
        (0.500000, 0.588750, 0.000000, 0.621000),
        (0.222812, 0.877031, 0.000000, 0.823906),
        (0.000000, 0.000000, 1.000000, 0.100000),
        (0.222812, 0.122969, 0.877031, 0.109250),
        (0.500000, 0.411250, 0.588750, 0.229000),
        (0.777188, 0.743906, 0.256094, 0.384250),
        (1.000000, 1.000000, 0.000000, 0.500000),
        (1.000000, 1.000000, 0.000000, 0.539937),
        (1.000000, 1.000000, 0.000000, 0.535500),
        (1.000000, 1.000000, 0.000000, 0.513313),
        (1.000000, 1.000000, 0.000000, 0.500000),
    ],
}


# ------------------------------------------------------------------ Blender's ColorRamp math

@pytest.mark.parametrize("interp", INTERPOLATIONS)
def test_blender_math_matches_recorded_colorramp(interp):
    # Recorded from bpy; Blender computes in float32, so 2e-6 covers its rounding.
    ref = np.array(BLENDER_SIX[interp])
    got = blender_ramp_evaluate(SIX_POS, SIX_RGBA, interp, S16)
    np.testing.assert_allclose(got, ref, atol=2e-6)


@pytest.mark.parametrize("interp", sorted(BLENDER_TIE))
def test_blender_math_with_tied_stops(interp):
    got = blender_ramp_evaluate(TIE_POS, TIE_RGBA, interp, S16)
    np.testing.assert_allclose(got, np.array(BLENDER_TIE[interp]), atol=2e-6)


@pytest.mark.parametrize("interp", INTERPOLATIONS)
def test_tf_classify_within_stated_sampling_error(interp):
    tf = TransferFunction.from_ramp(SIX_POS, SIX_RGBA, interp)
    assert tf.sampling_error <= 2e-4
    if interp in ("LINEAR", "CONSTANT"):
        assert tf.sampling_error == 0.0
    # against the recorded Blender values: sampling error + Blender's float32 rounding
    np.testing.assert_allclose(tf.classify(S16), np.array(BLENDER_SIX[interp]),
                               atol=tf.sampling_error + 2e-6)
    # and densely against the exact curve
    s = np.linspace(0.0, 1.0, 20001)
    err = np.abs(tf.classify(s) - tf.evaluate_ramp(s)).max()
    assert err <= tf.sampling_error + 1e-12
    if interp in ("LINEAR", "CONSTANT"):
        assert err <= 1e-15  # exact up to the rounding of two interpolation formulas


@pytest.mark.parametrize("interp", ["EASE", "CARDINAL", "B_SPLINE"])
@pytest.mark.parametrize("tol", [1e-3, 1e-5])
def test_curve_tolerance_is_honoured(interp, tol):
    rng = np.random.default_rng(11)
    pos = np.sort(rng.random(7))
    rgba = rng.random((7, 4))
    tf = TransferFunction.from_ramp(pos, rgba, interp, curve_tolerance=tol,
                                    max_intervals=None)   # no knot budget
    s = np.linspace(0.0, 1.0, 50001)
    err = np.abs(tf.classify(s) - blender_ramp_evaluate(pos, rgba, interp, s)).max()
    assert err <= tol * 1.001
    assert tf.knots.size < 20000
    budgeted = TransferFunction.from_ramp(pos, rgba, interp, curve_tolerance=tol)
    assert budgeted.knots.size - 1 <= MAX_KNOT_INTERVALS
    assert budgeted.knot_limited == (tf.knots.size - 1 > MAX_KNOT_INTERVALS)
    err = np.abs(budgeted.classify(s) - blender_ramp_evaluate(pos, rgba, interp, s)).max()
    assert err <= budgeted.sampling_error * 1.001 + 1e-12   # what it states


def test_linear_ramp_knots_are_exactly_the_stops():
    tf = TransferFunction.from_ramp([0.2, 0.6], [[1, 0, 0, 0.1], [0, 0, 1, 0.9]])
    np.testing.assert_array_equal(tf.knots, [0.0, 0.2, 0.6, 1.0])
    np.testing.assert_array_equal(tf.knot_rgba[0], tf.knot_rgba[1])   # constant before
    np.testing.assert_array_equal(tf.knot_rgba[-1], tf.knot_rgba[-2])  # constant after
    assert tf.knots[0] == 0.0 and tf.knots[-1] == 1.0


def test_constant_ramp_steps_are_right_continuous_like_blender():
    tf = TransferFunction.from_ramp([0.25, 0.5, 0.75], [[1, 0, 0, 0.1], [0, 1, 0, 0.5],
                                                        [0, 0, 1, 0.9]], "CONSTANT")
    s = np.array([0.0, 0.25, 0.4999, 0.5, 0.7499, 0.75, 1.0])
    expect_alpha = [0.1, 0.1, 0.1, 0.5, 0.5, 0.9, 0.9]
    np.testing.assert_array_equal(tf.classify(s)[:, 3], expect_alpha)
    # jumps are duplicate knots: left value then right value
    j = np.nonzero(np.diff(tf.knots) == 0.0)[0]
    np.testing.assert_array_equal(tf.knots[j], [0.5, 0.75])


def test_single_stop_is_constant():
    for interp in INTERPOLATIONS:
        tf = TransferFunction.from_ramp([0.3], [[0.2, 0.4, 0.6, 0.8]], interp)
        np.testing.assert_allclose(tf.classify(np.linspace(0, 1, 11)),
                                   np.tile([0.2, 0.4, 0.6, 0.8], (11, 1)))


def test_tied_stops_make_a_jump():
    tf = TransferFunction.from_ramp(TIE_POS, TIE_RGBA)
    assert np.sum(np.diff(tf.knots) == 0.0) == 1
    np.testing.assert_allclose(tf.classify([0.4999999, 0.5])[:, 3], [0.9, 0.1], atol=1e-5)


# ------------------------------------------------------------------ quantities

def test_extinction_emission_classify_shapes_and_values():
    rgba = [[1.0, 0.5, 0.0, 0.2], [0.0, 0.5, 1.0, 1.0]]
    tf = TransferFunction.from_ramp([0.0, 1.0], rgba, extinction=4.0)
    s = np.linspace(0, 1, 12).reshape(3, 4)
    assert tf.extinction_at(s).shape == (3, 4)
    assert tf.emission_at(s).shape == (3, 4, 3)
    assert tf.classify(s).shape == (3, 4, 4)
    assert np.shape(tf.extinction_at(0.5)) == ()
    a = 0.2 + 0.8 * s
    np.testing.assert_allclose(tf.extinction_at(s), 4.0 * a)
    c = np.stack([1 - s, np.full_like(s, 0.5), s], axis=-1)
    np.testing.assert_allclose(tf.emission_at(s), (4.0 * a)[..., None] * c)
    assoc = tf.with_colour_model("associated")
    np.testing.assert_allclose(assoc.emission_at(s), 4.0 * c)
    np.testing.assert_allclose(assoc.classify(s), tf.classify(s))
    assert tf.extinction == 4.0 and tf.colour_model == "tau_c"
    assert assoc.colour_model == "associated"


def test_scalar_outside_unit_range_is_clamped():
    tf = TransferFunction.from_ramp([0.0, 1.0], [[0, 0, 0, 0], [1, 1, 1, 1]])
    np.testing.assert_allclose(tf.extinction_at([-1.0, 2.0]), [0.0, 1.0])


def test_colour_models_agree_for_piecewise_constant_colour():
    # associated RGB = alpha * colour is linear wherever the colour is constant per piece
    rng = np.random.default_rng(5)
    alpha = rng.random(6)
    colour = rng.random((6, 3))
    pos = np.sort(rng.random(6))
    tau_c = TransferFunction.from_ramp(pos, np.column_stack([colour, alpha]), "CONSTANT", 3.0)
    assoc = TransferFunction.from_ramp(pos, np.column_stack([colour * alpha[:, None], alpha]),
                                       "CONSTANT", 3.0, "associated")
    s = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(tau_c.emission_at(s), assoc.emission_at(s), atol=1e-15)
    np.testing.assert_allclose(tau_c.extinction_at(s), assoc.extinction_at(s), atol=0)


def test_arrays_are_read_only():
    tf = TransferFunction.from_ramp([0.0, 1.0], [[0, 0, 0, 0], [1, 1, 1, 1]])
    with pytest.raises(ValueError):
        tf.knots[0] = 0.5
    with pytest.raises(ValueError):
        tf.knot_rgba[0, 0] = 0.5


# ------------------------------------------------------------------ identity

def test_digest_is_stable_and_content_based():
    args = ([0.0, 0.5, 1.0], [[1, 0, 0, 0], [0, 1, 0, 0.5], [0, 0, 1, 1]], "LINEAR", 2.0)
    tf = TransferFunction.from_ramp(*args)
    # A literal: the digest is stored in EXR files and caches, it must not drift (v2 added
    # the side a jump's point value takes).
    assert tf.digest() == "09f9d76fa1c43e944a4c05190e840f005f2ecb9236b24a821305ff4c7d746a7b"
    assert TransferFunction.from_ramp(*args).digest() == tf.digest()
    assert tf == TransferFunction.from_ramp(*args) and hash(tf) == hash(tf.with_extinction(2.0))
    assert tf.with_extinction(2.5).digest() != tf.digest()
    assert tf.with_colour_model("associated").digest() != tf.digest()
    other = TransferFunction.from_ramp([0.0, 0.5, 1.0], [[1, 0, 0, 0], [0, 1, 0, 0.51],
                                                         [0, 0, 1, 1]], "LINEAR", 2.0)
    assert other.digest() != tf.digest()


def test_equal_digests_mean_equal_tables_at_a_jump():
    """A CONSTANT ramp (0.3: A, 0.6: B) and a LINEAR one with both stops at 0.6 have the same
    knots, but at s = 0.6 one takes B and the other A: their tables differ on that diagonal
    entry, so their digests must differ too."""
    from preintegrated_volumes.core.preintegration import build_table
    a, b = (1, 0, 0, 1), (0, 0, 1, 0.5)
    constant = TransferFunction.from_ramp([0.3, 0.6], [a, b], "CONSTANT", 2.0)
    linear = TransferFunction.from_ramp([0.6, 0.6], [a, b], "LINEAR", 2.0)
    assert np.array_equal(constant.knots, linear.knots)
    assert not np.array_equal(build_table(constant, 0.1, 6), build_table(linear, 0.1, 6))
    assert constant.digest() != linear.digest() and constant != linear
    assert constant.changed_range(linear) is not None


def test_changed_range_brackets_an_edit():
    pos = [0.1, 0.3, 0.5, 0.7, 0.9]
    rgba = np.random.default_rng(2).random((5, 4))
    a = TransferFunction.from_ramp(pos, rgba)
    edited = rgba.copy()
    edited[2] = [0.5, 0.5, 0.5, 0.5]
    b = TransferFunction.from_ramp(pos, edited)
    assert a.changed_range(a) is None
    lo, hi = a.changed_range(b)
    assert (lo, hi) == (0.3, 0.7)
    s = np.linspace(0, 1, 2001)
    outside = (s <= lo) | (s >= hi)
    np.testing.assert_array_equal(a.classify(s[outside]), b.classify(s[outside]))
    moved = TransferFunction.from_ramp([0.1, 0.3, 0.55, 0.7, 0.9], rgba)
    assert a.changed_range(moved) == (0.3, 0.7)
    assert a.changed_range(a.with_extinction(3.0)) == (0.0, 1.0)


def test_from_knots_round_trip():
    tf = TransferFunction.from_ramp(SIX_POS, SIX_RGBA, "CARDINAL")
    again = TransferFunction.from_knots(tf.knots, tf.knot_rgba, tf.extinction, tf.colour_model)
    assert again.digest() == tf.digest()


# ------------------------------------------------------------------ validation

RGBA2 = [[0, 0, 0, 0], [1, 1, 1, 1]]


@pytest.mark.parametrize("positions, rgba, kwargs, message", [
    ([0.0, np.nan], RGBA2, {}, "NaN"),
    ([0.0, 1.0], [[0, 0, 0, 0], [1, np.inf, 1, 1]], {}, "NaN or inf"),
    ([0.0, 1.0], [[0, 0, 0, -0.1], [1, 1, 1, 1]], {}, "alpha"),
    ([0.0, 1.0], [[0, -1e-9, 0, 0], [1, 1, 1, 1]], {}, "colour"),
    ([-0.1, 1.0], RGBA2, {}, r"\[0, 1\]"),
    ([0.0, 1.5], RGBA2, {}, r"\[0, 1\]"),
    ([0.6, 0.4], RGBA2, {}, "sorted"),
    ([], np.zeros((0, 4)), {}, "at least one stop"),
    ([0.0, 1.0], [[0, 0, 0], [1, 1, 1]], {}, "shape"),
    ([0.0, 1.0], RGBA2, {"interpolation": "BEZIER"}, "interpolation"),
    ([0.0, 1.0], RGBA2, {"colour_model": "emissive"}, "colour model"),
    ([0.0, 1.0], RGBA2, {"extinction": -1.0}, "extinction"),
    ([0.0, 1.0], RGBA2, {"extinction": float("nan")}, "extinction"),
    ([0.0, 1.0], RGBA2, {"extinction": float("inf")}, "extinction"),
    ([0.0, 1.0], RGBA2, {"interpolation": "EASE", "curve_tolerance": 0.0}, "tolerance"),
])
def test_from_ramp_rejects_bad_input(positions, rgba, kwargs, message):
    with pytest.raises(ValueError, match=message):
        TransferFunction.from_ramp(positions, rgba, **kwargs)


def test_from_knots_rejects_bad_input():
    with pytest.raises(ValueError, match="start at 0.0"):
        TransferFunction.from_knots([0.1, 1.0], RGBA2)
    with pytest.raises(ValueError, match="sorted"):
        TransferFunction.from_knots([0.0, 0.7, 0.5, 1.0], np.ones((4, 4)))
    with pytest.raises(ValueError, match="two entries"):
        TransferFunction.from_knots([0.0], np.ones((1, 4)))
    with pytest.raises(ValueError, match="colour model"):
        TransferFunction.from_knots([0.0, 1.0], RGBA2, colour_model="x")


def test_interpolation_name_is_case_insensitive_and_models_listed():
    tf = TransferFunction.from_ramp([0.0, 1.0], RGBA2, "b_spline")
    assert tf.interpolation == "B_SPLINE"
    assert COLOUR_MODELS == ("tau_c", "associated")


def test_zero_extinction_is_zero():
    tf = TransferFunction.from_ramp([0.0, 1.0], RGBA2, extinction=0.0)
    assert tf.is_zero
    assert not np.any(tf.extinction_at(np.linspace(0, 1, 5)))


# ------------------------------------------------------------------ HSV/HSL colour modes

# ColorRamp.evaluate() of Blender 5.2 (bpy) at s = k/16 for the SIX ramp in the non-RGB colour
# modes (Blender blends hue/saturation/value or lightness linearly there, whatever the
# interpolation setting says).
BLENDER_SIX_HUE = {
    ("HSV", "NEAR"): [
        (0.900000, 0.100000, 0.000000, 0.050000), (0.900000, 0.100000, 0.000000, 0.050000),
        (0.920000, 0.203627, 0.036800, 0.200000), (0.960000, 0.406187, 0.115200, 0.500000),
        (1.000000, 0.600000, 0.200000, 0.800000), (0.840655, 0.960000, 0.200533, 0.600000),
        (0.334004, 0.920000, 0.200355, 0.400000), (0.138272, 0.933333, 0.664527, 0.533333),
        (0.000000, 0.300000, 1.000000, 1.000000), (0.360658, 0.207407, 0.933333, 0.777778),
        (0.732922, 0.385185, 0.866667, 0.555556), (0.800000, 0.533333, 0.737778, 0.333333),
        (0.733333, 0.651852, 0.672675, 0.111111), (0.625000, 0.468750, 0.537109, 0.150000),
        (0.363672, 0.118750, 0.475000, 0.450000), (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000)],
    ("HSV", "FAR"): [
        (0.900000, 0.100000, 0.000000, 0.050000), (0.900000, 0.100000, 0.000000, 0.050000),
        (0.910187, 0.036800, 0.920000, 0.200000), (0.115200, 0.960000, 0.744107, 0.500000),
        (1.000000, 0.600000, 0.200000, 0.800000), (0.775558, 0.200533, 0.960000, 0.600000),
        (0.200355, 0.909719, 0.920000, 0.400000), (0.933333, 0.664527, 0.138272, 0.533333),
        (0.000000, 0.300000, 1.000000, 1.000000), (0.207407, 0.933333, 0.844609, 0.777778),
        (0.385185, 0.866667, 0.411934, 0.555556), (0.737778, 0.800000, 0.533333, 0.333333),
        (0.733333, 0.685350, 0.651852, 0.111111), (0.615234, 0.625000, 0.468750, 0.150000),
        (0.118750, 0.408203, 0.475000, 0.450000), (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000)],
    ("HSL", "CW"): [
        (0.900000, 0.100000, 0.000000, 0.050000), (0.900000, 0.100000, 0.000000, 0.050000),
        (0.960000, 0.181333, 0.000000, 0.200000), (1.000000, 0.396889, 0.080000, 0.500000),
        (1.000000, 0.600000, 0.200000, 0.800000), (0.842400, 0.962667, 0.197333, 0.600000),
        (0.332597, 0.921778, 0.198222, 0.400000), (0.135802, 0.930864, 0.662058, 0.533333),
        (0.000000, 0.300000, 1.000000, 1.000000), (0.339726, 0.190123, 0.898765, 0.777778),
        (0.690398, 0.360494, 0.817284, 0.555556), (0.755556, 0.511111, 0.698519, 0.333333),
        (0.713580, 0.641975, 0.660274, 0.111111), (0.667969, 0.681250, 0.468750, 0.150000),
        (0.081250, 0.477344, 0.568750, 0.450000), (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000)],
    ("HSL", "CCW"): [
        (0.900000, 0.100000, 0.000000, 0.050000), (0.900000, 0.100000, 0.000000, 0.050000),
        (0.949334, 0.000000, 0.960000, 0.200000), (0.080000, 1.000000, 0.764889, 0.500000),
        (1.000000, 0.600000, 0.200000, 0.800000), (0.776800, 0.197333, 0.962667, 0.600000),
        (0.198222, 0.911441, 0.921778, 0.400000), (0.930864, 0.662058, 0.135802, 0.533333),
        (0.000000, 0.300000, 1.000000, 1.000000), (0.190123, 0.898765, 0.812154, 0.777778),
        (0.360494, 0.817284, 0.385871, 0.555556), (0.698519, 0.755556, 0.511111, 0.333333),
        (0.713580, 0.671413, 0.641975, 0.111111), (0.681250, 0.468750, 0.561719, 0.150000),
        (0.416406, 0.081250, 0.568750, 0.450000), (0.100000, 0.000000, 0.400000, 0.600000),
        (0.100000, 0.000000, 0.400000, 0.600000)],
}
# tools/demo.py FIRE_RAMP
FIRE_POS = [0.0, 0.2, 0.34, 0.36, 0.38, 0.5, 0.6, 0.62, 0.64, 0.8, 1.0]
FIRE_RGBA = [(0.0, 0.0, 0.0, 0.0), (0.02, 0.02, 0.03, 0.03), (0.3, 0.02, 0.0, 0.05),
             (1.0, 0.25, 0.02, 0.9), (0.3, 0.02, 0.0, 0.05), (0.5, 0.05, 0.01, 0.1),
             (1.0, 0.4, 0.05, 0.2), (1.0, 0.8, 0.2, 1.0), (1.0, 0.5, 0.05, 0.25),
             (1.0, 0.85, 0.4, 0.6), (1.0, 1.0, 0.9, 1.0)]
HUES = ("NEAR", "FAR", "CW", "CCW")


@pytest.mark.parametrize("mode, hue", sorted(BLENDER_SIX_HUE))
@pytest.mark.parametrize("interp", ["LINEAR", "CONSTANT", "EASE"])
def test_hue_blend_matches_recorded_colorramp(mode, hue, interp):
    got = blender_ramp_evaluate(SIX_POS, SIX_RGBA, interp, S16, mode, hue)
    np.testing.assert_allclose(got, np.array(BLENDER_SIX_HUE[mode, hue]), atol=2e-6)


def _dense_with_kinks(tf):
    # every knot (kinks and stops included) and points either side of it
    s = np.concatenate([np.linspace(0.0, 1.0, 4097), tf.knots, tf.knots - 1e-7,
                        tf.knots + 1e-7])
    return np.clip(s, 0.0, 1.0)


@pytest.mark.parametrize("mode", ["HSV", "HSL"])
@pytest.mark.parametrize("hue", HUES)
@pytest.mark.parametrize("ramp_name, tol", [("six", None), ("fire", None), ("six", 1e-4),
                                            ("random", None)])
def test_hue_ramp_within_its_tolerance_of_blender(mode, hue, ramp_name, tol):
    """Colour within curve_tolerance (1e-3 by default), alpha within
    curve_tolerance / max(1, extinction): the piecewise-linear TF against Blender's curve."""
    if ramp_name == "six":
        pos, rgba = SIX_POS, SIX_RGBA
    elif ramp_name == "fire":
        pos, rgba = FIRE_POS, FIRE_RGBA
    else:
        rng = np.random.default_rng(7)
        pos, rgba = np.sort(rng.random(9)), rng.random((9, 4))
        pos[4] = pos[3]  # a tie
        rgba[2, :3] *= 2.5  # HDR colour
    extinction = 6.0
    tf = TransferFunction.from_ramp(pos, rgba, "LINEAR", extinction, color_mode=mode,
                                    hue_interpolation=hue, curve_tolerance=tol)
    ctol = 1e-3 if tol is None else tol
    atol = ctol / extinction
    assert tf.sampling_error <= ctol
    s = _dense_with_kinks(tf)
    blender = np.maximum(blender_ramp_evaluate(pos, rgba, "LINEAR", s, mode, hue), 0.0)
    err = np.abs(tf.classify(s) - blender).max(axis=0)
    # + float32: Blender's rounding (and 1e-7 of slope at the probe points beside knots)
    assert np.all(err[:3] <= ctol + 2e-5), err
    assert err[3] <= atol + 2e-5
    np.testing.assert_allclose(tf.evaluate_ramp(s), blender_ramp_evaluate(pos, rgba, "LINEAR",
                                                                          s, mode, hue))
    # the stops are knots
    assert np.all(np.isin(np.float64(pos), tf.knots))


@pytest.mark.parametrize("mode", ["HSV", "HSL"])
def test_hue_fire_ramp_has_few_knots(mode):
    intervals = len(FIRE_POS) - 1
    for hue in HUES:
        tf = TransferFunction.from_ramp(FIRE_POS, FIRE_RGBA, "LINEAR", 6.0, color_mode=mode,
                                        hue_interpolation=hue)
        # NEAR/CW stay within the reds; FAR/CCW turn once round the hue circle per interval
        limit = 16 if hue in ("NEAR", "CW") else 32
        assert tf.knots.size < limit * intervals, (hue, tf.knots.size)


def test_hue_ramp_ignores_interpolation_like_blender():
    base = TransferFunction.from_ramp(SIX_POS, SIX_RGBA, "LINEAR", color_mode="HSV")
    assert base.interpolation == "LINEAR" and base.color_mode == "HSV"
    for interp in INTERPOLATIONS:
        tf = TransferFunction.from_ramp(SIX_POS, SIX_RGBA, interp, color_mode="hsv")
        assert tf.digest() == base.digest()
    # CONSTANT in HSV mode has no jumps: Blender blends
    assert not np.any(np.diff(base.knots) == 0.0)


@pytest.mark.parametrize("mode", ["HSV", "HSL"])
def test_hue_ramp_tie_keeps_its_jump(mode):
    tf = TransferFunction.from_ramp(TIE_POS, TIE_RGBA, "CONSTANT", color_mode=mode)
    j = np.nonzero(np.diff(tf.knots) == 0.0)[0]
    np.testing.assert_array_equal(tf.knots[j], [0.5])
    left, right = blender_ramp_evaluate(TIE_POS, TIE_RGBA, "LINEAR", [0.5 - 1e-7, 0.5], mode)
    np.testing.assert_allclose(tf.knot_rgba[j[0]], left, atol=2e-5)
    np.testing.assert_allclose(tf.knot_rgba[j[0] + 1], right, atol=1e-6)
    np.testing.assert_allclose(tf.classify([0.5])[0], right, atol=1e-6)


def test_hsl_blend_of_bright_stops_is_clamped_and_degenerate_stops_refused():
    pos = [0.0, 1.0]
    bright = [[1.5, 0.4, 0.4, 1.0], [0.0, 0.0, 1.0, 1.0]]  # l = 0.95, s = 11
    tf = TransferFunction.from_ramp(pos, bright, color_mode="HSL")
    s = np.linspace(0.0, 1.0, 2001)
    blender = blender_ramp_evaluate(pos, bright, "LINEAR", s, "HSL")
    assert np.any(blender[:, :3] < -0.01)  # Blender's HSL blend goes negative here
    assert np.all(tf.knot_rgba >= 0.0)
    assert np.abs(tf.classify(s) - np.maximum(blender, 0.0)).max() <= 1e-3 + 1e-6
    with pytest.raises(ValueError, match="NaN or inf"):  # max + min = 2: NaN in Blender too
        TransferFunction.from_ramp(pos, [[1.5, 0.5, 0.5, 1.0], [0, 0, 1, 1]], color_mode="HSL")


# ------------------------------------------------------------------ sampler and tolerance rule

def test_fit_piecewise_linear_kinks_jumps_and_channels():
    def f(x, piece):  # sin on piece 0, |x - 0.5| kink at the break 0.5, a jump at 0.75
        return np.stack([np.where(piece == 2, 2.0, np.sin(6.0 * x)),
                         np.abs(x - 0.5) + (piece == 2)], axis=1)

    tol = np.array([1e-4, 1e-6])
    x, v, err = fit_piecewise_linear(f, [0.0, 0.5, 0.75, 1.0], tol)
    assert np.all(err <= tol)
    assert np.isin(0.5, x) and np.sum(x == 0.75) == 2  # kink kept, jump as two knots
    s = np.linspace(0.0, 1.0, 100001)
    piece = np.searchsorted([0.5, 0.75], s, side="right")
    jump = np.argmax(x == 0.75)  # the left knot of the jump
    approx = np.stack([np.where(s < 0.75, np.interp(s, x[:jump + 1], v[:jump + 1, c]),
                                np.interp(s, x[jump + 1:], v[jump + 1:, c]))
                       for c in range(2)], axis=1)
    assert np.all(np.abs(approx - f(s, piece)).max(axis=0) <= tol * 1.01)
    # the linear channel needs no knots beyond the breaks, the curved one is subdivided
    assert 4 < x.size < 200


@pytest.mark.parametrize("kwargs, message", [
    (dict(breaks=[0.0]), "at least two"),
    (dict(breaks=[[0.0, 1.0]]), "1-D"),
    (dict(breaks=[0.0, 0.6, 0.4, 1.0]), "sorted"),
    (dict(breaks=[0.5, 0.5]), "positive length"),
    (dict(breaks=[0.0, np.nan]), "NaN"),
    (dict(tolerance=0.0), "tolerance"),
    (dict(tolerance=np.nan), "tolerance"),
    (dict(tolerance=[1e-3, 1e-3]), "3 entries|2 entries"),
    (dict(evaluate=lambda x, p: np.full((x.size, 1), np.nan)), "NaN or inf"),
    (dict(evaluate=lambda x, p: x), "shape"),
    (dict(join_tolerance=-1.0), "join_tolerance"),
])
def test_fit_piecewise_linear_rejects_bad_input(kwargs, message):
    args = dict(evaluate=lambda x, p: np.stack([x, x * x, x ** 3], axis=1),
                breaks=[0.0, 1.0], tolerance=1e-3)
    join = kwargs.pop("join_tolerance", 0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        fit_piecewise_linear(args["evaluate"], args["breaks"], args["tolerance"],
                             join_tolerance=join)


def test_alpha_tolerance_bounds_the_extinction_error():
    assert alpha_tolerance(1e-3, 0.5) == 1e-3
    assert alpha_tolerance(1e-3, 100.0) == pytest.approx(1e-5)
    assert alpha_tolerance(1e-3, 100.0, reference_length=0.01) == 1e-3
    rng = np.random.default_rng(3)
    pos, rgba = np.sort(rng.random(6)), rng.random((6, 4))
    s = np.linspace(0.0, 1.0, 20001)
    for extinction in (1.0, 50.0):
        for budget in (None, MAX_KNOT_INTERVALS):
            tf = TransferFunction.from_ramp(pos, rgba, "EASE", extinction,
                                            max_intervals=budget)
            tau_err = np.abs(tf.extinction_at(s)
                             - extinction * blender_ramp_evaluate(pos, rgba, "EASE", s)[:, 3])
            # optical depth error <= tol per unit length; past the knot budget (this ramp
            # at 50 needs 1077 intervals) what it states
            assert tau_err.max() <= max(2e-4, tf.optical_depth_error) * 1.001
            assert tf.knot_limited == (tau_err.max() > 2e-4 * 1.001)
            assert (np.abs(tf.classify(s) - tf.evaluate_ramp(s))[:, :3].max()
                    <= max(2e-4, tf.sampling_error) * 1.001)


@pytest.mark.parametrize("kwargs, message", [
    (dict(color_mode="HSX"), "color mode"),
    (dict(color_mode="HSV", hue_interpolation="SIDEWAYS"), "hue interpolation"),
    (dict(color_mode="HSV", reference_length=0.0), "reference_length"),
    (dict(color_mode="HSV", curve_tolerance=-1e-3), "tolerance"),
])
def test_from_ramp_rejects_bad_colour_mode_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TransferFunction.from_ramp([0.0, 1.0], RGBA2, **kwargs)

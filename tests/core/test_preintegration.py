# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for core.preintegration: exact and integral tables, hard cases, local updates and
varying segment lengths (bpy-free).  Tolerances are stated at each assertion."""

import functools
import time
import tracemalloc

import numpy as np
import pytest

from preintegrated_volumes.core.preintegration import (TableBuilder, affected_blocks, build_table,
                                 build_table_reference, build_table_stack, length_bracket,
                                 lookup_length, partial_segment, reference_segments,
                                 segment_rgba, stack_lengths, update_table)
from preintegrated_volumes.core.preintegration.pieces import _phi, _piece
from preintegrated_volumes.core.transfer import TransferFunction


def ramp(k, extinction=5.0, interpolation="LINEAR", model="tau_c", seed=0, alpha_scale=1.0):
    rng = np.random.default_rng(seed)
    rgba = rng.random((k, 4))
    rgba[:, 3] *= alpha_scale
    return TransferFunction.from_ramp(np.sort(rng.random(k)), rgba, interpolation,
                                      extinction, model)


def grid(n):
    return np.arange(n) / (n - 1)


# ------------------------------------------------------------------ API basics

@pytest.mark.parametrize("method", ["exact", "integral"])
def test_table_shape_dtype_and_invariants(method):
    tf = ramp(8)
    for n in (2, 3, 64):
        table = build_table(tf, segment_length=0.5, size=n, method=method)
        assert table.shape == (n, n, 4) and table.dtype == np.float32
        assert np.all(np.isfinite(table))
        assert np.all(table[..., 3] >= 0) and np.all(table[..., 3] <= 1)
        assert np.all(table[..., :3] >= 0)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"segment_length": 0.0}, ValueError, "segment_length"),
    ({"segment_length": -1.0}, ValueError, "segment_length"),
    ({"segment_length": float("nan")}, ValueError, "NaN"),
    ({"segment_length": float("inf")}, ValueError, "NaN or inf"),
    ({"size": 1}, ValueError, "size"),
    ({"size": 2.5}, ValueError, "size"),
    ({"method": "montecarlo"}, ValueError, "method"),
    ({"method": "integral", "colour": "eq10"}, ValueError, "colour"),
])
def test_build_table_rejects_bad_input(kwargs, error, message):
    args = {"segment_length": 1.0, "size": 8, "method": "exact"}
    args.update(kwargs)
    with pytest.raises(error, match=message):
        build_table(ramp(3), **args)


def test_build_table_wants_a_transfer_function():
    with pytest.raises(TypeError, match="TransferFunction"):
        build_table([[0, 0, 0, 0]], 1.0, 8)


@pytest.mark.parametrize("method", ["exact", "integral"])
@pytest.mark.parametrize("sf, sb, name", [
    (float("nan"), 0.5, "sf"), (0.5, float("nan"), "sb"), (float("inf"), 0.5, "sf"),
    (0.5, -float("inf"), "sb"), (-1e-6, 0.5, "sf"), (0.5, 1.0 + 1e-6, "sb"),
    ([0.1, 1.5], 0.5, "sf"),
])
def test_segment_rgba_rejects_bad_scalars(method, sf, sb, name):
    """NaN/inf or out-of-range scalars are an error naming the argument, not a NaN result or
    a silent clip."""
    with pytest.raises(ValueError, match=name):
        segment_rgba(ramp(4), sf, sb, 1.0, method)
    with pytest.raises(ValueError, match=name):
        reference_segments(ramp(4), sf, sb, 1.0, substeps=16)


def test_segment_rgba_clips_float_noise_only():
    """Within 1e-9 of [0, 1] a scalar is float noise: clipped, same result as the bound."""
    tf = ramp(6)
    got = segment_rgba(tf, [-1e-10, 0.3], [1.0 + 1e-10, 1.0 + 5e-10], 1.0)
    np.testing.assert_array_equal(got, segment_rgba(tf, [0.0, 0.3], [1.0, 1.0], 1.0))


@pytest.mark.parametrize("rgba, message", [
    ([0.1, 0.2, float("nan"), 0.5], "rgba"), ([0.1, 0.2, 0.3, float("inf")], "rgba"),
    ([0.1, 0.2, 0.3, 1.0 + 1e-6], "alpha"), ([0.1, 0.2, 0.3, -1e-6], "alpha"),
])
def test_partial_segment_rejects_bad_rgba(rgba, message):
    with pytest.raises(ValueError, match=message):
        partial_segment(np.array([rgba]), 0.5)
    # float noise on alpha is clipped: same as the bound
    np.testing.assert_array_equal(partial_segment(np.array([[0.1, 0.2, 0.3, 1.0 + 1e-10]]), 0.5),
                                  partial_segment(np.array([[0.1, 0.2, 0.3, 1.0]]), 0.5))


# ------------------------------------------------------------------ exactness

def test_piece_quadrature_against_fine_simpson():
    """The Gauss-Legendre inner integral (A, Psi0, Psi1) over optical depths 0..1e4."""
    depths = [0.0, 1e-3, 0.1, 1.0, 5.0, 20.0, 80.0, 1e3, 1e4]
    d0, d1 = np.meshgrid(depths, depths, indexing="ij")
    d0, d1 = d0.ravel(), d1.ravel()
    a, b = d0, 0.5 * (d1 - d0)  # D(t) = a t + b t^2 for a unit-length piece
    ones = np.ones_like(d0)
    cf = np.tile([1.0, 0.0, 0.0], (d0.size, 1))
    cb = np.tile([0.0, 1.0, 0.0], (d0.size, 1))
    col_tc, alpha = _piece("tau_c", ones, d0, d1, cf, cb)
    col_as, _ = _piece("associated", ones, d0, d1, cf, cb)
    # reference: composite Simpson on [0, t*] with D(t*) = 60 (e^-60 is negligible)
    big = a + b > 60
    root = np.sqrt(np.maximum(a * a + 240.0 * b, 0))
    tstar = np.where(big, 120.0 / np.where(big, a + root, 1.0), 1.0)
    m = 200_000
    u = np.linspace(0.0, 1.0, m + 1)
    wts = np.ones(m + 1)
    wts[1:-1:2], wts[2:-1:2] = 4.0, 2.0
    wts /= 3.0 * m
    for i in range(d0.size):
        t = tstar[i] * u
        e = np.exp(-(a[i] * t + b[i] * t * t))
        big_a = tstar[i] * np.sum(wts * (1.0 - e)) + (1.0 - tstar[i])
        psi0 = tstar[i] * np.sum(wts * e)
        psi1 = tstar[i] * np.sum(wts * t * e)
        # tau_c: C = c_f*A + c_b*(alpha - A)
        assert abs(col_tc[i, 0] - big_a) <= 1e-8
        assert abs(col_tc[i, 1] - (alpha[i] - big_a)) <= 1e-8
        # associated: C = e_f*(Psi0 - Psi1) + e_b*Psi1 (relative: Psi ~ 1/D can be tiny)
        assert abs(col_as[i, 0] - (psi0 - psi1)) <= 1e-6 * (psi0 - psi1) + 1e-15
        assert abs(col_as[i, 1] - psi1) <= 1e-6 * psi1 + 1e-15


def _piece_integrals_reference(a, b, subintervals=400):
    """A, Psi0, Psi1 of D(t) = a t + b t^2 on [0, 1]: composite 20-point Gauss-Legendre on
    [0, T], D(T) = 60 (the tail beyond is < e^-60); float64-exact here (see the test)."""
    depth, cut = a + b, 60.0
    end = 2 * cut / (a + np.sqrt(max(a * a + 4 * b * cut, 0.0))) if depth > cut else 1.0
    x, w = np.polynomial.legendre.leggauss(20)
    edges = np.linspace(0.0, end, subintervals + 1)
    h = np.diff(edges)[:, None]
    t = (edges[:-1, None] + 0.5 * h * (x + 1)).ravel()
    w = (0.5 * h * w).ravel()
    depth_t = a * t + b * t * t
    return (np.sum(w * -np.expm1(-depth_t)) + (1.0 - end), np.sum(w * np.exp(-depth_t)),
            np.sum(w * t * np.exp(-depth_t)))


def test_piece_quadrature_where_tau_falls_to_zero_at_the_cutoff():
    """The hardest case of the 16-point rule: tau falls from 50 to ~0 across a unit piece, so
    D reaches the cutoff 25 right at its end (~50 e-foldings on [0, t*]).  Measured there:
    abs error of A 3.4e-9, relative error of Psi0 1.7e-7 and of Psi1 1.8e-6 (the bounds in
    core/preintegration/pieces.py)."""
    tau_f = np.repeat(np.linspace(45.0, 55.0, 41), 3)
    tau_b = np.tile([0.0, 1e-3, 0.1], 41)
    n = tau_f.size
    cf = np.tile([1.0, 0.0, 0.0], (n, 1))
    cb = np.tile([0.0, 1.0, 0.0], (n, 1))
    col_tc, _ = _piece("tau_c", np.ones(n), tau_f, tau_b, cf, cb)
    col_as, _ = _piece("associated", np.ones(n), tau_f, tau_b, cf, cb)
    worst = np.zeros(3)
    for i in range(n):
        a, b = tau_f[i], 0.5 * (tau_b[i] - tau_f[i])
        big_a, psi0, psi1 = _piece_integrals_reference(a, b)
        finer = _piece_integrals_reference(a, b, 1600)
        assert np.allclose((big_a, psi0, psi1), finer, rtol=1e-14, atol=0)
        worst = np.maximum(worst, [abs(col_tc[i, 0] - big_a),
                                   abs(col_as[i, 0] + col_as[i, 1] - psi0) / psi0,
                                   abs(col_as[i, 1] - psi1) / psi1])
    assert worst[0] <= 4e-9 and worst[1] <= 2e-7 and worst[2] <= 2e-6
    assert worst[2] > 1e-6  # the case really is the worst one documented


REFERENCE_CASES = {
    "linear8": dict(k=8, extinction=5.0),
    "linear8_dense": dict(k=8, extinction=12.0, seed=3),
    "constant_jumps": dict(k=6, extinction=4.0, interpolation="CONSTANT", seed=1),
    "ease": dict(k=4, extinction=3.0, interpolation="EASE", seed=2),
    "associated": dict(k=8, extinction=5.0, model="associated", seed=4),
}


@pytest.mark.parametrize("case", sorted(REFERENCE_CASES))
def test_exact_matches_float64_brute_force(case):
    """Target of the issue: max abs error <= 1e-5 against many homogeneous sub-steps."""
    tf = ramp(**REFERENCE_CASES[case])
    n, d = 33, 1.0
    table = build_table(tf, d, n, "exact")
    ref = build_table_reference(tf, d, n, substeps=4096)
    assert np.abs(table - ref).max() <= 1e-5


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_jumps_and_kinks_exactly_on_table_samples(method):
    """Stops on grid values: one-sided values at the segment ends must be the right ones."""
    n = 33
    pos = np.array([4, 8, 8, 16, 25]) / (n - 1)
    rgba = np.array([[1, 0, 0, 0.2], [0, 1, 0, 0.9], [0, 0, 1, 0.05], [1, 1, 0, 0.6],
                     [0, 1, 1, 0.0]])
    for interp in ("CONSTANT", "LINEAR"):
        tf = TransferFunction.from_ramp(pos, rgba, interp, extinction=6.0)
        table = build_table(tf, 1.0, n, method)
        if method == "exact":
            ref = build_table_reference(tf, 1.0, n, substeps=4096)
            assert np.abs(table - ref).max() <= 1e-5
        else:
            exact = build_table(tf, 1.0, n, "exact")
            assert np.abs(table[..., 3] - exact[..., 3]).max() <= 1.5e-7


def test_brute_force_reference_is_converged():
    # second-order convergence: halving the sub-steps changes it by < 4e-6, so at 4096
    # sub-steps its own error is ~1.3e-6 -- fine to judge a 1e-5 bound (densest case here)
    tf = ramp(**REFERENCE_CASES["linear8_dense"])
    r1 = build_table_reference(tf, 1.0, 17, substeps=2048)
    r2 = build_table_reference(tf, 1.0, 17, substeps=4096)
    r4 = build_table_reference(tf, 1.0, 17, substeps=8192)
    assert np.abs(r1 - r2).max() <= 4e-6
    assert np.abs(r2 - r4).max() <= 0.3 * np.abs(r1 - r2).max()


def test_exact_256_random_entries_against_brute_force():
    tf = ramp(24, extinction=6.0, seed=9)
    table = build_table(tf, 0.8, 256)
    rng = np.random.default_rng(1)
    i_f, i_b = rng.integers(0, 256, (2, 300))
    s = grid(256)
    ref = reference_segments(tf, s[i_f], s[i_b], 0.8, substeps=4096)
    assert np.abs(table[i_f, i_b] - ref).max() <= 1e-5


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_table_equals_direct_segment_integration(method):
    tf = ramp(8, interpolation="CONSTANT", seed=6)
    n = 40
    table = build_table(tf, 0.7, n, method)
    s = grid(n)
    direct = segment_rgba(tf, s[:, None], s[None, :], 0.7, method, guard=1 / (4 * n))
    assert np.abs(table - direct).max() <= 1e-6


@pytest.mark.parametrize("model", ["tau_c", "associated"])
@pytest.mark.parametrize("method", ["exact", "integral"])
def test_diagonal_is_the_homogeneous_slab(model, method):
    tf = ramp(8, model=model)
    n, d = 64, 0.37
    table = build_table(tf, d, n, method).astype(np.float64)
    s = grid(n)
    i = np.arange(n)
    tau = tf.extinction_at(s)
    alpha = -np.expm1(-tau * d)
    if model == "tau_c":
        colour = tf.colour_at(s) * alpha[:, None]
    else:
        colour = tf.emission_at(s) * np.where(tau > 0, alpha / np.where(tau > 0, tau, 1), d)[
            :, None]
    np.testing.assert_allclose(table[i, i, 3], alpha, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(table[i, i, :3], colour, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_homogeneous_ramp_is_beer_lambert_everywhere(method):
    tf = TransferFunction.from_ramp([0.5], [[0.2, 0.6, 1.0, 0.7]], extinction=3.0)
    table = build_table(tf, 0.9, 32, method)
    alpha = -np.expm1(-3.0 * 0.7 * 0.9)
    np.testing.assert_allclose(table[..., 3], np.full((32, 32), alpha), rtol=1e-6)
    np.testing.assert_allclose(table[..., :3],
                               np.broadcast_to(np.array([0.2, 0.6, 1.0]) * alpha, (32, 32, 3)),
                               rtol=1e-6)


# ------------------------------------------------------------------ integral method

def analytic_opacity(tf, sf, sb, d):
    """1 - exp(-d/(sb-sf) * int tau) for a LINEAR ramp, trapezoid per knot interval."""
    x, tau = tf.knots, tf.knot_tau
    lo, hi = np.minimum(sf, sb), np.maximum(sf, sb)
    lo, hi = np.broadcast_arrays(lo, hi)
    total = np.zeros(lo.shape)
    for j in range(x.size - 1):
        a = np.clip(lo, x[j], x[j + 1])
        b = np.clip(hi, x[j], x[j + 1])
        ta = np.interp(a, x[j:j + 2], tau[j:j + 2])
        tb = np.interp(b, x[j:j + 2], tau[j:j + 2])
        total += (b - a) * 0.5 * (ta + tb)
    with np.errstate(divide="ignore", invalid="ignore"):  # diagonal: not compared
        return -np.expm1(-d * total / (hi - lo))


@pytest.mark.parametrize("colour", ["alpha_dk_dt", "eq9"])
def test_integral_opacity_is_exact_for_a_linear_scalar(colour):
    tf = ramp(12, extinction=7.0, seed=8)
    n, d = 128, 0.6
    integral = build_table(tf, d, n, "integral", colour=colour)
    exact = build_table(tf, d, n, "exact")
    s = grid(n)
    off = ~np.eye(n, dtype=bool)
    analytic = analytic_opacity(tf, s[:, None], s[None, :], d)
    # float32 storage: 1.5e-7 absolute
    assert np.abs(integral[..., 3] - exact[..., 3]).max() <= 1.5e-7
    assert np.abs(integral[..., 3][off] - analytic[off]).max() <= 1.5e-7


# Documented in core/preintegration/integral.py: worst max abs colour error against "exact"
# over five seeds, per extinction*d, for (alpha_dk_dt, eq9).
INTEGRAL_ERRORS = {0.5: (1.2e-2, 0.098), 2.0: (0.12, 1.05), 8.0: (0.44, 6.6), 32.0: (0.66, 29.0)}


def test_integral_colour_alpha_dk_dt_beats_eq9_on_dense_ramps():
    """How far eq. 9/10 is off (documented in the module, worst of seeds 0-4): it ignores
    attenuation inside the segment, so on dense TFs its colour exceeds alpha * max(c);
    alpha*dK/dT stays bounded and is closer to the exact table."""
    n = 48
    for ext, documented in INTEGRAL_ERRORS.items():
        worst = np.zeros(2)
        for seed in range(5):
            tf = ramp(8, extinction=ext, seed=seed)
            exact = build_table(tf, 1.0, n)
            adk = build_table(tf, 1.0, n, "integral", colour="alpha_dk_dt")
            eq9 = build_table(tf, 1.0, n, "integral", colour="eq9")
            cmax = tf.knot_rgba[:, :3].max()
            errors = np.array([np.abs(adk - exact)[..., :3].max(),
                               np.abs(eq9 - exact)[..., :3].max()])
            assert errors[0] < errors[1]
            assert np.all(adk[..., :3] <= adk[..., 3:] * cmax * (1 + 1e-6) + 1e-7)
            worst = np.maximum(worst, errors)
        # the documented figures are the worst case, to their two significant digits
        np.testing.assert_allclose(worst, documented, rtol=0.05)


def test_integral_table_is_symmetric():
    tf = ramp(8, seed=4)
    table = build_table(tf, 1.0, 64, "integral")
    np.testing.assert_array_equal(table, table.transpose(1, 0, 2))


def test_integral_near_diagonal_guard_uses_midpoint():
    tf = ramp(8, seed=4)
    x = 0.4321
    for delta in (1e-4, 1e-7):
        got = segment_rgba(tf, x, x + delta, 1.0, "integral", guard=1 / 1024)
        mid = segment_rgba(tf, x + delta / 2, x + delta / 2, 1.0, "integral")
        np.testing.assert_array_equal(got, mid)


# ------------------------------------------------------------------ hard cases

@pytest.mark.parametrize("method", ["exact", "integral"])
def test_tiny_scalar_differences_are_stable(method):
    """|sb - sf| down to 1e-7: finite, bounded, continuous with the homogeneous slab."""
    tf = TransferFunction.from_ramp([0.2, 0.5, 0.5, 0.8],
                                    [[1, 0, 0, 0.1], [0, 1, 0, 0.9], [0, 0, 1, 0.3],
                                     [1, 1, 0, 0.6]], extinction=6.0)
    d = 1.0
    for x in (0.3333, 0.2, 0.8):  # smooth point and two kinks
        homo = segment_rgba(tf, x, x, d, method)
        for delta in (1e-3, 1e-5, 1e-7):
            for sign in (1, -1):
                got = segment_rgba(tf, x, x + sign * delta, d, method)
                assert np.all(np.isfinite(got))
                # Lipschitz in delta: the ramp slope is < 4/unit * 6 extinction
                assert np.abs(got - homo).max() <= 30 * delta + 1e-9
    # straddling the jump at 0.5: half the segment on each side
    for delta in (1e-5, 1e-7):
        got = segment_rgba(tf, 0.5 - delta / 2, 0.5 + delta / 2, d, "exact")
        expect = -np.expm1(-d * 6.0 * (0.9 + 0.3) / 2)
        assert abs(got[3] - expect) <= 1e-5
        assert np.all(np.isfinite(got))


@pytest.mark.parametrize("model", ["tau_c", "associated"])
@pytest.mark.parametrize("method", ["exact", "integral"])
def test_huge_optical_depth(model, method):
    """tau*d up to 1e4: alpha -> 1, colour <= alpha * max c (tau_c), nothing NaN/inf."""
    tf = ramp(8, extinction=1e4, model=model, seed=5)
    for colour in ("alpha_dk_dt", "eq9"):
        table = build_table(tf, 1.0, 64, method, colour=colour)
        assert np.all(np.isfinite(table))
        assert np.all((table[..., 3] >= 0) & (table[..., 3] <= 1))
        s = grid(64)
        tau_min = np.minimum(tf.extinction_at(s)[:, None], tf.extinction_at(s)[None, :])
        dense = tau_min > 50.0
        assert np.all(table[..., 3][dense] == 1.0)
        if model == "tau_c" and not (method == "integral" and colour == "eq9"):
            cmax = tf.knot_rgba[:, :3].max()
            assert np.all(table[..., :3] <= table[..., 3:] * cmax * (1 + 1e-6))
        if method == "exact":
            break


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_associated_colour_survives_astronomical_optical_depth(method):
    """Past optical depth ~1.3e154 per piece ``a*a`` overflows in the t* root; the colour must
    stay at its dense limit (emission/extinction at the front), not drop to 0."""
    homogeneous = TransferFunction.from_ramp([0.5], [[0.2, 0.6, 1.0, 0.7]], extinction=1e100,
                                             colour_model="associated")
    dense_limit = np.array([0.2, 0.6, 1.0]) / 0.7
    limit = build_table(ramp(8, extinction=1e100, model="associated", seed=4), 1.0, 32, method)
    for ext in (1e160, 1e250, 1e290):
        table = build_table(homogeneous.with_extinction(ext), 1.0, 16, method)
        np.testing.assert_allclose(table[..., :3], np.broadcast_to(dense_limit, (16, 16, 3)),
                                   rtol=1e-6)
        table = build_table(ramp(8, extinction=ext, model="associated", seed=4), 1.0, 32, method)
        np.testing.assert_allclose(table, limit, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("model", ["tau_c", "associated"])
@pytest.mark.parametrize("method", ["exact", "integral"])
def test_overflowing_optical_depth_is_a_value_error(model, method):
    """Finite extinction x segment length past float64's range (1e300 x 1e8, 1e200 x 1e150)
    is an input error naming both, from every entry point -- not a FloatingPointError or NaN
    segments.  Up to optical depth 1e300 per segment everything is finite."""
    for ext, d in ((1e300, 1e8), (1e200, 1e150), (1e307, 1e3)):
        tf = ramp(8, extinction=ext, model=model, seed=4)
        for call in (lambda: build_table(tf, d, 16, method),
                     lambda: TableBuilder(tf, d, 16, method).rows(0, 4),
                     lambda: update_table(np.zeros((16, 16, 4), np.float32), tf, d, 0.2, 0.3,
                                          method),
                     lambda: segment_rgba(tf, [0.1, 0.9], [0.9, 0.1], d, method),
                     lambda: build_table_stack(tf, [1.0, d], 8, method)):
            with pytest.raises(ValueError, match="extinction.*segment_length"):
                call()
    if method == "exact":
        with pytest.raises(ValueError, match="extinction.*segment_length"):
            segment_rgba(tf, [0.1, 0.9], [0.9, 0.1], [1.0, 1e150])
    tf = ramp(8, extinction=1e299, model=model, seed=4)  # depth <= 1e299: fine
    assert np.all(np.isfinite(build_table(tf, 1.0, 16, method)))
    assert np.all(np.isfinite(segment_rgba(tf, [0.1, 0.9, 0.5], [0.9, 0.1, 0.5], 1.0, method)))


def test_colour_beyond_float32_is_a_value_error():
    """eq. 9 colour grows with extinction x length; past 3.4e38 the float32 table cannot hold
    it: an error naming the inputs (float64 segments still have it)."""
    tf = ramp(8, extinction=1e39, seed=4)
    with pytest.raises(ValueError, match="float32.*extinction.*segment_length"):
        build_table(tf, 1.0, 16, "integral", colour="eq9")
    assert np.all(np.isfinite(segment_rgba(tf, 0.1, 0.9, 1.0, "integral", colour="eq9")))
    # emission without absorption (associated): the colour itself is that large
    glow = TransferFunction.from_ramp([0.0, 1.0], [[1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 0.0]],
                                      extinction=1e39, colour_model="associated")
    for method in ("exact", "integral"):
        with pytest.raises(ValueError, match="float32.*extinction.*segment_length"):
            build_table(glow, 1.0, 8, method)


def _bright(colour, extinction, model):
    return TransferFunction.from_knots([0.0, 0.5, 1.0],
                                       [[colour, colour, colour, 1.0], [0.0, 0.0, 0.0, 0.5],
                                        [colour, 0.0, 0.0, 1.0]],
                                       extinction=extinction, colour_model=model)


# (colour, extinction, segment length): finite inputs whose emission overflows float64
EMISSION_OVERFLOWS = [(1e308, 1e-10, 1e90), (1e300, 1.0, 1e10), (1e200, 1e100, 1e10),
                      (1e308, 1e10, 1e10), (1e200, 1e200, 1e-10)]


@pytest.mark.parametrize("model", ["tau_c", "associated"])
@pytest.mark.parametrize("method", ["exact", "integral"])
def test_overflowing_emission_is_a_value_error_naming_the_input(model, method):
    """Colour x extinction x segment length beyond float64 (each finite): a ValueError naming
    them from every entry point, never "please report the TF" (FloatingPointError) nor an
    inf colour returned silently by segment_rgba."""
    for colour, ext, d in EMISSION_OVERFLOWS:
        tf = _bright(colour, ext, model)
        calls = [lambda: segment_rgba(tf, [0.0, 0.1, 0.5], [1.0, 0.9, 0.5], d, method),
                 lambda: build_table(tf, d, 16, method),
                 lambda: TableBuilder(tf, d, 16, method).rows(0, 4),
                 lambda: update_table(np.zeros((16, 16, 4), np.float32), tf, d, 0.2, 0.3,
                                      method)]
        for call in calls:
            try:
                got = call()
            except ValueError as error:
                assert "extinction" in str(error) and "segment_length" in str(error), error
                assert "colour" in str(error), error
            else:
                # only what really fits may come back, and then finite
                assert np.all(np.isfinite(got)), (colour, ext, d)
        if model == "tau_c" and method == "exact":
            # C = c_f A + c_b (alpha - A) <= max colour: nothing overflows, nothing to refuse
            got = segment_rgba(tf, [0.0, 0.1, 0.5], [1.0, 0.9, 0.5], d, method)
            assert np.all(np.isfinite(got)) and got[..., :3].max() <= colour
        else:
            with pytest.raises(ValueError, match="colour"):
                segment_rgba(tf, [0.0, 0.1, 0.5], [1.0, 0.9, 0.5], d, method)


def test_partial_segment_refuses_negative_colour_and_overflow():
    """Premultiplied colour is never negative: refused like a bad alpha (float noise within
    1e-9 clipped); a rescale that overflows the dtype is an error, not inf."""
    for rgba in ([-0.5, 0.1, 0.1, 0.5], [0.1, -1e-6, 0.1, 0.5]):
        with pytest.raises(ValueError, match="colour"):
            partial_segment(np.array([rgba]), 0.5)
    np.testing.assert_array_equal(partial_segment(np.array([[-1e-12, 0.1, 0.1, 0.5]]), 0.5),
                                  partial_segment(np.array([[0.0, 0.1, 0.1, 0.5]]), 0.5))
    with pytest.raises(ValueError, match="colour"):
        partial_segment(np.array([[1.5e308, 0.1, 0.1, 0.5]]), 2.0)
    with pytest.raises(ValueError, match="colour"):
        partial_segment(np.array([[3e38, 0.1, 0.1, 0.5]], np.float32), 2.0)


@pytest.mark.parametrize("model", ["tau_c", "associated"])
@pytest.mark.parametrize("method", ["exact", "integral"])
def test_all_zero_ramp_gives_all_zero_table(model, method):
    tf = TransferFunction.from_ramp([0.0, 1.0], np.zeros((2, 4)), extinction=5.0,
                                    colour_model=model)
    assert not np.any(build_table(tf, 1.0, 32, method))
    dark = TransferFunction.from_ramp([0.0, 1.0], [[1, 1, 1, 1], [1, 0, 1, 1]],
                                      extinction=0.0, colour_model=model)
    assert not np.any(build_table(dark, 1.0, 32, method))


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_narrow_spike_keeps_its_integrated_opacity(method):
    """A triangular alpha spike of width w (peak-width sweep 0.05 .. 1/(4N)) between two
    table samples: every segment across it gets exactly 1 - exp(-d*ext*(w/2)/|ds|) (rel 1e-5),
    segments that miss it get exactly 0."""
    n, d, ext = 256, 1.0, 40.0
    s = grid(n)
    centre = 0.50137  # not on the grid
    for w in (0.05, 0.02, 0.01, 0.005, 0.002, 1.0 / (4 * n)):
        tf = TransferFunction.from_ramp(
            [centre - w / 2, centre, centre + w / 2],
            [[1.0, 0.5, 0.25, 0.0], [1.0, 0.5, 0.25, 1.0], [1.0, 0.5, 0.25, 0.0]],
            extinction=ext)
        table = build_table(tf, d, n, method).astype(np.float64)
        lo = np.minimum(s[:, None], s[None, :])
        hi = np.maximum(s[:, None], s[None, :])
        across = (lo <= centre - w / 2) & (hi >= centre + w / 2)
        missing = (hi <= centre - w / 2) | (lo >= centre + w / 2)
        expect = -np.expm1(-d * ext * (w / 2) / (hi - lo + np.eye(n)))
        np.testing.assert_allclose(table[..., 3][across], expect[across], rtol=1e-5)
        np.testing.assert_allclose(table[..., 0][across], expect[across], rtol=1e-5)
        assert not np.any(table[missing])


@functools.lru_cache(maxsize=None)
def faint_case():
    tf = ramp(8, extinction=1.0, seed=12, alpha_scale=1e-3)
    # many sub-steps: this ramp has a knot interval of width 7e-4
    return tf, build_table_reference(tf, 1.0, 16, substeps=16384)


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_faint_ramp_relative_error(method):
    """alpha <= 1e-3 (optical depth per segment <= 1e-3): relative error <= 1e-3."""
    tf, ref = faint_case()
    table = build_table(tf, 1.0, 16, method).astype(np.float64)
    assert np.all(np.abs(table - ref) <= 1e-3 * np.abs(ref) + 1e-12)
    if method == "exact":  # the exact table is float32-exact here
        assert np.all(np.abs(table - ref) <= 1e-5 * np.abs(ref) + 1e-12)


@pytest.mark.parametrize("method", ["exact", "integral"])
@pytest.mark.parametrize("interp", ["LINEAR", "CONSTANT", "B_SPLINE"])
def test_bounds_and_opacity_symmetry(method, interp):
    for seed, ext in ((0, 0.01), (1, 3.0), (2, 300.0)):
        tf = ramp(10, extinction=ext, interpolation=interp, seed=seed)
        table = build_table(tf, 1.0, 64, method)
        assert np.all(np.isfinite(table))
        assert np.all((table[..., 3] >= 0) & (table[..., 3] <= 1))
        assert np.all(table[..., :3] >= 0)
        # opacity is symmetric in (sf, sb); exact composes pieces in the two ray orders
        asym = np.abs(table[..., 3] - table[..., 3].T).max()
        assert asym <= (2.5e-7 if method == "exact" else 0.0)


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_colour_models_agree_where_they_should(method):
    """tau_c with colour constant per piece == associated with rgb = alpha * colour."""
    rng = np.random.default_rng(3)
    pos = np.sort(rng.random(6))
    alpha = rng.random(6)
    colour = rng.random((6, 3))
    for interp in ("CONSTANT", "LINEAR"):
        if interp == "LINEAR":  # linear alpha, one constant colour: alpha*c is linear too
            colour = np.tile(colour[:1], (6, 1))
        tau_c = TransferFunction.from_ramp(pos, np.column_stack([colour, alpha]), interp, 4.0)
        assoc = TransferFunction.from_ramp(pos, np.column_stack([colour * alpha[:, None],
                                                                 alpha]), interp, 4.0,
                                           "associated")
        a = build_table(tau_c, 0.8, 48, method)
        b = build_table(assoc, 0.8, 48, method)
        assert np.abs(a - b).max() <= 1e-6


# ------------------------------------------------------------------ local update

def edited_pair(seed=0, stop=3):
    rng = np.random.default_rng(seed)
    pos = np.sort(rng.random(8))
    rgba = rng.random((8, 4))
    before = TransferFunction.from_ramp(pos, rgba, extinction=5.0)
    rgba2 = rgba.copy()
    rgba2[stop] = rng.random(4)
    after = TransferFunction.from_ramp(pos, rgba2, extinction=5.0)
    return before, after


@pytest.mark.parametrize("method, colour", [("exact", "alpha_dk_dt"),
                                            ("integral", "alpha_dk_dt"),
                                            ("integral", "eq9")])
@pytest.mark.parametrize("stop", [0, 3, 7])
def test_local_update_is_identical_to_full_rebuild(method, colour, stop):
    before, after = edited_pair(stop=stop)
    lo, hi = before.changed_range(after)
    n = 96
    table = build_table(before, 0.7, n, method, colour=colour)
    untouched = table.copy()
    out = update_table(table, after, 0.7, lo, hi, method, colour=colour)
    assert out is table
    full = build_table(after, 0.7, n, method, colour=colour)
    np.testing.assert_array_equal(table.view(np.uint32), full.view(np.uint32))
    # and it really was local: entries away from [lo, hi] were not rewritten
    s = grid(n)
    mn = np.minimum(s[:, None], s[None, :])
    mx = np.maximum(s[:, None], s[None, :])
    far = (mx < lo - 1e-6) | (mn > hi + 1e-6)
    assert far.any()
    np.testing.assert_array_equal(table[far], untouched[far])


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_local_update_with_moved_stop(method):
    rng = np.random.default_rng(4)
    pos = np.sort(rng.random(8))
    rgba = rng.random((8, 4))
    before = TransferFunction.from_ramp(pos, rgba, "EASE", 5.0)
    pos2 = pos.copy()
    pos2[4] = 0.5 * (pos[3] + pos[4])
    after = TransferFunction.from_ramp(pos2, rgba, "EASE", 5.0)
    lo, hi = before.changed_range(after)
    table = build_table(before, 1.0, 64, method)
    update_table(table, after, 1.0, lo, hi, method)
    np.testing.assert_array_equal(table.view(np.uint32),
                                  build_table(after, 1.0, 64, method).view(np.uint32))


@pytest.mark.parametrize("s_lo, s_hi", [(0.0, 0.0), (0.0, 0.1), (0.45, 0.55), (0.9, 1.0),
                                        (0.3010, 0.3012), (0.2, 0.2), (1.0, 1.0),
                                        (-0.5, 2.0)])
def test_affected_blocks_cover_exactly_the_overlapping_entries(s_lo, s_hi):
    n = 256
    s = grid(n)
    mask = np.zeros((n, n), dtype=bool)
    for rows, cols in affected_blocks(n, s_lo, s_hi):
        assert not np.any(mask[rows, cols])  # disjoint
        mask[rows, cols] = True
    mn = np.minimum(s[:, None], s[None, :])
    mx = np.maximum(s[:, None], s[None, :])
    expect = (mn <= s_hi) & (mx >= s_lo)
    np.testing.assert_array_equal(mask, expect)


@pytest.mark.parametrize("method", ["exact", "integral"])
@pytest.mark.parametrize("s_lo, s_hi", [(0.1, 0.9), (0.25, 0.65), (0.0, 1.0)])
def test_wide_update_rebuilds_in_place_bit_identically(method, s_lo, s_hi):
    """Past half the entries an update rebuilds the whole table into ``table``; the result is
    the full build bit for bit, also for a table that is not C-contiguous."""
    before, after = edited_pair(stop=3)
    n = 80
    full = build_table(after, 0.7, n, method)
    for order in ("C", "F"):
        table = np.array(build_table(before, 0.7, n, method), order=order)
        assert update_table(table, after, 0.7, s_lo, s_hi, method) is table
        np.testing.assert_array_equal(table.view(np.uint32), full.view(np.uint32))


def _peak_mib(call):
    tracemalloc.start()
    try:
        call()
        return tracemalloc.get_traced_memory()[1] / 2 ** 20
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_update_needs_no_more_memory_than_a_build(method):
    """A wide integral update peaked at ~5x a full build (381 MiB at 2048^2); wide updates now
    rebuild in place and narrow ones work in bounded chunks."""
    n = 512
    for stop, s_lo, s_hi in ((3, 0.1, 0.9), (3, 0.25, 0.65), (6, 0.72, 0.92), (7, 0.8, 1.0),
                             (0, 0.0, 0.05)):
        before, after = edited_pair(stop=stop)
        build = _peak_mib(lambda: build_table(after, 1.0, n, method))
        table = build_table(before, 1.0, n, method)
        peak = _peak_mib(lambda: update_table(table, after, 1.0, s_lo, s_hi, method))
        assert peak <= build, (s_lo, s_hi, peak, build)
        np.testing.assert_array_equal(table.view(np.uint32),
                                      build_table(after, 1.0, n, method).view(np.uint32))


def test_update_table_rejects_bad_tables():
    tf = ramp(4)
    with pytest.raises(ValueError, match="shape"):
        update_table(np.zeros((8, 9, 4), np.float32), tf, 1.0, 0.1, 0.2)
    with pytest.raises(ValueError, match="float32"):
        update_table(np.zeros((8, 8, 4)), tf, 1.0, 0.1, 0.2)
    with pytest.raises(ValueError, match="s_lo"):
        update_table(np.zeros((8, 8, 4), np.float32), tf, 1.0, 0.3, 0.2)


# ------------------------------------------------------------------ varying length

def test_partial_segment_is_exact_for_homogeneous_segments():
    tau = np.array([0.0, 1e-9, 1e-3, 0.5, 3.0, 20.0])  # 1 - alpha still resolvable
    c = np.array([0.3, 0.6, 0.9])
    d = 1.0
    for model in ("tau_c", "associated"):
        for r in (0.1, 0.5, 1.0, 1.7):
            def slab(length):
                alpha = -np.expm1(-tau * length)
                if model == "tau_c":
                    col = c[None, :] * alpha[:, None]
                else:
                    col = c[None, :] * (length * _phi(tau * length))[:, None]
                return np.column_stack([col, alpha])
            got = partial_segment(slab(d), r)
            np.testing.assert_allclose(got, slab(r * d), rtol=1e-7, atol=1e-300)


def test_partial_segment_limits():
    rgba = np.array([[0.2, 0.1, 0.0, 0.0],     # emission without absorption
                     [0.5, 0.5, 0.5, 1.0],     # opaque
                     [0.1, 0.2, 0.3, 0.4]])
    out = partial_segment(rgba, 0.25)
    np.testing.assert_allclose(out[0], [0.05, 0.025, 0.0, 0.0])
    np.testing.assert_array_equal(out[1], [0.5, 0.5, 0.5, 1.0])
    np.testing.assert_array_equal(partial_segment(rgba, 1.0), rgba)
    assert not np.any(partial_segment(rgba, 0.0))
    assert np.all(np.isfinite(partial_segment(rgba, np.array([[0.0], [1e-12], [3.0]]))))
    assert partial_segment(rgba.astype(np.float32), 0.5).dtype == np.float32
    with pytest.raises(ValueError):
        partial_segment(rgba, -0.5)


def test_partial_segment_opacity_exact_on_real_tables():
    # opacity scales exactly; with float32 input the shrink of nearly opaque entries is
    # limited by float32 (documented), so compare on a float64 computation
    tf = ramp(8, extinction=2.0, seed=2)
    s = grid(32)
    base = segment_rgba(tf, s[:, None], s[None, :], 1.0)
    for r, bound in ((0.25, 0.06), (0.5, 0.06), (0.9, 0.02), (1.5, 0.1)):
        scaled = partial_segment(base, r)
        truth = segment_rgba(tf, s[:, None], s[None, :], r)
        assert np.abs(scaled[..., 3] - truth[..., 3]).max() <= 1e-12
        # colour keeps C/alpha: documented error table (extinction*d = 2 row) with margin
        assert np.abs(scaled[..., :3] - truth[..., :3]).max() <= bound


def test_length_stack_and_lookup_rule():
    tf = ramp(8, extinction=2.0, seed=7)
    n, d = 48, 1.0
    lengths = stack_lengths(d)
    np.testing.assert_allclose(lengths, d * np.sqrt(3) ** (np.arange(4) / 3))
    stack = build_table_stack(tf, lengths, n)
    assert stack.shape == (4, n, n, 4) and stack.dtype == np.float32
    for k in range(4):
        np.testing.assert_array_equal(stack[k], build_table(tf, lengths[k], n))
        np.testing.assert_allclose(lookup_length(stack, lengths, lengths[k]), stack[k],
                                   atol=1e-7)
    worst_ratio = worst_linear = 0.0
    for dq in (1.05, 1.25, 1.5, 1.7):
        truth = build_table(tf, dq, n)
        ratio = lookup_length(stack, lengths, dq, "ratio")
        linear = lookup_length(stack, lengths, dq, "linear")
        assert np.abs(ratio[..., 3] - truth[..., 3]).max() <= 2.5e-7  # opacity exact
        worst_ratio = max(worst_ratio, np.abs(ratio - truth).max())
        worst_linear = max(worst_linear, np.abs(linear - truth).max())
    assert worst_ratio <= 2e-4     # documented: ~1e-4 at extinction*d = 2
    assert worst_linear <= 5e-3    # documented: ~1e-3..2e-3
    assert worst_ratio < worst_linear
    # outside the stack: rescale of the nearest table (opacity still exact)
    truth = build_table(tf, 2.5, n)
    out = lookup_length(stack, lengths, 2.5)
    assert np.abs(out[..., 3] - truth[..., 3]).max() <= 2.5e-7


def test_length_bracket_and_validation():
    lengths = [1.0, 2.0, 4.0]
    assert length_bracket(lengths, 0.5) == (0, 0.0)
    assert length_bracket(lengths, 1.5) == (0, 0.5)
    assert length_bracket(lengths, 3.0) == (1, 0.5)
    assert length_bracket(lengths, 9.0) == (2, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        build_table_stack(ramp(3), [1.0, 1.0], 8)
    with pytest.raises(ValueError, match="> 0"):
        build_table_stack(ramp(3), [0.0, 1.0], 8)
    with pytest.raises(ValueError, match="rule"):
        lookup_length(np.zeros((3, 4, 4, 4)), lengths, 1.0, "cubic")
    with pytest.raises(ValueError, match="shape"):
        lookup_length(np.zeros((2, 4, 4, 4)), lengths, 1.0)


# ------------------------------------------------------------------ speed (smoke only)

def test_exact_1024_is_finite_and_agrees_with_256():
    tf = ramp(8)
    big = build_table(tf, 1.0, 1025)
    small = build_table(tf, 1.0, 257)
    assert np.all(np.isfinite(big))
    np.testing.assert_allclose(big[::4, ::4], small, atol=1e-6)




def test_methods_accept_the_panels_ids():
    """One vocabulary: ``EXACT``/``INTEGRAL`` as the panel saves them give the same tables."""
    tf = ramp(5)
    np.testing.assert_array_equal(build_table(tf, 0.5, 16, "EXACT"), build_table(tf, 0.5, 16))
    np.testing.assert_array_equal(build_table(tf, 0.5, 16, "Integral"),
                                  build_table(tf, 0.5, 16, "integral"))
    with pytest.raises(ValueError, match="method"):
        build_table(tf, 0.5, 16, "fast")

# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for core.table_plan: table size and layer count chosen by measured error and bake
cost (bpy-free). Tolerances are stated at each assertion."""

import numpy as np
import pytest

from preintegrated_volumes.core import table_plan
from preintegrated_volumes.core.fields import random_high_frequency_ramp
from preintegrated_volumes.core.preintegration import build_table, lookup_length, segment_rgba
from preintegrated_volumes.core.transfer import TransferFunction

FIRE = ([0.0, 0.2, 0.34, 0.36, 0.38, 0.5, 0.6, 0.62, 0.64, 0.8, 1.0],
        [(0.0, 0.0, 0.0, 0.0), (0.02, 0.02, 0.03, 0.03), (0.3, 0.02, 0.0, 0.05),
         (1.0, 0.25, 0.02, 0.9), (0.3, 0.02, 0.0, 0.05), (0.5, 0.05, 0.01, 0.1),
         (1.0, 0.4, 0.05, 0.2), (1.0, 0.8, 0.2, 1.0), (1.0, 0.5, 0.05, 0.25),
         (1.0, 0.85, 0.4, 0.6), (1.0, 1.0, 0.9, 1.0)])


def two_stop(extinction=6.0):
    return TransferFunction.from_ramp([0.0, 1.0], [(0, 0, 0, 0), (1, 1, 1, 1)],
                                      extinction=extinction)


def fire(extinction=6.0):
    return TransferFunction.from_ramp(*FIRE, extinction=extinction)


def lookup_rms(tf, table, length, count=4000, seed=11):
    """Independent check: bilinear lookups of a built table at fresh random segments against
    direct integrals, RMS relative to the peak (the measure table_plan states)."""
    rng = np.random.default_rng(seed)
    sf, sb = rng.random(count), rng.random(count)
    n = table.shape[0]
    x, y = sf * (n - 1), sb * (n - 1)
    i = np.clip(np.floor(x).astype(int), 0, n - 2)
    j = np.clip(np.floor(y).astype(int), 0, n - 2)
    fx, fy = (x - i)[:, None], (y - j)[:, None]
    t = table.astype(np.float64)
    estimate = ((1 - fx) * ((1 - fy) * t[i, j] + fy * t[i, j + 1])
                + fx * ((1 - fy) * t[i + 1, j] + fy * t[i + 1, j + 1]))
    exact = segment_rgba(tf, sf, sb, length)
    return float(np.sqrt(np.mean((np.abs(estimate - exact).max(axis=1) / exact.max()) ** 2)))


def test_smooth_ramps_get_small_tables_and_sharp_ones_larger():
    assert table_plan.choose_table(two_stop(), 0.02, 0.04).size == 64
    sharp = table_plan.choose_table(fire(), 0.02, 0.04)
    assert sharp.size >= 256 and sharp.size_error <= table_plan.TABLE_ERROR_BOUND


@pytest.mark.parametrize("ramp", [two_stop, fire,
                                  lambda: TransferFunction.from_ramp(
                                      *random_high_frequency_ramp(0), extinction=4.0)])
def test_chosen_size_is_the_smallest_within_the_bound(ramp):
    tf = ramp()
    choice = table_plan.choose_table(tf, 0.05, 0.1)
    sf, sb = table_plan.sample_segments(tf)
    assert choice.size_error <= table_plan.TABLE_ERROR_BOUND and not choice.capped
    if choice.size > table_plan.SIZES[0]:
        smaller = table_plan.bilinear_errors(tf, 0.05, [choice.size // 2], sf, sb)[0]
        assert smaller > table_plan.TABLE_ERROR_BOUND
    # the measured figure is representative: fresh random segments on the built table
    # (uniform, so away from the knots they are easier) stay within 2x the bound
    table = build_table(tf, 0.05, choice.size)
    assert lookup_rms(tf, table, 0.05) <= 2.0 * table_plan.TABLE_ERROR_BOUND


def test_bake_budget_caps_the_size_and_says_so():
    shell = TransferFunction.from_ramp([0, 0.5, 0.502, 0.504, 1],
                                       [(0, 0, 0, 0), (0, 0, 0, 0), (1, 0.5, 0.2, 1),
                                        (0, 0, 0, 0), (0, 0, 0, 0)], extinction=6.0)
    free = table_plan.choose_table(shell, 0.02, 0.04, budget=1e9)
    capped = table_plan.choose_table(shell, 0.02, 0.04, budget=1e-6)
    assert capped.size == table_plan.SIZES[0] and capped.capped
    assert capped.size < free.size and capped.count == 1


def test_layer_count_follows_the_optical_depth_and_meets_the_bound():
    thin = table_plan.choose_table(fire(extinction=1.0), 0.02, 0.04, size=64, budget=1e9)
    dense = table_plan.choose_table(fire(extinction=400.0), 0.02, 0.04, size=64, budget=1e9)
    assert thin.count < dense.count
    for tf, choice in ((fire(extinction=1.0), thin), (fire(extinction=400.0), dense)):
        assert choice.layer_error <= table_plan.TABLE_ERROR_BOUND
        # CPU reference of the shader's rule between the layers, at a length in the range
        stack = np.stack([build_table(tf, length, 64) for length in choice.lengths])
        length = 0.5 * (choice.lengths[0] + choice.lengths[-1]) + 1e-4
        direct = build_table(tf, length, 64).astype(np.float64)
        served = lookup_length(stack, choice.lengths, length).astype(np.float64)
        relative = np.abs(served - direct).max(axis=-1) / direct.max()
        assert np.sqrt(np.mean(relative ** 2)) <= 2.0 * table_plan.TABLE_ERROR_BOUND


def test_a_set_size_is_kept_and_measured():
    choice = table_plan.choose_table(fire(), 0.02, 0.04, size=64)
    assert choice.size == 64 and choice.size_error > table_plan.TABLE_ERROR_BOUND


def test_one_length_means_one_layer():
    choice = table_plan.choose_table(fire(), 0.03, 0.03)
    assert choice.lengths == (0.03,) and choice.layer_error == 0.0


@pytest.mark.parametrize("first, last", [(0.0, 1.0), (float("nan"), 1.0), (0.2, 0.1)])
def test_bad_lengths_raise(first, last):
    with pytest.raises(ValueError):
        table_plan.choose_table(fire(), first, last)


def test_choice_cache_measures_once():
    cache = table_plan.ChoiceCache(capacity=2)
    tf = fire()
    first = cache.choose(tf, 0.02, 0.04, None, "exact")
    assert cache.choose(tf, 0.02, 0.04, None, "exact") is first
    assert cache.get(tf, 0.02, 0.04, None, "exact") is first
    cache.choose(two_stop(), 0.02, 0.04, None, "exact")
    cache.choose(two_stop(2.0), 0.02, 0.04, None, "exact")     # capacity: oldest dropped
    assert cache.get(tf, 0.02, 0.04, None, "exact") is None


def test_segment_rgba_takes_one_length_per_segment():
    tf = fire()
    sf, sb = np.random.default_rng(2).random((2, 50))
    lengths = np.linspace(0.01, 0.3, 50)
    batched = segment_rgba(tf, sf, sb, lengths)
    single = np.array([segment_rgba(tf, a, b, d) for a, b, d in zip(sf, sb, lengths)])
    np.testing.assert_array_equal(batched, single)
    sf[3] = sb[3]                                     # the homogeneous diagonal too
    np.testing.assert_array_equal(segment_rgba(tf, sf, sb, lengths)[3],
                                  segment_rgba(tf, sf[3], sb[3], lengths[3]))
    with pytest.raises(ValueError):
        segment_rgba(tf, sf, sb, lengths, method="integral")
    with pytest.raises(ValueError):
        segment_rgba(tf, sf, sb, -lengths)


def test_nearest_layer_rule_is_measured_as_the_split_ray_caster_uses_it():
    """The split ray caster rescales the nearest layer instead of blending two: that rule is
    less accurate, so it needs at least as many layers, and its measured error is that of
    the nearest layer rescaled (checked against a direct integral at a bracket's middle)."""
    tf = fire(extinction=30.0)
    sf, sb = table_plan.sample_segments(tf)
    ratio, nearest = (table_plan.layer_errors(tf, 0.02, 0.04, [2, 3], sf, sb, rule)
                      for rule in ("ratio", "nearest"))
    assert nearest[0] > ratio[0] and nearest[1] > ratio[1]
    choice = table_plan.choose_table(tf, 0.02, 0.04, size=64, rule="nearest", budget=1e9)
    assert choice.layer_error <= table_plan.TABLE_ERROR_BOUND
    assert choice.count >= table_plan.choose_table(tf, 0.02, 0.04, size=64, budget=1e9).count
    with pytest.raises(ValueError):
        table_plan.layer_errors(tf, 0.02, 0.04, [2], sf, sb, "blend")

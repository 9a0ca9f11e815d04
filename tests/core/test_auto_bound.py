# SPDX-License-Identifier: GPL-3.0-or-later
"""Auto's "about a second" holds for any legal ramp: the work of planning and baking is
bounded (knots per transfer function, segments the planner evaluates), the error reached
when the knot budget bites is stated, and planning stops when a newer request replaces it,
like the bake. Times are in ``make bench`` (bench/bench_planning.py), not here."""

import numpy as np
import pytest

from preintegrated_volumes.core import table_plan
from preintegrated_volumes.core.table_cache import TableBaker
from preintegrated_volumes.core.colorramp import MAX_KNOT_INTERVALS, blender_ramp_evaluate
from preintegrated_volumes.core.transfer import TransferFunction

# The ramp: a legal 4-stop EASE ramp, 12 289 knots at extinction 1e4 and 1e9.
EASE4 = ([0.0, 0.3, 0.7, 1.0],
         [(0.0, 0.0, 0.0, 0.0), (1.0, 0.5, 0.2, 0.6), (0.2, 0.4, 1.0, 0.1), (1.0, 1.0, 1.0, 1.0)])


def alternating(stops=32, seed=3):
    """The most a ramp asks for: 32 stops (Blender's limit), alpha alternating 0 and 1."""
    rng = np.random.default_rng(seed)
    return (np.linspace(0.0, 1.0, stops),
            [(*rng.random(3), float(i % 2)) for i in range(stops)])


RAMPS = [(EASE4, "EASE", "RGB", 1e4), (EASE4, "EASE", "RGB", 1e9),
         (alternating(), "EASE", "RGB", 1e9), (alternating(), "CARDINAL", "RGB", 3e38),
         (alternating(), "B_SPLINE", "RGB", 1.0), (alternating(), "LINEAR", "HSV", 3e38),
         (alternating(), "LINEAR", "HSL", 1e4)]


def _tf(ramp, interpolation, colour_mode, extinction, **kwargs):
    return TransferFunction.from_ramp(*ramp, interpolation, extinction=extinction,
                                      color_mode=colour_mode, hue_interpolation="FAR",
                                      **kwargs)


@pytest.mark.parametrize("ramp, interpolation, colour_mode, extinction", RAMPS)
def test_any_legal_ramp_fits_the_knot_budget_within_its_stated_error(
        ramp, interpolation, colour_mode, extinction):
    tf = _tf(ramp, interpolation, colour_mode, extinction)
    assert tf.knots.size - 1 <= MAX_KNOT_INTERVALS
    s = np.linspace(0.0, 1.0, 100001)
    error = np.abs(tf.classify(s) - blender_ramp_evaluate(
        *ramp, interpolation, s, colour_mode, "FAR")).max(axis=0)
    # what it states (HSV/HSL: Blender's float32 blending of alpha adds up to 2e-6)
    slack = 1e-12 if colour_mode == "RGB" else 2e-6
    assert error[:3].max() <= tf.sampling_error * 1.001 + slack
    assert error[3] <= tf.alpha_error * 1.001 + slack
    assert tf.optical_depth_error == pytest.approx(extinction * tf.alpha_error)


def test_the_budget_bites_only_where_the_tolerance_needs_more_knots():
    """Below the budget nothing changes (same knots as without one); above it the ramp is
    limited, says so, and the error stays that of ~1000 chords (the issue's ramp: 12 289
    knots -> at most 1025, colour within 2e-5, alpha within 1e-5)."""
    low = _tf(EASE4, "EASE", "RGB", 1.0)
    unlimited = _tf(EASE4, "EASE", "RGB", 1.0, max_intervals=None)
    np.testing.assert_array_equal(low.knots, unlimited.knots)
    assert not low.knot_limited
    high = _tf(EASE4, "EASE", "RGB", 1e4)
    assert _tf(EASE4, "EASE", "RGB", 1e4, max_intervals=None).knots.size == 12289
    assert high.knot_limited and high.knots.size <= MAX_KNOT_INTERVALS + 1
    assert high.sampling_error <= 2e-5 and high.alpha_error <= 1e-5


def _counting(monkeypatch):
    """Segments table_plan evaluates, in calls."""
    seen = []
    real = table_plan.segment_rgba

    def counted(tf, sf, sb, length, *args, **kwargs):
        seen.append(np.broadcast(np.asarray(sf), np.asarray(sb), np.asarray(length)).size)
        return real(tf, sf, sb, length, *args, **kwargs)
    monkeypatch.setattr(table_plan, "segment_rgba", counted)
    return seen


# Every segment the planner can evaluate: the exact values, four corners per sample for each
# size, and per layer count its layers and bracket midpoints.
PLAN_SEGMENTS = table_plan.SAMPLE_COUNT * (
    1 + 4 * len(table_plan.SIZES)
    + sum(2 * c - 1 + (c == 1) for c in range(1, table_plan.MAX_LAYERS + 1)))


@pytest.mark.parametrize("ramp, interpolation, colour_mode, extinction", RAMPS[:3])
def test_planning_work_is_bounded_whatever_the_ramp(monkeypatch, ramp, interpolation,
                                                    colour_mode, extinction):
    """Planning evaluates at most PLAN_SEGMENTS segments, each crossing at most the knot
    budget: its work has a bound independent of the ramp."""
    tf = _tf(ramp, interpolation, colour_mode, extinction)
    assert tf.knots.size - 1 <= MAX_KNOT_INTERVALS
    seen = _counting(monkeypatch)
    choice = table_plan.choose_table(tf, 0.02, 0.06, rule="nearest")
    assert 0 < sum(seen) <= PLAN_SEGMENTS
    assert choice.predicted_seconds <= table_plan.BAKE_BUDGET_SECONDS or choice.size == 64


def test_planning_stops_when_cancelled(monkeypatch):
    """Planning checks its cancel flag between its evaluations: cancelled before it starts
    it evaluates nothing; cancelled after the first evaluation it stops there."""
    tf = _tf(EASE4, "EASE", "RGB", 1e4)
    seen = _counting(monkeypatch)
    with pytest.raises(table_plan.Cancelled):
        table_plan.choose_table(tf, 0.02, 0.06, cancelled=lambda: True)
    assert seen == []
    with pytest.raises(table_plan.Cancelled):
        table_plan.choose_table(tf, 0.02, 0.06, cancelled=lambda: len(seen) >= 1)
    assert len(seen) == 1
    whole = len(seen)
    seen.clear()
    table_plan.choose_table(tf, 0.02, 0.06)
    assert len(seen) > whole


def test_a_newer_request_cancels_the_planning_of_the_running_one(monkeypatch):
    """On the baker's worker: a request replaced while it is still being planned stops
    planning at the next check, keeps no choice and bakes nothing; the newer one is made."""
    baker = TableBaker()
    slow = _tf(EASE4, "EASE", "RGB", 1e4)
    real = table_plan.segment_rgba
    requests = {}
    seen = []

    def replaced_while_planning(tf, *args, **kwargs):
        seen.append(tf)
        if tf is slow and "second" not in requests:   # a newer edit arrives now
            requests["second"] = baker.submit("v", _tf(EASE4, "LINEAR", "RGB", 2.0),
                                              0.02, 0.06, 64, "exact")
        return real(tf, *args, **kwargs)

    monkeypatch.setattr(table_plan, "segment_rgba", replaced_while_planning)
    first = baker.submit("v", slow, 0.02, 0.06, None, "exact")
    assert baker.wait_idle(60.0)
    second = requests["second"]
    assert first.cancelled and first.done.is_set() and first.error is None
    assert seen.count(slow) == 1                        # stopped at the next check
    assert baker.choices.get(slow, 0.02, 0.06, None, "exact") is None
    assert first.key is None or baker.cache.get(first.key) is None
    assert baker.cache.get(second.key) is not None
    baker.stop()

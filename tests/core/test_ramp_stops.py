# SPDX-License-Identifier: GPL-3.0-or-later
"""core.ramp_stops: the one rule for what a Blender ColorRamp can hold (at most 32 stops,
finite, positions in [0, 1] in order), and reducing a long piecewise-linear ramp (a colour
map of 256 entries) to 32 stops with an error bound that is exact (checked by sampling)."""

import numpy as np
import pytest

from preintegrated_volumes.core import ramp_stops


def _linear(positions, rgba, s):
    """A LINEAR ColorRamp's value at ``s`` (held before the first and after the last stop)."""
    positions, rgba = np.asarray(positions), np.asarray(rgba)
    return np.stack([np.interp(s, positions, rgba[:, c]) for c in range(4)], axis=-1)


def test_a_ramp_blender_can_hold_passes_normalised():
    positions, rgba, interpolation = ramp_stops.check_stops(
        np.linspace(0.0, 1.0, 32), np.ones((32, 4)), "EASE")
    assert len(positions) == 32 and interpolation == "EASE"
    assert all(isinstance(p, float) for p in positions)
    assert all(isinstance(c, tuple) and len(c) == 4 for c in rgba)


@pytest.mark.parametrize("positions, rgba, interpolation, message", [
    (np.linspace(0, 1, 33), np.ones((33, 4)), "LINEAR", "33 stops; a ColorRamp holds at most 32"),
    ([], [], "LINEAR", "at least one stop"),
    ([0.0, 1.5], np.ones((2, 4)), "LINEAR", "positions[1]: 1.5 is outside [0, 1]"),
    ([0.0, float("nan")], np.ones((2, 4)), "LINEAR", "positions[1]: nan"),
    ([0.6, 0.2], np.ones((2, 4)), "LINEAR", "must not decrease"),
    ([0.0, 1.0], [(1, 1, 1, 1), (1, 1, 1)], "LINEAR", "colours[1]: must be a list of 4"),
    ([0.0, 1.0], [(1, 1, 1, 1), (1, float("inf"), 1, 1)], "LINEAR", "colours[1][1]: inf is not a finite"),
    ([0.0, 1.0], [(1, 1, 1, 1), (1, 1e39, 1, 1)], "LINEAR", "float32"),
    ([0.0, 1.0], [(1, 1, 1, 1), (1, "red", 1, 1)], "LINEAR", "colours[1][1]: must be a number"),
    ([0.0, 1.0], np.ones((2, 4)), "SMOOTH", "interpolation: 'SMOOTH' is not one of"),
    ([0.0, 1.0], np.ones((3, 4)), "LINEAR", "one colour per position (2), got 3"),
])
def test_a_ramp_blender_cannot_hold_is_refused_naming_the_problem(positions, rgba,
                                                                  interpolation, message):
    with pytest.raises(ValueError, match="ramp") as caught:
        ramp_stops.check_stops(positions, rgba, interpolation)
    assert message in str(caught.value), str(caught.value)


def _colour_map(count):
    """A smooth colour map sampled at ``count`` stops (as a 256-entry LUT arrives)."""
    s = np.linspace(0.0, 1.0, count)
    rgba = np.stack([0.5 + 0.5 * np.sin(6 * s), s ** 2, 1 - s, np.sqrt(s)], axis=-1)
    return s, rgba


def test_a_long_ramp_is_reduced_within_its_stated_bound():
    """256 stops -> 32; the stated error is what dense sampling of both ramps measures (the
    two piecewise-linear curves differ most at a stop of the original): within 1e-12 of it,
    and small for a smooth map (4.0e-3 measured; the test bounds it at 5e-3)."""
    positions, rgba = _colour_map(256)
    kept_p, kept_rgba, error = ramp_stops.reduce_stops(positions, rgba)
    assert len(kept_p) == ramp_stops.MAX_STOPS
    assert kept_p[0] == 0.0 and kept_p[-1] == 1.0
    ramp_stops.check_stops(kept_p, kept_rgba)           # Blender can hold it
    s = np.unique(np.concatenate([np.linspace(0, 1, 100001), positions]))
    measured = np.abs(_linear(kept_p, kept_rgba, s) - _linear(positions, rgba, s)).max()
    assert measured <= error + 1e-12 and measured >= error - 1e-12
    assert error < 5e-3, error
    fewer_p, _rgba, fewer_error = ramp_stops.reduce_stops(positions, rgba, max_stops=8)
    assert len(fewer_p) == 8 and fewer_error > error


def test_reducing_keeps_jumps_and_leaves_a_short_ramp_alone():
    """A jump (two stops at one position) is kept as a jump; a ramp of 32 or fewer stops
    comes back unchanged with error 0."""
    s = np.linspace(0.0, 1.0, 60)
    positions = np.concatenate([s[s < 0.5], [0.5, 0.5], s[s > 0.5]])
    rgba = np.where(positions[:, None] < 0.5, 0.2, 0.9) * np.ones((62, 4))
    left = np.searchsorted(positions, 0.5)
    rgba[left], rgba[left + 1] = 0.2, 0.9           # the jump: 0.2 up to 0.5, 0.9 after
    kept_p, kept_rgba, error = ramp_stops.reduce_stops(positions, rgba)
    assert len(kept_p) <= 32 and error < 1e-12
    kept_p, kept_rgba = np.asarray(kept_p), np.asarray(kept_rgba)
    assert np.count_nonzero(kept_p == 0.5) == 2
    short_p, short_rgba = [0.0, 0.3, 1.0], [(0, 0, 0, 0), (1, 0, 0, 0.5), (1, 1, 1, 1)]
    assert ramp_stops.reduce_stops(short_p, short_rgba) == (short_p, [tuple(map(float, c))
                                                                      for c in short_rgba], 0.0)


def test_only_linear_ramps_are_reduced_and_huge_inputs_refused():
    positions, rgba = _colour_map(64)
    with pytest.raises(ValueError, match="only LINEAR"):
        ramp_stops.reduce_stops(positions, rgba, interpolation="EASE")
    with pytest.raises(ValueError, match="at most 65536"):
        ramp_stops.reduce_stops(np.linspace(0, 1, 70000), np.ones((70000, 4)))
    with pytest.raises(ValueError, match="max_stops"):
        ramp_stops.reduce_stops(positions, rgba, max_stops=1)

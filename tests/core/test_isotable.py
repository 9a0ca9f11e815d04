# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for core.isotable: first isosurface crossed per segment (paper §5.3), bpy-free."""

import numpy as np
import pytest

from preintegrated_volumes.core.isotable import IsoTable, build_iso_table, first_crossing


def grid(n):
    return np.arange(n) / (n - 1)


def brute_first(isovalues, sf, sb):
    """Reference by looping: front-closed, back-open interval in ray order."""
    best, best_key = -1, None
    for i, v in enumerate(isovalues):
        if sb > sf and sf <= v < sb:
            key = v          # ascending: smallest first
        elif sb < sf and sb < v <= sf:
            key = -v         # descending: largest first
        else:
            continue
        if best_key is None or key < best_key:  # strict: equal values keep the first listed
            best, best_key = i, key
    return best


def test_layout_and_dtypes():
    table = build_iso_table([0.3, 0.7], [[1, 0, 0], [0, 1, 0]], [1.0, 0.5], 64)
    assert isinstance(table, IsoTable)
    assert table.colour_opacity.shape == (64, 64, 4) and table.colour_opacity.dtype == np.float32
    assert table.weight.shape == (64, 64) and table.weight.dtype == np.float32
    assert table.surface.shape == (64, 64) and table.surface.dtype == np.int16
    rgba, weight = table.packed()
    assert rgba is table.colour_opacity and weight is table.weight


def test_matches_brute_force_for_many_isovalues():
    rng = np.random.default_rng(0)
    iso = rng.random(9)
    colours = rng.random((9, 3))
    opac = rng.random(9)
    n = 48
    table = build_iso_table(iso, colours, opac, n)
    s = grid(n)
    for i_f in range(n):
        for i_b in range(n):
            want = brute_first(iso, s[i_f], s[i_b])
            assert table.surface[i_f, i_b] == want
            if want < 0:
                assert not np.any(table.colour_opacity[i_f, i_b])
                assert table.weight[i_f, i_b] == 0.0
            else:
                np.testing.assert_allclose(table.colour_opacity[i_f, i_b],
                                           np.append(colours[want], opac[want]), rtol=1e-7)
                ip = (iso[want] - s[i_f]) / (s[i_b] - s[i_f])
                assert abs(table.weight[i_f, i_b] - ip) <= 1e-7  # float32 storage


def test_ip_is_half_open_and_zero_without_hit():
    rng = np.random.default_rng(1)
    table = build_iso_table(rng.random(20), rng.random((20, 3)), rng.random(20), 128)
    hit = table.surface >= 0
    assert np.all((table.weight[hit] >= 0.0) & (table.weight[hit] < 1.0))
    assert np.all(table.weight[~hit] == 0.0)
    assert not np.any(np.diagonal(table.surface) >= 0)  # sf == sb: no crossing


def contact_episodes(path_s, iso):
    """Connected pieces of {t: s(t) = iso} along a piecewise-linear ray: interior crossings
    of a segment, plus maximal runs of consecutive samples lying on the isovalue."""
    count = 0
    on = [abs(x - iso) < 1e-12 for x in path_s]
    for a, b in zip(path_s[:-1], path_s[1:]):
        if min(a, b) < iso < max(a, b):
            count += 1
    count += sum(1 for i, o in enumerate(on) if o and (i == 0 or not on[i - 1]))
    return count


def test_surface_on_a_sample_is_hit_once():
    """Isovalues exactly on table samples.  March random rays over grid samples (monotone
    runs, turns, plateaus): the table reports exactly one hit per contact with a surface --
    never two for a surface sitting on the sample shared by consecutive segments."""
    n = 33
    s = grid(n)
    iso_idx = [8, 16, 24]
    iso = s[iso_idx]
    table = build_iso_table(iso, np.ones((3, 3)), np.ones(3), n)
    rng = np.random.default_rng(2)
    checked = 0
    while checked < 300:
        steps = rng.integers(-3, 4, size=40)  # |step| <= 3 < iso spacing: one iso per segment
        path = np.clip(np.cumsum(np.concatenate([[rng.integers(0, n)], steps])), 0, n - 1)
        if path[-1] in iso_idx:  # a contact at the very last sample has no segment after it
            continue
        hits = sum(int(table.surface[a, b] >= 0) for a, b in zip(path[:-1], path[1:]))
        assert hits == sum(contact_episodes(s[path], v) for v in iso)
        checked += 1
    # a monotone ray through all samples sees each surface exactly once
    up = [table.surface[i, i + 1] for i in range(n - 1)]
    assert sorted(x for x in up if x >= 0) == [0, 1, 2]
    down = [table.surface[i + 1, i] for i in range(n - 1)]
    assert sorted(x for x in down if x >= 0) == [0, 1, 2]
    # the segment that starts on the surface is the one that hits it (front-closed)
    assert table.surface[8, 9] == 0 and table.surface[7, 8] == -1
    assert table.surface[8, 7] == 0 and table.surface[9, 8] == -1
    assert table.weight[8, 9] == 0.0


def test_first_in_ray_order_and_duplicates():
    table = build_iso_table([0.6, 0.2, 0.6, 0.4], np.eye(4)[:, :3], [0.1, 0.2, 0.3, 0.4], 11)
    i0, i1 = 0, 10                  # 0 -> 1: first is 0.2
    assert table.surface[i0, i1] == 1
    assert table.surface[i1, i0] == 0  # 1 -> 0: first is 0.6, the first listed of the two
    assert abs(table.weight[i0, i1] - 0.2) < 1e-7
    assert abs(table.weight[i1, i0] - 0.4) < 1e-7
    idx, ip = first_crossing([0.6, 0.2, 0.6, 0.4], np.array([0.5]), np.array([0.7]))
    assert idx[0] == 0 and abs(ip[0] - 0.5) < 1e-12


def test_no_isovalues_and_many_isovalues():
    empty = build_iso_table([], np.zeros((0, 3)), [], 16)
    assert not np.any(empty.colour_opacity) and np.all(empty.surface == -1)
    many = build_iso_table(np.linspace(0.001, 0.999, 500), np.ones((500, 3)), 0.5, 64)
    assert np.all(many.surface[np.triu_indices(64, 1)] >= 0)  # every segment crosses one
    np.testing.assert_array_equal(many.colour_opacity[0, 63], [1, 1, 1, 0.5])


@pytest.mark.parametrize("args, message", [
    (([0.5], [[1, 0]], [1.0], 8), "colours"),
    (([0.5, 0.6], [[1, 0, 0], [1, 0, 0]], [1.0, 0.5, 0.2], 8), "opacities"),
    (([1.5], [[1, 0, 0]], [1.0], 8), r"\[0, 1\]"),
    (([np.nan], [[1, 0, 0]], [1.0], 8), "NaN"),
    (([0.5], [[1, -1, 0]], [1.0], 8), "colours"),
    (([0.5], [[1, 0, 0]], [1.5], 8), "opacities"),
    (([0.5], [[1, 0, 0]], [1.0], 1), "size"),
    (([0.5], [[1, 0, 0]], [1.0], 8.0), "size"),
])
def test_validation(args, message):
    with pytest.raises(ValueError, match=message):
        build_iso_table(*args)

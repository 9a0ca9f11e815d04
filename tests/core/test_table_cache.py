# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for core.table_cache: one cache of table stacks, local updates, and the baking
thread that keeps bakes off the draw path (bpy-free). Tables are compared bit for bit."""

import threading
import time

import numpy as np
import pytest

from preintegrated_volumes.core import preintegration, table_cache
from preintegrated_volumes.core.fields import random_high_frequency_ramp
from preintegrated_volumes.core.preintegration import build_table
from preintegrated_volumes.core.table_cache import TableBaker, TableCache, TableKey, bake_stack
from preintegrated_volumes.core.transfer import TransferFunction

from test_table_plan import FIRE, fire


def edited_fire(colour=(0.5, 0.85, 0.4, 0.6), stop=9):
    rgba = [list(c) for c in FIRE[1]]
    rgba[stop] = colour
    return TransferFunction.from_ramp(FIRE[0], rgba, extinction=6.0)


def reference_stack(tf, key):
    return np.stack([build_table(tf, length, key.size, key.method) for length in key.lengths])


def test_keys_say_what_a_stack_depends_on():
    a = TableKey.of(fire(), 64, "EXACT", [0.02, 0.04])
    assert a == TableKey.of(fire(), 64, "exact", (0.0200000000001, 0.04))
    assert a != TableKey.of(edited_fire(), 64, "exact", (0.02, 0.04))
    assert a != TableKey.of(fire(), 64, "integral", (0.02, 0.04))
    assert a.nbytes == 2 * 64 * 64 * 16


@pytest.mark.parametrize("method", ["exact", "integral"])
def test_baked_stack_is_the_built_tables(method):
    key = TableKey.of(fire(), 64, method, (0.02, 0.03, 0.04))
    fractions = []
    stack = bake_stack(fire(), key, progress=fractions.append)
    np.testing.assert_array_equal(stack, reference_stack(fire(), key))
    assert fractions == sorted(fractions) and fractions[-1] == 1.0


def test_narrow_edits_update_locally_and_wide_ones_rebuild(monkeypatch):
    key = TableKey.of(fire(), 128, "exact", (0.02, 0.04))
    base = bake_stack(fire(), key)
    calls = []
    original = preintegration.update_table
    monkeypatch.setattr(preintegration, "update_table",
                        lambda *a, **k: calls.append(a[3:5]) or original(*a, **k))
    narrow = edited_fire(stop=10)                      # changes 0.8..1 only
    assert table_cache.affected_area(128, narrow.changed_range(fire())) <= \
        table_cache.LOCAL_UPDATE_MAX_AREA
    new_key = TableKey.of(narrow, 128, "exact", key.lengths)
    stack = bake_stack(narrow, new_key, base=base, base_tf=fire())
    np.testing.assert_array_equal(stack, reference_stack(narrow, new_key))
    assert len(calls) == 2
    calls.clear()
    wide = fire(extinction=7.0)                        # another extinction: every entry
    assert table_cache.affected_area(128, wide.changed_range(fire())) > \
        table_cache.LOCAL_UPDATE_MAX_AREA
    new_key = TableKey.of(wide, 128, "exact", key.lengths)
    stack = bake_stack(wide, new_key, base=base, base_tf=fire())
    np.testing.assert_array_equal(stack, reference_stack(wide, new_key))
    assert calls == []
    assert base.flags.writeable                        # the base itself is never edited
    np.testing.assert_array_equal(base, reference_stack(fire(), key))


def test_cache_drops_least_recently_used_past_its_budget():
    cache = TableCache(max_bytes=3 * 64 * 64 * 16)
    keys = [TableKey.of(fire(), 64, "exact", (0.01 * (i + 1),)) for i in range(4)]
    for key in keys[:3]:
        cache.put(key, np.zeros((1, 64, 64, 4), np.float32))
    cache.get(keys[0])                                 # used: keys[1] is now the oldest
    cache.put(keys[3], np.zeros((1, 64, 64, 4), np.float32))
    assert cache.get(keys[1]) is None and cache.get(keys[0]) is not None
    assert cache.nbytes() == 3 * 64 * 64 * 16
    assert not cache.get(keys[0]).flags.writeable      # shared: read-only


def test_baker_bakes_off_the_calling_thread_and_stops():
    baker = TableBaker()
    request = baker.submit("v", fire(), 0.02, 0.04, None, "EXACT")
    assert not request.done.is_set()                   # submit returns before the bake
    assert baker.wait_idle(30.0) and request.done.is_set()
    stack = baker.cache.get(request.key)
    np.testing.assert_array_equal(stack, reference_stack(fire(), request.key))
    key, same, choice = baker.bake_now("v", fire(), 0.02, 0.04, None, "exact")
    assert key == request.key and same is stack and choice.size == key.size
    assert baker.bake_ms[key] > 0.0
    baker.stop()
    assert not any(t.name == "PIV table baker" for t in threading.enumerate())


def test_a_newer_request_cancels_the_running_one():
    slow = TransferFunction.from_ramp(*random_high_frequency_ramp(1, 32), extinction=40.0)
    baker = TableBaker()
    first = baker.submit("v", slow, 0.02, 0.04, 1024, "exact")
    deadline = time.monotonic() + 10.0
    while baker.progress("v") in (None, 0.0) and time.monotonic() < deadline:
        time.sleep(0.005)                              # it has started baking
    second = baker.submit("v", fire(), 0.02, 0.04, 64, "exact")
    assert first.cancelled and baker.wait_idle(30.0)
    assert baker.cache.get(first.key) is None          # dropped half way
    assert baker.cache.get(second.key) is not None
    baker.stop()


def test_delayed_requests_wait_for_the_edit_to_settle_and_errors_are_kept():
    baker = TableBaker()
    request = baker.submit("v", fire(), 0.02, 0.04, 64, "exact", delay=0.3)
    time.sleep(0.1)
    assert not request.done.is_set() and baker.progress("v") == 0.0
    assert request.done.wait(10.0)
    bad = baker.submit("w", fire(), 0.0, 0.04, 64, "exact")   # a zero length
    assert bad.done.wait(10.0) and "table bake failed" in baker.error("w")
    baker.stop()


def test_ready_never_measures_or_bakes():
    """The draw path's question: None until the request is chosen and baked, then exactly
    what bake_now returns."""
    baker = TableBaker()
    assert baker.ready(fire(), 0.02, 0.04, 64, "EXACT") is None
    assert len(baker.cache) == 0 and baker.choices.get(fire(), 0.02, 0.04, 64, "exact") is None
    key, stack, choice = baker.bake_now("v", fire(), 0.02, 0.04, 64, "EXACT")
    ready = baker.ready(fire(), 0.02, 0.04, 64, "EXACT")
    assert ready[0] == key and ready[1] is stack and ready[2] is choice
    baker.stop()

# SPDX-License-Identifier: GPL-3.0-or-later
"""How large a pre-integration table stack must be: size and layer count chosen by the error
they cause and by what they cost to bake (bpy-free).

The renderer looks a segment up in a table of ``N x N`` entries with bilinear filtering, and
serves segment lengths between the layers of a short stack by the ratio rule of
:func:`core.preintegration.lookup_length` (lengths beyond the last layer are rescaled from it
by the partial-segment rule). Both approximations are measured here against direct segment
integrals (:func:`core.preintegration.segment_rgba`) at a fixed set of sample segments:

- half of them uniform over ``(sf, sb)``, half with one end within half a percent of a knot of
  the transfer function, where the table's kinks are (bilinear filtering is worst there);
- the error of one sample is its largest channel difference divided by the largest value any
  sample reaches (the table's peak), so the figure is relative and independent of extinction;
- a candidate passes when the root mean square of those errors is within ``TABLE_ERROR_BOUND``.

Under the bound the table's share of an image's RMSE stays well below what the ray's
sampling causes at one sample per voxel (~5e-3 on the benchmark field). The smallest passing
size of ``SIZES`` is taken, capped so that the predicted exact bake of the whole stack stays
within ``BAKE_BUDGET_SECONDS``; then the fewest layers that pass over the length range (a
capped choice says so). The prediction is a fixed cost model, not a timing, so the same
scene chooses the same tables on every machine and every frame of a farm render:
``COST_PER_ENTRY_SECONDS * N^2 * layers * (1 + intervals / 40)``, fitted to exact bakes of
2 to 256 stops at 128² and 256² on the 2-core reference machine (within ~2x either way;
2.4x under at 64² and 1024 intervals, where the bake's loop over intervals dominates).

Planning itself is bounded: sizes and then layer counts are measured in ascending order,
each at ``SAMPLE_COUNT`` segments, and no further than the first that passes, and a ramp
has at most ``core.colorramp.MAX_KNOT_INTERVALS`` knot intervals; :func:`choose_table` takes
a ``cancelled`` flag it checks between measurements (the baker's worker stops a replaced
request's planning as it stops its bake).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import threading

import numpy as np

from .preintegration import partial_segment, segment_rgba

SIZES = (64, 128, 256, 512, 1024)
TABLE_ERROR_BOUND = 1e-3
BAKE_BUDGET_SECONDS = 1.0
COST_PER_ENTRY_SECONDS = 4e-7
MAX_LAYERS = 6
SAMPLE_COUNT = 256
KNOT_BAND = 0.005


class Cancelled(Exception):
    """A newer request of the same owner replaced this one (planning or baking stops)."""


@dataclass(frozen=True)
class TableChoice:
    size: int
    lengths: tuple          # ascending world lengths of the stack's layers
    size_error: float       # measured RMS relative error of the bilinear lookup at ``size``
    layer_error: float      # measured RMS relative error of the length rule over the range
    predicted_seconds: float
    capped: bool = False    # the bound wanted more size or layers than the budget allows

    @property
    def first(self):
        return self.lengths[0]

    @property
    def spacing(self):
        return (self.lengths[1] - self.lengths[0]) if len(self.lengths) > 1 else 0.0

    @property
    def count(self):
        return len(self.lengths)


def sample_segments(tf, count=SAMPLE_COUNT, seed=0):
    """(sf, sb) of the test segments (deterministic for a transfer function)."""
    rng = np.random.default_rng(seed)
    knots = np.unique(tf.knots)
    pairs = rng.random((count, 2))
    near = count // 2
    pairs[:near, 0] = np.clip(knots[rng.integers(0, knots.size, near)]
                              + (rng.random(near) - 0.5) * 2.0 * KNOT_BAND, 0.0, 1.0)
    pairs[near // 2:near] = pairs[near // 2:near, ::-1].copy()
    return pairs[:, 0], pairs[:, 1]


def _relative_rms(estimate, exact):
    peak = float(np.max(exact))
    if peak <= 0.0:
        return 0.0
    errors = np.max(np.abs(estimate - exact), axis=-1) / peak
    return float(np.sqrt(np.mean(errors ** 2)))


def bilinear_errors(tf, length, sizes, sf, sb, exact=None):
    """Measured error of looking the segments up in a table of each of ``sizes`` with
    bilinear filtering (entries at ``s = i / (size - 1)``, as the shaders sample them); one
    batched segment evaluation for all sizes. ``exact``: the segments' own values when
    already evaluated (``segment_rgba(tf, sf, sb, length)``)."""
    fronts, backs, weights = ([], [], []) if exact is not None else ([sf], [sb], [])
    for size in sizes:
        last = size - 1
        x, y = sf * last, sb * last
        i = np.clip(np.floor(x), 0, last - 1)
        j = np.clip(np.floor(y), 0, last - 1)
        fx, fy = x - i, y - j
        for di, dj, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, (1 - fx) * fy),
                          (1, 0, fx * (1 - fy)), (1, 1, fx * fy)):
            fronts.append((i + di) / last)
            backs.append((j + dj) / last)
            weights.append(w)
    values = segment_rgba(tf, np.concatenate(fronts), np.concatenate(backs), length)
    values = values.reshape(len(fronts), sf.size, 4)
    if exact is None:
        exact, values = values[0], values[1:]
    errors = []
    for q in range(len(sizes)):
        corners = values[4 * q:4 + 4 * q]
        estimate = sum(w[:, None] * v for w, v in zip(weights[4 * q:4 * q + 4], corners))
        errors.append(_relative_rms(estimate, exact))
    return errors


def layer_lengths(first, last, count):
    if count <= 1 or last <= first:
        return (float(first),)
    return tuple(float(v) for v in np.linspace(first, last, count))


LENGTH_RULES = ("ratio", "nearest")


def layer_errors(tf, first, last, counts, sf, sb, rule="ratio"):
    """Measured error of the length rule for stacks of each of ``counts`` layers over
    ``first``..``last``, at the middle of every bracket and, for one layer, at ``last``.
    ``rule`` is the shader's: ``"ratio"`` rescales both bracketing layers by the
    partial-segment rule and blends them (``preintegration.lookup_length``), ``"nearest"``
    rescales the nearest layer only (the split ray caster's one fetch per half). One
    batched evaluation."""
    if rule not in LENGTH_RULES:
        raise ValueError(f"unknown length rule {rule!r}; expected one of {LENGTH_RULES}")
    stacks = [np.asarray(layer_lengths(first, last, count)) for count in counts]
    probes = []   # (stack index, probe length, bracket k, weight)
    for q, lengths in enumerate(stacks):
        if lengths.size == 1:
            if last > lengths[0]:
                probes.append((q, float(last), 0, 0.0))
        else:
            probes += [(q, 0.5 * (lengths[k] + lengths[k + 1]), k, 0.5)
                       for k in range(lengths.size - 1)]
    needed = sorted({float(v) for lengths in stacks for v in lengths}
                    | {probe[1] for probe in probes})
    index = {length: n for n, length in enumerate(needed)}
    m = sf.size
    values = segment_rgba(tf, np.tile(sf, len(needed)), np.tile(sb, len(needed)),
                          np.repeat(needed, m)).reshape(len(needed), m, 4)
    worst = [0.0] * len(stacks)
    for q, length, k, w in probes:
        lengths = stacks[q]
        estimate = partial_segment(values[index[float(lengths[k])]], length / lengths[k])
        if w > 0.0 and rule == "ratio":
            estimate = ((1.0 - w) * estimate
                        + w * partial_segment(values[index[float(lengths[k + 1])]],
                                              length / lengths[k + 1]))
        worst[q] = max(worst[q], _relative_rms(estimate, values[index[length]]))
    return worst


def predicted_seconds(tf, size, layers):
    """Predicted exact bake of a stack (the module's cost model)."""
    intervals = max(int(np.count_nonzero(np.diff(tf.knots) > 0.0)), 1)
    return COST_PER_ENTRY_SECONDS * size * size * layers * (1.0 + intervals / 40.0)


def _first_within(candidates, error_of, bound, check):
    """(index, errors so far) of the first candidate whose ``error_of`` is within ``bound``,
    measured in order and no further (the last when none is); ``check()`` between."""
    errors = []
    for candidate in candidates:
        errors.append(error_of(candidate))
        check()
        if errors[-1] <= bound:
            break
    return len(errors) - 1, errors


def choose_table(tf, first, last, size=None, method="exact", bound=TABLE_ERROR_BOUND,
                 budget=BAKE_BUDGET_SECONDS, rule="ratio", cancelled=None):
    """The table stack for ``tf`` serving segment lengths ``first``..``last`` (world units):
    ``size`` None chooses it (smallest of SIZES within ``bound``, capped by ``budget``), an
    int keeps it. The layer count is always the smallest within ``bound`` for the shader's
    length ``rule`` (see :func:`layer_errors`). Sizes and layer counts are measured in
    ascending order and no further than the first that passes; ``cancelled()`` returning
    True between measurements raises :class:`Cancelled` (a newer request replaced this one).
    The work is at most ``SAMPLE_COUNT`` segments per measurement (see the module), each
    crossing at most the transfer function's knots (``core.colorramp.MAX_KNOT_INTERVALS``
    for a ramp)."""
    def check():
        if cancelled is not None and cancelled():
            raise Cancelled()

    if not (math.isfinite(first) and first > 0.0):
        raise ValueError(f"first length must be finite and > 0, got {first}")
    if not (math.isfinite(last) and last >= first):
        raise ValueError(f"last length must be finite and >= first, got {last}")
    check()
    sf, sb = sample_segments(tf)
    if size is None:
        affordable = [n for n in SIZES if predicted_seconds(tf, n, 1) <= budget] or [SIZES[0]]
        exact = segment_rgba(tf, sf, sb, first)
        check()
        q, errors = _first_within(
            affordable, lambda n: bilinear_errors(tf, first, [n], sf, sb, exact)[0], bound,
            check)
        size, size_error, capped = affordable[q], errors[q], errors[q] > bound
    else:
        size, capped = int(size), False
        size_error = bilinear_errors(tf, first, [size], sf, sb)[0]
        check()
    counts = [c for c in range(1, MAX_LAYERS + 1)
              if c == 1 or predicted_seconds(tf, size, c) <= budget]
    q, errors = _first_within(
        counts, lambda c: layer_errors(tf, first, last, [c], sf, sb, rule)[0], bound, check)
    count = counts[q]
    return TableChoice(size, layer_lengths(first, last, count), size_error, errors[q],
                       predicted_seconds(tf, size, count), capped or errors[q] > bound)


class ChoiceCache:
    """Choices by what they depend on, so a redraw never measures twice (thread-safe: the
    baking thread and the draw share it)."""

    def __init__(self, capacity=64):
        self._capacity = capacity
        self._entries = {}
        self._lock = threading.Lock()

    @staticmethod
    def key(tf, first, last, size, method, rule="ratio"):
        return (tf.digest(), round(float(first), 9), round(float(last), 9), size, method,
                rule)

    def get(self, tf, first, last, size, method, rule="ratio"):
        with self._lock:
            return self._entries.get(self.key(tf, first, last, size, method, rule))

    def choose(self, tf, first, last, size, method, rule="ratio", cancelled=None):
        key = self.key(tf, first, last, size, method, rule)
        with self._lock:
            found = self._entries.get(key)
        if found is not None:
            return found
        choice = choose_table(tf, first, last, size, method, rule=rule, cancelled=cancelled)
        with self._lock:
            if len(self._entries) >= self._capacity:
                self._entries.pop(next(iter(self._entries)))
            self._entries[key] = choice
        return choice

    def clear(self):
        with self._lock:
            self._entries.clear()

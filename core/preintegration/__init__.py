# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-integration tables (paper §3.4-3.5), bpy-free numpy.

``build_table(tf, segment_length=d, size=N, method=...)`` returns a float32 array
``table[i_f, i_b] = (R, G, B, alpha)``: the premultiplied colour and opacity of a ray segment of
length ``d`` whose scalar runs linearly from the front value ``sf = i_f/(N-1)`` to the back
value ``sb = i_b/(N-1)`` (docs/design.md §2).  On the GPU sample it at texel centres:
``uv = ((i_b + 0.5)/N, (i_f + 0.5)/N)`` for ``s = i/(N-1)``, i.e. ``u = (sb*(N-1) + 0.5)/N``.

One module per concern; :data:`METHODS` maps a method name to its implementation and
:func:`build_table`, :class:`TableBuilder`, :func:`update_table` and :func:`segment_rgba`
dispatch through it:

* :mod:`.exact` -- ``"exact"``: full self-attenuation, exact for the piecewise-linear TF
  (reference grade); the piece maths is in :mod:`.pieces`.
* :mod:`.integral` -- ``"integral"``: the paper's integral functions (eq. 8-10), no
  self-attenuation inside a segment; fast, for provisional tables.
* :mod:`.lengths` -- varying segment length (partial segments, length stacks, lookup rule).
* :mod:`.brute_force` -- float64 sub-stepping reference (tests only).
* :mod:`.checks`, :mod:`.knots` -- argument checks, knot arrays.

Local update (paper §3.5): :func:`update_table` recomputes only entries whose scalar range
``[min(sf, sb), max(sf, sb)]`` meets the edited range ``[s_lo, s_hi]``; every computation is
local to the entry's own scalar range, so the result is bit-identical to a full rebuild.
Past :data:`REBUILD_AREA` of the entries it rebuilds the table in place instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .brute_force import build_table_reference, reference_segments
from .checks import (_check_choice, _check_depth, _check_emission, _check_length, _check_size,
                     _check_tf, _check_unit)
from .exact import _exact_segments, _ExactGrid
from .integral import (DEFAULT_INTEGRAL_COLOUR, INTEGRAL_COLOURS, _integral_segments,
                       _IntegralGrid)
from .knots import _Knots
from .lengths import (build_table_stack, length_bracket, lookup_length, partial_segment,
                      stack_lengths)
from .pieces import _Float32RangeError

__all__ = [
    "METHODS", "INTEGRAL_COLOURS", "REBUILD_AREA", "build_table", "segment_rgba",
    "build_table_reference", "reference_segments", "update_table", "affected_blocks",
    "build_table_stack", "stack_lengths", "length_bracket", "TableBuilder", "lookup_length",
    "partial_segment",
]


@dataclass(frozen=True)
class Method:
    """One pre-integration method.

    ``grid(tf, d, n, colour)``: an object whose ``rgba_block(r0, r1, c0, c1, out=None)``
    returns (or writes into ``out``) those entries of the float32 table, each computed from
    its own scalar range only, so any blocking is bit-identical to a full build.  ``segments(knots, sf, sb, d, colour, guard)``:
    float64 ``(colour (M, 3), alpha (M,))`` of arbitrary flat segments.
    ``per_segment_lengths``: whether ``segments`` accepts an array ``d`` (one per segment).
    """

    grid: Callable
    segments: Callable
    per_segment_lengths: bool


# update_table rebuilds the whole table when an edit touches more than this share of it.
# Measured (12-stop ramp, 256² and 1024², both methods): a local update takes 0.2-0.4 of a
# rebuild at 19 % of the entries, 0.6-0.8 at 60 %, 0.95-1.1 at 98 %.
REBUILD_AREA = 0.9

METHODS = {
    "exact": Method(grid=lambda tf, d, n, colour: _ExactGrid(tf, d, n),
                    segments=lambda k, sf, sb, d, colour, guard: _exact_segments(k, sf, sb, d),
                    per_segment_lengths=True),
    "integral": Method(grid=_IntegralGrid, segments=_integral_segments,
                       per_segment_lengths=False),
}


def _check_method(method):
    """The method's id in lower case: the panel's ``EXACT``/``INTEGRAL`` are accepted too
    (one vocabulary from the UI to the maths)."""
    return _check_choice(method.lower() if isinstance(method, str) else method, METHODS,
                         "method")


def _check_colour(colour):
    return _check_choice(colour, INTEGRAL_COLOURS, "integral colour")


def _grid(tf, d, n, method, colour):
    return METHODS[method].grid(tf, d, n, colour)


def _check_request(tf, segment_length, method, colour):
    """Checks shared by the table entry points; returns the segment length as a float."""
    _check_tf(tf)
    d = _check_length(segment_length)
    _check_method(method)
    _check_colour(colour)
    _check_depth(tf, d)
    _check_emission(tf, d, method)
    return d


def _entries(grid, tf, d, colour, r0, r1, c0, c1, out=None):
    """``grid.rgba_block``; a colour beyond float32 becomes a ValueError naming the inputs."""
    try:
        with np.errstate(all="ignore"):  # masked-out lanes may over/underflow harmlessly
            return grid.rgba_block(r0, r1, c0, c1, out=out)
    except _Float32RangeError:
        hint = "; colour='eq9' is unbounded, 'alpha_dk_dt' is not" if colour == "eq9" else ""
        raise ValueError(f"a segment's colour exceeds the float32 range (3.4e38) at extinction "
                         f"{tf.extinction:g} and segment_length {d:g}{hint}") from None


def build_table(tf, segment_length=1.0, size=256, method="exact", *,
                colour=DEFAULT_INTEGRAL_COLOUR):
    """Pre-integration table, float32 ``(size, size, 4)``; ``table[i_f, i_b]`` = premultiplied
    RGBA of a segment of length ``segment_length`` from ``sf = i_f/(size-1)`` to
    ``sb = i_b/(size-1)``.

    method: ``"exact"`` (self-attenuated, exact for the piecewise-linear TF) or ``"integral"``
    (paper eq. 8-10; ``colour`` selects ``"alpha_dk_dt"`` (default) or the paper's ``"eq9"``).
    """
    method = _check_method(method)
    d = _check_request(tf, segment_length, method, colour)
    n = _check_size(size)
    with np.errstate(all="ignore"):
        grid = _grid(tf, d, n, method, colour)
    return _entries(grid, tf, d, colour, 0, n, 0, n)


class TableBuilder:
    """:func:`build_table` in pieces, for long bakes that report progress or stop early:
    ``rows(r0, r1)`` returns rows ``r0:r1`` of the table, bit-identical to the same rows of
    ``build_table`` (every entry is computed from its own scalar range)."""

    def __init__(self, tf, segment_length=1.0, size=256, method="exact", *,
                 colour=DEFAULT_INTEGRAL_COLOUR):
        method = _check_method(method)
        d = _check_request(tf, segment_length, method, colour)
        self.size = _check_size(size)
        self._args = tf, d, colour
        self._grid = _grid(tf, d, self.size, method, colour)

    def rows(self, r0, r1):
        if not 0 <= r0 < r1 <= self.size:
            raise ValueError(f"rows {r0}:{r1} outside a table of {self.size}")
        return _entries(self._grid, *self._args, r0, r1, 0, self.size)


def affected_blocks(size, s_lo, s_hi):
    """Disjoint index rectangles ``(row_slice, col_slice)`` covering exactly the entries whose
    ``[min(sf, sb), max(sf, sb)]`` meets ``[s_lo, s_hi]`` (closed, slightly conservative).

    Also handy for partial texture uploads after :func:`update_table`.
    """
    n = _check_size(size)
    s_lo, s_hi = float(s_lo), float(s_hi)
    if not (math.isfinite(s_lo) and math.isfinite(s_hi)):
        raise ValueError("s_lo/s_hi must be finite")
    if s_lo > s_hi:
        raise ValueError(f"s_lo must be <= s_hi, got {s_lo} > {s_hi}")
    s_lo, s_hi = max(s_lo, 0.0), min(s_hi, 1.0)
    if s_lo > s_hi:
        return []
    lo = max(int(math.ceil(s_lo * (n - 1) - 1e-9)), 0)
    hi = min(int(math.floor(s_hi * (n - 1) + 1e-9)), n - 1)
    # hi >= lo - 1 always; when the range falls between two grid values (hi == lo - 1) the
    # same three rectangles are still exact (the third one is then empty).
    blocks = [
        (slice(0, hi + 1), slice(lo, n)),          # min <= hi and max >= lo, front <= hi
        (slice(hi + 1, n), slice(0, hi + 1)),      # front > hi, back <= hi
        (slice(lo, hi + 1), slice(0, lo)),         # lo <= front <= hi, back < lo
    ]
    return [(r, c) for r, c in blocks if r.stop > r.start and c.stop > c.start]


def update_table(table, tf_new, segment_length, s_lo, s_hi, method="exact", *,
                 colour=DEFAULT_INTEGRAL_COLOUR):
    """Local update (paper §3.5), in place: after the TF changed only on ``[s_lo, s_hi]``,
    recompute the entries whose scalar range meets it.  Returns ``table``.

    The result is bit-identical to ``build_table(tf_new, ...)`` (given ``table`` was built
    from a TF equal to ``tf_new`` outside the range); see
    :meth:`TransferFunction.changed_range` for the range of an edit.  When the entries to
    recompute are more than :data:`REBUILD_AREA` of the table, the whole table is rebuilt
    into ``table`` instead (same result; a wide local update costs more time and memory
    than a build).  Entries are written straight into ``table``.
    """
    method = _check_method(method)
    d = _check_request(tf_new, segment_length, method, colour)
    table = np.asarray(table)
    if table.ndim != 3 or table.shape[0] != table.shape[1] or table.shape[2] != 4:
        raise ValueError(f"table must have shape (N, N, 4), got {table.shape}")
    if table.dtype != np.float32 or not table.flags.writeable:
        raise ValueError("table must be a writeable float32 array (as build_table returns)")
    n = _check_size(table.shape[0])
    blocks = affected_blocks(n, s_lo, s_hi)
    if not blocks:
        return table
    if sum((r.stop - r.start) * (c.stop - c.start) for r, c in blocks) > REBUILD_AREA * n * n:
        blocks = [(slice(0, n), slice(0, n))]
    with np.errstate(all="ignore"):
        grid = _grid(tf_new, d, n, method, colour)
    for rs, cs in blocks:
        _entries(grid, tf_new, d, colour, rs.start, rs.stop, cs.start, cs.stop,
                 out=table[rs, cs])
    return table


def segment_rgba(tf, sf, sb, segment_length, method="exact", *,
                 colour=DEFAULT_INTEGRAL_COLOUR, guard=1.0 / 1024.0):
    """Premultiplied RGBA (float64, ``(..., 4)``) of segments with arbitrary front/back scalars.

    Same mathematics as :func:`build_table` without the table grid (so no quantisation of
    ``sf``/``sb``).  ``sf``/``sb`` must be finite and in [0, 1] (up to 1e-9 of float noise,
    which is clipped), else ValueError.  ``guard``: near-diagonal threshold of the integral method
    (``|sb - sf| < guard`` -> homogeneous slab at the midpoint; ``1/(4N)`` for an N table).
    The exact method needs no guard: piece lengths are ratios <= 1 of ``d``.
    Cost grows with (segments x knot intervals crossed); for millions of segments on ramps
    with many knots, a table lookup is the fast path.
    ``segment_length`` may be an array broadcast with ``sf``/``sb`` (exact method only): one
    call then measures several lengths at once.
    """
    method = _check_method(method)
    _check_tf(tf)
    _check_method(method)
    _check_colour(colour)
    sf = _check_unit(sf, "sf")
    sb = _check_unit(sb, "sb")
    if np.ndim(segment_length) == 0:
        d = _check_length(segment_length)
        sf, sb = np.broadcast_arrays(sf, sb)
    else:
        if not METHODS[method].per_segment_lengths:
            takes = " or ".join(f"method={name!r}" for name, m in METHODS.items()
                                if m.per_segment_lengths)
            raise ValueError(f"per-segment lengths need {takes}")
        d = np.asarray(segment_length, dtype=np.float64)
        if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
            raise ValueError("segment lengths must be finite and > 0")
        sf, sb, d = np.broadcast_arrays(sf, sb, d)
        d = d.ravel()
    _check_depth(tf, d)
    _check_emission(tf, d, method)
    shape = sf.shape
    sf, sb = sf.ravel(), sb.ravel()
    with np.errstate(all="ignore"):
        c, a = METHODS[method].segments(_Knots(tf), sf, sb, d, colour, float(guard))
    out = np.concatenate([np.maximum(c, 0.0), np.clip(a, 0.0, 1.0)[:, None]], axis=1)
    if np.any(np.isnan(out)):
        raise FloatingPointError("pre-integration produced NaN (please report the TF)")
    if not np.all(np.isfinite(out)):   # eq9's colour is unbounded: it may still pass float64
        raise ValueError(f"a segment's colour exceeds the float64 range at extinction "
                         f"{tf.extinction:g} and segment_length {float(np.max(d)):g}")
    return out.reshape(shape + (4,))

# SPDX-License-Identifier: GPL-3.0-or-later
"""Piecewise-linear approximation of a curve within a tolerance (bpy-free).

The sampler of every curved ColorRamp (:mod:`core.colorramp`), written for any curve given
piece by piece: breaks are always knots (a kink or a jump may sit at any break), each piece
is subdivided uniformly with a count from its measured curvature (``h^2/8 * max|f''|``,
second differences on a probe grid, exact for cubics) and then *verified* on 15 interior
points of every knot interval, refined until it holds. A knot budget, when given, raises the
smallest tolerances together before anything beyond it is evaluated.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["fit_piecewise_linear"]

_MAX_SUBDIVISIONS = 4096  # per piece; far above what any tolerance >= 1e-7 needs
_PROBE_INTERVALS = 32  # probe grid measuring f'' on a piece (second differences)
_CHECK = np.linspace(0.0, 1.0, 17)[1:-1]  # 15 interior check points per knot interval


def _count_for(bound, width, tolerance):
    """Uniform interval count per piece for ``tolerance`` (``h^2/8*max|f''| <= tol``)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        per_piece = np.max(np.sqrt(bound / (8.0 * tolerance)), axis=1) * width
    per_piece = np.where(np.isfinite(per_piece), per_piece, _MAX_SUBDIVISIONS)
    return np.clip(np.ceil(per_piece), 1, _MAX_SUBDIVISIONS).astype(np.int64)


def _budget_tolerance(bound, width, tolerance, intervals):
    """``tolerance`` with its smallest entries raised to one common floor, the lowest (to a
    few per cent) whose curvature counts total at most ``intervals``: bisection in log
    space on the probe's curvature, so no fit beyond the budget is ever evaluated."""
    def total(floor):
        return int(_count_for(bound, width, np.maximum(tolerance, floor)).sum())
    lo = float(np.min(tolerance))
    hi = max(lo, float(np.max(bound)) * float(np.max(width)) ** 2)
    while total(hi) > intervals and hi < 1e300:   # pieces already at one interval each
        hi *= 16.0
    for _ in range(40):
        if hi <= lo * 1.02:
            break
        mid = math.sqrt(lo * hi)
        if total(mid) > intervals:
            lo = mid
        else:
            hi = mid
    return np.maximum(tolerance, hi)


def fit_piecewise_linear(evaluate, breaks, tolerance, *, join_tolerance=0.0,
                         max_intervals=None):
    """Knots of a piecewise-linear approximation of a curve, within ``tolerance``.

    The curve is given piece by piece: ``breaks`` (non-decreasing, at least two distinct
    values) cut ``[breaks[0], breaks[-1]]`` into pieces, and ``evaluate(x, piece)`` returns
    the values ``(len(x), C)`` of piece number ``piece[i]`` (the interval
    ``[breaks[piece], breaks[piece + 1]]``) at ``x[i]``, smooth on the piece and one-sided at
    its ends.  So the curve may have a kink or a jump at any break; breaks are always knots,
    a jump is two knots at one position (left value, then right value), and where the two
    sides agree within ``join_tolerance`` one knot is kept.  Zero-length pieces are skipped.
    tolerance: max abs error, a scalar or one per channel ``(C,)``, each > 0.

    Every piece is subdivided uniformly, as finely as its measured curvature needs
    (``h^2/8*max|f''| <= tolerance``, ``f''`` from second differences on a 33-point probe,
    exact for cubics), then *verified*: the chords are compared with ``f`` at 15 interior
    points of every knot interval, and a piece that fails is subdivided twice as finely
    until it passes (at most 4096 intervals a piece).  Returns ``(x, v, error)``: knots,
    values ``(M, C)`` and the measured max abs error per channel ``(C,)``.
    ``max_intervals``: when the curvature counts would take more knot intervals than this,
    the smallest tolerances are first raised to the lowest common floor that takes fewer
    (so the work stays bounded whatever the tolerance); the returned error says what was
    reached (verification may still refine a piece past the budget).
    Raises ValueError for bad input, or when ``evaluate`` gives NaN/inf or the wrong shape.
    """
    breaks = np.asarray(breaks, dtype=np.float64)
    if breaks.ndim != 1 or breaks.size < 2:
        raise ValueError("breaks must be a 1-D array with at least two entries")
    if not np.all(np.isfinite(breaks)):
        raise ValueError("breaks contains NaN or inf")
    if np.any(np.diff(breaks) < 0.0):
        raise ValueError("breaks must be sorted (non-decreasing)")
    if not breaks[-1] > breaks[0]:
        raise ValueError("breaks must span a range of positive length")
    tolerance = np.asarray(tolerance, dtype=np.float64)
    if tolerance.ndim > 1 or not np.all(np.isfinite(tolerance)) or np.any(tolerance <= 0.0):
        raise ValueError(f"tolerance must be > 0 and finite (a scalar or one per channel), "
                         f"got {tolerance}")
    if not (math.isfinite(join_tolerance) and join_tolerance >= 0.0):
        raise ValueError(f"join_tolerance must be >= 0, got {join_tolerance}")

    def checked(x, piece):
        v = np.asarray(evaluate(x, piece), dtype=np.float64)
        if v.ndim != 2 or v.shape[0] != x.shape[0]:
            raise ValueError(f"evaluate must return shape (len(x), C), got {v.shape}")
        if tolerance.ndim == 1 and tolerance.size != v.shape[1]:
            raise ValueError(f"tolerance has {tolerance.size} entries for {v.shape[1]} "
                             f"channels")
        if not np.all(np.isfinite(v)):
            raise ValueError("the curve evaluates to NaN or inf")
        return v

    ids = np.nonzero(breaks[1:] > breaks[:-1])[0]
    p0, p1 = breaks[ids], breaks[ids + 1]
    width = p1 - p0

    # Curvature probe of every piece at once -> uniform interval count per piece.
    t = np.linspace(0.0, 1.0, _PROBE_INTERVALS + 1)
    v = checked((p0[:, None] + width[:, None] * t).ravel(),
                np.repeat(ids, t.size)).reshape(ids.size, t.size, -1)
    h = width / _PROBE_INTERVALS
    d2 = (v[:, :-2] - 2.0 * v[:, 1:-1] + v[:, 2:]) / (h * h)[:, None, None]
    ends = np.stack([2.0 * d2[:, 0] - d2[:, 1], 2.0 * d2[:, -1] - d2[:, -2]], axis=1)
    bound = np.max(np.abs(np.concatenate([d2, ends], axis=1)), axis=1)  # (P, C)
    # a chord cannot be verified below the rounding of the values it joins
    rounding = 64.0 * np.finfo(np.float64).eps * np.max(np.abs(v), axis=(0, 1))
    tolerance = np.maximum(np.broadcast_to(tolerance, (bound.shape[1],)), rounding)
    count = _count_for(bound, width, tolerance)
    if max_intervals is not None and int(count.sum()) > max_intervals:
        tolerance = _budget_tolerance(bound, width, tolerance, max_intervals)
        count = _count_for(bound, width, tolerance)

    # Verify all pending pieces together; double the count of those that fail.
    knots = [None] * ids.size
    values = [None] * ids.size
    worst = np.zeros(v.shape[2])
    pending = np.arange(ids.size)
    while pending.size:
        n = count[pending]
        starts = np.concatenate([[0], np.cumsum(n + 1)])
        local = np.arange(starts[-1]) - np.repeat(starts[:-1], n + 1)
        owner = np.repeat(np.arange(pending.size), n + 1)
        x = p0[pending][owner] + width[pending][owner] * (local / n[owner])
        x = np.where(local == n[owner], p1[pending][owner], x)  # exact piece ends
        vx = checked(x, ids[pending][owner])
        # chords of every knot interval against f at the check points
        first = np.delete(np.arange(x.size), starts[1:] - 1)  # left knot of each interval
        xc = (x[first, None] + (x[first + 1] - x[first])[:, None] * _CHECK).ravel()
        vc = checked(xc, np.repeat(ids[pending][owner[first]], _CHECK.size))
        vi = (vx[first, None, :] * (1.0 - _CHECK)[None, :, None]
              + vx[first + 1, None, :] * _CHECK[None, :, None]).reshape(vc.shape)
        dev = np.max(np.abs(vi - vc).reshape(first.size, _CHECK.size, -1), axis=1)
        per = np.maximum.reduceat(dev, np.concatenate([[0], np.cumsum(n)[:-1]]), axis=0)
        ok = np.all(per <= tolerance, axis=1) | (n >= _MAX_SUBDIVISIONS)
        for j in np.nonzero(ok)[0]:
            i = pending[j]
            knots[i] = x[starts[j]:starts[j + 1]]
            values[i] = vx[starts[j]:starts[j + 1]]
            worst = np.maximum(worst, per[j])
        count[pending[~ok]] = np.minimum(2 * n[~ok], _MAX_SUBDIVISIONS)
        pending = pending[~ok]

    # Assemble in order; one knot where neighbouring pieces meet continuously.
    out_x, out_v = [knots[0]], [values[0]]
    for x, vx in zip(knots[1:], values[1:]):
        if np.all(np.abs(out_v[-1][-1] - vx[0]) <= join_tolerance):
            x, vx = x[1:], vx[1:]
        out_x.append(x)
        out_v.append(vx)
    return np.concatenate(out_x), np.concatenate(out_v), worst

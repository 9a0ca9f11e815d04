# SPDX-License-Identifier: GPL-3.0-or-later
"""What is done with a volume once read: the data range that maps to the scalar s in [0, 1],
normalisation, and box-filter downsampling (one rule for imports and for the renderer's
texture limit). bpy-free; works on any 3D array, not only a :class:`VolumeFile`."""

from __future__ import annotations

import math

import numpy as np

_PERCENTILE_SAMPLES = 1 << 24


def data_range(data, mode: str = "minmax", low: float = 0.5, high: float = 99.5) -> tuple:
    """The (lo, hi) data range to map to the scalar s in [0, 1]; always ``lo < hi``.

    ``mode="minmax"``: min and max. ``mode="percentile"``: the ``low`` and ``high``
    percentiles (0 <= low < high <= 100), estimated from a regular subsample of at most
    2**24 values for large arrays; when they coincide (mostly-constant data) the min/max
    range is used instead. Non-finite values are ignored. Constant data follows
    :func:`constant_range`. Raises ``ValueError`` for an empty or
    all-non-finite array or bad arguments. Returns Python floats.
    """
    a = np.asarray(data)
    if a.size == 0:
        raise ValueError("data_range: empty data")
    if a.dtype.kind not in "biuf":
        raise ValueError(f"data_range: unsupported data type {a.dtype}")
    if a.dtype.kind == "b":
        a = a.view(np.uint8)
    if mode not in ("minmax", "percentile"):
        raise ValueError(f"data_range: mode must be 'minmax' or 'percentile', got {mode!r}")
    with np.errstate(invalid="ignore"):
        lo, hi = float(a.min()), float(a.max())
    if not (math.isfinite(lo) and math.isfinite(hi)):
        a = a[np.isfinite(a)]
        if a.size == 0:
            raise ValueError("data_range: no finite values")
        lo, hi = float(a.min()), float(a.max())
    if mode == "percentile":
        low, high = float(low), float(high)
        if not (0.0 <= low < high <= 100.0):
            raise ValueError(f"data_range: need 0 <= low < high <= 100, got {low}, {high}")
        flat = a.reshape(-1)
        if flat.size > _PERCENTILE_SAMPLES:
            flat = flat[:: -(-flat.size // _PERCENTILE_SAMPLES)]
        if not np.isfinite(flat).all():
            flat = flat[np.isfinite(flat)]
        plo, phi = (float(v) for v in np.percentile(flat, [low, high]))
        if plo < phi:
            lo, hi = plo, phi
    if not lo < hi:
        lo, hi = constant_range(lo)
    return lo, hi


FLOAT32_MAX = float(np.finfo(np.float32).max)
FLOAT32_TINY = float(np.finfo(np.float32).tiny)
# A data range narrower than this share of its magnitude leaves the float32 data and range
# only a handful of distinct values (half the span constant_range gives a negative
# constant, so its ranges pass).
MIN_RELATIVE_SPAN = 2.0 ** -21


def checked_value_range(value_range, name="value_range") -> tuple:
    """``value_range`` as (lo, hi) Python floats, or ValueError naming ``name``: two finite
    numbers within float32 (the range is stored, and the data normalised, in float32),
    increasing, with a span float32 holds (not beyond ±3.4e38, not below its smallest normal
    number) and at least ``MIN_RELATIVE_SPAN`` of the range's magnitude."""
    expected = "two numbers (low, high)"
    if isinstance(value_range, (str, bytes)):
        raise ValueError(f"{name} must be {expected}, got {value_range!r}")
    try:
        values = tuple(value_range)
    except TypeError:
        raise ValueError(f"{name} must be {expected}, got {value_range!r}") from None
    if len(values) != 2:
        raise ValueError(f"{name} must be {expected}, got {len(values)} values")
    try:
        lo, hi = (float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {expected}, got {value_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name} must be finite, got ({lo:g}, {hi:g})")
    if max(abs(lo), abs(hi)) > FLOAT32_MAX:
        raise ValueError(f"{name} ({lo:g}, {hi:g}) is beyond the float32 range "
                         f"(±{FLOAT32_MAX:.3g}) it is stored in")
    if not hi > lo:
        raise ValueError(f"{name} must be increasing (low < high), got ({lo:g}, {hi:g})")
    span = float(np.float32(hi)) - float(np.float32(lo))
    if span > FLOAT32_MAX:
        raise ValueError(f"{name} ({lo:g}, {hi:g}) spans {span:.3g}, beyond the float32 range "
                         f"(±{FLOAT32_MAX:.3g}) the data is normalised in")
    minimum = max(FLOAT32_TINY, MIN_RELATIVE_SPAN * max(abs(lo), abs(hi)))
    if span < minimum:
        raise ValueError(f"{name} ({lo:g}, {hi:g}) is too narrow to map data in float32: its "
                         f"span must be at least {minimum:.3g}")
    return lo, hi


def constant_range(value: float) -> tuple:
    """The range for a constant field ``value``: a positive constant (a uniform fog) maps to
    the end of the ramp, s = 1, so it shows; zero (an empty field) stays at s = 0, and so
    does a negative constant."""
    value = float(value)
    if value > 0.0:
        return 0.0, value
    return value, value + max(1.0, abs(value) * 2.0 ** -20)


def normalise(data, lo: float, hi: float, *, out=None) -> np.ndarray:
    """``clip((data - lo) / (hi - lo), 0, 1)`` as float32 (``lo < hi``). ``out`` may be
    ``data`` itself (float32) to normalise in place."""
    lo, hi = float(lo), float(hi)
    if not hi > lo:
        raise ValueError(f"normalise: need lo < hi, got {lo}, {hi}")
    a = np.asarray(data)
    if out is None:
        out = np.empty(a.shape, dtype=np.float32)
    np.subtract(a, lo, out=out, casting="unsafe")
    np.multiply(out, 1.0 / (hi - lo), out=out, casting="unsafe")
    np.clip(out, 0.0, 1.0, out=out)
    return out


def _factors(factor) -> tuple:
    vals = (factor,) * 3 if np.isscalar(factor) else tuple(factor)
    try:
        ok = len(vals) == 3 and all(int(f) == f and int(f) >= 1 for f in vals)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"downsample factor must be a positive integer or three of them, got {factor!r}")
    return tuple(int(f) for f in vals)


def downsample(data, factor) -> np.ndarray:
    """Integer box filter of a 3D array: the mean of each ``f x f x f`` block (float32).

    ``factor`` is an int or a per-axis 3-tuple. The output has ``ceil(n / f)`` voxels per
    axis; an axis not divisible by its factor is padded by replicating its last slice (edge
    padding), so the last block averages real voxels with copies of the edge. Factor 1 on all
    axes returns the data as C-contiguous float32 (no copy when it already is). Memory: the passes are
    separable, one temporary of at most ``size / f`` values.
    """
    fx, fy, fz = _factors(factor)
    a = np.asarray(data)
    if a.ndim != 3 or a.size == 0:
        raise ValueError(f"downsample needs a non-empty 3D array, got shape {a.shape}")
    a = a.astype(np.float32, copy=False)
    for axis, f in enumerate((fx, fy, fz)):
        if f == 1:
            continue
        n = a.shape[axis]
        m = -(-n // f)
        base = np.arange(m) * f
        acc = np.take(a, np.minimum(base, n - 1), axis=axis)
        for i in range(1, f):
            acc += np.take(a, np.minimum(base + i, n - 1), axis=axis)
        acc /= f
        a = acc
    return np.ascontiguousarray(a)


def downsample_factors(shape, max_edge: int) -> tuple:
    """Per-axis factors ``(fx, fy, fz)``, each the smallest ``f >= 1`` with
    ``ceil(n / f) <= max_edge`` for that axis alone: axes already within ``max_edge`` stay
    whole (a thin volume keeps its thin axis). What the renderer's texture limit uses with
    :func:`downsample`."""
    max_edge = int(max_edge)
    if max_edge < 1:
        raise ValueError(f"max_edge must be >= 1, got {max_edge}")
    dims = [int(n) for n in shape]
    if not dims or min(dims) < 1:
        raise ValueError(f"shape must be positive sizes, got {shape!r}")
    return tuple(max(1, -(-n // max_edge)) for n in dims)


def downsample_factor_for(shape, max_edge: int) -> int:
    """The smallest integer factor ``f >= 1`` with ``ceil(n / f) <= max_edge`` on every axis
    (one factor for all axes: the largest of :func:`downsample_factors`)."""
    return max(downsample_factors(shape, max_edge))

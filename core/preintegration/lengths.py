# SPDX-License-Identifier: GPL-3.0-or-later
"""Varying segment length: the partial-segment rescale, length stacks and the CPU reference
of the lookup rule between a stack's layers."""

from __future__ import annotations

import math

import numpy as np

from .checks import SCALAR_SLACK, _check_length, _check_unit
from .integral import DEFAULT_INTEGRAL_COLOUR


def partial_segment(rgba, r):
    """Rescale premultiplied RGBA of a segment to ``r`` times its length (same sf, sb).

    ``alpha' = -expm1(r * log1p(-alpha))``, ``C' = C * alpha'/alpha`` with the limit
    ``alpha'/alpha -> r`` for alpha -> 0 (so emission without absorption scales by r).
    Exact for opacity (optical depth is proportional to length for fixed sf, sb) and for the
    colour of homogeneous segments; for others the colour ratio C/alpha is kept, which is the
    error (a dense segment's colour comes mostly from its front part, weighted differently at
    another length).  Measured max abs colour error, random 8-stop ramps, colours <= 1::

        extinction*d   r = 0.25   0.5      0.9      1.5
        0.5            2.6e-3     3.3e-3   1.1e-3   8.2e-3
        2              3.6e-2     4.0e-2   1.1e-2   6.1e-2
        8              0.25       0.17     3.0e-2   0.12

    For the last partial segment of dense volumes prefer :func:`lookup_length` on a stack that
    reaches down to short lengths (~1e-4..1.5e-3).
    Precision caveat: ``1 - alpha`` below the float resolution (6e-8 in float32, 1.1e-16 in
    float64) is lost, so shrinking (``r < 1``) a nearly opaque entry has an opacity error up
    to ``eps**r`` (float32: 0.016 at r = 0.25, 2.4e-4 at r = 0.5); otherwise opacity is exact.
    ``rgba`` must be finite with alpha in [0, 1] and colour >= 0 (up to 1e-9 of float noise,
    clipped), else ValueError; so is a rescaled colour beyond the dtype's range.  Returns the
    dtype of ``rgba`` (float32 stays float32).
    """
    arr = np.asarray(rgba)
    dtype = arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64
    x = arr.astype(np.float64)
    if x.ndim < 1 or x.shape[-1] != 4:
        raise ValueError(f"rgba must have shape (..., 4), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("rgba is NaN or inf")
    if np.any(x[..., :3] < -SCALAR_SLACK):
        raise ValueError("rgba colour must be >= 0 (premultiplied colour is never negative)")
    r = np.asarray(r, dtype=np.float64)
    if not np.all(np.isfinite(r)) or np.any(r < 0.0):
        raise ValueError("r must be finite and >= 0")
    shape = np.broadcast_shapes(x.shape[:-1], r.shape)
    alpha = np.broadcast_to(_check_unit(x[..., 3], "rgba alpha"), shape)
    r_b = np.broadcast_to(r, shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.log1p(-alpha)  # -inf for alpha == 1
        scaled = np.where(r_b > 0.0, r_b * log_t, 0.0)
        new_alpha = np.where(r_b > 0.0, -np.expm1(scaled), 0.0)
        small = alpha < 1e-8
        ratio = np.where(small, r_b + 0.5 * alpha * r_b * (1.0 - r_b),
                         new_alpha / np.where(small, 1.0, alpha))
    out = np.empty(shape + (4,), dtype=np.float64)
    with np.errstate(over="ignore"):   # an overflow is refused just below, by name
        out[..., :3] = np.maximum(x[..., :3], 0.0) * ratio[..., None]
        out[..., 3] = new_alpha
        out = out.astype(dtype)
    if not np.all(np.isfinite(out)):
        raise ValueError(f"the rescaled colour exceeds the {np.dtype(dtype).name} range "
                         f"(colour up to {float(x[..., :3].max()):g}, r up to "
                         f"{float(r.max()):g})")
    return out


def stack_lengths(base_length, max_ratio=math.sqrt(3.0), count=4):
    """Geometrically spaced lengths ``base * max_ratio**(k/(count-1))`` (default d..sqrt(3) d,
    the range object-aligned slabs see under rotation)."""
    d = _check_length(base_length, "base_length")
    if count < 1:
        raise ValueError("count must be >= 1")
    if not (max_ratio >= 1.0 and math.isfinite(max_ratio)):
        raise ValueError("max_ratio must be >= 1")
    if count == 1:
        return np.array([d])
    return d * max_ratio ** (np.arange(count) / (count - 1))


def build_table_stack(tf, lengths, size=256, method="exact", *,
                      colour=DEFAULT_INTEGRAL_COLOUR):
    """Tables for several segment lengths: float32 ``(L, size, size, 4)``, ``lengths`` sorted
    ascending.  Sample with the rule of :func:`lookup_length`."""
    from . import build_table  # the package's dispatcher (imports this module)
    lengths = _check_lengths(lengths)
    return np.stack([build_table(tf, float(d), size, method, colour=colour) for d in lengths])


def _check_lengths(lengths):
    lengths = np.asarray(lengths, dtype=np.float64).ravel()
    if lengths.size < 1:
        raise ValueError("need at least one length")
    if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0.0):
        raise ValueError("lengths must be finite and > 0")
    if np.any(np.diff(lengths) <= 0.0):
        raise ValueError("lengths must be strictly increasing")
    return lengths


def length_bracket(lengths, d):
    """Lookup rule, step 1: ``(k, w)`` with ``lengths[k] <= d <= lengths[k+1]`` and
    ``w = (d - lengths[k]) / (lengths[k+1] - lengths[k])``; outside the range ``k`` is the end
    table and ``w`` is 0 (then only the length rescale of step 2 applies)."""
    lengths = _check_lengths(lengths)
    d = _check_length(d)
    if lengths.size == 1 or d <= lengths[0]:
        return 0, 0.0
    if d >= lengths[-1]:
        return lengths.size - 1, 0.0
    k = int(np.searchsorted(lengths, d, side="right") - 1)
    return k, float((d - lengths[k]) / (lengths[k + 1] - lengths[k]))


def lookup_length(stack, lengths, d, rule="ratio"):
    """CPU reference of the varying-length lookup, returns the table for length ``d``.

    ``rule="ratio"`` (recommended): take the two bracketing tables k, k+1
    (:func:`length_bracket`), rescale each to length ``d`` with :func:`partial_segment`
    (``r = d/lengths[k]`` and ``d/lengths[k+1]``), then blend linearly with weight ``w``.
    Opacity is exact for any ``d`` (optical depth is linear in d); colour is exact for
    homogeneous segments and second order in the bracket spacing otherwise.  Measured with
    :func:`stack_lengths` (4 tables d..sqrt(3) d) on random 8-stop ramps: max abs colour error
    4e-6..1e-5 at extinction*d = 0.5, ~1e-4 at 2, ~1.5e-3 at 8-32; opacity to float32
    rounding.  Outside the range the nearest table is rescaled (the rule for a ray's last,
    partial segment; see :func:`partial_segment` for its error -- bake a stack that reaches
    down to short lengths if that matters).  Per fragment: two fetches, one log1p and one
    expm1 each.
    ``rule="linear"``: blend the two bracketing premultiplied RGBA linearly (plain hardware
    filtering along the length axis of a 3D texture), rescaling only outside the range;
    cheaper, first order: measured ~1e-3..2e-3 abs error in colour and opacity.
    """
    stack = np.asarray(stack)
    lengths = _check_lengths(lengths)
    if stack.ndim != 4 or stack.shape[0] != lengths.size:
        raise ValueError(f"stack must have shape ({lengths.size}, N, N, 4), got {stack.shape}")
    if rule not in ("ratio", "linear"):
        raise ValueError(f"unknown rule {rule!r}; expected 'ratio' or 'linear'")
    d = _check_length(d)
    k, w = length_bracket(lengths, d)
    if w == 0.0:
        return partial_segment(stack[k], d / lengths[k])
    if rule == "linear":
        lo, hi = stack[k].astype(np.float64), stack[k + 1].astype(np.float64)
    else:
        lo = partial_segment(stack[k].astype(np.float64), d / lengths[k])
        hi = partial_segment(stack[k + 1].astype(np.float64), d / lengths[k + 1])
    return ((1.0 - w) * lo + w * hi).astype(stack.dtype)

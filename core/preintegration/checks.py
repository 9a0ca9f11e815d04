# SPDX-License-Identifier: GPL-3.0-or-later
"""Argument checks shared by the table builders: each raises ValueError (TypeError for a
wrong transfer-function type) naming the argument."""

from __future__ import annotations

import math

import numpy as np

from ..transfer import TransferFunction


def _check_tf(tf):
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"expected a TransferFunction, got {type(tf).__name__}")


def _check_length(d, name="segment_length"):
    try:
        d = float(d)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {d!r}") from None
    if not math.isfinite(d):
        raise ValueError(f"{name} is NaN or inf")
    if d <= 0.0:
        raise ValueError(f"{name} must be > 0, got {d}")
    return d


def _check_size(size):
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ValueError(f"size must be an integer, got {size!r}")
    size = int(size)
    if size < 2:
        raise ValueError(f"size must be >= 2, got {size}")
    return size


# Largest optical depth of a segment (max knot tau x length) the integrators take: float64
# reaches 1.8e308, and sums inside a piece (a + root, 4*b*cutoff) need the headroom.
MAX_OPTICAL_DEPTH = 1e300


def _check_depth(tf, d):
    """ValueError naming extinction and segment_length when a segment of length ``d`` (a
    number or an array of lengths) can reach an optical depth beyond
    :data:`MAX_OPTICAL_DEPTH`."""
    tau_max = float(np.max(tf.knot_tau)) if tf.knot_tau.size else 0.0
    d_max = float(np.max(d))
    depth = tau_max * d_max  # Python floats: overflow gives inf, no exception
    if not depth <= MAX_OPTICAL_DEPTH:
        raise ValueError(f"extinction {tf.extinction:g} x segment_length {d_max:g} gives "
                         f"optical depths up to {depth:g} per segment, beyond the "
                         f"{MAX_OPTICAL_DEPTH:g} float64 pre-integration handles; lower the "
                         f"extinction or the segment length")


def _check_emission(tf, d, method):
    """ValueError naming extinction, colour and segment_length when the emission of a
    segment of length ``d`` can pass :data:`MAX_OPTICAL_DEPTH` on the way (each input
    finite, their product beyond float64). What the arithmetic reaches: the associated
    model's emission density ``extinction x colour`` and a segment's ``d`` times it (both
    methods); tau_c's ``tau x colour`` and ``d`` times it in the integral method. The exact
    tau_c colour is a weighted mean of the colours (<= the largest), so it needs no bound."""
    if tf.colour_model == "tau_c" and method == "exact":
        return
    colour = float(np.max(tf.knot_rgba[:, :3])) if tf.knot_rgba.size else 0.0
    if tf.colour_model == "tau_c":
        density = (float(np.max(tf.knot_tau)) if tf.knot_tau.size else 0.0) * colour
    else:
        density = tf.extinction * colour
    d_max = float(np.max(d))
    peak = max(density, density * d_max)   # Python floats: overflow gives inf, no exception
    if not peak <= MAX_OPTICAL_DEPTH:
        raise ValueError(f"extinction {tf.extinction:g} x colour up to {colour:g} x "
                         f"segment_length {d_max:g} gives emission up to {peak:g} per segment, "
                         f"beyond the {MAX_OPTICAL_DEPTH:g} float64 pre-integration handles; "
                         f"lower the colours, the extinction or the segment length")


# Scalars (and opacities) this far outside [0, 1] are float noise: clipped, not an error.
SCALAR_SLACK = 1e-9


def _check_unit(values, name):
    """float64 array of ``values`` in [0, 1]: ValueError naming ``name`` for NaN/inf or for
    values outside [0, 1] by more than :data:`SCALAR_SLACK` (within it they are clipped)."""
    try:
        x = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {values!r}") from None
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} is NaN or inf")
    if x.size and (x.min() < -SCALAR_SLACK or x.max() > 1.0 + SCALAR_SLACK):
        raise ValueError(f"{name} must lie in [0, 1], got values in "
                         f"[{x.min():.17g}, {x.max():.17g}]")
    return np.clip(x, 0.0, 1.0)


def _check_choice(value, choices, what):
    if value not in choices:
        raise ValueError(f"unknown {what} {value!r}; expected one of {tuple(choices)}")
    return value

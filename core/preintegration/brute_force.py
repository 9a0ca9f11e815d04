# SPDX-License-Identifier: GPL-3.0-or-later
"""Float64 brute force (tests only): many homogeneous sub-steps per segment."""

from __future__ import annotations

import numpy as np

from .checks import _check_depth, _check_length, _check_size, _check_tf, _check_unit
from .pieces import _phi


def reference_segments(tf, sf, sb, segment_length, substeps=4096, *, chunk=64):
    """Brute-force float64 reference: ``substeps`` homogeneous sub-steps per segment (plus a
    break at every knot crossing so jumps are not smeared), each evaluated at its midpoint,
    composited front to back.  Opacity is exact; colour converges O(1/substeps^2).
    Slow -- tests only.  Returns ``(..., 4)`` float64.
    """
    _check_tf(tf)
    d = _check_length(segment_length)
    _check_depth(tf, d)
    sf = _check_unit(sf, "sf")
    sb = _check_unit(sb, "sb")
    sf, sb = np.broadcast_arrays(sf, sb)
    shape = sf.shape
    sf, sb = sf.ravel(), sb.ravel()
    out = np.empty((sf.size, 4))
    uniform = np.linspace(0.0, 1.0, int(substeps) + 1)
    knots = tf.knots
    for start in range(0, sf.size, chunk):
        f = sf[start:start + chunk, None]
        b = sb[start:start + chunk, None]
        delta = b - f
        with np.errstate(divide="ignore", invalid="ignore"):
            wk = np.where(delta != 0.0, (knots[None, :] - f) / delta, 0.0)
        wk = np.clip(wk, 0.0, 1.0)
        omega = np.sort(np.concatenate([np.broadcast_to(uniform, (f.shape[0], uniform.size)),
                                        wk], axis=1), axis=1)
        h = np.diff(omega, axis=1) * d
        mid = f + 0.5 * (omega[:, 1:] + omega[:, :-1]) * delta
        tau = tf.extinction_at(mid)
        rgba = tf.classify(mid)
        depth = tau * h
        alpha = -np.expm1(-depth)
        if tf.colour_model == "tau_c":
            c = rgba[..., :3] * alpha[..., None]
        else:
            c = tf.extinction * rgba[..., :3] * (h * _phi(depth))[..., None]
        before = np.cumsum(depth, axis=1) - depth
        trans = np.exp(-before)
        out[start:start + chunk, :3] = np.sum(trans[..., None] * c, axis=1)
        out[start:start + chunk, 3] = -np.expm1(-np.sum(depth, axis=1))
    return out.reshape(shape + (4,))


def build_table_reference(tf, segment_length, size, substeps=4096):
    """float64 brute-force table (see :func:`reference_segments`); tests only."""
    n = _check_size(size)
    s = np.arange(n, dtype=np.float64) / (n - 1)
    return reference_segments(tf, s[:, None], s[None, :], segment_length, substeps)

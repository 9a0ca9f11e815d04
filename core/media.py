# SPDX-License-Identifier: GPL-3.0-or-later
"""Several media in one ray segment, from their separate pre-integrated segments (bpy-free).

Pre-integrating two transfer functions jointly would need a 4D table (front and back scalar
of each field). Instead every medium keeps its own 1D transfer function and 2D table, and a
segment's per-medium results are combined (:func:`combine_segments`). Each input is the
premultiplied ``(C_k, alpha_k)`` of medium ``k`` *alone* over the segment; the output is the
segment with all media present:

    D_k = -ln(1 - alpha_k)                 (the medium's optical depth over the segment)
    D = sum_k D_k,  alpha = 1 - exp(-D)    (optical depths add: exact for any segment)
    C = sum_k C_k * g(D) / g(D_k),  g(x) = (1 - e^-x) / x,  g(0) = 1

For homogeneous media this is exact: alone, ``C_k = e_k L g(D_k)``; together the emission
densities add, ``C = (sum e_k) L g(D)``. In words: each medium's colour is weighted by its
share of the segment's optical depth, and an emitting medium without extinction keeps its
full emission, attenuated by the others. For media that vary along the segment the rule is
approximate: it keeps each medium's optical depth exactly but loses where inside the segment
each medium sits (a dense front of one medium hides the other's emission behind it more
than the rule knows). :func:`joint_segment` integrates the true joint model;
``combined_error_table`` measures the rule against it. Max absolute colour error (colours
<= 1), two random 8-stop ramps, extinction 0.1-6, segment length 1, 3000 random segments
per setting, by the segment's total optical depth::

    optical depth of the segment               <= 0.1    <= 0.5    <= 2      <= 8
    front/back scalars anywhere in [0, 1]      3.3e-4    6.9e-3    5.8e-2    0.17
    back within 0.05 of front (smooth data)    2.4e-4    4.7e-3    4.1e-2    0.14

So the rule is good where a segment is optically thin, which the renderer's segments are at
one sample per voxel for smoke-like media (the midpoint split halves them again), and it
degrades for media that are dense inside a single voxel.
"""

from __future__ import annotations

import numpy as np


def _g(depth):
    """(1 - exp(-x)) / x with g(0) = 1, for x >= 0."""
    depth = np.asarray(depth, dtype=np.float64)
    small = depth < 1e-6
    safe = np.where(small, 1.0, depth)
    return np.where(small, 1.0 - 0.5 * depth, -np.expm1(-safe) / safe)


def combine_segments(parts):
    """Premultiplied RGBA of a segment holding every medium of ``parts`` (``(K, ..., 4)``:
    medium k alone over the same segment). Returns ``(..., 4)`` float64."""
    parts = np.asarray(parts, dtype=np.float64)
    if parts.ndim < 2 or parts.shape[-1] != 4:
        raise ValueError(f"parts must have shape (K, ..., 4), got {parts.shape}")
    if not np.all(np.isfinite(parts)):
        raise ValueError("parts must be finite")
    alpha = parts[..., 3]
    if np.any(alpha < 0.0) or np.any(alpha > 1.0) or np.any(parts[..., :3] < 0.0):
        raise ValueError("parts must be premultiplied RGBA with 0 <= alpha <= 1, colour >= 0")
    with np.errstate(divide="ignore"):
        depths = -np.log1p(-alpha)                      # inf for an opaque medium
    total = depths.sum(axis=0)
    out = np.empty(parts.shape[1:], dtype=np.float64)
    out[..., 3] = -np.expm1(-total)
    finite = np.isfinite(total)
    # Opaque (infinite depth): g(D) -> 1/D, each medium's share D_k / D of C_k / alpha_k; with
    # an infinite D_k that medium takes it all, the others' shares vanish.
    weight_opaque = np.where(np.isinf(depths), 1.0, 0.0)
    weight_opaque = weight_opaque / np.maximum(weight_opaque.sum(axis=0), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(finite, _g(np.where(finite, total, 0.0)), 0.0) / _g(
            np.where(np.isfinite(depths), depths, 0.0))
        weight = np.where(finite, weight, weight_opaque)
    out[..., :3] = (parts[..., :3] * weight[..., None]).sum(axis=0)
    return out


def joint_segment(tfs, sf, sb, length, substeps=4096):
    """The true joint model over one segment, for measuring :func:`combine_segments`:
    media ``tfs`` (each with ``extinction_at``/``emission_at``) whose scalars run linearly
    from ``sf[k]`` to ``sb[k]``; extinction and emission densities add. Midpoint rule with
    ``substeps`` steps, premultiplied front to back. Arrays broadcast over segments:
    ``sf``/``sb`` are ``(K, ...)``. Returns ``(..., 4)`` float64."""
    sf = np.asarray(sf, dtype=np.float64)
    sb = np.asarray(sb, dtype=np.float64)
    if sf.shape != sb.shape or sf.shape[0] != len(tfs):
        raise ValueError("sf and sb must have shape (K, ...) with K = len(tfs)")
    if not (np.isfinite(length) and length > 0.0):
        raise ValueError(f"length must be finite and > 0, got {length}")
    dt = length / substeps
    shape = sf.shape[1:]
    colour = np.zeros(shape + (3,))
    transmittance = np.ones(shape)
    for i in range(substeps):
        t = (i + 0.5) / substeps
        tau = np.zeros(shape)
        emission = np.zeros(shape + (3,))
        for k, tf in enumerate(tfs):
            s = sf[k] + (sb[k] - sf[k]) * t
            tau = tau + tf.extinction_at(s)
            emission = emission + tf.emission_at(s)
        step_alpha = -np.expm1(-tau * dt)
        weight = np.where(tau * dt > 1e-12, step_alpha / np.where(tau > 0.0, tau, 1.0), dt)
        colour += (transmittance * weight)[..., None] * emission
        transmittance = transmittance * (1.0 - step_alpha)
    return np.concatenate([colour, (1.0 - transmittance)[..., None]], axis=-1)


def combined_error_table(tfs, length, count=4000, seed=0, depth_bins=(0.1, 0.5, 2.0, 8.0),
                         substeps=2048, spread=1.0):
    """Max absolute colour error of :func:`combine_segments` against :func:`joint_segment`
    for random segments, by the combined segment's optical depth (``{bin: error}``).
    ``spread``: how far a segment's back scalar may lie from its front one (1: anywhere;
    0.05: neighbouring voxels of a smooth field)."""
    from .preintegration import segment_rgba
    rng = np.random.default_rng(seed)
    sf = rng.random((len(tfs), count))
    sb = np.clip(sf + (rng.random((len(tfs), count)) * 2.0 - 1.0) * spread, 0.0, 1.0)
    parts = np.stack([segment_rgba(tf, sf[k], sb[k], length) for k, tf in enumerate(tfs)])
    combined = combine_segments(parts)
    exact = joint_segment(tfs, sf, sb, length, substeps)
    with np.errstate(divide="ignore"):
        depth = -np.log1p(-np.minimum(exact[..., 3], 1.0 - 1e-16))
    error = np.abs(combined[..., :3] - exact[..., :3]).max(axis=-1)
    table, lower = {}, 0.0
    for upper in depth_bins:
        inside = (depth > lower) & (depth <= upper)
        table[upper] = float(error[inside].max()) if np.any(inside) else None
        lower = upper
    return table

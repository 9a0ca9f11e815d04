# SPDX-License-Identifier: GPL-3.0-or-later
"""The noise of the procedural effects (``core.effects``), bpy-free and deterministic.

Value noise on a periodic 64³ lattice (numpy's PCG64), interpolated separably (three small
matrix products per octave over the lattice cells in reach) and summed as fBm, in float32
in a fixed order; smooth 1-D noise of time, exactly periodic in a loop's period when given;
and the rounding that makes every rate a whole number of cycles per loop.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["F32", "LATTICE", "fbm", "fbm_on_axes", "flow_period", "grid_axis", "smoothstep",
           "time_noise", "time_noise_rate", "value_noise", "whole_rate"]

LATTICE = 64          # the periodic lattice's edge (cells)
F32 = np.float32


def grid_axis(n):
    """The voxel centres of an n-voxel edge of [-1, 1]."""
    return ((np.arange(n, dtype=np.float64) + 0.5) / n * 2.0 - 1.0)


@lru_cache(maxsize=48)
def _lattice(seed):
    lattice = np.random.default_rng(seed).uniform(-1.0, 1.0, (LATTICE,) * 3).astype(F32)
    lattice.flags.writeable = False
    return lattice


def _weights(coordinates, size):
    """Interpolation along one axis of a periodic lattice of ``size`` cells as a matrix:
    (weights (len(coordinates), k), the k lattice indices they read), smoothstep weights at
    fractional lattice ``coordinates`` (1-D)."""
    base = np.floor(coordinates)
    f = coordinates - base
    f = f * f * (3.0 - 2.0 * f)
    i0 = base.astype(np.int64) % size
    i1 = (i0 + 1) % size
    used, inverse = np.unique(np.concatenate([i0, i1]), return_inverse=True)
    m = len(coordinates)
    weights = np.zeros((m, len(used)), F32)
    rows = np.arange(m)
    weights[rows, inverse[:m]] = 1.0 - f
    weights[rows, inverse[m:]] += f
    return weights, used


def _noise_on_axes(axes, frequency, seed, stretch=(1.0, 1.0, 1.0)):
    """Value noise in [-1, 1] on the grid of the 1-D coordinate arrays ``axes`` (units),
    ``frequency`` lattice cells per unit (times ``stretch`` per axis): the lattice cells in
    reach, interpolated separably (three small matrix products)."""
    matrices = [_weights(np.asarray(axes[a], np.float64) * frequency * stretch[a]
                         + LATTICE / 2.0, LATTICE) for a in range(3)]
    (wx, ux), (wy, uy), (wz, uz) = matrices
    cells = _lattice(seed)[np.ix_(ux, uy, uz)]
    result = np.tensordot(wx, cells, axes=(1, 0))          # (nx, ky, kz)
    result = np.matmul(wy, result)                          # (nx, ny, kz)
    return np.ascontiguousarray(result @ wz.T)              # (nx, ny, nz)


def fbm_on_axes(axes, seed, frequency=2.0, octaves=4, gain=0.5, stretch=(1.0, 1.0, 1.0)):
    total = None
    amplitude, norm = 1.0, 0.0
    for octave in range(octaves):
        layer = _noise_on_axes(axes, frequency * 2 ** octave, seed * 101 + octave, stretch)
        total = layer * F32(amplitude) if total is None else total + layer * F32(amplitude)
        norm += amplitude
        amplitude *= gain
    return total * F32(1.0 / norm)


def value_noise(n, frequency, seed, offset=(0.0, 0.0, 0.0)):
    """Smooth value noise in [-1, 1] at the n³ voxel centres of [-1, 1]³: ``frequency``
    lattice cells per unit, the pattern shifted by ``offset`` (units)."""
    return _noise_on_axes([grid_axis(n) + offset[a] for a in range(3)], frequency, seed)


def fbm(n, seed, frequency=2.0, octaves=4, offset=(0.0, 0.0, 0.0), gain=0.5):
    """Fractal sum of ``octaves`` value noises, each twice the frequency and ``gain`` times
    the amplitude of the last, normalised to about [-1, 1]."""
    return fbm_on_axes([grid_axis(n) + offset[a] for a in range(3)], seed, frequency, octaves,
                        gain)


def smoothstep(edge0, edge1, x):
    """Hermite step from edge0 to edge1 (either order; equal edges: a hard step)."""
    edge0 = np.asarray(edge0, F32)
    width = np.asarray(edge1, F32) - edge0
    width = np.where(np.abs(width) > 1e-6, width, np.where(width < 0, F32(-1e-6),
                                                           F32(1e-6)))
    t = np.clip((np.asarray(x, F32) - edge0) / width, F32(0.0), F32(1.0))
    return t * t * (F32(3.0) - F32(2.0) * t)


# ------------------------------------------------------------------ time

@lru_cache(maxsize=64)
def _knots(seed, count):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, count)


def time_noise(t, seed, rate, period=None, octaves=2):
    """Smooth 1-D noise in about [-1, 1] of time ``t`` (seconds, scalar or array), about
    ``rate`` wiggles per second; with ``period`` exactly periodic in it (the knots wrap)."""
    t = np.asarray(t, np.float64)
    total, norm, amplitude = 0.0, 0.0, 1.0
    for octave in range(octaves):
        r = rate * 2 ** octave
        count = max(2, round(r * period)) if period else 4096
        if period:
            r = count / period
        knots = _knots(seed * 31 + octave, count)
        s = t * r
        base = np.floor(s)
        f = s - base
        f = f * f * (3.0 - 2.0 * f)
        i0 = base.astype(np.int64) % count
        value = knots[i0] * (1.0 - f) + knots[(i0 + 1) % count] * f
        total = total + amplitude * value
        norm += amplitude
        amplitude *= 0.5
    return total / norm


def time_noise_rate(t, seed, rate, period=None, dt=1e-3):
    """d/dt of ``time_noise`` (per second), by a central difference."""
    return (time_noise(t + dt, seed, rate, period) - time_noise(t - dt, seed, rate, period)) \
        / (2.0 * dt)


def flow_period(nominal, period):
    """(flow period T, renewals per loop or None): ``nominal`` seconds, or the loop ``period``
    divided by the whole number nearest to period / nominal."""
    if not period:
        return nominal, None
    cycles = max(1, round(period / nominal))
    return period / cycles, cycles


def whole_rate(rate, period):
    """``rate`` (cycles per second) rounded to a whole number of cycles per loop period."""
    if not period or rate == 0.0:
        return rate
    return max(1, round(abs(rate) * period)) / period * math.copysign(1.0, rate)

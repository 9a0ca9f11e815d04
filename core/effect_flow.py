# SPDX-License-Identifier: GPL-3.0-or-later
"""The medium of a procedural effect (``core.effects``) and its flow, bpy-free.

``Box``: the voxels that hold the medium. ``curl_noise``: divergence-free turbulence.
``flow_noise``: fBm carried by a velocity with a two-phase flow map (``core.effects``'
module docstring, *Time*). ``effect_grids``: a generator's grids on the whole grid, with the
velocity at which the effect is seen to move (*Velocity* there) when asked.
"""

from __future__ import annotations

import math

import numpy as np

from .effect_noise import F32, fbm_on_axes, grid_axis

__all__ = ["ZERO", "Box", "curl_noise", "effect_grids", "empty_grids", "flow_noise"]

ZERO = (0.0, 0.0, 0.0)  # no velocity: a shape that holds still


class Box:
    """The voxels of the n³ grid whose centres lie in [lo, hi] (x, y, z): their coordinates as
    open-grid float32 arrays ``x`` (nx, 1, 1), ``y`` (1, ny, 1), ``z`` (1, 1, nz)."""

    def __init__(self, n, lo=(-1.0, -1.0, -1.0), hi=(1.0, 1.0, 1.0)):
        self.n, self.h = n, 2.0 / n
        axis = grid_axis(n)
        self.slices, self.axes = [], []
        for a in range(3):
            i0 = int(np.searchsorted(axis, lo[a] - self.h, "left"))
            i1 = int(np.searchsorted(axis, hi[a] + self.h, "right"))
            i0, i1 = max(0, min(i0, n - 3)), min(n, max(i1, i0 + 3))
            self.slices.append(slice(i0, i1))
            self.axes.append(axis[i0:i1])
        self.shape = tuple(len(a) for a in self.axes)
        self.x = self.axes[0].astype(F32).reshape(-1, 1, 1)
        self.y = self.axes[1].astype(F32).reshape(1, -1, 1)
        self.z = self.axes[2].astype(F32).reshape(1, 1, -1)

    def full(self, array):
        out = np.zeros((self.n,) * 3, F32)
        out[tuple(self.slices)] = np.clip(array, 0.0, 1.0)
        return out

    def full_velocity(self, velocity):
        out = np.zeros((self.n,) * 3 + (3,), F32)
        inside = out[tuple(self.slices)]
        for a in range(3):
            inside[..., a] = velocity[a]
        return out


def _broadcast(values, shape):
    return [np.broadcast_to(np.asarray(v, F32), shape) for v in values]


def curl_noise(box, seed, frequency, amplitude, frame=None):
    """A divergence-free turbulent velocity: the curl of three fBm potentials at
    ``frequency`` cells per unit, scaled so its RMS speed is about ``amplitude`` (units per
    second). ``frame``: (origin, scale) per axis, the potentials then live in the coordinates
    u = (x - origin)·scale (the velocity returned is in u units per second)."""
    origin, scale = frame or ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    axes = [(box.axes[a] - origin[a]) * scale[a] for a in range(3)]
    spacing = [box.h * scale[a] for a in range(3)]
    psi = [fbm_on_axes(axes, seed * 7 + k, frequency, 2) for k in range(3)]

    def d(component, axis):
        return np.gradient(psi[component], spacing[axis], axis=axis)
    k = F32(amplitude / (frequency * 1.9))
    return [(d(2, 1) - d(1, 2)) * k, (d(0, 2) - d(2, 0)) * k, (d(1, 0) - d(0, 1)) * k]


def _gather(grid, coords):
    """Trilinear interpolation of ``grid`` at fractional voxel indices ``coords`` (three
    float32 arrays of one shape), clamped to the grid."""
    sizes = grid.shape
    bases, fractions = [], []
    for c, size in zip(coords, sizes):
        c = np.clip(c, F32(0.0), F32(size - 1.001))
        b = c.astype(np.int32)
        bases.append(b)
        fractions.append(c - b)
    sx, sy = sizes[1] * sizes[2], sizes[2]
    index = bases[0] * np.int32(sx) + bases[1] * np.int32(sy) + bases[2]
    flat = grid.reshape(-1)
    fx, fy, fz = fractions

    def at(offset):
        return np.take(flat, index + np.int32(offset) if offset else index)

    def lerp(a, b, f):
        return a + (b - a) * f
    c00 = lerp(at(0), at(sx), fx)
    c10 = lerp(at(sy), at(sx + sy), fx)
    c01 = lerp(at(1), at(sx + 1), fx)
    c11 = lerp(at(sy + 1), at(sx + sy + 1), fx)
    return lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)


def _phase_seed(seed, phase, renewal):
    return (seed * 7919 + phase * 104729 + renewal * 15485863 + 17) % (2 ** 31)


def flow_noise(box, time, seed, velocity, flow, frequency=2.0, octaves=4, gain=0.5,
                stretch=(1.0, 1.0, 1.0), frame=None, warp=None, shift=None, limit=1.0):
    """fBm carried by ``velocity`` (three arrays, units per second, in the noise's
    coordinates u = (x - origin)·scale of ``frame``) with a two-phase flow map of flow
    ``(T, renewals)`` (see the module). ``warp`` = (strength, seed): each texture is first
    domain-warped (sampled where three other noises push each point, up to ``strength``
    units), so the warped pattern is what flows. ``shift`` (three arrays, u units): where the
    whole pattern is moved to now (a flame's sway), on top of the flow; the pattern then
    moves at the flow plus the shift's rate. About [-1, 1], the noise's own contrast at all
    times. Displacements are clipped to ``limit`` u units."""
    period, renewals = flow
    origin, scale = frame or ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    velocity = _broadcast(velocity, box.shape)
    spacing = [box.h * scale[a] for a in range(3)]
    u0 = [(box.axes[a][0] - origin[a]) * scale[a] for a in range(3)]
    shift = _broadcast(shift or ZERO, box.shape)
    reach = [min(limit, float(np.abs(velocity[a]).max()) * period / 2.0)
             + min(limit, float(np.abs(shift[a]).max())) for a in range(3)]
    pad = [int(math.ceil(reach[a] / spacing[a])) + 1 for a in range(3)]

    axes = [u0[a] + (np.arange(box.shape[a] + 2 * pad[a]) - pad[a]) * spacing[a]
            for a in range(3)]
    if warp is not None:
        # the warped texture is drawn from a grid twice as coarse (it is soft; half the work)
        strength, warp_seed = warp
        push = [fbm_on_axes(axes, warp_seed + k, 1.2, 3) * F32(strength) for k in (1, 2, 3)]
        coarse = [2.0 * spacing[a] for a in range(3)]
        extra = [int(math.ceil(float(np.abs(push[a]).max()) / coarse[a])) + 1 for a in range(3)]
        wide = [axes[a][0] + (np.arange(int(math.ceil(len(axes[a]) / 2.0)) + 1 + 2 * extra[a])
                              - extra[a]) * coarse[a] for a in range(3)]
        pushed = [(np.arange(len(axes[a]), dtype=F32).reshape(
            [-1 if b == a else 1 for b in range(3)]) * F32(spacing[a]) + push[a])
            / F32(coarse[a]) + F32(extra[a]) for a in range(3)]
    index = [np.arange(box.shape[a], dtype=F32).reshape([-1 if b == a else 1 for b in range(3)])
             + F32(pad[a]) for a in range(3)]
    total, weights = None, 0.0
    for phase in (0, 1):
        s = time / period + 0.5 * phase
        renewal = math.floor(s)
        progress = s - renewal
        weight = math.sin(math.pi * progress) ** 2      # the two phases' weights sum to 1
        if weight < 1e-6:
            continue
        if renewals:
            renewal %= renewals
        phase_seed = _phase_seed(seed, phase, renewal)
        if warp is None:
            texture = fbm_on_axes(axes, phase_seed, frequency, octaves, gain, stretch)
        else:
            texture = _gather(fbm_on_axes(wide, phase_seed, frequency, octaves, gain, stretch),
                              pushed)
        lag = F32((progress - 0.5) * period)
        coords = [index[a] - (np.clip(velocity[a] * lag, -limit, limit)
                              + np.clip(shift[a], -limit, limit)) / F32(spacing[a])
                  for a in range(3)]
        sample = _gather(texture, coords)
        total = sample * F32(weight) if total is None else total + sample * F32(weight)
        weights += weight * weight
    return total * F32(1.0 / math.sqrt(weights))



def empty_grids(n, with_velocity):
    grids = {"density": np.zeros((n,) * 3, F32), "flame": np.zeros((n,) * 3, F32)}
    if with_velocity:
        grids["velocity"] = np.zeros((n,) * 3 + (3,), F32)
    return grids


def _blur(array, reach=2):
    """Box blur over (2·reach + 1)³ voxels, the edges clamped."""
    out = array
    for axis in range(3):
        padded = np.pad(out, [(reach + 1, reach) if a == axis else (0, 0) for a in range(3)],
                        mode="edge")
        total = np.cumsum(padded, axis=axis, dtype=np.float64)
        size = out.shape[axis]
        upper = np.take(total, np.arange(2 * reach + 1, 2 * reach + 1 + size), axis=axis)
        lower = np.take(total, np.arange(0, size), axis=axis)
        out = ((upper - lower) / (2 * reach + 1)).astype(F32)
    return out


def _seen_velocity(box, rebuild, textures, grids, carried, flow):
    """The velocity at which the effect is seen to move: ``carried`` (what moves its whole
    shape and texture alike: a flame's sway, a portal's turn) plus the ``flow`` that carries
    its ``textures`` (three arrays each, box units per second), the latter scaled by how much
    of the picture's change that flow explains there: 0 where the shape holds still while
    its medium flows through it (a flame's steady base), 1 where everything is carried. The
    factor is the least-squares one, over a 5³ neighbourhood, that makes moving the grids
    along the flow reproduce how they change when their textures flow for a moment and the
    effect's own clock runs on (``rebuild(textures, dt)``: the grids dt seconds later from
    the given textures; a fireball cools and burns out as it grows)."""
    flow = _broadcast(flow, box.shape)
    carried = _broadcast(carried, box.shape)
    fast = max(float(np.abs(f).max()) for f in flow)
    if fast < 1e-9:
        return carried
    field = sum(grids.values())
    gradient = np.gradient(field, box.h)
    along = flow[0] * gradient[0] + flow[1] * gradient[1] + flow[2] * gradient[2]
    delta = 0.25 * box.h / fast               # a quarter voxel's move
    moved = []
    for texture in textures:
        slope = np.gradient(texture, box.h)
        moved.append(texture - F32(delta) * (flow[0] * slope[0] + flow[1] * slope[1]
                                             + flow[2] * slope[2]))
    rate = (sum(rebuild(moved, delta).values()) - field) / F32(delta)
    agreement = _blur(-rate * along)
    strength = _blur(along * along)
    share = np.clip(agreement / (strength + F32(1e-3) * float(strength.mean()) + F32(1e-12)),
                    0.0, 1.0)
    return [carried[a] + share * flow[a] for a in range(3)]


def effect_grids(box, with_velocity, rebuild, textures, carried, flow):
    """The grids ``rebuild(textures, 0)`` on the whole grid, with the seen velocity when
    asked."""
    grids = rebuild(textures, 0.0)
    out = {name: box.full(array) for name, array in grids.items()}
    if with_velocity:
        velocity = _seen_velocity(box, rebuild, textures, grids, carried, flow)
        out["velocity"] = box.full_velocity(velocity)
    return out

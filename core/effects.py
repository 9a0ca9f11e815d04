# SPDX-License-Identifier: GPL-3.0-or-later
"""Procedural volumetric effects without a simulation, bpy-free and deterministic.

Every generator takes ``(n, time, seed, **parameters)`` and returns ``{grid name: float32
array (n, n, n) in [0, 1]}`` over the cube [-1, 1]³ (x, y, z; z up): ``density`` (what
absorbs or scatters) and, for fire and magic, ``flame`` (what glows). ``time`` (seconds)
moves the noise, so a sequence of times plays the effect; ``seed`` picks the noise. The same
arguments give the same arrays, bit for bit, on every machine (numpy's PCG64 generator and
float64 arithmetic).

The noise is value noise on a periodic random lattice, interpolated with a smoothstep
separably along each axis (so a 128³ octave is three passes of 1-D interpolation, not a
trilinear gather) and summed over octaves (fBm). Moving the sample coordinates with time
scrolls the lattice (flames rise, fog drifts, a portal turns).

``GENERATORS`` lists them with their parameters' allowed ranges (the preset schema checks
presets against it).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GENERATORS", "RESOLUTIONS", "fbm", "generate", "value_noise"]

# The preset schema's resolution tiers (voxels per edge).
RESOLUTIONS = {"low": 32, "medium": 64, "high": 128}
LATTICE = 64          # the periodic lattice's edge (cells)


def _axis(n):
    return (np.arange(n, dtype=np.float64) + 0.5) / n * 2.0 - 1.0


def _grid(n):
    x = _axis(n)
    return np.meshgrid(x, x, x, indexing="ij")


def _interpolate_axis(values, coordinates, axis):
    """``values`` interpolated along ``axis`` at fractional lattice ``coordinates`` (1-D),
    with a smoothstep weight and periodic wrap."""
    size = values.shape[axis]
    base = np.floor(coordinates)
    f = coordinates - base
    f = f * f * (3.0 - 2.0 * f)
    i0 = base.astype(np.int64) % size
    i1 = (i0 + 1) % size
    shape = [1] * values.ndim
    shape[axis] = len(coordinates)
    f = f.reshape(shape)
    return np.take(values, i0, axis=axis) * (1.0 - f) + np.take(values, i1, axis=axis) * f


def value_noise(n, frequency, seed, offset=(0.0, 0.0, 0.0)):
    """Smooth value noise in [-1, 1] at the n³ voxel centres of [-1, 1]³: ``frequency``
    lattice cells per unit, the pattern shifted by ``offset`` (units)."""
    rng = np.random.default_rng(seed)
    lattice = rng.uniform(-1.0, 1.0, (LATTICE, LATTICE, LATTICE))
    result = lattice
    for axis in range(3):
        coordinates = (_axis(n) + offset[axis]) * frequency + LATTICE / 2.0
        result = _interpolate_axis(result, coordinates, axis)
    return result


def fbm(n, seed, frequency=2.0, octaves=4, offset=(0.0, 0.0, 0.0), gain=0.5):
    """Fractal sum of ``octaves`` value noises, each twice the frequency and ``gain`` times
    the amplitude of the last, normalised to about [-1, 1]."""
    total = np.zeros((n, n, n))
    amplitude, norm = 1.0, 0.0
    for octave in range(octaves):
        total += amplitude * value_noise(n, frequency * 2 ** octave, seed * 101 + octave, offset)
        norm += amplitude
        amplitude *= gain
    return total / norm


def _smoothstep(edge0, edge1, x):
    """Hermite step from edge0 to edge1 (either order; equal edges: a hard step)."""
    width = np.asarray(edge1 - edge0, dtype=np.float64)
    safe = np.where(np.abs(width) > 1e-12, width, np.where(width < 0, -1e-12, 1e-12))
    t = np.clip((x - edge0) / safe, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _unit(array):
    return np.clip(array, 0.0, 1.0).astype(np.float32)


# ------------------------------------------------------------------ the effects

def fireball(n, time=0.0, seed=0, radius=0.55, turbulence=0.35, heat=1.0, speed=0.4):
    """A noise-displaced ball of fire: hot core, sooty rim."""
    X, Y, Z = _grid(n)
    r = np.sqrt(X ** 2 + Y ** 2 + Z ** 2)
    noise = fbm(n, seed, 2.5, 4, (0.0, 0.0, -speed * time))
    surface = radius * (1.0 + turbulence * noise)
    density = _smoothstep(surface + 0.12, surface - 0.1, r)
    flame = heat * _smoothstep(surface * 0.95, surface * 0.25, r) * (0.75 + 0.25 * noise)
    return {"density": _unit(density), "flame": _unit(flame)}


def cone_flame(n, time=0.0, seed=0, height=1.6, width=0.35, flicker=0.3, speed=1.2,
               smoke=0.0):
    """A flame rising from the bottom: a cone narrowing upward, its edge torn by noise that
    moves up with time; ``smoke`` adds soot above it."""
    X, Y, Z = _grid(n)
    h = (Z + 1.0) / height                      # 0 at the base, 1 at the tip
    noise = fbm(n, seed, 3.0, 4, (0.0, 0.0, -speed * time))
    profile = width * np.clip(1.0 - h, 0.0, 1.0) ** 0.7 * (1.0 + flicker * noise)
    radial = np.sqrt(X ** 2 + Y ** 2)
    flame = _smoothstep(profile, profile * 0.3, radial) * (h <= 1.0) * (h >= 0.0)
    flame = flame * (1.0 - 0.5 * h)
    density = 0.4 * flame
    if smoke > 0.0:
        plume = _smoothstep(width * (0.8 + 1.2 * h) * (1.0 + 0.35 * noise), 0.0, radial)
        plume *= _smoothstep(0.6, 1.0, h) * _smoothstep(1.0, 0.45, Z)   # thins out on top
        density = np.maximum(density, smoke * plume * (0.6 + 0.4 * noise))
    return {"density": _unit(density), "flame": _unit(flame)}


def height_fog(n, time=0.0, seed=0, falloff=0.35, base=0.8, drift=0.15, patchiness=0.4):
    """Exponential height fog: dense at the ground (z = -1), thinning upward, drifting."""
    X, Y, Z = _grid(n)
    noise = fbm(n, seed, 1.5, 3, (drift * time, 0.3 * drift * time, 0.0))
    density = base * np.exp(-(Z + 1.0) / falloff) * (1.0 - patchiness * (0.5 - 0.5 * noise))
    # soft sides: a fog bank, not a box
    edge = np.maximum(np.abs(X), np.abs(Y))
    density *= _smoothstep(1.0, 0.55 + 0.15 * noise, edge)
    return {"density": _unit(density)}


def billow_cloud(n, time=0.0, seed=0, coverage=0.55, billow=0.6, drift=0.05):
    """A cumulus: billowy (1 - |noise|) fBm inside a flattened ellipsoid, flat-bottomed."""
    X, Y, Z = _grid(n)
    noise = fbm(n, seed, 2.0, 5, (drift * time, 0.0, 0.0))
    billows = 1.0 - np.abs(fbm(n, seed + 7, 3.0, 4, (drift * time, 0.0, 0.0)))
    shape = 1.0 - np.sqrt((X / 0.9) ** 2 + (Y / 0.9) ** 2 + ((Z + 0.1) / 0.55) ** 2)
    shape = shape * _smoothstep(-0.45, -0.3, Z)          # flat base
    density = _smoothstep(1.0 - coverage, 1.0, shape + 0.35 * noise + billow * 0.25 * billows)
    return {"density": _unit(density)}


def orb(n, time=0.0, seed=0, radius=0.5, shells=3.0, pulse=1.5):
    """An energy orb: glowing concentric shells that pulse, a little noise on each."""
    X, Y, Z = _grid(n)
    r = np.sqrt(X ** 2 + Y ** 2 + Z ** 2)
    noise = fbm(n, seed, 3.0, 3, (0.0, 0.0, 0.2 * time))
    phase = 2.0 * math.pi * (shells * r / radius - pulse * time)
    rings = 0.5 + 0.5 * np.cos(phase + 1.5 * noise)
    flame = rings ** 3 * _smoothstep(radius * 1.1, radius * 0.4, r)
    core = _smoothstep(radius * 0.35, 0.0, r)
    return {"density": _unit(0.15 * flame), "flame": _unit(np.maximum(flame, core))}


def portal(n, time=0.0, seed=0, radius=0.6, thickness=0.18, twist=4.0, speed=1.0):
    """A swirling ring standing in the xz plane: arms wound around the axis, turning."""
    X, Y, Z = _grid(n)
    rho = np.sqrt(X ** 2 + Z ** 2)
    angle = np.arctan2(Z, X)
    noise = fbm(n, seed, 3.0, 3, (0.0, 0.0, 0.0))
    arms = 0.5 + 0.5 * np.cos(3.0 * angle + twist * rho - 2.0 * math.pi * speed * time
                              + 2.0 * noise)
    ring = _smoothstep(thickness, 0.0, np.abs(rho - radius)) * _smoothstep(0.15, 0.0, np.abs(Y))
    disc = _smoothstep(radius, radius * 0.5, rho) * _smoothstep(0.06, 0.0, np.abs(Y))
    flame = np.maximum(ring * (0.4 + 0.6 * arms), 0.5 * disc * arms)
    return {"density": _unit(0.2 * flame), "flame": _unit(flame)}


def nebula(n, time=0.0, seed=0, warp=0.8, density_scale=0.9, drift=0.02):
    """Domain-warped noise: a base fBm sampled where three other noises push each point
    (up to ``warp`` × a quarter of the box), which draws it out into filaments; the densest
    gas glows."""
    from .volume import trilinear_clamped
    X, Y, Z = _grid(n)
    offset = (drift * time, 0.0, 0.0)
    base = fbm(n, seed, 2.0, 5, offset)
    push = np.stack([fbm(n, seed + k, 1.2, 3, offset) for k in (1, 2, 3)], axis=-1)
    index = np.stack(np.meshgrid(*[np.arange(n, dtype=np.float64)] * 3, indexing="ij"),
                     axis=-1)
    warped = np.abs(trilinear_clamped(base, index + warp * 0.25 * n * push))
    falloff = _smoothstep(1.0, 0.3, np.sqrt(X ** 2 + Y ** 2 + Z ** 2))
    density = density_scale * _smoothstep(0.15, 0.9, 1.0 - warped) * falloff
    flame = _smoothstep(0.55, 1.0, density) * (0.5 + 0.5 * push[..., 0])
    return {"density": _unit(density), "flame": _unit(flame)}


# name: (function, {parameter: (minimum, maximum)})
GENERATORS = {
    "fireball": (fireball, {"radius": (0.1, 0.9), "turbulence": (0.0, 1.0),
                            "heat": (0.0, 2.0), "speed": (0.0, 5.0)}),
    "cone_flame": (cone_flame, {"height": (0.2, 2.0), "width": (0.05, 0.9),
                                "flicker": (0.0, 1.0), "speed": (0.0, 5.0),
                                "smoke": (0.0, 1.0)}),
    "height_fog": (height_fog, {"falloff": (0.05, 2.0), "base": (0.0, 1.0),
                                "drift": (0.0, 2.0), "patchiness": (0.0, 1.0)}),
    "billow_cloud": (billow_cloud, {"coverage": (0.05, 1.0), "billow": (0.0, 1.0),
                                    "drift": (0.0, 1.0)}),
    "orb": (orb, {"radius": (0.1, 0.9), "shells": (0.5, 8.0), "pulse": (0.0, 5.0)}),
    "portal": (portal, {"radius": (0.2, 0.9), "thickness": (0.02, 0.5),
                        "twist": (0.0, 12.0), "speed": (0.0, 5.0)}),
    "nebula": (nebula, {"warp": (0.0, 2.0), "density_scale": (0.0, 1.0),
                        "drift": (0.0, 1.0)}),
}


def check_parameters(name, parameters, where="generator"):
    """Raise ValueError naming ``where`` and the key unless ``name`` is a generator and every
    parameter is one of its own, a number within its range."""
    if name not in GENERATORS:
        raise ValueError(f"{where}.name: unknown generator {name!r}; expected one of "
                         f"{sorted(GENERATORS)}")
    allowed = GENERATORS[name][1]
    for key, value in parameters.items():
        if key not in allowed:
            raise ValueError(f"{where}.parameters.{key}: not a parameter of {name!r} "
                             f"(it has {sorted(allowed)})")
        lo, hi = allowed[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"{where}.parameters.{key}: {value!r} is outside [{lo}, {hi}]")


def generate(name, n, time=0.0, seed=0, parameters=None):
    """The grids of generator ``name`` at ``n`` voxels per edge (see the module)."""
    parameters = dict(parameters or {})
    check_parameters(name, parameters)
    if not (isinstance(n, int) and 4 <= n <= 512):
        raise ValueError(f"resolution must be an integer in [4, 512], got {n!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return GENERATORS[name][0](n, float(time), seed, **parameters)

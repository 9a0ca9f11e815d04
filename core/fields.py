# SPDX-License-Identifier: GPL-3.0-or-later
"""Procedural scalar fields and test transfer functions (numpy only, deterministic).

Every field is a float32 array indexed ``[x, y, z]`` with values in [0, 1], sampled at voxel
centres. Fields are defined in *normalised box coordinates* ``p`` in [-1, 1]^3: voxel ``i``
of ``n`` has ``p = (i + 0.5) / n * 2 - 1``, so ``p`` is independent of the voxel size the
caller later gives the ``VolumeGrid`` (box half-edge = 1 normalised unit).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "normalised_coords",
    "associated_legendre",
    "spherical_harmonic",
    "sphere_distance",
    "homogeneous",
    "demo_field",
    "value_noise",
    "random_high_frequency_ramp",
]


def _shape3(n) -> tuple:
    shape = (int(n),) * 3 if np.isscalar(n) else tuple(int(v) for v in n)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"n must be a positive int or a 3-tuple, got {n!r}")
    return shape


def normalised_coords(n) -> np.ndarray:
    """Voxel-centre coordinates in [-1, 1]^3, shape ``(nx, ny, nz, 3)`` float64."""
    axes = [(np.arange(k) + 0.5) / k * 2.0 - 1.0 for k in _shape3(n)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def associated_legendre(l: int, m: int, x) -> np.ndarray:
    """Associated Legendre function ``P_l^m(x)`` (Condon–Shortley phase), ``0 <= m <= l``.

    Standard stable recurrence in ``l`` starting from ``P_m^m``.
    """
    if not (0 <= m <= l):
        raise ValueError("need 0 <= m <= l")
    x = np.asarray(x, dtype=np.float64)
    somx2 = np.sqrt(np.clip(1.0 - x * x, 0.0, None))
    double_factorial = math.prod(range(1, 2 * m, 2)) if m > 0 else 1
    p_mm = (-1.0) ** m * double_factorial * somx2**m
    if l == m:
        return p_mm
    p_prev, p_cur = p_mm, x * (2 * m + 1) * p_mm
    for ll in range(m + 2, l + 1):
        p_prev, p_cur = p_cur, ((2 * ll - 1) * x * p_cur - (ll + m - 1) * p_prev) / (ll - m)
    return p_cur


def spherical_harmonic(n=16, l: int = 4, m: int = 3) -> np.ndarray:
    """The paper's Fig. 7/10 test field: a spherical harmonic (Legendre) function on ``n``^3.

    ``s(p) = 0.5 + 0.5 * w(r) * Y(theta, phi)`` with the real harmonic
    ``Y = P_l^m(cos theta) cos(m phi) / max|P_l^m|`` (so ``|Y| <= 1``), ``r = |p|`` in
    normalised box units, and the radial envelope ``w(r) = sin(pi * min(r, 1))`` that is 0
    at the centre and outside the inscribed sphere and 1 at ``r = 1/2``. The field is smooth
    inside the sphere, ``s = 0.5`` in the box corners, and its range is [0, 1] up to sampling.

    Default ``l = 4, m = 3``: ``2(l - m) + 2m = 8`` lobes of alternating sign around the
    z axis; on 16^3 neighbouring voxels differ by 0.01 (median), over 0.13 for 10% of
    pairs and up to 0.5 near the z axis — with a random high-frequency ramp a ray crosses several ramp stops between
    adjacent voxels, the regime of the
    paper's Fig. 10 where post-classification at one sample per voxel misses features
    and pre-integration does not.
    """
    p = normalised_coords(n)
    r = np.linalg.norm(p, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_theta = np.where(r > 0, p[..., 2] / np.where(r > 0, r, 1.0), 1.0)
    phi = np.arctan2(p[..., 1], p[..., 0])
    # Normalise by the maximum of |P_l^m| on [-1, 1] so |Y| <= 1.
    peak = np.max(np.abs(associated_legendre(l, m, np.linspace(-1.0, 1.0, 4097))))
    harmonic = associated_legendre(l, m, cos_theta) * np.cos(m * phi) / peak
    envelope = np.sin(np.pi * np.minimum(r, 1.0))
    return np.clip(0.5 + 0.5 * envelope * harmonic, 0.0, 1.0).astype(np.float32)


def sphere_distance(n=16, radius: float = 0.5) -> np.ndarray:
    """Linear radial ramp whose 0.5-isosurface is the sphere of ``radius`` (normalised units).

    ``s(p) = clip(1 - r / (2 * radius), 0, 1)`` with ``r = |p|`` (box half-edge = 1), so the
    isosurface ``s = v`` is the sphere ``r = 2 * radius * (1 - v)`` (for ``0 < v <= 1``);
    ``s = 1`` at the centre, ``s = 0`` from ``r = 2 * radius`` out. In world units multiply
    ``r`` by the half box edge ``n * voxel_size / 2``. (Trilinear reconstruction of ``r``
    bends the isosurface by at most ~1/(8 r) voxel, r in voxels.)
    """
    if radius <= 0:
        raise ValueError("radius must be positive")
    r = np.linalg.norm(normalised_coords(n), axis=-1)
    return np.clip(1.0 - r / (2.0 * radius), 0.0, 1.0).astype(np.float32)


def homogeneous(n=16, value: float = 0.5) -> np.ndarray:
    """Constant field ``value`` (the Beer–Lambert test case)."""
    if not 0.0 <= value <= 1.0:
        raise ValueError("value must be in [0, 1]")
    return np.full(_shape3(n), value, dtype=np.float32)


def _smoothstep(f):
    return f * f * (3.0 - 2.0 * f)


def value_noise(n, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Smooth value noise in [0, 1]: random lattice of ``cells``^3 cells, smoothstep-blended.

    The tensor-product interpolation runs one axis at a time (cheap even at 256^3).
    """
    shape = _shape3(n)
    lattice = rng.random((cells + 1,) * 3, dtype=np.float32)  # float32: 256^3 stays light
    result = lattice
    for axis, size in enumerate(shape):
        c = (np.arange(size) + 0.5) / size * cells
        i0 = np.minimum(np.floor(c).astype(np.intp), cells - 1)
        f = _smoothstep(c - i0).astype(np.float32)
        lo = np.take(result, i0, axis=axis)
        hi = np.take(result, i0 + 1, axis=axis)
        bshape = [1, 1, 1]
        bshape[axis] = size
        f = f.reshape(bshape)
        result = lo * (1.0 - f) + hi * f
    return result


def _fbm(n, base_cells: int, octaves: int, rng, turbulent: bool = False) -> np.ndarray:
    """Fractal sum of value-noise octaves, normalised to roughly [-1, 1].

    ``turbulent``: sum ``|noise|`` instead (Perlin's turbulence: sharp creases, billows),
    remapped to [-1, 1] as well.
    """
    total = np.zeros(_shape3(n), dtype=np.float32)
    amplitude, norm = 1.0, 0.0
    for octave in range(octaves):
        octave_noise = value_noise(n, base_cells * 2**octave, rng) * 2.0 - 1.0
        if turbulent:
            octave_noise = np.abs(octave_noise) * 2.0 - 1.0
        total += amplitude * octave_noise
        norm += amplitude
        amplitude *= 0.5
    return total / norm


def demo_field(n=64, seed: int = 7) -> np.ndarray:
    """A turbulent fireball: a hot dense core, billowing, torn edges, fading to 0 at the box.

    ``s = clip(1.15 - r_warped / 0.7 + 0.6 * turbulence, 0, 1) * window`` where ``r_warped``
    is the distance from the centre after a fractal domain warp (which tears the surface
    into licks and curls), ``turbulence`` is Perlin-style ``|noise|`` fBm (creased billows
    and dark lanes, zero mean), and ``window`` forces ``s -> 0`` near the box faces so no box outline
    shows. Deterministic for a given ``(n, seed)``; values fill [0, 1] with about a third
    of the voxels non-zero and a few percent saturated at 1 (the core). Use a ramp with transparent black at 0, deep red, orange and
    bright yellow-white near 1, and low extinction (~4 / box edge) so the core glows through.
    """
    rng = np.random.default_rng(seed)
    p = normalised_coords(n).astype(np.float32)
    # Domain warp: displace the sample position by three independent noise fields.
    warp = np.stack([_fbm(n, 2, 5, rng) for _ in range(3)], axis=-1)
    q = p + 0.45 * warp
    q[..., 2] *= 0.8  # slightly taller than wide, like rising flame
    r = np.linalg.norm(q, axis=-1)
    turbulence = _fbm(n, 3, 5, rng, turbulent=True)
    turbulence -= turbulence.mean()  # |noise| is biased low; centre it so 1.15 - r/0.7 sets the size
    s = 1.15 - r / 0.7 + 0.6 * turbulence
    # Distance to the face measured from the outermost voxel centres (at 1 - 1/n), so the
    # boundary voxels are exactly 0 and clamp-to-edge sampling shows no box outline.
    half_voxel = 1.0 / np.array(_shape3(n), dtype=np.float32)
    window = np.prod(np.clip((1.0 - half_voxel - np.abs(p)) / 0.12, 0.0, 1.0), axis=-1)
    return np.clip(s * _smoothstep(window), 0.0, 1.0).astype(np.float32)


def random_high_frequency_ramp(seed: int = 0, stops: int = 24):
    """A Fig. 10-style random transfer function: ``(positions (stops,), rgba (stops, 4))``.

    Positions start at 0, end at 1 and are randomly spaced in between (spacing at least
    a third of the mean, so no two stops coincide); colours are random, fully saturated
    hues (scene-linear) and the alpha alternates between low (0-0.15) and high (0.6-1.0)
    stop by stop, so opacity and colour change at the ramp's highest possible frequency.
    ``stops`` is capped at 32 (Blender's ColorRamp limit). Deterministic per seed.
    """
    if not 2 <= stops <= 32:
        raise ValueError("stops must be in [2, 32] (Blender ColorRamp limit)")
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(1.0 / 3.0, 5.0 / 3.0, stops - 1)
    positions = np.concatenate([[0.0], np.cumsum(gaps) / gaps.sum()])
    positions[-1] = 1.0
    hue = rng.random(stops)
    # HSV -> RGB at full saturation and value (display values), then gamma 2.2 to linear.
    k = (np.array([5.0, 3.0, 1.0])[None, :] + hue[:, None] * 6.0) % 6.0
    rgb = 1.0 - np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    rgb = rgb**2.2
    high = np.arange(stops) % 2 == rng.integers(0, 2)
    alpha = np.where(high, rng.uniform(0.6, 1.0, stops), rng.uniform(0.0, 0.15, stops))
    rgba = np.concatenate([rgb, alpha[:, None]], axis=1)
    return positions.astype(np.float64), rgba.astype(np.float64)

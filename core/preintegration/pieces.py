# SPDX-License-Identifier: GPL-3.0-or-later
"""Pieces with linear tau and linear colour: closed form + Gauss-Legendre, the homogeneous
slab, front-to-back compositing and the float32 output stage.

A piece of a segment lies inside one knot interval, so ``tau`` and the colour quantity are
linear along it (tau_c: colour ``c``; associated: emission density ``e``).  Integration by
parts gives the piece in closed form up to *one* scalar integral (Williams-Max-Stein /
Moreland's Psi)::

    D(t)   = l*(tau_f*t + (tau_b - tau_f)*t^2/2)          optical depth, t in [0, 1]
    alpha  = -expm1(-D(1))
    tau_c:       C = c_f*A + c_b*(alpha - A),   A = int_0^1 (1 - exp(-D(t))) dt
    associated:  C = l*(e_f*(Psi0 - Psi1) + e_b*Psi1),  Psi_k = int_0^1 t^k exp(-D(t)) dt

``A``/``Psi_k`` are erf/Dawson-type functions of a quadratic exponent.  Instead of special
functions (not in numpy, and ill-conditioned where the quadratic term vanishes) they are
integrated with Gauss-Legendre on ``[0, t*]``, where ``t*`` is where ``D`` reaches 25
(``t* = 1`` when it never does; beyond ``t*`` the integrand is 1 resp. <= e^-25): 8 nodes
where the piece's optical depth is <= 2, 16 elsewhere.  The integrand is then entire with at
most ~50 e-foldings on ``[0, t*]`` (25 where tau does not fall along the piece), so the rule
converges.  Measured against a float64-exact composite rule, tau_f and tau_b over 0..1e4:
the worst case is tau falling from ~50 to 0 across the piece, so that ``D`` reaches the
cutoff right at its end (50 e-foldings): max abs error of ``A`` 3.4e-9, max relative error of
``Psi0``/``Psi1`` 1.7e-7/1.8e-6.  Away from it far less (grid of depths 0..1e4 in the tests:
7e-13 and 5.5e-11/4.8e-10; the 8-node pieces of depth <= 2: 1.6e-11 and 4.8e-11/2e-10).
Tests check the worst case, and 1e-5 against the brute force.  The form is safe by
construction: ``0 <= A <= alpha``, so colour is >= 0 and <= alpha*max(c); no division by
alpha or by the piece length anywhere.
"""

from __future__ import annotations

import numpy as np

_GL_ORDER = 16
_DEPTH_CUTOFF = 25.0
_gl_x, _gl_w = np.polynomial.legendre.leggauss(_GL_ORDER)
# Nodes/weights on [0, 1] as Python floats (cheap scalar * array products in the loops).
_GL_NODES = tuple((float(0.5 * (x + 1.0)), float(0.5 * w)) for x, w in zip(_gl_x, _gl_w))
# Pieces of optical depth <= _THIN_DEPTH (most pieces of most tables) take 8 nodes: measured
# against 16, max relative error 2e-11 on A and 1.8e-10 on Psi1 there, far inside the
# accuracy stated in the module docstring, at half the cost. The choice is per entry, so a
# local update stays bit-identical to a full build.
_THIN_DEPTH = 2.0
# Above this |a| (or sqrt|4bC|) the t* root is computed scaled (a*a overflows at ~1.3e154).
_ROOT_SCALE_LIMIT = 1e150
_gl8_x, _gl8_w = np.polynomial.legendre.leggauss(8)
_GL_NODES_THIN = tuple((float(0.5 * (x + 1.0)), float(0.5 * w))
                       for x, w in zip(_gl8_x, _gl8_w))


def _phi(x):
    """-expm1(-x)/x with the limit 1 at 0 (x >= 0)."""
    small = x < 1e-8
    return np.where(small, 1.0 - 0.5 * x, -np.expm1(-x) / np.where(small, 1.0, x))


def _homogeneous(model, length, tau, col):
    """Homogeneous slab: (colour (...,3), alpha)."""
    depth = length * tau
    alpha = -np.expm1(-depth)
    if model == "tau_c":
        colour = col * alpha[..., None]
    else:
        colour = col * (length * _phi(depth))[..., None]
    return colour, alpha


def _piece(model, length, tau_f, tau_b, col_f, col_b):
    """Self-attenuated emission-absorption of one piece, closed form + Gauss-Legendre.

    length, tau_f, tau_b: (...) arrays; col_f, col_b: (..., 3) arrays (front/back values in
    ray order).  Returns (colour (..., 3), alpha (...)), float64.
    """
    a = length * tau_f
    b = 0.5 * length * (tau_b - tau_f)
    depth = a + b
    alpha = -np.expm1(-depth)
    # Integrate only where D(t) <= cutoff; beyond it exp(-D) < e^-25 is negligible.
    big = depth > _DEPTH_CUTOFF
    if np.any(big):
        root = _cutoff_root(a, b)
        denom = np.where(big, a + root, 1.0)
        tstar = np.where(big, 2.0 * _DEPTH_CUTOFF / denom, 1.0)
    else:
        tstar = np.ones_like(depth)
    na = -a * tstar
    nb = -b * (tstar * tstar)
    thick = depth > _THIN_DEPTH
    if model == "tau_c":
        acc = _gauss_sum(na, nb, thick, lambda u, w, x: w * np.expm1(x))[0]
        # A = t* * int_0^1 (1 - exp(-D(t* u))) du + (1 - t*)
        big_a = -acc * tstar + (1.0 - tstar)
        big_a = np.clip(big_a, 0.0, alpha)
        colour = col_f * big_a[..., None] + col_b * (alpha - big_a)[..., None]
    else:
        p0, p1 = _gauss_sum(na, nb, thick, lambda u, w, x: w * np.exp(x),
                            lambda u, w, x: (w * u) * np.exp(x))
        p0 *= tstar
        p1 *= tstar * tstar
        front = np.maximum(p0 - p1, 0.0)
        colour = (col_f * front[..., None] + col_b * p1[..., None]) * length[..., None]
    return colour, alpha


def _cutoff_root(a, b):
    """``sqrt(a^2 + 4*b*C)`` (C = the depth cutoff, clamped at 0) without overflow.

    ``a*a`` overflows past ``|a|`` ~ 1.3e154 (then t* = 0 and an associated piece lost its
    colour); there the root is taken of the radicand scaled by
    ``s = max(|a|, sqrt|4bC|)``.  Other lanes keep the plain expression, bit for bit."""
    scale = np.maximum(np.abs(a), 2.0 * np.sqrt(np.abs(b) * _DEPTH_CUTOFF))
    huge = scale > _ROOT_SCALE_LIMIT
    if not np.any(huge):
        return np.sqrt(np.maximum(a * a + 4.0 * b * _DEPTH_CUTOFF, 0.0))
    a_plain, b_plain = np.where(huge, 0.0, a), np.where(huge, 0.0, b)
    root = np.asarray(np.sqrt(np.maximum(a_plain * a_plain + 4.0 * b_plain * _DEPTH_CUTOFF,
                                         0.0)))
    s = scale[huge]
    a_s = a[huge] / s
    root[huge] = s * np.sqrt(np.maximum(a_s * a_s + (4.0 * _DEPTH_CUTOFF / s) * (b[huge] / s),
                                        0.0))
    return root


def _gauss_sum(na, nb, thick, *terms):
    """sum_nodes term(u, w, na*u + nb*u^2) for each term: 8 nodes, then 16 where ``thick``."""
    def rule(nodes, na, nb):
        sums = [np.zeros_like(na) for _ in terms]
        for u, w in nodes:
            x = na * u + nb * (u * u)
            for total, term in zip(sums, terms):
                total += term(u, w, x)
        return sums
    sums = rule(_GL_NODES_THIN, na, nb)
    if np.any(thick):
        for total, fine in zip(sums, rule(_GL_NODES, na[thick], nb[thick])):
            total[thick] = fine
    return sums


def _over(acc_c, acc_a, c, a):
    """Front-to-back 'over' in place: acc = acc + (1 - acc_alpha) * piece."""
    t = 1.0 - acc_a
    acc_c += t[..., None] * c
    acc_a += t * a


def _finish(colour, alpha, out=None):
    """float32 RGBA with the invariants 0 <= alpha <= 1, colour >= 0 enforced and checked.
    (``out`` may alias colour/alpha: clipping is elementwise.)"""
    rgba = np.empty(alpha.shape + (4,), dtype=np.float32) if out is None else out
    np.clip(colour, 0.0, None, out=rgba[..., :3], casting="same_kind")
    np.clip(alpha, 0.0, 1.0, out=rgba[..., 3], casting="same_kind")
    if not np.all(np.isfinite(rgba)):
        if not np.any(np.isnan(rgba)):
            # inf only from values beyond float32 (the optical depth was checked up front)
            raise _Float32RangeError("a segment's colour exceeds the float32 range")
        raise FloatingPointError("pre-integration produced NaN/inf (please report the TF)")
    return rgba


class _Float32RangeError(ValueError):
    """A table entry's colour is too large for float32 (the caller names the inputs)."""

# SPDX-License-Identifier: GPL-3.0-or-later
"""Integral-function method (paper eq. 8-10): no self-attenuation inside the segment.

``T``/``K`` (integrals of tau and of the emission over the scalar) are integrated exactly
(per grid cell, split at knots).  Opacity ``1 - exp(-d*dT/ds)`` is exact for a linear
scalar.  Colour:

* ``colour="alpha_dk_dt"`` (default): ``C = alpha * dK/dT``, evaluated as ``d*dK/ds * phi(D)``
  with ``phi(D) = -expm1(-D)/D`` (-> 1), so it is finite when ``dT = 0``.  It is the exact
  homogeneous slab, keeps ``C <= alpha*max(c)`` (tau_c) and equals eq. 9/10 to first order
  for thin segments.
* ``colour="eq9"``: the paper's ``C = d*dK/ds``.  It ignores attenuation of the emission, so
  for dense TFs it exceeds alpha and is unbounded -- kept for comparison only.

Measured max abs colour error against "exact", the worst of five random 8-stop LINEAR ramps
(colours <= 1, d = 1, 48^2 tables; seeds 0-4 of the tests, which check these figures)::

    extinction*d          0.5      2        8        32
    alpha_dk_dt (default) 1.2e-2   0.12     0.44     0.66
    eq9                   0.098    1.05     6.6      29   (C up to 1.2/2.2/7.6/30 x alpha)

A single ramp can be well below these (at extinction*d = 2, 0.043 .. 0.12 over ten seeds).

Both neglect self-attenuation (in a dense segment the front part hides the back); use
"exact" when tau*d per segment is not small.

Diagonal and near-diagonal guard: ``|sb - sf| < 1/(4N)`` uses the homogeneous slab at the
midpoint scalar (on the table grid only the exact diagonal qualifies).
"""

from __future__ import annotations

import numpy as np

from .knots import _Knots
from .pieces import _finish, _homogeneous, _phi

INTEGRAL_COLOURS = ("alpha_dk_dt", "eq9")
DEFAULT_INTEGRAL_COLOUR = "alpha_dk_dt"


class _IntegralGrid:
    """Per-cell integrals of tau and of the emission density, split at knots."""

    def __init__(self, tf, d, n, colour):
        self.k = k = _Knots(tf)
        self.d = d
        self.n = n
        self.colour = colour
        self.s = s = np.arange(n, dtype=np.float64) / (n - 1)
        # All (knot interval j, grid cell m) pairs that can overlap, j-major, vectorised.
        js = np.nonzero(k.width > 0.0)[0]
        m_lo = np.clip(np.floor(k.x[js] * (n - 1)).astype(np.int64) - 1, 0, n - 2)
        m_hi = np.clip(np.ceil(k.x[js + 1] * (n - 1)).astype(np.int64) + 1, 0, n - 1)
        counts = np.maximum(m_hi - m_lo, 0)
        jj = np.repeat(js, counts)
        starts = np.cumsum(counts) - counts
        mm = np.repeat(m_lo - starts, counts) + np.arange(int(counts.sum()))
        x0 = np.maximum(s[mm], k.x[jj])
        x1 = np.minimum(s[mm + 1], k.x[jj + 1])
        w = np.maximum(x1 - x0, 0.0)  # exact 0 for pairs that only touch
        t0, c0 = k.value_in(jj, x0)
        t1, c1 = k.value_in(jj, x1)
        if k.model == "tau_c":  # exact integral of the product of two linear functions
            em = (t0[:, None] * c0 / 3.0 + (t0[:, None] * c1 + t1[:, None] * c0) / 6.0
                  + t1[:, None] * c1 / 3.0)
        else:
            em = 0.5 * (c0 + c1)
        contrib = np.concatenate([(w * 0.5 * (t0 + t1))[:, None], w[:, None] * em], axis=1)
        # bincount adds in input order, i.e. per cell in ascending j: a cell's integral only
        # depends on the knots inside it (adding exact zeros changes nothing), which keeps
        # local updates bit-identical.  Columns: (tau, e_r, e_g, e_b).
        self.g = np.stack([np.bincount(mm, weights=contrib[:, q], minlength=n - 1)
                           for q in range(4)], axis=1)

    def _running_sums(self, lo_min, lo_max, spans=None):
        """sums[i - lo_min, q] = sum_{m=i}^{i+q} g[m] for i in lo_min..lo_max and q below
        ``spans`` (default n-1), shape (rows, spans, 4).  Each entry sums only the cells inside
        its own scalar range (local, so a local update is bit-identical to a rebuild); cumsum
        is sequential, hence stable, and a shorter one is a prefix of the longer bit for bit."""
        n = self.n
        spans = n - 1 if spans is None else spans
        g_pad = np.concatenate([self.g, np.zeros((n, 4))], axis=0)
        win = np.lib.stride_tricks.sliding_window_view(g_pad, n - 1, axis=0)
        return np.cumsum(win[lo_min:lo_max + 1, :, :spans].transpose(0, 2, 1), axis=1)

    def _shade(self, delta, scale):
        """In place on ``delta`` (..., 4) float64 (owned by the caller): returns
        (colour view delta[..., 1:], alpha) from integral differences and d/|sb - sf|.

        One shared routine for the full table and for local updates, so both do identical
        arithmetic (bit-identical results)."""
        depth = delta[..., 0]
        np.multiply(depth, scale, out=depth)
        np.maximum(depth, 0.0, out=depth)
        alpha = np.negative(depth)
        np.expm1(alpha, out=alpha)
        np.negative(alpha, out=alpha)
        if self.colour == "alpha_dk_dt":
            # C = alpha * dK/dT = d*dK/ds * phi(D), phi = alpha/D -> 1 - D/2 for D -> 0
            small = depth < 1e-8
            factor = np.divide(alpha, depth, out=np.empty_like(alpha), where=~small)
            if np.any(small):
                factor[small] = 1.0 - 0.5 * depth[small]
            factor *= scale
        else:
            factor = np.broadcast_to(scale, depth.shape)
        colour = delta[..., 1:]
        colour *= factor[..., None]
        return colour, alpha

    def _inverse_spans(self):
        n = self.n
        return np.concatenate([[0.0], self.d * (n - 1) / np.arange(1, n, dtype=np.float64)])

    def _diagonal(self, i):
        """Homogeneous slab at s_i (|ds| < 1/(4N): the midpoint value is s_i itself)."""
        d = self.d
        tau, col = self.k.point(self.s[i])
        if self.colour == "alpha_dk_dt":
            return _homogeneous(self.k.model, d, tau, col)
        ha = -np.expm1(-d * tau)
        hc = (tau[:, None] * col if self.k.model == "tau_c" else col) * d
        return hc, ha

    def full_rgba(self, chunk_entries=8192, out=None):
        """Whole float32 table in skewed (front i, span q+1) coordinates, mirrored (the integral
        method is symmetric in sf, sb).  Same elementwise arithmetic as block(), so a local
        update matches it bit for bit.  Rows are processed in chunks so the temporaries stay
        small (fresh large allocations page-fault, which dominated the run time).  ``out``: an
        (n, n, 4) float32 array to fill instead of a new one."""
        n = self.n
        if out is not None and not out.flags.c_contiguous:  # the strided writes need C order
            out[...] = self.full_rgba(chunk_entries)
            return out
        rgba = np.empty((n, n, 4), dtype=np.float32) if out is None else out
        flat = rgba.reshape(n * n, 4)
        item, chan = flat.strides
        inv = self._inverse_spans()[1:]
        chunk_rows = max(8, chunk_entries // n)
        for i0 in range(0, n - 1, chunk_rows):
            i1 = min(i0 + chunk_rows, n - 1)
            sums = np.ascontiguousarray(self._running_sums(i0, i1 - 1))  # [i-i0, q]
            colour_s, alpha_s = self._shade(sums, inv[None, :])
            # Lanes q < n - i1 are valid (i + q + 1 < n) for every row of the chunk: write them
            # through strided views -- entry (i, i+q+1) is flat i*(n+1) + q + 1 and its mirror
            # (i+q+1, i) is flat i*(n+1) + (q+1)*n.
            q_all = n - i1
            shape = (i1 - i0, q_all, 4)
            upper = np.lib.stride_tricks.as_strided(
                flat[i0 * (n + 1) + 1:], shape=shape, strides=((n + 1) * item, item, chan),
                writeable=True)
            lower = np.lib.stride_tricks.as_strided(
                flat[i0 * (n + 1) + n:], shape=shape,
                strides=((n + 1) * item, n * item, chan), writeable=True)
            for view in (upper, lower):
                view[..., :3] = colour_s[:, :q_all]
                view[..., 3] = alpha_s[:, :q_all]
            # the small triangle of remaining valid lanes
            ii, qq = np.nonzero(np.arange(i0, i1)[:, None] + np.arange(q_all, n - 1)[None, :]
                                < n - 1)
            if ii.size:
                qv = qq + q_all
                rr, cc = ii + i0, ii + i0 + qv + 1
                for a, b in ((rr, cc), (cc, rr)):
                    rgba[a, b, :3] = colour_s[ii, qv]
                    rgba[a, b, 3] = alpha_s[ii, qv]
        i = np.arange(n)
        hc, ha = self._diagonal(i)
        rgba[i, i, :3] = hc
        rgba[i, i, 3] = ha
        # cast-then-clip equals clip-then-cast (monotonic rounding), as in _finish
        return _finish(rgba[..., :3], rgba[..., 3], out=rgba)

    def block(self, r0, r1, c0, c1):
        n = self.n
        rows = np.arange(r0, r1)[:, None]
        cols = np.arange(c0, c1)[None, :]
        lo = np.minimum(rows, cols)
        span = np.abs(cols - rows)
        lo_min = int(lo.min())
        lo_max = min(int(lo.max()), n - 2)
        if lo_min <= lo_max:
            spans = max(int(span.max()), 1)
            sums = np.ascontiguousarray(self._running_sums(lo_min, lo_max, spans)).reshape(-1, 4)
            flat = (np.minimum(lo, lo_max) - lo_min) * spans + np.maximum(span - 1, 0)
            delta = np.take(sums, flat, axis=0)
        else:
            delta = np.zeros(lo.shape + (4,))
        colour, alpha = self._shade(delta, self._inverse_spans()[span])
        lo_d, hi_d = max(r0, c0), min(r1, c1)
        if lo_d < hi_d:
            i = np.arange(lo_d, hi_d)
            hc, ha = self._diagonal(i)
            colour[i - r0, i - c0] = hc
            alpha[i - r0, i - c0] = ha
        return colour, alpha

    def rgba_block(self, r0, r1, c0, c1, out=None, strip_entries=32768):
        """float32 entries rows r0:r1, columns c0:c1 (into ``out`` when given).

        A block is computed in strips whose entries' ``lo = min(i_f, i_b)`` spans at most
        ``t`` values, so the running sums (``t x n`` per strip) stay small whatever the block:
        for each ``a`` in steps of ``t``, the "upper" strip rows [a, a+t) x columns >= a and
        the "lower" strip columns [a, a+t) x rows >= a+t.  Together they partition the block
        (an entry belongs to the strip holding its ``lo``), and entries do not depend on the
        strips."""
        n = self.n
        if (r0, r1, c0, c1) == (0, n, 0, n):
            return self.full_rgba(out=out)
        if out is None:
            out = np.empty((r1 - r0, c1 - c0, 4), dtype=np.float32)
        t = max(16, strip_entries // n)
        for a in range(min(r0, c0), max(r1, c1), t):
            b = a + t
            ra, rb, ca = max(a, r0), min(b, r1), max(a, c0)
            if ra < rb and ca < c1:
                _finish(*self.block(ra, rb, ca, c1), out=out[ra - r0:rb - r0, ca - c0:])
            ca, cb, rl = max(a, c0), min(b, c1), max(b, r0)
            if ca < cb and rl < r1:
                _finish(*self.block(rl, r1, ca, cb), out=out[rl - r0:, ca - c0:cb - c0])
        return out


def _cumulative(k, s):
    """Exact T(s) = int_0^s tau and K(s) = int_0^s emission (float64, (..., 4))."""
    x = k.x
    w = k.width
    t0, t1 = k.tau[:-1], k.tau[1:]
    c0, c1 = k.col[:-1], k.col[1:]
    if k.model == "tau_c":
        em_int = w[:, None] * (t0[:, None] * c0 / 3.0 + (t0[:, None] * c1 + t1[:, None] * c0)
                               / 6.0 + t1[:, None] * c1 / 3.0)
    else:
        em_int = w[:, None] * 0.5 * (c0 + c1)
    per = np.concatenate([(w * 0.5 * (t0 + t1))[:, None], em_int], axis=1)
    at_knot = np.concatenate([np.zeros((1, 4)), np.cumsum(per, axis=0)], axis=0)
    j = k.interval_of(s, "up")
    ts, cs = k.value_in(j, s)
    h = np.clip(s - x[j], 0.0, None)
    ta, ca = k.tau[j], k.col[j]
    if k.model == "tau_c":
        em_part = h[:, None] * (ta[:, None] * ca / 3.0 + (ta[:, None] * cs + ts[:, None] * ca)
                                / 6.0 + ts[:, None] * cs / 3.0)
    else:
        em_part = h[:, None] * 0.5 * (ca + cs)
    part = np.concatenate([(h * 0.5 * (ta + ts))[:, None], em_part], axis=1)
    return at_knot[j] + part


def _integral_segments(k, sf, sb, d, colour, guard):
    ds = np.abs(sb - sf)
    near = ds < guard
    cf = _cumulative(k, sf)
    cb = _cumulative(k, sb)
    delta = np.abs(cb - cf)
    scale = d / np.where(near, 1.0, ds)
    depth = np.where(near, 0.0, delta[:, 0] * scale)
    alpha = -np.expm1(-depth)
    col = delta[:, 1:] * scale[:, None]
    if colour == "alpha_dk_dt":
        col = col * _phi(depth)[:, None]
    if np.any(near):
        tau, cc = k.point(0.5 * (sf[near] + sb[near]))
        if colour == "alpha_dk_dt":
            hc, ha = _homogeneous(k.model, d, tau, cc)
        else:
            ha = -np.expm1(-d * tau)
            hc = (tau[:, None] * cc if k.model == "tau_c" else cc) * d
        col[near], alpha[near] = hc, ha
    return col, alpha

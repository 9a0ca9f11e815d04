"""Pre-integration tables (paper §3.4-3.5), bpy-free numpy.

``build_table(tf, segment_length=d, size=N, method=...)`` returns a float32 array
``table[i_f, i_b] = (R, G, B, alpha)``: the premultiplied colour and opacity of a ray segment of
length ``d`` whose scalar runs linearly from the front value ``sf = i_f/(N-1)`` to the back
value ``sb = i_b/(N-1)`` (docs/design.md §2).  On the GPU sample it at texel centres:
``uv = ((i_b + 0.5)/N, (i_f + 0.5)/N)`` for ``s = i/(N-1)``, i.e. ``u = (sb*(N-1) + 0.5)/N``.

Methods
-------
``"exact"`` -- full self-attenuation, exact for the piecewise-linear TF (reference grade).
    The segment is split at the TF knots it crosses; each piece has linear ``tau`` and linear
    colour (tau_c: ``c``; associated: emission ``e``).  Integration by parts gives the piece in
    closed form up to *one* scalar integral (Williams-Max-Stein / Moreland's Psi)::

        D(t)   = l*(tau_f*t + (tau_b - tau_f)*t^2/2)          optical depth, t in [0, 1]
        alpha  = -expm1(-D(1))
        tau_c:       C = c_f*A + c_b*(alpha - A),   A = int_0^1 (1 - exp(-D(t))) dt
        associated:  C = l*(e_f*(Psi0 - Psi1) + e_b*Psi1),  Psi_k = int_0^1 t^k exp(-D(t)) dt

    ``A``/``Psi_k`` are erf/Dawson-type functions of a quadratic exponent.  Instead of
    special functions (not in numpy, and ill-conditioned where the quadratic term vanishes)
    they are integrated with 16-point Gauss-Legendre on ``[0, t*]``, where ``t*`` is where
    ``D`` reaches 25 (``t* = 1`` when it never does; beyond ``t*`` the integrand is 1 resp.
    <= e^-25).  The integrand is then entire with at most ~50 e-foldings, so the rule
    converges: measured max abs error of ``A`` 2e-10 and max relative error of ``Psi0``/``Psi1``
    8e-9/9e-8 over optical depths 0..1e4 (tests check 1e-5 against the brute force).
    The form is safe by construction: ``0 <= A <= alpha``, so colour is >= 0 and
    <= alpha*max(c); no division by alpha or by the piece length anywhere.
    Pieces are composited front to back in ray order.  Full knot intervals inside a segment
    only depend on the interval and on ``|i_b - i_f|``, so they are cached per
    (interval, index difference) and composited in rectangles of the table; only the first and
    last piece of every entry are integrated per entry.  Cost O(N^2 * (1 + P/6)).

``"integral"`` -- the paper's integral functions (eq. 8-10), no self-attenuation inside the
    segment.  ``T``/``K`` are integrated exactly (per grid cell, split at knots).  Opacity
    ``1 - exp(-d*dT/ds)`` is exact for a linear scalar.  Colour:

    * ``colour="alpha_dk_dt"`` (default): ``C = alpha * dK/dT``, evaluated as
      ``d*dK/ds * phi(D)`` with ``phi(D) = -expm1(-D)/D`` (-> 1), so it is finite when
      ``dT = 0``.  It is the exact homogeneous slab, keeps ``C <= alpha*max(c)`` (tau_c) and
      equals eq. 9/10 to first order for thin segments.
    * ``colour="eq9"``: the paper's ``C = d*dK/ds``.  It ignores attenuation of the emission,
      so for dense TFs it exceeds alpha and is unbounded -- kept for comparison only.

    Measured max abs colour error against "exact" (random 8-stop LINEAR ramps, colours <= 1,
    d = 1; see tests)::

        extinction*d          0.5      2        8        32
        alpha_dk_dt (default) 9e-3     3.5e-2   0.41     0.55
        eq9                   0.10     0.73     4.7      26   (C up to 1.3/1.8/5.6/27 x alpha)

    Both neglect self-attenuation (in a dense segment the front part hides the back); use
    "exact" when tau*d per segment is not small.

    Diagonal and near-diagonal guard: ``|sb - sf| < 1/(4N)`` uses the homogeneous slab at the
    midpoint scalar (on the table grid only the exact diagonal qualifies).

Local update (paper §3.5): :func:`update_table` recomputes only entries whose scalar range
``[min(sf, sb), max(sf, sb)]`` meets the edited range ``[s_lo, s_hi]``; every computation is
local to the entry's own scalar range, so the result is bit-identical to a full rebuild.

Varying segment length: :func:`build_table_stack` bakes tables for a few lengths and
:func:`lookup_length` is the CPU reference of the lookup rule (see its docstring);
:func:`partial_segment` rescales an entry to a shorter/longer segment (last partial segment).
"""

from __future__ import annotations

import math

import numpy as np

from .transfer import TransferFunction

__all__ = [
    "METHODS", "INTEGRAL_COLOURS", "build_table", "segment_rgba", "build_table_reference",
    "reference_segments", "update_table", "affected_blocks", "build_table_stack",
    "stack_lengths", "length_bracket", "TableBuilder", "lookup_length", "partial_segment",
]

METHODS = ("exact", "integral")
INTEGRAL_COLOURS = ("alpha_dk_dt", "eq9")
DEFAULT_INTEGRAL_COLOUR = "alpha_dk_dt"

_GL_ORDER = 16
_DEPTH_CUTOFF = 25.0
_gl_x, _gl_w = np.polynomial.legendre.leggauss(_GL_ORDER)
# Nodes/weights on [0, 1] as Python floats (cheap scalar * array products in the loops).
_GL_NODES = tuple((float(0.5 * (x + 1.0)), float(0.5 * w)) for x, w in zip(_gl_x, _gl_w))
# Pieces of optical depth <= _THIN_DEPTH (most pieces of most tables) take 8 nodes: measured
# against 16, max relative error 2e-11 on A and 1.8e-10 on Psi1 there, far inside the
# accuracy stated above, at half the cost. The choice is per entry, so a local update stays
# bit-identical to a full build.
_THIN_DEPTH = 2.0
_gl8_x, _gl8_w = np.polynomial.legendre.leggauss(8)
_GL_NODES_THIN = tuple((float(0.5 * (x + 1.0)), float(0.5 * w))
                       for x, w in zip(_gl8_x, _gl8_w))


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------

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


def _check_method(method):
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    return method


def _check_colour(colour):
    if colour not in INTEGRAL_COLOURS:
        raise ValueError(f"unknown integral colour {colour!r}; expected one of "
                         f"{INTEGRAL_COLOURS}")
    return colour


# --------------------------------------------------------------------------------------------
# TF arrays used by the integrators
# --------------------------------------------------------------------------------------------

class _Knots:
    """Knot arrays of a TF in the form the integrators want (float64)."""

    def __init__(self, tf):
        self.model = tf.colour_model
        self.x = tf.knots
        self.tau = tf.knot_tau
        # "col": the per-knot linear colour quantity of the model: c for tau_c (emission is
        # tau*c, quadratic on an interval), the emission density e for associated.
        if self.model == "tau_c":
            self.col = tf.knot_rgba[:, :3]
        else:
            self.col = tf.extinction * tf.knot_rgba[:, :3]
        self.width = np.diff(self.x)
        self.safe_width = np.where(self.width > 0.0, self.width, 1.0)
        self.m = self.x.size
        self.tf = tf

    def interval_of(self, s, side):
        """Interval index: side="up" -> x[j] <= s < x[j+1] (right limit at s);
        side="down" -> x[j] < s <= x[j+1] (left limit at s)."""
        j = np.searchsorted(self.x, s, side="right" if side == "up" else "left") - 1
        return np.clip(j, 0, self.m - 2)

    def value_in(self, j, s):
        """tau and col of interval ``j`` (linear) at scalar ``s`` (one-sided limit)."""
        f = np.clip((s - self.x[j]) / self.safe_width[j], 0.0, 1.0)
        tau = self.tau[j] + f * (self.tau[j + 1] - self.tau[j])
        col = self.col[j] + f[..., None] * (self.col[j + 1] - self.col[j])
        return tau, col

    def point(self, s):
        """Point values (Blender's evaluation convention) for homogeneous slabs."""
        tau = self.tf.extinction_at(s)
        if self.model == "tau_c":
            col = self.tf.colour_at(s)
        else:
            col = self.tf.extinction * self.tf.colour_at(s)
        return tau, col


# --------------------------------------------------------------------------------------------
# pieces with linear tau and linear colour
# --------------------------------------------------------------------------------------------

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
        root = np.sqrt(np.maximum(a * a + 4.0 * b * _DEPTH_CUTOFF, 0.0))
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


# --------------------------------------------------------------------------------------------
# exact method on the table grid
# --------------------------------------------------------------------------------------------

class _ExactGrid:
    """Everything that only depends on (tf, d, N): grid scalars and the full-interval cache."""

    def __init__(self, tf, d, n):
        self.k = _Knots(tf)
        self.d = d
        self.n = n
        self.s = np.arange(n, dtype=np.float64) / (n - 1)
        k = self.k
        self.full = np.nonzero(k.width > 0.0)[0]
        # For ascending rays, interval j is a *middle* piece of entry (sf, sb) iff
        # sf < x[j] and sb > x[j+1]; the rows/columns where that holds are a prefix/suffix.
        self._cache = {}

    def cache(self, direction):
        """(colour (P, N, 3), alpha (P, N)) of full interval j for index difference di."""
        if direction in self._cache:
            return self._cache[direction]
        k, n, d = self.k, self.n, self.d
        j = self.full
        di = np.arange(1, n, dtype=np.float64)
        length = d * k.width[j][:, None] * (n - 1) / di[None, :]
        if direction == "up":
            tf_, tb_ = k.tau[j], k.tau[j + 1]
            cf_, cb_ = k.col[j], k.col[j + 1]
        else:
            tf_, tb_ = k.tau[j + 1], k.tau[j]
            cf_, cb_ = k.col[j + 1], k.col[j]
        shape = length.shape
        colour, alpha = _piece(k.model, length, np.broadcast_to(tf_[:, None], shape),
                               np.broadcast_to(tb_[:, None], shape),
                               np.broadcast_to(cf_[:, None, :], shape + (3,)),
                               np.broadcast_to(cb_[:, None, :], shape + (3,)))
        # index 0 (di = 0) is never used; pad so that cache[p, di] works directly.
        colour = np.concatenate([np.zeros((len(j), 1, 3)), colour], axis=1)
        alpha = np.concatenate([np.zeros((len(j), 1)), alpha], axis=1)
        self._cache[direction] = (colour, alpha)
        return colour, alpha

    def block(self, r0, r1, c0, c1):
        """Exact entries for rows r0:r1 (front index) and columns c0:c1 (back index)."""
        k, d, s = self.k, self.d, self.s
        rows = np.arange(r0, r1)
        cols = np.arange(c0, c1)
        sf = s[r0:r1]
        sb = s[c0:c1]
        # per row / per column interval indices and one-sided values
        jf_up, jf_dn = k.interval_of(sf, "up"), k.interval_of(sf, "down")
        jb_up, jb_dn = k.interval_of(sb, "down"), k.interval_of(sb, "up")
        tf_up, cf_up = k.value_in(jf_up, sf)
        tf_dn, cf_dn = k.value_in(jf_dn, sf)
        tb_up, cb_up = k.value_in(jb_up, sb)
        tb_dn, cb_dn = k.value_in(jb_dn, sb)

        up = sb[None, :] > sf[:, None]
        up3 = up[..., None]
        j_first = np.where(up, jf_up[:, None], jf_dn[:, None])
        j_last = np.where(up, jb_up[None, :], jb_dn[None, :])
        single = j_first == j_last
        ds = np.abs(sb[None, :] - sf[:, None])
        ds_safe = np.where(ds > 0.0, ds, 1.0)

        x = k.x
        end_first = np.where(single, sb[None, :], np.where(up, x[j_first + 1], x[j_first]))
        start_last = np.where(up, x[j_last], x[j_last + 1])
        len_first = np.where(single, d, d * np.abs(end_first - sf[:, None]) / ds_safe)
        len_last = np.where(single, 0.0, d * np.abs(sb[None, :] - start_last) / ds_safe)

        # front value of the first piece: one-sided value at sf in the ray direction
        tau_f0 = np.where(up, tf_up[:, None], tf_dn[:, None])
        col_f0 = np.where(up3, cf_up[:, None, :], cf_dn[:, None, :])
        # value where the ray reaches sb (one-sided, coming from the ray direction)
        tau_sb = np.where(up, tb_up[None, :], tb_dn[None, :])
        col_sb = np.where(up3, cb_up[None, :, :], cb_dn[None, :, :])
        # knot values where the first piece ends / the last piece starts
        i_end_first = np.where(up, j_first + 1, j_first)
        i_start_last = np.where(up, j_last, j_last + 1)
        tau_f1 = np.where(single, tau_sb, k.tau[i_end_first])
        col_f1 = np.where(single[..., None], col_sb, k.col[i_end_first])

        acc_c, acc_a = _piece(k.model, len_first, tau_f0, tau_f1, col_f0, col_f1)

        # middle pieces: whole knot intervals, cached per index difference
        if self.full.size:
            self._middles(acc_c, acc_a, rows, cols, sf, sb)

        lc, la = _piece(k.model, len_last, k.tau[i_start_last], tau_sb,
                        k.col[i_start_last], col_sb)
        _over(acc_c, acc_a, lc, la)

        # diagonal: homogeneous slab at s (Blender point value)
        lo, hi = max(r0, c0), min(r1, c1)
        if lo < hi:
            idx = np.arange(lo, hi)
            tau, col = k.point(s[idx])
            hc, ha = _homogeneous(k.model, d, tau, col)
            acc_c[idx - r0, idx - c0] = hc
            acc_a[idx - r0, idx - c0] = ha
        return acc_c, acc_a

    def rgba_block(self, r0, r1, c0, c1, chunk_entries=32768):
        """float32 block, computed in row chunks of about ``chunk_entries`` entries: keeps the
        temporaries small (fresh large allocations page-fault) and memory bounded at 1024^2.
        Entries do not depend on the chunking."""
        out = np.empty((r1 - r0, c1 - c0, 4), dtype=np.float32)
        step = max(1, chunk_entries // max(c1 - c0, 1))
        for r in range(r0, r1, step):
            re = min(r + step, r1)
            _finish(*self.block(r, re, c0, c1), out=out[r - r0:re - r0])
        return out

    def _middles(self, acc_c, acc_a, rows, cols, sf, sb):
        """Composite the whole knot intervals lying strictly inside each entry's segment.

        For interval j the ascending entries that contain it are a rectangle (rows with
        sf < x[j], columns with sb > x[j+1]), and their piece depends only on i_b - i_f: a
        Toeplitz block, read straight from the cache row through a strided view (no gather).
        """
        x = self.k.x
        nr, nc = acc_a.shape
        r0, c0 = int(rows[0]), int(cols[0])
        toeplitz = np.lib.stride_tricks.as_strided
        # ascending rays: intervals in increasing order
        cache_c = cache_a = None
        for p, j in enumerate(self.full):
            ra = int(np.searchsorted(sf, x[j], side="left"))       # rows with sf < x[j]
            cb = int(np.searchsorted(sb, x[j + 1], side="right"))  # cols with sb > x[j+1]
            if ra == 0 or cb >= nc:
                continue
            if cache_c is None:
                cache_c, cache_a = self.cache("up")
            # di(r, c) = (c0 + cb + c) - (r0 + r): start at base, -1 per row, +1 per column
            base = c0 + cb - r0
            vc, va = cache_c[p], cache_a[p]
            sc, sa = vc.strides, va.strides
            pc = toeplitz(vc[base:], shape=(ra, nc - cb, 3), strides=(-sc[0], sc[0], sc[1]),
                          writeable=False)
            pa = toeplitz(va[base:], shape=(ra, nc - cb), strides=(-sa[0], sa[0]),
                          writeable=False)
            _over(acc_c[:ra, cb:], acc_a[:ra, cb:], pc, pa)
        # descending rays: intervals in decreasing order
        cache_c = cache_a = None
        for p in range(self.full.size - 1, -1, -1):
            j = self.full[p]
            ra = int(np.searchsorted(sf, x[j + 1], side="right"))  # rows with sf > x[j+1]
            cb = int(np.searchsorted(sb, x[j], side="left"))       # cols with sb < x[j]
            if ra >= nr or cb == 0:
                continue
            if cache_c is None:
                cache_c, cache_a = self.cache("down")
            # di(r, c) = (r0 + ra + r) - (c0 + c): start at base, +1 per row, -1 per column
            base = r0 + ra - c0
            vc, va = cache_c[p], cache_a[p]
            sc, sa = vc.strides, va.strides
            pc = toeplitz(vc[base:], shape=(nr - ra, cb, 3), strides=(sc[0], -sc[0], sc[1]),
                          writeable=False)
            pa = toeplitz(va[base:], shape=(nr - ra, cb), strides=(sa[0], -sa[0]),
                          writeable=False)
            _over(acc_c[ra:, :cb], acc_a[ra:, :cb], pc, pa)


# --------------------------------------------------------------------------------------------
# integral-function method on the table grid
# --------------------------------------------------------------------------------------------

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

    def _running_sums(self, lo_min, lo_max):
        """sums[i - lo_min, q] = sum_{m=i}^{i+q} g[m] for i in lo_min..lo_max, shape
        (rows, n-1, 4).  Each entry sums only the cells inside its own scalar range (local, so a
        local update is bit-identical to a rebuild); cumsum is sequential, hence stable."""
        n = self.n
        g_pad = np.concatenate([self.g, np.zeros((n, 4))], axis=0)
        win = np.lib.stride_tricks.sliding_window_view(g_pad, n - 1, axis=0)
        return np.cumsum(win[lo_min:lo_max + 1].transpose(0, 2, 1), axis=1)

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

    def full_rgba(self, chunk_entries=8192):
        """Whole float32 table in skewed (front i, span q+1) coordinates, mirrored (the integral
        method is symmetric in sf, sb).  Same elementwise arithmetic as block(), so a local
        update matches it bit for bit.  Rows are processed in chunks so the temporaries stay
        small (fresh large allocations page-fault, which dominated the run time)."""
        n = self.n
        rgba = np.empty((n, n, 4), dtype=np.float32)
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
            sums = np.ascontiguousarray(self._running_sums(lo_min, lo_max)).reshape(-1, 4)
            flat = (np.minimum(lo, lo_max) - lo_min) * (n - 1) + np.maximum(span - 1, 0)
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

    def rgba_block(self, r0, r1, c0, c1):
        if (r0, r1, c0, c1) == (0, self.n, 0, self.n):
            return self.full_rgba()
        return _finish(*self.block(r0, r1, c0, c1))


def _grid(tf, d, n, method, colour):
    if method == "exact":
        return _ExactGrid(tf, d, n)
    return _IntegralGrid(tf, d, n, colour)


def _finish(colour, alpha, out=None):
    """float32 RGBA with the invariants 0 <= alpha <= 1, colour >= 0 enforced and checked.
    (``out`` may alias colour/alpha: clipping is elementwise.)"""
    rgba = np.empty(alpha.shape + (4,), dtype=np.float32) if out is None else out
    np.clip(colour, 0.0, None, out=rgba[..., :3], casting="same_kind")
    np.clip(alpha, 0.0, 1.0, out=rgba[..., 3], casting="same_kind")
    if not np.all(np.isfinite(rgba)):
        raise FloatingPointError("pre-integration produced NaN/inf (please report the TF)")
    return rgba


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------

def build_table(tf, segment_length=1.0, size=256, method="exact", *,
                colour=DEFAULT_INTEGRAL_COLOUR):
    """Pre-integration table, float32 ``(size, size, 4)``; ``table[i_f, i_b]`` = premultiplied
    RGBA of a segment of length ``segment_length`` from ``sf = i_f/(size-1)`` to
    ``sb = i_b/(size-1)``.

    method: ``"exact"`` (self-attenuated, exact for the piecewise-linear TF) or ``"integral"``
    (paper eq. 8-10; ``colour`` selects ``"alpha_dk_dt"`` (default) or the paper's ``"eq9"``).
    """
    _check_tf(tf)
    d = _check_length(segment_length)
    n = _check_size(size)
    _check_method(method)
    _check_colour(colour)
    with np.errstate(all="ignore"):  # masked-out lanes may over/underflow harmlessly
        return _grid(tf, d, n, method, colour).rgba_block(0, n, 0, n)


class TableBuilder:
    """:func:`build_table` in pieces, for long bakes that report progress or stop early:
    ``rows(r0, r1)`` returns rows ``r0:r1`` of the table, bit-identical to the same rows of
    ``build_table`` (every entry is computed from its own scalar range)."""

    def __init__(self, tf, segment_length=1.0, size=256, method="exact", *,
                 colour=DEFAULT_INTEGRAL_COLOUR):
        _check_tf(tf)
        self.size = _check_size(size)
        _check_method(method)
        _check_colour(colour)
        self._grid = _grid(tf, _check_length(segment_length), self.size, method, colour)

    def rows(self, r0, r1):
        if not 0 <= r0 < r1 <= self.size:
            raise ValueError(f"rows {r0}:{r1} outside a table of {self.size}")
        with np.errstate(all="ignore"):
            return self._grid.rgba_block(r0, r1, 0, self.size)


def affected_blocks(size, s_lo, s_hi):
    """Disjoint index rectangles ``(row_slice, col_slice)`` covering exactly the entries whose
    ``[min(sf, sb), max(sf, sb)]`` meets ``[s_lo, s_hi]`` (closed, slightly conservative).

    Also handy for partial texture uploads after :func:`update_table`.
    """
    n = _check_size(size)
    s_lo, s_hi = float(s_lo), float(s_hi)
    if not (math.isfinite(s_lo) and math.isfinite(s_hi)):
        raise ValueError("s_lo/s_hi must be finite")
    if s_lo > s_hi:
        raise ValueError(f"s_lo must be <= s_hi, got {s_lo} > {s_hi}")
    s_lo, s_hi = max(s_lo, 0.0), min(s_hi, 1.0)
    if s_lo > s_hi:
        return []
    lo = max(int(math.ceil(s_lo * (n - 1) - 1e-9)), 0)
    hi = min(int(math.floor(s_hi * (n - 1) + 1e-9)), n - 1)
    # hi >= lo - 1 always; when the range falls between two grid values (hi == lo - 1) the
    # same three rectangles are still exact (the third one is then empty).
    blocks = [
        (slice(0, hi + 1), slice(lo, n)),          # min <= hi and max >= lo, front <= hi
        (slice(hi + 1, n), slice(0, hi + 1)),      # front > hi, back <= hi
        (slice(lo, hi + 1), slice(0, lo)),         # lo <= front <= hi, back < lo
    ]
    return [(r, c) for r, c in blocks if r.stop > r.start and c.stop > c.start]


def update_table(table, tf_new, segment_length, s_lo, s_hi, method="exact", *,
                 colour=DEFAULT_INTEGRAL_COLOUR):
    """Local update (paper §3.5), in place: after the TF changed only on ``[s_lo, s_hi]``,
    recompute the entries whose scalar range meets it.  Returns ``table``.

    The result is bit-identical to ``build_table(tf_new, ...)`` (given ``table`` was built
    from a TF equal to ``tf_new`` outside the range); see
    :meth:`TransferFunction.changed_range` for the range of an edit.
    """
    _check_tf(tf_new)
    d = _check_length(segment_length)
    _check_method(method)
    _check_colour(colour)
    table = np.asarray(table)
    if table.ndim != 3 or table.shape[0] != table.shape[1] or table.shape[2] != 4:
        raise ValueError(f"table must have shape (N, N, 4), got {table.shape}")
    if table.dtype != np.float32 or not table.flags.writeable:
        raise ValueError("table must be a writeable float32 array (as build_table returns)")
    n = _check_size(table.shape[0])
    blocks = affected_blocks(n, s_lo, s_hi)
    if not blocks:
        return table
    with np.errstate(all="ignore"):
        grid = _grid(tf_new, d, n, method, colour)
        for rs, cs in blocks:
            table[rs, cs] = grid.rgba_block(rs.start, rs.stop, cs.start, cs.stop)
    return table


# --------------------------------------------------------------------------------------------
# arbitrary segments (hard cases, CPU renderer, tests)
# --------------------------------------------------------------------------------------------

def segment_rgba(tf, sf, sb, segment_length, method="exact", *,
                 colour=DEFAULT_INTEGRAL_COLOUR, guard=1.0 / 1024.0):
    """Premultiplied RGBA (float64, ``(..., 4)``) of segments with arbitrary front/back scalars.

    Same mathematics as :func:`build_table` without the table grid (so no quantisation of
    ``sf``/``sb``).  ``guard``: near-diagonal threshold of the integral method
    (``|sb - sf| < guard`` -> homogeneous slab at the midpoint; ``1/(4N)`` for an N table).
    The exact method needs no guard: piece lengths are ratios <= 1 of ``d``.
    Cost grows with (segments x knot intervals crossed); for millions of segments on ramps
    with many knots, a table lookup is the fast path.
    ``segment_length`` may be an array broadcast with ``sf``/``sb`` (exact method only): one
    call then measures several lengths at once.
    """
    _check_tf(tf)
    _check_method(method)
    _check_colour(colour)
    sf = np.clip(np.asarray(sf, dtype=np.float64), 0.0, 1.0)
    sb = np.clip(np.asarray(sb, dtype=np.float64), 0.0, 1.0)
    if np.ndim(segment_length) == 0:
        d = _check_length(segment_length)
        sf, sb = np.broadcast_arrays(sf, sb)
    else:
        if method != "exact":
            raise ValueError("per-segment lengths need method='exact'")
        d = np.asarray(segment_length, dtype=np.float64)
        if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
            raise ValueError("segment lengths must be finite and > 0")
        sf, sb, d = np.broadcast_arrays(sf, sb, d)
        d = d.ravel()
    shape = sf.shape
    sf, sb = sf.ravel(), sb.ravel()
    with np.errstate(all="ignore"):
        if method == "exact":
            c, a = _exact_segments(_Knots(tf), sf, sb, d)
        else:
            c, a = _integral_segments(_Knots(tf), sf, sb, d, colour, float(guard))
    out = np.concatenate([np.maximum(c, 0.0), np.clip(a, 0.0, 1.0)[:, None]], axis=1)
    return out.reshape(shape + (4,))


def _exact_segments(k, sf, sb, d):
    up = sb > sf
    j_first = np.where(up, k.interval_of(sf, "up"), k.interval_of(sf, "down"))
    j_last = np.where(up, k.interval_of(sb, "down"), k.interval_of(sb, "up"))
    single = j_first == j_last
    ds = np.abs(sb - sf)
    ds_safe = np.where(ds > 0.0, ds, 1.0)
    x = k.x
    end_first = np.where(single, sb, np.where(up, x[j_first + 1], x[j_first]))
    start_last = np.where(up, x[j_last], x[j_last + 1])
    len_first = np.where(single, d, d * np.abs(end_first - sf) / ds_safe)
    len_last = np.where(single, 0.0, d * np.abs(sb - start_last) / ds_safe)
    t0, c0 = k.value_in(j_first, sf)
    t1, c1 = k.value_in(j_first, end_first)
    acc_c, acc_a = _piece(k.model, len_first, t0, t1, c0, c1)
    for direction in ("up", "down"):
        order = range(k.m - 1) if direction == "up" else range(k.m - 2, -1, -1)
        sel = up if direction == "up" else ~up
        for j in order:
            if k.width[j] <= 0.0:
                continue
            if direction == "up":
                mask = sel & (j_first < j) & (j_last > j)
            else:
                mask = sel & (j_first > j) & (j_last < j)
            idx = np.nonzero(mask)[0]
            if idx.size == 0:
                continue
            length = (d if np.ndim(d) == 0 else d[idx]) * k.width[j] / ds_safe[idx]
            fi, bi = (j, j + 1) if direction == "up" else (j + 1, j)
            ones = np.ones(idx.size)
            pc, pa = _piece(k.model, length, k.tau[fi] * ones, k.tau[bi] * ones,
                            np.broadcast_to(k.col[fi], (idx.size, 3)),
                            np.broadcast_to(k.col[bi], (idx.size, 3)))
            sub_c, sub_a = acc_c[idx], acc_a[idx]
            _over(sub_c, sub_a, pc, pa)
            acc_c[idx], acc_a[idx] = sub_c, sub_a
    t0, c0 = k.value_in(j_last, start_last)
    t1, c1 = k.value_in(j_last, sb)
    lc, la = _piece(k.model, len_last, t0, t1, c0, c1)
    _over(acc_c, acc_a, lc, la)
    diag = ds == 0.0
    if np.any(diag):
        tau, col = k.point(sf[diag])
        hc, ha = _homogeneous(k.model, d if np.ndim(d) == 0 else d[diag], tau, col)
        acc_c[diag], acc_a[diag] = hc, ha
    return acc_c, acc_a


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


# --------------------------------------------------------------------------------------------
# float64 brute force (tests only)
# --------------------------------------------------------------------------------------------

def reference_segments(tf, sf, sb, segment_length, substeps=4096, *, chunk=64):
    """Brute-force float64 reference: ``substeps`` homogeneous sub-steps per segment (plus a
    break at every knot crossing so jumps are not smeared), each evaluated at its midpoint,
    composited front to back.  Opacity is exact; colour converges O(1/substeps^2).
    Slow -- tests only.  Returns ``(..., 4)`` float64.
    """
    _check_tf(tf)
    d = _check_length(segment_length)
    sf = np.clip(np.asarray(sf, dtype=np.float64), 0.0, 1.0)
    sb = np.clip(np.asarray(sb, dtype=np.float64), 0.0, 1.0)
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


# --------------------------------------------------------------------------------------------
# varying segment length
# --------------------------------------------------------------------------------------------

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
    Returns the dtype of ``rgba`` (float32 stays float32).
    """
    arr = np.asarray(rgba)
    dtype = arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64
    x = arr.astype(np.float64)
    r = np.asarray(r, dtype=np.float64)
    if not np.all(np.isfinite(r)) or np.any(r < 0.0):
        raise ValueError("r must be finite and >= 0")
    shape = np.broadcast_shapes(x.shape[:-1], r.shape)
    alpha = np.broadcast_to(np.clip(x[..., 3], 0.0, 1.0), shape)
    r_b = np.broadcast_to(r, shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.log1p(-alpha)  # -inf for alpha == 1
        scaled = np.where(r_b > 0.0, r_b * log_t, 0.0)
        new_alpha = np.where(r_b > 0.0, -np.expm1(scaled), 0.0)
        small = alpha < 1e-8
        ratio = np.where(small, r_b + 0.5 * alpha * r_b * (1.0 - r_b),
                         new_alpha / np.where(small, 1.0, alpha))
    out = np.empty(shape + (4,), dtype=np.float64)
    out[..., :3] = x[..., :3] * ratio[..., None]
    out[..., 3] = new_alpha
    return out.astype(dtype)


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

# SPDX-License-Identifier: GPL-3.0-or-later
"""Exact method: full self-attenuation, exact for the piecewise-linear TF (reference grade).

The segment is split at the TF knots it crosses; each piece is integrated in closed form by
:func:`.pieces._piece` and the pieces are composited front to back in ray order.  On the
table grid full knot intervals inside a segment only depend on the interval and on
``|i_b - i_f|``, so they are cached per (interval, index difference) and composited in
rectangles of the table; only the first and last piece of every entry are integrated per
entry.  Cost O(N^2 * (1 + P/6)).  The diagonal (``sf == sb``) is the homogeneous slab at the
point value.  The piece length is a ratio <= 1 of the segment length, so no near-diagonal
guard is needed.
"""

from __future__ import annotations

import numpy as np

from .knots import _Knots
from .pieces import _finish, _homogeneous, _over, _piece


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

    def rgba_block(self, r0, r1, c0, c1, out=None, chunk_entries=32768):
        """float32 block (into ``out`` when given), computed in row chunks of about
        ``chunk_entries`` entries: keeps the temporaries small (fresh large allocations
        page-fault) and memory bounded at 1024^2.  Entries do not depend on the chunking."""
        if out is None:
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
    _middle_pieces(k, acc_c, acc_a, up, j_first, j_last, d, ds_safe)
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


# Whole knot intervals are integrated this many (segment, interval) pairs per _piece call.
_MIDDLE_BLOCK = 1 << 16


def _middle_pieces(k, acc_c, acc_a, up, j_first, j_last, d, ds_safe):
    """Composite, in ray order and in place, the whole knot intervals strictly inside each
    segment (ascending: ``j_first < j < j_last``; descending: ``j_last < j < j_first``).

    Work in proportion to the intervals the segments cross, in a few large ``_piece``
    calls: segments sorted by how many they cross, pieces computed for blocks of steps
    (the t-th middle interval of every segment still crossing), then composited step by
    step on the segments still active, a prefix of the sorted order (in place on sorted
    copies of the accumulators). Each segment sees the
    same arithmetic in the same order as compositing interval by interval, so results do
    not depend on the batch."""
    full = np.nonzero(k.width > 0.0)[0]      # intervals of positive width have a piece
    if full.size == 0:
        return
    # the middle intervals of a segment are full[lo:hi], walked up or down
    lo = np.where(up, np.searchsorted(full, j_first, "right"),
                  np.searchsorted(full, j_last, "right"))
    hi = np.where(up, np.searchsorted(full, j_last, "left"),
                  np.searchsorted(full, j_first, "left"))
    count = np.maximum(hi - lo, 0)
    steps = int(count.max()) if count.size else 0
    if steps == 0:
        return
    order = np.argsort(-count, kind="stable")
    order = order[count[order] > 0]
    sorted_count = count[order]
    # active[t] = segments crossing more than t middle intervals (a prefix of ``order``)
    active = np.searchsorted(-sorted_count, -(np.arange(steps) + 1), side="right")
    lengths = np.ndim(d) != 0
    # the accumulators in sorted order: the active segments are a prefix, composited in place
    sorted_c, sorted_a = acc_c[order], acc_a[order]
    t0 = 0
    while t0 < steps:
        rows = order[:active[t0]]
        block = max(1, _MIDDLE_BLOCK // rows.size)
        t1 = min(steps, t0 + block)
        t = np.arange(t0, t1)
        p = np.where(up[rows, None], lo[rows, None] + t, hi[rows, None] - 1 - t)
        p = np.clip(p, 0, full.size - 1)    # lanes past a segment's count are never used
        j = full[p]
        down = ~up[rows, None]
        fi, bi = np.where(down, j + 1, j), np.where(down, j, j + 1)
        # (d * width) / ds, as interval by interval: the same rounding
        length = (d[rows, None] if lengths else d) * k.width[j] / ds_safe[rows, None]
        pc, pa = _piece(k.model, length, k.tau[fi], k.tau[bi], k.col[fi], k.col[bi])
        for step in range(t0, t1):
            n = active[step]
            _over(sorted_c[:n], sorted_a[:n], pc[:n, step - t0], pa[:n, step - t0])
        t0 = t1
    acc_c[order], acc_a[order] = sorted_c, sorted_a

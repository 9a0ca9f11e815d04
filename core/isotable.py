# SPDX-License-Identifier: GPL-3.0-or-later
"""Isosurface tables (paper §5.3), bpy-free numpy.

``build_iso_table(isovalues, colours, opacities, size)`` answers, for every ray segment with
front scalar ``sf = i_f/(size-1)`` and back scalar ``sb = i_b/(size-1)``: which isosurface does
the ray cross first, with what colour and opacity, and where along the segment.  Any number of
isovalues costs one lookup per segment.

Layout (what the GPU samples)
-----------------------------
:class:`IsoTable` holds three arrays indexed ``[i_f, i_b]`` exactly like the pre-integration
table (row = front index, column = back index, ``s = i/(size-1)`` at texel centres):

* ``colour_opacity``: float32 ``(size, size, 4)`` -- straight (not premultiplied) RGB of the
  surface hit, and its opacity in A; all zeros where no surface is crossed.  The renderer
  lights the RGB (Blinn-Phong with the interpolated gradient) and then composites
  ``(lit_rgb * A, A)``.
* ``weight``: float32 ``(size, size)`` -- the gradient interpolation weight
  ``IP = (s_iso - sf)/(sb - sf)`` in [0, 1): gradient = ``(1-IP)*grad_front + IP*grad_back``;
  0 where no surface is crossed.
* ``surface``: int16 ``(size, size)`` -- index of the surface in the caller's list, -1 for none
  (for per-surface lighting parameters; also what the tests check).

``packed()`` returns one float32 ``(size, size, 4)`` RGBA texture variant
``(R, G, B, A)`` plus the ``(size, size)`` weight -- the two textures to upload.  Sample with
NEAREST filtering: linear filtering would blend "hit" and "miss" texels.

Rules
-----
* Ray order: ascending segments (``sf < sb``) hit the *smallest* isovalue in ``[sf, sb)``;
  descending ones (``sf > sb``) the *largest* isovalue in ``(sb, sf]``.  I.e. the interval is
  closed at the front and open at the back, so a surface exactly on a sample is hit once, by
  the segment that starts there (consecutive segments share the sample as back/front), and a
  ray that only touches the isovalue at a sample and turns back is counted once too.
* ``sf == sb``: no crossing (empty interval).  Consequently a surface exactly at a ray's
  very last sample is not reported (no segment starts there).
* Equal isovalues: the one listed first wins.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["IsoTable", "build_iso_table", "first_crossing"]


class IsoTable(NamedTuple):
    colour_opacity: np.ndarray  # float32 (N, N, 4): straight RGB + opacity of the first hit
    weight: np.ndarray          # float32 (N, N): IP = (s_iso - sf)/(sb - sf), 0 if no hit
    surface: np.ndarray         # int16 (N, N): index into the isovalue list, -1 if no hit

    def packed(self):
        """The two GPU textures: float32 RGBA (N, N, 4) and float32 weight (N, N)."""
        return self.colour_opacity, self.weight


def _validate(isovalues, colours, opacities):
    iso = np.asarray(isovalues, dtype=np.float64).reshape(-1)
    k = iso.size
    col = np.asarray(colours, dtype=np.float64)
    if k == 0 and col.size == 0:
        col = col.reshape(0, 3)
    if col.shape != (k, 3):
        raise ValueError(f"colours must have shape ({k}, 3), got {col.shape}")
    op = np.asarray(opacities, dtype=np.float64).reshape(-1)
    if op.size == 1 and k > 1:
        op = np.full(k, float(op[0]))
    if op.shape != (k,):
        raise ValueError(f"opacities must have {k} entries, got {op.size}")
    for name, arr in (("isovalues", iso), ("colours", col), ("opacities", op)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contain NaN or inf")
    if k > np.iinfo(np.int16).max:
        raise ValueError(f"at most {np.iinfo(np.int16).max} isovalues, got {k}")
    if np.any(iso < 0.0) or np.any(iso > 1.0):
        raise ValueError("isovalues must lie in [0, 1]")
    if np.any(col < 0.0):
        raise ValueError("colours must be >= 0")
    if np.any(op < 0.0) or np.any(op > 1.0):
        raise ValueError("opacities must lie in [0, 1]")
    return iso, col, op


def _sorted_unique(iso):
    """Ascending isovalues with their original indices; equal values keep the first listed."""
    order = np.argsort(iso, kind="stable")
    vals = iso[order]
    keep = np.ones(vals.size, dtype=bool)
    keep[1:] = vals[1:] != vals[:-1]
    return vals[keep], order[keep]


def first_crossing(isovalues, sf, sb):
    """Index (into ``isovalues``) of the first isosurface crossed from ``sf`` to ``sb``
    (same rules as the table), -1 if none, and ``IP``.  Vectorised over ``sf``/``sb``."""
    iso = np.asarray(isovalues, dtype=np.float64).reshape(-1)
    sf0 = np.asarray(sf, dtype=np.float64)
    sf, sb = np.broadcast_arrays(sf0, np.asarray(sb, dtype=np.float64))
    hit_idx = np.full(sf.shape, -1, dtype=np.int64)
    ip = np.zeros(sf.shape)
    if iso.size == 0:
        return hit_idx, ip
    vals, src = _sorted_unique(iso)
    m = vals.size
    # ascending: smallest value >= sf, hit if < sb
    # candidates depend on sf only: search on the un-broadcast sf, then broadcast
    a = np.searchsorted(vals, sf0, side="left")
    a_ok = np.broadcast_to(a < m, sf.shape)
    a = np.minimum(a, m - 1)
    a_val = np.broadcast_to(vals[a], sf.shape)
    up_hit = (sb > sf) & a_ok & (a_val < sb)
    # descending: largest value <= sf, hit if > sb
    b = np.searchsorted(vals, sf0, side="right") - 1
    b_ok = np.broadcast_to(b >= 0, sf.shape)
    b = np.maximum(b, 0)
    b_val = np.broadcast_to(vals[b], sf.shape)
    dn_hit = (sb < sf) & b_ok & (b_val > sb)
    s_iso = np.where(up_hit, a_val, b_val)
    hit = up_hit | dn_hit
    idx = np.where(up_hit, np.broadcast_to(src[a], sf.shape), np.broadcast_to(src[b], sf.shape))
    hit_idx = np.where(hit, idx, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ip = np.where(hit, (s_iso - sf) / np.where(hit, sb - sf, 1.0), 0.0)
    # IP is in [0, 1) by construction; clip guards the last ulp
    ip = np.clip(ip, 0.0, math.nextafter(1.0, 0.0))
    return hit_idx, ip


def build_iso_table(isovalues, colours, opacities, size=256):
    """Isosurface table for any number of isovalues (see the module docstring for layout).

    isovalues: scalars in [0, 1]; colours: ``(K, 3)`` straight RGB >= 0; opacities: ``K``
    values in [0, 1] (or one value for all).  Returns :class:`IsoTable`.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ValueError(f"size must be an integer, got {size!r}")
    n = int(size)
    if n < 2:
        raise ValueError(f"size must be >= 2, got {n}")
    iso, col, op = _validate(isovalues, colours, opacities)
    s = np.arange(n, dtype=np.float64) / (n - 1)
    idx, ip = first_crossing(iso, s[:, None], s[None, :])
    colour_opacity = np.zeros((n, n, 4), dtype=np.float32)
    hit = idx >= 0
    if iso.size:
        rgba = np.concatenate([col, op[:, None]], axis=1)
        colour_opacity[hit] = rgba[idx[hit]]
    weight = np.where(hit, ip, 0.0).astype(np.float32)
    # float32 rounding of IP may reach 1.0; keep the documented half-open range
    np.minimum(weight, np.nextafter(np.float32(1.0), np.float32(0.0)), out=weight)
    return IsoTable(colour_opacity, weight, idx.astype(np.int16))

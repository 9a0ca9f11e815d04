# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer functions built from ColorRamp stops (bpy-free).

A :class:`TransferFunction` is a *piecewise-linear* function of the scalar ``s`` in [0, 1],
stored as knots.  It carries the conventions of docs/design.md §2:

* ramp RGB is the colour ``c(s)`` (scene-linear), ramp alpha drives the extinction
  ``tau(s) = extinction * alpha(s)`` in 1/Blender-unit (Principled Volume density);
* ``colour_model="tau_c"`` (default): emission density ``tau(s) * c(s)`` (paper eq. 7);
* ``colour_model="associated"``: ramp RGB is an associated colour density (paper eq. 6),
  scaled by the same ``extinction`` so both models have the same units: emission density
  ``extinction * rgb(s)``.

The two models agree exactly when the associated ramp's RGB equals ``alpha * colour`` of the
tau_c ramp *and* that product is itself piecewise linear, i.e. on every knot interval alpha or
colour is constant (in particular when both ramps are piecewise constant).  Otherwise the tau_c
emission ``tau*c`` is quadratic on an interval while the associated one is linear, and they
differ by the usual interpolation-of-products error.

Knot layout
-----------
``tf.knots`` is a non-decreasing float64 array that starts at 0.0 and ends at 1.0.  Interval
``j`` is ``[knots[j], knots[j+1]]`` and every quantity is linear on it.  A jump (CONSTANT
interpolation, or two stops at the same position) is two knots at the same position: the first
carries the value on the left, the second the value on the right.  ``tf.knot_rgba`` holds the
ramp RGBA at every knot (left/right values at jumps), ``tf.knot_tau`` the extinction there.
Point evaluation (``classify``, ``extinction_at``, ``emission_at``) follows Blender's
``BKE_colorband_evaluate``: right-continuous at jumps, except that for LINEAR, EASE and
CONSTANT ramps every ``s <= first stop position`` gives the first stop (Blender's early-out).
Integrals never depend on these measure-zero choices.

Interpolation
-------------
``LINEAR`` and ``CONSTANT`` are represented exactly (knots at the stops).  ``EASE``,
``CARDINAL`` and ``B_SPLINE`` are sampled into a piecewise-linear function following
Blender's math (smoothstep; Blender's cardinal with tension 0.71 and uniform cubic B-spline
weights from ``key_curve_position_weights``, clamped to [0, 1] like Blender does, constant copies
of the end stops at 0 and 1).

Colour modes
------------
In ``color_mode`` HSV or HSL Blender ignores the interpolation setting: between two stops it
blends hue (the NEAR/FAR/CW/CCW way round, ``hue_interpolation``), saturation and value or
lightness linearly and converts back to RGB; alpha is blended linearly.  That RGB curve is a
cubic in ``s`` between *kinks*: where the hue crosses a multiple of 1/6 (a corner of the hue
hexagon, including the wrap at 1) and, in HSL, where the lightness crosses 1/2.  The math here
is Blender's (``rgb_to_hsv``/``rgb_to_hsl`` of the stops in float32, ``colorband_hue_interp``,
``hsv_to_rgb``/``hsl_to_rgb``); tests/test_blender_ramp.py checks it against
``ColorRamp.evaluate`` to 1e-6 for every hue interpolation and interpolation setting.  Where
Blender's HSL blend of stops brighter than 1 goes below 0 the colour is clamped to 0 (there
is no negative emission); a blend Blender itself makes NaN/inf raises ValueError.

Sampling
--------
Every curved ramp goes through :func:`fit_piecewise_linear`: stops (and spline clamp kinks,
hue kinks) are breaks and always knots, tied stops stay jumps; each piece between breaks is
subdivided uniformly with a count from its measured curvature (``h^2/8 * max|f''|``, second
differences on a probe grid, exact for these cubics) and then *verified* on 15 interior points
of every knot interval (refined until it holds).  Tolerances, in ramp units:

* colour channels: ``curve_tolerance``, default 2e-4 for RGB and 1e-3 for HSV/HSL;
* alpha: :func:`alpha_tolerance` ``= curve_tolerance / max(1, extinction * reference_length)``
  (``reference_length`` 1 Blender unit by default).  The extinction error is then at most
  ``curve_tolerance`` per unit length, so the optical depth (hence transmittance and opacity)
  along any ray is off by at most ``curve_tolerance`` per Blender unit travelled, at any
  extinction the knot budget (below) allows; at extinction <= 1 it is the colour tolerance.

Knot budget
-----------
A sampled ramp has at most :data:`MAX_KNOT_INTERVALS` (1024) knot intervals, so Auto's
planning and the exact bake stay within their budget for any legal ramp (both cost in
proportion to the knots a segment crosses; docs/design.md §7). Where the tolerances above
would need more (curved ramps at high extinction: a 4-stop EASE ramp at extinction 1e4 took
12 289 knots), the tightest tolerances are relaxed together until the ramp fits
(:func:`_within_knot_budget`: alpha first, since its tolerance is the one that shrinks with
extinction, then every channel), and what was reached is measured and kept:
``tf.knot_limited`` is True, ``tf.sampling_error`` / ``tf.alpha_error`` are the verified
max deviations, so the optical depth along a ray is off by at most
``extinction * alpha_error`` per Blender unit (``tf.optical_depth_error``), and the panel
says so.

The measured max abs deviation (any channel) is kept in ``tf.sampling_error``, that of
alpha alone in ``tf.alpha_error``.  For
comparison, Blender's renderers evaluate ramps through ~256-entry linearly interpolated lookup
tables (an EASE step over a stop interval of width w is then off by ~0.75*(w*256)^-2: 1e-3 at
w = 0.1).  Knot counts: ~60 per full 0->1 EASE step (more in alpha above extinction 1, as
sqrt(extinction), up to the knot budget); the demo fire ramp (11 stops) in HSV/HSL takes ~6
knots per stop interval with NEAR hue and ~23 with FAR (a full turn of the hue circle per
interval).
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

__all__ = ["TransferFunction", "INTERPOLATIONS", "COLOUR_MODELS", "COLOR_MODES",
           "HUE_INTERPOLATIONS", "MAX_KNOT_INTERVALS", "blender_ramp_evaluate",
           "fit_piecewise_linear", "alpha_tolerance"]

INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")
COLOUR_MODELS = ("tau_c", "associated")
COLOR_MODES = ("RGB", "HSV", "HSL")  # Blender's ColorRamp.color_mode
HUE_INTERPOLATIONS = ("NEAR", "FAR", "CW", "CCW")  # Blender's ColorRamp.hue_interpolation

_CARDINAL_TENSION = 0.71  # Blender's KEY_CARDINAL fc
_DEFAULT_CURVE_TOLERANCE = 2e-4
_DEFAULT_HUE_TOLERANCE = 1e-3  # HSV/HSL colour channels
_HUE_ROUND_TRIP = 1e-6  # a stop colour through Blender's float32 RGB -> HSV/HSL -> RGB
_MAX_SUBDIVISIONS = 4096  # per piece; far above what any tolerance >= 1e-7 needs
MAX_KNOT_INTERVALS = 1024  # per sampled ramp (module docstring, *Knot budget*)
# A refit after verification left a ramp over the budget aims this much below it (knots go
# as 1/sqrt(tolerance)), so one refit usually lands within it.
_BUDGET_MARGIN = 1.2


# --------------------------------------------------------------------------------------------
# Blender's ColorRamp math (RGB colour mode), vectorised
# --------------------------------------------------------------------------------------------

def _spline_weights(t, kind):
    """Blender's key_curve_position_weights (t = fac, 1 at the left stop, 0 at the right)."""
    t2 = t * t
    t3 = t2 * t
    if kind == "CARDINAL":
        fc = _CARDINAL_TENSION
        w0 = -fc * t3 + 2.0 * fc * t2 - fc * t
        w1 = (2.0 - fc) * t3 + (fc - 3.0) * t2 + 1.0
        w2 = (fc - 2.0) * t3 + (3.0 - 2.0 * fc) * t2 + fc * t
        w3 = fc * t3 - fc * t2
    else:  # B_SPLINE
        w0 = -t3 / 6.0 + 0.5 * t2 - 0.5 * t + 1.0 / 6.0
        w1 = 0.5 * t3 - t2 + 2.0 / 3.0
        w2 = -0.5 * t3 + 0.5 * t2 + 0.5 * t + 1.0 / 6.0
        w3 = t3 / 6.0
    return w0, w1, w2, w3


def _ramp_in_region(positions, rgba, interpolation, s, a):
    """Evaluate the ramp at ``s`` as if ``a`` (Blender's "first stop with pos > in") were given.

    ``a`` in 0..K selects the region [pos[a-1], pos[a]] with pos[-1] := 0 and pos[K] := 1 (the
    copies Blender makes of the end stops).  Forcing ``a`` gives one-sided limits at stops.
    """
    k = len(positions)
    s = np.asarray(s, dtype=np.float64)
    a = np.asarray(a, dtype=np.intp)
    if k == 1:
        return np.broadcast_to(rgba[0], s.shape + (4,)).copy()
    # Right stop (cbd1) and left stop (cbd2) of the region, with Blender's end copies.
    right_idx = np.minimum(a, k - 1)
    left_idx = np.maximum(a - 1, 0)
    right_pos = np.where(a == k, 1.0, positions[right_idx])
    left_pos = np.where(a == 0, 0.0, positions[left_idx])
    right_val = rgba[right_idx]
    left_val = rgba[left_idx]
    if interpolation == "CONSTANT":
        return left_val.copy()
    same = right_pos == left_pos
    denom = np.where(same, 1.0, left_pos - right_pos)
    fac = np.where(same, np.where(a != k, 0.0, 1.0), (s - right_pos) / denom)
    if interpolation in ("LINEAR", "EASE"):
        out_const = (a == k)  # after the last stop: constant (early-out in Blender)
        if interpolation == "EASE":
            fac2 = fac * fac
            fac = 3.0 * fac2 - 2.0 * fac2 * fac
        val = (1.0 - fac)[..., None] * right_val + fac[..., None] * left_val
        return np.where(out_const[..., None], left_val, val)
    # CARDINAL / B_SPLINE: cbd0 = right's right neighbour, cbd3 = left's left neighbour.
    idx0 = np.where(a >= k - 1, right_idx, np.minimum(a + 1, k - 1))
    idx3 = np.where(a < 2, left_idx, np.maximum(a - 2, 0))
    fac = np.clip(fac, 0.0, 1.0)
    w0, w1, w2, w3 = _spline_weights(fac, interpolation)
    val = (w3[..., None] * rgba[idx3] + w2[..., None] * left_val
           + w1[..., None] * right_val + w0[..., None] * rgba[idx0])
    return np.clip(val, 0.0, 1.0)


# --------------------------------------------------------------------------------------------
# Blender's HSV/HSL colour modes, vectorised
# --------------------------------------------------------------------------------------------
# In these modes Blender ignores the interpolation setting (``BKE_colorband_evaluate`` uses
# LINEAR unless the colour mode is RGB): between two stops hue, saturation and value
# (lightness) are blended linearly in ``fac`` and converted back to RGB; alpha is blended
# linearly.  Stop colours are converted in float32 like Blender does, so the hue-direction
# decisions (NEAR/FAR/CW/CCW) are Blender's own.

_F32 = np.float32


def _rgb_to_hsv32(rgb):
    """Blender's ``rgb_to_hsv`` in float32: ``(..., 3)`` -> (h, s, v)."""
    rgb = np.asarray(rgb, dtype=_F32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    swap_gb = g < b
    g, b = np.where(swap_gb, b, g), np.where(swap_gb, g, b)
    k = np.where(swap_gb, _F32(-1.0), _F32(0.0))
    swap_rg = r < g
    min_gb = np.where(swap_rg, np.minimum(r, b), b)  # after the swap g holds the old r
    r, g = np.where(swap_rg, g, r), np.where(swap_rg, r, g)
    k = np.where(swap_rg, _F32(-2.0 / 6.0) - k, k)
    chroma = r - min_gb
    h = np.abs(k + (g - b) / (_F32(6.0) * chroma + _F32(1e-20)))
    s = chroma / (r + _F32(1e-20))
    return np.stack([h, s, r], axis=-1).astype(_F32)


def _rgb_to_hsl32(rgb):
    """Blender's ``rgb_to_hsl`` in float32: ``(..., 3)`` -> (h, s, l) (l clamped to <= 1)."""
    rgb = np.asarray(rgb, dtype=_F32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    cmax = np.maximum(np.maximum(r, g), b)
    cmin = np.minimum(np.minimum(r, g), b)
    light = np.minimum(_F32(1.0), (cmax + cmin) / _F32(2.0))
    d = cmax - cmin
    grey = cmax == cmin
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(light > _F32(0.5), d / (_F32(2.0) - cmax - cmin), d / (cmax + cmin))
        h = np.where(cmax == r, (g - b) / d + np.where(g < b, _F32(6.0), _F32(0.0)),
                     np.where(cmax == g, (b - r) / d + _F32(2.0), (r - g) / d + _F32(4.0)))
    h = np.where(grey, _F32(0.0), h) / _F32(6.0)
    s = np.where(grey, _F32(0.0), s)
    return np.stack([h, s, light], axis=-1).astype(_F32)


def _hue_ends(h_right, h_left, hue_interpolation):
    """Blender's ``colorband_hue_interp`` direction choice, as unwrapped end hues.

    ``h_right`` is the hue of the stop on the right (Blender's cbd1, weight ``1 - fac``),
    ``h_left`` the left one (cbd2, weight ``fac``).  Returns float32 ``(H1, H2)`` such that the
    blended hue is ``(1 - fac)*H1 + fac*H2``, minus 1 where that is >= 1.
    """
    h1 = np.where(h_right < 1.0, h_right, h_right - _F32(1.0)).astype(_F32)
    h2 = np.where(h_left < 1.0, h_left, h_left - _F32(1.0)).astype(_F32)
    diff = h2 - h1
    if hue_interpolation == "NEAR":
        mode = np.where((h1 < h2) & (diff > 0.5), 1, np.where((h1 > h2) & (diff < -0.5), 2, 0))
    elif hue_interpolation == "FAR":
        mode = np.where(h1 == h2, 1, np.where((h1 < h2) & (diff < 0.5), 1,
                                              np.where((h1 > h2) & (diff > -0.5), 2, 0)))
    elif hue_interpolation == "CCW":
        mode = np.where(h1 > h2, 2, 0)
    else:  # CW
        mode = np.where(h1 < h2, 1, 0)
    return (np.where(mode == 1, h1 + _F32(1.0), h1).astype(_F32),
            np.where(mode == 2, h2 + _F32(1.0), h2).astype(_F32))


def _hsx_to_rgb(h, x1, x2, color_mode):
    """Blender's ``hsv_to_rgb`` / ``hsl_to_rgb`` in the dtype of the inputs."""
    one = h.dtype.type(1.0)
    six = h.dtype.type(6.0)
    n = np.stack([np.abs(h * six - 3.0) - one, 2.0 - np.abs(h * six - 2.0),
                  2.0 - np.abs(h * six - 4.0)], axis=-1)
    n = np.clip(n, 0.0, 1.0)
    if color_mode == "HSV":
        return ((n - one) * x1[..., None] + one) * x2[..., None]
    chroma = (one - np.abs(2.0 * x2 - one)) * x1
    return (n - 0.5) * chroma[..., None] + x2[..., None]


class _HueRamp:
    """A ColorRamp in HSV or HSL colour mode (sorted stops), evaluated like Blender."""

    def __init__(self, positions, rgba, color_mode, hue_interpolation):
        self.positions = np.asarray(positions, dtype=np.float64)
        self.rgba = np.asarray(rgba, dtype=np.float64)
        self.color_mode = color_mode
        convert = _rgb_to_hsv32 if color_mode == "HSV" else _rgb_to_hsl32
        self.hsx = convert(self.rgba[:, :3])
        k = self.positions.size
        # per region a = 1..k-1 (stops a-1 | a); index 0 unused
        right = np.arange(k)
        left = np.maximum(right - 1, 0)
        self.h_right, self.h_left = _hue_ends(self.hsx[right, 0], self.hsx[left, 0],
                                              hue_interpolation)

    def region(self, s, a, dtype=np.float64):
        """Value at ``s`` in region ``a`` (Blender's "first stop with pos > s"), one-sided at
        its ends; region 0 and K are the constant end stops."""
        k = self.positions.size
        s = np.asarray(s)
        a = np.broadcast_to(np.asarray(a, dtype=np.intp), s.shape)
        right = np.clip(a, 1, k - 1)
        left = right - 1
        pos = self.positions.astype(dtype)
        pos_r, pos_l = pos[right], pos[left]
        same = pos_r == pos_l
        # divisions by zero (tied stops) are masked; NaN/inf (degenerate HSL) is the caller's
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            fac = np.where(same, dtype(0.0), (s.astype(dtype) - pos_r) / (pos_l - pos_r))
            fac = fac.astype(dtype)
            mfac = dtype(1.0) - fac
            hsx = self.hsx.astype(dtype)
            h = mfac * self.h_right[right].astype(dtype) + fac * self.h_left[right].astype(dtype)
            h = np.where(h < 1.0, h, h - dtype(1.0))
            x1 = mfac * hsx[right, 1] + fac * hsx[left, 1]
            x2 = mfac * hsx[right, 2] + fac * hsx[left, 2]
            rgba = self.rgba.astype(dtype)
            alpha = mfac * rgba[right, 3] + fac * rgba[left, 3]
            out = np.concatenate([_hsx_to_rgb(h, x1, x2, self.color_mode), alpha[..., None]],
                                 axis=-1)
        end = np.where(a <= 0, 0, k - 1)
        return np.where(((a <= 0) | (a >= k))[..., None], rgba[end], out)

    def evaluate(self, s):
        """Blender's ``ColorRamp.evaluate`` in float32 (as Blender computes it)."""
        s32 = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0).astype(_F32)
        pos32 = self.positions.astype(_F32)
        if self.positions.size == 1:
            return np.broadcast_to(self.rgba[0], s32.shape + (4,)).copy()
        a = np.searchsorted(pos32, s32, side="right")
        out = self.region(s32, a, dtype=_F32).astype(np.float64)
        return np.where((s32 <= pos32[0])[..., None], self.rgba[0], out)

    def kinks(self, a):
        """Positions inside region ``a`` where the blend has a kink: the hue crosses a
        multiple of 1/6 (a corner of the hue hexagon) or, in HSL, the lightness crosses 1/2."""
        lo, hi = self.positions[a - 1], self.positions[a]
        h1 = float(self.h_right[a])
        h2 = float(self.h_left[a])
        facs = []
        if h1 != h2:
            j = np.arange(math.ceil(6.0 * min(h1, h2)), math.floor(6.0 * max(h1, h2)) + 1)
            facs.extend(((j / 6.0) - h1) / (h2 - h1))
        if self.color_mode == "HSL":
            l1, l2 = float(self.hsx[a, 2]), float(self.hsx[a - 1, 2])
            if (l1 - 0.5) * (l2 - 0.5) < 0.0:
                facs.append((0.5 - l1) / (l2 - l1))
        # fac = 1 at lo (left stop), 0 at hi.  A kink within 1e-6 of a stop (a hue on a hexagon
        # corner, up to float32) stays unmarked: the verification covers its tiny effect.
        cuts = [hi + f * (lo - hi) for f in facs if 1e-6 < f < 1.0 - 1e-6]
        return sorted(c for c in cuts if lo < c < hi)


def blender_ramp_evaluate(positions, rgba, interpolation, s, color_mode="RGB",
                          hue_interpolation="NEAR"):
    """Blender's ``ColorRamp.evaluate`` for sorted stops, vectorised over ``s``.

    Returns float64 ``(..., 4)``.  ``color_mode`` HSV/HSL follows Blender in ignoring
    ``interpolation`` and computes in float32 like Blender.  Used to sample non-linear ramps
    and in tests.
    """
    if color_mode != "RGB":
        return _HueRamp(positions, rgba, color_mode, hue_interpolation).evaluate(s)
    positions = np.asarray(positions, dtype=np.float64)
    rgba = np.asarray(rgba, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    a = np.searchsorted(positions, s, side="right")
    out = _ramp_in_region(positions, rgba, interpolation, s, a)
    if interpolation in ("LINEAR", "EASE", "CONSTANT") and len(positions) > 1:
        out = np.where((s <= positions[0])[..., None], rgba[0], out)
    return out


# Cubic coefficients (t^3, t^2, t, 1) of Blender's spline weights w0..w3.
def _spline_coefficients(kind):
    if kind == "CARDINAL":
        fc = _CARDINAL_TENSION
        return np.array([[-fc, 2 * fc, -fc, 0.0], [2 - fc, fc - 3, 0.0, 1.0],
                         [fc - 2, 3 - 2 * fc, fc, 0.0], [fc, -fc, 0.0, 0.0]])
    return np.array([[-1 / 6, 0.5, -0.5, 1 / 6], [0.5, -1.0, 0.0, 2 / 3],
                     [-0.5, 0.5, 0.5, 1 / 6], [1 / 6, 0.0, 0.0, 0.0]])


def _clamp_breaks(positions, rgba, interpolation, a):
    """fac values in (0, 1) where a channel of the (unclamped) spline crosses 0 or 1: the
    clamp makes kinks there, so they become knots instead of forcing a fine subdivision."""
    k = len(positions)
    right_idx = min(a, k - 1)
    left_idx = max(a - 1, 0)
    idx0 = right_idx if a >= k - 1 else min(a + 1, k - 1)
    idx3 = left_idx if a < 2 else max(a - 2, 0)
    vals = np.stack([rgba[idx0], rgba[right_idx], rgba[left_idx], rgba[idx3]])  # w0..w3
    coeffs = _spline_coefficients(interpolation).T @ vals  # (4 powers, 4 channels)
    breaks = []
    for ch in range(4):
        for level in (0.0, 1.0):
            c = coeffs[:, ch].copy()
            c[3] -= level
            if not np.any(c[:3]):
                continue
            for root in np.roots(np.trim_zeros(c, "f")):
                if abs(root.imag) < 1e-12 and 0.0 < root.real < 1.0:
                    breaks.append(float(root.real))
    return sorted(breaks)


# --------------------------------------------------------------------------------------------
# Piecewise-linear approximation of a curve (the sampler of every non-linear ramp)
# --------------------------------------------------------------------------------------------

_PROBE_INTERVALS = 32  # probe grid measuring f'' on a piece (second differences)
_CHECK = np.linspace(0.0, 1.0, 17)[1:-1]  # 15 interior check points per knot interval


def _count_for(bound, width, tolerance):
    """Uniform interval count per piece for ``tolerance`` (``h^2/8*max|f''| <= tol``)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        per_piece = np.max(np.sqrt(bound / (8.0 * tolerance)), axis=1) * width
    per_piece = np.where(np.isfinite(per_piece), per_piece, _MAX_SUBDIVISIONS)
    return np.clip(np.ceil(per_piece), 1, _MAX_SUBDIVISIONS).astype(np.int64)


def _budget_tolerance(bound, width, tolerance, intervals):
    """``tolerance`` with its smallest entries raised to one common floor, the lowest (to a
    few per cent) whose curvature counts total at most ``intervals``: bisection in log
    space on the probe's curvature, so no fit beyond the budget is ever evaluated."""
    def total(floor):
        return int(_count_for(bound, width, np.maximum(tolerance, floor)).sum())
    lo = float(np.min(tolerance))
    hi = max(lo, float(np.max(bound)) * float(np.max(width)) ** 2)
    while total(hi) > intervals and hi < 1e300:   # pieces already at one interval each
        hi *= 16.0
    for _ in range(40):
        if hi <= lo * 1.02:
            break
        mid = math.sqrt(lo * hi)
        if total(mid) > intervals:
            lo = mid
        else:
            hi = mid
    return np.maximum(tolerance, hi)


def fit_piecewise_linear(evaluate, breaks, tolerance, *, join_tolerance=0.0,
                         max_intervals=None):
    """Knots of a piecewise-linear approximation of a curve, within ``tolerance``.

    The curve is given piece by piece: ``breaks`` (non-decreasing, at least two distinct
    values) cut ``[breaks[0], breaks[-1]]`` into pieces, and ``evaluate(x, piece)`` returns
    the values ``(len(x), C)`` of piece number ``piece[i]`` (the interval
    ``[breaks[piece], breaks[piece + 1]]``) at ``x[i]``, smooth on the piece and one-sided at
    its ends.  So the curve may have a kink or a jump at any break; breaks are always knots,
    a jump is two knots at one position (left value, then right value), and where the two
    sides agree within ``join_tolerance`` one knot is kept.  Zero-length pieces are skipped.
    tolerance: max abs error, a scalar or one per channel ``(C,)``, each > 0.

    Every piece is subdivided uniformly, as finely as its measured curvature needs
    (``h^2/8*max|f''| <= tolerance``, ``f''`` from second differences on a 33-point probe,
    exact for cubics), then *verified*: the chords are compared with ``f`` at 15 interior
    points of every knot interval, and a piece that fails is subdivided twice as finely
    until it passes (at most 4096 intervals a piece).  Returns ``(x, v, error)``: knots,
    values ``(M, C)`` and the measured max abs error per channel ``(C,)``.
    ``max_intervals``: when the curvature counts would take more knot intervals than this,
    the smallest tolerances are first raised to the lowest common floor that takes fewer
    (so the work stays bounded whatever the tolerance); the returned error says what was
    reached (verification may still refine a piece past the budget).
    Raises ValueError for bad input, or when ``evaluate`` gives NaN/inf or the wrong shape.
    """
    breaks = np.asarray(breaks, dtype=np.float64)
    if breaks.ndim != 1 or breaks.size < 2:
        raise ValueError("breaks must be a 1-D array with at least two entries")
    _check_array("breaks", breaks)
    if np.any(np.diff(breaks) < 0.0):
        raise ValueError("breaks must be sorted (non-decreasing)")
    if not breaks[-1] > breaks[0]:
        raise ValueError("breaks must span a range of positive length")
    tolerance = np.asarray(tolerance, dtype=np.float64)
    if tolerance.ndim > 1 or not np.all(np.isfinite(tolerance)) or np.any(tolerance <= 0.0):
        raise ValueError(f"tolerance must be > 0 and finite (a scalar or one per channel), "
                         f"got {tolerance}")
    if not (math.isfinite(join_tolerance) and join_tolerance >= 0.0):
        raise ValueError(f"join_tolerance must be >= 0, got {join_tolerance}")

    def checked(x, piece):
        v = np.asarray(evaluate(x, piece), dtype=np.float64)
        if v.ndim != 2 or v.shape[0] != x.shape[0]:
            raise ValueError(f"evaluate must return shape (len(x), C), got {v.shape}")
        if tolerance.ndim == 1 and tolerance.size != v.shape[1]:
            raise ValueError(f"tolerance has {tolerance.size} entries for {v.shape[1]} "
                             f"channels")
        if not np.all(np.isfinite(v)):
            raise ValueError("the curve evaluates to NaN or inf")
        return v

    ids = np.nonzero(breaks[1:] > breaks[:-1])[0]
    p0, p1 = breaks[ids], breaks[ids + 1]
    width = p1 - p0

    # Curvature probe of every piece at once -> uniform interval count per piece.
    t = np.linspace(0.0, 1.0, _PROBE_INTERVALS + 1)
    v = checked((p0[:, None] + width[:, None] * t).ravel(),
                np.repeat(ids, t.size)).reshape(ids.size, t.size, -1)
    h = width / _PROBE_INTERVALS
    d2 = (v[:, :-2] - 2.0 * v[:, 1:-1] + v[:, 2:]) / (h * h)[:, None, None]
    ends = np.stack([2.0 * d2[:, 0] - d2[:, 1], 2.0 * d2[:, -1] - d2[:, -2]], axis=1)
    bound = np.max(np.abs(np.concatenate([d2, ends], axis=1)), axis=1)  # (P, C)
    # a chord cannot be verified below the rounding of the values it joins
    rounding = 64.0 * np.finfo(np.float64).eps * np.max(np.abs(v), axis=(0, 1))
    tolerance = np.maximum(np.broadcast_to(tolerance, (bound.shape[1],)), rounding)
    count = _count_for(bound, width, tolerance)
    if max_intervals is not None and int(count.sum()) > max_intervals:
        tolerance = _budget_tolerance(bound, width, tolerance, max_intervals)
        count = _count_for(bound, width, tolerance)

    # Verify all pending pieces together; double the count of those that fail.
    knots = [None] * ids.size
    values = [None] * ids.size
    worst = np.zeros(v.shape[2])
    pending = np.arange(ids.size)
    while pending.size:
        n = count[pending]
        starts = np.concatenate([[0], np.cumsum(n + 1)])
        local = np.arange(starts[-1]) - np.repeat(starts[:-1], n + 1)
        owner = np.repeat(np.arange(pending.size), n + 1)
        x = p0[pending][owner] + width[pending][owner] * (local / n[owner])
        x = np.where(local == n[owner], p1[pending][owner], x)  # exact piece ends
        vx = checked(x, ids[pending][owner])
        # chords of every knot interval against f at the check points
        first = np.delete(np.arange(x.size), starts[1:] - 1)  # left knot of each interval
        xc = (x[first, None] + (x[first + 1] - x[first])[:, None] * _CHECK).ravel()
        vc = checked(xc, np.repeat(ids[pending][owner[first]], _CHECK.size))
        vi = (vx[first, None, :] * (1.0 - _CHECK)[None, :, None]
              + vx[first + 1, None, :] * _CHECK[None, :, None]).reshape(vc.shape)
        dev = np.max(np.abs(vi - vc).reshape(first.size, _CHECK.size, -1), axis=1)
        per = np.maximum.reduceat(dev, np.concatenate([[0], np.cumsum(n)[:-1]]), axis=0)
        ok = np.all(per <= tolerance, axis=1) | (n >= _MAX_SUBDIVISIONS)
        for j in np.nonzero(ok)[0]:
            i = pending[j]
            knots[i] = x[starts[j]:starts[j + 1]]
            values[i] = vx[starts[j]:starts[j + 1]]
            worst = np.maximum(worst, per[j])
        count[pending[~ok]] = np.minimum(2 * n[~ok], _MAX_SUBDIVISIONS)
        pending = pending[~ok]

    # Assemble in order; one knot where neighbouring pieces meet continuously.
    out_x, out_v = [knots[0]], [values[0]]
    for x, vx in zip(knots[1:], values[1:]):
        if np.all(np.abs(out_v[-1][-1] - vx[0]) <= join_tolerance):
            x, vx = x[1:], vx[1:]
        out_x.append(x)
        out_v.append(vx)
    return np.concatenate(out_x), np.concatenate(out_v), worst


def alpha_tolerance(curve_tolerance, extinction, reference_length=1.0):
    """The alpha tolerance of a sampled ramp: ``curve_tolerance / max(1, extinction*L)``.

    An alpha error ``e`` is an extinction error ``extinction*e`` (1/unit), so along a ray of
    length ``d`` it changes the optical depth, and so the opacity, by at most
    ``extinction*d*e``.  With this rule that is at most ``curve_tolerance * d / L`` at any
    extinction (``L`` = ``reference_length``, Blender units, default 1): a ray segment, or a
    whole ray, up to ``L`` long is within the tolerance, like a colour channel.
    """
    return curve_tolerance / max(1.0, extinction * reference_length)


def _within_knot_budget(sample, tolerance, budget=MAX_KNOT_INTERVALS):
    """``sample(tolerance, max_intervals) -> (x, v, error per channel)`` (a fit that raises
    its tolerance up front when its curvature needs more than ``max_intervals``) with at
    most ``budget`` knot intervals (None: any number): while verification still left it
    over, refitted with every channel's tolerance raised to at least the error reached times
    ``_BUDGET_MARGIN * (intervals / budget)**2`` (knots go as ``1/sqrt(tolerance)``).
    Returns ``(x, v, errors, limited)``, ``limited`` when a measured error exceeds the
    tolerance asked for."""
    asked = np.asarray(tolerance, dtype=np.float64)
    tolerance = asked
    x, v, errors = sample(tolerance, budget)
    if budget is None:
        return x, v, errors, False
    for _ in range(64):
        intervals = x.size - 1
        if intervals <= budget:
            return x, v, errors, bool(np.any(errors > asked * (1.0 + 1e-9)))
        # the fit may have relaxed its tolerance itself: its errors say to where
        reached = max(float(np.min(tolerance)), float(np.max(errors)))
        floor = reached * _BUDGET_MARGIN * (intervals / budget) ** 2
        tolerance = np.maximum(tolerance, floor)
        x, v, errors = sample(tolerance, budget)
    raise ValueError(f"the ramp needs more than {budget} knot intervals at any tolerance "
                     f"(got {x.size - 1})")


def _sample_ramp(positions, rgba, interpolation, tolerance, max_intervals=None):
    """Knots of a piecewise-linear approximation of an EASE/CARDINAL/B_SPLINE ramp (RGB colour
    mode): ``(x, v, error per channel)``."""
    # piece j between [0, stops..., 1] is region j (Blender's "first stop with pos > s")
    breaks = [0.0, *positions, 1.0]
    region = list(range(len(breaks) - 1))
    if interpolation in ("CARDINAL", "B_SPLINE"):
        # The clamp to [0, 1] makes kinks where a channel of the unclamped spline crosses 0 or
        # 1: cut the region there (fac runs from 1 at the left stop to 0 at the right one).
        breaks, region = [0.0], []
        for a in range(len(positions) + 1):
            lo = 0.0 if a == 0 else positions[a - 1]
            hi = 1.0 if a == len(positions) else positions[a]
            cuts = [] if hi <= lo else sorted(
                lo + (1.0 - f) * (hi - lo)
                for f in _clamp_breaks(positions, rgba, interpolation, a))
            breaks += [*cuts, hi]
            region += [a] * (len(cuts) + 1)
    region = np.asarray(region)
    return fit_piecewise_linear(
        lambda s, piece: _ramp_in_region(positions, rgba, interpolation, s, region[piece]),
        breaks, tolerance, max_intervals=max_intervals)


def _sample_hue_ramp(hue_ramp, tolerance, max_intervals=None):
    """Knots of a piecewise-linear approximation of an HSV/HSL ramp: stops are breaks, and so
    are the kinks inside each stop interval (hue hexagon corners, HSL lightness 1/2).
    Negative colour (HSL blends of stops brighter than 1) is clamped to 0."""
    positions = hue_ramp.positions
    breaks, region = [0.0], []
    for a in range(positions.size + 1):
        hi = 1.0 if a == positions.size else positions[a]
        cuts = hue_ramp.kinks(a) if 0 < a < positions.size else []
        breaks += [*cuts, hi]
        region += [a] * (len(cuts) + 1)
    region = np.asarray(region)

    def f(s, piece):
        v = hue_ramp.region(s, region[piece])
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{hue_ramp.color_mode} blending of these stops gives NaN or inf "
                             f"(in Blender too: HSL of a stop colour whose largest and "
                             f"smallest channel add up to 2)")
        v[:, :3] = np.maximum(v[:, :3], 0.0)
        return v

    # pieces meet at stops up to the float32 HSV/HSL round trip of the stop colour
    return fit_piecewise_linear(f, breaks, tolerance, join_tolerance=_HUE_ROUND_TRIP,
                                max_intervals=max_intervals)


def _check_array(name, arr):
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")


class TransferFunction:
    """A piecewise-linear RGBA transfer function of the scalar s in [0, 1].

    Build it with :meth:`from_ramp` (ColorRamp stops) or :meth:`from_knots` (already
    piecewise linear); the constructor itself does not validate.
    Instances are immutable (arrays are read-only), hashable and compare by :meth:`digest`.

    Attributes: ``knots`` (M,), ``knot_rgba`` (M, 4), ``knot_tau`` (M,), ``extinction``,
    ``colour_model``, ``interpolation``, ``color_mode``/``hue_interpolation`` (Blender's
    ColorRamp colour mode), ``stop_positions``/``stop_rgba`` (the source stops),
    ``sampling_error`` (max abs deviation from Blender's curve, ramp units, any channel),
    ``alpha_error`` (that of alpha), ``knot_limited`` (the knot budget relaxed the
    tolerances: module docstring, *Knot budget*).
    """

    __slots__ = ("knots", "knot_rgba", "knot_tau", "extinction", "colour_model",
                 "interpolation", "color_mode", "hue_interpolation", "stop_positions",
                 "stop_rgba", "sampling_error", "alpha_error", "knot_limited", "_hold_until",
                 "_digest")

    def __init__(self, knots, knot_rgba, *, extinction=1.0, colour_model="tau_c",
                 interpolation="LINEAR", color_mode="RGB", hue_interpolation="NEAR",
                 stop_positions=None, stop_rgba=None, sampling_error=0.0, alpha_error=0.0,
                 knot_limited=False, hold_until=-1.0):
        # Internal constructor: inputs are already validated.
        self.knots = np.asarray(knots, dtype=np.float64)
        self.knot_rgba = np.asarray(knot_rgba, dtype=np.float64)
        self.extinction = float(extinction)
        self.colour_model = colour_model
        self.knot_tau = self.extinction * self.knot_rgba[:, 3]
        self.interpolation = interpolation
        self.color_mode = color_mode
        self.hue_interpolation = hue_interpolation
        self.stop_positions = None if stop_positions is None else np.asarray(stop_positions)
        self.stop_rgba = None if stop_rgba is None else np.asarray(stop_rgba)
        self.sampling_error = float(sampling_error)
        self.alpha_error = float(alpha_error)
        self.knot_limited = bool(knot_limited)
        self._hold_until = float(hold_until)
        self._digest = None
        for arr in (self.knots, self.knot_rgba, self.knot_tau, self.stop_positions,
                    self.stop_rgba):
            if arr is not None:
                arr.setflags(write=False)

    # ---------------------------------------------------------------- construction
    @staticmethod
    def _validate_common(extinction, colour_model):
        if colour_model not in COLOUR_MODELS:
            raise ValueError(f"unknown colour model {colour_model!r}; expected one of "
                             f"{COLOUR_MODELS}")
        try:
            extinction = float(extinction)
        except (TypeError, ValueError):
            raise ValueError(f"extinction must be a number, got {extinction!r}") from None
        if not math.isfinite(extinction):
            raise ValueError("extinction is NaN or inf")
        if extinction < 0.0:
            raise ValueError(f"extinction must be >= 0, got {extinction}")
        return extinction

    @staticmethod
    def _validate_rgba(rgba, count, what):
        rgba = np.asarray(rgba, dtype=np.float64)
        if rgba.ndim != 2 or rgba.shape != (count, 4):
            raise ValueError(f"{what} rgba must have shape ({count}, 4), got {rgba.shape}")
        _check_array(f"{what} rgba", rgba)
        if np.any(rgba[:, 3] < 0.0):
            raise ValueError(f"{what} alpha must be >= 0 (negative alpha found)")
        if np.any(rgba[:, :3] < 0.0):
            raise ValueError(f"{what} colour must be >= 0 (negative colour found)")
        return rgba

    @classmethod
    def from_ramp(cls, positions, rgba, interpolation="LINEAR", extinction=1.0,
                  colour_model="tau_c", *, curve_tolerance=None, color_mode="RGB",
                  hue_interpolation="NEAR", reference_length=1.0,
                  max_intervals=MAX_KNOT_INTERVALS):
        """Transfer function from ColorRamp stops.

        positions: stop positions in [0, 1], non-decreasing (ties allowed: a jump, kept in the
        given order, like ``ColorRamp.elements``).  rgba: ``(K, 4)`` per stop, colour
        scene-linear >= 0, alpha >= 0.  interpolation: LINEAR, CONSTANT (exact) or EASE,
        CARDINAL, B_SPLINE (sampled).  color_mode: RGB, or HSV/HSL (Blender then blends hue,
        saturation and value/lightness linearly whatever ``interpolation`` says; sampled) with
        ``hue_interpolation`` NEAR, FAR, CW or CCW.

        Sampled ramps are within ``curve_tolerance`` of Blender's curve in every colour channel
        (default 2e-4 for RGB, 1e-3 for HSV/HSL, ramp units) and within
        :func:`alpha_tolerance` ``= curve_tolerance / max(1, extinction * reference_length)``
        in alpha, so the opacity error along a ray up to ``reference_length`` (Blender units)
        long is within ``curve_tolerance`` at any extinction, unless that needs more than
        :data:`MAX_KNOT_INTERVALS` knot intervals: then the tolerances are relaxed until it
        fits and ``knot_limited``, ``sampling_error`` and ``alpha_error`` say what was
        reached (module docstring, *Knot budget*); ``max_intervals`` None lifts the budget.
        Raises ValueError naming the problem for bad input.
        """
        extinction = cls._validate_common(extinction, colour_model)
        if not isinstance(interpolation, str) or interpolation.upper() not in INTERPOLATIONS:
            raise ValueError(f"unknown interpolation {interpolation!r}; expected one of "
                             f"{INTERPOLATIONS}")
        interpolation = interpolation.upper()
        if not isinstance(color_mode, str) or color_mode.upper() not in COLOR_MODES:
            raise ValueError(f"unknown color mode {color_mode!r}; expected one of "
                             f"{COLOR_MODES}")
        color_mode = color_mode.upper()
        if (not isinstance(hue_interpolation, str)
                or hue_interpolation.upper() not in HUE_INTERPOLATIONS):
            raise ValueError(f"unknown hue interpolation {hue_interpolation!r}; expected one "
                             f"of {HUE_INTERPOLATIONS}")
        hue_interpolation = hue_interpolation.upper()
        positions = np.asarray(positions, dtype=np.float64)
        if positions.ndim != 1:
            raise ValueError(f"positions must be one-dimensional, got shape {positions.shape}")
        if positions.size < 1:
            raise ValueError("a ramp needs at least one stop (got none)")
        _check_array("positions", positions)
        if np.any(positions < 0.0) or np.any(positions > 1.0):
            raise ValueError("positions must lie in [0, 1]")
        if np.any(np.diff(positions) < 0.0):
            raise ValueError("positions must be sorted (non-decreasing; equal positions are a "
                             "jump)")
        rgba = cls._validate_rgba(rgba, positions.size, "stop")
        if curve_tolerance is None:
            curve_tolerance = (_DEFAULT_CURVE_TOLERANCE if color_mode == "RGB"
                               else _DEFAULT_HUE_TOLERANCE)
        try:
            curve_tolerance = float(curve_tolerance)
            reference_length = float(reference_length)
        except (TypeError, ValueError):
            raise ValueError("curve_tolerance and reference_length must be numbers") from None
        if not (math.isfinite(curve_tolerance) and curve_tolerance > 0.0):
            raise ValueError(f"curve_tolerance must be > 0, got {curve_tolerance}")
        if not (math.isfinite(reference_length) and reference_length > 0.0):
            raise ValueError(f"reference_length must be > 0, got {reference_length}")
        tolerance = np.array([curve_tolerance] * 3
                             + [alpha_tolerance(curve_tolerance, extinction, reference_length)])

        k = positions.size
        hold = -1.0
        err = alpha_err = 0.0
        limited = False
        if color_mode != "RGB":
            interpolation = "LINEAR"  # what Blender uses in these colour modes
        if k == 1:
            x = np.array([0.0, 1.0])
            v = np.stack([rgba[0], rgba[0]])
        elif color_mode != "RGB":
            hue_ramp = _HueRamp(positions, rgba, color_mode, hue_interpolation)
            x, v, errs, limited = _within_knot_budget(
                lambda t, m: _sample_hue_ramp(hue_ramp, t, m), tolerance, max_intervals)
            err, alpha_err = float(np.max(errs)), float(errs[3])
            hold = positions[0]
        elif interpolation == "LINEAR":
            x = np.concatenate([[0.0], positions, [1.0]])
            v = np.concatenate([rgba[:1], rgba, rgba[-1:]])
            hold = positions[0]
        elif interpolation == "CONSTANT":
            # value of stop i on [pos_i, pos_{i+1}); stop 0 before pos_0 as well.
            x = np.concatenate([[0.0], np.repeat(positions[1:], 2), [1.0]])
            v = np.repeat(rgba, 2, axis=0)
            hold = positions[0]
        else:
            x, v, errs, limited = _within_knot_budget(
                lambda t, m: _sample_ramp(positions, rgba, interpolation, t, m), tolerance,
                max_intervals)
            err, alpha_err = float(np.max(errs)), float(errs[3])
            if interpolation == "EASE":
                hold = positions[0]
        x, v = _drop_redundant_knots(x, v)
        return cls(x, v, extinction=extinction, colour_model=colour_model,
                   interpolation=interpolation, color_mode=color_mode,
                   hue_interpolation=hue_interpolation, stop_positions=positions.copy(),
                   stop_rgba=rgba.copy(), sampling_error=err, alpha_error=alpha_err,
                   knot_limited=limited, hold_until=hold)

    @classmethod
    def from_knots(cls, knots, knot_rgba, extinction=1.0, colour_model="tau_c"):
        """Transfer function from an explicit piecewise-linear description.

        knots: non-decreasing positions with knots[0] == 0 and knots[-1] == 1 (duplicates are
        jumps); knot_rgba: ``(M, 4)``.  Point evaluation is right-continuous at jumps.
        """
        extinction = cls._validate_common(extinction, colour_model)
        knots = np.asarray(knots, dtype=np.float64)
        if knots.ndim != 1 or knots.size < 2:
            raise ValueError("knots must be a 1-D array with at least two entries (0 and 1)")
        _check_array("knots", knots)
        if knots[0] != 0.0 or knots[-1] != 1.0:
            raise ValueError("knots must start at 0.0 and end at 1.0")
        if np.any(np.diff(knots) < 0.0):
            raise ValueError("knots must be sorted (non-decreasing)")
        rgba = cls._validate_rgba(knot_rgba, knots.size, "knot")
        x, v = _drop_redundant_knots(knots, rgba)
        return cls(x, v, extinction=extinction, colour_model=colour_model,
                   interpolation="KNOTS")

    def with_extinction(self, extinction):
        """The same ramp with another extinction scale (the same knots: a sampled ramp keeps
        the alpha tolerance of the extinction it was built with)."""
        extinction = self._validate_common(extinction, self.colour_model)
        return self._replace(extinction=extinction)

    def with_colour_model(self, colour_model):
        """The same ramp read with the other colour model."""
        self._validate_common(self.extinction, colour_model)
        return self._replace(colour_model=colour_model)

    def _replace(self, **kw):
        args = dict(extinction=self.extinction, colour_model=self.colour_model,
                    interpolation=self.interpolation, color_mode=self.color_mode,
                    hue_interpolation=self.hue_interpolation, stop_positions=self.stop_positions,
                    stop_rgba=self.stop_rgba, sampling_error=self.sampling_error,
                    alpha_error=self.alpha_error, knot_limited=self.knot_limited,
                    hold_until=self._hold_until)
        args.update(kw)
        return TransferFunction(self.knots, self.knot_rgba, **args)

    @property
    def optical_depth_error(self):
        """The most the sampled alpha changes the optical depth along a ray, per Blender
        unit travelled (``extinction * alpha_error``)."""
        return self.extinction * self.alpha_error

    # ---------------------------------------------------------------- evaluation
    def _interp(self, s, values):
        """Right-continuous piecewise-linear interpolation of knot ``values`` at ``s``."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
        x = self.knots
        j = np.clip(np.searchsorted(x, s, side="right") - 1, 0, x.size - 2)
        x0, x1 = x[j], x[j + 1]
        width = x1 - x0
        f = np.where(width > 0.0, (s - x0) / np.where(width > 0.0, width, 1.0), 1.0)
        v0, v1 = values[j], values[j + 1]
        if values.ndim > 1:
            f = f[..., None]
        out = v0 + (v1 - v0) * f
        if self._hold_until >= 0.0:
            hold = s <= self._hold_until
            if values.ndim > 1:
                hold = hold[..., None]
            out = np.where(hold, values[0], out)
        return out

    def classify(self, s):
        """Ramp RGBA at ``s`` (``(..., 4)`` float64): colour c(s) and alpha(s).

        For the associated model the RGB is the ramp's associated colour density (not scaled by
        extinction).  This is the piecewise-linear TF the tables integrate.
        """
        return self._interp(s, self.knot_rgba)

    def extinction_at(self, s):
        """tau(s) = extinction * alpha(s) in 1/unit, same shape as ``s``."""
        return self._interp(s, self.knot_tau)

    def colour_at(self, s):
        """Ramp RGB at ``s`` (``(..., 3)``)."""
        return self._interp(s, self.knot_rgba[:, :3])

    def emission_at(self, s):
        """Emission density ``(..., 3)``: tau(s)*c(s) (tau_c) or extinction*rgb(s) (associated)."""
        rgba = self.classify(s)
        if self.colour_model == "tau_c":
            return (self.extinction * rgba[..., 3])[..., None] * rgba[..., :3]
        return self.extinction * rgba[..., :3]

    def evaluate_ramp(self, s):
        """Blender's exact ColorRamp evaluation of the source stops (no sampling error)."""
        if self.stop_positions is None:
            return self.classify(s)
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
        return blender_ramp_evaluate(self.stop_positions, self.stop_rgba, self.interpolation, s,
                                     self.color_mode, self.hue_interpolation)

    # ---------------------------------------------------------------- identity
    def digest(self):
        """Stable hex SHA-256 of what the tables depend on (knots, values, extinction, model,
        and which side of a jump the point value takes: equal digests are equal tables)."""
        if self._digest is None:
            h = hashlib.sha256()
            h.update(b"piv-transfer-function-v2\0")
            h.update(self.colour_model.encode("ascii") + b"\0")
            h.update(np.float64(self.extinction).astype("<f8").tobytes())
            h.update(np.float64(self._hold_until).astype("<f8").tobytes())
            h.update(np.ascontiguousarray(self.knots, dtype="<f8").tobytes())
            h.update(np.ascontiguousarray(self.knot_rgba, dtype="<f8").tobytes())
            self._digest = h.hexdigest()
        return self._digest

    def __eq__(self, other):
        if not isinstance(other, TransferFunction):
            return NotImplemented
        return self.digest() == other.digest()

    def __hash__(self):
        return hash(self.digest())

    def __repr__(self):
        return (f"TransferFunction({self.interpolation}, {self.knots.size} knots, "
                f"extinction={self.extinction:g}, colour_model={self.colour_model!r})")

    def changed_range(self, other):
        """Smallest closed scalar range outside which ``self`` and ``other`` are identical.

        Returns ``(lo, hi)`` or ``None`` when the two integrate identically.  Use it to call
        :func:`core.preintegration.update_table` after an edit.  Conservative: compares the
        knot sequences from both ends, so the range covers every knot interval that differs.
        """
        if (self.extinction != other.extinction or self.colour_model != other.colour_model
                or self._hold_until != other._hold_until):
            return (0.0, 1.0)
        xa, va = self.knots, self.knot_rgba
        xb, vb = other.knots, other.knot_rgba
        if xa.size == xb.size and np.array_equal(xa, xb) and np.array_equal(va, vb):
            return None
        m = min(xa.size, xb.size)
        # common prefix of identical knots
        same_a = (xa[:m] == xb[:m]) & np.all(va[:m] == vb[:m], axis=1)
        p = int(np.argmin(same_a)) if not np.all(same_a) else m
        # common suffix
        same_b = (xa[::-1][:m] == xb[::-1][:m]) & np.all(va[::-1][:m] == vb[::-1][:m], axis=1)
        q = int(np.argmin(same_b)) if not np.all(same_b) else m
        # knots 0..p-1 equal -> functions equal on [0, x[p-1]]; likewise from the end.
        lo = xa[p - 1] if p >= 1 else 0.0
        hi = xa[xa.size - q] if q >= 1 else 1.0
        if lo > hi:  # prefix and suffix overlap (only knot counts differ): be safe
            lo, hi = min(lo, hi), max(lo, hi)
        return (float(lo), float(hi))

    # ---------------------------------------------------------------- helpers for integrators
    @property
    def is_zero(self):
        """True when the TF has no extinction and no emission anywhere."""
        if self.extinction == 0.0:
            return True
        if self.colour_model == "tau_c":
            return not np.any(self.knot_tau > 0.0)
        return not np.any(self.knot_tau > 0.0) and not np.any(self.knot_rgba[:, :3] > 0.0)


def _drop_redundant_knots(x, v):
    """Remove repeated identical knots and the middle ones of 3+ knots at one position (their
    value is a single point, which no integral sees); keeps 0 and 1."""
    keep = np.ones(x.size, dtype=bool)
    # identical consecutive knots (same position and value)
    dup = (x[1:] == x[:-1]) & np.all(v[1:] == v[:-1], axis=1)
    keep[1:][dup] = False
    x, v = x[keep], v[keep]
    # Three or more knots at one position: keep the first and the last only.
    if x.size > 2:
        mid_same = (x[1:-1] == x[:-2]) & (x[1:-1] == x[2:])
        keep = np.ones(x.size, dtype=bool)
        keep[1:-1][mid_same] = False
        x, v = x[keep], v[keep]
    return x, v

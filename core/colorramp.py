# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's ColorRamp, evaluated and reduced to knots (bpy-free).

What :class:`core.transfer.TransferFunction` is built from: Blender's ColorRamp math
(interpolations, HSV/HSL blending) reimplemented in numpy, and the one sampler
(:func:`fit_piecewise_linear`) that turns a curved ramp into the knots of a piecewise-linear
function within a stated tolerance and the knot budget (the fit itself, for any curve given
piece by piece, is :mod:`core.piecewise_fit`). :func:`ramp_knots` is the whole
conversion of validated stops; the TransferFunction validates them and carries the result
(its module docstring: the knot layout).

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
Every curved ramp goes through :func:`core.piecewise_fit.fit_piecewise_linear`: stops (and spline clamp kinks,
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

import math

import numpy as np

from .piecewise_fit import fit_piecewise_linear

__all__ = ["INTERPOLATIONS", "COLOR_MODES", "HUE_INTERPOLATIONS", "MAX_KNOT_INTERVALS",
           "DEFAULT_CURVE_TOLERANCE", "DEFAULT_HUE_TOLERANCE", "blender_ramp_evaluate",
           "alpha_tolerance", "ramp_knots"]

INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")
COLOR_MODES = ("RGB", "HSV", "HSL")  # Blender's ColorRamp.color_mode
HUE_INTERPOLATIONS = ("NEAR", "FAR", "CW", "CCW")  # Blender's ColorRamp.hue_interpolation

_CARDINAL_TENSION = 0.71  # Blender's KEY_CARDINAL fc
DEFAULT_CURVE_TOLERANCE = 2e-4  # RGB colour channels, ramp units
DEFAULT_HUE_TOLERANCE = 1e-3  # HSV/HSL colour channels
_HUE_ROUND_TRIP = 1e-6  # a stop colour through Blender's float32 RGB -> HSV/HSL -> RGB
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


def ramp_knots(positions, rgba, interpolation, color_mode, hue_interpolation, tolerance,
               max_intervals=MAX_KNOT_INTERVALS):
    """The knots of validated ColorRamp stops: ``(x, v, sampling_error, alpha_error,
    knot_limited, hold_until)``.

    ``interpolation`` is the one the ramp evaluates with (LINEAR in HSV/HSL), ``tolerance``
    one per RGBA channel. LINEAR and CONSTANT ramps are exact (knots at the stops, CONSTANT
    steps as jumps); the others are sampled within ``tolerance`` and the knot budget
    ``max_intervals`` (module docstring). ``hold_until`` is the stop position up to which
    Blender's early-out gives the first stop (-1: none).
    """
    hold = -1.0
    err = alpha_err = 0.0
    limited = False
    if positions.size == 1:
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
    return x, v, err, alpha_err, limited, hold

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
of the end stops at 0 and 1).  Every stop interval is subdivided uniformly with a count chosen
from the second-derivative bound ``h^2/8 * max|f''|`` and then *verified* on a dense check grid
(refined until it holds): the max abs deviation from Blender's curve is at most
``curve_tolerance`` (default 2e-4, in ramp units, i.e. 2e-4 of alpha or of a colour channel;
the extinction error is ``extinction * that``).  The measured value is kept in
``tf.sampling_error``.  For comparison, Blender's renderers evaluate ramps through ~256-entry
linearly interpolated lookup tables (an EASE step over a stop interval of width w is then
off by ~0.75*(w*256)^-2: 1e-3 at w = 0.1).  Knot counts: ~60 per full 0->1 EASE step.
HSV/HSL ramps are out of scope here: the bpy-side converter samples ``ColorRamp.evaluate``
and calls :meth:`TransferFunction.from_knots`.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

__all__ = ["TransferFunction", "INTERPOLATIONS", "COLOUR_MODELS", "blender_ramp_evaluate"]

INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")
COLOUR_MODELS = ("tau_c", "associated")

_CARDINAL_TENSION = 0.71  # Blender's KEY_CARDINAL fc
_DEFAULT_CURVE_TOLERANCE = 2e-4
_MAX_SUBDIVISIONS = 4096  # per stop interval; far above what any tolerance >= 1e-7 needs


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


def blender_ramp_evaluate(positions, rgba, interpolation, s):
    """Blender's ``ColorRamp.evaluate`` (RGB mode) for sorted stops, vectorised over ``s``.

    Returns float64 ``(..., 4)``.  Used to sample non-linear interpolations and in tests.
    """
    positions = np.asarray(positions, dtype=np.float64)
    rgba = np.asarray(rgba, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    a = np.searchsorted(positions, s, side="right")
    out = _ramp_in_region(positions, rgba, interpolation, s, a)
    if interpolation in ("LINEAR", "EASE", "CONSTANT") and len(positions) > 1:
        out = np.where((s <= positions[0])[..., None], rgba[0], out)
    return out


def _second_derivative_bound(positions, rgba, interpolation, a):
    """Upper bound of |d^2 f / d fac^2| over region ``a`` (before the clamp), max over channels."""
    k = len(positions)
    right_idx = min(a, k - 1)
    left_idx = max(a - 1, 0)
    if interpolation == "EASE":
        return 6.0 * float(np.max(np.abs(rgba[left_idx] - rgba[right_idx])))
    idx0 = right_idx if a >= k - 1 else min(a + 1, k - 1)
    idx3 = left_idx if a < 2 else max(a - 2, 0)
    vals = np.stack([rgba[idx0], rgba[right_idx], rgba[left_idx], rgba[idx3]])  # w0..w3
    if interpolation == "CARDINAL":
        fc = _CARDINAL_TENSION
        # second derivatives of w0..w3 at t = 0 and t = 1 (they are linear in t)
        d0 = np.array([4 * fc, 2 * (fc - 3), 2 * (3 - 2 * fc), -2 * fc])
        d1 = np.array([-2 * fc, 6 * (2 - fc) + 2 * (fc - 3), 6 * (fc - 2) + 2 * (3 - 2 * fc),
                       4 * fc])
    else:
        d0 = np.array([1.0, -2.0, 1.0, 0.0])
        d1 = np.array([0.0, 1.0, -2.0, 1.0])
    return float(max(np.max(np.abs(d0 @ vals)), np.max(np.abs(d1 @ vals))))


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


def _sample_ramp(positions, rgba, interpolation, tolerance):
    """Knots of a piecewise-linear approximation of a non-linear ramp; returns (xs, vs, error)
    as per-region lists (region a = Blender's "first stop with pos > s")."""
    k = len(positions)
    xs, vs = [], []
    worst = 0.0
    for a in range(k + 1):
        lo = 0.0 if a == 0 else positions[a - 1]
        hi = 1.0 if a == k else positions[a]
        if hi <= lo:
            continue
        if interpolation == "EASE" and (a == 0 or a == k):  # constant (Blender's early-out)
            pieces = [(lo, hi, 1)]
        else:
            bound = _second_derivative_bound(positions, rgba, interpolation, a)
            per_unit = math.sqrt(bound / (8.0 * tolerance)) if bound > 0 else 0.0
            # fac runs from 1 at lo to 0 at hi; cut the region at clamp kinks
            cuts = [0.0, 1.0]
            if interpolation in ("CARDINAL", "B_SPLINE"):
                cuts = [0.0] + [1.0 - f for f in _clamp_breaks(positions, rgba,
                                                              interpolation, a)][::-1] + [1.0]
                cuts = sorted(cuts)
            pieces = []
            for u0, u1 in zip(cuts[:-1], cuts[1:]):
                if u1 <= u0:
                    continue
                n = max(1, math.ceil(per_unit * (u1 - u0)))
                pieces.append((lo + u0 * (hi - lo), lo + u1 * (hi - lo), n))
        while True:
            x = np.unique(np.concatenate([np.linspace(p0, p1, n + 1) for p0, p1, n in pieces]))
            v = _ramp_in_region(positions, rgba, interpolation, x, np.full(x.shape, a))
            # Verify on 15 interior points per sub-interval.
            f = np.linspace(0.0, 1.0, 17)[1:-1]
            xc = (x[:-1, None] + (x[1:] - x[:-1])[:, None] * f[None, :]).ravel()
            vc = _ramp_in_region(positions, rgba, interpolation, xc, np.full(xc.shape, a))
            vi = (v[:-1, None, :] * (1.0 - f)[None, :, None]
                  + v[1:, None, :] * f[None, :, None]).reshape(-1, 4)
            err = float(np.max(np.abs(vi - vc))) if len(xc) else 0.0
            if err <= tolerance or x.size > _MAX_SUBDIVISIONS:
                break
            pieces = [(p0, p1, 2 * n) for p0, p1, n in pieces]
        worst = max(worst, err)
        xs.append(x)
        vs.append(v)
    return xs, vs, worst


def _merge_regions(xs, vs):
    """Concatenate region samples; drop the duplicate knot at a shared end when values agree."""
    out_x, out_v = [xs[0]], [vs[0]]
    for x, v in zip(xs[1:], vs[1:]):
        if np.array_equal(out_v[-1][-1], v[0]) and out_x[-1][-1] == x[0]:
            x, v = x[1:], v[1:]
        out_x.append(x)
        out_v.append(v)
    return np.concatenate(out_x), np.concatenate(out_v)


def _check_array(name, arr):
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")


class TransferFunction:
    """A piecewise-linear RGBA transfer function of the scalar s in [0, 1].

    Build it with :meth:`from_ramp` (ColorRamp stops) or :meth:`from_knots` (already
    piecewise linear, e.g. a sampled HSV ramp); the constructor itself does not validate.
    Instances are immutable (arrays are read-only), hashable and compare by :meth:`digest`.

    Attributes: ``knots`` (M,), ``knot_rgba`` (M, 4), ``knot_tau`` (M,), ``extinction``,
    ``colour_model``, ``interpolation``, ``stop_positions``/``stop_rgba`` (the source stops),
    ``sampling_error`` (max abs deviation from Blender's curve, ramp units).
    """

    __slots__ = ("knots", "knot_rgba", "knot_tau", "extinction", "colour_model",
                 "interpolation", "stop_positions", "stop_rgba", "sampling_error",
                 "_hold_until", "_digest")

    def __init__(self, knots, knot_rgba, *, extinction=1.0, colour_model="tau_c",
                 interpolation="LINEAR", stop_positions=None, stop_rgba=None,
                 sampling_error=0.0, hold_until=-1.0):
        # Internal constructor: inputs are already validated.
        self.knots = np.asarray(knots, dtype=np.float64)
        self.knot_rgba = np.asarray(knot_rgba, dtype=np.float64)
        self.extinction = float(extinction)
        self.colour_model = colour_model
        self.knot_tau = self.extinction * self.knot_rgba[:, 3]
        self.interpolation = interpolation
        self.stop_positions = None if stop_positions is None else np.asarray(stop_positions)
        self.stop_rgba = None if stop_rgba is None else np.asarray(stop_rgba)
        self.sampling_error = float(sampling_error)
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
                  colour_model="tau_c", *, curve_tolerance=_DEFAULT_CURVE_TOLERANCE):
        """Transfer function from ColorRamp stops.

        positions: stop positions in [0, 1], non-decreasing (ties allowed: a jump, kept in the
        given order, like ``ColorRamp.elements``).  rgba: ``(K, 4)`` per stop, colour
        scene-linear >= 0, alpha >= 0.  interpolation: LINEAR, CONSTANT (exact) or EASE,
        CARDINAL, B_SPLINE (sampled, max abs error <= ``curve_tolerance``).
        Raises ValueError naming the problem for bad input.
        """
        extinction = cls._validate_common(extinction, colour_model)
        if not isinstance(interpolation, str) or interpolation.upper() not in INTERPOLATIONS:
            raise ValueError(f"unknown interpolation {interpolation!r}; expected one of "
                             f"{INTERPOLATIONS}")
        interpolation = interpolation.upper()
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
        if not (math.isfinite(curve_tolerance) and curve_tolerance > 0.0):
            raise ValueError(f"curve_tolerance must be > 0, got {curve_tolerance}")

        k = positions.size
        hold = -1.0
        err = 0.0
        if k == 1:
            x = np.array([0.0, 1.0])
            v = np.stack([rgba[0], rgba[0]])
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
            xs, vs, err = _sample_ramp(positions, rgba, interpolation, curve_tolerance)
            x, v = _merge_regions(xs, vs)
            if interpolation == "EASE":
                hold = positions[0]
        x, v = _drop_redundant_knots(x, v)
        return cls(x, v, extinction=extinction, colour_model=colour_model,
                   interpolation=interpolation, stop_positions=positions.copy(),
                   stop_rgba=rgba.copy(), sampling_error=err, hold_until=hold)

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
        """The same ramp with another extinction scale."""
        extinction = self._validate_common(extinction, self.colour_model)
        return self._replace(extinction=extinction)

    def with_colour_model(self, colour_model):
        """The same ramp read with the other colour model."""
        self._validate_common(self.extinction, colour_model)
        return self._replace(colour_model=colour_model)

    def _replace(self, **kw):
        args = dict(extinction=self.extinction, colour_model=self.colour_model,
                    interpolation=self.interpolation, stop_positions=self.stop_positions,
                    stop_rgba=self.stop_rgba, sampling_error=self.sampling_error,
                    hold_until=self._hold_until)
        args.update(kw)
        return TransferFunction(self.knots, self.knot_rgba, **args)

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
        return blender_ramp_evaluate(self.stop_positions, self.stop_rgba, self.interpolation, s)

    # ---------------------------------------------------------------- identity
    def digest(self):
        """Stable hex SHA-256 of what the tables depend on (knots, values, extinction, model)."""
        if self._digest is None:
            h = hashlib.sha256()
            h.update(b"piv-transfer-function-v1\0")
            h.update(self.colour_model.encode("ascii") + b"\0")
            h.update(np.float64(self.extinction).astype("<f8").tobytes())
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
        if self.extinction != other.extinction or self.colour_model != other.colour_model:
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

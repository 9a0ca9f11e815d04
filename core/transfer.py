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

Ramp to knots
-------------
How ColorRamp stops become knots (Blender's interpolations and HSV/HSL blending, the sampler
of curved ramps, its tolerances and the knot budget behind ``sampling_error``,
``alpha_error`` and ``knot_limited``) is :mod:`core.colorramp`.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from .colorramp import (COLOR_MODES, DEFAULT_CURVE_TOLERANCE, DEFAULT_HUE_TOLERANCE,
                        HUE_INTERPOLATIONS, INTERPOLATIONS, MAX_KNOT_INTERVALS, alpha_tolerance,
                        blender_ramp_evaluate, ramp_knots)

__all__ = ["TransferFunction", "COLOUR_MODELS"]

COLOUR_MODELS = ("tau_c", "associated")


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
            curve_tolerance = (DEFAULT_CURVE_TOLERANCE if color_mode == "RGB"
                               else DEFAULT_HUE_TOLERANCE)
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

        if color_mode != "RGB":
            interpolation = "LINEAR"  # what Blender uses in these colour modes
        x, v, err, alpha_err, limited, hold = ramp_knots(
            positions, rgba, interpolation, color_mode, hue_interpolation, tolerance,
            max_intervals)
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

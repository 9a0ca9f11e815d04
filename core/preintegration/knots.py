# SPDX-License-Identifier: GPL-3.0-or-later
"""Knot arrays of a transfer function in the form the integrators want (float64)."""

from __future__ import annotations

import numpy as np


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

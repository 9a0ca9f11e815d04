# SPDX-License-Identifier: GPL-3.0-or-later
"""Stand-in transfer functions and transforms shared by the bpy-free core tests."""

import numpy as np


class ConstantTF:
    """tau and colour independent of s (a homogeneous medium whatever the field)."""

    def __init__(self, tau, colour):
        self.tau = float(tau)
        self.colour = np.asarray(colour, dtype=np.float64)

    def extinction_at(self, s):
        return np.full(np.shape(s), self.tau)

    def emission_at(self, s):
        return np.broadcast_to(self.tau * self.colour, np.shape(s) + (3,)).copy()


class RampTF:
    """Piecewise-linear ramp, ``tau = extinction * alpha``, emission ``tau * c`` (tau_c)."""

    def __init__(self, positions, rgba, extinction=1.0):
        self.positions = np.asarray(positions, dtype=np.float64)
        self.rgba = np.asarray(rgba, dtype=np.float64)
        self.extinction = extinction

    def _channel(self, s, c):
        return np.interp(s, self.positions, self.rgba[:, c])

    def extinction_at(self, s):
        return self.extinction * self._channel(np.asarray(s, dtype=np.float64), 3)

    def emission_at(self, s):
        s = np.asarray(s, dtype=np.float64)
        rgb = np.stack([self._channel(s, c) for c in range(3)], axis=-1)
        return self.extinction_at(s)[..., None] * rgb


SOFT_RAMP = ([0.0, 0.3, 0.7, 1.0],
             [[0, 0, 0, 0], [0.2, 0.4, 1, 0.1], [1, 0.5, 0.1, 0.3], [1, 1, 1, 0.5]])


def rotation(axis, angle_deg):
    """4x4 rotation about ``axis`` by ``angle_deg`` (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis /= np.linalg.norm(axis)
    a = np.radians(angle_deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)
    return m

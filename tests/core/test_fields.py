# SPDX-License-Identifier: GPL-3.0-or-later
"""Procedural fields and the random high-frequency ramp (bpy-free)."""

import numpy as np
import pytest

from preintegrated_volumes.core import fields
from preintegrated_volumes.core.volume import VolumeGrid


@pytest.mark.parametrize(
    "make",
    [
        lambda: fields.spherical_harmonic(16),
        lambda: fields.spherical_harmonic((12, 16, 10), l=3, m=1),
        lambda: fields.sphere_distance(16, 0.4),
        lambda: fields.homogeneous((4, 5, 6), 0.25),
        lambda: fields.demo_field(24),
    ],
)
def test_fields_are_float32_in_unit_range(make):
    s = make()
    assert s.dtype == np.float32 and s.ndim == 3
    assert np.all(np.isfinite(s)) and s.min() >= 0.0 and s.max() <= 1.0


def test_shapes():
    assert fields.spherical_harmonic().shape == (16, 16, 16)
    assert fields.spherical_harmonic((12, 16, 10)).shape == (12, 16, 10)
    assert fields.homogeneous((4, 5, 6)).shape == (4, 5, 6)
    with pytest.raises(ValueError):
        fields.homogeneous(4, 1.5)
    with pytest.raises(ValueError):
        fields.homogeneous((4, 5), 0.5)


def test_associated_legendre_closed_forms():
    x = np.linspace(-1, 1, 41)
    sq = np.sqrt(1 - x * x)
    np.testing.assert_allclose(fields.associated_legendre(0, 0, x), 1.0)
    np.testing.assert_allclose(fields.associated_legendre(1, 1, x), -sq, atol=1e-12)
    np.testing.assert_allclose(fields.associated_legendre(2, 1, x), -3 * x * sq, atol=1e-12)
    np.testing.assert_allclose(fields.associated_legendre(3, 2, x), 15 * x * (1 - x * x), atol=1e-12)
    np.testing.assert_allclose(fields.associated_legendre(4, 3, x), -105 * x * sq**3, atol=1e-10)
    np.testing.assert_allclose(fields.associated_legendre(4, 0, x), (35 * x**4 - 30 * x**2 + 3) / 8, atol=1e-12)


def test_spherical_harmonic_symmetry_and_envelope():
    s = fields.spherical_harmonic(16, l=4, m=3).astype(np.float64)
    # cos(3 phi) flips sign under (x, y) -> (-x, -y); P_4^3 is odd in cos(theta)
    np.testing.assert_allclose(s[::-1, ::-1, :], 1 - s, atol=1e-6)
    np.testing.assert_allclose(s[:, :, ::-1], 1 - s, atol=1e-6)
    # outside the inscribed sphere the envelope is 0: s = 0.5 in the corners
    assert s[0, 0, 0] == pytest.approx(0.5) and s[-1, -1, -1] == pytest.approx(0.5)
    # it spans most of [0, 1] and varies fast between voxels (the Fig. 10 regime)
    assert s.min() < 0.1 and s.max() > 0.9
    assert np.abs(np.diff(s, axis=0)).max() > 0.2


def test_sphere_distance_isovalue_radius_relation():
    n, radius = 32, 0.4
    s = fields.sphere_distance(n, radius)
    vol = VolumeGrid(s, voxel_size=2.0 / n)  # box [-1, 1]^3: world = normalised units
    r = np.linspace(0.05, 0.95, 2001)
    along = vol.sample(np.stack([r, 0.3 * r, -0.2 * r], axis=-1) / np.sqrt(1 + 0.09 + 0.04))
    for iso in (0.25, 0.5, 0.75):
        r_iso = r[np.argmin(np.abs(along - iso))]
        assert r_iso == pytest.approx(2 * radius * (1 - iso), abs=1.0 / n)


def test_homogeneous_is_constant():
    s = fields.homogeneous(5, 0.3)
    assert np.all(s == np.float32(0.3))


def test_demo_field_deterministic_and_shaped():
    a = fields.demo_field(32, seed=7)
    b = fields.demo_field(32, seed=7)
    c = fields.demo_field(32, seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # zero at the box faces (no visible box), a dense core, a real spread of values
    for face in (a[0], a[-1], a[:, 0], a[:, -1], a[:, :, 0], a[:, :, -1]):
        assert face.max() == 0.0
    assert a.max() > 0.9
    nonzero = (a > 0).mean()
    assert 0.1 < nonzero < 0.7
    assert a[a > 0].std() > 0.15


def test_random_ramp_properties():
    pos, rgba = fields.random_high_frequency_ramp(seed=0, stops=24)
    assert pos.shape == (24,) and rgba.shape == (24, 4)
    assert pos[0] == 0.0 and pos[-1] == 1.0
    gaps = np.diff(pos)
    assert np.all(gaps > (1.0 / 23) / 3 - 1e-12)
    assert rgba.min() >= 0.0 and rgba.max() <= 1.0
    # alpha alternates low/high at every stop: the highest frequency a ramp can have
    high = rgba[:, 3] >= 0.6
    low = rgba[:, 3] <= 0.15
    assert np.all(high | low) and np.all(high[1:] != high[:-1])
    again = fields.random_high_frequency_ramp(seed=0, stops=24)
    assert np.array_equal(pos, again[0]) and np.array_equal(rgba, again[1])
    other = fields.random_high_frequency_ramp(seed=1, stops=24)
    assert not np.array_equal(rgba, other[1])
    with pytest.raises(ValueError):
        fields.random_high_frequency_ramp(stops=33)

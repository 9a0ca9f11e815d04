# SPDX-License-Identifier: GPL-3.0-or-later
"""core.blackbody with numpy and colour-science alone (docs/design.md §2, Blackbody
colours). Blender's own node is checked in tests/blender/test_blackbody_cycles.py."""

import time

import numpy as np
import pytest

from preintegrated_volumes.core.blackbody import (
    _tables, blackbody_ramp, blackbody_rgb, blackbody_xyz, planck_relative)



def test_shapes_follow_the_input():
    assert blackbody_rgb(3000).shape == (3,)
    assert blackbody_rgb([1000, 2000]).shape == (2, 3)
    grid = np.linspace(800, 12000, 24).reshape(2, 3, 4)
    rgb = blackbody_rgb(grid)
    assert rgb.shape == (2, 3, 4, 3) and rgb.dtype == np.float64
    # Vectorised equals one at a time.
    assert np.allclose(rgb[1, 2, 3], blackbody_rgb(grid[1, 2, 3]), rtol=1e-12, atol=0)


@pytest.mark.parametrize("bad", [0.0, -5.0, np.nan, np.inf, -np.inf])
def test_non_finite_or_non_positive_temperatures_are_refused_by_value(bad):
    with pytest.raises(ValueError, match=str(bad)):
        blackbody_rgb([1500.0, bad])
    with pytest.raises(ValueError):
        blackbody_ramp(bad, 3000.0, 8)


def test_luminance_is_one():
    t = np.geomspace(100, 1e5, 200)
    assert np.allclose(blackbody_xyz(t)[..., 1], 1.0, rtol=0, atol=1e-12)
    # Rec.709 luminance of the RGB is the XYZ Y: no adaptation or scaling in between.
    luminance = np.linalg.inv(_tables()[2])[:, 1]   # ≈ (0.2126, 0.7152, 0.0722)
    assert np.allclose(luminance, (0.2126, 0.7152, 0.0722), atol=1e-4)
    assert np.allclose(blackbody_rgb(t) @ luminance, 1.0, rtol=0, atol=1e-12)


def test_spectrum_is_colour_sciences_planck_law_up_to_scale():
    import colour
    wavelengths = _tables()[0]
    t = np.array([300.0, 800.0, 6500.0, 40000.0])
    ratio = colour.colorimetry.planck_law(wavelengths, t).T / planck_relative(wavelengths, t)
    assert np.allclose(ratio / ratio[:, :1], 1.0, rtol=1e-12, atol=0)


def test_low_temperatures_do_not_underflow():
    """colour's planck_law is 0 everywhere below ~25 K; the scaled spectrum is not, and
    the colour tends to the red end of the locus (the 830 nm limit)."""
    rgb = blackbody_rgb([1.0, 20.0, 300.0])
    assert np.all(np.isfinite(rgb))
    assert np.allclose(rgb[0], rgb[1], atol=1e-4)


def test_red_over_blue_falls_with_temperature():
    t = np.linspace(2000, 40000, 400)   # blue is positive (in gamut) from ~1900 K
    rgb = blackbody_rgb(t)
    assert np.all(rgb[:, 2] > 0)
    ratio = rgb[:, 0] / rgb[:, 2]
    assert np.all(np.diff(ratio) < 0)
    red_green = blackbody_rgb(np.linspace(1000, 40000, 400))   # green > 0 from ~960 K
    assert np.all(red_green[:, 1] > 0)
    assert np.all(np.diff(red_green[:, 0] / red_green[:, 1]) < 0)


def test_near_6500_k_is_close_to_d65_white():
    """D65 (the Rec.709 white) lies 0.003 Δuv above the Planckian locus, so 6504 K is not
    exactly (1, 1, 1): measured (1.043, 0.984, 1.036), within 5 % per channel."""
    rgb = blackbody_rgb(6504.0)
    assert np.allclose(rgb, 1.0, atol=0.05)
    # Its chromaticity is the locus point for 6504 K, about (0.3135, 0.3237).
    xyz = blackbody_xyz(6504.0)
    xy = xyz[:2] / xyz.sum()
    assert np.allclose(xy, (0.3135, 0.3237), atol=5e-4)


def test_out_of_gamut_channels_go_negative_unless_clipped():
    assert blackbody_rgb(800.0)[1] < 0 and blackbody_rgb(800.0)[2] < 0
    clipped = blackbody_rgb([800.0, 3000.0], clip_negative=True)
    assert np.all(clipped >= 0)
    assert np.allclose(clipped[1], blackbody_rgb(3000.0), rtol=1e-12, atol=0)


def test_ramp_positions_and_colours():
    positions, rgb = blackbody_ramp(1000.0, 3000.0, 5)
    assert np.array_equal(positions, [0.0, 0.25, 0.5, 0.75, 1.0])
    assert np.allclose(rgb, blackbody_rgb([1000.0, 1500.0, 2000.0, 2500.0, 3000.0]),
                       rtol=1e-12, atol=0)
    for args in [(3000.0, 1000.0, 5), (1000.0, 1000.0, 5), (1000.0, 3000.0, 1),
                 (1000.0, 3000.0, 2.5)]:
        with pytest.raises(ValueError):
            blackbody_ramp(*args)


def test_a_1024_entry_ramp_is_fast():
    blackbody_ramp(800.0, 12000.0, 8)   # colour-science imported, tables built
    start = time.perf_counter()
    blackbody_ramp(800.0, 12000.0, 1024)
    assert time.perf_counter() - start < 0.1


def test_blackbody_colours_in_another_working_space_are_the_same_light():
    """Rec.2020 and ACEScg blackbody colours are the Rec.709 ones converted by the spaces'
    own matrices (no chromatic adaptation: the same XYZ, so the same luminance), to 1e-9."""
    import numpy as np
    from preintegrated_volumes.core.blackbody import (blackbody_rgb, blackbody_xyz,
                                                      xyz_to_rgb_matrix)
    kelvin = np.array([1200.0, 2500.0, 6500.0, 11000.0])
    rec709 = blackbody_rgb(kelvin)
    back_to_xyz = rec709 @ np.linalg.inv(xyz_to_rgb_matrix("Linear Rec.709"))
    np.testing.assert_allclose(back_to_xyz, blackbody_xyz(kelvin), atol=1e-9)
    for space in ("Linear Rec.2020", "ACEScg"):
        other = blackbody_rgb(kelvin, working_space=space)
        np.testing.assert_allclose(other, blackbody_xyz(kelvin) @ xyz_to_rgb_matrix(space),
                                   atol=1e-12)
        assert not np.allclose(other, rec709, atol=1e-3)
    import pytest
    with pytest.raises(ValueError, match="working space"):
        blackbody_rgb(2000.0, working_space="sRGB")

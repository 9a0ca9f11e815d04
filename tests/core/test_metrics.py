# SPDX-License-Identifier: GPL-3.0-or-later
"""Error metrics (bpy-free; colour-science for CIEDE2000)."""

import warnings

import numpy as np
import pytest

from preintegrated_volumes.core.metrics import ciede2000, ciede2000_stats, composite_rgb, linear_srgb_to_lab, max_abs, rmse


def _img(rgba, shape=(4, 5)):
    return np.broadcast_to(np.asarray(rgba, dtype=np.float32), shape + (len(rgba),)).copy()


def test_rmse_linear_rgb_and_background():
    a = _img([0.5, 0.5, 0.5, 0.5])  # half-transparent grey, premultiplied
    b = _img([0.0, 0.0, 0.0, 0.0])  # empty
    assert rmse(a, a) == 0.0
    assert rmse(a, b) == pytest.approx(0.5)  # premultiplied RGB, alpha ignored
    # over white both read as white
    assert rmse(a, b, background=(1, 1, 1)) == pytest.approx(0.0, abs=1e-7)
    # one channel off by 0.3: RMSE over 3 channels = 0.3 / sqrt(3)
    c = a.copy()
    c[..., 1] += 0.3
    assert rmse(a, c) == pytest.approx(0.3 / np.sqrt(3), rel=1e-5)
    # RGB inputs work too
    assert rmse(a[..., :3], c[..., :3]) == pytest.approx(0.3 / np.sqrt(3), rel=1e-5)


def test_max_abs_channels():
    a = _img([0.1, 0.2, 0.3, 0.4])
    b = a.copy()
    b[1, 2, 3] += 0.25
    b[0, 0, 0] -= 0.05
    assert max_abs(a, b) == pytest.approx(0.25)
    assert max_abs(a, b, channels="rgb") == pytest.approx(0.05)
    assert max_abs(a, b, channels="alpha") == pytest.approx(0.25)
    with pytest.raises(ValueError):
        max_abs(a, b, channels="xyz")
    with pytest.raises(ValueError):
        max_abs(a, b[:2])


def test_composite_rgb():
    a = _img([0.2, 0.1, 0.0, 0.5])
    np.testing.assert_allclose(composite_rgb(a, (0.4, 0.4, 0.4))[0, 0], [0.4, 0.3, 0.2], atol=1e-7)
    np.testing.assert_allclose(composite_rgb(a)[0, 0], [0.2, 0.1, 0.0], atol=1e-7)


def test_ciede2000_identity_and_black_white():
    a = _img([0.3, 0.6, 0.1, 1.0])
    assert ciede2000_stats(a, a) == (0.0, 0.0)
    black = _img([0.0, 0.0, 0.0, 1.0])
    white = _img([1.0, 1.0, 1.0, 1.0])
    mean, p95 = ciede2000_stats(black, white)
    assert mean == pytest.approx(100.0, abs=1e-3) and p95 == pytest.approx(100.0, abs=1e-3)


def test_ciede2000_pipeline_matches_colour_science():
    import colour

    rng = np.random.default_rng(0)
    a = rng.random((6, 7, 4)).astype(np.float32)
    a[..., :3] *= a[..., 3:]  # premultiplied
    b = np.clip(a + rng.normal(scale=0.03, size=a.shape), 0, 1).astype(np.float32)
    b[..., :3] = np.minimum(b[..., :3], b[..., 3:])
    bg = np.array([0.2, 0.3, 0.4])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        srgb = colour.RGB_COLOURSPACES["sRGB"]
        d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]

        def lab(img):
            rgb = np.clip(img[..., :3] + (1 - img[..., 3:]) * bg, 0, 1)
            return colour.XYZ_to_Lab(colour.RGB_to_XYZ(rgb, srgb, apply_cctf_decoding=False), d65)

        expected = colour.delta_E(lab(a), lab(b), method="CIE 2000")
    np.testing.assert_allclose(ciede2000(a, b, background=bg), expected, rtol=1e-5, atol=1e-5)
    mean, p95 = ciede2000_stats(a, b, background=bg)
    assert mean == pytest.approx(expected.mean(), rel=1e-5)
    assert p95 == pytest.approx(np.percentile(expected, 95), rel=1e-5)
    assert 0 < mean < p95


def test_ciede2000_clips_and_uses_background():
    empty = _img([0.0, 0.0, 0.0, 0.0])
    grey = _img([0.18, 0.18, 0.18, 1.0])
    assert ciede2000_stats(empty, grey, background=(0.18, 0.18, 0.18))[0] == pytest.approx(0.0, abs=1e-4)
    hot = _img([4.0, 4.0, 4.0, 1.0])  # HDR over-range clips to white
    white = _img([1.0, 1.0, 1.0, 1.0])
    assert ciede2000_stats(hot, white)[0] == pytest.approx(0.0, abs=1e-4)
    # linear (not display-encoded) sRGB: 18% grey is L* ~ 49.5
    assert linear_srgb_to_lab([0.18, 0.18, 0.18])[0] == pytest.approx(49.5, abs=0.1)


def _disc(size, centre, radius, alpha=0.8):
    rows, cols = np.indices((size, size))
    inside = (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 <= radius ** 2
    image = np.zeros((size, size, 4))
    image[inside] = (0.5 * alpha, 0.4 * alpha, 0.3 * alpha, alpha)
    return image


def test_like_figures_of_identical_and_shifted_discs():
    from preintegrated_volumes.core.metrics import like_figures, coverage_overlap
    disc = _disc(64, (30, 30), 10)
    same = like_figures(disc, disc)
    assert same["overlap"] == 1.0 and same["centroid_px"] == 0.0
    assert same["opacity_ratio"] == 1.0 and same["relative_rmse"] == 0.0
    shifted = like_figures(_disc(64, (30, 33), 10), disc)
    assert abs(shifted["centroid_px"] - 3.0) < 1e-9          # a pure 3 px translation
    assert 0.6 < shifted["overlap"] < 0.9
    fainter = like_figures(_disc(64, (30, 30), 10, alpha=0.4), disc)
    assert abs(fainter["opacity_ratio"] - 0.5) < 1e-9
    assert coverage_overlap(np.zeros((4, 4, 4)), np.zeros((4, 4, 4))) == 1.0

# SPDX-License-Identifier: GPL-3.0-or-later
"""Blackbody emission colours (docs/design.md §2, *Blackbody colours*).

Planck's law → CIE 1931 2° XYZ → scaled to luminance Y = 1 → linear Rec.709 RGB with no
chromatic adaptation (a blackbody is a light source, not a reflectance under a white), the
convention of Blender's Blackbody node, whose fitted table has Rec.709 luminance 1. The
spectrum is integrated over the colour matching functions' own sampling, 360–830 nm at
1 nm, by direct evaluation (no temperature table, so no interpolation error): a 1024-entry
ramp takes a few milliseconds once colour-science is imported.

The result is unclamped: the locus leaves the Rec.709 gamut below about 1900 K (blue goes
negative, and green below about 960 K). Blender's node clamps negative channels to 0;
``clip_negative=True`` does the same.

The colours are Rec.709 primaries, which is Blender's scene-linear space with its default
OCIO config. For another working space (ACEScg, Rec.2020) the XYZ would be converted to
that space's primaries instead (Blender's node applies its ``rec709_to_rgb`` matrix, from
the OCIO config, after its Rec.709 fit).
"""

import functools

import numpy as np

#: Second radiation constant c2 = h c / k (m·K), ITS-90, as colour-science's planck_law.
C2 = 1.4388e-2
WORKING_SPACE = "ITU-R BT.709"
CMFS_NAME = "CIE 1931 2 Degree Standard Observer"
# Blender's file working spaces (``bpy.data.colorspace.working_space``) -> colour-science
WORKING_SPACES = {"Linear Rec.709": "ITU-R BT.709", "Linear Rec.2020": "ITU-R BT.2020",
                  "ACEScg": "ACEScg"}


@functools.cache
def _tables():
    """(wavelengths in m, CMF samples (n, 3), XYZ→Rec.709 matrix (3, 3)), once per session.

    colour-science is imported here, not at module import: it costs about 0.4 s."""
    import warnings
    with warnings.catch_warnings():   # colour warns that SciPy/Matplotlib are missing
        warnings.simplefilter("ignore")
        import colour
    cmfs = colour.MSDS_CMFS[CMFS_NAME]
    wavelengths = np.asarray(cmfs.wavelengths, dtype=np.float64) * 1e-9
    # The matrix through colour's own conversion, without chromatic adaptation: row i of
    # XYZ_to_RGB(identity) is the image of the i-th XYZ basis vector, so rgb = xyz @ it.
    matrix = colour.XYZ_to_RGB(np.eye(3), WORKING_SPACE, illuminant=None,
                               chromatic_adaptation_transform=None)
    return wavelengths, np.asarray(cmfs.values, dtype=np.float64), np.asarray(matrix)


@functools.cache
def xyz_to_rgb_matrix(working_space="Linear Rec.709"):
    """XYZ -> linear RGB of one of Blender's working spaces (WORKING_SPACES), no chromatic
    adaptation (a blackbody is a light source): rgb = xyz @ this."""
    if working_space not in WORKING_SPACES:
        raise ValueError(f"unknown working space {working_space!r}; expected one of "
                         f"{sorted(WORKING_SPACES)}")
    _tables()                          # imports colour-science quietly
    import colour
    return np.asarray(colour.XYZ_to_RGB(np.eye(3), WORKING_SPACES[working_space],
                                        illuminant=None, chromatic_adaptation_transform=None))


def planck_relative(wavelengths, kelvin):
    """Planck's spectral radiance ``λ⁻⁵ / (exp(c2/λT) − 1)`` for every temperature (rows)
    and wavelength (columns), each row scaled by its own positive factor so that nothing
    underflows at low temperatures (colour's ``planck_law`` is 0 at every wavelength below
    about 25 K). Proportional, row by row, to ``colour.colorimetry.planck_law``."""
    lam = np.asarray(wavelengths, dtype=np.float64)[None, :]
    t = np.asarray(kelvin, dtype=np.float64).reshape(-1, 1)
    x = C2 / (lam * t)
    x_min = C2 / (lam.max() * t)   # the longest wavelength's exponent, the smallest
    # λ⁻⁵ e^{x_min} / (e^x − 1) = λ⁻⁵ e^{x_min − x} / (1 − e^{−x}), exponents ≤ 0
    return (lam / lam.max()) ** -5 * np.exp(x_min - x) / -np.expm1(-x)


def _check(kelvin):
    t = np.asarray(kelvin, dtype=np.float64)
    bad = ~np.isfinite(t) | (t <= 0)
    if np.any(bad):
        raise ValueError(f"blackbody temperature must be finite and > 0 K, got "
                         f"{t[bad].ravel()[0]!r}")
    return t


def blackbody_xyz(kelvin):
    """CIE 1931 XYZ of a blackbody at ``kelvin`` (scalar or array), with Y = 1:
    float64 (..., 3)."""
    t = _check(kelvin)
    wavelengths, cmfs, _matrix = _tables()
    xyz = planck_relative(wavelengths, t) @ cmfs
    xyz /= xyz[:, 1:2]
    return xyz.reshape(t.shape + (3,))


def blackbody_rgb(kelvin, clip_negative=False, working_space="Linear Rec.709"):
    """Linear RGB of a blackbody at ``kelvin`` (scalar or array), luminance 1, in one of
    Blender's working spaces (default Rec.709, Blender's own): float64 (..., 3). ValueError
    names the first non-finite or non-positive temperature. ``clip_negative`` clamps
    out-of-gamut channels to 0, as Blender's Blackbody node."""
    matrix = _tables()[2] if working_space == "Linear Rec.709" else xyz_to_rgb_matrix(
        working_space)
    rgb = blackbody_xyz(kelvin) @ matrix
    return np.maximum(rgb, 0.0) if clip_negative else rgb


def blackbody_ramp(t_min, t_max, n=256, clip_negative=False):
    """A ColorRamp-style table: ``(positions, rgb)`` with ``n`` positions evenly spread
    over [0, 1] and the colour of the temperature ``t_min + position·(t_max − t_min)`` at
    each (float64 (n,) and (n, 3)). ``t_min < t_max``, both finite and > 0; ``n ≥ 2``."""
    _check([t_min, t_max])
    if not t_min < t_max:
        raise ValueError(f"blackbody ramp needs t_min < t_max, got {t_min!r}, {t_max!r}")
    if int(n) != n or n < 2:
        raise ValueError(f"blackbody ramp needs an integer n >= 2, got {n!r}")
    positions = np.linspace(0.0, 1.0, int(n))
    kelvin = t_min + positions * (t_max - t_min)
    return positions, blackbody_rgb(kelvin, clip_negative=clip_negative)

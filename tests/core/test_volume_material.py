# SPDX-License-Identifier: GPL-3.0-or-later
"""core/volume_material.py: Cycles' volume closures in numbers (kernel/svm/closure.h) and
what the extension draws of them."""

import numpy as np
import pytest

from preintegrated_volumes.core.volume_material import (VolumeShader, extension_look,
                                                        principled_coefficients)


def test_quick_smoke_material_is_extinction_five_albedo_half():
    """Quick Smoke's Principled Volume (Density 5, Color 0.5, black Absorption Color):
    σ_s = 2.5, σ_t = (0.5 + 0.5 · 1) · 5 = 5 per unit density, exactly."""
    shader = VolumeShader.principled(density=5.0)
    assert shader.scattering == pytest.approx((2.5,) * 3)
    assert shader.extinction == pytest.approx((5.0,) * 3)
    look = extension_look(shader)
    assert look.extinction == pytest.approx(5.0) and look.albedo == pytest.approx((0.5,) * 3)
    assert look.notes == ()


def test_principled_absorption_colour_uses_its_square_root():
    """σ_t = (C + max(1 − C, 0) max(1 − √A, 0)) d: Absorption Color 0.25 absorbs half of
    what black does; a coloured one makes the extinction per channel, drawn with the mean
    and noted."""
    scattering, extinction = principled_coefficients((0.2, 0.2, 0.2), 2.0, (0.25,) * 3)
    assert extinction == pytest.approx(((0.2 + 0.8 * 0.5) * 2.0,) * 3)
    assert scattering == pytest.approx((0.4,) * 3)
    tinted = VolumeShader.principled(colour=(0.5, 0.5, 0.5), density=1.0,
                                     absorption_colour=(1.0, 0.0, 0.0))
    assert tinted.extinction == pytest.approx((0.5, 1.0, 1.0))
    look = extension_look(tinted)
    assert look.extinction == pytest.approx(2.5 / 3)
    assert look.albedo == pytest.approx((0.6, 0.6, 0.6))   # σ_s kept: 0.5 / (2.5 / 3)
    assert any("per channel" in note for note in look.notes)


def test_scatter_absorption_and_their_sum():
    """Volume Scatter: σ_s = σ_t = Color × Density (albedo 1); Volume Absorption: σ_t =
    (1 − Color) × Density; Add Shader adds them (the extension's own matching material)."""
    scatter = VolumeShader.scatter((0.5, 0.5, 0.5), 4.0, 0.3)
    absorb = VolumeShader.absorber((0.5, 0.5, 0.5), 4.0)
    assert extension_look(scatter).albedo == pytest.approx((1.0,) * 3)
    assert absorb.extinction == pytest.approx((2.0,) * 3) and absorb.scattering == (0.0,) * 3
    assert extension_look(absorb).albedo is None
    both = scatter.plus(absorb)
    look = extension_look(both)
    assert look.extinction == pytest.approx(4.0) and look.albedo == pytest.approx((0.5,) * 3)
    assert look.anisotropy == pytest.approx(0.3)    # only one scatters: its phase
    other = VolumeShader.scatter((0.5, 0.5, 0.5), 4.0, -0.3)
    assert extension_look(scatter.plus(other)).anisotropy == pytest.approx(0.0)
    assert any("phase function" in n for n in scatter.plus(other).notes)


def test_out_of_range_inputs_are_clipped_and_noted():
    shader = VolumeShader.scatter((2.0, 2.0, 2.0), 1.0, 0.99)
    look = extension_look(shader)
    assert look.anisotropy == pytest.approx(0.95)
    assert any("Anisotropy" in n for n in look.notes)
    glowing = VolumeShader.principled(colour=(3.0, 3.0, 3.0))   # C > 1: σ_t = C d
    assert extension_look(glowing).albedo == pytest.approx((1.0,) * 3)
    with pytest.raises(ValueError, match="finite"):
        VolumeShader.principled(density=float("nan"))
    with pytest.raises(ValueError):
        VolumeShader.principled(colour=(0.5, float("inf"), 0.5))


def test_blackbody_and_emission_are_kept():
    fire = VolumeShader.principled(density=5.0, blackbody_intensity=2.0,
                                   blackbody_tint=(1.0, 0.5, 0.25), temperature=1500.0,
                                   emission_strength=3.0, emission_colour=(1.0, 0.0, 0.0))
    assert fire.blackbody and fire.blackbody_intensity == 2.0
    assert fire.blackbody_tint == (1.0, 0.5, 0.25) and fire.temperature == 1500.0
    assert fire.emits and fire.emission == pytest.approx((3.0, 0.0, 0.0))
    assert np.allclose(VolumeShader.emitter((0.5, 1.0, 1.0), 2.0).emission, (1.0, 2.0, 2.0))

# SPDX-License-Identifier: GPL-3.0-or-later
"""Values set from Python that no volume can be drawn with (RNA float properties take NaN;
inf they clamp to the float32 limit): the render fails naming the object and the setting,
exactly as missing data does (the preference still renders without the volume), and the
panel says why."""

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

NAN, INF = float("nan"), float("inf")


def _smoke():
    obj = rh.add_volume(np.linspace(0.0, 1.0, 216, dtype=np.float32).reshape(6, 6, 6),
                        ramp=rh.linear_ramp(), extinction=2.0)
    obj.name = "Smoke Sim"
    bpy.context.view_layer.objects.active = obj
    rh.place_camera((0.0, 0.0, 5.0), ortho_scale=3.0)
    return obj


def _isosurface(piv):
    piv.mode = "MIXED"
    iso = piv.isosurfaces.add()
    iso.value, iso.colour, iso.opacity = 0.5, (1.0, 0.5, 0.0), 0.8
    return iso


def _scatter(piv):
    piv.scattering, piv.albedo_source = True, "COLOUR"


# (what a script sets, the setting's name the message must carry)
CASES = {
    "sampling_rate": (lambda piv: setattr(piv, "sampling_rate", NAN), "Sampling Rate"),
    "extinction": (lambda piv: setattr(piv, "extinction", NAN), "Extinction"),
    "value_min": (lambda piv: setattr(piv, "value_min", NAN), "Data Minimum"),
    "value_max": (lambda piv: setattr(piv, "value_max", NAN), "Data Maximum"),
    "emission_strength": (lambda piv: (setattr(piv, "emission_grid", "density"),
                                       setattr(piv, "emission_strength", NAN)),
                          "Emission Strength"),
    "shininess": (lambda piv: (setattr(piv, "shading", True),
                               setattr(piv, "shininess", NAN)), "Shininess"),
    "iso_value": (lambda piv: setattr(_isosurface(piv), "value", NAN), "Ramp Position"),
    "iso_colour": (lambda piv: setattr(_isosurface(piv), "colour", (NAN, 0.0, 0.0)),
                   "Colour"),
    "iso_opacity": (lambda piv: setattr(_isosurface(piv), "opacity", NAN), "Opacity"),
    "albedo": (lambda piv: (_scatter(piv), setattr(piv, "albedo", (NAN, 0.5, 0.5))),
               "Albedo Colour"),
    "anisotropy": (lambda piv: (_scatter(piv), setattr(piv, "anisotropy", NAN)),
                   "Anisotropy"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_non_finite_setting_fails_the_render_naming_it(addon, case):
    from preintegrated_volumes.properties import preferences
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    from test_ui import draw_all_panels
    obj = _smoke()
    assert rh.render(16, 16)[0][8, 8, 3] > 0.5
    change, label = CASES[case]
    change(obj.data.piv)
    with pytest.raises(RuntimeError) as info:
        rh.render(16, 16)
    message = str(info.value)
    assert "Smoke Sim" in message and label in message, message
    # The viewport shows why: the panel, and the frame's statistics.
    panel = [text for kind, text in draw_all_panels(bpy.context) if kind == "label"]
    assert any("Smoke Sim" in text and label in text for text in panel), panel
    assert any(label in warning for warning in FrameStats.warnings), FrameStats.warnings
    # The preference renders the frame anyway, without the volume, never NaN pixels.
    prefs = preferences()
    prefs.render_missing_volumes = True
    try:
        pixels = rh.render(16, 16)[0]
    finally:
        prefs.render_missing_volumes = False
    assert np.all(pixels == 0.0)


def test_albedo_nan_is_refused_by_the_scattering_model():
    """min/max skip NaN: the check must not."""
    from preintegrated_volumes.core.scattering import ScatteringMedium
    for albedo in ((NAN, 0.5, 0.5), (0.5, NAN, 0.5), (0.5, 0.5, INF)):
        with pytest.raises(ValueError, match="albedo"):
            ScatteringMedium(albedo)
    with pytest.raises(ValueError, match="anisotropy"):
        ScatteringMedium(None, NAN)

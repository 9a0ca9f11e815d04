# SPDX-License-Identifier: GPL-3.0-or-later
"""Every Mantaflow domain kind beside Cycles, the oracle for simulations: the baked scene
(tests/data/i20_fluid) opened as the artist has it (the Quick Smoke/Fire material, the
factory light and world), Use Pre-Integrated Display at its defaults, then PIV_RENDER and
Cycles (64 samples, seed 0) at the same orthographic camera and frame, 64².

Bounds per case (``core.metrics.like_figures`` of the premultiplied images): coverage
(alpha > 0.05) overlap ≥ 0.9, alpha centroid within 0.5 px, total opacity within 10 %, and
the relative RMSE stated in ``CASES`` (measured, with room for Cycles' noise). Where the
RMSE comes from, measured on the default Quick Smoke at frame 8: the factory world's light
on the smoke dominates it (0.08 with the world, 0.027 with a black world and the factory
point light alone; docs/design.md §5), Cycles' 64-sample noise is most of the rest; the
placement (overlap 0.96-0.98, centroid < 0.1 px) is within what those allow.
Side-by-side PNGs (extension left, Cycles right, ×4): out/fluid_cycles_<case>.png.
"""

import itertools

import numpy as np
import pytest
import bpy

import cycles_oracle as co
import render_helpers as rh
from test_fluid_domains import frame_plume, open_case

pytestmark = [pytest.mark.gpu, pytest.mark.slow]

SIZE = 64


@pytest.fixture(autouse=True)
def _scratch_directory(tmp_path, monkeypatch):
    """Mantaflow writes its 24 MB noise tile (waveletNoiseTile.bin) into the working
    directory when Blender evaluates a domain with Noise."""
    monkeypatch.chdir(tmp_path)


def _moved(domain):
    domain.location = (0.7, -0.4, 1.3)
    domain.rotation_euler = (0.2, 0.1, 0.6)


def _scaled(factor):
    def scale(domain):
        domain.scale = [s * f for s, f in zip(domain.scale, factor)]
    return scale


def _offset(domain):
    domain.modifiers["Fluid"].domain_settings.cache_frame_offset = 3


def _moved_scaled(domain):
    _moved(domain)
    _scaled((1.3, 0.8, 1.1))(domain)


def _colour_attribute(domain):
    """The material reads the smoke's colour (Quick Smoke's leaves Color Attribute empty)."""
    domain.active_material.node_tree.nodes["Principled Volume"].inputs[
        "Color Attribute"].default_value = "color"


# case: (baked kind, scene frame, change made after the bake, relative RMSE bound)
CASES = {
    "smoke": ("smoke", 8, None, 0.10),                       # the menu's default Quick Smoke
    "fire": ("fire", 8, None, 0.04),
    "smoke_fire": ("smoke_fire", 8, None, 0.07),
    "noise": ("noise", 8, None, 0.12),
    "adaptive": ("adaptive", 8, None, 0.10),
    "moved_rotated": ("smoke", 8, _moved, 0.08),
    "scaled_uniform": ("smoke", 8, _scaled((1.5, 1.5, 1.5)), 0.13),
    "scaled_nonuniform": ("smoke", 8, _scaled((1.3, 0.8, 1.1)), 0.11),
    "adaptive_moved_scaled": ("adaptive", 8, _moved_scaled, 0.09),
    "cache_offset": ("smoke", 9, _offset, 0.10),             # plays cache frame 6
    "late_emitter": ("late", 6, None, 0.10),                 # flow keyed on at frame 4
    "replay": ("replay", 8, None, 0.10),                     # played to frame 8 of 1-250
    "noise_colour": ("noise_colour", 5, _colour_attribute, 0.13),  # color_*_noise
}


def _both(case, tmp_path, kind, frame, change=None):
    co.repair_mantaflow()         # for Cycles (and Blender's own evaluation); not the extension
    domain = open_case(kind, tmp_path)
    if change is not None:
        change(domain)
    scene = bpy.context.scene
    scene.frame_set(frame)
    frame_plume(domain)
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    piv = co.render_piv(scene, SIZE)
    cycles = co.render_cycles(scene, SIZE)
    co.side_by_side_png(_zoom(piv), _zoom(cycles),
                        rh.output_path(f"fluid_cycles_{case}.png"))
    return piv, cycles


def _zoom(pixels, factor=4):
    return np.repeat(np.repeat(pixels, factor, axis=0), factor, axis=1)


@pytest.mark.parametrize("case", list(CASES))
def test_every_domain_kind_renders_where_and_as_much_as_cycles(addon, tmp_path, case):
    kind, frame, change, bound = CASES[case]
    piv, cycles = _both(case, tmp_path, kind, frame, change)
    figures = co.compare(piv, cycles)
    print(case, {k: round(v, 4) for k, v in figures.items()})
    co.assert_like(figures, relative_rmse=bound, what=case)


def test_frames_before_a_late_emitter_starts_are_empty_in_both(addon, tmp_path):
    """Frame 2 of the late emitter: its grids are empty; Cycles draws nothing and neither
    does the extension (no error)."""
    piv, cycles = _both("late_empty", tmp_path, "late", 2)
    assert piv[..., 3].max() == 0.0 and cycles[..., 3].max() < 1e-3


def test_a_uni_cache_cycles_draws_is_refused_with_the_reason(addon, tmp_path):
    """Cycles reads a Uni cache through Blender's fluid modifier; the extension reads files
    and only OpenVDB ones: it refuses the domain saying so rather than drawing it wrongly."""
    co.repair_mantaflow()
    domain = open_case("uni", tmp_path)
    scene = bpy.context.scene
    scene.frame_set(2)
    frame_plume(domain)
    cycles = co.render_cycles(scene, SIZE)
    assert cycles[..., 3].max() > 0.2                  # there is smoke to draw
    with pytest.raises(RuntimeError, match="Uni Cache format.*OpenVDB"):
        bpy.ops.piv.volume_enable()

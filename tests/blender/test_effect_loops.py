# SPDX-License-Identifier: GPL-3.0-or-later
"""Generated effects over their frames in Blender: a looping preset's rendered frames loop
seamlessly (regenerated each frame and baked alike: the frame after the last is the first),
a one-shot shows only during its life, and an added effect renders in Cycles with its flame
(its matching material is made with it)."""

import json

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

SIZE = 24


@pytest.fixture
def user_presets(tmp_path, monkeypatch):
    from preintegrated_volumes.blender import presets
    folder = tmp_path / "user_presets"
    folder.mkdir()
    monkeypatch.setattr(presets, "user_directory", lambda _package, create=False: folder)
    return folder


def _stage(fps=24):
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, 1.0
    scene.frame_start, scene.frame_end = 1, 250
    rh.set_world_colour(scene, (0.05, 0.06, 0.08))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 4.0
    sun.rotation_euler = (0.7, 0.2, 0.5)
    bpy.context.collection.objects.link(sun)
    rh.place_camera((0.0, -4.2, 0.5), target=(0.0, 0.0, 0.0), lens=50.0)
    return scene


def _render_at(scene, frame):
    scene.frame_set(frame)
    return rh.render(SIZE, SIZE)[0].astype(np.float64)


def _step(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _looping_presets():
    from preintegrated_volumes.core.preset_files import scan_library
    from pathlib import Path
    found, _errors = scan_library([Path(__file__).resolve().parents[2] / "presets"])
    return sorted(pid for pid, (preset, _p, _i) in found.items()
                  if preset["generator"] and preset["generator"]["loop"])


@pytest.mark.slow
def test_every_looping_preset_renders_a_seamless_loop(addon, user_presets):
    """Each looping preset regenerated each frame (low tier, 24² px, 24 fps): its rendered
    seam (the loop's last frame → the frame after it) is no larger than 1.2 × the median of
    eight neighbouring pairs spread over the loop, and the frame a loop after the first is the
    first, pixel for pixel."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import presets
    scene = _stage()
    ratios = {}
    for preset_id in _looping_presets():
        obj = api.add_effect(preset_id, resolution="low")
        obj.data.piv.effect_live = True
        spec = json.loads(obj.data.piv.effect_generator)
        length = presets.loop_frames(spec, scene)
        first = spec["frame_start"]
        steps = []
        for k in np.linspace(0, length - 2, 8).round().astype(int):
            steps.append(_step(_render_at(scene, first + k), _render_at(scene, first + k + 1)))
        last, after = _render_at(scene, first + length - 1), _render_at(scene, first + length)
        start = _render_at(scene, first)
        assert np.array_equal(after, start), preset_id
        ratios[preset_id] = _step(last, after) / float(np.median(steps))
        obj.hide_render = True
    print({pid: f"{r:.2f}" for pid, r in ratios.items()})
    assert max(ratios.values()) <= 1.2, ratios


def test_a_baked_loop_repeats_seamlessly_and_matches_regenerate_each_frame(addon,
                                                                          user_presets):
    """The torch (a 2 s loop) baked with the default range writes one loop (48 frames at 24
    fps, not the scene's 250) that repeats: frame 49 shows frame 1's file, the seam 48 → 49
    no larger than 1.2 × the median of four neighbouring pairs, and frame 1 is what
    Regenerate Each Frame draws at frames 49 and 1 (bound 1e-4: the files hold the active
    voxels only). Baked over 1–30 instead, the loop is fitted to 30 frames (so 31 is 1 again)
    and the fitted loop is recorded, so the live effect plays the same frames; a range too
    short for any loop (1–4: 1/6 s) is baked as it is."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import presets
    scene = _stage()
    obj = api.add_effect("fire.torch", resolution="low")
    first = api.bake_effect(obj)
    assert first.endswith("_0001.vdb") and obj.data.frame_duration == 48
    assert (obj.data.frame_start, obj.data.sequence_mode) == (1, "REPEAT")
    baked = {frame: _render_at(scene, frame) for frame in (1, 2, 12, 13, 24, 25, 36, 37, 48,
                                                          49)}
    assert np.array_equal(baked[49], baked[1])
    steps = [_step(baked[k], baked[k + 1]) for k in (1, 12, 24, 36)]
    assert _step(baked[48], baked[49]) <= 1.2 * float(np.median(steps)), steps
    obj.data.piv.effect_live = True
    for frame in (1, 49):
        assert np.abs(_render_at(scene, frame) - baked[1]).max() < 1e-4, frame
    obj.data.piv.effect_live = False
    api.bake_effect(obj, 1, 30)
    spec = json.loads(obj.data.piv.effect_generator)
    assert presets.loop_frames(spec, scene) == 30 and obj.data.frame_duration == 30
    refit = {frame: _render_at(scene, frame) for frame in (1, 31)}
    assert np.array_equal(refit[31], refit[1])
    obj.data.piv.effect_live = True
    assert np.abs(_render_at(scene, 31) - refit[1]).max() < 1e-4
    obj.data.piv.effect_live = False
    api.bake_effect(obj, 1, 4)          # shorter than the shortest loop: baked as it is
    assert obj.data.frame_duration == 4
    assert presets.loop_frames(json.loads(obj.data.piv.effect_generator), scene) == 30


def test_a_one_shot_bakes_its_life_and_shows_only_during_it(addon, user_presets):
    """The explosion (1.5 s) baked by default writes 36 frames from the scene's start,
    clipped: nothing draws before its first frame or after its last, and it grows between
    its first frames."""
    from preintegrated_volumes import api
    scene = _stage()
    scene.frame_start = 10
    obj = api.add_effect("fire.explosion_fireball", resolution="low")
    api.bake_effect(obj)
    volume = obj.data
    assert (volume.frame_start, volume.frame_duration, volume.sequence_mode) == (10, 36, "CLIP")
    assert _render_at(scene, 9)[..., 3].max() == 0.0
    assert _render_at(scene, 46)[..., 3].max() == 0.0
    early, later = _render_at(scene, 10), _render_at(scene, 16)
    assert np.count_nonzero(later[..., 3] > 0.05) > 2 * np.count_nonzero(early[..., 3] > 0.05)


@pytest.mark.slow
def test_an_added_fire_effect_renders_its_flame_in_cycles(addon, user_presets):
    """api.add_effect gives the effect its matching material: Cycles (32 samples, 32² px)
    then renders the campfire's glowing flame where PIV_RENDER does: coverage overlap ≥ 0.7,
    mean brightness within 25 % of PIV_RENDER's and as orange (red over blue ≥ 2 in both).
    Without the material Cycles drew a grey density with no flame."""
    from preintegrated_volumes import api
    import cycles_oracle
    from preintegrated_volumes.core import metrics
    scene = _stage()
    for light in [o for o in scene.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(light)             # the flame's own light only
    rh.set_world_colour(scene, (0.0, 0.0, 0.0))
    obj = api.add_effect("fire.campfire", resolution="low")
    material = obj.data.materials[0]
    assert any(n.type == "ATTRIBUTE" and n.attribute_name == "flame"
               for n in material.node_tree.nodes)
    assert obj.data.piv.ramp_source == "MATERIAL"
    ours = cycles_oracle.render_piv(scene, 32)
    cycles = cycles_oracle.render_cycles(scene, 32, samples=32)
    overlap = metrics.coverage_overlap(ours, cycles)
    brightness = float(cycles[..., :3].mean() / ours[..., :3].mean())
    warmth = [float(p[..., 0].sum() / max(p[..., 2].sum(), 1e-9)) for p in (ours, cycles)]
    print(f"overlap {overlap:.2f}, brightness Cycles/ours {brightness:.2f}, "
          f"red/blue ours {warmth[0]:.1f} Cycles {warmth[1]:.1f}")
    cycles_oracle.side_by_side_png(ours, cycles, rh.output_path("campfire_cycles.png"))
    assert overlap >= 0.7 and abs(brightness - 1.0) <= 0.25 and min(warmth) >= 2.0


def test_the_panel_says_how_an_effect_plays(addon, user_presets):
    """The effect's panel row says whether it loops (every how many frames) or plays once
    (which frames), at the scene's frame rate."""
    from test_ui import draw_all_panels
    scene = _stage(fps=30)
    assert bpy.ops.piv.effect_add(preset="magic.portal", resolution="low") == {"FINISHED"}
    assert ("label", "Loops every 90 frames from frame 1") in draw_all_panels(bpy.context)
    assert bpy.ops.piv.effect_add(preset="fire.muzzle_flash", resolution="low") == {"FINISHED"}
    assert scene.render.fps == 30
    assert ("label", "Plays once, frames 1–8") in draw_all_panels(bpy.context)

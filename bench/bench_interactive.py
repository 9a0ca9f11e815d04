# SPDX-License-Identifier: GPL-3.0-or-later
"""Interactive-speed benchmark at the default settings (``make bench``; not a pass/fail test).

What an artist meets, measured through the add-on itself:

- per ramp (2 stops, the demo fire, a thin shell with stops 0.002 apart, 24 random stops, the
  demo fire in HSV mode): the Auto table choice (size, layers, measured error), the time to
  measure it, the exact stack's bake, and after moving one stop's colour the provisional
  table the viewport draws at once (``resources.VolumeTextures._provisional_stack``, a local
  update) and the exact stack that follows on the baking thread;
- on the demo scene (tools/demo.py, 96³ fireball, ray caster, pre-integrated): the first
  final frame against the steady frame, the frames and table bakes after camera-only changes
  (lens 50 -> 35 -> 36 mm, another aspect ratio), and in the viewport's own draw path an edit
  of the ramp: the redraw right after it and the time until the exact stack is drawn.

Without a GPU the frames run on Mesa llvmpipe (OpenGL on the CPU): compare ratios measured in
one run. ``--quick``: 256² frames, one repeat.

    .venv/bin/python bench/bench_interactive.py [--quick] [--out out/bench]

Writes ``interactive.json`` and ``interactive.md`` to ``--out``.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
sys.path.insert(0, str(REPO_ROOT / "tools"))
sys.path.insert(0, str(REPO_ROOT / "tests"))

import bpy  # noqa: E402

from addon_loader import load_addon  # noqa: E402

SHELL = ([0.0, 0.5, 0.502, 0.504, 1.0],
         [(0, 0, 0, 0), (0, 0, 0, 0), (1, 0.5, 0.2, 1), (0, 0, 0, 0), (0, 0, 0, 0)])


def ramps():
    import demo
    from preintegrated_volumes.core import fields
    rng = np.random.default_rng(0)
    random24 = (np.sort(rng.random(24)).tolist(), rng.random((24, 4)).tolist())
    two = ([0.0, 1.0], [(0, 0, 0, 0), (1, 1, 1, 1)])
    return [("2 stops", two, "RGB"), ("demo fire, 11 stops", demo.FIRE_RAMP, "RGB"),
            ("thin shell, stops 0.002 apart", SHELL, "RGB"),
            ("24 random stops", random24, "RGB"),
            ("demo fire, HSV blending", demo.FIRE_RAMP, "HSV"),
            ("Fig. 10 ramp, 24 stops", fields.random_high_frequency_ramp(0), "RGB")]


def ms(seconds):
    return round(seconds * 1000.0, 1)


def ramp_rows(obj, log):
    """Choice, bake, provisional and follow-up times per ramp on ``obj``'s volume."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender import tables
    from preintegrated_volumes.core.table_cache import baker
    from preintegrated_volumes.renderer.resources import VolumeTextures
    rows = []
    for name, (positions, rgba), colour_mode in ramps():
        api.set_ramp(obj, positions, rgba, extinction=6.0)
        obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp.color_mode = colour_mode
        baker.choices.clear()
        baker.cache.clear()
        baker.forget()
        start = time.perf_counter()
        tf, first, last, size, method, rule = tables.table_request(obj)
        convert = time.perf_counter() - start
        start = time.perf_counter()
        choice = baker.choose(tf, first, last, size, method, rule)
        choose = time.perf_counter() - start
        start = time.perf_counter()
        baker.bake_now(obj.data.name_full, tf, first, last, size, method, rule)
        bake = time.perf_counter() - start
        # an edit: the colour of the stop nearest the middle
        ramp = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
        element = min(ramp.elements, key=lambda e: abs(e.position - 0.5))
        textures = VolumeTextures(table_size=choice.size)
        textures._provisional_stack(tf, first)          # the last provisional table
        element.color = (0.2, 0.9, 0.4, element.color[3])
        start = time.perf_counter()
        edited = tables.table_request(obj)[0]
        textures._provisional_stack(edited, first)
        provisional = time.perf_counter() - start
        start = time.perf_counter()
        baker.submit(obj.data.name_full, edited, first, last, size, method, rule)
        baker.wait_idle(60.0)
        follow = time.perf_counter() - start
        row = dict(ramp=name, knots=int(tf.knots.size), size=choice.size, layers=choice.count,
                   size_error=choice.size_error, layer_error=choice.layer_error,
                   capped=choice.capped, convert_ms=ms(convert), choose_ms=ms(choose),
                   exact_stack_ms=ms(bake), edit_visible_ms=ms(provisional),
                   exact_follows_ms=ms(follow),
                   stack_mib=round(choice.count * choice.size ** 2 * 16 / 2 ** 20, 2))
        rows.append(row)
        log(f"  {name:<30} {tf.knots.size:5d} knots  {choice.size:5d}² x {choice.count}  "
            f"err {max(choice.size_error, choice.layer_error):.1e}  choose {row['choose_ms']:6.1f}"
            f"  exact stack {row['exact_stack_ms']:7.1f}  edit visible {row['edit_visible_ms']:5.1f}"
            f"  exact follows {row['exact_follows_ms']:7.1f} ms")
    return rows


def render_ms():
    from preintegrated_volumes.renderer.engine import LastRender
    from preintegrated_volumes.core.table_cache import baker
    finished = baker.finished
    bpy.ops.render.render()
    return LastRender.frame_ms, baker.finished - finished


def demo_rows(scene, repeats, log):
    from preintegrated_volumes.core.table_cache import baker
    result = {}
    first, _ = render_ms()
    steady = statistics.median(render_ms()[0] for _ in range(repeats))
    result.update(first_frame_ms=round(first, 1), steady_frame_ms=round(steady, 1),
                  first_over_steady=round(first / steady, 2))
    log(f"  first frame {first:.0f} ms, steady {steady:.0f} ms: {first / steady:.2f}x")
    camera = scene.camera.data
    changes = []
    for label, change in (("lens 35 mm", lambda: setattr(camera, "lens", 35.0)),
                          ("lens 36 mm", lambda: setattr(camera, "lens", 36.0)),
                          ("aspect 16:9", lambda: setattr(scene.render, "resolution_y",
                                                          scene.render.resolution_x * 9 // 16))):
        change()
        frame, bakes = render_ms()
        changes.append(dict(change=label, frame_ms=round(frame, 1), table_bakes=bakes))
        log(f"  {label:<12} frame {frame:.0f} ms, table bakes {bakes}")
    result["camera_changes"] = changes
    scene.render.resolution_y = scene.render.resolution_x
    camera.lens = 50.0
    result["viewport_edit"] = viewport_edit(scene, repeats, log)
    assert baker.wait_idle(60.0)
    return result


def viewport_edit(scene, repeats, log):
    """The viewport's draw path (renderer.viewport.draw_view) into an offscreen target."""
    from gpu_harness import run_with_gpu
    from mathutils import Matrix
    from preintegrated_volumes.core.table_cache import baker
    from preintegrated_volumes.renderer import offscreen, resources, scene_draw, viewport
    size = scene.render.resolution_x
    camera = scene_draw.render_camera(bpy.context.evaluated_depsgraph_get(), size, size)
    volume = next(o for o in scene.objects if o.type == "VOLUME")
    textures = resources.cache.textures_for(volume.data.name_full)

    def draw():
        depsgraph = bpy.context.evaluated_depsgraph_get()

        def job(targets):
            with targets.opaque.bind():
                viewport.draw_view(depsgraph, Matrix(camera.view_matrix.tolist()),
                                   Matrix(camera.projection_matrix.tolist()), size, size)
        start = time.perf_counter()
        run_with_gpu(lambda: offscreen.render_to_array(size, size, job))
        return time.perf_counter() - start

    draw()
    steady = statistics.median(draw() for _ in range(repeats))
    ramp = volume.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
    ramp.elements[5].color = (0.9, 0.2, 0.05, ramp.elements[5].color[3])
    start = time.perf_counter()
    edited = draw()
    provisional = textures.provisional
    baker.wait_idle(60.0)
    exact = draw()
    until_exact = time.perf_counter() - start
    result = dict(steady_draw_ms=ms(steady), draw_after_edit_ms=ms(edited),
                  provisional_after_edit=provisional, edit_to_exact_drawn_ms=ms(until_exact),
                  exact_draw_ms=ms(exact), note="draws include the 4x4 harness render and "
                  "the read-back of the offscreen image")
    log(f"  viewport: steady draw {steady * 1e3:.0f} ms, draw after an edit "
        f"{edited * 1e3:.0f} ms (provisional: {provisional}), exact drawn "
        f"{until_exact * 1e3:.0f} ms after the edit")
    return result


def write_markdown(report, path):
    lines = ["# Interactive speed at the default settings", "",
             f"{report['machine']}; frames {report['frame']}², median of {report['repeats']}.",
             "", "## Tables per ramp (Auto size, Exact method, ray caster)", "",
             "| ramp | knots | Auto size × layers | measured error | choose ms | exact stack ms "
             "| edit visible ms | exact follows ms | MiB |", "|---|---|---|---|---|---|---|---|---|"]
    for r in report["ramps"]:
        lines.append(f"| {r['ramp']} | {r['knots']} | {r['size']}² × {r['layers']}"
                     f"{' (capped)' if r['capped'] else ''} | "
                     f"{max(r['size_error'], r['layer_error']):.1e} | {r['choose_ms']} | "
                     f"{r['exact_stack_ms']} | {r['edit_visible_ms']} | {r['exact_follows_ms']} "
                     f"| {r['stack_mib']} |")
    d = report["demo"]
    lines += ["", "## Demo scene", "",
              f"First frame {d['first_frame_ms']} ms, steady {d['steady_frame_ms']} ms "
              f"({d['first_over_steady']}×).", "", "| camera change | frame ms | table bakes |",
              "|---|---|---|"]
    lines += [f"| {c['change']} | {c['frame_ms']} | {c['table_bakes']} |"
              for c in d["camera_changes"]]
    v = d["viewport_edit"]
    lines += ["", f"Viewport draw path: steady {v['steady_draw_ms']} ms; the redraw right after a "
              f"ramp edit {v['draw_after_edit_ms']} ms (provisional table: "
              f"{v['provisional_after_edit']}); exact stack drawn {v['edit_to_exact_drawn_ms']} ms "
              f"after the edit ({v['note']}).", ""]
    path.write_text("\n".join(lines))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default="out/bench")
    args = parser.parse_args(argv)
    frame = 256 if args.quick else 512
    repeats = 1 if args.quick else args.repeats
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    import platform
    import os
    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        import demo
        scene = demo.build_scene(addon, frame, 96)
        obj = next(o for o in scene.objects if o.type == "VOLUME")
        print("Interactive speed (Mesa llvmpipe when there is no GPU):", flush=True)
        print("demo scene:", flush=True)
        demo_result = demo_rows(scene, repeats, lambda text: print(text, flush=True))
        print("ramps:", flush=True)
        ramp_result = ramp_rows(obj, lambda text: print(text, flush=True))
    finally:
        addon.unregister()
    report = dict(machine=f"{platform.machine()}, {os.cpu_count()} CPUs, "
                          f"python {platform.python_version()}",
                  frame=frame, repeats=repeats, demo=demo_result, ramps=ramp_result)
    (out / "interactive.json").write_text(json.dumps(report, indent=2))
    write_markdown(report, out / "interactive.md")
    print(f"wrote {out / 'interactive.json'} and {out / 'interactive.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

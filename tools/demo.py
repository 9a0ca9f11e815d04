# SPDX-License-Identifier: GPL-3.0-or-later
"""`make demo`: build the demo scene and render it with PIV_RENDER in background mode."""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402

from addon_loader import load_addon  # noqa: E402
from render_helpers import set_world_colour  # noqa: E402


# A fireball: thin smoke at the rim, two sharp glowing shells (features narrower than a
# voxel's scalar step, which pre-integration keeps and post-classification bands), and a
# white-hot core.
FIRE_RAMP = (
    [0.0, 0.2, 0.34, 0.36, 0.38, 0.5, 0.6, 0.62, 0.64, 0.8, 1.0],
    [(0.0, 0.0, 0.0, 0.0), (0.02, 0.02, 0.03, 0.03), (0.3, 0.02, 0.0, 0.05),
     (1.0, 0.25, 0.02, 0.9), (0.3, 0.02, 0.0, 0.05), (0.5, 0.05, 0.01, 0.1),
     (1.0, 0.4, 0.05, 0.2), (1.0, 0.8, 0.2, 1.0), (1.0, 0.5, 0.05, 0.25),
     (1.0, 0.85, 0.4, 0.6), (1.0, 1.0, 0.9, 1.0)],
)
FIRE_EXTINCTION = 6.0                       # per world unit; the box edge is 2
FIRE_EYE, FIRE_LENS = (2.6, -3.4, 1.6), 50.0  # camera looking at the origin (bench_peers too)


def build_scene(addon, size, resolution):
    from mathutils import Vector
    from preintegrated_volumes import api
    from preintegrated_volumes.core import fields

    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.engine = "PIV_RENDER"
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"  # keep the ramp's colours as authored
    set_world_colour(scene, (0.01, 0.012, 0.02))

    volume = api.add_volume(fields.demo_field(resolution), name="Fireball",
                            voxel_size=2.0 / resolution)
    api.set_ramp(volume, *FIRE_RAMP, extinction=FIRE_EXTINCTION)
    volume.data.piv.technique = "RAYCAST"
    volume.data.piv.classification = "PRE_INTEGRATED"

    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.location = FIRE_EYE
    camera.rotation_euler = (Vector((0, 0, 0)) - camera.location).to_track_quat(
        "-Z", "Y").to_euler()
    camera.data.lens = FIRE_LENS
    return scene


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", default="out/demo.png")
    parser.add_argument("--size", type=int, default=512, help="image edge in pixels")
    parser.add_argument("--voxels", type=int, default=96, help="volume edge in voxels")
    args = parser.parse_args()

    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        scene = build_scene(addon, args.size, args.voxels)
        output = Path(args.output).resolve()
        output.parent.mkdir(parents=True, exist_ok=True)
        scene.render.image_settings.file_format = "PNG"
        scene.render.filepath = str(output)
        from preintegrated_volumes.renderer.engine import LastRender
        from preintegrated_volumes.renderer.scene_draw import FrameStats
        bpy.ops.render.render()            # first frame: uploads, table bake, shader compile
        first_ms = LastRender.frame_ms
        start = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        elapsed = (time.perf_counter() - start) * 1000.0
        print(f"frame {args.size}x{args.size}, {args.voxels}^3 voxels, ray caster, "
              f"pre-integrated (Mesa llvmpipe on the CPU when there is no GPU):")
        print(f"  first frame {first_ms:.0f} ms (table bake {FrameStats.table_bake_ms:.0f} ms), "
              f"next frame {LastRender.frame_ms:.0f} ms, {elapsed:.0f} ms with Blender's "
              f"output pipeline")
        print(f"wrote {output}")
    finally:
        addon.unregister()


if __name__ == "__main__":
    main()

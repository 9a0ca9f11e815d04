"""`make demo`: build the demo scene and render it with PIV_RENDER in background mode."""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402

from addon_loader import load_addon  # noqa: E402


def build_scene(addon, size):
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.engine = "PIV_RENDER"
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    scene.world = bpy.data.worlds.new("World")
    scene.world.color = (0.02, 0.02, 0.03)
    return scene


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", default="out/demo.png")
    parser.add_argument("--size", type=int, default=512)
    args = parser.parse_args()

    addon = load_addon()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        scene = build_scene(addon, args.size)
        output = Path(args.output).resolve()
        output.parent.mkdir(parents=True, exist_ok=True)
        scene.render.image_settings.file_format = "PNG"
        scene.render.filepath = str(output)
        start = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        elapsed = (time.perf_counter() - start) * 1000.0
        from preintegrated_volumes.renderer.engine import LastRender
        print(f"frame: {LastRender.frame_ms:.1f} ms draw, {elapsed:.1f} ms with Blender's pipeline")
        print(f"wrote {output}")
    finally:
        addon.unregister()


if __name__ == "__main__":
    main()

# SPDX-License-Identifier: GPL-3.0-or-later
"""Flipbooks for game engines: frames of the scene rendered by PIV_RENDER tiled into one
sprite sheet (docs/design.md §11). Each frame is taken from Blender's Render Result (saved
as a 32-bit EXR and read back), so this needs nothing of the renderer but the engine's
name."""

import os
import tempfile

import numpy as np
import bpy


def tile_layout(count, columns):
    """(rows, columns) of a sheet of ``count`` tiles, ``columns`` per row."""
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    return int(np.ceil(count / columns)), int(columns)


def place_tiles(tiles, columns):
    """The sheet (H, W, 4), row 0 at the bottom as Blender images are, with tile 0 at the
    top left and the tiles in reading order; empty tiles are transparent."""
    rows, columns = tile_layout(len(tiles), columns)
    height, width = tiles[0].shape[:2]
    sheet = np.zeros((rows * height, columns * width, 4), dtype=np.float32)
    for index, tile in enumerate(tiles):
        row, column = divmod(index, columns)
        y0 = (rows - 1 - row) * height
        sheet[y0:y0 + height, column * width:(column + 1) * width] = tile
    return sheet


def srgb_encode(linear):
    """The sRGB transfer function of linear values in [0, 1]."""
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear,
                    1.055 * np.power(linear, 1.0 / 2.4) - 0.055)


def write_sheet(filepath, rgba, file_format):
    """``rgba`` (H, W, 4), top row first, premultiplied linear: OPEN_EXR keeps it as 32-bit
    floats; PNG stores the premultiplied colour sRGB-encoded in 8 bits with linear alpha (a
    game engine's premultiplied sprite). Written directly: Blender's image writer turns a
    premultiplied float buffer into straight alpha."""
    if file_format == "OPEN_EXR":
        from ..core.exr import write_rgba_exr
        write_rgba_exr(filepath, rgba)
        return
    bpy.utils.expose_bundled_modules()
    import OpenImageIO as oiio
    encoded = np.concatenate([srgb_encode(rgba[..., :3]), np.clip(rgba[..., 3:4], 0, 1)], -1)
    height, width = rgba.shape[:2]
    spec = oiio.ImageSpec(width, height, 4, "uint8")
    # the values as they are: no conversion of "associated" alpha (a glow has colour
    # where alpha is 0, which un-premultiplying would lose)
    spec.attribute("oiio:UnassociatedAlpha", 1)
    buffer = oiio.ImageBuf(spec)
    buffer.set_pixels(oiio.ROI(), np.round(encoded * 255.0).astype(np.uint8))
    if not buffer.write(filepath):
        raise OSError(f"{filepath}: {buffer.geterror()}")


def render_result_pixels(scene, path):
    """The last render (H, W, 4) float32, row 0 at the bottom, premultiplied linear: the
    Render Result saved as a 32-bit float EXR and read back through OpenEXR."""
    settings = scene.render.image_settings
    saved = (settings.file_format, settings.color_depth, settings.color_mode)
    settings.file_format, settings.color_depth, settings.color_mode = "OPEN_EXR", "32", "RGBA"
    try:
        result = bpy.data.images.get("Render Result")
        if result is None:
            raise RuntimeError("nothing was rendered")
        result.save_render(path, scene=scene)
    finally:
        settings.file_format, settings.color_depth, settings.color_mode = saved
    from ..core.exr import read_rgba_exr
    return read_rgba_exr(path)[::-1].astype(np.float32)


def render_sheet(scene, frames, columns, filepath, file_format="PNG"):
    """Render ``frames`` with PIV_RENDER at the scene's resolution into a sheet at
    ``filepath`` (premultiplied RGBA, see :func:`write_sheet`); returns the sidecar's data
    (frames, layout, frame rate, tile resolution, image file)."""
    engine, current = scene.render.engine, scene.frame_current
    scene.render.engine = "PIV_RENDER"
    tiles = []
    try:
        with tempfile.TemporaryDirectory() as folder:
            for frame in frames:
                scene.frame_set(frame)
                bpy.ops.render.render()
                tiles.append(render_result_pixels(scene, os.path.join(folder, "frame.exr")))
    finally:
        scene.render.engine = engine
        scene.frame_set(current)
    sheet = place_tiles(tiles, columns)
    rows, columns = tile_layout(len(tiles), columns)
    os.makedirs(os.path.dirname(filepath) or ".", exist_ok=True)
    write_sheet(filepath, sheet[::-1], file_format)         # files store the top row first
    height, width = tiles[0].shape[:2]
    return {"image": os.path.basename(filepath), "format": file_format,
            "frames": list(frames), "columns": columns, "rows": rows,
            "tile_width": width, "tile_height": height,
            "frame_rate": scene.render.fps / scene.render.fps_base,
            "order": "left to right, top to bottom", "alpha": "premultiplied"}

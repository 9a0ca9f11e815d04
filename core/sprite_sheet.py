# SPDX-License-Identifier: GPL-3.0-or-later
"""Sprite sheets for game engines, bpy-free (docs/design.md §11, *Flipbooks*).

**Layout.** Tile 0 sits at the top left and the tiles follow in reading order (row-major,
left to right, top to bottom): what Unity's flipbooks and Unreal's SubUV read. Arrays here
keep Blender's row order (row 0 at the bottom) until a file is written, which stores the top
row first. With ``power_of_two`` the columns and rows are powers of two (with power-of-two
tiles the sheet's sides are too, as texture compression and mipmaps want): the smallest
such sheet that holds every frame, as square as possible, wider than tall; the tiles past
the last frame are empty (transparent), and an engine must be told the frame count.

**Padding** (a gutter): a tile of ``T`` pixels shows the frame in its inner ``T - 2p``
pixels and its outer ``p`` pixels repeat the frame's border outward (edge extension), so a
mipmap level that averages across the tile's edge averages the tile's own border instead
of the next frame.

**Alpha.** Renders are premultiplied (RGB already weighted by coverage). ``straight``
divides by alpha where alpha is at least one 8-bit step and keeps nothing where it is not:
light in a pixel of no coverage (a glow, an additive effect) cannot be stored with straight
alpha, and :func:`straight_loss` says how much of the light that drops.

**Luminance** is Rec. 709 Y of scene-linear RGB (the extension's working space).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LUMINANCE", "sheet_layout", "is_power_of_two", "place_tiles", "tile_slices",
           "padded_tile", "luminance", "srgb_encode", "to_straight", "straight_loss",
           "quantise"]

LUMINANCE = (0.2126, 0.7152, 0.0722)
ALPHA_STEP = 1.0 / 255.0     # the smallest coverage an 8-bit alpha channel holds


def is_power_of_two(n):
    return int(n) >= 1 and (int(n) & (int(n) - 1)) == 0


def sheet_layout(count, columns=None, power_of_two=True):
    """(rows, columns) of a sheet of ``count`` tiles. ``columns`` given: that many per row
    (a power of two when ``power_of_two``), rows as needed (rounded up to a power of two).
    ``columns`` None: the square-ish sheet; with ``power_of_two`` the smallest sheet of
    power-of-two columns and rows that holds ``count`` tiles, the squarest of those, with
    columns >= rows (24 tiles: 8 x 4)."""
    count = int(count)
    if count < 1:
        raise ValueError(f"a sheet needs at least one tile, got {count}")
    if columns is not None:
        columns = int(columns)
        if columns < 1:
            raise ValueError(f"columns must be >= 1, got {columns}")
        if power_of_two and not is_power_of_two(columns):
            raise ValueError(f"columns must be a power of two for a power-of-two sheet, got "
                             f"{columns} (pass power_of_two=False for any layout)")
        rows = math.ceil(count / columns)
        if power_of_two:
            rows = 1 << (rows - 1).bit_length()
        return rows, columns
    if not power_of_two:
        columns = math.ceil(math.sqrt(count))
        return math.ceil(count / columns), columns
    total = 1 << (count - 1).bit_length()           # tiles: the next power of two
    columns = 1 << ((total.bit_length() - 1 + 1) // 2)
    return total // columns, columns


def tile_slices(index, rows, columns, height, width):
    """(row slice, column slice) of tile ``index`` in a sheet array whose row 0 is the
    bottom (Blender's order): tile 0 is the top-left tile."""
    row, column = divmod(int(index), int(columns))
    if row >= rows:
        raise ValueError(f"tile {index} is outside a {rows} x {columns} sheet")
    y0 = (rows - 1 - row) * height
    return slice(y0, y0 + height), slice(column * width, (column + 1) * width)


def place_tiles(tiles, rows, columns, channels=None):
    """The sheet (rows·H, columns·W, C) of ``tiles`` (each (H, W, C)), row 0 at the bottom,
    tile 0 at the top left and the tiles in reading order; tiles past the last are 0."""
    tiles = [np.asarray(t, dtype=np.float32) for t in tiles]
    if len(tiles) > rows * columns:
        raise ValueError(f"{len(tiles)} tiles do not fit a {rows} x {columns} sheet")
    height, width = tiles[0].shape[:2]
    channels = tiles[0].shape[2] if channels is None else channels
    sheet = np.zeros((rows * height, columns * width, channels), dtype=np.float32)
    for index, tile in enumerate(tiles):
        if tile.shape != (height, width, channels):
            raise ValueError(f"tile {index} is {tile.shape}, the first {height, width, channels}")
        ys, xs = tile_slices(index, rows, columns, height, width)
        sheet[ys, xs] = tile
    return sheet


def padded_tile(inner, padding):
    """The tile (H + 2p, W + 2p, C) holding ``inner`` in its middle and, in its outer
    ``padding`` pixels, ``inner``'s border pixels repeated outward (edge extension)."""
    padding = int(padding)
    if padding < 0:
        raise ValueError(f"padding must be >= 0, got {padding}")
    if padding == 0:
        return np.asarray(inner)
    return np.pad(np.asarray(inner), ((padding, padding), (padding, padding), (0, 0)),
                  mode="edge")


def luminance(rgb):
    """Rec. 709 luminance Y of scene-linear ``rgb`` (..., 3)."""
    return np.asarray(rgb, dtype=np.float64)[..., :3] @ np.asarray(LUMINANCE)


def srgb_encode(linear):
    """The sRGB transfer function (the inverse EOTF of Blender's Standard view on an sRGB
    display) of linear values, clipped to [0, 1] first."""
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear,
                    1.055 * np.power(linear, 1.0 / 2.4) - 0.055)


def to_straight(values, alpha):
    """Premultiplied ``values`` (..., C) divided by ``alpha`` (...) where alpha is at least
    one 8-bit step; 0 where it is not (nothing a straight-alpha pixel could show)."""
    alpha = np.asarray(alpha, dtype=np.float64)[..., None]
    covered = alpha >= ALPHA_STEP
    return np.where(covered, np.asarray(values, dtype=np.float64)
                    / np.where(covered, alpha, 1.0), 0.0)


def straight_loss(rgba):
    """The share of a premultiplied image's light (luminance) in pixels whose alpha is
    below one 8-bit step: what straight alpha cannot carry (an additive glow's all)."""
    rgba = np.asarray(rgba, dtype=np.float64)
    light = np.maximum(luminance(rgba[..., :3]), 0.0)
    total = float(light.sum())
    if total <= 0.0:
        return 0.0
    return float(light[rgba[..., 3] < ALPHA_STEP].sum() / total)


def quantise(values, bits=8):
    """Values in [0, 1] as unsigned integers of ``bits`` bits (rounded, clipped)."""
    top = (1 << bits) - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.round(np.clip(values, 0.0, 1.0) * top).astype(dtype)

# SPDX-License-Identifier: GPL-3.0-or-later
"""A small plotting kit for the benchmarks' PNGs without matplotlib: a supersampled RGB
canvas (lines, dashes, markers), decade ticks, and PNG writing with text drawn by blf."""

import math

import numpy as np


class Canvas:
    """RGB float canvas, y down, drawn supersampled and box-filtered on ``finish``."""

    def __init__(self, width, height, supersample=3, background=(1.0, 1.0, 1.0)):
        self.width, self.height, self.ss = width, height, supersample
        self.pixels = np.empty((height * supersample, width * supersample, 3), np.float32)
        self.pixels[:] = background

    def _window(self, x0, y0, x1, y1):
        s = self.ss
        h, w = self.pixels.shape[:2]
        i0, i1 = max(int(math.floor(y0 * s)), 0), min(int(math.ceil(y1 * s)) + 1, h)
        j0, j1 = max(int(math.floor(x0 * s)), 0), min(int(math.ceil(x1 * s)) + 1, w)
        if i0 >= i1 or j0 >= j1:
            return None
        ys = (np.arange(i0, i1) + 0.5) / s
        xs = (np.arange(j0, j1) + 0.5) / s
        return (slice(i0, i1), slice(j0, j1)), xs[None, :], ys[:, None]

    def fill(self, mask_fn, bbox, colour):
        window = self._window(*bbox)
        if window is None:
            return
        index, xs, ys = window
        mask = mask_fn(xs, ys)
        self.pixels[index][mask] = colour

    def rect(self, x0, y0, x1, y1, colour):
        self.fill(lambda xs, ys: (xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1),
                  (x0, y0, x1, y1), colour)

    def line(self, x0, y0, x1, y1, colour, width=1.0, dash=None, phase=0.0):
        """Segment of ``width`` pixels; ``dash`` = (on, off) lengths; returns the phase."""
        dx, dy = x1 - x0, y1 - y0
        length = math.hypot(dx, dy)
        half = width / 2.0
        if length < 1e-9:
            return phase
        ux, uy = dx / length, dy / length

        def mask(xs, ys):
            t = (xs - x0) * ux + (ys - y0) * uy
            d = np.abs((xs - x0) * uy - (ys - y0) * ux)
            inside = (t >= -half) & (t <= length + half) & (d <= half)
            if dash is not None:
                inside &= np.mod(t + phase, dash[0] + dash[1]) < dash[0]
            return inside

        pad = half + 1
        self.fill(mask, (min(x0, x1) - pad, min(y0, y1) - pad, max(x0, x1) + pad,
                         max(y0, y1) + pad), colour)
        return phase + length

    def polyline(self, points, colour, width=1.0, dash=None):
        phase = 0.0
        for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
            phase = self.line(x0, y0, x1, y1, colour, width, dash, phase)

    def marker(self, x, y, shape, radius, colour, outline=(0.1, 0.1, 0.1), edge=1.0):
        for r, c in ((radius + edge, outline), (radius, colour)):
            if shape == "circle":
                fn = (lambda r: lambda xs, ys: (xs - x) ** 2 + (ys - y) ** 2 <= r * r)(r)
            elif shape == "diamond":
                fn = (lambda r: lambda xs, ys: np.abs(xs - x) + np.abs(ys - y) <= 1.25 * r)(r)
            elif shape == "square":
                fn = (lambda r: lambda xs, ys: (np.abs(xs - x) <= 0.85 * r)
                      & (np.abs(ys - y) <= 0.85 * r))(r)
            else:  # triangle pointing up, centroid at (x, y)
                fn = (lambda r: lambda xs, ys: (ys <= y + 0.6 * r)
                      & (ys >= y - 1.05 * r + 1.2 * np.abs(xs - x) * 1.25)
                      & (np.abs(xs - x) <= 1.0 * r))(r * 1.15)
            self.fill(fn, (x - 2 * r, y - 2 * r, x + 2 * r, y + 2 * r), c)

    def finish(self):
        s = self.ss
        h, w = self.height, self.width
        return self.pixels.reshape(h, s, w, s, 3).mean(axis=(1, 3))


def decades(values, pad=0.0):
    lo, hi = min(values), max(values)
    return math.floor(math.log10(lo) - pad), math.ceil(math.log10(hi) + pad)


def tick_label(exponent, unit_style):
    if unit_style == "ms":
        value = 10.0 ** exponent
        return f"{value / 1000:g} s" if value >= 1000 else f"{value:g} ms"
    return f"1e{exponent}"


def save_png_with_text(rgb, texts, path):
    """Save ``rgb`` (H, W, 3, row 0 on top) as PNG via a Blender image, then draw ``texts``
    with blf into an ImBuf. Returns whether the text was drawn (else the plain PNG stays)."""
    import bpy
    height, width = rgb.shape[:2]
    rgba = np.ones((height, width, 4), np.float32)
    rgba[..., :3] = np.clip(rgb, 0.0, 1.0)
    image = bpy.data.images.new("piv_bench_plot", width, height, alpha=False, float_buffer=False)
    try:
        image.pixels.foreach_set(rgba[::-1].ravel())  # Blender images start at the bottom row
        image.filepath_raw = str(path)
        image.file_format = "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)
    try:
        import blf
        import imbuf
        buffer = imbuf.load(str(path))
        font = 0
        with blf.bind_imbuf(font, buffer):
            for x, y, text, size, colour, align in texts:
                blf.size(font, size)
                blf.color(font, *colour, 1.0)
                text_w, _text_h = blf.dimensions(font, text)
                if align == "centre":
                    x -= text_w / 2.0
                elif align == "right":
                    x -= text_w
                # y is the top of the text box in a y-down frame; blf wants the baseline, y up
                blf.position(font, x, height - y - size, 0)
                blf.draw_buffer(font, text)
        imbuf.write(buffer, filepath=str(path))
        buffer.free()
        return True
    except Exception as error:  # noqa: BLE001 - the plot without text is still useful
        print(f"note: plot text not drawn ({error}); see the legend in renderer.md")
        return False


# --------------------------------------------------------------------------- main

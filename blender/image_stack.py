# SPDX-License-Identifier: GPL-3.0-or-later
"""Image stacks read with Blender's bundled OpenImageIO: a multi-page TIFF, several image
slices, one numbered slice standing for its run, or a folder of images, one image per z
slice. What File > Import writes to a VDB for them (docs/design.md §6).

Orientation: the first image is z = 0; image rows run top to bottom, so row 0 is the
largest y (``data[x, y, z] = image_z[height - 1 - y, x]``). One scalar per pixel:
greyscale, the first channel, or luminance (Rec. 709 weights of RGB, or a stored Y
channel). Integer images keep their stored values (0..255 for 8 bit).
"""

import os

import numpy as np
import bpy

from ..core.file_sequence import frame_sequence, natural_key
from ..core.readers import VolumeFile, VolumeReadError

# Formats that hold several pages in one file (a whole stack).
STACK_EXTENSIONS = (".tif", ".tiff")
# Slices of an image sequence may be any format OpenImageIO reads in Blender's build.
IMAGE_EXTENSIONS = STACK_EXTENSIONS + (".png", ".exr", ".jpg", ".jpeg", ".bmp", ".tga", ".webp")

_LUMINANCE = (0.2126, 0.7152, 0.0722)  # Rec. 709 / scene-linear sRGB primaries


def oiio_module():
    bpy.utils.expose_bundled_modules()
    import OpenImageIO
    return OpenImageIO


def is_folder(path):
    """A folder: an existing directory, or a path ending in a separator (how the file
    browser passes an accepted folder)."""
    return bool(path) and (path.endswith(("/", "\\")) or os.path.isdir(path))


def _open_image(oiio, path):
    if not os.path.isfile(path):
        raise VolumeReadError(path, "file not found")
    inp = oiio.ImageInput.open(path)
    if not inp:
        raise VolumeReadError(path, f"cannot open image ({oiio.geterror() or 'unknown error'})")
    return inp


def _image_slices(oiio, paths):
    """[(path, subimage, width, height, nchannels, channel names)] for every page of every
    file, in order; all pages must have the same size and channel count."""
    slices = []
    for path in paths:
        inp = _open_image(oiio, path)
        try:
            sub = 0
            while inp.seek_subimage(sub, 0):
                spec = inp.spec()
                slices.append((path, sub, spec.width, spec.height, spec.nchannels,
                               tuple(spec.channelnames)))
                sub += 1
        finally:
            inp.close()
        if not sub:
            raise VolumeReadError(path, "image has no readable pages")
    first = slices[0]
    for path, sub, w, h, c, _names in slices[1:]:
        if (w, h, c) != first[2:5]:
            page = f" (page {sub + 1})" if sub else ""
            raise VolumeReadError(
                path, f"slice{page} is {w}x{h} with {c} channel(s), but "
                      f"{os.path.basename(first[0])} is {first[2]}x{first[3]} with "
                      f"{first[4]} channel(s): all slices must match")
    return slices


def _channel_plan(nchannels, names, channel):
    """(chbegin, chend, weights or None) for reading one scalar from a pixel."""
    upper = [n.upper() for n in names]
    if channel == "LUMINANCE":
        if "Y" in upper:  # a luminance channel stored as such
            i = upper.index("Y")
            return i, i + 1, None
        if nchannels >= 3:
            return 0, 3, np.asarray(_LUMINANCE, dtype=np.float32)
    return 0, 1, None


def read_image_stack(paths, spacing=(1.0, 1.0, 1.0), channel="LUMINANCE", progress=None):
    """A :class:`VolumeFile` from image slices: every page of every file in ``paths`` is one
    z slice, in order. ``data[x, y, z] = image_z[height - 1 - y, x]`` (image rows run top
    to bottom, Blender's y up). Integer images keep their stored values (0..255 for 8 bit);
    ``channel`` is 'LUMINANCE' (Rec. 709 weights of RGB, or a Y channel) or 'FIRST'."""
    oiio = oiio_module()
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise ValueError("no image slices given")
    slices = _image_slices(oiio, paths)
    _, _, w, h, c, names = slices[0]
    chbegin, chend, weights = _channel_plan(c, names, channel)
    data = np.empty((w, h, len(slices)), dtype=np.float32)
    dtype = None
    inp, current = None, None
    try:
        for z, (path, sub, *_rest) in enumerate(slices):
            if path != current:
                if inp is not None:
                    inp.close()
                inp, current = _open_image(oiio, path), path
            if not inp.seek_subimage(sub, 0):
                raise VolumeReadError(path, f"cannot read page {sub + 1} ({inp.geterror()})")
            pixels = inp.read_image(sub, 0, chbegin, chend, oiio.UNKNOWN)
            error = inp.geterror()
            if pixels is None or error:
                raise VolumeReadError(path, f"cannot read image data, truncated or corrupt file "
                                            f"({error or 'no pixels'})")
            pixels = np.asarray(pixels)
            dtype = dtype or pixels.dtype.str
            pixels = pixels.reshape(h, w, chend - chbegin).astype(np.float32, copy=False)
            plane = pixels[..., 0] if weights is None else pixels @ weights
            if not np.isfinite(plane).all():
                raise VolumeReadError(path, "image contains non-finite values (NaN or inf)")
            data[:, :, z] = plane[::-1, :].T
            if progress is not None:
                progress(z + 1, len(slices))
    finally:
        if inp is not None:
            inp.close()
    voxel = tuple(float(s) for s in spacing)
    meta = {"format": "image_stack", "dtype": dtype, "shape": data.shape,
            "files": paths, "channels": list(names[chbegin:chend])}
    return VolumeFile(data, voxel, paths[0], (float(data.min()), float(data.max())), meta)


def image_stack_paths(path):
    """The slices an image selection stands for: a folder -> all images in it (natural
    order); a multi-page TIFF -> itself; a numbered slice -> its contiguous run."""
    if is_folder(path):
        folder = path
        try:
            names = [n for n in os.listdir(folder) if not n.startswith(".")
                     and os.path.splitext(n)[1].lower() in IMAGE_EXTENSIONS
                     and os.path.isfile(os.path.join(folder, n))]
        except OSError as error:
            raise VolumeReadError(folder, f"cannot list folder ({error})") from None
        if not names:
            raise VolumeReadError(folder, "folder holds no image slices "
                                          f"({', '.join(IMAGE_EXTENSIONS)})")
        return [os.path.join(folder, n) for n in sorted(names, key=natural_key)]
    oiio = oiio_module()
    inp = _open_image(oiio, path)
    try:
        pages = 1 if not inp.seek_subimage(1, 0) else 2
    finally:
        inp.close()
    if pages > 1:
        return [path]
    _first, run = frame_sequence(path)
    if len(run) < 2:
        raise VolumeReadError(path, "a single 2D image is not a volume: choose a multi-page "
                                    "TIFF, several slices, a numbered slice or a folder")
    return run

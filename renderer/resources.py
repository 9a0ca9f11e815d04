# SPDX-License-Identifier: GPL-3.0-or-later
"""GPU resources per volume datablock, rebuilt only when their inputs change.

Each texture has a key of exactly what it depends on: the scalar texture on the voxel data,
the pre-integration table on the transfer function, table size/method and the length stack,
the pre-classified texture on data and transfer function. Only what the chosen
classification uses is built ("model only what a scene needs"). There is no gradient
texture: shading and isosurfaces take central differences of the scalar texture in the
shader (``gpu_shaders/gradient.glsl``, docs/design.md §9).
"""

from dataclasses import dataclass, field
import time

import numpy as np

from ..core import preintegration
from ..blender.tables import SETTLE_SECONDS
from .textures import float_texture, table_stack_texture, table_texture, volume_texture


def clock():
    return time.monotonic()


# Post-classification reads the transfer function from a 1D lookup this fine, so its error
# is the sampling of the ray, not the resolution of the lookup.
TRANSFER_FUNCTION_SAMPLES = 4096


class TextureAllocationError(RuntimeError):
    """The GPU refused a texture (too large for this GPU: there is no size query for 3D
    textures, so this is how the limit is found)."""


def effective_mode(settings):
    """The mode actually drawn: isosurface modes without an enabled surface fall back to DVR
    (MIXED) or draw nothing (ISOSURFACES returns None)."""
    mode = settings.mode
    if mode != "DVR" and not settings.enabled_isosurfaces():
        return "DVR" if mode == "MIXED" else None
    return mode


def scalar_format(table_size, gradients=False):
    """Half floats resolve 2^-11 near s = 1: enough while table cells are >= 4x coarser.
    Gradients are differences of neighbouring scalars, which half floats would round to a
    few bits where the field varies slowly, so a scalar texture that gradients are taken
    from is R32F."""
    return "R16F" if table_size <= 256 and not gradients else "R32F"


def uses_gradients(settings, mode):
    """Volume shading (not in isosurface mode) and isosurfaces light with the gradient."""
    return (settings.shading and mode != "ISOSURFACES") or mode != "DVR"


def table_stack(tf, lengths, size, method):
    return np.stack([preintegration.build_table(tf, segment_length=float(length), size=size,
                                                method=method) for length in lengths])


def transfer_function_texture(tf, samples=TRANSFER_FUNCTION_SAMPLES):
    """(emission density, extinction) sampled finely: a 1-row texture for post-classification."""
    s = np.linspace(0.0, 1.0, samples)
    rgba = np.concatenate([tf.emission_at(s), tf.extinction_at(s)[:, None]], axis=1)
    return float_texture((samples, 1), rgba, "RGBA32F")


def classified_texture(scalar, tf):
    """Pre-classification: (emission density, extinction) per voxel, interpolated later."""
    rgba = np.concatenate([tf.emission_at(scalar), tf.extinction_at(scalar)[..., None]], axis=-1)
    return volume_texture(rgba, format="RGBA32F")


def iso_textures(isosurfaces, size):
    """The isosurface table (paper §5.3) as two nearest-filtered textures: straight RGB +
    opacity of the first surface crossed, and the interpolation weight IP."""
    from ..core.isotable import build_iso_table
    values = [iso[0] for iso in isosurfaces]
    colours = [iso[1] for iso in isosurfaces]
    opacities = [iso[2] for iso in isosurfaces]
    table = build_iso_table(values, colours, opacities, size)
    colour_opacity, weight = table.packed()
    return (table_texture(colour_opacity, "RGBA32F", filtered=False),
            table_texture(weight, "R32F", filtered=False))


def isosurface_key(settings):
    return tuple((round(iso.value, 7), tuple(round(c, 6) for c in iso.colour),
                  round(iso.opacity, 6)) for iso in settings.enabled_isosurfaces())


@dataclass
class VolumeTextures:
    """What ``volume_draw.draw_volume`` binds for one volume and one frame plan."""
    box_min: tuple = (0.0, 0.0, 0.0)
    box_size: tuple = (1.0, 1.0, 1.0)
    table_size: int = 256
    plan: object = None
    scalar: object = None
    classified: object = None
    table: object = None
    transfer_function: object = None
    iso: object = None          # (colour_opacity texture, weight texture)
    iso_table_size: int = 256
    keys: dict = field(default_factory=dict)
    table_bake_ms: float = 0.0
    table_method: str = ""       # method of the table in use (INTEGRAL while editing)
    wanted_method: str = ""      # what the settings ask for; differs while provisional
    last_digest: str = None
    last_change: float = -1e9
    gpu_bytes: dict = field(default_factory=dict)

    @property
    def provisional(self):
        """A fast table stands in for the exact one until the edit settles."""
        return self.table is not None and self.table_method != self.wanted_method

    def _refresh(self, name, key, build, nbytes):
        if self.keys.get(name) != key:
            try:
                value = build()
            except MemoryError:
                raise
            except Exception as error:  # the gpu module reports allocation failures so
                raise TextureAllocationError(f"{name} texture: {error}") from error
            setattr(self, name, value)
            self.keys[name] = key
            self.gpu_bytes[name] = nbytes

    def _update_table(self, tf, settings, plan, interactive):
        """Bake the table stack when its inputs change. Interactively (the viewport), an
        exact table is first replaced by the fast integral-function one while the transfer
        function keeps changing, and baked exactly once it has been still for
        SETTLE_SECONDS (paper §6); final renders always bake what the settings ask for."""
        lengths = tuple(np.round(plan.table.lengths(), 9))
        wanted = self.wanted_method = settings.table_method
        digest = tf.digest()
        now = clock()
        if digest != self.last_digest:
            if self.last_digest is not None:
                self.last_change = now
            self.last_digest = digest
        method = wanted
        if (interactive and wanted == "EXACT" and self.keys.get("table") is not None
                and now - self.last_change < SETTLE_SECONDS):
            method = "INTEGRAL"
        key = (digest, self.table_size, method, lengths)
        if self.keys.get("table") == key:
            return

        def bake():
            start = time.perf_counter()
            stack = table_stack(tf, lengths, self.table_size, method.lower())
            self.table_bake_ms = (time.perf_counter() - start) * 1000.0
            self.table_method = method
            return table_stack_texture(stack)

        self._refresh("table", key, bake, len(lengths) * self.table_size ** 2 * 16)

    def update(self, data, tf, settings, plan, table_size, interactive=False):
        """Rebuild whatever the inputs changed; cheap when nothing did. ``interactive``:
        drawing for the viewport, where a fast provisional table is fine while editing."""
        self.plan = plan
        self.box_min, self.box_size = data.box_min, data.box_size
        self.table_size = int(table_size)
        classification = settings.classification
        mode = effective_mode(settings)
        voxels = data.scalar.size
        if classification == "PRE_CLASSIFIED" and mode != "ISOSURFACES":
            self._refresh("classified", (data.key, tf.digest()),
                          lambda: classified_texture(data.scalar, tf), voxels * 16)
        gradients = uses_gradients(settings, mode)
        if classification != "PRE_CLASSIFIED" or gradients:
            fmt = scalar_format(self.table_size, gradients)
            self._refresh("scalar", (data.key, fmt),
                          lambda: volume_texture(data.scalar, format=fmt),
                          voxels * (2 if fmt == "R16F" else 4))
        if mode != "DVR":
            key = (isosurface_key(settings), self.iso_table_size)
            self._refresh("iso", key,
                          lambda: iso_textures(key[0], self.iso_table_size),
                          self.iso_table_size ** 2 * 20)
        if mode == "ISOSURFACES":
            return self
        if classification == "PRE_INTEGRATED":
            self._update_table(tf, settings, plan, interactive)
        elif classification == "POST_CLASSIFIED":
            self._refresh("transfer_function", tf.digest(),
                          lambda: transfer_function_texture(tf), TRANSFER_FUNCTION_SAMPLES * 16)
        return self

    def free(self):
        for name in ("scalar", "classified", "table", "transfer_function", "iso"):
            setattr(self, name, None)
        self.keys.clear()
        self.gpu_bytes.clear()


class ResourceCache:
    """VolumeTextures per datablock (keyed by ``name_full`` so renames start afresh)."""

    def __init__(self):
        self._entries = {}

    def textures_for(self, key):
        entry = self._entries.get(key)
        if entry is None:
            entry = self._entries[key] = VolumeTextures()
        return entry

    def prune(self, live_keys):
        """Free resources of volumes that no longer exist."""
        for key in list(self._entries):
            if key not in live_keys:
                self._entries.pop(key).free()

    def clear(self):
        for entry in self._entries.values():
            entry.free()
        self._entries.clear()

    def __len__(self):
        return len(self._entries)

    def keys(self):
        return set(self._entries)


cache = ResourceCache()

# SPDX-License-Identifier: GPL-3.0-or-later
"""GPU resources per volume datablock, rebuilt only when their inputs change.

Each texture has a key of exactly what it depends on: the scalar texture on the voxel data,
the pre-integration table on its ``core.table_cache.TableKey``, the pre-classified texture on
data and transfer function. Only what the chosen classification uses is built ("model only
what a scene needs").

Pre-integration tables come from ``core.table_cache.baker``. Final renders wait for the exact
stack (baked on the worker while the other textures upload). The viewport never waits: until
the stack for the current ramp is ready it draws a provisional one-layer table with the fast
integral-function method, at most PROVISIONAL_MAX_SIZE², updated locally from the previous
provisional table where the edit allows (a few ms), and the worker bakes the exact stack once
the ramp has been still for EDIT_SETTLE_SECONDS.

There is no gradient texture: shading and isosurfaces take central differences of the
scalar texture in the shader (``gpu_shaders/gradient.glsl``, docs/design.md §9).
"""

from dataclasses import dataclass, field

import numpy as np

from ..core import preintegration
from ..core.render_plan import TableLengths
from ..core.table_cache import EDIT_SETTLE_SECONDS, TableKey, baker
from ..gpu_shaders.variants import VolumeVariant
from .textures import float_texture, table_stack_texture, table_texture, volume_texture


def clock():
    return baker.clock()


PROVISIONAL_MAX_SIZE = 256

# The viewport's light-transmittance volumes are at most this many voxels per edge: a 64³
# sweep takes ~30 ms, a 128³ one ~0.25 s (core/light_volume.py).
INTERACTIVE_LIGHT_EDGE = 64


# Post-classification reads the transfer function from a 1D lookup this fine, so its error
# is the sampling of the ray, not the resolution of the lookup.
TRANSFER_FUNCTION_SAMPLES = 4096


class TextureAllocationError(RuntimeError):
    """The GPU refused a texture (too large for this GPU: there is no size query for 3D
    textures, so this is how the limit is found)."""


def scalar_format(table_size, gradients=False):
    """Half floats resolve 2^-11 near s = 1: enough while table cells are >= 4x coarser.
    Gradients are differences of neighbouring scalars, which half floats would round to a
    few bits where the field varies slowly, so a scalar texture that gradients are taken
    from is R32F."""
    return "R16F" if table_size <= 256 and not gradients else "R32F"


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
    opacity of the first surface crossed, and the interpolation weight IP.
    ``isosurfaces``: ``core.shading.Isosurface`` values."""
    from ..core.isotable import build_iso_table
    table = build_iso_table([iso.value for iso in isosurfaces],
                            [iso.colour for iso in isosurfaces],
                            [iso.opacity for iso in isosurfaces], size)
    colour_opacity, weight = table.packed()
    return (table_texture(colour_opacity, "RGBA32F", filtered=False),
            table_texture(weight, "R32F", filtered=False))


@dataclass
class VolumeTextures:
    """What ``volume_draw.draw_volume`` binds for one volume and one frame plan."""
    box_min: tuple = (0.0, 0.0, 0.0)
    box_size: tuple = (1.0, 1.0, 1.0)
    table_size: int = 256
    table_lengths: TableLengths = None   # layers of the table texture in use
    table_choice: object = None          # core.table_plan.TableChoice of the exact stack
    plan: object = None
    scalar: object = None
    classified: object = None
    table: object = None
    transfer_function: object = None
    iso: object = None          # (colour_opacity texture, weight texture)
    iso_table_size: int = 256
    emission_scalar: object = None       # the emitting field's scalar texture
    emission_table: object = None        # its table stack
    emission_table_size: int = 0
    emission_table_lengths: TableLengths = None
    emission_provisional: bool = False   # viewport: one fast layer until the stack is baked
    colour: object = None                # the per-voxel colour (RGBA, RGB premultiplied)
    light_transmittance: tuple = ()      # scattering: one 3D texture per light
    light_keys: list = field(default_factory=list)
    light_bytes: dict = field(default_factory=dict)
    light_self: dict = field(default_factory=dict)        # self-shadow arrays per light
    light_casters_key: dict = field(default_factory=dict)  # what other volumes' shadow is in
    light_bake_ms: float = 0.0           # the last light-transmittance volume's time
    keys: dict = field(default_factory=dict)
    table_bake_ms: float = 0.0
    table_method: str = ""       # method of the table in use (INTEGRAL while provisional)
    provisional: bool = False    # a fast table stands in until the exact stack is baked
    bake_progress: float = None  # fraction of the exact stack baked, None when not baking
    warning: str = None          # why the exact stack could not be baked
    last_digest: str = None
    last_change: float = -1e9
    gpu_bytes: dict = field(default_factory=dict)
    _provisional_tf: object = None
    _provisional_table: object = None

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

    def _use_stack(self, key, stack, choice):
        self._refresh("table", key, lambda: table_stack_texture(stack), key.nbytes)
        self.table_size, self.table_lengths = key.size, TableLengths.of(key.lengths)
        self.table_choice, self.table_method = choice, key.method.upper()
        self.table_bake_ms = baker.bake_ms.get(key, self.table_bake_ms)
        self.provisional, self.bake_progress, self.warning = False, None, None

    def _table_request(self, tf, settings, plan):
        first, last = plan.table_range
        return (tf, first, last, settings.table_size, settings.table_method,
                "nearest" if plan.split else "ratio")

    def _start_table(self, request, owner, interactive):
        """Final renders: choose the stack and start its bake; returns what
        ``_finish_table`` waits for. The viewport: whatever is ready now (see module)."""
        tf = request[0]
        digest = tf.digest()
        now = clock()
        if digest != self.last_digest:   # an edit (after any frame, final or not)
            if self.last_digest is not None:
                self.last_change = now
            self.last_digest = digest
        ready = baker.ready(*request)
        if not interactive:
            # The worker chooses and bakes while this thread uploads the other textures.
            return ready or (None, baker.submit(owner, *request), None)
        if ready is not None:
            if self.keys.get("table") != ready[0]:
                self._use_stack(*ready)
            return None
        editing = now - self.last_change < EDIT_SETTLE_SECONDS
        pending = baker.submit(owner, *request, delay=EDIT_SETTLE_SECONDS if editing else 0.0)
        self.bake_progress = pending.progress
        self.warning = baker.error(owner)
        current = self.keys.get("table")
        if current is not None and current.digest == digest:
            return None   # same ramp, other lengths or size: the old stack serves meanwhile
        self._provisional_stack(tf, request[1])
        return None

    def _provisional_stack(self, tf, length):
        """One integral-method layer at ``length``: a local update of the last provisional
        table when only part of the ramp changed, else a full (fast) build."""
        size = min(self.table_size or 128, PROVISIONAL_MAX_SIZE)
        key = TableKey.of(tf, size, "integral", (length,))
        previous, previous_tf = self._provisional_table, self._provisional_tf
        if (previous is not None and previous.shape[0] == size
                and self.keys.get("table") is not None
                and self.keys["table"].lengths == key.lengths):
            changed = tf.changed_range(previous_tf)
            table = previous.copy()
            if changed is not None:
                preintegration.update_table(table, tf, length, *changed, method="integral")
        else:
            table = preintegration.build_table(tf, length, size, "integral")
        self._provisional_table, self._provisional_tf = table, tf
        self._refresh("table", key, lambda: table_stack_texture(table[None]), key.nbytes)
        self.table_size, self.table_lengths = size, TableLengths(length, 0.0, 1)
        self.table_method, self.provisional = "INTEGRAL", True

    def _finish_table(self, started, request, owner):
        key, stack, choice = started
        if not isinstance(stack, np.ndarray):
            stack.done.wait()
            # failed or cancelled on the worker: bake here, where errors raise
            key, stack, choice = baker.bake_now(owner, *request)
        self._use_stack(key, stack, choice)

    def _update_emission(self, data, tf, settings, plan, owner, interactive):
        """The emitting field's scalar texture and table stack: the same table range and
        length rule as the main stack, baked by the one baker under ``owner#emission``.
        Final renders bake it now (waiting); the viewport draws a provisional one-layer
        integral-method table until the exact stack is in the cache. For a pure emitter
        (no extinction) the partial-segment rule is exact, so one layer serves every length."""
        if data.emission is None or tf is None:
            raise ValueError(f"{owner}: the emission field has no data or transfer function")
        request = self._table_request(tf, settings, plan)
        first = request[1]
        name = owner + "#emission"
        key, stack, _choice = baker.ready(*request) or (None, None, None)
        if interactive:
            if stack is None:
                baker.submit(name, *request)
                size = min(self.table_size or 128, PROVISIONAL_MAX_SIZE)
                key = TableKey.of(tf, size, "integral", (first,))
                self._refresh("emission_table", key, lambda: table_stack_texture(
                    preintegration.build_table(tf, first, size, "integral")[None]), key.nbytes)
                self.emission_table_size = size
                self.emission_table_lengths = TableLengths(first, 0.0, 1)
                self.emission_provisional = True
        if stack is None and not interactive:
            key, stack, _choice = baker.bake_now(name, *request)
        if stack is not None:
            self._refresh("emission_table", key, lambda: table_stack_texture(stack), key.nbytes)
            self.emission_table_size = key.size
            self.emission_table_lengths = TableLengths.of(key.lengths)
            self.emission_provisional = False
        fmt = scalar_format(self.emission_table_size)
        self._refresh("emission_scalar", (data.key, fmt),
                      lambda: volume_texture(data.emission, format=fmt),
                      data.emission.size * (2 if fmt == "R16F" else 4))

    def update(self, data, tf, settings, plan, owner="", interactive=False, emission_tf=None,
               world=None):
        """Rebuild whatever the inputs changed; cheap when nothing did. ``settings``: a
        ``core.volume_settings.VolumeSettings``; ``interactive``: drawing for the viewport,
        which never waits for a table bake; ``owner``: the name table bakes are tracked
        under (the datablock's ``name_full``); ``emission_tf``: the emitting field's
        transfer function (``blender.ramp.emission_transfer_function``); ``world``: the
        object's world matrix (where scattering's lights shine from)."""
        self.plan = plan
        self.box_min, self.box_size = data.box_min, data.box_size
        variant = VolumeVariant.of(settings, plan)
        needed = variant.textures()      # exactly what the variant binds
        started = request = None
        if "table" in needed:
            request = self._table_request(tf, settings, plan)
            started = self._start_table(request, owner, interactive)
        if "classified" in needed:
            self._refresh("classified", (data.key, tf.digest()),
                          lambda: classified_texture(data.scalar, tf), data.scalar.size * 16)
        self._update_scalar(data, variant)
        if "iso" in needed:
            key = (settings.isosurfaces, self.iso_table_size)
            self._refresh("iso", key,
                          lambda: iso_textures(settings.isosurfaces, self.iso_table_size),
                          self.iso_table_size ** 2 * 20)
        if "transfer_function" in needed:
            self._refresh("transfer_function", tf.digest(),
                          lambda: transfer_function_texture(tf), TRANSFER_FUNCTION_SAMPLES * 16)
        if "emission_table" in needed:
            self._update_emission(data, emission_tf, settings, plan, owner, interactive)
        if "colour" in needed:
            if data.colour is None:
                raise ValueError(f"{owner}: the colour grids have no data")
            # half floats: RGB / A keeps 11 bits where the smoke is thin
            self._refresh("colour", data.key, lambda: volume_texture(data.colour,
                                                                     format="RGBA16F"),
                          data.colour.size * 2)
        if "light_transmittance" in needed:
            self._update_light_transmittance(data, tf, settings, world, interactive)
        if started is not None:
            self._finish_table(started, request, owner)
            self._update_scalar(data, variant)   # the chosen table size may need R32F
        return self

    def _update_light_transmittance(self, data, tf, settings, world, interactive):
        """One transmittance texture per light (core.light_volume), rebuilt only when the
        light, the volume's placement, its data or its extinction change: never for a
        camera move. The viewport builds it at most INTERACTIVE_LIGHT_EDGE voxels per edge
        (dragging a light stays interactive), final renders at the volume's resolution."""
        from ..core.light_volume import entry_faces, light_transmittance, with_face_texels
        from ..core.volume import VolumeGrid
        placement = np.asarray(data.centred_matrix(np.eye(4) if world is None else world))
        textures, keys = [], []
        for k, light in enumerate(settings.lights):
            edge = INTERACTIVE_LIGHT_EDGE if interactive else None
            key = (data.key, tf.digest(), light, placement.round(9).tobytes(), edge)
            keys.append(key)
            old = self.light_keys[k] if k < len(self.light_keys) else None
            if old == key:
                textures.append(self.light_transmittance[k])
                continue
            start = clock()
            grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size, object_matrix=placement)
            transmittance = light_transmittance(grid, tf, light, max_edge=edge)
            self.light_self[k] = transmittance
            self.light_casters_key[k] = None
            texels = with_face_texels(transmittance, entry_faces(grid, light))
            self.light_bytes[k] = texels.size * 2
            try:
                textures.append(volume_texture(texels, format="R16F"))
            except Exception as error:   # the gpu module reports allocation failures so
                raise TextureAllocationError(f"light transmittance texture: {error}") from error
            self.light_bake_ms = (clock() - start) * 1000.0
        self.light_transmittance, self.light_keys = tuple(textures), keys
        self.gpu_bytes["light_transmittance"] = sum(self.light_bytes.get(k, 0)
                                                    for k in range(len(textures)))

    def apply_casters(self, data, settings, world, casters):
        """Multiply other volumes' shadows into the light-transmittance textures:
        ``casters`` [(key, reference_media.Medium)] of the other visible volumes. Rebuilt
        only when a light's self-shadow or a caster changed."""
        from ..core.light_volume import (CASTER_EDGE, caster_transmittance, entry_faces,
                                         resample_linear, with_face_texels)
        from ..core.volume import VolumeGrid
        if not settings.lights:
            return
        placement = np.asarray(data.centred_matrix(np.eye(4) if world is None else world))
        grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size, object_matrix=placement)
        caster_keys = tuple(key for key, _medium in casters)
        media = [medium for _key, medium in casters]
        textures = list(self.light_transmittance)
        for k, light in enumerate(settings.lights):
            key = (self.light_keys[k], caster_keys)
            if self.light_casters_key.get(k) == key:
                continue
            own = self.light_self[k]
            self.light_casters_key[k] = key
            if not media and textures[k] is not None:
                continue                 # the self-shadow texture is already bound
            combined = with_face_texels(own, entry_faces(grid, light))
            if media:
                coarse = tuple(min(n, CASTER_EDGE) for n in own.shape)
                step = min(float(np.min(m.volume.world_voxel_size)) for m in media) / 2.0
                shadow = caster_transmittance(grid, media, light, coarse, step)
                # the casters' shadow on the faces is their border's (the face texels
                # bring the self-shadow to 1 on a face the light enters by, not theirs)
                combined *= np.pad(resample_linear(shadow, own.shape), 1, mode="edge")
            textures[k] = volume_texture(combined, format="R16F")
        self.light_transmittance = tuple(textures)

    def _update_scalar(self, data, variant):
        if variant.uses_scalar:
            fmt = scalar_format(self.table_size, variant.uses_gradient)
            self._refresh("scalar", (data.key, fmt),
                          lambda: volume_texture(data.scalar, format=fmt),
                          data.scalar.size * (2 if fmt == "R16F" else 4))

    def free(self):
        for name in ("scalar", "classified", "table", "transfer_function", "iso",
                     "emission_scalar", "emission_table", "colour"):
            setattr(self, name, None)
        self.light_transmittance, self.light_keys = (), []
        self.light_self.clear()
        self.light_casters_key.clear()
        self.keys.clear()
        self.gpu_bytes.clear()
        self._provisional_table = self._provisional_tf = None


class ResourceCache:
    """VolumeTextures per datablock (keyed by ``name_full`` so renames start afresh)."""

    def __init__(self):
        self._entries = {}

    def get(self, key):
        return self._entries.get(key)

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

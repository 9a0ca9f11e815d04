# SPDX-License-Identifier: GPL-3.0-or-later
"""GPU resources per volume datablock, rebuilt only when their inputs change.

Each texture has a key of exactly what it depends on: the scalar texture on the voxel data,
the pre-integration table on its ``core.table_cache.TableKey``, the pre-classified texture on
data and transfer function. Only what the variant's features use is built ("model only what
a scene needs"): each feature record (``gpu_shaders/features``) builds its own textures on
this object; ``VolumeTextures.update`` is the loop over them.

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
from ..gpu_shaders import features, variants
from ..gpu_shaders.features.frame import scalar_format
from .textures import table_stack_texture, volume_texture


def clock():
    return baker.clock()


PROVISIONAL_MAX_SIZE = 256

class TextureAllocationError(RuntimeError):
    """The GPU refused a texture (too large for this GPU: there is no size query for 3D
    textures, so this is how the limit is found)."""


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

    def refresh(self, name, key, build, nbytes):
        """Rebuild ``self.<name>`` with ``build()`` when ``key`` changed (``nbytes``: what it
        takes on the GPU); a texture the GPU refuses raises TextureAllocationError."""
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
        self.refresh("table", key, lambda: table_stack_texture(stack), key.nbytes)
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
        self.refresh("table", key, lambda: table_stack_texture(table[None]), key.nbytes)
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
                self.refresh("emission_table", key, lambda: table_stack_texture(
                    preintegration.build_table(tf, first, size, "integral")[None]), key.nbytes)
                self.emission_table_size = size
                self.emission_table_lengths = TableLengths(first, 0.0, 1)
                self.emission_provisional = True
        if stack is None and not interactive:
            key, stack, _choice = baker.bake_now(name, *request)
        if stack is not None:
            self.refresh("emission_table", key, lambda: table_stack_texture(stack), key.nbytes)
            self.emission_table_size = key.size
            self.emission_table_lengths = TableLengths.of(key.lengths)
            self.emission_provisional = False
        fmt = scalar_format(self.emission_table_size)
        self.refresh("emission_scalar", (data.key, fmt),
                      lambda: volume_texture(data.emission, format=fmt),
                      data.emission.size * (2 if fmt == "R16F" else 4))

    def start_table(self, tf, settings, plan, owner, interactive):
        """The pre-integration table of ``tf`` for this frame (PRE_INTEGRATED's texture):
        what ``_start_table`` chose; a callable that waits for the exact stack (final
        renders) or None."""
        request = self._table_request(tf, settings, plan)
        started = self._start_table(request, owner, interactive)
        if started is None:
            return None
        return lambda: self._finish_table(started, request, owner)

    def update_emission(self, data, tf, settings, plan, owner, interactive):
        """The emission field's scalar texture and table stack (EMISSION's textures)."""
        self._update_emission(data, tf, settings, plan, owner, interactive)

    def update(self, data, tf, settings, plan, owner="", interactive=False, emission_tf=None,
               world=None):
        """Rebuild whatever the inputs changed; cheap when nothing did. ``settings``: a
        ``core.volume_settings.VolumeSettings``; ``interactive``: drawing for the viewport,
        which never waits for a table bake; ``owner``: the name table bakes are tracked
        under (the datablock's ``name_full``); ``emission_tf``: the emitting field's
        transfer function (``blender.ramp.emission_transfer_function``); ``world``: the
        object's world matrix (where scattering's lights shine from). Each of the
        variant's features builds its own textures (exactly what the variant binds)."""
        self.plan = plan
        self.box_min, self.box_size = data.box_min, data.box_size
        variant = variants.VolumeVariant.of(settings, plan)
        variant.build_textures(self, features.TextureInputs(
            variant, data, tf, settings, plan, owner, interactive, emission_tf, world))
        return self

    def apply_casters(self, data, settings, world, casters):
        """Multiply other volumes' shadows into the light-transmittance textures
        (``features.lights.apply_casters``)."""
        from ..gpu_shaders.features.lights import apply_casters
        apply_casters(self, data, settings, world, casters)

    def free(self):
        for name in self.keys:       # every texture refresh built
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

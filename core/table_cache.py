# SPDX-License-Identifier: GPL-3.0-or-later
"""One cache of pre-integration table stacks and the thread that bakes them (bpy-free).

A stack is keyed by everything it depends on (:class:`TableKey`: transfer-function digest,
size, method, layer lengths), so equal keys are equal tables wherever they were baked: the
viewport, a final render and the baked Images all take their stacks from here.

Baking never has to block drawing: :class:`TableBaker` runs requests on one worker thread
(numpy releases the GIL in its kernels), newest request per owner first, the previous one
cancelled between its planning's measurements or its bake's row blocks. A finished request
whose transfer function differs from the owner's last stack only on part of the scalar
range is a *local update* of that stack (paper
§3.5, :func:`core.preintegration.update_table`) when that touches at most
``preintegration.REBUILD_AREA`` of the entries; wider edits rebuild. Progress (0..1) is
reported per owner.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
import threading
import time

import numpy as np

from . import preintegration
from .table_plan import Cancelled, ChoiceCache

CACHE_BYTES = 384 * 1024 * 1024
LOCAL_UPDATE_MAX_AREA = preintegration.REBUILD_AREA
# An edit is "settled" once the transfer function has not changed for this long (seconds):
# exact bakes wait for it, so dragging a stop does not start a bake per redraw.
EDIT_SETTLE_SECONDS = 0.15
ROWS_PER_BLOCK = 32


@dataclass(frozen=True)
class TableKey:
    digest: str
    size: int
    method: str          # "exact" or "integral"
    lengths: tuple       # world lengths of the layers, ascending, rounded to 9 digits

    @classmethod
    def of(cls, tf, size, method, lengths):
        return cls(tf.digest(), int(size), method.lower(),
                   tuple(round(float(v), 9) for v in lengths))

    @property
    def nbytes(self):
        return len(self.lengths) * self.size * self.size * 16


class TableCache:
    """Stacks (float32 ``(layers, N, N, 4)``) by key, least recently used dropped past
    ``max_bytes``. Thread-safe."""

    def __init__(self, max_bytes=CACHE_BYTES):
        self.max_bytes = max_bytes
        self._stacks = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key):
        with self._lock:
            stack = self._stacks.get(key)
            if stack is not None:
                self._stacks.move_to_end(key)
            return stack

    def put(self, key, stack):
        stack.setflags(write=False)   # shared between threads and owners: never edited
        with self._lock:
            self._stacks[key] = stack
            self._stacks.move_to_end(key)
            total = sum(s.nbytes for s in self._stacks.values())
            while total > self.max_bytes and len(self._stacks) > 1:
                _, dropped = self._stacks.popitem(last=False)
                total -= dropped.nbytes

    def nbytes(self):
        with self._lock:
            return sum(s.nbytes for s in self._stacks.values())

    def clear(self):
        with self._lock:
            self._stacks.clear()

    def __len__(self):
        return len(self._stacks)


def affected_area(size, changed):
    """Fraction of a table's entries a local update over ``changed`` = (lo, hi) recomputes."""
    if changed is None:
        return 0.0
    blocks = preintegration.affected_blocks(size, *changed)
    return sum((r.stop - r.start) * (c.stop - c.start) for r, c in blocks) / size ** 2


def bake_stack(tf, key, *, base=None, base_tf=None, progress=None, cancelled=None):
    """The stack of ``key`` for ``tf``: a local update of ``base`` (the stack of ``base_tf``,
    same size, method and lengths) where the edit is narrow, else built layer by layer in
    blocks of rows. ``progress(fraction)`` is called as it goes; ``cancelled()`` returning
    True raises :class:`Cancelled`."""
    layers, n = len(key.lengths), key.size
    changed = tf.changed_range(base_tf) if base is not None else None
    local = (base is not None and base.shape == (layers, n, n, 4)
             and affected_area(n, changed) <= LOCAL_UPDATE_MAX_AREA)
    stack = np.array(base, dtype=np.float32) if local else np.empty((layers, n, n, 4),
                                                                   np.float32)
    if local and changed is None:
        return stack
    for layer, length in enumerate(key.lengths):
        if cancelled is not None and cancelled():
            raise Cancelled()
        if local:
            preintegration.update_table(stack[layer], tf, length, *changed, method=key.method)
        elif key.method == "integral":
            stack[layer] = preintegration.build_table(tf, length, n, "integral")
        else:
            builder = preintegration.TableBuilder(tf, length, n, "exact")
            for r0 in range(0, n, ROWS_PER_BLOCK):
                if cancelled is not None and cancelled():
                    raise Cancelled()
                r1 = min(r0 + ROWS_PER_BLOCK, n)
                stack[layer, r0:r1] = builder.rows(r0, r1)
                if progress is not None:
                    progress((layer + r1 / n) / layers)
        if progress is not None:
            progress((layer + 1) / layers)
    return stack


@dataclass
class TableRequest:
    """What an owner (a volume) wants: the stack for ``tf`` over ``first``..``last`` at
    ``size`` (None: chosen by error and cost) with ``method``; not started before
    ``not_before`` (monotonic seconds: an edit still in progress)."""
    owner: str
    tf: object
    first: float
    last: float
    size: object
    method: str
    rule: str = "ratio"
    not_before: float = 0.0
    key: TableKey = None
    progress: float = 0.0
    cancelled: bool = False
    done: threading.Event = field(default_factory=threading.Event)
    error: str = None

    def same_as(self, other):
        return (other is not None and self.tf.digest() == other.tf.digest()
                and (self.first, self.last, self.size, self.method, self.rule)
                == (other.first, other.last, other.size, other.method, other.rule))


class TableBaker:
    """Choices, stacks and the worker thread that makes them. ``clock`` is monotonic."""

    def __init__(self, cache=None, choices=None, clock=time.monotonic):
        self.cache = cache if cache is not None else TableCache()
        self.choices = choices if choices is not None else ChoiceCache()
        self.clock = clock
        self._pending = {}      # owner -> TableRequest not yet started
        self._running = None
        self._latest = {}       # owner -> (key, tf) of its last finished stack
        self._errors = {}       # owner -> message of its last failed request
        self._lock = threading.Condition()
        self._thread = None
        self._stopping = False
        self.finished = 0       # count of finished requests (a redraw trigger)
        self.bake_ms = {}       # key -> milliseconds its bake took

    # ------------------------------------------------------------------ synchronous use
    def choose(self, tf, first, last, size, method, rule="ratio", cancelled=None):
        return self.choices.choose(tf, first, last, size, method.lower(), rule, cancelled)

    def key_for(self, tf, first, last, size, method, rule="ratio", cancelled=None):
        choice = self.choose(tf, first, last, size, method, rule, cancelled)
        return TableKey.of(tf, choice.size, method, choice.lengths), choice

    def ready(self, tf, first, last, size, method, rule="ratio"):
        """(key, stack, choice) when the request was chosen and its stack is in the cache,
        else None; never measures or bakes (the draw path asks this)."""
        choice = self.choices.get(tf, first, last, size, method.lower(), rule)
        if choice is None:
            return None
        key = TableKey.of(tf, choice.size, method, choice.lengths)
        stack = self.cache.get(key)
        return None if stack is None else (key, stack, choice)

    def bake_now(self, owner, tf, first, last, size, method, rule="ratio"):
        """(key, stack, choice) for the request, baked in the calling thread unless cached or
        being baked by the worker (then waited for)."""
        key, choice = self.key_for(tf, first, last, size, method, rule)
        stack = self.cache.get(key)
        if stack is not None:
            return key, stack, choice
        with self._lock:
            running = self._running
        if running is not None and running.key == key:
            running.done.wait()
            stack = self.cache.get(key)
            if stack is not None:
                return key, stack, choice
        stack = self._bake(owner, tf, key)
        return key, stack, choice

    def _bake(self, owner, tf, key, request=None):
        base = base_tf = None
        with self._lock:
            latest = self._latest.get(owner)
        if latest is not None:
            base_key, base_tf = latest
            if (base_key.size, base_key.method, base_key.lengths) == (key.size, key.method,
                                                                      key.lengths):
                base = self.cache.get(base_key)
        progress = cancelled = None
        if request is not None:
            progress = lambda f: setattr(request, "progress", f)  # noqa: E731
            cancelled = lambda: request.cancelled or self._stopping  # noqa: E731
        start = time.perf_counter()
        stack = bake_stack(tf, key, base=base, base_tf=base_tf if base is not None else None,
                           progress=progress, cancelled=cancelled)
        self.bake_ms[key] = (time.perf_counter() - start) * 1000.0
        if len(self.bake_ms) > 256:
            self.bake_ms.pop(next(iter(self.bake_ms)))
        self.cache.put(key, stack)
        with self._lock:
            self._latest[owner] = (key, tf)
        return stack

    # ------------------------------------------------------------------ the worker
    def submit(self, owner, tf, first, last, size, method, rule="ratio", delay=0.0):
        """Ask for a stack without waiting. Replaces the owner's pending request and cancels
        its running one when it asks for something else. Returns the request."""
        request = TableRequest(owner, tf, float(first), float(last), size, method.lower(),
                               rule, self.clock() + delay)
        with self._lock:
            running = self._running
            if running is not None and running.owner == owner:
                if request.same_as(running):
                    self._pending.pop(owner, None)
                    return running
                running.cancelled = True
            pending = self._pending.get(owner)
            if request.same_as(pending):
                pending.not_before = max(pending.not_before, request.not_before)
                return pending
            self._pending[owner] = request
            self._errors.pop(owner, None)
            self._start()
            self._lock.notify_all()
        return request

    def progress(self, owner):
        """Fraction done of the owner's request in progress, None when none is."""
        with self._lock:
            if self._running is not None and self._running.owner == owner:
                return self._running.progress
            return 0.0 if owner in self._pending else None

    def error(self, owner):
        with self._lock:
            return self._errors.get(owner)

    def busy(self):
        with self._lock:
            return self._running is not None or bool(self._pending)

    def wait_idle(self, timeout=30.0):
        """Block until every request is done (tests and final renders)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._running is not None or self._pending:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return False
                # a delayed request is due early when someone waits for it
                for request in self._pending.values():
                    request.not_before = 0.0
                self._lock.notify_all()
                self._lock.wait(min(remaining, 0.05))
        return True

    def _start(self):
        if self._thread is None or not self._thread.is_alive():
            self._stopping = False
            self._thread = threading.Thread(target=self._work, name="PIV table baker",
                                            daemon=True)
            self._thread.start()

    def _next_request(self):
        """The due pending request with the earliest start (called with the lock held)."""
        while not self._stopping:
            now = self.clock()
            due = [r for r in self._pending.values() if r.not_before <= now]
            if due:
                request = min(due, key=lambda r: r.not_before)
                del self._pending[request.owner]
                self._running = request
                return request
            wait = min((r.not_before - now for r in self._pending.values()), default=None)
            self._lock.wait(timeout=wait if wait is not None else 0.5)
            if not self._pending and wait is None:
                return None
        return None

    def _work(self):
        while True:
            with self._lock:
                request = self._next_request()
                if request is None:
                    self._thread = None
                    self._lock.notify_all()
                    return
            try:
                # planning stops, like the bake, when a newer request replaces this one
                request.key, _choice = self.key_for(
                    request.tf, request.first, request.last, request.size, request.method,
                    request.rule, cancelled=lambda: request.cancelled or self._stopping)
                if self.cache.get(request.key) is None:
                    self._bake(request.owner, request.tf, request.key, request)
            except Cancelled:
                pass
            except (ValueError, FloatingPointError, MemoryError) as error:
                request.error = str(error)
                with self._lock:
                    self._errors[request.owner] = f"table bake failed: {error}"
            finally:
                request.done.set()
                with self._lock:
                    self._running = None
                    self.finished += 1
                    self._lock.notify_all()

    def stop(self, timeout=5.0):
        """Cancel everything and end the worker (unregister)."""
        with self._lock:
            self._stopping = True
            self._pending.clear()
            if self._running is not None:
                self._running.cancelled = True
            thread = self._thread
            self._lock.notify_all()
        if thread is not None:
            thread.join(timeout)
        with self._lock:
            self._thread = None
            self._stopping = False

    def prune(self, live_owners):
        """Forget what is kept per owner for owners that no longer exist."""
        with self._lock:
            for owner in [o for o in self._latest if o not in live_owners]:
                del self._latest[owner]
            for owner in [o for o in self._errors if o not in live_owners]:
                del self._errors[owner]

    def forget(self, owner=None):
        with self._lock:
            if owner is None:
                self._latest.clear()
                self._errors.clear()
            else:
                self._latest.pop(owner, None)
                self._errors.pop(owner, None)


baker = TableBaker()

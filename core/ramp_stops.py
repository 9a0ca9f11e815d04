# SPDX-License-Identifier: GPL-3.0-or-later
"""What a Blender ColorRamp can hold, decided in one place (bpy-free).

Blender's ColorRamp holds at most ``MAX_STOPS`` (32) elements and refuses the 33rd only
after the ramp was already rebuilt, so every path that sets a ramp (the scripting API,
presets and their validation, the generated emission ramps, copies between ramps) asks
``check_stops`` *before* anything changes. A generator that makes more stops (a 256-entry
colour map) reduces them with ``reduce_stops``, which returns the exact error it made.
"""

import heapq
import math

import numpy as np

__all__ = ["INTERPOLATIONS", "MAX_REDUCE_INPUT", "MAX_STOPS", "check_stops", "reduce_stops",
           "show"]

MAX_STOPS = 32                   # Blender's MAXCOLORBAND
MAX_REDUCE_INPUT = 65536         # stops reduce_stops takes (a 16-bit LUT)
FLOAT32_MAX = float(np.finfo(np.float32).max)   # Blender stores ramp colours as float32
INTERPOLATIONS = ("LINEAR", "CONSTANT", "EASE", "CARDINAL", "B_SPLINE")


def show(value, limit=40):
    """A short repr of an untrusted value for a message (never raises: a 5000-digit int's
    repr does)."""
    try:
        text = repr(value)
    except (ValueError, RecursionError):
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _finite(value, where):
    """``value`` as a float that float32 holds, else ValueError naming ``where``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ValueError(f"{where}: must be a number, got {show(value)}")
    try:
        number = float(value)
    except (OverflowError, ValueError):
        raise ValueError(f"{where}: is not a finite number") from None
    if not math.isfinite(number):
        raise ValueError(f"{where}: {number} is not a finite number")
    if abs(number) > FLOAT32_MAX:
        raise ValueError(f"{where}: {number:g} is beyond float32 (what a ColorRamp stores)")
    return number


def check_stops(positions, rgba, interpolation="LINEAR", what="ramp"):
    """(positions, rgba, interpolation) normalised (floats, 4-tuples) when a ColorRamp can
    hold them: 1 to ``MAX_STOPS`` stops, positions finite in [0, 1] and not decreasing (a tie
    is a jump), one colour of 4 finite float32 numbers per position, a known interpolation.
    Otherwise ValueError naming ``what`` and the stop. Checks the count before reading the
    stops, so a huge list costs nothing."""
    if isinstance(positions, np.ndarray):
        if positions.ndim != 1:
            raise ValueError(f"{what}.positions: must be one list of numbers")
        positions = positions.tolist()
    try:
        positions = list(positions)
    except TypeError:
        raise ValueError(f"{what}.positions: must be a list of numbers") from None
    count = len(positions)
    if count < 1:
        raise ValueError(f"{what}: needs at least one stop (got none)")
    if count > MAX_STOPS:
        raise ValueError(f"{what}: {count} stops; a ColorRamp holds at most {MAX_STOPS} "
                         "(reduce_stops / api.reduce_ramp fits more within a stated error)")
    if isinstance(rgba, np.ndarray):
        rgba = rgba.tolist() if rgba.ndim >= 1 else None
    try:
        colours = list(rgba)
    except TypeError:
        colours = None
    if colours is None or len(colours) != count:
        got = "none" if colours is None else len(colours)
        raise ValueError(f"{what}.colours: must give one colour per position ({count}), "
                         f"got {got}")
    out_positions = []
    for i, position in enumerate(positions):
        number = _finite(position, f"{what}.positions[{i}]")
        if not 0.0 <= number <= 1.0:
            raise ValueError(f"{what}.positions[{i}]: {number} is outside [0, 1]")
        if out_positions and number < out_positions[-1]:
            raise ValueError(f"{what}.positions: must not decrease (position {i} is "
                             f"{number}, after {out_positions[-1]})")
        out_positions.append(number)
    out_colours = []
    for i, colour in enumerate(colours):
        try:
            channels = list(colour)
        except TypeError:
            channels = None
        if channels is None or len(channels) != 4:
            raise ValueError(f"{what}.colours[{i}]: must be a list of 4 numbers (RGBA), got "
                             f"{show(colour, 60)}")
        out_colours.append(tuple(_finite(c, f"{what}.colours[{i}][{k}]")
                                 for k, c in enumerate(channels)))
    if isinstance(interpolation, str) and interpolation.upper() in INTERPOLATIONS:
        interpolation = interpolation.upper()      # as TransferFunction.from_ramp takes it
    if not isinstance(interpolation, str) or interpolation not in INTERPOLATIONS:
        raise ValueError(f"{what}.interpolation: {show(interpolation)} is not one of "
                         f"{list(INTERPOLATIONS)}")
    return out_positions, out_colours, interpolation


def _segment_error(p, rgba, a, b):
    """Max abs difference between the original stops strictly between ``a`` and ``b`` and
    the straight segment from stop a to stop b (0 when none lie between)."""
    if b - a < 2 or p[b] == p[a]:
        return 0.0
    t = (p[a + 1:b] - p[a]) / (p[b] - p[a])
    chord = rgba[a] + t[:, None] * (rgba[b] - rgba[a])
    return float(np.abs(rgba[a + 1:b] - chord).max())


def reduce_stops(positions, rgba, max_stops=MAX_STOPS, interpolation="LINEAR"):
    """(positions, rgba, error): at most ``max_stops`` of the stops of a LINEAR ramp whose
    piecewise-linear curve is within ``error`` of the original's everywhere (the sup over
    every position, in every channel; exact, not an estimate: two piecewise-linear curves
    differ most at a knot, and the kept stops are original stops). Greedy: the stop whose
    removal changes the curve least goes first. The ends and jumps (tied positions) are
    kept while stops remain to remove elsewhere; stops strictly inside a tie change
    nothing and go first. A ramp Blender already holds comes back as it is, error 0."""
    if interpolation != "LINEAR":
        raise ValueError(f"ramp: only LINEAR ramps are reduced (their error is exact), got "
                         f"{interpolation!r}")
    if not (isinstance(max_stops, int) and 2 <= max_stops <= MAX_STOPS):
        raise ValueError(f"ramp: max_stops must be an integer in [2, {MAX_STOPS}], got "
                         f"{max_stops!r}")
    count = len(positions)
    if count > MAX_REDUCE_INPUT:
        raise ValueError(f"ramp: {count} stops; reduce_stops takes at most "
                         f"{MAX_REDUCE_INPUT}")
    if count <= max_stops:
        checked_p, checked_rgba, _ = check_stops(positions, rgba, interpolation)
        return checked_p, checked_rgba, 0.0
    p = np.asarray(positions, dtype=np.float64)
    values = np.asarray(rgba, dtype=np.float64)
    if p.ndim != 1 or values.shape != (count, 4):
        raise ValueError(f"ramp: positions must be one list and colours ({count}, 4), got "
                         f"{p.shape} and {values.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(values))):
        raise ValueError("ramp: positions and colours must be finite")
    if np.any(p < 0.0) or np.any(p > 1.0) or np.any(np.diff(p) < 0.0):
        raise ValueError("ramp: positions must lie in [0, 1] and not decrease")
    # Stops strictly inside a run of equal positions change neither side of the jump.
    inside_tie = np.zeros(count, dtype=bool)
    inside_tie[1:-1] = (p[1:-1] == p[:-2]) & (p[1:-1] == p[2:])
    keep = np.flatnonzero(~inside_tie)
    p, values = p[keep], values[keep]
    n = p.size
    previous, following = np.arange(-1, n - 1), np.arange(1, n + 1)
    alive = np.ones(n, dtype=bool)
    stamp = np.zeros(n, dtype=np.int64)
    heap = []

    def push(j):
        stamp[j] += 1
        heapq.heappush(heap, (_segment_error(p, values, previous[j], following[j]),
                              int(stamp[j]), j))

    for j in range(1, n - 1):
        push(j)
    remaining = n
    while remaining > max_stops:
        _cost, version, j = heapq.heappop(heap)
        if not alive[j] or version != stamp[j]:
            continue
        alive[j] = False
        a, b = previous[j], following[j]
        following[a], previous[b] = b, a
        remaining -= 1
        for neighbour in (a, b):
            if 0 < neighbour < n - 1:
                push(neighbour)
    kept = np.flatnonzero(alive)
    error = max(_segment_error(p, values, a, b) for a, b in zip(kept[:-1], kept[1:]))
    return ([float(x) for x in p[kept]], [tuple(map(float, c)) for c in values[kept]],
            float(error))

# SPDX-License-Identifier: GPL-3.0-or-later
"""Procedural volumetric effects without a simulation, bpy-free and deterministic.

``generate(name, n, time, seed, parameters, loop=None, velocity=False)`` returns
``{grid name: float32 array (n, n, n) in [0, 1]}`` over the cube [-1, 1]³ (x, y, z; z up):
``density`` (what absorbs or scatters) and, for fire and magic, ``flame`` (what glows). The
same arguments give the same arrays (numpy's PCG64 lattices, float32 arithmetic in a fixed
order: bit for bit on one machine; CPUs whose matrix kernels differ may differ in the last
bit).

**Time.** ``time`` is in seconds. The effects' media move: a smooth noise texture is carried
by a velocity field (the effect's own flow: rising for flames, smoke and steam, expanding and
rolling for a fireball, drifting for fog, turning for a portal, plus curl noise, which is
divergence-free, for turbulence). Advection uses two phases of a *flow map*: each phase
samples a noise texture at ``x - v(x)·(τ - T/2)``, ``τ`` the time since the texture was last
renewed (every flow period ``T``), and fades in and out (weights sin²(πτ/T), which sum to 1
with the phases half a period apart and change slowest at a renewal); their blend is
rescaled to keep the noise's contrast. Each renewal takes a new texture, so nothing repeats
unless asked to. A flame's sway and stretch move its shape and texture together; its
height flickers and its tip pinches off a few times a second, gaps rising with the gas.
The noise is value noise on a periodic 64³ lattice, interpolated separably (three small
matrix products per octave over the lattice cells in reach) and summed as fBm; the flow map
samples it with one trilinear gather per phase, inside the box that holds the medium.

**One-shot effects** (``ONE_SHOT``: the fireball, which also makes the muzzle flash and the
dust burst) play once over their ``duration`` parameter: nothing before time 0 or after the
end. **Loops**: any other generator given ``loop=P`` (seconds) is periodic in time with
period P exactly: the flow period is P divided by a whole number, the texture renewals are
counted modulo it, and every other rate (a flicker, a pinch-off, a pulse, a turn) is rounded
to a whole number of cycles per P. ``duration(name, parameters, loop)`` says how long an
effect lasts (blender/presets.py turns it into frames: ``loop_frames``, ``effect_range``).

**Velocity** (``velocity=True`` adds the grid ``velocity``, float32 (n, n, n, 3)): the
velocity at which the effect is seen to move at time ``time``, at the voxel centres, in box
units per second (the box is [-1, 1]³; an effect volume is that box at object scale, so
multiply by the object's scale for Blender units per second; the object's own motion is not
in it), components along the grid's x, y, z (z up): what a motion-vector pass projects by the
camera. It is the flow that carries the medium's texture plus the motion of the effect's
shape (a flame's sway, a fireball's growth and rise, a portal's turn), the flow scaled down
where the shape holds still while its medium streams through it (a flame's steady base, a
fog bank's edge): there the picture does not move although the gas does. The scale is the
least-squares one (over 5³ voxels) that makes advecting the frame by the velocity reproduce
how the frame changes (``_seen_velocity``), so ``grids(x, t + dt) ≈ grids(x - velocity(x)·dt,
t)`` (Eulerian, backward), tested against the generated frames. Outside the box that holds
the medium it is 0.

**What each effect must show over its frames** (each has a measure, stated in
tests/core/test_effects.py, that the box-sided, constant-size effects before it failed):

- ``fireball`` (explosion): bursts out fast then slows (its radius grows every frame over
  the first 60 % of its life, to over twice the first's), rolls (its texture carried round a
  ring vortex: up the middle, over the top, down the sides), cools (its flame-weighted
  temperature falls every frame from white heat, the top of its blackbody ramp, to under a
  tenth), turns to smoke (the smoke's share of the medium rises) and fades (its mass ends
  under a tenth of its peak). Muzzle flash: the same in under 0.3 s, white-hot, stretched
  along x (the barrel), little smoke while it burns. Dust burst: no flame, a brown cloud
  that bursts out (radius × 1.8) and settles away (mass under a fifth of its peak).
- ``cone_flame`` (candle, torch, blue gas flame, campfire of five flames): flickers (its
  silhouette changes between frames, its tip's height varies), licks (tongues up its
  sides, its tip sways: the silhouette is not left-right symmetric) and separates (pieces
  pinch off its tip and rise away); soot rises above the campfire and the torch.
- ``plume`` (steam, smoke plume): rises (a frame 1/6 s later matches best shifted up),
  spreads with height; steam is thin, bright, ridged wisps (a small share of the box's face,
  little of it dense, unlike a cumulus) whose coverage falls with height; the smoke plume a
  billowing column that widens 1.5 × from its foot to its middle.
- ``height_fog`` (ground fog, poison gas): lies on the ground (85 % of its mass in the lowest
  30 %), its footprint round (no box corners), its edges soft (column density falling over
  a margin, nothing at the box's faces) and thinning toward the edge (a bank, no vertical
  sides); it drifts and churns.
- ``billow_cloud`` (cumulus): keeps its extent (coverage within 10 %) and flat base while its
  billows churn.
- ``orb``: its shells travel outward and its glow beats; ``portal``: its arms turn at its
  speed; ``nebula``: its filaments drift and evolve slowly, keeping its extent.

``GENERATORS`` lists them with their parameters' allowed ranges (the preset schema checks
presets against it).

The noise (value noise, fBm, noise of time, loop rates) is :mod:`core.effect_noise`; the box
that holds a medium, its flow (curl noise, the flow map) and the seen velocity are
:mod:`core.effect_flow`; the generators themselves are here.
"""

from __future__ import annotations

import hashlib
import inspect
import math
from pathlib import Path

import numpy as np

from .effect_flow import ZERO, Box, curl_noise, effect_grids, empty_grids, flow_noise
from .effect_noise import F32, flow_period, smoothstep, time_noise, time_noise_rate, whole_rate

__all__ = ["GENERATORS", "LOOP_RANGE", "ONE_SHOT", "RESOLUTIONS", "SOURCE_MODULES",
           "check_loop", "check_parameters", "duration", "generate", "source_digest"]

# The preset schema's resolution tiers (voxels per edge).
RESOLUTIONS = {"low": 32, "medium": 64, "high": 128}
LOOP_RANGE = (0.25, 60.0)     # seconds a loop may last
# The modules the grids come from, this one first: their source is what a thumbnail shows.
SOURCE_MODULES = ("effects.py", "effect_noise.py", "effect_flow.py")


# ------------------------------------------------------------------ the effects

def fireball(n, time=0.0, seed=0, period=None, with_velocity=False, radius=0.55,
             turbulence=0.35, heat=1.0, speed=0.4, duration=1.5, rise=0.3, smoke=0.7,
             stretch=0.0):
    """An explosion over ``duration`` seconds: a ball that bursts out to ``radius`` (fast,
    then slowing), rises by ``rise`` and rolls (its texture carried round a ring vortex and
    curl noise at ``speed``), its ``heat`` cooling from white-hot to nothing as its
    ``smoke`` thickens and then fades. ``stretch`` elongates it along x."""
    age = time / duration
    if not 0.0 <= age < 1.0:
        return empty_grids(n, with_velocity)
    g = 5.0
    grow = (1.0 - math.exp(-g * age)) / (1.0 - math.exp(-g))
    size = radius * (0.25 + 0.75 * grow)
    growth = radius * 0.75 * g * math.exp(-g * age) / (1.0 - math.exp(-g)) / duration
    centre_z = rise * (age - 0.5)
    axes_scale = (1.0 + stretch, 1.0, 1.0)
    reach = [size * axes_scale[a] * (1.0 + turbulence) * 1.2 for a in range(3)]
    box = Box(n, (-reach[0], -reach[1], centre_z - reach[2]),
               (reach[0], reach[1], centre_z + reach[2]))
    origin = (0.0, 0.0, centre_z)
    scale = [1.0 / (size * axes_scale[a]) for a in range(3)]
    qx, qy, qz = box.x * F32(scale[0]), box.y * F32(scale[1]), (box.z - F32(centre_z)) * \
        F32(scale[2])
    # the roll: up through the middle, out over the top, down the sides (a ring vortex)
    rho = np.sqrt(qx * qx + qy * qy) + F32(1e-6)
    curl = curl_noise(box, seed + 1, 1.2, speed, ((0.0, 0.0, centre_z), scale))
    ring = F32(1.2 * speed) * np.exp(-((rho - 0.6) ** 2 + qz * qz) / F32(0.35))
    roll = [curl[0] + ring * qz * qx / rho, curl[1] + ring * qz * qy / rho,
            curl[2] - ring * (rho - F32(0.6))]
    flow = flow_period(min(0.5, duration / 2.0), None)
    noise = flow_noise(box, time, seed, roll, flow, 2.0, 4, frame=(origin, scale))

    def build(textures, delta):
        """The grids ``delta`` seconds on (the ball grown, risen, cooled), from ``textures``
        (the rolled noise then)."""
        texture, = textures
        later = (time + delta) / duration
        size_then = radius * (0.25 + 0.75 * (1.0 - math.exp(-g * later)) / (1.0 - math.exp(-g)))
        then_z = rise * (later - 0.5)
        ux = box.x / F32(size_then * axes_scale[0])
        uy = box.y / F32(size_then)
        uz = (box.z - F32(then_z)) / F32(size_then)
        r = np.sqrt(ux * ux + uy * uy + uz * uz)
        cooling = heat * math.exp(-2.2 * max(later - 0.1, 0.0)) \
            * (1.0 - float(smoothstep(0.75, 0.98, later)))
        burning = 1.05 - 0.7 * later           # the burning core shrinks inside the smoke
        soot = (0.1 + 0.25 * smoke) * (1.0 - later) + smoke * float(smoothstep(0.0, 0.45, later))
        fade = 1.0 - float(smoothstep(0.5, 1.0, later))
        surface = 1.0 + turbulence * texture * F32(0.6 + 0.4 * later)
        ball = smoothstep(surface + 0.12, surface - 0.3, r)
        flame = F32(cooling) * smoothstep(surface * burning, surface * burning * 0.55, r) \
            * np.clip(0.85 + 0.45 * texture, 0.0, 1.0)
        return {"density": ball * F32(soot * fade) * (0.75 + 0.25 * texture), "flame": flame}
    # everything moves with the gas: the growth, the rise and the roll; the clock burns it out
    motion = [F32(growth * axes_scale[0]) * qx + F32(size * axes_scale[0]) * roll[0],
              F32(growth) * qy + F32(size) * roll[1],
              F32(rise / duration) + F32(growth) * qz + F32(size) * roll[2]]
    return effect_grids(box, with_velocity, build, [noise], ZERO, motion)


def _plume_density(box, noise, base, width, spread, wisps, dissipation, amount, time, seed,
                   period):
    """A column of smoke from z = ``base`` up: widening with height, bent and wobbling, its
    texture ``noise`` (carried upward), billowy or (``wisps``) thin ridged sheets, thinning
    with height (``dissipation``) and fading before the box's top."""
    span = max(1e-3, 1.0 - base)
    h = np.clip((box.z - F32(base)) / F32(span), 0.0, 1.0)
    radius = F32(width) * (1.0 + F32(2.5 * spread) * h)
    lean = time_noise(time - h * F32(span / 0.8), seed + 5, 0.6, period)
    lean_y = time_noise(time - h * F32(span / 0.8), seed + 6, 0.6, period)
    ax = F32(0.25 * spread) * h * h * F32(0.6) + F32(0.15 * width) * h * lean.astype(F32)
    ay = F32(0.15 * width) * h * lean_y.astype(F32)
    rho = np.sqrt((box.x - ax) ** 2 + (box.y - ay) ** 2)
    envelope = smoothstep(1.0, 0.3, rho / radius + F32(0.6) * noise)
    ridges = np.clip(1.0 - np.abs(noise), 0.0, 1.0) ** F32(1.0 + 7.0 * wisps)
    texture = (0.6 + 0.8 * noise) * F32(1.0 - wisps) + ridges * F32(wisps)
    decay = np.exp(-F32(3.0 * dissipation) * h) * smoothstep(0.0, 0.08, h) \
        * smoothstep(1.0, 0.55, h + 0.25 * noise) / (1.0 + F32(0.5 * spread) * h)
    return F32(amount) * np.clip(1.8 * envelope * np.clip(texture, 0.0, 1.0) * decay, 0.0, 1.0)


def cone_flame(n, time=0.0, seed=0, period=None, with_velocity=False, height=1.6, width=0.35,
               flicker=0.3, speed=1.2, smoke=0.0, sway=0.35, turbulence=0.5, sources=1):
    """A flame rising from the bottom: a tapering tongue ``height`` tall and ``width`` wide
    whose height flickers, whose tip sways (a wave travelling up it) and whose edge is torn
    by a texture carried up at ``speed`` (``turbulence``: curl noise in it); near the tip the
    texture's crests break off and rise away. ``sources`` > 1: that many flames of varied
    height side by side within ``width`` (a fire of several logs). ``smoke`` adds a soot
    plume above it."""
    sources = max(1, int(round(sources)))
    rng = np.random.default_rng(seed + 9)
    if sources == 1:
        spots = [(0.0, 0.0, 1.0, 1.0)]                       # x, y, width, height factors
    else:
        turn = rng.uniform(0.0, 2.0 * math.pi)
        spots = [(0.0, 0.0, 0.6, 1.0)] + [
            (0.55 * math.cos(turn + 2.0 * math.pi * k / (sources - 1)),
             0.55 * math.sin(turn + 2.0 * math.pi * k / (sources - 1)),
             rng.uniform(0.4, 0.55), rng.uniform(0.55, 0.85)) for k in range(sources - 1)]
    tall = height * (1.0 + 0.25 * flicker * float(time_noise(time, seed + 1, 2.5, period)))
    stretch_rate = 0.25 * flicker * float(time_noise_rate(time, seed + 1, 2.5, period)) \
        * height / tall                        # d(tall)/dt / tall: the flame's own stretch
    top = min(1.0, -1.0 + 1.35 * tall)
    half = width * (1.3 + flicker) + sway * width * 1.2
    if smoke > 0.0:
        half, top = max(half, min(1.0, width * (1.0 + 2.5 * 0.8) * 1.6)), 1.0
    box = Box(n, (-half, -half, -1.0), (half, half, top))
    h = (box.z + F32(1.0)) / F32(tall)
    wave = time - (box.z + 1.0) / (1.6 * max(speed, 0.3))          # sway travels up
    bend = F32(sway * width) * np.clip(h, 0.0, 1.3) ** F32(1.3)
    sx = bend * time_noise(wave, seed + 2, 1.8, period).astype(F32)
    sy = bend * time_noise(wave, seed + 3, 1.8, period).astype(F32)
    swayed = [bend * time_noise_rate(wave, seed + 2, 1.8, period).astype(F32),
              bend * time_noise_rate(wave, seed + 3, 1.8, period).astype(F32),
              F32(stretch_rate) * (box.z + 1.0)]
    curl = curl_noise(box, seed + 4, 1.5, turbulence * speed * 0.5)
    buoyant = F32(speed) * (0.35 + 0.65 * smoothstep(0.0, 1.0, h))     # the gas accelerates
    rising = [curl[0], curl[1], buoyant + curl[2]]
    flow = flow_period(0.5, period)
    # the texture sways and stretches with the flame, and flows up through it
    lift = (box.z + 1.0) * F32(1.0 - height / tall)
    grain = min(8.0, max(3.5, 1.2 / width))          # tongues a flame's width apart
    noise = flow_noise(box, time, seed, rising, flow, grain, 4, stretch=(1.0, 1.0, 0.35),
                        shift=[sx, sy, lift])
    rise = np.clip(h, 0.0, 1.0)
    lick = F32(flicker) * (0.6 + 3.5 * rise * rise)
    parts = []
    for px, py, wk, hk in spots:
        hh = h / F32(hk)
        base_width = F32(width * wk) * (0.7 + 0.3 * smoothstep(0.0, 0.25, hh))
        profile = base_width * np.maximum(1.0 - hh, 0.0) ** F32(0.7)    # tapers to the tip
        distance = np.sqrt((box.x - sx - F32(px * width)) ** 2
                           + (box.y - sy - F32(py * width)) ** 2)
        parts.append(1.0 - distance / (profile + F32(1e-4)))
    body_shape = parts[0] if len(parts) == 1 else np.maximum.reduce(parts)
    axis_distance = np.sqrt((box.x - sx) ** 2 + (box.y - sy) ** 2)
    narrowing = F32(width) * (0.7 - 0.4 * np.clip(h - 0.5, 0.0, 1.0))
    column = smoothstep(narrowing, narrowing * 0.2, axis_distance) * smoothstep(0.5, 0.7, h) \
        * smoothstep(1.0, 0.85, box.z)
    cooler = (1.0 - 0.45 * rise) * (h >= 0.0)
    # pinch-offs a second: gaps about a third of the flame apart rising with the gas
    shedding = whole_rate(min(6.0, max(2.0, speed / (0.3 * height))), period)
    wavelength = max(speed, 0.2) / shedding
    pinch = smoothstep(0.55, 0.85, h) * F32(min(1.0, 0.3 + flicker))
    smoke_base = -1.0 + 0.8 * tall

    def build(textures, delta):
        texture, = textures
        flame = smoothstep(0.0, 0.15, body_shape + lick * texture)
        # the tip tears into tongues: the texture's crests burn on above the body, each
        # shrinking as it rises (the threshold climbs with height) until it goes out
        crest = texture - (0.0 + 0.45 * (h - 0.6))
        flame = np.maximum(flame, 0.85 * smoothstep(0.0, 0.15, crest) * column)
        # and it sheds: gaps rising with the gas pinch its top off a few times a second
        shed = np.cos(F32(2.0 * math.pi) * ((box.z + 1.0) / F32(wavelength)
                                            - F32(shedding * (time + delta) % 1.0))
                      + 3.0 * texture)
        flame = flame * (1.0 - pinch * smoothstep(-0.3, -0.7, shed))
        flame = flame * cooler * np.clip(0.85 + 0.2 * texture, 0.0, 1.0)
        density = 0.4 * flame
        if smoke > 0.0:
            density = np.maximum(density, _plume_density(
                box, texture, smoke_base, width * 0.8, 0.8, 0.15, 0.45, smoke, time, seed,
                period))
        return {"density": density, "flame": flame}
    return effect_grids(box, with_velocity, build, [noise], swayed, rising)


def plume(n, time=0.0, seed=0, period=None, with_velocity=False, width=0.25, speed=0.8,
          spread=0.8, wisps=0.3, dissipation=0.4, turbulence=0.5, amount=0.8):
    """Smoke or steam rising from a source ``width`` wide at the bottom at ``speed``,
    widening with height (``spread``), stirred by curl noise (``turbulence``), billowy or
    drawn into thin ridged wisps (``wisps``), thinning as it rises (``dissipation``)."""
    half = min(1.0, width * (1.0 + 2.5 * spread) * 1.5 + 0.25 * spread)
    box = Box(n, (-half, -half, -1.0), (half, half, 1.0))
    curl = curl_noise(box, seed + 4, 1.3, turbulence * max(speed, 0.2) * 0.8)
    velocity = [curl[0], curl[1], F32(speed) + curl[2]]
    flow = flow_period(0.6, period)
    noise = flow_noise(box, time, seed, velocity, flow, 2.2, 4,
                        stretch=(1.0, 1.0, 1.0 - 0.5 * wisps))

    def build(textures, _delta):
        return {"density": _plume_density(box, textures[0], -1.0, width, spread, wisps,
                                          dissipation, amount, time, seed, period)}
    return effect_grids(box, with_velocity, build, [noise], ZERO, velocity)


def height_fog(n, time=0.0, seed=0, period=None, with_velocity=False, falloff=0.35, base=0.8,
               drift=0.15, patchiness=0.4, spread=0.85, turbulence=0.4):
    """Fog lying on the ground (z = -1): dense at the bottom, thinning upward over
    ``falloff``, patchy, over a ragged round footprint ``spread`` across whose edge tapers
    down and out (a bank, not a box), drifting at ``drift`` and churned by flat curl noise."""
    top = min(1.0, -1.0 + 5.0 * falloff)
    box = Box(n, (-1.0, -1.0, -1.0), (1.0, 1.0, top))
    stir = max(drift, 0.05) * turbulence * 1.5
    curl = curl_noise(box, seed + 4, 1.0, stir)
    velocity = [F32(drift) + curl[0], F32(0.35 * drift) + curl[1], np.zeros_like(curl[2])]
    flow = flow_period(2.0, period)
    noise = flow_noise(box, time, seed, velocity, flow, 1.5, 4, stretch=(1.0, 1.0, 1.6))
    rho = np.sqrt(box.x * box.x + box.y * box.y) / F32(spread)
    above = box.z + 1.0

    def build(textures, _delta):
        texture, = textures
        edge = smoothstep(1.0, 0.35, rho + 0.25 * texture)
        thickness = F32(falloff) * (0.12 + 0.88 * smoothstep(0.1, 1.0, edge))
        density = F32(base) * np.exp(-above / thickness) \
            * smoothstep(3.5 * thickness, 1.5 * thickness, above) * edge \
            * (1.0 - F32(patchiness) * (0.5 - 0.5 * texture)) * smoothstep(1.0, 0.75, box.z)
        return {"density": density}
    return effect_grids(box, with_velocity, build, [noise], ZERO, velocity)


def billow_cloud(n, time=0.0, seed=0, period=None, with_velocity=False, coverage=0.55,
                 billow=0.6, drift=0.05):
    """A cumulus: billowy (1 - |noise|) fBm inside a flattened ellipsoid, flat-bottomed; its
    billows churn slowly (curl noise) and drift at ``drift``."""
    box = Box(n, (-1.0, -1.0, -0.5), (1.0, 1.0, 0.75))
    curl = curl_noise(box, seed + 4, 1.0, 0.06 + drift)
    velocity = [F32(drift) + curl[0], curl[1], np.zeros_like(curl[2])]
    flow = flow_period(3.0, period)
    noise = flow_noise(box, time, seed, velocity, flow, 2.0, 5)
    billowing = flow_noise(box, time, seed + 7, velocity, flow, 3.0, 4)
    shape = 1.0 - np.sqrt((box.x / 0.9) ** 2 + (box.y / 0.9) ** 2 + ((box.z + 0.1) / 0.55) ** 2)
    base = smoothstep(-0.45, -0.3, box.z)                   # flat base
    inside = smoothstep(-0.5, -0.38, box.z) * smoothstep(-0.15, 0.05, shape)

    def build(textures, _delta):
        texture, billows = textures
        density = smoothstep(1.0 - coverage, 1.0, shape * base + 0.35 * texture
                              + billow * 0.25 * (1.0 - np.abs(billows)))
        return {"density": density * inside}
    return effect_grids(box, with_velocity, build, [noise, billowing], ZERO, velocity)


def orb(n, time=0.0, seed=0, period=None, with_velocity=False, radius=0.5, shells=3.0,
        pulse=1.5):
    """An energy orb: glowing concentric shells travelling outward ``pulse`` times a second,
    the glow beating with them, crackling noise swirling round it."""
    pulse = whole_rate(pulse, period)
    reach = radius * 1.15
    box = Box(n, (-reach,) * 3, (reach,) * 3)
    x, y, z = box.x, box.y, box.z
    r = np.sqrt(x * x + y * y + z * z)
    spin = 0.8
    curl = curl_noise(box, seed + 4, 2.0, 0.25)
    wave = F32(pulse * radius / max(shells, 1e-3))          # the shells' outward speed
    outward = wave / (r + F32(1e-3))
    # the crackle swirls round and streams out with the shells
    drift = [F32(-spin) * y + outward * x + curl[0], F32(spin) * x + outward * y + curl[1],
             outward * z + curl[2]]
    flow = flow_period(0.5, period)
    noise = flow_noise(box, time, seed, drift, flow, 3.0, 3)
    travel = F32(2.0 * math.pi * shells / radius) * r - F32(2.0 * math.pi * (pulse * time % 1.0))
    envelope = smoothstep(radius * 1.1, radius * 0.4, r)
    core = smoothstep(radius * 0.35, 0.0, r)

    def build(textures, delta):
        texture, = textures
        phase = travel - F32(2.0 * math.pi * pulse * delta)
        beat = 0.85 + 0.15 * math.cos(2.0 * math.pi * (pulse * (time + delta) % 1.0))
        flame = (0.5 + 0.5 * np.cos(phase + 1.5 * texture)) ** 3 * envelope * F32(beat)
        return {"density": 0.15 * flame, "flame": np.maximum(flame, core * F32(beat))}
    return effect_grids(box, with_velocity, build, [noise], ZERO, drift)


def portal(n, time=0.0, seed=0, period=None, with_velocity=False, radius=0.6, thickness=0.18,
           twist=4.0, speed=1.0):
    """A swirling ring standing in the xz plane: arms wound around the axis, turning ``speed``
    times a second (one arm's passage), a shimmering disc inside."""
    speed = whole_rate(speed, period)
    reach = radius + thickness + 0.05
    box = Box(n, (-reach, -0.2, -reach), (reach, 0.2, reach))
    x, y, z = box.x, box.y, box.z
    rho = np.sqrt(x * x + z * z)
    angle = np.arctan2(z, x)
    omega = 2.0 * math.pi * speed / 3.0                    # three arms
    turning = [F32(-omega) * z, np.zeros_like(y), F32(omega) * x]
    flow = flow_period(0.5, period)
    noise = flow_noise(box, time, seed, turning, flow, 3.0, 3)
    ring = smoothstep(thickness, 0.0, np.abs(rho - radius)) * smoothstep(0.15, 0.0, np.abs(y))
    disc = smoothstep(radius, radius * 0.5, rho) * smoothstep(0.06, 0.0, np.abs(y))
    winding = 3.0 * angle + F32(twist) * rho - F32(2.0 * math.pi * (speed * time % 1.0))

    def build(textures, _delta):
        arms = 0.5 + 0.5 * np.cos(winding + 2.0 * textures[0])
        flame = np.maximum(ring * (0.4 + 0.6 * arms), 0.5 * disc * arms)
        return {"density": 0.2 * flame, "flame": flame}
    # everything turns: the arms, their noise and the (round) ring and disc alike
    return effect_grids(box, with_velocity, build, [noise], turning, ZERO)


def nebula(n, time=0.0, seed=0, period=None, with_velocity=False, warp=0.8, density_scale=0.9,
           drift=0.02):
    """Domain-warped noise: a base fBm sampled where three other noises push each point
    (up to ``warp`` × a quarter of the box), which draws it out into filaments that drift
    (``drift``) and churn slowly, the filaments and their warp carried together; the densest
    knots glow."""
    box = Box(n)
    curl = curl_noise(box, seed + 4, 0.8, 0.05 + drift)
    velocity = [F32(drift) + curl[0], curl[1], curl[2]]
    flow = flow_period(3.0, period)
    warped = flow_noise(box, time, seed, velocity, flow, 2.0, 5, warp=(warp * 0.5, seed))
    r = np.sqrt(box.x ** 2 + box.y ** 2 + box.z ** 2)
    falloff = smoothstep(1.0, 0.3, r)

    def build(textures, _delta):
        filaments, = textures
        density = F32(density_scale) * smoothstep(0.15, 0.9, 1.0 - np.abs(filaments)) \
            * falloff
        return {"density": density,
                "flame": smoothstep(0.5, 0.95, density) * (0.6 + 0.4 * falloff)}
    return effect_grids(box, with_velocity, build, [warped], ZERO, velocity)


# name: (function, {parameter: (minimum, maximum)})
GENERATORS = {
    "fireball": (fireball, {"radius": (0.1, 0.9), "turbulence": (0.0, 1.0),
                            "heat": (0.0, 2.0), "speed": (0.0, 5.0),
                            "duration": (0.05, 20.0), "rise": (-1.0, 1.0),
                            "smoke": (0.0, 1.0), "stretch": (0.0, 2.0)}),
    "cone_flame": (cone_flame, {"height": (0.2, 2.0), "width": (0.05, 0.9),
                                "flicker": (0.0, 1.0), "speed": (0.0, 5.0),
                                "smoke": (0.0, 1.0), "sway": (0.0, 1.0),
                                "turbulence": (0.0, 1.0), "sources": (1, 8)}),
    "plume": (plume, {"width": (0.05, 0.9), "speed": (0.0, 5.0), "spread": (0.0, 2.0),
                      "wisps": (0.0, 1.0), "dissipation": (0.0, 1.0),
                      "turbulence": (0.0, 1.0), "amount": (0.0, 1.0)}),
    "height_fog": (height_fog, {"falloff": (0.05, 2.0), "base": (0.0, 1.0),
                                "drift": (0.0, 2.0), "patchiness": (0.0, 1.0),
                                "spread": (0.3, 1.0), "turbulence": (0.0, 1.0)}),
    "billow_cloud": (billow_cloud, {"coverage": (0.05, 1.0), "billow": (0.0, 1.0),
                                    "drift": (0.0, 1.0)}),
    "orb": (orb, {"radius": (0.1, 0.9), "shells": (0.5, 8.0), "pulse": (0.0, 5.0)}),
    "portal": (portal, {"radius": (0.2, 0.9), "thickness": (0.02, 0.5),
                        "twist": (0.0, 12.0), "speed": (0.0, 5.0)}),
    "nebula": (nebula, {"warp": (0.0, 2.0), "density_scale": (0.0, 1.0),
                        "drift": (0.0, 1.0)}),
}
ONE_SHOT = frozenset({"fireball"})      # play once over their ``duration``; never loop


def _defaults(name):
    signature = inspect.signature(GENERATORS[name][0])
    return {key: p.default for key, p in signature.parameters.items()
            if key in GENERATORS[name][1]}


def check_parameters(name, parameters, where="generator"):
    """Raise ValueError naming ``where`` and the key unless ``name`` is a generator and every
    parameter is one of its own, a number within its range."""
    if name not in GENERATORS:
        raise ValueError(f"{where}.name: unknown generator {name!r}; expected one of "
                         f"{sorted(GENERATORS)}")
    allowed = GENERATORS[name][1]
    for key, value in parameters.items():
        if key not in allowed:
            raise ValueError(f"{where}.parameters.{key}: not a parameter of {name!r} "
                             f"(it has {sorted(allowed)})")
        lo, hi = allowed[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"{where}.parameters.{key}: {value!r} is outside [{lo}, {hi}]")


def check_loop(name, loop, where="generator"):
    """Raise ValueError naming ``where`` unless ``loop`` is None or a period in seconds
    within LOOP_RANGE for a generator that can loop (not a one-shot)."""
    if loop is None:
        return
    lo, hi = LOOP_RANGE
    if isinstance(loop, bool) or not isinstance(loop, (int, float)) \
            or not math.isfinite(loop) or not lo <= loop <= hi:
        raise ValueError(f"{where}.loop: {loop!r} is not a loop period in seconds within "
                         f"[{lo}, {hi}]")
    if name in ONE_SHOT:
        raise ValueError(f"{where}.loop: {name!r} plays once over its duration and cannot "
                         "loop")


def duration(name, parameters=None, loop=None):
    """How long the effect lasts in seconds: a one-shot's ``duration`` parameter, a loop's
    period, or None (it goes on)."""
    if name in ONE_SHOT:
        return float(dict(_defaults(name), **(parameters or {}))["duration"])
    return float(loop) if loop else None


def generate(name, n, time=0.0, seed=0, parameters=None, loop=None, velocity=False):
    """The grids of generator ``name`` at ``n`` voxels per edge at ``time`` seconds, periodic
    with period ``loop`` seconds when given, with the ``velocity`` grid when asked (see the
    module)."""
    parameters = dict(parameters or {})
    check_parameters(name, parameters)
    check_loop(name, loop)
    if not (isinstance(n, int) and 4 <= n <= 512):
        raise ValueError(f"resolution must be an integer in [4, 512], got {n!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    time = float(time)
    if not math.isfinite(time):
        raise ValueError(f"time must be a finite number of seconds, got {time!r}")
    if loop:
        time = math.fmod(time, loop) + (loop if time < 0 else 0.0)
    grids = GENERATORS[name][0](n, time, seed, float(loop) if loop else None, bool(velocity),
                                **parameters)
    return grids


def source_digest():
    """SHA-256 of the source of ``SOURCE_MODULES``, in that order: what the factory
    thumbnails were rendered with (presets/_thumbnails.json; a test compares)."""
    h = hashlib.sha256()
    for name in SOURCE_MODULES:
        h.update(Path(__file__).with_name(name).read_bytes())
    return h.hexdigest()

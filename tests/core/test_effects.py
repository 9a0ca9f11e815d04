# SPDX-License-Identifier: GPL-3.0-or-later
"""The factory effects read as their names over their frames (core/effects.py's docstring
says what each must show; each has a measure here that fails for the effect it is not), they
loop seamlessly where their preset says so, and their velocity is the flow that carries them.
numpy alone: the generated grids, no rendering (tests/blender/test_effect_loops.py renders)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from preintegrated_volumes.core import effects, metrics
from preintegrated_volumes.core.effect_noise import whole_rate
from preintegrated_volumes.core.preset_files import load_preset

FACTORY = Path(__file__).resolve().parents[2] / "presets"
FPS = 24.0


def generator(preset_id):
    """(name, parameters, seed, loop) of a factory preset's generator."""
    path = next(FACTORY.glob(f"*/{preset_id}.json"))
    g = load_preset(path)["generator"]
    return g["name"], g["parameters"], g["seed"], g["loop"]


def frames(preset_id, times, n=48, velocity=False):
    name, parameters, seed, loop = generator(preset_id)
    return [effects.generate(name, n, t, seed, parameters, loop, velocity) for t in times]


def life(preset_id):
    name, parameters, _seed, loop = generator(preset_id)
    return effects.duration(name, parameters, loop)


def coordinates(n):
    return (np.arange(n) + 0.5) / n * 2.0 - 1.0


# ------------------------------------------------------------------ measures

def equivalent_radius(grid, threshold=0.05):
    """Radius (box units) of the ball of the volume where ``grid`` exceeds ``threshold``."""
    n = grid.shape[0]
    volume = np.count_nonzero(grid > threshold) * (2.0 / n) ** 3
    return (3.0 * volume / (4.0 * math.pi)) ** (1.0 / 3.0)


def mass(grid):
    return float(grid.sum()) * (2.0 / grid.shape[0]) ** 3


def silhouette(grid, threshold=0.05):
    """The x-z mask (rows x, columns z) of where the column along y (the view's depth) holds
    more than ``threshold`` of ``grid`` (box units)."""
    return grid.sum(axis=1) * (2.0 / grid.shape[0]) > threshold


def components(mask, smallest=3):
    """How many 4-connected parts of at least ``smallest`` pixels ``mask`` has."""
    seen = np.zeros_like(mask, dtype=bool)
    count = 0
    for start in zip(*np.nonzero(mask)):
        if seen[start]:
            continue
        stack, size = [start], 0
        seen[start] = True
        while stack:
            i, j = stack.pop()
            size += 1
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if 0 <= a < mask.shape[0] and 0 <= b < mask.shape[1] and mask[a, b] \
                        and not seen[a, b]:
                    seen[a, b] = True
                    stack.append((a, b))
        count += size >= smallest
    return count


def change(a, b):
    """1 - intersection over union of two masks."""
    union = np.count_nonzero(a | b)
    return 0.0 if union == 0 else 1.0 - np.count_nonzero(a & b) / union


def asymmetry(mask):
    """|mask - its mirror image about x = 0| over |mask|: 0 for a left-right symmetric one."""
    total = np.count_nonzero(mask)
    return np.count_nonzero(mask ^ mask[::-1]) / (2.0 * total) if total else 0.0


def tip_height(mask):
    """The highest z (box units) the mask reaches."""
    columns = np.nonzero(mask.any(axis=0))[0]
    return coordinates(mask.shape[1])[columns.max()] if len(columns) else -1.0


def vertical_shift(a, b, reach=8):
    """The whole-voxel shift up (+) of ``b`` against ``a`` that matches them best (RMS)."""
    errors = {k: np.mean((np.roll(a, k, axis=2)[:, :, reach:-reach]
                          - b[:, :, reach:-reach]) ** 2) for k in range(-reach, reach + 1)}
    return min(errors, key=errors.get)


def advected(grid, velocity, dt):
    """``grid`` carried by ``velocity`` (box units per second) for ``dt`` seconds: sampled
    at x - v·dt (trilinear, clamped), a semi-Lagrangian step."""
    n = grid.shape[0]
    index = np.stack(np.meshgrid(*[np.arange(n, dtype=np.float64)] * 3, indexing="ij"), -1)
    points = index - velocity.astype(np.float64) * dt * n / 2.0
    from preintegrated_volumes.core.volume import trilinear_clamped
    return trilinear_clamped(grid.astype(np.float64), points)


def rms(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))


# ------------------------------------------------------------------ one-shots

def test_the_explosion_expands_cools_to_smoke_and_fades():
    """Twelve frames over the fireball's life: its radius grows every frame over the first
    60 % (to over twice the first's); its temperature (the flame-weighted mean flame) falls
    every frame from white heat (≥ 0.8, the top of the blackbody ramp) to under a tenth;
    the smoke's share of the medium rises; its mass ends under a tenth of its peak."""
    duration = life("fire.explosion_fireball")
    ages = (np.arange(12) + 0.5) / 12
    grids = frames("fire.explosion_fireball", ages * duration)
    radius = [equivalent_radius(g["density"] + g["flame"]) for g in grids]
    growing = [r for r, a in zip(radius, ages) if a <= 0.6]
    assert all(b > a for a, b in zip(growing, growing[1:])), radius
    assert growing[-1] > 2.0 * growing[0], radius
    heat = [float((g["flame"] ** 2).sum() / max(g["flame"].sum(), 1e-6)) for g in grids]
    assert heat[0] >= 0.8 and heat[-1] < 0.1 * heat[0], heat
    assert all(b < a for a, b in zip(heat, heat[1:])), heat
    smoke = [mass(g["density"]) / max(mass(g["flame"]), 1e-6) for g in grids[:9]]
    assert smoke[8] > 3.0 * smoke[0], smoke
    masses = [mass(g["density"]) for g in grids]
    assert masses[-1] < 0.1 * max(masses), masses


def test_a_muzzle_flash_is_a_brief_white_hot_burst_with_little_smoke():
    """Its life is under 0.3 s; at its first frame its flame is white-hot (≥ 0.95), its
    glow stretched along x (the barrel) at least 1.5 × its height; while it burns (10 % and
    30 % of its life) its smoke is under a third of its flame; at 95 % of its life its glow
    is under a tenth of its peak."""
    duration = life("fire.muzzle_flash")
    assert duration < 0.3
    grids = frames("fire.muzzle_flash", np.array([0.1, 0.3, 0.5, 0.95]) * duration)
    assert float(grids[0]["flame"].max()) >= 0.95
    hot = silhouette(grids[1]["flame"])
    xs, zs = np.nonzero(hot)
    assert (xs.max() - xs.min()) >= 1.5 * (zs.max() - zs.min()), (xs.ptp(), zs.ptp())
    assert all(mass(g["density"]) < mass(g["flame"]) / 3.0 for g in grids[:2])
    assert mass(grids[3]["flame"]) < 0.1 * max(mass(g["flame"]) for g in grids)


def test_a_dust_burst_bursts_out_without_fire_and_settles_away():
    duration = life("smoke.dust_burst")
    ages = (np.arange(8) + 0.5) / 8
    grids = frames("smoke.dust_burst", ages * duration)
    assert max(float(g["flame"].max()) for g in grids) == 0.0
    radius = [equivalent_radius(g["density"]) for g in grids]
    assert radius[4] > 1.8 * radius[0], radius
    masses = [mass(g["density"]) for g in grids]
    assert masses[-1] < 0.2 * max(masses), masses


def test_one_shots_show_nothing_before_they_start_or_after_they_end():
    duration = life("fire.explosion_fireball")
    for t in (-0.1, duration, duration + 1.0):
        grids = frames("fire.explosion_fireball", [t], n=16)[0]
        assert grids["density"].max() == 0.0 and grids["flame"].max() == 0.0, t


# ------------------------------------------------------------------ flames

FLAMES = ("fire.candle", "fire.torch", "fire.blue_gas_flame", "fire.campfire")


@pytest.mark.parametrize("preset_id", FLAMES)
def test_a_flame_flickers_licks_and_separates(preset_id):
    """A second of frames at 24 fps (64³): its silhouette (seen along y) changes between
    frames (median 1 - IoU ≥ 0.04) and its tip's height varies (spread ≥ 4 % of its mean
    height); it is not left-right symmetric (median asymmetry ≥ 0.08); pieces break off its
    tip (two or more separate parts in at least 2 of the 25 frames). The smooth cones these
    presets were measured 0.010–0.031, 0–1.5 %, 0.010–0.045 and never."""
    grids = frames(preset_id, np.arange(25) / FPS, n=64)
    masks = [silhouette(g["flame"], 0.02) for g in grids]
    steps = [change(a, b) for a, b in zip(masks, masks[1:])]
    tips = np.array([tip_height(m) + 1.0 for m in masks])
    parts = np.array([components(m, 2) for m in masks])
    symmetry = [asymmetry(m) for m in masks]
    print(preset_id, f"change {np.median(steps):.3f} tip spread {tips.std() / tips.mean():.3f}"
          f" asymmetry {np.median(symmetry):.3f} separated {np.count_nonzero(parts > 1)}/25")
    assert np.median(steps) >= 0.04, steps
    assert tips.std() >= 0.04 * tips.mean(), tips
    assert np.median(symmetry) >= 0.08, symmetry
    assert np.count_nonzero(parts > 1) >= 2, parts


def test_campfire_and_torch_trail_smoke_above_their_flames():
    for preset_id in ("fire.campfire", "fire.torch"):
        grids = frames(preset_id, [0.5])[0]
        z = coordinates(grids["density"].shape[0])
        smoke = np.clip(grids["density"] - 0.4 * grids["flame"], 0.0, None)
        heights = [float((g.sum(axis=(0, 1)) * z).sum() / g.sum()) for g in (smoke,
                                                                             grids["flame"])]
        assert heights[0] > heights[1] + 0.3, (preset_id, heights)


# ------------------------------------------------------------------ smoke, steam, fog, clouds

def test_steam_is_thin_bright_wisps_that_rise_and_dissipate():
    """Seen along y, steam covers under 35 % of the box's face (column optical depth of its
    density above 0.1 per unit of the preset's extinction), its coverage falls with height
    (the top third under 70 % of the fuller of the two below), it rises (the best match of a frame 1/6 s
    later is shifted up) and it is wispy: under 10 % of its medium is denser than half its
    peak (a cumulus is mostly dense)."""
    grids = frames("smoke.steam", [1.0, 1.0 + 1.0 / 6.0], n=48)
    density = grids[0]["density"]
    columns = density.sum(axis=1) * (2.0 / 48)
    covered = columns > 0.02
    assert covered.mean() < 0.35, covered.mean()
    thirds = [covered[:, k * 16:(k + 1) * 16].mean() for k in range(3)]
    assert thirds[2] < 0.7 * max(thirds[:2]), thirds
    assert vertical_shift(density, grids[1]["density"]) >= 1
    dense = density[density > 0.02]
    assert np.mean(dense > 0.5 * density.max()) < 0.1
    cloud = frames("atmosphere.cumulus_cloud", [1.0])[0]["density"]
    cloud = cloud[cloud > 0.02]
    assert np.mean(cloud > 0.5 * cloud.max()) > 0.25     # the measure tells them apart


def test_a_smoke_plume_rises_and_widens():
    grids = frames("smoke.smoke_plume", [1.0, 1.0 + 1.0 / 6.0], n=48)
    density = grids[0]["density"]
    assert vertical_shift(density, grids[1]["density"]) >= 1
    x = coordinates(48)
    widths = []
    for band in (slice(4, 16), slice(28, 40)):
        column = density[:, :, band].sum(axis=(1, 2))
        widths.append(float(np.sqrt((column * x ** 2).sum() / column.sum())))
    assert widths[1] > 1.5 * widths[0], widths


@pytest.mark.parametrize("preset_id", ("atmosphere.ground_fog", "smoke.poison_gas"))
def test_fog_hugs_the_ground_with_soft_round_tapering_edges(preset_id):
    """Over five frames: ≥ 85 % of the mass in the lowest 30 % of the box; the column density
    (averaged round the middle) falls from 90 % to 10 % of the middle's over ≥ 0.15 units (a
    hard box side: 0) and is under 2 % of it at the box's faces; the footprint is round (its mean
    reach along the four diagonals within 15 % of that along the axes; a box's is 41 % more); and the bank thins
    toward its edge (the height holding 90 % of a column, averaged over the ring at 70–90 %
    of the footprint's reach, under 0.8 × the middle's): no vertical sides. The box-sided
    fog these presets had: diagonal 1.41 ×, edge thickness 0.94–1.04 ×."""
    n = 48
    z = coordinates(n)
    x = coordinates(n)
    radial = np.hypot(x[:, None], x[None, :])
    for grids in frames(preset_id, np.linspace(0.0, 2.0, 5), n=n):
        density = grids["density"].astype(np.float64)
        low = density[:, :, z < -0.4].sum() / density.sum()
        assert low >= 0.85, low
        columns = density.sum(axis=2)
        middle = columns[n // 2 - 2:n // 2 + 2, n // 2 - 2:n // 2 + 2].mean()
        rings = np.minimum((radial / (2.0 / n)).astype(int), n // 2)
        profile = np.bincount(rings.ravel(), columns.ravel(), n // 2 + 1) \
            / np.maximum(np.bincount(rings.ravel(), None, n // 2 + 1), 1) / middle
        inside, outside = np.argmax(profile < 0.9), np.argmax(profile < 0.1)
        assert (outside - inside) * (2.0 / n) >= 0.15, profile
        faces = np.concatenate([columns[0], columns[-1], columns[:, 0], columns[:, -1]])
        assert faces.max() < 0.02 * middle
        def reach(dx, dy):
            """How far from the middle along (dx, dy) the column density stays above 10 %."""
            steps = np.arange(n // 2)
            i, j = n // 2 + dx * steps, n // 2 + dy * steps
            inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
            above = columns[i[inside], j[inside]] > 0.1 * middle
            last = np.argmin(above) if not above.all() else len(above)
            return last * (2.0 / n) * math.hypot(dx, dy)
        reach_x = np.mean([reach(*d) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))])
        reach_diagonal = np.mean([reach(*d) for d in ((1, 1), (1, -1), (-1, 1), (-1, -1))])
        assert reach_diagonal <= 1.15 * reach_x, (reach_diagonal, reach_x)
        heights = z[np.argmax(np.cumsum(density, axis=2) >= 0.9 * density.sum(axis=2,
                                                                           keepdims=True),
                              axis=2)] + 1.0
        ring = (radial > 0.7 * reach_x) & (radial < 0.9 * reach_x)
        centre = radial < 0.3 * reach_x
        taper = heights[ring].mean() / heights[centre].mean()
        assert taper < 0.8, taper


def test_a_cumulus_keeps_its_flat_based_shape_while_its_billows_churn():
    """Over its loop: its coverage seen along y stays within 10 % of its mean, under 1 % of
    its mass lies below its flat base (z < -0.5), and its billows change between frames
    half a second apart."""
    grids = frames("atmosphere.cumulus_cloud", np.arange(0.0, 8.0, 0.5), n=40)
    coverage = np.array([silhouette(g["density"]).mean() for g in grids])
    assert np.abs(coverage / coverage.mean() - 1.0).max() < 0.1, coverage
    z = coordinates(40)
    for g in grids:
        assert g["density"][:, :, z < -0.5].sum() < 0.01 * g["density"].sum()
    assert min(rms(a["density"], b["density"]) for a, b in zip(grids, grids[1:])) > 1e-3


# ------------------------------------------------------------------ magic

def test_an_energy_orb_sends_shells_outward_and_beats():
    name, parameters, _seed, _loop = generator("magic.energy_orb")
    grids = frames("magic.energy_orb", np.arange(12) / FPS, n=48)
    n = 48
    x = coordinates(n)
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    bins = np.digitize(r, np.linspace(0.0, 0.6, 25))

    def profile(g):
        return np.bincount(bins.ravel(), g["flame"].ravel(), 26)[1:25] \
            / np.maximum(np.bincount(bins.ravel(), None, 26)[1:25], 1)
    a, b = profile(grids[0]), profile(grids[4])          # 1/6 s: the shells move 1.7 bins
    shifts = {k: np.mean((np.roll(a, k)[3:-3] - b[3:-3]) ** 2) for k in range(-3, 4)}
    assert min(shifts, key=shifts.get) > 0, shifts
    glow = np.array([g["flame"].sum() for g in grids])
    assert (glow.max() - glow.min()) / glow.mean() > 0.1, glow


def test_a_portal_turns_at_its_speed():
    """The ring's brightness by angle 1/24 s later is the same turned by 2π·speed/3/24
    (three arms, ``speed`` arm passages per second), the best of whole-degree turns within
    40 %; the velocity grid says the same turn rate at the ring (within 5 %)."""
    name, parameters, seed, loop = generator("magic.portal")
    n = 64
    grids = frames("magic.portal", [0.5, 0.5 + 1.0 / FPS], n=n, velocity=True)
    x = coordinates(n)
    X, Z = np.meshgrid(x, x, indexing="ij")
    angle = np.degrees(np.arctan2(Z, X)) % 360.0
    ring = np.abs(np.sqrt(X ** 2 + Z ** 2) - parameters["radius"]) < 0.1
    bins = (angle[ring] // 3).astype(int)

    def profile(g):
        plane = g["flame"][:, n // 2 - 2:n // 2 + 2].mean(axis=1)[ring]
        return np.bincount(bins, plane, 120) / np.maximum(np.bincount(bins, None, 120), 1)
    a, b = profile(grids[0]), profile(grids[1])
    errors = {k: np.mean((np.roll(a, k) - b) ** 2) for k in range(-20, 21)}
    turned = 3.0 * min(errors, key=errors.get)
    speed = whole_rate(parameters["speed"], loop)
    expected = 360.0 * speed / 3.0 / FPS
    assert abs(turned - expected) <= 0.4 * expected, (turned, expected)
    v = grids[0]["velocity"]
    i, k = n // 2 + int(parameters["radius"] * n / 2), n // 2
    omega = v[i, n // 2, k, 2] / x[i]
    assert omega == pytest.approx(2.0 * math.pi * speed / 3.0, rel=0.05)


def test_a_nebula_evolves_slowly_keeping_its_extent():
    grids = frames("magic.nebula", np.arange(0.0, 8.0, 1.0), n=40)
    coverage = np.array([silhouette(g["density"]).mean() for g in grids])
    assert np.abs(coverage / coverage.mean() - 1.0).max() < 0.1, coverage
    steps = [rms(a["density"], b["density"]) for a, b in zip(grids, grids[1:])]
    assert min(steps) > 1e-3 and max(steps) < 0.2 * float(grids[0]["density"].max())


# ------------------------------------------------------------------ loops

def looping_presets():
    return sorted(p.stem for p in FACTORY.glob("*/*.json") if generator(p.stem)[3])


def test_the_continuous_effects_loop_and_the_one_shots_do_not():
    looping = set(looping_presets())
    everything = {p.stem for p in FACTORY.glob("*/*.json")}
    once = {pid for pid in everything if generator(pid)[0] in effects.ONE_SHOT}
    assert once == {"fire.explosion_fireball", "fire.muzzle_flash", "smoke.dust_burst"}
    assert looping == everything - once


@pytest.mark.parametrize("preset_id", looping_presets())
def test_a_looping_effect_ends_where_it_began(preset_id):
    """One loop at 24 fps (24³): the seam (last frame → first) is no larger than 1.2 × the
    median step between neighbouring frames, and the frame a loop later is the first one
    again (to float32 rounding)."""
    name, parameters, seed, loop = generator(preset_id)
    count = round(loop * FPS)
    grids = [effects.generate(name, 24, k / FPS, seed, parameters, loop)
             for k in range(count + 1)]
    for grid in grids[0]:
        np.testing.assert_allclose(grids[count][grid], grids[0][grid], atol=1e-5)
    for grid in grids[0]:
        seam, step = metrics.loop_seam([g[grid] for g in grids[:count]])
        print(preset_id, grid, f"seam {seam:.4f} median step {step:.4f} ({seam / step:.2f}×)")
        assert seam <= 1.2 * step, (grid, seam, step)


def test_loop_periods_are_validated():
    with pytest.raises(ValueError, match="generator.loop: 'fireball' plays once"):
        effects.check_loop("fireball", 2.0)
    for bad in (0.0, -1.0, 100.0, float("nan"), True, "2"):
        with pytest.raises(ValueError, match="generator.loop"):
            effects.check_loop("cone_flame", bad)
    effects.check_loop("cone_flame", 2.0)
    with pytest.raises(ValueError, match="loop"):
        effects.generate("fireball", 8, 0.0, 0, None, loop=1.0)


# ------------------------------------------------------------------ velocity

MOVING = ("fire.explosion_fireball", "fire.torch", "smoke.steam", "atmosphere.ground_fog",
          "atmosphere.cumulus_cloud", "magic.energy_orb", "magic.portal", "magic.nebula")


@pytest.mark.parametrize("preset_id", MOVING)
def test_the_velocity_grid_carries_the_medium_to_its_next_frame(preset_id):
    """One preset per generator: the medium (density + flame) of a frame advected by its
    ``velocity`` (box units per second) for 1/24 s is closer (RMS) to the next frame than the
    frame itself is (≤ 0.96 ×) and than the frame advected the wrong way (≤ 0.9 ×); the grid
    is (n, n, n, 3) float32. Measured: fireball 0.51, torch 0.87, steam 0.59, ground fog
    0.75, cumulus 0.89, orb 0.81, portal 0.53, nebula 0.93 of the still frame's error."""
    n = 48
    t = 0.3 * (life(preset_id) or 2.0)
    grids = frames(preset_id, [t, t + 1.0 / FPS], n=n, velocity=True)
    velocity = grids[0]["velocity"]
    assert velocity.shape == (n, n, n, 3) and velocity.dtype == np.float32
    now, later = (g["density"] + g.get("flame", 0.0) for g in grids)
    still = rms(now, later)
    moved = rms(advected(now, velocity, 1.0 / FPS), later)
    backward = rms(advected(now, velocity, -1.0 / FPS), later)
    print(preset_id, f"still {still:.5f} advected {moved:.5f} ({moved / still:.2f}), "
                     f"backward {backward / still:.2f}")
    assert moved <= 0.96 * still and moved <= 0.9 * backward, (moved, still, backward)


def test_the_velocity_is_zero_where_there_is_no_medium_and_the_shape_holds_still():
    """Outside the effect's box of medium the velocity is 0; at a steady flame's base the
    seen velocity is well under the gas's speed (the flame holds still while the gas flows
    through it), while higher up where its tongues rise it approaches it."""
    name, parameters, seed, loop = generator("fire.candle")
    n = 48
    grids = effects.generate(name, n, 0.5, seed, parameters, loop, velocity=True)
    velocity = grids["velocity"]
    empty = (grids["density"] == 0) & (grids["flame"] == 0)
    x = coordinates(n)
    far = np.abs(x) > 0.8
    assert np.abs(velocity[far][:, far]).max() == 0.0
    column = velocity[n // 2 - 1:n // 2 + 1, n // 2 - 1:n // 2 + 1, :, 2].mean(axis=(0, 1))
    base, upper = column[2:6].mean(), column[16:22].mean()
    assert base < 0.5 * parameters["speed"] and upper > base, (base, upper)
    assert empty.any()


def test_generators_are_deterministic_with_and_without_velocity():
    for name in effects.GENERATORS:
        loop = None if name in effects.ONE_SHOT else 2.0
        a = effects.generate(name, 20, 0.3, 5, None, loop, velocity=True)
        b = effects.generate(name, 20, 0.3, 5, None, loop)
        assert set(a) == set(b) | {"velocity"}
        for grid in b:
            assert np.array_equal(a[grid], b[grid]), (name, grid)
        assert np.array_equal(a["velocity"],
                              effects.generate(name, 20, 0.3, 5, None, loop, True)["velocity"])

# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender ColorRamps <-> core TransferFunction.

A volume owns its ramp through a hidden shader node tree holding one ColorRamp node
(``ShaderNodeValToRGB``): the only place Blender lets a ColorRamp live outside a material,
and one ``template_color_ramp`` can draw in the panel.
"""

import numpy as np
import bpy

from ..core.blackbody import blackbody_rgb
from ..core.ramp_stops import check_stops
from ..core.transfer import TransferFunction

RAMP_NODE = "PIV Ramp"
# The hidden node tree owning a volume's ramp is named after its object (kept on rename).
RAMP_TREE_PREFIX = ".PIV Ramp "
# Fallback for a non-RGB ramp whose conversion disagrees with ColorRamp.evaluate: sample this
# finely (slow to bake: the exact table's cost grows with the knots a segment crosses).
EVALUATE_SAMPLES = 1025
# How far the converted TF may be from ColorRamp.evaluate beyond its own sampling error:
# Blender computes in float32 and evaluates at float32 positions.
EVALUATE_SLACK = 2e-5


def _ensure_ramp(volume, attribute, prefix, stops):
    """The ColorRamp node in the hidden tree ``volume.piv.<attribute>`` (tree and node
    created on first use, the ramp set to ``stops`` = (positions, rgba))."""
    tree = getattr(volume.piv, attribute)
    if tree is None:
        from .volume_source import object_name
        tree = bpy.data.node_groups.new(prefix + object_name(volume), "ShaderNodeTree")
        tree.use_fake_user = False
        setattr(volume.piv, attribute, tree)
    node = tree.nodes.get(RAMP_NODE)
    if node is None:
        node = tree.nodes.new("ShaderNodeValToRGB")
        node.name = node.label = RAMP_NODE
        set_ramp_stops(node.color_ramp, *stops())
    return node


def ensure_ramp_node(volume):
    """The ColorRamp node of ``volume`` (created on first use with a grey-to-white ramp)."""
    return _ensure_ramp(volume, "ramp_tree", RAMP_TREE_PREFIX, lambda: DEFAULT_RAMP)


EMISSION_RAMP_TREE_PREFIX = ".PIV Emission Ramp "

# The default emission ramp is Blender's fire (docs/design.md §5, *The emission field*): what
# Cycles' Principled Volume emits for a Mantaflow domain at Blackbody Intensity 1, so that
# emission strength 1 renders the same light. Cycles (``svm_node_principled_volume``) emits
# ``sigma_SB·1e-6/pi · T⁴ · Blackbody(T)`` per Blender unit with T = Temperature (1000 K by
# default) × the ``temperature`` attribute, and a domain's ``temperature`` attribute is
# ``FluidDomainSettings.temperature_grid`` ("range 0 to 1 represents 0 to 1000K"), made from
# the flame: ``flame_ignition + flame·(flame_max_temp − flame_ignition)`` where flame > 0.01,
# else 0 (``rna_FluidModifier_temperature_grid_get``).
BLACKBODY_SIGMA = 5.670373e-8 * 1e-6 / np.pi
FLAME_KELVIN_PER_UNIT = 1000.0
FLAME_IGNITION = 1.5      # FluidDomainSettings.flame_ignition's default (× 1000 K)
FLAME_MAX_TEMP = 3.0      # FluidDomainSettings.flame_max_temp's default (× 1000 K)
FLAME_THRESHOLD = 0.01    # flame at or below it has no temperature
# Stops from the threshold to the range's end, evenly in flame: the piecewise-linear ramp is
# within 1e-3 of its peak of the continuous emission over 1500–3000 K (24: 4e-4, 8: 4e-3).
EMISSION_STOPS = 16
# Width (in ramp position) of the rise at the threshold: a jump, without two stops at one
# position (Blender's order of tied stops is not defined).
EMISSION_JUMP = 1e-5


def flame_kelvin(flame, ignition=FLAME_IGNITION, max_temp=FLAME_MAX_TEMP):
    """Blender's temperature (K) of a Mantaflow flame value: 0 at or below the threshold."""
    flame = np.asarray(flame, dtype=np.float64)
    kelvin = FLAME_KELVIN_PER_UNIT * (ignition + flame * (max_temp - ignition))
    return np.where(flame > FLAME_THRESHOLD, kelvin, 0.0)


def working_space():
    """The file's scene-linear working space (Blender 5: Rec.709, Rec.2020 or ACEScg), in
    which blackbody colours are written."""
    from ..core.blackbody import WORKING_SPACES
    space = getattr(getattr(bpy.data, "colorspace", None), "working_space", "Linear Rec.709")
    return space if space in WORKING_SPACES else "Linear Rec.709"


def blackbody_emission(kelvin):
    """Principled Volume's blackbody emission per Blender unit at ``kelvin`` (Blackbody
    Intensity 1, white tint): Stefan–Boltzmann × the Blackbody node's colour of luminance 1
    (``core.blackbody``, clamped at 0 as the node); 0 at 0 K. Float64 (..., 3)."""
    t = np.asarray(kelvin, dtype=np.float64)
    out = np.zeros(t.shape + (3,))
    hot = t > 0.0
    if np.any(hot):
        out[hot] = (BLACKBODY_SIGMA * t[hot] ** 4)[:, None] * \
            blackbody_rgb(t[hot], clip_negative=True, working_space=working_space())
    return out


def default_emission_stops(value_min=0.0, value_max=1.0, ignition=FLAME_IGNITION,
                           max_temp=FLAME_MAX_TEMP, kelvin_per_unit=FLAME_KELVIN_PER_UNIT,
                           tint=(1.0, 1.0, 1.0), flame=True):
    """(positions, rgba) of the default emission ramp for the emission range
    ``value_min … value_max`` (ramp position s is the flame value value_min + s·(max − min)):
    black up to the flame threshold, then Blender's fire emission
    ``blackbody_emission(flame_kelvin(flame))`` (colours above 1: light per Blender unit),
    alpha 0 (a pure emitter). With emission strength 1 it emits what Principled Volume at
    Blackbody Intensity 1 emits on a fire domain whose flame temperatures are ``ignition``
    and ``max_temp`` (× 1000 K); the strength then plays Blackbody Intensity's part.
    Principled Volume's other fire inputs: ``kelvin_per_unit`` is its Temperature (the
    kelvin of temperature attribute 1, 1000 by default), ``tint`` its Blackbody Tint;
    ``flame=False`` reads the grid as the temperature attribute itself (kelvin =
    ``kelvin_per_unit`` × value, no threshold), as Cycles reads a Volume object's grid."""
    lo, hi = float(value_min), float(value_max)
    if not hi > lo:
        return [0.0, 1.0], [(0.0, 0.0, 0.0, 0.0)] * 2
    threshold = FLAME_THRESHOLD if flame else 0.0
    start = max(lo, threshold)
    if start >= hi:       # nothing in the range is hot enough to glow
        return [0.0, 1.0], [(0.0, 0.0, 0.0, 0.0)] * 2
    values = np.linspace(start, hi, EMISSION_STOPS if flame else 2 * EMISSION_STOPS)
    positions = (values - lo) / (hi - lo)
    if flame:
        kelvin = kelvin_per_unit * (ignition + values * (max_temp - ignition))
    else:
        kelvin = kelvin_per_unit * values
    colours = blackbody_emission(kelvin) * np.maximum(np.asarray(tint, dtype=np.float64), 0.0)
    if start > lo:        # black below the threshold, the jump just above it
        positions[0] = min(positions[0] + EMISSION_JUMP, 0.5 * (positions[0] + positions[1]))
        positions = np.concatenate([[0.0, (start - lo) / (hi - lo)], positions])
        colours = np.concatenate([np.zeros((2, 3)), colours])
    return [float(p) for p in positions], [(*map(float, c), 0.0) for c in colours]


def flame_temperatures(owner):
    """(flame_ignition, flame_max_temp) of the fluid domain using ``owner`` (its mesh), else
    Mantaflow's defaults (a Volume object, e.g. an imported cache, carries none)."""
    from .fluid_cache import fluid_modifier
    for obj in bpy.data.objects:
        if obj.data == owner:
            modifier = fluid_modifier(obj)
            if modifier is not None:
                settings = modifier.domain_settings
                return float(settings.flame_ignition), float(settings.flame_max_temp)
    return FLAME_IGNITION, FLAME_MAX_TEMP


def emission_stops(owner):
    """The default emission ramp of ``owner`` for its emission range and flame temperatures."""
    piv = owner.piv
    return default_emission_stops(piv.emission_value_min, piv.emission_value_max,
                                  *flame_temperatures(owner))


def ensure_emission_ramp_node(volume):
    """The emission field's ColorRamp node of ``volume`` (created on first use with the
    default fire ramp for the volume's emission range, which should be read first)."""
    return _ensure_ramp(volume, "emission_ramp_tree", EMISSION_RAMP_TREE_PREFIX,
                        lambda: emission_stops(volume))


def ramp_state(ramp):
    """Everything of ``ramp`` that ``restore_ramp`` puts back."""
    return ([(e.position, tuple(e.color)) for e in ramp.elements], ramp.color_mode,
            ramp.interpolation, ramp.hue_interpolation)


def _write_stops(ramp, positions, rgba, interpolation, color_mode="RGB"):
    elements = ramp.elements
    while len(elements) > len(positions):
        elements.remove(elements[-1])
    while len(elements) < len(positions):
        elements.new(1.0)
    # Assign in order; Blender re-sorts elements by position as they are moved.
    order = np.argsort(positions, kind="stable")
    for element, index in zip(list(elements), order):
        element.position = positions[index]
    for element, index in zip(sorted(elements, key=lambda e: e.position), order):
        element.color = rgba[index]
    ramp.color_mode = color_mode
    ramp.interpolation = interpolation


def restore_ramp(ramp, state):
    """Put ``ramp`` back as ``ramp_state`` found it (stops Blender held, so it holds them)."""
    stops, color_mode, interpolation, hue_interpolation = state
    _write_stops(ramp, [p for p, _c in stops], [c for _p, c in stops], interpolation,
                 color_mode)
    ramp.hue_interpolation = hue_interpolation


def set_ramp_stops(ramp, positions, rgba, interpolation="LINEAR", what="ramp"):
    """Make ``ramp`` (a ColorRamp) exactly these stops, RGB, or leave it as it was: the stops
    are checked first (``core.ramp_stops.check_stops``: what Blender can hold; ValueError
    naming ``what``), and should Blender refuse anyway the ramp gets its old stops back."""
    positions, rgba, interpolation = check_stops(positions, rgba, interpolation, what)
    before = ramp_state(ramp)
    try:
        _write_stops(ramp, positions, rgba, interpolation)
    except (RuntimeError, TypeError, ValueError):
        restore_ramp(ramp, before)
        raise


def transfer_function_from_ramp(ramp, extinction=1.0, colour_model="tau_c"):
    """A :class:`TransferFunction` equal to what Blender's ``ramp`` evaluates to.

    Every colour mode goes through ``TransferFunction.from_ramp`` (RGB LINEAR/CONSTANT exact,
    the rest sampled within its stated tolerance, docs/design.md §2).  Blender stays the
    authority for HSV/HSL, whose blending core.colorramp reimplements: the result is checked
    against ``ramp.evaluate`` at every knot and knot-interval midpoint, and if it disagrees
    (a Blender whose blending changed) the ramp is sampled densely instead, with a message.
    """
    elements = sorted(ramp.elements, key=lambda e: e.position)
    tf = TransferFunction.from_ramp([e.position for e in elements],
                                    [tuple(e.color) for e in elements],
                                    interpolation=ramp.interpolation, extinction=extinction,
                                    colour_model=colour_model, color_mode=ramp.color_mode,
                                    hue_interpolation=ramp.hue_interpolation)
    if ramp.color_mode == "RGB":
        return tf
    error = deviation_from_blender(ramp, tf)
    if error <= tf.sampling_error + EVALUATE_SLACK:
        return tf
    print(f"Pre-Integrated Volumes: {ramp.color_mode} ramp conversion is {error:.2g} off "
          f"ColorRamp.evaluate; sampling it at {EVALUATE_SAMPLES} points instead", flush=True)
    return sampled_transfer_function(ramp, extinction, colour_model)


def _evaluate(ramp, s):
    rgba = np.array([ramp.evaluate(float(x)) for x in s], dtype=np.float64)
    rgba[:, :3] = np.maximum(rgba[:, :3], 0.0)  # as the converter: no negative emission
    return rgba


def deviation_from_blender(ramp, tf):
    """Max abs difference between ``tf`` and ``ramp.evaluate`` at the knots of ``tf`` and the
    midpoints of its knot intervals (where a chord is furthest from the curve)."""
    x = tf.knots
    # at the float32 positions ramp.evaluate really uses (beside a jump it matters)
    s = np.unique(np.concatenate([x, 0.5 * (x[:-1] + x[1:])]).astype(np.float32))
    s = s.astype(np.float64)
    return float(np.max(np.abs(tf.classify(s) - _evaluate(ramp, s))))


def sampled_transfer_function(ramp, extinction=1.0, colour_model="tau_c",
                              samples=EVALUATE_SAMPLES):
    """``ramp.evaluate`` sampled uniformly: correct for any ramp, but many knots."""
    s = np.linspace(0.0, 1.0, samples)
    return TransferFunction.from_knots(s, _evaluate(ramp, s), extinction=extinction,
                                       colour_model=colour_model)


def ramp_signature(ramp):
    """Cheap fingerprint of a ramp's state, to notice edits without a depsgraph update."""
    return (ramp.color_mode, ramp.interpolation, ramp.hue_interpolation,
            tuple((e.position, *e.color) for e in ramp.elements))


DEFAULT_RAMP = ((0.0, 1.0), ((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0)))


def material_ramp_node(material):
    """The material's ColorRamp node: the one named RAMP_NODE, else the first one."""
    tree = material.node_tree if material is not None else None
    if tree is None:
        return None
    node = tree.nodes.get(RAMP_NODE)
    if node is None or node.type != "VALTORGB":
        node = next((n for n in tree.nodes if n.type == "VALTORGB"), None)
    return node


def volume_ramp(volume):
    """The ColorRamp that is the volume's transfer function (its own, or its material's),
    or None when there is none yet (drawing must not create data)."""
    piv = volume.piv
    if piv.ramp_source == "MATERIAL":
        node = material_ramp_node(piv.ramp_material)
        if node is not None:
            return node.color_ramp
    tree = piv.ramp_tree
    node = tree.nodes.get(RAMP_NODE) if tree is not None else None
    return node.color_ramp if node is not None else None


_tf_cache = {}


def volume_transfer_function(volume):
    """The volume's transfer function, rebuilt only when the ramp or its settings changed."""
    settings = volume.piv
    ramp = volume_ramp(volume)
    key = (ramp_signature(ramp) if ramp is not None else None, settings.extinction,
           settings.colour_model)
    cached = _tf_cache.get(volume.name_full)
    if cached is not None and cached[0] == key:
        return cached[1]
    if ramp is None:
        tf = TransferFunction.from_ramp(*DEFAULT_RAMP, extinction=settings.extinction,
                                        colour_model=settings.colour_model)
    else:
        tf = transfer_function_from_ramp(ramp, settings.extinction, settings.colour_model)
    _tf_cache[volume.name_full] = (key, tf)
    return tf


def emission_ramp(volume):
    """The emission field's ColorRamp, or None when there is none yet."""
    tree = volume.piv.emission_ramp_tree
    node = tree.nodes.get(RAMP_NODE) if tree is not None else None
    return node.color_ramp if node is not None else None


_emission_tf_cache = {}


def emission_transfer_function(volume):
    """The emission field's transfer function: a pure emitter (every alpha 0) in the
    associated model, emission density = ``emission_strength`` × ramp RGB; None when the
    volume has no emission grid. Rebuilt only when the ramp or the strength changed."""
    settings = volume.piv
    if not settings.emission_grid:
        return None
    ramp = emission_ramp(volume)
    key = (ramp_signature(ramp) if ramp is not None else
           ("default", settings.emission_value_min, settings.emission_value_max,
            flame_temperatures(volume)), settings.emission_strength)
    cached = _emission_tf_cache.get(volume.name_full)
    if cached is not None and cached[0] == key:
        return cached[1]
    if ramp is None:
        positions, rgba = emission_stops(volume)
    else:
        elements = sorted(ramp.elements, key=lambda e: e.position)
        positions, rgba = [e.position for e in elements], [tuple(e.color) for e in elements]
    rgba = [(*np.maximum(c[:3], 0.0), 0.0) for c in rgba]   # emits, never absorbs
    interpolation = ramp.interpolation if ramp is not None else "LINEAR"
    color_mode = ramp.color_mode if ramp is not None else "RGB"
    hue = ramp.hue_interpolation if ramp is not None else "NEAR"
    tf = TransferFunction.from_ramp(positions, rgba, interpolation=interpolation,
                                    extinction=settings.emission_strength,
                                    colour_model="associated", color_mode=color_mode,
                                    hue_interpolation=hue)
    _emission_tf_cache[volume.name_full] = (key, tf)
    return tf


def forget(live_names=None):
    for name in list(_emission_tf_cache):
        if live_names is None or name not in live_names:
            del _emission_tf_cache[name]
    for name in list(_tf_cache):
        if live_names is None or name not in live_names:
            del _tf_cache[name]

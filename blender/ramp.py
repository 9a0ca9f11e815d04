# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender ColorRamps <-> core TransferFunction.

A volume owns its ramp through a hidden shader node tree holding one ColorRamp node
(``ShaderNodeValToRGB``): the only place Blender lets a ColorRamp live outside a material,
and one ``template_color_ramp`` can draw in the panel.
"""

import numpy as np
import bpy

from ..core.blackbody import blackbody_rgb
from ..core.transfer import TransferFunction

RAMP_NODE = "PIV Ramp"
# The hidden node tree owning a volume's ramp is named after the volume (kept on rename).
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
        tree = bpy.data.node_groups.new(prefix + volume.name, "ShaderNodeTree")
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
# The default emission ramp: black at 0, then blackbody colours from 1000 K to 2500 K whose
# brightest channel grows with the flame value (alpha 0 everywhere: a pure emitter).
EMISSION_KELVIN = (1000.0, 2500.0)
EMISSION_STOPS = 5


def default_emission_stops():
    """(positions, rgba) of the default emission ramp."""
    positions = np.linspace(0.0, 1.0, EMISSION_STOPS)
    kelvin = EMISSION_KELVIN[0] + positions * (EMISSION_KELVIN[1] - EMISSION_KELVIN[0])
    rgb = np.array([blackbody_rgb(k, clip_negative=True) for k in kelvin], dtype=np.float64)
    rgb = rgb / rgb.max(axis=1, keepdims=True) * positions[:, None]
    return list(positions), [(*c, 0.0) for c in rgb]


def ensure_emission_ramp_node(volume):
    """The emission field's ColorRamp node of ``volume`` (created on first use with the
    default blackbody ramp)."""
    return _ensure_ramp(volume, "emission_ramp_tree", EMISSION_RAMP_TREE_PREFIX,
                        default_emission_stops)


def set_ramp_stops(ramp, positions, rgba, interpolation="LINEAR"):
    positions = list(positions)
    rgba = [tuple(c) for c in rgba]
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
    ramp.color_mode = "RGB"
    ramp.interpolation = interpolation


def transfer_function_from_ramp(ramp, extinction=1.0, colour_model="tau_c"):
    """A :class:`TransferFunction` equal to what Blender's ``ramp`` evaluates to.

    Every colour mode goes through ``TransferFunction.from_ramp`` (RGB LINEAR/CONSTANT exact,
    the rest sampled within its stated tolerance, docs/design.md §2).  Blender stays the
    authority for HSV/HSL, whose blending core.transfer reimplements: the result is checked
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
    key = (ramp_signature(ramp) if ramp is not None else None, settings.emission_strength)
    cached = _emission_tf_cache.get(volume.name_full)
    if cached is not None and cached[0] == key:
        return cached[1]
    if ramp is None:
        positions, rgba = default_emission_stops()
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

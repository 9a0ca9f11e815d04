# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender ColorRamps <-> core TransferFunction.

A volume owns its ramp through a hidden shader node tree holding one ColorRamp node
(``ShaderNodeValToRGB``): the only place Blender lets a ColorRamp live outside a material,
and one ``template_color_ramp`` can draw in the panel.
"""

import numpy as np
import bpy

from ..core.transfer import TransferFunction

RAMP_NODE = "PIV Ramp"
# The hidden node tree owning a volume's ramp is named after the volume (kept on rename).
RAMP_TREE_PREFIX = ".PIV Ramp "
# Non-RGB ramps (HSV/HSL blending) are sampled through ColorRamp.evaluate this finely.
EVALUATE_SAMPLES = 1025


def ensure_ramp_node(volume):
    """The ColorRamp node of ``volume`` (created on first use with a grey-to-white ramp)."""
    tree = volume.piv.ramp_tree
    if tree is None:
        tree = bpy.data.node_groups.new(RAMP_TREE_PREFIX + volume.name, "ShaderNodeTree")
        tree.use_fake_user = False
        volume.piv.ramp_tree = tree
    node = tree.nodes.get(RAMP_NODE)
    if node is None:
        node = tree.nodes.new("ShaderNodeValToRGB")
        node.name = node.label = RAMP_NODE
        elements = node.color_ramp.elements
        elements[0].color = (0.0, 0.0, 0.0, 0.0)
        elements[1].color = (1.0, 1.0, 1.0, 1.0)
    return node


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
    """A :class:`TransferFunction` equal to what Blender's ``ramp`` evaluates to."""
    if ramp.color_mode == "RGB":
        elements = sorted(ramp.elements, key=lambda e: e.position)
        return TransferFunction.from_ramp([e.position for e in elements],
                                          [tuple(e.color) for e in elements],
                                          interpolation=ramp.interpolation,
                                          extinction=extinction, colour_model=colour_model)
    s = np.linspace(0.0, 1.0, EVALUATE_SAMPLES)
    rgba = np.array([ramp.evaluate(float(x)) for x in s])
    return TransferFunction.from_knots(s, rgba, extinction=extinction, colour_model=colour_model)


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


def forget(live_names=None):
    for name in list(_tf_cache):
        if live_names is None or name not in live_names:
            del _tf_cache[name]

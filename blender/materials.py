# SPDX-License-Identifier: GPL-3.0-or-later
"""Materials, read and written: what a material's volume shader says
(``core.volume_material.VolumeShader``: Principled Volume, Volume Scatter, Volume
Absorption, Volume Coefficients, Emission, Add and Mix Shader with constant inputs), and
the matching material the extension builds for Cycles/EEVEE, added beside the object's own
materials, never in place of one (docs/design.md §5, *The domain's material*).

An input driven by another node (a texture plugged into Density) cannot be followed: its
socket's own value is read and a note names the input and the node; the panel and the
render report show these notes.
"""

import bpy

from ..core.volume_material import VolumeShader
from .ramp import RAMP_NODE, ensure_emission_ramp_node, set_ramp_stops, volume_ramp

# Custom property on materials the extension made (the volume's name): such a material is
# the extension's, never the artist's look.
GENERATED_KEY = "piv_generated"
# Node groups and nested mixes deeper than this are not followed (a cycle guard too).
MAX_SHADER_DEPTH = 16


# ------------------------------------------------------------------------------------------
# which material, which output


def volume_output(material):
    """The material's active output node (Cycles' or All), or None."""
    tree = material.node_tree if material is not None else None
    if tree is None:
        return None
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL"]
    for wanted in (lambda n: n.is_active_output and n.target in ("ALL", "CYCLES"),
                   lambda n: n.target in ("ALL", "CYCLES"), lambda n: True):
        found = [n for n in outputs if wanted(n)]
        if found:
            return found[0]
    return None


def is_volume_only(material):
    """A material whose output has a Volume input linked and no Surface: a fog box or a
    simulation's material, not a solid."""
    output = volume_output(material)
    if output is None:
        return False
    return output.inputs["Volume"].is_linked and not output.inputs["Surface"].is_linked


def is_generated(material):
    return material is not None and GENERATED_KEY in material.keys()


def object_volume_material(obj):
    """The first material of ``obj`` whose output has a volume shader, other than the
    extension's own matching material; None when there is none."""
    for slot in obj.material_slots:
        material = slot.material
        output = volume_output(material)
        if (output is not None and output.inputs["Volume"].is_linked
                and not is_generated(material)):
            return material
    return None


# ------------------------------------------------------------------------------------------
# reading a volume shader


def _linked_from(socket):
    """The node feeding ``socket`` (through reroutes), or None."""
    seen = 0
    while socket.is_linked and seen < MAX_SHADER_DEPTH:
        link = socket.links[0]
        if not link.is_valid or link.is_muted:
            return None
        node = link.from_node
        if node.type != "REROUTE":
            return node
        socket = node.inputs[0]
        seen += 1
    return None


class _Reader:
    """Reads one material's volume shader, collecting notes of what is not followed."""

    def __init__(self, material):
        self.material = material
        self.notes = []

    def value(self, node, name):
        socket = node.inputs[name]
        value = socket.default_value
        if socket.is_linked:
            source = _linked_from(socket)
            shown = value if isinstance(value, (str, float, int)) else tuple(value)[:3]
            shown = (f"{shown:g}" if isinstance(shown, float)
                     else ", ".join(f"{v:g}" for v in shown) if isinstance(shown, tuple)
                     else repr(shown))
            self.notes.append(f"{node.name}: {name} is driven by "
                              f"'{source.name if source else 'a link'}'; drawn with its own "
                              f"value ({shown})")
        if isinstance(value, str):
            return value
        try:
            return tuple(value)
        except TypeError:
            return float(value)

    def shader(self, node, depth=0):
        """The VolumeShader of ``node``'s output, or None (noted) when it is not read."""
        if node is None:
            return None
        if depth > MAX_SHADER_DEPTH:
            self.notes.append(f"{node.name}: shaders nested deeper than {MAX_SHADER_DEPTH}")
            return None
        kind = node.type
        if kind == "PRINCIPLED_VOLUME":
            v = lambda name: self.value(node, name)   # noqa: E731
            return VolumeShader.principled(
                colour=v("Color"), density=v("Density"), anisotropy=v("Anisotropy"),
                absorption_colour=v("Absorption Color"),
                emission_strength=v("Emission Strength"), emission_colour=v("Emission Color"),
                blackbody_intensity=v("Blackbody Intensity"),
                blackbody_tint=v("Blackbody Tint"), temperature=v("Temperature"),
                density_attribute=v("Density Attribute"),
                colour_attribute=v("Color Attribute"),
                temperature_attribute=v("Temperature Attribute"))
        if kind == "VOLUME_SCATTER":
            self._phase(node)
            return VolumeShader.scatter(self.value(node, "Color"), self.value(node, "Density"),
                                        self.value(node, "Anisotropy"))
        if kind == "VOLUME_ABSORPTION":
            return VolumeShader.absorber(self.value(node, "Color"), self.value(node, "Density"))
        if kind == "VOLUME_COEFFICIENTS":
            self._phase(node)
            return VolumeShader(scattering=self.value(node, "Scatter Coefficients"),
                                absorption=self.value(node, "Absorption Coefficients"),
                                anisotropy=self.value(node, "Anisotropy"),
                                emission=self.value(node, "Emission Coefficients"))
        if kind == "EMISSION":
            return VolumeShader.emitter(self.value(node, "Color"), self.value(node, "Strength"))
        if kind in ("ADD_SHADER", "MIX_SHADER"):
            first, second = [s for s in node.inputs if s.type == "SHADER"][:2]
            weights = (1.0, 1.0)
            if kind == "MIX_SHADER":
                fac = min(max(self.value(node, "Fac"), 0.0), 1.0)
                weights = (1.0 - fac, fac)
            parts = [(self.shader(_linked_from(socket), depth + 1), weight)
                     for socket, weight in zip((first, second), weights)]
            parts = [_scaled(shader, weight) for shader, weight in parts
                     if shader is not None and weight > 0.0]
            if not parts:
                return None
            return parts[0] if len(parts) == 1 else parts[0].plus(parts[1])
        self.notes.append(f"{node.name}: a '{node.bl_label}' node is not a volume shader the "
                          "extension reads; left out")
        return None

    def _phase(self, node):
        phase = getattr(node, "phase", "HENYEY_GREENSTEIN")
        if phase != "HENYEY_GREENSTEIN":
            self.notes.append(f"{node.name}: the {phase.replace('_', '-').title()} phase "
                              "function is drawn as Henyey-Greenstein with its Anisotropy")


def _scaled(shader, weight):
    """``shader`` × ``weight`` (a Mix Shader's share)."""
    if weight == 1.0:
        return shader
    scale = lambda rgb: tuple(weight * c for c in rgb)   # noqa: E731
    return VolumeShader(scale(shader.scattering), scale(shader.absorption), shader.anisotropy,
                        scale(shader.emission), weight * shader.blackbody_intensity,
                        shader.blackbody_tint, shader.temperature, shader.density_attribute,
                        shader.colour_attribute, shader.temperature_attribute,
                        shader.absorption_colour, shader.notes)


def read_volume_shader(material):
    """The ``VolumeShader`` of ``material``'s volume output (its notes name what is not
    followed, prefixed with the material), or None when it has no volume shader."""
    output = volume_output(material)
    if output is None or not output.inputs["Volume"].is_linked:
        return None
    reader = _Reader(material)
    shader = reader.shader(_linked_from(output.inputs["Volume"]))
    if shader is None:
        return None
    notes = [f"{material.name}: {note}" for note in list(reader.notes) + list(shader.notes)]
    return VolumeShader(**{**shader.__dict__, "notes": tuple(dict.fromkeys(notes))})


# ------------------------------------------------------------------------------------------
# the matching material (Create Matching Material)


def attach_matching_material(obj, material):
    """Put the extension's ``material`` on ``obj`` without replacing the artist's own: a
    slot holding a material the extension made for it is reused, otherwise the material
    is added in a new slot beside the others. Returns a sentence saying where it went."""
    materials = obj.data.materials
    for index, existing in enumerate(materials):
        if is_generated(existing):
            materials[index] = material
            if existing.users == 0:
                bpy.data.materials.remove(existing)
            return f"replaces the extension's earlier material in slot {index + 1}"
    own = [m.name for m in materials if m is not None]
    if not materials or (len(materials) == 1 and materials[0] is None):
        if materials:
            materials[0] = material
        else:
            materials.append(material)
        return "is the object's material"
    materials.append(material)
    return (f"is added in slot {len(materials)} beside {', '.join(repr(n) for n in own)}, "
            "which Cycles and EEVEE still render; assign it to render the extension's look")


def build_matching_material(volume):
    """Emission-absorption with the same ramp: emission density tau·c (or extinction·rgb for
    the associated model) and absorption tau = extinction·alpha, black absorption colour so
    Cycles' coefficient is exactly tau."""
    piv = volume.piv
    from .volume_source import object_name
    material = bpy.data.materials.new(f"PIV {object_name(volume)}")   # after the object
    material[GENERATED_KEY] = volume.name
    tree = material.node_tree   # node-based since Blender 5.0 (use_nodes is deprecated)
    if tree is None:            # Blender 5.1 still creates the tree on request
        material.use_nodes = True
        tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    attribute = tree.nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = piv.grid_name
    attribute.attribute_type = "GEOMETRY"
    mapping = tree.nodes.new("ShaderNodeMapRange")
    mapping.clamp = True
    mapping.inputs["From Min"].default_value = piv.value_min
    mapping.inputs["From Max"].default_value = piv.value_max
    ramp_node = tree.nodes.new("ShaderNodeValToRGB")
    ramp_node.name = ramp_node.label = RAMP_NODE
    source = volume_ramp(volume)
    if source is not None:
        copy_ramp(source, ramp_node.color_ramp)
    extinction = tree.nodes.new("ShaderNodeMath")
    extinction.operation = "MULTIPLY"
    extinction.inputs[1].default_value = piv.extinction
    emission = tree.nodes.new("ShaderNodeEmission")
    absorption = tree.nodes.new("ShaderNodeVolumeAbsorption")
    absorption.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    add = tree.nodes.new("ShaderNodeAddShader")
    links = tree.links
    links.new(attribute.outputs["Fac"], mapping.inputs["Value"])
    links.new(mapping.outputs["Result"], ramp_node.inputs["Fac"])
    links.new(ramp_node.outputs["Alpha"], extinction.inputs[0])
    links.new(ramp_node.outputs["Color"], emission.inputs["Color"])
    links.new(extinction.outputs["Value"], absorption.inputs["Density"])
    if piv.colour_model == "tau_c":
        links.new(extinction.outputs["Value"], emission.inputs["Strength"])
    else:
        emission.inputs["Strength"].default_value = piv.extinction
    links.new(emission.outputs["Emission"], add.inputs[0])
    links.new(absorption.outputs["Volume"], add.inputs[1])
    links.new(add.outputs["Shader"], output.inputs["Volume"])
    for index, node in enumerate((attribute, mapping, ramp_node, extinction, emission,
                                  absorption, add, output)):
        node.location = (index * 220 - 800, 0)
    if piv.scattering:
        _scattering_nodes(tree, piv, ramp_node, extinction, emission, absorption, add)
    if piv.emission_grid:
        _emission_field_nodes(tree, volume, add, output)
    return material


def _scattering_nodes(tree, piv, ramp_node, extinction, emission, absorption, add):
    """A scattering volume: Volume Scatter with the albedo as its colour and a Volume
    Absorption of the rest (colour = albedo: absorption density x (1 - albedo)), so the
    extinction stays extinction x alpha and the ramp no longer emits."""
    links = tree.links
    scatter = tree.nodes.new("ShaderNodeVolumeScatter")
    scatter.inputs["Anisotropy"].default_value = piv.anisotropy
    links.new(extinction.outputs["Value"], scatter.inputs["Density"])
    if piv.albedo_source == "RAMP":
        links.new(ramp_node.outputs["Color"], scatter.inputs["Color"])
        links.new(ramp_node.outputs["Color"], absorption.inputs["Color"])
    else:
        scatter.inputs["Color"].default_value = (*piv.albedo, 1.0)
        absorption.inputs["Color"].default_value = (*piv.albedo, 1.0)
    tree.nodes.remove(emission)
    links.new(scatter.outputs["Volume"], add.inputs[0])
    scatter.location = (80, 200)


def _emission_field_nodes(tree, volume, add, output):
    """The emission field: its grid mapped by its range through a copy of its ramp, emitted
    with its strength (per unit, as the extension draws it), added to the main field."""
    piv, links = volume.piv, tree.links
    attribute = tree.nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = piv.emission_grid
    attribute.attribute_type = "GEOMETRY"
    mapping = tree.nodes.new("ShaderNodeMapRange")
    mapping.clamp = True
    mapping.inputs["From Min"].default_value = piv.emission_value_min
    mapping.inputs["From Max"].default_value = piv.emission_value_max
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    ramp.label = "PIV Emission Ramp"
    copy_ramp(ensure_emission_ramp_node(volume).color_ramp, ramp.color_ramp)
    glow = tree.nodes.new("ShaderNodeEmission")
    glow.inputs["Strength"].default_value = piv.emission_strength
    total = tree.nodes.new("ShaderNodeAddShader")
    links.new(attribute.outputs["Fac"], mapping.inputs["Value"])
    links.new(mapping.outputs["Result"], ramp.inputs["Fac"])
    links.new(ramp.outputs["Color"], glow.inputs["Color"])
    links.new(add.outputs["Shader"], total.inputs[0])
    links.new(glow.outputs["Emission"], total.inputs[1])
    links.new(total.outputs["Shader"], output.inputs["Volume"])
    for index, node in enumerate((attribute, mapping, ramp, glow, total)):
        node.location = (index * 220 - 800, -300)


def copy_ramp(source, target):
    set_ramp_stops(target, [e.position for e in source.elements],
                   [tuple(e.color) for e in source.elements], source.interpolation)
    target.color_mode = source.color_mode
    target.hue_interpolation = source.hue_interpolation

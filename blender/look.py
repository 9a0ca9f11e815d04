# SPDX-License-Identifier: GPL-3.0-or-later
"""The look of simulation data: one function (:func:`apply_look`) that Use
Pre-Integrated Display on a fluid domain or a simulation's Volume and File > Import of a
simulation cache both call, so the same data gets the same look whichever way it comes in
(docs/design.md §5, *The domain's material*).

The look is what Cycles renders: the object's own volume material (read by
``blender.materials``) or, without one, Blender's Quick Smoke / Quick Fire material
(Principled Volume, Density 5, grey Color, Blackbody Intensity 1 for a fire). Each input
the extension models is mapped; what it cannot follow is kept as notes, shown in the panel
(``piv.material_notes``).
"""

from ..core.readers import VolumeReadError
from ..core.volume_material import VolumeShader, extension_look
from . import vdb
from .grid_choice import quiet, simulation_burns, value_range_of
from .volume_source import COLOUR_GRIDS
from .ramp import (DEFAULT_RAMP, FLAME_IGNITION, FLAME_MAX_TEMP, default_emission_stops,
                   ensure_emission_ramp_node, ensure_ramp_node, set_ramp_stops)

# Grids beside ``density`` that mark a simulation cache (Mantaflow writes velocity always,
# flame for fire; EmberGen writes flame).
SIMULATION_GRIDS = ("flame", "velocity")
# The attribute names of a fluid domain that Blender derives from the cache.
DOMAIN_COLOUR_ATTRIBUTE = "color"
DOMAIN_TEMPERATURE_ATTRIBUTE = "temperature"   # from the flame (blender.ramp.flame_kelvin)

# What Quick Smoke and Quick Fire give a domain (and what a simulation without a material
# gets): Principled Volume at Density 5, its default grey Color; a fire glows at Blackbody
# Intensity 1 from the domain's temperature.
QUICK_SMOKE = VolumeShader.principled(density=5.0)
QUICK_FIRE = VolumeShader.principled(density=5.0, blackbody_intensity=1.0)


def is_simulation(grid_names, main):
    """Whether a file with ``grid_names`` drawn through ``main`` is a smoke or fire
    simulation's frame (``density`` with a ``flame`` or ``velocity`` grid beside it)."""
    return main == "density" and any(name in grid_names for name in SIMULATION_GRIDS)


def default_shader(grid_names, burns=True):
    """Blender's Quick Fire material for a cache whose simulation burns (``burns``: every
    gas cache has a flame grid, a smoke-only one empty), else Quick Smoke's."""
    return QUICK_FIRE if "flame" in grid_names and burns else QUICK_SMOKE


def apply_look(obj, owner, files, grid_name, value_range):
    """The look of ``obj`` (a fluid domain, or a Volume whose frames are a simulation's:
    :func:`is_simulation`) with settings owner ``owner``: its own volume material's, or
    Quick Smoke / Quick Fire's without one (:func:`apply_shader_look`). Other volumes keep
    theirs (returns ""); else the summary for the report."""
    from .materials import object_volume_material, read_volume_shader
    from .fluid_cache import fluid_modifier
    modifier = fluid_modifier(obj)
    grids = [name for name, _kind in vdb.list_grids(files[0])] if files else []
    if modifier is None and not is_simulation(grids, grid_name):
        return ""
    material = object_volume_material(obj)
    shader = read_volume_shader(material) if material is not None else None
    return apply_shader_look(owner, files, grid_name, value_range, shader,
                             material.name if shader is not None else "",
                             modifier.domain_settings if modifier is not None else None,
                             range_of=lambda name: value_range_of(obj, files, name),
                             burns=simulation_burns(obj, files))


def apply_shader_look(owner, files, grid_name, value_range, shader=None, material_name="",
                      domain=None, range_of=None, burns=True):
    """Set ``owner.piv`` (a Volume or a fluid domain's Mesh) to draw its simulation as
    ``shader`` renders in Cycles (None: Quick Smoke / Quick Fire, :func:`default_shader`).
    ``files``: the frames (their first lists the grids); ``grid_name``/``value_range``: the
    chosen grid and its range; ``domain``: the fluid modifier's domain settings, None for a
    Volume (a domain's ``temperature`` and ``color`` attributes are derived from its cache;
    a Volume's attributes are its grids). ``range_of``: a grid's (lo, hi) over the frames,
    read where it is drawn (a domain with Noise: its noise grids; default over ``files``);
    ``burns``: whether the simulation makes fire (``grid_choice.simulation_burns``): without
    it there is no Quick Fire look, and a domain's flame is no Emission Field whatever its
    material says. Returns a summary for the
    report; the notes are stored in ``piv.material_notes``."""
    piv = owner.piv
    if range_of is None:
        def range_of(name):
            return vdb.sequence_value_range(files, name)[0]
    grids = [name for name, _kind in vdb.list_grids(files[0])] if files else []
    scalar = {name for name, _kind in vdb.scalar_grids(vdb.list_grids(files[0]))} if files else set()
    from_material = shader is not None
    shader = shader or default_shader(grids, burns)
    notes = list(shader.notes)
    source = f"material {material_name!r}" if from_material else (
        "Quick Fire's material" if shader is QUICK_FIRE else "Quick Smoke's material")

    # Density and its attribute: the grid drawn.
    attribute = shader.density_attribute
    if not attribute:
        notes.append("Density Attribute is empty: Cycles fills the volume's bounds evenly; "
                     f"drawn from grid {grid_name!r}")
    elif attribute != grid_name and attribute in scalar:
        grid_name = attribute
        value_range = range_of(grid_name)
    elif attribute != grid_name:
        notes.append(f"Density Attribute {attribute!r} is not a grid of the cache; drawn from "
                     f"grid {grid_name!r}")
    with quiet():
        piv.grid_name = grid_name
    piv.value_min, piv.value_max = value_range
    low, high = value_range

    # Extinction, albedo, anisotropy (the smoke), with the ramp's alpha linear over the
    # range so extinction x alpha(s) is Density x the grid's value.
    look = extension_look(shader)
    notes += [n for n in look.notes if n not in notes]
    set_ramp_stops(ensure_ramp_node(owner).color_ramp, *DEFAULT_RAMP)
    piv.ramp_source = "VOLUME"
    piv.colour_model = "tau_c"
    piv.extinction = max(look.extinction * max(high - low, 1e-6), 0.0)
    if low > 1e-6:
        notes.append(f"the grid's range starts at {low:.3g}, not 0: Cycles' density there is "
                     "drawn as 0")
    piv.scattering, piv.albedo_source = True, "COLOUR"
    piv.albedo = look.albedo or (0.0, 0.0, 0.0)
    piv.anisotropy, piv.world_ambient = look.anisotropy, True

    # Colour attribute: a smoke's colour grids become its per-voxel colour.
    piv.colour_grid = ""
    colour = shader.colour_attribute
    if colour:
        if (domain is not None and colour == DOMAIN_COLOUR_ATTRIBUTE
                and all(name in scalar for name in COLOUR_GRIDS[colour])):
            piv.colour_grid = DOMAIN_COLOUR_ATTRIBUTE
            if max(shader.absorption_colour) > 0.0:
                notes.append("Absorption Color with the colour grids: Cycles tints the "
                             "extinction per voxel; drawn with the extinction of white smoke")
        elif domain is not None and colour == DOMAIN_COLOUR_ATTRIBUTE:
            notes.append("Color Attribute 'color': the cache has no colour grids (the flow "
                         "has no smoke colour); drawn without")
        else:
            notes.append(f"Color Attribute {colour!r}: only a fluid domain's 'color' (its "
                         "colour grids) is drawn")

    # Emission Strength: Cycles emits it evenly through a domain's box, which final renders
    # draw as a medium of its own (blender.media_meshes.domain_glows).
    if shader.emits and domain is None:
        notes.append("Emission Strength: Cycles emits it evenly through the volume's bounds; "
                     "not drawn for a Volume object")
    # A domain's attributes are derived from its cache, and so are those of Quick Fire's
    # material when a cache comes without one; a Volume's own material names its grids.
    derived = domain is not None or not from_material
    summary = _fire(owner, shader, scalar, domain, derived, notes, range_of, burns)

    piv.material_notes = "\n".join(dict.fromkeys(notes))
    parts = [f"look from {source}", f"Density {look.extinction:.3g}"]
    if look.albedo is not None:
        parts.append("albedo " + ", ".join(f"{a:.2g}" for a in look.albedo))
    if piv.colour_grid:
        parts.append("colour grids")
    if summary:
        parts.append(summary)
    if notes:
        parts.append(f"{len(notes)} input(s) not followed (see the panel)")
    return "; ".join(parts)


def _fire(owner, shader, scalar, domain, derived, notes, range_of, burns):
    """The blackbody fire: its temperature attribute's grid becomes the Emission Field with
    Blackbody Intensity as its strength and a ramp of Temperature and Blackbody Tint. The
    material says whether a fire glows; for a fluid domain's flame, ``burns`` says whether
    there is a fire at all (a domain whose flows make none has an empty flame grid, and
    Cycles' temperature derived from it is 0 everywhere: no glow)."""
    piv = owner.piv
    attribute = shader.temperature_attribute
    if not shader.blackbody:
        with quiet():
            piv.emission_grid = ""
        return ""
    flame = True
    if derived and attribute == DOMAIN_TEMPERATURE_ATTRIBUTE:
        grid = "flame"             # Blender makes a domain's temperature from its flame
        if domain is not None and not burns:
            with quiet():
                piv.emission_grid = ""
            return "no glow: the simulation makes no fire"
    elif attribute in scalar:
        grid, flame = attribute, False
    else:
        notes.append(f"Temperature Attribute {attribute!r} names no grid of the cache: "
                     "Cycles' constant temperature glows evenly; not drawn")
        with quiet():
            piv.emission_grid = ""
        return ""
    if grid not in scalar:
        with quiet():
            piv.emission_grid = ""
        return ""
    ignition, max_temp = FLAME_IGNITION, FLAME_MAX_TEMP
    if domain is not None:
        ignition, max_temp = float(domain.flame_ignition), float(domain.flame_max_temp)
    try:
        lo, hi = range_of(grid)
    except VolumeReadError as error:
        notes.append(f"the fire's {grid!r} grid cannot be read over the frames ({error}); "
                     "drawn without its glow")
        with quiet():
            piv.emission_grid = ""
        return ""
    with quiet():
        piv.emission_grid = grid
    piv.emission_value_min, piv.emission_value_max = lo, hi
    piv.emission_strength = shader.blackbody_intensity
    stops = default_emission_stops(lo, hi, ignition, max_temp,
                                   kelvin_per_unit=shader.temperature,
                                   tint=shader.blackbody_tint, flame=flame)
    set_ramp_stops(ensure_emission_ramp_node(owner).color_ramp, *stops)
    return (f"{grid!r} glows (Blackbody Intensity {shader.blackbody_intensity:g}"
            + (f", Temperature {shader.temperature:g} K" if shader.temperature != 1000.0 else "")
            + ")")

# SPDX-License-Identifier: GPL-3.0-or-later
"""The material is the artist's intent (issue 20 items 4, 6, 7; issue 19 item 7), with Cycles
as the oracle: each scene is rendered by Cycles from the artist's own data (the fluid domain
with its cache and its material, a mesh with a volume material) and by PIV_RENDER, and the
two are held to the simulation bounds of tools/cycles_oracle.assert_like (coverage overlap
≥ 0.9, alpha centroid within 0.5 px at 64², total opacity within 10 %) and a relative RMSE
stated per test. Cycles renders at 64 samples: its own noise is part of every relative RMSE
(measured between two Cycles seeds of the same scene in ``test_cycles_noise_floor``).

Data: real Mantaflow caches baked with tools/bake_mantaflow.py --save (tests/data/README.md),
copied to a temporary folder before Blender opens them. Image pairs (PIV_RENDER left, Cycles
right) go to out/material_*.png.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest
import bpy

import cycles_oracle as co
import render_helpers as rh

pytestmark = [pytest.mark.gpu, pytest.mark.slow]

DATA = Path(__file__).parents[1] / "data" / "i20_material"
SIZE = 64
SAMPLES = 64


def _open(kind, tmp_path):
    """The artist's file: tests/data/i20_material/<kind>/scene.blend (a Quick Smoke domain
    with its material and cache), opened from a copy; the flow's emitter hidden from renders
    (it is a solid cube Cycles would draw), the factory light replaced by a sun, a dim
    world, the camera on the plume. Returns the domain."""
    shutil.copytree(DATA / kind, tmp_path / kind)
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / kind / "scene.blend"))
    scene = bpy.context.scene
    scene.objects["Cube"].hide_render = True
    for obj in [o for o in scene.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(obj)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 5.0
    scene.collection.objects.link(sun)
    sun.rotation_euler = (0.6, 0.2, 0.3)
    rh.set_world_colour(scene, (0.03, 0.03, 0.04))
    scene.frame_set(8)
    # the frame-8 plume: a lump of smoke, a taller fire
    height, scale = (0.35, 1.8) if kind == "smoke_colour" else (0.6, 2.6)
    rh.place_camera((0.0, -6.0, height), target=(0.0, 0.0, height), ortho_scale=scale)
    domain = scene.objects["Smoke Domain"]
    bpy.context.view_layer.objects.active = domain
    return domain


def _principled(domain):
    return domain.material_slots[0].material.node_tree.nodes["Principled Volume"]


def _beside_cycles(name, **bounds):
    """Both renders of the current scene, their figures (printed), the pair in out/."""
    scene = bpy.context.scene
    piv = co.render_piv(scene, SIZE)
    cycles = co.render_cycles(scene, SIZE, samples=SAMPLES)
    figures = co.compare(piv, cycles)
    print(f"{name}: {figures}")
    zoom = np.ones((4, 4, 1))
    co.side_by_side_png(np.kron(piv, zoom), np.kron(cycles, zoom),
                        rh.output_path(f"material_{name}.png"))
    co.assert_like(figures, what=name, **bounds)
    return piv, cycles, figures


def test_cycles_noise_floor(addon, tmp_path):
    """What 64 samples leave: two Cycles seeds of the lit smoke differ by a relative RMSE
    of 0.044 (bound 0.06); the bounds below are this noise plus the model's own error."""
    _open("smoke_colour", tmp_path)
    scene = bpy.context.scene
    a = co.render_cycles(scene, SIZE, samples=SAMPLES, seed=0)
    b = co.render_cycles(scene, SIZE, samples=SAMPLES, seed=1)
    figures = co.compare(a, b)
    print(f"Cycles seed 0 vs 1: {figures}")
    assert figures["relative_rmse"] < 0.06


def test_coloured_smoke_renders_its_colour_grids_as_cycles(addon, tmp_path):
    """A flow with a smoke colour (0.9, 0.2, 0.1) writes colour grids; the artist sets the
    domain's Color Attribute to 'color'. Use Pre-Integrated Display reads the material: the
    colour grids become the smoke's per-voxel colour (Cycles' reading: RGB premultiplied by
    density, divided after interpolation). Beside Cycles: the simulation bounds and relative
    RMSE ≤ 0.10 (measured 0.075, of which Cycles' noise ≈ 0.044); the smoke is red, as
    Cycles' is (red over green ≥ 3 in both), where the grey default would be 1."""
    domain = _open("smoke_colour", tmp_path)
    _principled(domain).inputs["Color Attribute"].default_value = "color"
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    piv = domain.data.piv
    assert piv.colour_grid == "color" and piv.material_notes == ""
    assert not piv.emission_grid          # Quick Smoke's material has no blackbody: no fire
    ours, cycles, _figures = _beside_cycles("colour_smoke", relative_rmse=0.10)
    for image in (ours, cycles):
        assert image[..., 0].sum() > 3.0 * image[..., 1].sum()
    # the GPU's per-segment colour against the CPU reference's per-sample one (colour grids
    # in core.reference_media): RMSE ≤ 2e-3 (measured 1.2e-3)
    from preintegrated_volumes.core import metrics
    from preintegrated_volumes.renderer.engine import LastRender
    reference = rh.reference(domain, LastRender.camera)
    error = metrics.rmse(ours, reference)
    print(f"colour smoke against the CPU reference: RMSE {error:.2e}")
    assert error < 2e-3


def test_changed_density_colour_and_blackbody_follow_the_material(addon, tmp_path):
    """The artist's fire: Density 10 (thicker smoke), Color (0.3, 0.5, 0.8) (a blue-grey
    scattering albedo), Blackbody Intensity 2.5 and Tint (1, 0.8, 0.6). The look follows
    each: extinction 10 × the density range, albedo the Color, the flame's emission strength
    2.5 with the tinted ramp. Beside Cycles: the simulation bounds and relative RMSE ≤ 0.08
    (measured 0.050, 0.054 before the domain kept a voxel of background). Re-reading after
    another edit (Density 3) follows it too (0.036)."""
    domain = _open("fire", tmp_path)
    node = _principled(domain)
    node.inputs["Density"].default_value = 10.0
    node.inputs["Color"].default_value = (0.3, 0.5, 0.8, 1.0)
    node.inputs["Blackbody Intensity"].default_value = 2.5
    node.inputs["Blackbody Tint"].default_value = (1.0, 0.8, 0.6, 1.0)
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    piv = domain.data.piv
    assert piv.extinction == pytest.approx(10.0 * (piv.value_max - piv.value_min))
    assert tuple(piv.albedo) == pytest.approx((0.3, 0.5, 0.8))
    assert piv.emission_grid == "flame" and piv.emission_strength == pytest.approx(2.5)
    _beside_cycles("changed_fire", relative_rmse=0.08)
    node.inputs["Density"].default_value = 3.0
    assert bpy.ops.piv.material_read() == {"FINISHED"}
    assert piv.extinction == pytest.approx(3.0 * (piv.value_max - piv.value_min))
    _beside_cycles("changed_fire_reread", relative_rmse=0.08)


def test_what_the_material_cannot_follow_is_named(addon, tmp_path):
    """A texture plugged into Density and a coloured Absorption Color: each is named in
    ``piv.material_notes`` (the panel lists them); the rest is still read (Emission
    Strength on a domain is followed: ``test_emission_strength_glows_through_the_domain``)."""
    domain = _open("smoke_colour", tmp_path)
    material = domain.material_slots[0].material
    node = _principled(domain)
    noise = material.node_tree.nodes.new("ShaderNodeTexNoise")
    material.node_tree.links.new(noise.outputs["Fac"], node.inputs["Density"])
    node.inputs["Absorption Color"].default_value = (1.0, 0.2, 0.2, 1.0)
    node.inputs["Emission Strength"].default_value = 2.0
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    notes = domain.data.piv.material_notes.splitlines()
    assert any("Density is driven by 'Noise Texture'" in n for n in notes), notes
    assert any("per channel" in n for n in notes), notes
    assert not any("Emission Strength" in n for n in notes), notes
    assert domain.data.piv.extinction == pytest.approx(
        5.0 * (1.0 / 3.0) * (0.5 + 2 * (0.5 + 0.5 * (1.0 - np.sqrt(0.2))))
        * domain.data.piv.value_max, rel=1e-5)


def test_emission_strength_glows_through_the_domain(addon, tmp_path):
    """Emission Strength 0.6 × Emission Color (0.2, 1, 0.3) on the smoke's material: Cycles
    emits it evenly through the box of the frame's grid (the active voxels' box and half a
    voxel beyond; not only where the smoke is, nor the whole domain), absorbed by the smoke
    in front. Final renders draw that glow as a pure-emitter medium over that box,
    interleaved with the smoke. Beside Cycles: the simulation bounds and relative RMSE
    ≤ 0.06 (measured 0.026; over the whole domain's box it was 0.28, over the grid's box
    without the half voxel 0.081, over the smoke's box with its voxel of background
    0.296)."""
    domain = _open("smoke_colour", tmp_path)
    node = _principled(domain)
    node.inputs["Emission Strength"].default_value = 0.6
    node.inputs["Emission Color"].default_value = (0.2, 1.0, 0.3, 1.0)
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    assert domain.data.piv.material_notes == ""
    rh.place_camera((0.0, -8.0, 0.3), target=(0.0, 0.0, 0.3), ortho_scale=2.8)
    ours, _cycles, _figures = _beside_cycles("emission_strength", relative_rmse=0.06)
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    assert FrameStats.volumes == 2 and not FrameStats.whole_object
    assert ours[..., 1].max() > 1.0     # the glow through the box's depth (2.6 units × 0.6)


def _align_with_domain(obj, domain, path):
    """Place an imported frame of the domain's cache where the domain draws it (Blender
    imports a fluid VDB on its own index transform, at the origin: an artist moves it)."""
    from mathutils import Matrix
    from preintegrated_volumes.blender import vdb
    from preintegrated_volumes.blender.fluid_cache import fluid_frame
    grid = vdb.read_grid(path, "density")
    own = vdb.index_to_object(grid, path)
    cells = fluid_frame(domain, int(Path(path).stem[-4:])).index_matrix(path, "density")
    world = np.array(domain.matrix_world, dtype=np.float64) @ cells @ np.linalg.inv(own)
    obj.matrix_world = Matrix(world.tolist())
    bpy.context.view_layer.update()


def test_imported_fire_frame_gets_the_domains_look(addon, tmp_path):
    """File > Import of a fire cache's frame gets what Use Pre-Integrated Display gives the
    domain: the same grid, range, extinction, scattering, emission field and ramp (one look
    function). Placed on the domain, it renders like the domain (RMSE ≤ 0.03 between the
    two extension renders, measured 0.024: the domain's grids keep a voxel of background
    whose fade past the outer voxels Cycles draws too, the imported Volume its active box,
    design.md §3) and like Cycles' domain (the simulation bounds, relative RMSE ≤ 0.07,
    measured 0.038; opacity 0.937 of Cycles': its fringe past the outer voxel centres,
    design.md §8), as the domain does (relative RMSE ≤ 0.05, measured 0.033, opacity
    0.945); before, it was grey smoke with no glow."""
    domain = _open("fire", tmp_path)
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    frame = tmp_path / "fire" / "cache" / "data" / "fluid_data_0008.vdb"
    assert bpy.ops.piv.import_volume(filepath=str(frame)) == {"FINISHED"}
    imported = bpy.context.view_layer.objects.active
    ours, theirs = domain.data.piv, imported.data.piv
    for name in ("grid_name", "value_min", "value_max", "extinction", "scattering",
                 "albedo_source", "anisotropy", "world_ambient", "emission_grid",
                 "emission_value_min", "emission_value_max", "emission_strength",
                 "colour_grid"):
        value = getattr(theirs, name)
        expected = getattr(ours, name)
        assert value == pytest.approx(expected) if isinstance(value, float) else value == expected, name
    assert tuple(theirs.albedo) == pytest.approx(tuple(ours.albedo))
    from preintegrated_volumes.blender.ramp import emission_ramp
    assert [tuple(e.color) for e in emission_ramp(imported.data).elements] == pytest.approx(
        [tuple(e.color) for e in emission_ramp(domain.data).elements])
    _align_with_domain(imported, domain, str(frame))
    scene = bpy.context.scene
    ours.enabled = False
    as_import = co.render_piv(scene, SIZE)
    ours.enabled, theirs.enabled = True, False
    as_domain = co.render_piv(scene, SIZE)
    from preintegrated_volumes.core import metrics
    # the one difference: the domain's grids keep a voxel of background (its fringe fades
    # past the outer voxels, as Cycles draws it), the imported Volume its active box
    assert metrics.rmse(as_import, as_domain) < 0.03
    cycles = co.render_cycles(scene, SIZE, samples=SAMPLES)
    domain_figures = co.compare(as_domain, cycles)
    print(f"domain_fire: {domain_figures}")
    co.assert_like(domain_figures, what="domain_fire", relative_rmse=0.05)
    ours.enabled, theirs.enabled = False, True
    _beside_cycles("imported_fire", relative_rmse=0.07)


def _fog_box(location, size, density, colour=(0.8, 0.8, 0.9)):
    """A cube mesh whose only material is a Principled Volume of constant inputs."""
    bpy.ops.mesh.primitive_cube_add(size=size, location=location)
    fog = bpy.context.active_object
    fog.name = "Fog Box"
    material = bpy.data.materials.new("Fog")
    tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    node = tree.nodes.new("ShaderNodeVolumePrincipled")
    node.inputs["Density"].default_value = density
    node.inputs["Color"].default_value = (*colour, 1.0)
    tree.links.new(node.outputs["Volume"], output.inputs["Volume"])
    fog.data.materials.append(material)
    return fog, node


def test_a_fog_box_beside_a_domain_is_the_medium_cycles_renders(addon, tmp_path):
    """A fog box (Principled Volume, Density 1.5) overlapping the smoke, lit by the sun:
    PIV_RENDER draws it as the medium it is, interleaved with the domain (one depth order,
    optical depths added) and lit and shadowed like it. Beside Cycles: the simulation
    bounds and relative RMSE ≤ 0.07 (measured 0.037); the same box alone ≤ 0.08 (0.051).
    Before, a mesh with a volume material was not drawn at all."""
    domain = _open("smoke_colour", tmp_path)
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    fog, _node = _fog_box((0.35, 0.0, 0.45), 0.7, 1.5)
    bpy.context.view_layer.update()
    _ours, _cycles, _figures = _beside_cycles("fog_box_and_domain", relative_rmse=0.07)
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    assert FrameStats.volumes == 2 and not FrameStats.whole_object
    domain.data.piv.enabled = False
    domain.hide_render = True
    _beside_cycles("fog_box_alone", relative_rmse=0.08)


def test_a_fog_shape_and_a_textured_fog_are_reported(addon, tmp_path):
    """A scaled sphere with a volume material is drawn from its occupancy, beside Cycles
    (which fills the closed mesh) within the simulation bounds and relative RMSE ≤ 0.06
    (measured 0.026; before: not drawn, opacity 0); a Density driven by a texture is drawn
    with the socket's value and named in the render's warnings."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 4.0
    scene.collection.objects.link(sun)
    sun.rotation_euler = (0.6, 0.2, 0.3)
    rh.set_world_colour(scene, (0.03, 0.03, 0.04))
    rh.place_camera((0.5, -5.0, 1.0), target=(0.0, 0.0, 0.0), ortho_scale=2.4)
    _fog_box((0.0, 0.0, 0.0), 1.0, 2.0, (0.8, 0.6, 0.3))
    fog = bpy.context.active_object
    material = fog.data.materials[0]
    fog.data.materials.clear()
    bpy.data.objects.remove(fog)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, segments=32, ring_count=16)
    sphere = bpy.context.active_object
    sphere.scale = (1.2, 0.8, 1.0)
    sphere.data.materials.append(material)
    _beside_cycles("fog_sphere", relative_rmse=0.06)
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    assert any("occupancy" in w for w in FrameStats.warnings), FrameStats.warnings
    node = material.node_tree.nodes["Principled Volume"]
    noise = material.node_tree.nodes.new("ShaderNodeTexNoise")
    material.node_tree.links.new(noise.outputs["Fac"], node.inputs["Density"])
    co.render_piv(scene, 16)
    assert any("Density is driven by 'Noise Texture'" in w for w in FrameStats.warnings), \
        FrameStats.warnings


def test_create_matching_material_keeps_the_domains_own_material(addon, tmp_path):
    """Issue 19 item 7: Create Matching Material on a fluid domain used to put its material
    into slot 0, so 'Smoke Domain Material' (the artist's Cycles look) had no user and was
    gone after saving. It is added beside it instead, and says so; the domain's faces keep
    the artist's material (what Cycles renders); saving and reopening keeps both; running it
    again replaces only the extension's own material. The same holds for a Volume object
    with a material of its own."""
    domain = _open("fire", tmp_path)
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    own = domain.material_slots[0].material.name
    assert bpy.ops.piv.material_create() == {"FINISHED"}
    names = [slot.material.name for slot in domain.material_slots]
    assert names[0] == own and len(names) == 2 and names[1].startswith("PIV ")
    assert {p.material_index for p in domain.data.polygons} == {0}
    assert domain.data.piv.ramp_material.name == names[1]
    assert bpy.ops.piv.material_create() == {"FINISHED"}        # again: no third slot
    assert [slot.material.name for slot in domain.material_slots][0] == own
    assert len(domain.material_slots) == 2
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    domain = bpy.data.objects["Smoke Domain"]
    assert [slot.material.name for slot in domain.material_slots][0] == own
    assert own in bpy.data.materials and bpy.data.materials[own].users >= 1
    from preintegrated_volumes import api
    obj = api.add_volume(np.full((4, 4, 4), 0.5, np.float32), name="Mine")
    mine = bpy.data.materials.new("My Look")
    obj.data.materials.append(mine)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.piv.material_create() == {"FINISHED"}
    assert obj.data.materials[0] == mine and len(obj.data.materials) == 2


def test_the_look_and_the_fog_travel_with_the_file_to_a_farm(addon, tmp_path, built_extension):
    """The artist's coloured smoke (Color Attribute 'color', read into the look) and a fog
    box beside it, saved; the project copied to a farm where a fresh process with the
    installed extension and a fresh user folder renders frame 8 to a float EXR: the artist's
    own render, to 1e-4 (the look, the colour grids and the fog are in the file)."""
    from extension_tools import run_blender_python
    from test_farm import _fresh_user, _png, _render_script
    domain = _open("smoke_colour", tmp_path)
    _principled(domain).inputs["Color Attribute"].default_value = "color"
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    _fog_box((0.35, 0.0, 0.45), 0.7, 1.5)
    scene = bpy.context.scene
    rh.png_output(scene, 48, "//frames/frame_####")
    settings = scene.render.image_settings
    settings.file_format, settings.color_depth = "OPEN_EXR", "32"
    scene.frame_start = scene.frame_end = 8
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "smoke_colour" / "scene.blend"))
    ours = co.render_piv(scene, 48)
    assert ours[..., 0].sum() > 1.2 * ours[..., 1].sum() and ours[..., 3].max() > 0.5
    farm = tmp_path / "farm" / "shot"
    shutil.copytree(tmp_path / "smoke_colour", farm)
    shutil.rmtree(tmp_path / "smoke_colour")
    script = _render_script(farm / "scene.blend", (8, 8)).replace(
        'table = bpy.data.images["PIV Table fluid_data"]\n', "").replace(
        'print("TABLE", float(np.array(table.pixels[:]).sum()))\n', "")
    # A process that evaluated a fluid domain crashes at interpreter exit in this bpy
    # wheel (its broken Mantaflow bindings' teardown, after the frame is written): leave
    # without the teardown once the render is done.
    script += "import os; os._exit(0)\n"
    run_blender_python(script, _fresh_user(tmp_path, "worker", built_extension))
    theirs = _png(farm / "frames" / "frame_0008.exr")
    np.testing.assert_allclose(theirs, ours, atol=1e-4)

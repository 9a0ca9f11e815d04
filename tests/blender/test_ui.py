# SPDX-License-Identifier: GPL-3.0-or-later
"""N-panel and volume operators: the panel draws for every mode (property names checked
against RNA), the operators change what they say and nothing else, bake/export match the
core tables, and a saved .blend renders identically after reopening."""

import threading

import numpy as np
import pytest
import bpy

import render_helpers as rh


class RecordingLayout:
    """Stands in for UILayout (background mode has none): every prop/operator/template call
    is checked against RNA so a typo fails the test instead of printing to the console."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.use_property_decorate = False
        self.active = self.enabled = True

    def _check_prop(self, data, name):
        assert name in data.bl_rna.properties, f"{data.bl_rna.identifier} has no {name!r}"

    def prop(self, data, name, **_kwargs):
        self._check_prop(data, name)
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **_kwargs):
        self._check_prop(data, name)
        self._check_prop(search_data, search_name)
        self.log.append(("prop_search", name))

    def operator(self, idname, **_kwargs):
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        assert getattr(getattr(bpy.ops, module), name).get_rna_type() is not None
        self.log.append(("operator", idname))
        return type("OperatorProperties", (), {})()

    def menu(self, menu_id, **_kwargs):
        assert hasattr(bpy.types, menu_id), menu_id
        self.log.append(("menu", menu_id))

    def operator_menu_enum(self, idname, prop, **_kwargs):
        category, name = idname.split(".")
        operator = getattr(getattr(bpy.ops, category), name)
        assert prop in operator.get_rna_type().properties, (idname, prop)
        self.log.append(("operator", idname))

    def template_list(self, list_type, _id, data, name, active_data, active_name, **_kwargs):
        assert hasattr(bpy.types, list_type), list_type
        self._check_prop(data, name)
        self._check_prop(active_data, active_name)
        self.log.append(("template_list", name))

    def template_color_ramp(self, data, name, **_kwargs):
        self._check_prop(data, name)
        self.log.append(("template_color_ramp", name))

    def label(self, **_kwargs):
        self.log.append(("label", _kwargs.get("text", "")))

    def separator(self, **_kwargs):
        pass

    def row(self, **_kwargs):
        return RecordingLayout(self.log)

    column = box = row


def draw_all_panels(context):
    from preintegrated_volumes.ui import panel
    log = []
    for cls in panel.classes:
        if not issubclass(cls, bpy.types.Panel) or not cls.poll(context):
            continue
        fake = type("PanelSelf", (), {"layout": RecordingLayout(log)})()
        if hasattr(cls, "draw_header"):
            cls.draw_header(fake, context)
        cls.draw(fake, context)
    return log


def _volume(**settings):
    obj = rh.add_volume(np.linspace(0, 1, 512, dtype=np.float32).reshape(8, 8, 8),
                        voxel_size=0.25, ramp=rh.linear_ramp(), extinction=1.0, **settings)
    bpy.context.view_layer.objects.active = obj
    return obj


@pytest.mark.parametrize("mode", ("DVR", "ISOSURFACES", "MIXED"))
@pytest.mark.parametrize("light_source", ("HEADLIGHT", "OBJECT"))
def test_panel_draws_for_every_mode(addon, mode, light_source):
    obj = _volume(mode=mode, light_source=light_source)
    bpy.ops.piv.isosurface_add()
    log = draw_all_panels(bpy.context)
    drawn = {name for kind, name in log}
    assert {"color_ramp", "isosurfaces", "technique", "classification", "sampling_rate",
            "shininess", "piv.table_bake", "piv.table_export"} <= drawn
    assert ("light_object" in drawn) == (light_source == "OBJECT")
    assert obj.data.piv.mode == ("MIXED" if mode == "DVR" else mode)


def test_panel_without_a_volume_says_what_to_do(addon):
    log = draw_all_panels(bpy.context)
    assert ("label", "Select a volume object or a smoke/fire domain") in log


def test_every_property_has_a_tooltip(addon):
    from preintegrated_volumes import properties
    for cls in properties.classes:
        for prop in cls.bl_rna.properties:
            if prop.identifier in ("rna_type", "name", "bl_idname"):
                continue
            assert prop.description, f"{cls.__name__}.{prop.identifier} has no tooltip"


def test_isosurface_list_operators(addon):
    obj = _volume()
    piv = obj.data.piv
    for value in (0.2, 0.5, 0.8):
        bpy.ops.piv.isosurface_add()
        piv.isosurfaces[-1].value = value
    assert piv.active_isosurface == 2 and piv.mode == "MIXED"
    bpy.ops.piv.isosurface_move(direction="UP")
    assert [round(i.value, 3) for i in piv.isosurfaces] == [0.2, 0.8, 0.5]
    assert piv.active_isosurface == 1
    assert bpy.ops.piv.isosurface_move(direction="UP") == {"FINISHED"}
    assert bpy.ops.piv.isosurface_move(direction="UP") == {"CANCELLED"}  # already at top
    bpy.ops.piv.isosurface_remove()
    assert [round(i.value, 3) for i in piv.isosurfaces] == [0.2, 0.5]


def test_table_bake_stores_the_core_table_in_a_packed_float_image(addon):
    from preintegrated_volumes.core.preintegration import build_table
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    obj = _volume(table_size="64")
    bpy.ops.piv.isosurface_add()
    assert bpy.ops.piv.table_bake() == {"FINISHED"}
    image = bpy.data.images["PIV Table " + obj.data.name]
    assert image.is_float and image.packed_file is not None and tuple(image.size) == (64, 64)
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(64, 64, 4)
    # layer 0 of the drawn stack: the split ray caster's half of a 0.25 voxel
    expected = build_table(volume_transfer_function(obj.data), segment_length=0.125, size=64)
    np.testing.assert_array_equal(pixels, expected)   # row = front index, column = back
    assert "PIV Iso Table " + obj.data.name in bpy.data.images
    assert obj.data.piv.last_bake_ms > 0


def test_table_export_writes_exr_with_metadata(addon, tmp_path):
    from preintegrated_volumes.core.exr import read_table_exr
    from preintegrated_volumes.core.preintegration import build_table
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    obj = _volume(table_size="64")
    bpy.ops.piv.isosurface_add()
    path = tmp_path / "lut.exr"
    assert bpy.ops.piv.table_export(filepath=str(path)) == {"FINISHED"}
    table, meta = read_table_exr(str(path))
    tf = volume_transfer_function(obj.data)
    # layer 0 of the drawn stack (the split ray caster's half of a 0.25 voxel), its length in
    # the metadata
    np.testing.assert_array_equal(table, build_table(tf, segment_length=0.125, size=64))
    assert meta["tf_digest"] == tf.digest() and meta["size"] == 64
    assert meta["segment_length"] == pytest.approx(0.125) and meta["method"] == "exact"
    obj.data.piv.split_segments = False              # whole segments without the split
    assert bpy.ops.piv.table_export(filepath=str(path)) == {"FINISHED"}
    assert read_table_exr(str(path))[1]["segment_length"] == pytest.approx(0.25)
    assert (tmp_path / "lut_iso.exr").exists()
    bad = tmp_path / "missing_dir" / "lut.exr"
    with pytest.raises(RuntimeError, match="failed"):
        bpy.ops.piv.table_export(filepath=str(bad))


def test_material_shares_the_ramp_with_the_viewport(addon):
    obj = _volume()
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    before, _ = rh.render(16, 16)
    assert bpy.ops.piv.material_create() == {"FINISHED"}
    piv = obj.data.piv
    material = obj.data.materials[0]
    assert piv.ramp_source == "MATERIAL" and piv.ramp_material == material
    links = {(l.from_node.type, l.to_node.type) for l in material.node_tree.links}
    assert ("VALTORGB", "EMISSION") in links and ("ADD_SHADER", "OUTPUT_MATERIAL") in links
    same, _ = rh.render(16, 16)
    np.testing.assert_array_equal(same, before)     # the copied ramp is the same function
    ramp = material.node_tree.nodes["PIV Ramp"].color_ramp
    for element in ramp.elements:
        element.color = (0.0, 1.0, 0.0, 1.0)          # edit the material's ramp...
    after, _ = rh.render(16, 16)
    assert after[8, 8, 1] > 0.3 and after[8, 8, 0] == 0.0   # ...and the viewport follows


def test_enable_existing_volume_reads_grid_and_range(addon):
    from preintegrated_volumes import api
    path = api.write_vdb(np.linspace(2.0, 10.0, 64, dtype=np.float32).reshape(4, 4, 4),
                         str(rh.output_path("enable_test.vdb")), grid_name="heat")
    volume = bpy.data.volumes.new("Sim")
    volume.filepath = path
    obj = bpy.data.objects.new("Sim", volume)
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    assert not volume.piv.enabled                     # other volumes are left alone...
    assert rh.render(8, 8)[0].max() == 0.0
    assert bpy.ops.piv.volume_enable() == {"FINISHED"}
    assert rh.render(8, 8)[0][..., 3].max() > 0.0     # ...until they opt in
    piv = volume.piv
    assert piv.grid_name == "heat" and piv.ramp_tree is not None
    assert piv.emission_grid == ""          # not a fire: no emission field
    assert (piv.value_min, piv.value_max) == pytest.approx((2.0, 10.0))
    volume.filepath = "/nonexistent/file.vdb"
    with pytest.raises(RuntimeError, match="no volume data found"):
        bpy.ops.piv.volume_enable()


def test_save_and_reopen_renders_identically(addon, tmp_path):
    obj = _volume(technique="OBJECT_SLABS", mode="MIXED", shading=True, sampling_rate=2.0)
    bpy.ops.piv.isosurface_add()
    obj.data.piv.isosurfaces[0].colour = (0.1, 0.9, 0.3)
    obj.rotation_euler = (0.2, 0.4, 0.0)
    rh.place_camera((2, -3, 2), lens=40)
    before, _ = rh.render(24, 24)
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.unregister()
    addon.register()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    reopened = bpy.data.objects["TestVolume"].data.piv
    assert reopened.mode == "MIXED" and reopened.isosurfaces[0].colour[1] == pytest.approx(0.9)
    after, _ = rh.render(24, 24)
    np.testing.assert_array_equal(after, before)


def test_editing_the_ramp_rebakes_the_baked_images(addon):
    """Once a table Image exists, ramp edits update it without blocking the edit: when the
    edit has settled and the baker has the stack, the Image holds its layer 0 exactly."""
    from preintegrated_volumes.blender import tables
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    from preintegrated_volumes.core.preintegration import build_table
    from preintegrated_volumes.core.table_cache import baker
    obj = _volume(table_size="64")
    bpy.ops.piv.table_bake()
    image = bpy.data.images["PIV Table " + obj.data.name]
    before = np.array(image.pixels[:], dtype=np.float32)
    ramp = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
    ramp.elements[1].color = (0.0, 0.3, 1.0, 0.7)
    bpy.context.view_layer.update()                   # the depsgraph handler sees the edit
    np.testing.assert_array_equal(np.array(image.pixels[:], dtype=np.float32), before)
    assert bpy.app.timers.is_registered(tables._update_settled)
    assert tables._update_settled() == tables.IMAGE_POLL_SECONDS   # asks the baker, waits
    assert baker.wait_idle(30.0)
    assert tables._update_settled() is None                        # stored, done
    tf = volume_transfer_function(obj.data)
    first, _last = tables.table_range(obj, tables._object_data(obj))
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(64, 64, 4)
    np.testing.assert_array_equal(pixels, build_table(tf, segment_length=first, size=64))
    tables.cancel_pending()


def test_register_unregister_twice_with_volumes_leaves_nothing_behind(addon):
    _volume()
    bpy.ops.piv.isosurface_add()
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    rh.render(16, 16)
    handlers = {name: len(getattr(bpy.app.handlers, name)) for name in
                ("depsgraph_update_post", "load_post", "frame_change_post")}
    for _ in range(2):
        addon.unregister()
        assert not hasattr(bpy.types.Volume, "piv")
        assert bpy.app.handlers.depsgraph_update_post.count(
            addon.renderer.viewport.on_depsgraph_update) == 0
        from preintegrated_volumes.blender import tables
        from preintegrated_volumes.renderer import resources
        from preintegrated_volumes.core.table_cache import baker
        assert not bpy.app.timers.is_registered(tables._update_settled)
        assert not bpy.app.timers.is_registered(addon.renderer.viewport._poll_baker)
        from preintegrated_volumes.blender import ramp
        assert len(resources.cache) == 0 and len(baker.cache) == 0 and not ramp._tf_cache
        assert not any(t.name == "PIV table baker" for t in threading.enumerate())
        addon.register()
    now = {name: len(getattr(bpy.app.handlers, name)) for name in handlers}
    assert now == handlers
    assert bpy.data.objects["TestVolume"].data.piv.isosurfaces[0].value == 0.5  # data kept
    rh.render(16, 16)


def test_undo_of_bake_and_isosurface_edits(addon):
    """Blender's undo stack in background mode: operators called with undo=True push their
    step as they do from the UI (a plain Python call does not)."""
    obj = _volume(table_size="64")
    bpy.ops.ed.undo_push(message="volume")
    bpy.data.meshes.new("marker")                  # tells the two steps apart
    bpy.ops.ed.undo_push(message="marker")
    assert bpy.ops.piv.table_bake("EXEC_DEFAULT", True) == {"FINISHED"}
    assert "PIV Table TestVolume" in bpy.data.images
    bpy.ops.ed.undo()
    assert "PIV Table TestVolume" not in bpy.data.images and "marker" in bpy.data.meshes
    assert bpy.ops.piv.isosurface_add("EXEC_DEFAULT", True) == {"FINISHED"}
    assert len(bpy.data.objects["TestVolume"].data.piv.isosurfaces) == 1
    bpy.ops.ed.undo()
    assert len(bpy.data.objects["TestVolume"].data.piv.isosurfaces) == 0


def test_auto_table_size_follows_the_ramp_by_measured_error(addon):
    """Auto: the smallest size whose measured lookup error is within the bound (the next
    smaller one is not); a ramp with a narrow feature gets a larger table; a set size is
    kept. The panel says what was chosen."""
    from preintegrated_volumes.core import table_plan
    from preintegrated_volumes.renderer import resources
    from preintegrated_volumes.ui.panel import table_summary
    from preintegrated_volumes import api
    obj = _volume()
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    rh.render(8, 8)
    textures = resources.cache.textures_for(obj.data.name_full)
    choice = textures.table_choice
    assert obj.data.piv.table_size == "AUTO" and textures.table_size == choice.size
    assert choice.size_error <= table_plan.TABLE_ERROR_BOUND
    assert table_summary(obj.data).startswith(f"{choice.size}², {choice.count} layer")
    smooth = choice.size
    api.set_ramp(obj, [0.0, 0.5, 0.51, 1.0], [(1, 1, 1, 0), (1, 1, 1, 1), (1, 1, 1, 0),
                                             (1, 1, 1, 0)])
    rh.render(8, 8)
    choice = textures.table_choice
    assert choice.size > smooth and choice.size_error <= table_plan.TABLE_ERROR_BOUND
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    tf = volume_transfer_function(obj.data)
    sf, sb = table_plan.sample_segments(tf)
    smaller = table_plan.bilinear_errors(tf, choice.first, [choice.size // 2], sf, sb)[0]
    assert smaller > table_plan.TABLE_ERROR_BOUND
    obj.data.piv.table_size = "64"
    rh.render(8, 8)
    assert textures.table_size == 64



def test_panel_draws_the_emission_field(addon):
    """The Transfer Function panel's Emission Field box: the grid alone while it is off;
    range, strength and its own (default blackbody) ColorRamp once a grid is named."""
    obj = _volume()
    piv = obj.data.piv
    drawn = {name for kind, name in draw_all_panels(bpy.context)}
    assert "emission_grid" in drawn and "emission_strength" not in drawn
    assert piv.emission_ramp_tree is None
    piv.emission_grid = "flame"
    assert piv.emission_ramp_tree is not None      # created by the grid's update
    log = draw_all_panels(bpy.context)
    drawn = {name for kind, name in log}
    assert {"emission_value_min", "emission_value_max", "emission_strength"} <= drawn
    assert sum(1 for kind, name in log if name == "color_ramp") == 2
    ramp = piv.emission_ramp_tree.nodes["PIV Ramp"].color_ramp
    assert ramp.elements[0].color[:3] == pytest.approx((0.0, 0.0, 0.0))
    assert all(e.color[3] == 0.0 for e in ramp.elements)        # a pure emitter
    last = ramp.elements[-1].color      # Blender's fire at flame 1: 3000 K, light per unit
    from preintegrated_volumes.blender.ramp import blackbody_emission
    assert last[:3] == pytest.approx(tuple(blackbody_emission(3000.0)), rel=1e-6)
    assert last[0] > last[1] > last[2] > 0.0


def test_panel_says_when_overlapping_volumes_are_not_interleaved(addon):
    """Object-aligned slabs cannot interleave: the Rendering panel says so for that technique,
    and says the volume was drawn whole once a frame had to (FrameStats.whole_object)."""
    from preintegrated_volumes.renderer.scene_draw import FrameStats
    obj = _volume(technique="OBJECT_SLABS")
    log = draw_all_panels(bpy.context)
    assert ("label", "Overlapping volumes are not interleaved with object slabs") in log
    obj.data.piv.technique = "RAYCAST"
    assert not any("interleaved" in name for kind, name in draw_all_panels(bpy.context))
    FrameStats.whole_object = (obj.data.name,)
    try:
        log = draw_all_panels(bpy.context)
    finally:
        FrameStats.whole_object = ()
    assert ("label", "Overlaps another volume but drawn whole: see Statistics") in log


def test_emission_field_table_is_baked_and_exported_with_the_main_one(addon, tmp_path):
    """A fire's emission field has its own stack: Bake Table stores layer 0 of it as a packed
    Image beside the main one, Export writes it as <name>_emission.exr with its own
    transfer function's digest; both equal core's table of the emission TF at the drawn
    length. An emission ramp edit updates the Image once the edit settles."""
    from preintegrated_volumes.core.exr import read_table_exr
    from preintegrated_volumes.core.preintegration import build_table
    from preintegrated_volumes.blender import tables
    from preintegrated_volumes.blender.ramp import (emission_transfer_function,
                                                    ensure_emission_ramp_node)
    obj = _volume(table_size="64")
    rh.add_flame_grid(obj, np.linspace(0, 1, 512, dtype=np.float32).reshape(8, 8, 8)[::-1])
    assert bpy.ops.piv.table_bake() == {"FINISHED"}
    image = obj.data.piv.emission_table_image
    assert image is not None and image.name == "PIV Emission Table " + obj.data.name
    assert image.packed_file is not None
    tf = emission_transfer_function(obj.data)
    expected = build_table(tf, segment_length=0.125, size=64)
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(64, 64, 4)
    np.testing.assert_array_equal(pixels, expected)
    assert expected[..., 3].max() == 0.0 and expected[..., :3].max() > 0.0   # a pure emitter
    path = tmp_path / "fire.exr"
    assert bpy.ops.piv.table_export(filepath=str(path)) == {"FINISHED"}
    table, meta = read_table_exr(str(tmp_path / "fire_emission.exr"))
    np.testing.assert_array_equal(table, expected)
    assert meta["tf_digest"] == tf.digest() != read_table_exr(str(path))[1]["tf_digest"]
    # An edit of the emission ramp reaches the baked Image through the settled-edit timer.
    ensure_emission_ramp_node(obj.data).color_ramp.elements[-1].color = (0.2, 0.4, 1.0, 0.0)
    tables.ramp_changed(obj.data)
    tables._update_settled()
    from preintegrated_volumes.core.table_cache import baker
    baker.wait_idle()
    tables._update_settled()
    edited = build_table(emission_transfer_function(obj.data), segment_length=0.125, size=64)
    pixels = np.array(obj.data.piv.emission_table_image.pixels[:], np.float32).reshape(64, 64, 4)
    np.testing.assert_array_equal(pixels, edited)
    # Without an emission grid nothing is exported for it.
    obj.data.piv.emission_grid = ""
    (tmp_path / "fire_emission.exr").unlink()
    assert bpy.ops.piv.table_export(filepath=str(path)) == {"FINISHED"}
    assert not (tmp_path / "fire_emission.exr").exists()


def test_scattering_panel_shows_its_settings_and_the_lights_that_reach(addon):
    obj = _volume()
    for k in range(5):
        light = bpy.data.objects.new(f"Lamp{k}", bpy.data.lights.new(f"Lamp{k}", "POINT"))
        bpy.context.collection.objects.link(light)
    obj.data.piv.scattering = True
    log = draw_all_panels(bpy.context)
    drawn = {name for kind, name in log}
    assert {"scattering", "albedo_source", "albedo", "anisotropy", "world_ambient"} <= drawn
    assert ("label", "4 scene light(s) reach it (the first 4 by name; 1 left out)") in log
    assert ("label", "Scattering lights this volume (see Scattering)") in log


def test_panel_shows_the_look_from_the_material_and_what_it_cannot_follow(addon):
    """A volume with a volume material of its own: the panel names the material, offers
    Read Material, and lists each note of ``piv.material_notes`` (one line each)."""
    obj = _volume()
    material = bpy.data.materials.new("Smoky")
    tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    node = tree.nodes.new("ShaderNodeVolumePrincipled")
    tree.links.new(node.outputs["Volume"], output.inputs["Volume"])
    obj.data.materials.append(material)
    obj.data.piv.material_notes = "Smoky: first thing\nSmoky: second thing"
    log = draw_all_panels(bpy.context)
    assert ("operator", "piv.material_read") in log
    assert ("label", "Look: Smoky") in log and ("label", "Not followed (2):") in log
    assert ("label", "Smoky: second thing") in log
    assert ("prop", "colour_grid") in log

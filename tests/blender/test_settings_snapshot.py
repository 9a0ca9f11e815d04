# SPDX-License-Identifier: GPL-3.0-or-later
"""blender/settings.snapshot: the one place that reads a volume's ``piv`` for drawing."""

import dataclasses

import numpy as np
import pytest


def test_snapshot_reads_every_drawing_setting(addon):
    """Each piv property is either in the snapshot or named here as not shaping a frame's
    drawing (data source, ramp, bookkeeping): a new property must be placed."""
    import bpy
    from preintegrated_volumes.blender.settings import snapshot
    from preintegrated_volumes.core.shading import Isosurface, Lighting
    from preintegrated_volumes.core.volume_settings import VolumeSettings
    import render_helpers as rh
    not_drawing = {"enabled", "grid_name", "value_min", "value_max", "ramp_tree", "ramp_source",
                   "ramp_material", "table_image", "iso_table_image", "emission_table_image",
                   "preset_id", "preset_version", "preset_digest", "effect_generator",
                   "effect_live",
                   "last_bake_ms",
                   "extinction", "colour_model",      # in the transfer function's digest
                   # the emission field's data and transfer function (its table's digest)
                   "emission_value_min", "emission_value_max", "emission_strength",
                   "emission_ramp_tree",
                   "material_notes",                  # what the material's look left out
                   "active_isosurface", "name", "rna_type"}
    read = {"technique", "classification", "mode", "sampling_rate", "ray_samples", "jitter",
            "table_size", "table_method", "shading", "ambient", "diffuse", "specular",
            "shininess", "light_source", "light_object", "two_sided", "isosurfaces",
            "split_segments", "emission_grid", "scattering", "albedo_source", "albedo",
            "anisotropy", "world_ambient", "colour_grid"}
    properties = set(bpy.types.Volume.bl_rna.properties["piv"].fixed_type.properties.keys())
    assert properties - not_drawing == read
    obj = rh.add_volume(np.zeros((4, 4, 4), np.float32), technique="VIEW_SLABS",
                        mode="MIXED", table_size="512", sampling_rate=2.0, shading=True)
    piv = obj.data.piv
    piv.ambient, piv.shininess, piv.two_sided = 0.4, 8.0, False
    iso = piv.isosurfaces.add()
    iso.value, iso.colour, iso.opacity = 0.25, (1.0, 0.5, 0.0), 0.75
    off = piv.isosurfaces.add()
    off.value, off.enabled = 0.75, False
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    bpy.context.collection.objects.link(sun)
    sun.rotation_euler = (0.0, np.pi / 2, 0.0)      # its +Z (toward the light) is now +X
    piv.light_source, piv.light_object = "OBJECT", sun
    bpy.context.view_layer.update()
    settings = snapshot(obj.data, bpy.context.evaluated_depsgraph_get())
    np.testing.assert_allclose(settings.lighting.light_direction, (1.0, 0.0, 0.0), atol=1e-6)
    lighting = settings.lighting
    assert (lighting.ambient, lighting.diffuse, lighting.specular, lighting.shininess) == \
        pytest.approx((0.4, 0.7, 0.3, 8.0), abs=1e-7) and lighting.two_sided is False
    assert dataclasses.replace(settings, lighting=Lighting()) == VolumeSettings(
        technique="VIEW_SLABS", mode="MIXED", table_size=512, sampling_rate=2.0, shading=True,
        isosurfaces=(Isosurface(0.25, (1.0, 0.5, 0.0), 0.75),))
    piv.light_source = "HEADLIGHT"
    assert snapshot(obj.data).lighting.headlight
    assert not snapshot(obj.data).emission
    piv.emission_grid = "flame"
    assert snapshot(obj.data).emission
    piv.classification = "POST_CLASSIFIED"     # other classifications ignore the field
    assert not snapshot(obj.data).emission

"""Blender ColorRamp -> core TransferFunction: what Blender evaluates is what gets
pre-integrated, for every interpolation and colour mode."""

import numpy as np
import pytest
import bpy


def _ramp():
    tree = bpy.data.node_groups.new(".test ramp", "ShaderNodeTree")
    node = tree.nodes.new("ShaderNodeValToRGB")
    ramp = node.color_ramp
    ramp.elements[0].position, ramp.elements[0].color = 0.1, (0.0, 0.2, 0.9, 0.0)
    ramp.elements[1].position, ramp.elements[1].color = 0.8, (1.0, 0.6, 0.0, 1.0)
    middle = ramp.elements.new(0.45)
    middle.color = (0.9, 0.1, 0.3, 0.4)
    return ramp


@pytest.mark.parametrize("interpolation, tolerance", [
    ("LINEAR", 1e-6), ("CONSTANT", 1e-6), ("EASE", 5e-4), ("CARDINAL", 5e-4),
    ("B_SPLINE", 5e-4)])
def test_rgb_ramp_matches_blender_evaluate(addon, interpolation, tolerance):
    """LINEAR/CONSTANT are exact; the curved interpolations are sampled piecewise-linearly
    (core.transfer states a 2e-4 bound; tolerance here includes Blender's float math)."""
    from preintegrated_volumes.blender.ramp import transfer_function_from_ramp
    ramp = _ramp()
    ramp.interpolation = interpolation
    tf = transfer_function_from_ramp(ramp, extinction=2.0)
    s = np.linspace(0.0, 1.0, 2001)
    s = s[np.abs(s[:, None] - np.array([0.1, 0.45, 0.8])[None, :]).min(axis=1) > 1e-3]
    blender = np.array([ramp.evaluate(float(x)) for x in s])
    ours = tf.classify(s)
    assert np.abs(ours - blender).max() < tolerance
    np.testing.assert_allclose(tf.extinction_at(s), 2.0 * blender[:, 3], atol=2 * tolerance)


@pytest.mark.parametrize("mode, hue", [("HSV", "NEAR"), ("HSL", "FAR"), ("HSV", "CW")])
def test_hsv_and_hsl_ramps_are_sampled_through_evaluate(addon, mode, hue):
    from preintegrated_volumes.blender.ramp import transfer_function_from_ramp
    ramp = _ramp()
    ramp.color_mode = mode
    ramp.hue_interpolation = hue
    tf = transfer_function_from_ramp(ramp)
    s = np.linspace(0.0, 1.0, 3001)
    blender = np.array([ramp.evaluate(float(x)) for x in s])
    # 1025 samples: the error is the chord error of the hue curve, well under 1e-2
    assert np.abs(tf.classify(s) - blender).max() < 1e-2


def test_api_set_ramp_validates_before_changing_anything(addon):
    from preintegrated_volumes import api
    obj = api.add_volume(np.zeros((4, 4, 4), np.float32))
    api.set_ramp(obj, [0.0, 1.0], [(1, 0, 0, 0.5), (0, 0, 1, 1)], extinction=3.0)
    before = [(e.position, tuple(e.color)) for e in
              obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp.elements]
    with pytest.raises(ValueError, match="alpha|negative"):
        api.set_ramp(obj, [0.0, 1.0], [(1, 0, 0, -0.5), (0, 0, 1, 1)], extinction=5.0)
    after = [(e.position, tuple(e.color)) for e in
             obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp.elements]
    assert before == after and obj.data.piv.extinction == 3.0


def test_api_add_volume_rejects_bad_arrays_without_side_effects(addon):
    from preintegrated_volumes import api
    objects, volumes = len(bpy.data.objects), len(bpy.data.volumes)
    for bad, message in ((np.zeros((4, 4)), "3D"), (np.full((2, 2, 2), np.nan), "NaN"),
                         (np.zeros((0, 2, 2)), "non-empty")):
        with pytest.raises(ValueError, match=message):
            api.add_volume(bad)
    with pytest.raises(ValueError, match="value_range"):
        api.add_volume(np.zeros((2, 2, 2)), value_range=(1.0, 1.0))
    assert (len(bpy.data.objects), len(bpy.data.volumes)) == (objects, volumes)


def test_add_volume_box_is_centred_with_voxel_centres_as_documented(addon):
    """Voxel (i, j, k) sits at ((i+0.5)·vs - n·vs/2, ...): the VDB written by api.add_volume
    reads back as the same array on the same box."""
    from preintegrated_volumes import api
    from preintegrated_volumes.blender.volume_source import load_object_data
    data = np.random.default_rng(1).random((5, 4, 3)).astype(np.float32)
    data[0, 0, 0] = 0.0  # VDB does not store background voxels: the box must still hold
    obj = api.add_volume(data, voxel_size=0.5, value_range=(0.0, 2.0))
    loaded = load_object_data(obj)
    np.testing.assert_allclose(loaded.scalar, data / 2.0, atol=1e-7)
    np.testing.assert_allclose(loaded.box_min, (-1.25, -1.0, -0.75))
    np.testing.assert_allclose(loaded.box_size, (2.5, 2.0, 1.5))

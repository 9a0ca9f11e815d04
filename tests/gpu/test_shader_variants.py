# SPDX-License-Identifier: GPL-3.0-or-later
"""gpu_shaders/variants.py: one description of a shader variant gives its defines, samplers
and textures; the uniform block is generated from one named field list."""

import itertools

import numpy as np
import pytest

from preintegrated_volumes.gpu_shaders import variants
from preintegrated_volumes.gpu_shaders.variants import VolumeVariant


def test_uniform_block_layout_is_std140_without_padding():
    offsets = variants.check_layout()
    assert variants.PARAMS_FLOATS == 80 and variants.PARAMS_FLOATS % 4 == 0
    assert offsets["inverse_view_projection"] == (0, 16) and offsets["world_to_object"] == (16, 16)
    for glsl_type, name, _meaning in variants.PARAMS:     # rows start on 16 bytes
        if glsl_type != "float":
            assert offsets[name][0] % 4 == 0
    for bad in ([("vec3", "a", "")],
                [("float", "a", ""), ("vec4", "b", "")],
                [("float", "a", ""), ("float", "b", ""), ("float", "c", "")],
                [("vec4", "a", ""), ("vec4", "a", "")]):
        with pytest.raises(ValueError):
            variants.check_layout(bad)


def test_glsl_struct_and_pack_use_the_same_names():
    struct = variants.glsl_struct()
    positions = [struct.index(f" {name};") for _t, name, _m in variants.PARAMS]
    assert positions == sorted(positions) and "struct VolumeParams {" in struct
    values = {name: 0.0 for _t, name, _m in variants.PARAMS if not name.startswith("pad")}
    matrix = np.arange(16, dtype=np.float64).reshape(4, 4)
    values.update(inverse_view_projection=matrix, world_to_object=np.eye(4),
                  eye=(1.0, 2.0, 3.0), table_layers=3.0, headlight=1.0)
    block = variants.pack(**values)
    offsets = variants.OFFSETS
    np.testing.assert_array_equal(block[:16], matrix.T.ravel())     # column-major for GLSL
    assert tuple(block[offsets["eye"][0]:offsets["eye"][0] + 4]) == (1.0, 2.0, 3.0, 0.0)
    assert block[offsets["table_layers"][0]] == 3.0 and block[offsets["headlight"][0]] == 1.0
    del values["ambient"]
    with pytest.raises(ValueError, match="ambient"):
        variants.pack(**values)
    with pytest.raises(ValueError, match="unknown"):
        variants.pack(**values, ambient=0.2, colour=1.0)


@pytest.mark.parametrize("classification, mode, shading, expected", [
    ("PRE_INTEGRATED", "DVR", False, {"scalar", "table"}),
    ("PRE_INTEGRATED", "DVR", True, {"scalar", "table"}),
    ("PRE_CLASSIFIED", "DVR", False, {"classified"}),
    ("PRE_CLASSIFIED", "DVR", True, {"classified", "scalar"}),
    ("POST_CLASSIFIED", "MIXED", False, {"scalar", "transfer_function", "iso"}),
    ("PRE_INTEGRATED", "ISOSURFACES", True, {"scalar", "iso"}),
])
def test_each_variant_binds_exactly_what_it_uses(classification, mode, shading, expected):
    variant = VolumeVariant("RAYCAST", classification, mode, shading)
    assert variant.textures() == expected
    names = [s.name for s in variant.samplers()]
    assert names[0] == "scene_depth" and len(names) == len(set(names))
    slots = [s.slot for s in variant.samplers()]
    assert len(slots) == len(set(slots))


def test_features_that_cannot_apply_are_off_and_ordinals_come_from_core():
    from preintegrated_volumes.core.volume_settings import CLASSIFICATIONS, MODES
    assert not VolumeVariant("RAYCAST", "PRE_INTEGRATED", "ISOSURFACES", True, True).shading
    assert not VolumeVariant("VIEW_SLABS", "PRE_INTEGRATED", "DVR", False, True).split
    assert not VolumeVariant("RAYCAST", "POST_CLASSIFIED", "DVR", False, True).split
    defines = VolumeVariant("RAYCAST", "POST_CLASSIFIED", "MIXED").defines()
    assert defines["CLASSIFICATION"] == defines["POST_CLASSIFIED"] == str(
        CLASSIFICATIONS.index("POST_CLASSIFIED"))
    assert defines["MODE"] == defines["MODE_MIXED"] == str(MODES.index("MIXED"))
    with pytest.raises(ValueError, match="technique"):
        VolumeVariant("SLABS", "PRE_INTEGRATED")
    fire = VolumeVariant("RAYCAST", "PRE_INTEGRATED", "DVR", False, True, True)
    assert fire.textures() == {"scalar", "table", "emission_scalar", "emission_table"}
    assert fire.defines()["EMISSION_FIELD"] == "1"
    assert len({s.slot for s in fire.samplers()}) == len(fire.samplers())
    assert not VolumeVariant("RAYCAST", "POST_CLASSIFIED", "DVR", False, True, True).emission
    assert not VolumeVariant("RAYCAST", "PRE_INTEGRATED", "ISOSURFACES", False, True,
                             True).emission


@pytest.mark.gpu
def test_every_variant_compiles(addon, gpu_run):
    """All techniques x classifications x modes x shading x split build (llvmpipe's GLSL
    compiler is the judge), each once."""
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.core.volume_settings import CLASSIFICATIONS, MODES, TECHNIQUES

    def compile_all():
        built = {}
        for combo in itertools.product(TECHNIQUES, CLASSIFICATIONS, MODES, (False, True),
                                       (False, True), (False, True)):
            variant = VolumeVariant(*combo)
            built[variant.cache_key] = gpu_shaders.volume_shader(variant)
        return len(built)
    # per fragment body (ray caster, slabs): 3 classifications x (DVR, MIXED) x shading
    # + 3 in isosurface mode = 15; plus the split ray caster: (DVR, MIXED) x shading = 4;
    # the emission field doubles the pre-integrated DVR/MIXED ones: 2 x 4 + 4
    assert gpu_run(compile_all) == 2 * 15 + 4 + 2 * 4 + 4

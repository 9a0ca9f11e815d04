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
    assert variants.PARAMS_FLOATS == 152 and variants.PARAMS_FLOATS % 4 == 0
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


def _raycast(**kwargs):
    return VolumeVariant("RAYCAST", kwargs.pop("classification", "PRE_INTEGRATED"), **kwargs)


def test_top_level_names_are_what_a_glsl_file_defines():
    text = ("const float BIG = 1e30;\nstruct Ray {\n  vec3 origin;\n};\nRay current;\n"
            "vec4 lookup(float s)\n{\n  float local = s;\n  return vec4(local);\n}\n"
            "#if A\nfloat other(vec3 p,\n            float q)\n{\n  return q;\n}\n#endif\n")
    assert variants.top_level_names(text) == {"BIG", "Ray", "current", "lookup", "other"}
    renamed = variants.suffixed("Ray r = current; lookup(BIG); Rays origin", {"Ray", "current",
                                                                               "lookup", "BIG"},
                                "_s1")
    assert renamed == "Ray_s1 r = current_s1; lookup_s1(BIG_s1); Rays origin"


def test_interleaved_variant_binds_every_volume_once_with_its_own_names():
    """Two volumes of different variants: scene depth shared at 0, then each volume's
    textures at their own units under suffixed names; feature defines per slot; the cache
    key tells the combinations apart."""
    fire = _raycast(split=True, emission=True)
    fog = _raycast(shading=True)
    pair = variants.InterleavedVariant((fire, fog))
    bound = pair.samplers()
    assert [b.sampler.slot for b in bound] == list(range(len(bound)))
    assert bound[0].slot is None and bound[0].sampler.name == "scene_depth"
    names = [b.sampler.name for b in bound[1:]]
    assert names == ["volume_texture_s0", "preintegration_table_s0", "emission_volume_s0",
                     "emission_table_s0", "volume_texture_s1", "preintegration_table_s1"]
    assert pair.texture_units == 7
    defines = pair.defines()
    assert defines["SLOTS"] == "2" and defines["EMISSION_FIELD_s0"] == "1"
    assert defines["EMISSION_FIELD_s1"] == "0" and defines["SHADING_s1"] == "1"
    assert "SHADING" not in defines and defines["PRE_INTEGRATED"] == "2"
    assert pair.cache_key != variants.InterleavedVariant((fog, fire)).cache_key


def test_interleaved_source_suffixes_each_volume_and_shares_the_pure_math():
    from preintegrated_volumes import gpu_shaders
    pair = variants.InterleavedVariant((_raycast(), _raycast(classification="POST_CLASSIFIED")))
    text = pair.fragment_source(gpu_shaders.source)
    assert text.count("float one_minus_exp(") == 1           # segment_math once
    for suffix in ("_s0", "_s1"):
        assert f"bool march_begin{suffix}()" in text
        assert f"params{suffix}.segment_length" in text
        assert f"#if CLASSIFICATION{suffix} == PRE_INTEGRATED" in text
    assert "params." not in text.replace("params_s0.", "").replace("params_s1.", "")
    assert "march_begin()" not in text


def test_interleaved_variant_refuses_what_one_pass_cannot_hold():
    with pytest.raises(ValueError, match="2 to"):
        variants.InterleavedVariant((_raycast(),))
    with pytest.raises(ValueError, match="2 to"):
        variants.InterleavedVariant((_raycast(),) * (variants.MAX_INTERLEAVED + 1))
    with pytest.raises(ValueError, match="ray-cast"):
        variants.InterleavedVariant((_raycast(), VolumeVariant("VIEW_SLABS", "PRE_INTEGRATED")))
    fires = (_raycast(emission=True),) * variants.MAX_INTERLEAVED     # 1 + 4 x 4 textures
    assert variants.InterleavedVariant.textures_needed(fires) > variants.MAX_TEXTURE_UNITS
    with pytest.raises(ValueError, match="textures"):
        variants.InterleavedVariant(fires)


@pytest.mark.gpu
def test_interleaved_programs_compile(addon, gpu_run):
    """Every slot count, and volumes of every classification and mode side by side."""
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.core.volume_settings import CLASSIFICATIONS, MODES

    def compile_some():
        mixed = [VolumeVariant("RAYCAST", c, m, True, True, False)
                 for c in CLASSIFICATIONS for m in MODES]
        built = 0
        for count in range(2, variants.MAX_INTERLEAVED + 1):
            gpu_shaders.interleaved_shader(variants.InterleavedVariant(tuple(mixed[:count])))
            built += 1
        for start in range(0, len(mixed) - 1, 2):
            gpu_shaders.interleaved_shader(variants.InterleavedVariant(
                tuple(mixed[start:start + 2])))
            built += 1
        return built
    assert gpu_run(compile_some) == 3 + 4


def test_scattering_replaces_shading_and_binds_one_texture_per_light():
    lit = VolumeVariant("RAYCAST", "PRE_INTEGRATED", "DVR", True, True, False, True, 3)
    assert lit.scattering and not lit.shading and lit.lights == 3
    names = [s.name for s in lit.samplers()]
    assert names[-3:] == ["light_transmittance_0", "light_transmittance_1",
                          "light_transmittance_2"]
    assert "scattering" in lit.volume_sources()
    assert lit.defines()["SCATTERING"] == "1" and lit.defines()["LIGHT_COUNT"] == "3"
    iso = VolumeVariant("RAYCAST", "PRE_INTEGRATED", "MIXED", True, True, False, True, 2)
    assert not iso.scattering and iso.lights == 0 and iso.shading   # isosurfaces: Blinn-Phong
    plain = VolumeVariant("RAYCAST", "PRE_INTEGRATED", "DVR", False, True, False, False, 2)
    assert plain.lights == 0 and plain.cache_key == VolumeVariant(
        "RAYCAST", "PRE_INTEGRATED", "DVR", False, True).cache_key
    with pytest.raises(ValueError, match="at most"):
        VolumeVariant("RAYCAST", "PRE_INTEGRATED", "DVR", False, True, False, True, 5)


@pytest.mark.gpu
def test_scattering_variants_compile(addon, gpu_run):
    """Every technique and classification with 0 to 4 lights, with an emission field, and a
    lit volume interleaved with an unlit one."""
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.core.volume_settings import CLASSIFICATIONS, TECHNIQUES

    def compile_all():
        count = 0
        for technique, classification, lights in itertools.product(
                TECHNIQUES, CLASSIFICATIONS, range(5)):
            gpu_shaders.volume_shader(VolumeVariant(technique, classification, "DVR", False,
                                                    True, True, True, lights))
            count += 1
        gpu_shaders.interleaved_shader(variants.InterleavedVariant((
            _raycast(scattering=True, lights=2, split=True),
            _raycast(emission=True, split=True))))
        return count + 1
    assert gpu_run(compile_all) == 3 * 3 * 5 + 1


@pytest.mark.gpu
def test_per_voxel_colour_variants_compile_and_bind_their_texture(addon, gpu_run):
    """COLOUR_FIELD (a smoke's colour grids): a sampler of its own, off where nothing is
    tinted (isosurfaces alone), compiled with and without scattering, split, emission, the
    other classifications and slabs, and in an interleaved pass."""
    from preintegrated_volumes import gpu_shaders
    smoke = VolumeVariant("RAYCAST", "PRE_INTEGRATED", "DVR", False, True, True, True, 2,
                          colour=True)
    assert "colour" in smoke.textures() and smoke.feature_defines()["COLOUR_FIELD"] == "1"
    assert not VolumeVariant("RAYCAST", "PRE_INTEGRATED", "ISOSURFACES", colour=True).colour
    assert VolumeVariant("RAYCAST", "PRE_INTEGRATED").cache_key != \
        VolumeVariant("RAYCAST", "PRE_INTEGRATED", colour=True).cache_key
    combos = [smoke,
              VolumeVariant("RAYCAST", "PRE_INTEGRATED", "MIXED", True, True, colour=True),
              VolumeVariant("RAYCAST", "POST_CLASSIFIED", "DVR", colour=True),
              VolumeVariant("RAYCAST", "PRE_CLASSIFIED", "DVR", True, colour=True),
              VolumeVariant("VIEW_SLABS", "PRE_INTEGRATED", "DVR", False, False, False, True, 1,
                            colour=True)]
    pair = variants.InterleavedVariant((smoke, VolumeVariant("RAYCAST", "PRE_INTEGRATED")))
    assert "colour_volume_s0" in {b.sampler.name for b in pair.samplers()}

    def compile_all():
        for variant in combos:
            gpu_shaders.volume_shader(variant)
        gpu_shaders.interleaved_shader(pair)
        return True
    assert gpu_run(compile_all)

# SPDX-License-Identifier: GPL-3.0-or-later
"""gpu_shaders/variants.py: one description of a shader variant gives its defines, samplers
and textures; the uniform block is generated from one named field list."""

import itertools
import re

import numpy as np
import pytest

from preintegrated_volumes.gpu_shaders import variants
from preintegrated_volumes.gpu_shaders.variants import VolumeVariant


def _all_variants():
    """Every combination the compile tests build, with lights and fields."""
    from preintegrated_volumes.core.volume_settings import CLASSIFICATIONS, MODES, TECHNIQUES
    for technique, classification, mode, shading, split, emission in itertools.product(
            TECHNIQUES, CLASSIFICATIONS, MODES, (False, True), (False, True), (False, True)):
        yield VolumeVariant(technique, classification, mode, shading, split, emission)
    for technique, classification, lights in itertools.product(TECHNIQUES, CLASSIFICATIONS,
                                                               range(5)):
        yield VolumeVariant(technique, classification, "DVR", False, True, True, True, lights,
                            colour=True)


def test_uniform_block_layout_is_std140_without_padding():
    """Every variant's block (its features' fields, laid out) has every row on 16 bytes and
    no implicit padding, so std140 and the Metal/Vulkan rules agree; bad layouts refuse."""
    from preintegrated_volumes.gpu_shaders.uniforms import Field, Struct, check_layout
    for variant in _all_variants():
        fields = variant.fields()
        offsets = check_layout(fields)
        assert offsets["inverse_view_projection"] == (0, 16), variant
        for field in fields:                              # rows start on 16 bytes
            if field.glsl_type != "float":
                assert offsets[field.name][0] % 4 == 0
        assert sum(size for _offset, size in offsets.values()) % 4 == 0
    for bad in ([Field("vec3", "a")],
                [Field("float", "a"), Field("vec4", "b")],
                [Field("float", "a"), Field("float", "b"), Field("float", "c")],
                [Field("vec4", "a"), Field("vec4", "a")],
                [Field("float", "a", count=4)]):
        with pytest.raises(ValueError):
            check_layout(bad)
    with pytest.raises(ValueError):
        Struct("Odd", (Field("float", "a"),))             # not a whole row


def test_every_field_is_named_and_no_vec4_lane_holds_another_value():
    """A vec4 carries one quantity (xyz with w unused, or a plane); scalars are fields of
    their own, as are each light's kind and cone."""
    lit = VolumeVariant("RAYCAST", "PRE_INTEGRATED", "MIXED", True, True, True, False, 0,
                        True)
    fields = list(VolumeVariant("RAYCAST", "PRE_INTEGRATED", "DVR", False, True, True, True,
                                4, True).fields()) + list(lit.fields())
    light = next(f for f in fields if f.name == "lights")
    members = list(light.struct.fields) + [m for f in fields if f.struct and f.count is None
                                           for m in f.struct.fields]
    for field in fields + members:
        if field.glsl_type == "vec4":
            assert "(w unused)" in field.meaning or field.name == "slab_plane", field
    names = {f.name for f in fields} | {m.name for m in members}
    assert {"anisotropy", "albedo_from_ramp", "kind", "cos_half_angle", "blend_width",
            "main_stack", "emission_stack", "layers", "first_length"} <= names


def test_glsl_struct_and_pack_use_the_same_names():
    """The generated declarations list the block's fields in order; ``pack`` writes each by
    name (matrices column-major, structs and the light array member by member) and refuses
    a missing or unknown name."""
    from preintegrated_volumes.gpu_shaders import uniforms
    from preintegrated_volumes.gpu_shaders.uniforms import Field, Struct
    stack = Struct("Stack", (Field("float", "size"), Field("float", "layers"),
                             Field("float", "first"), Field("float", "spacing")))
    light = Struct("Lamp", uniforms.layout((Field("vec4", "position"), Field("float", "kind"))))
    fields = uniforms.layout((Field("float", "jitter"), Field("vec4", "eye"),
                              Field("mat4", "matrix"), Field(stack, "table"),
                              Field(light, "lamps", count=2)))
    declared = uniforms.declarations(fields, "Block", "_s1")
    assert declared.index("struct Stack_s1 {") < declared.index("struct Block_s1 {")
    assert "  Lamp_s1 lamps[2];" in declared and "  Stack_s1 table;" in declared
    own = declared[declared.index("struct Block_s1 {"):]
    positions = [own.index(f" {f.name}{'' if f.count is None else f'[{f.count}]'};")
                 for f in fields]
    assert positions == sorted(positions)
    matrix = np.arange(16, dtype=np.float64).reshape(4, 4)
    values = dict(jitter=1.0, eye=(1.0, 2.0, 3.0), matrix=matrix,
                  table=dict(size=256, layers=3, first=0.5, spacing=0.25),
                  lamps=[dict(position=(1, 1, 1), kind=2), dict(position=(2, 2, 2), kind=3)])
    block = uniforms.pack(fields, values)
    offsets = uniforms.check_layout(fields)
    np.testing.assert_array_equal(block[:16], matrix.T.ravel())     # column-major for GLSL
    assert tuple(block[offsets["eye"][0]:offsets["eye"][0] + 4]) == (1.0, 2.0, 3.0, 0.0)
    assert tuple(block[offsets["table"][0]:offsets["table"][0] + 4]) == (256, 3, 0.5, 0.25)
    lamps = offsets["lamps"][0]
    assert block[lamps + 4] == 2.0 and block[lamps + 8 + 4] == 3.0 and block[lamps + 8] == 2
    assert block[offsets["jitter"][0]] == 1.0 and len(block) % 4 == 0
    with pytest.raises(ValueError, match="jitter"):
        uniforms.pack(fields, {k: v for k, v in values.items() if k != "jitter"})
    with pytest.raises(ValueError, match="unknown"):
        uniforms.pack(fields, {**values, "colour": 1.0})
    with pytest.raises(ValueError, match="spacing"):
        uniforms.pack(fields, {**values, "table": dict(size=1, layers=1, first=1)})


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
        assert f"#if CLASSIFICATION{suffix} == POST_CLASSIFIED" in text
        assert f"vec4 slot_solo_run{suffix}(vec4 result, float others)" in text
        assert f"hit = march_begin{suffix}() || hit;" in text    # the pass, per slot
        assert f"struct VolumeParams{suffix} {{" in pair.typedefs()
    assert "TableStack_s0 main_stack;" in pair.typedefs()     # the pre-integrated slot's
    assert "TableStack_s1" not in pair.typedefs()
    assert "stack_segment_s0(preintegration_table_s0, params_s0.main_stack," in text
    assert "params." not in text.replace("params_s0.", "").replace("params_s1.", "")
    assert "march_begin()" not in text and variants.SLOT_MARK not in text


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
        for kinds in (("SUN",), ("POINT", "AREA"), ("SPOT",)):   # a kind's code only if used
            variant = _raycast(scattering=True, lights=2, split=True, light_kinds=kinds)
            assert ("cos_half_angle" in variant.typedefs()) == ("SPOT" in kinds)
            assert ("area_u" in variant.typedefs()) == ("AREA" in kinds)
            gpu_shaders.volume_shader(variant)
            count += 1
        return count + 1
    assert gpu_run(compile_all) == 3 * 3 * 5 + 3 + 1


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


def _glsl_files():
    from preintegrated_volumes.gpu_shaders import _DIRECTORY
    return sorted(path.stem for path in _DIRECTORY.glob("*.glsl"))


def test_no_glsl_file_is_over_200_lines():
    from preintegrated_volumes.gpu_shaders import source
    lengths = {name: source(name).count("\n") for name in _glsl_files()}
    assert max(lengths.values()) <= 200, lengths


def _interleaved_pairs():
    fire = _raycast(split=True, emission=True)
    lit = _raycast(scattering=True, lights=2, split=True, colour=True)
    mixed = VolumeVariant("RAYCAST", "POST_CLASSIFIED", "MIXED", True)
    for ordered in (False, True):
        yield variants.InterleavedVariant((fire, lit, mixed), ordered)


def _satisfied(sequence, defines):
    """Each file of ``sequence`` has a Requires clause and comes after every file it
    requires (unconditionally, or under a condition ``defines`` meets)."""
    from preintegrated_volumes import gpu_shaders
    for index, name in enumerate(sequence):
        requires, _reads = gpu_shaders.header(name)
        assert requires is not None, f"{name}.glsl has no Requires: clause"
        for required, condition in requires:
            if condition is None or gpu_shaders.evaluate(condition, defines):
                assert required in sequence[:index], (name, required, sequence)


def test_each_files_requirements_come_before_it_in_every_variant():
    """The Requires: comments are the loader's order (gpu_shaders.ordered): in every
    variant, single and interleaved, each file comes after what it requires and every
    define it reads is defined."""
    for variant in _all_variants():
        sources = variant.fragment_sources()
        _satisfied(sources, variant.defines())
        for name in sources:
            from preintegrated_volumes import gpu_shaders
            assert set(gpu_shaders.header(name)[1] or ()) <= set(variant.defines()), name
    for pair in _interleaved_pairs():
        for slot in pair.slots:
            defines = {**slot.defines(), "ORDERED": str(int(pair.ordered))}
            _satisfied(list(variants.SHARED_SOURCES) + slot.volume_sources()
                       + ["interleaved_slot"], defines)
        _satisfied(list(variants.SHARED_SOURCES) + pair.slots[0].volume_sources()
                   + ["interleaved_slot", "interleaved_frag"], pair.slots[0].defines())


def test_the_loader_refuses_a_missing_requirement_or_define():
    from preintegrated_volumes import gpu_shaders
    defines = VolumeVariant("RAYCAST", "PRE_INTEGRATED").defines()
    with pytest.raises(ValueError, match="requires segment_math.glsl"):
        gpu_shaders.ordered(["table_stack"], defines)
    with pytest.raises(ValueError, match="reads SPLIT_SEGMENTS"):
        gpu_shaders.ordered(["segment_math", "table_stack"], {})
    assert gpu_shaders.ordered(["table_stack", "segment_math"], defines) == [
        "segment_math", "table_stack"]
    assert gpu_shaders.evaluate("CLASSIFICATION == PRE_INTEGRATED && !SHADING", defines)
    with pytest.raises(ValueError, match="NOPE"):
        gpu_shaders.evaluate("NOPE > 0", defines)


_CONDITION = re.compile(r"^\s*#\s*(?:if|elif)\b(.*)$", re.MULTILINE)
_DEFINED_HERE = re.compile(r"^\s*#\s*define\s+(\w+)", re.MULTILINE)


def test_every_define_a_file_tests_is_in_its_reads():
    """A file's Reads: list is complete: every name its #if / #elif lines test is listed,
    an enum ordinal (variants.enum_defines) or defined in the file itself."""
    from preintegrated_volumes import gpu_shaders
    enums = set(variants.enum_defines())
    for name in _glsl_files():
        text = gpu_shaders.source(name)
        tested = {word for line in _CONDITION.findall(text)
                  for word in re.findall(r"[A-Za-z_]\w*", line)} - {"defined"}
        if not tested:
            continue
        reads = set(gpu_shaders.header(name)[1] or ())
        assert tested <= reads | enums | set(_DEFINED_HERE.findall(text)), (
            name, tested - reads - enums)


def test_light_kinds_are_generated_from_core_and_glsl_writes_no_kind_number():
    """LIGHT_<KIND> defines from core.scattering.LIGHT_KINDS; the GLSL compares kinds only
    with them (no `w < 0.5`), and packing writes each light's index in that list."""
    from preintegrated_volumes import gpu_shaders
    from preintegrated_volumes.core.scattering import LIGHT_KINDS, Light
    from preintegrated_volumes.gpu_shaders.features.lights import LIGHTS
    defines = variants.enum_defines()
    assert [defines[f"LIGHT_{kind}"] for kind in LIGHT_KINDS] == [
        str(i) for i in range(len(LIGHT_KINDS))]
    text = "\n".join(gpu_shaders.source(name) for name in _glsl_files())
    assert not re.search(r"kind\s*[<>=!]=?\s*[0-9]", text)
    assert not re.search(r"\.w\s*[<>]\s*[0-9]", text)
    for kind in ("SUN", "SPOT", "AREA"):
        assert f"kind == LIGHT_{kind}" in gpu_shaders.source("lights")
    for kind in LIGHT_KINDS:
        assert LIGHTS.pack_light(Light(kind))["kind"] == LIGHT_KINDS.index(kind)


def test_the_interleaved_pass_is_expanded_from_one_slot_template():
    from preintegrated_volumes import gpu_shaders
    template = gpu_shaders.source("interleaved_frag")
    marked = [line for line in template.splitlines() if variants.SLOT_MARK in line]
    code = re.sub(r"/\*.*?\*/", "", template, flags=re.S)
    assert marked and not re.search(r"_s[1-9]", code)     # nothing written per slot by hand
    for count in range(2, variants.MAX_INTERLEAVED + 1):
        expanded = variants.expand_slots(template, count)
        assert variants.SLOT_MARK not in expanded
        assert expanded.count("march_refill_s") == count
        assert expanded.count(f"march_refill_s{count - 1}();") == 1


def test_a_variant_is_the_features_that_apply_and_every_loop_runs_over_them():
    """The variant's samplers, fields and sources are its features' (nothing else)."""
    from preintegrated_volumes.gpu_shaders.features import FEATURES
    fire = _raycast(split=True, emission=True, scattering=True, lights=1)
    names = [f.name for f in fire.features]
    assert names == [f.name for f in FEATURES if f in fire.features]
    assert {"frame", "raycast", "scalar", "pre_integrated", "split", "emission", "scattering",
            "lights", "spot_lights", "area_lights"} == set(names)
    assert {s.name for s in fire.samplers()} == {
        s.name for f in fire.features for s in f.samplers(fire)}
    assert {f.name for f in fire.fields()} - {"pad0", "pad1", "pad2"} == {
        field.name for f in fire.features for field in f.fields(fire)}
    assert set(fire.fragment_sources()) == set(variants.SHARED_SOURCES) | {
        "raycast_frag"} | {name for f in fire.features for name in f.sources}
    plain = _raycast(classification="PRE_CLASSIFIED")
    assert "lights" not in {f.name for f in plain.fields()} and not plain.uses_scalar

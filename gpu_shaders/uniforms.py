# SPDX-License-Identifier: GPL-3.0-or-later
"""The uniform block of a volume shader, generated from its features' named fields
(docs/design.md §5).

Every feature (``gpu_shaders/features``) lists its fields by name; a variant's block is the
fields of the features that apply, laid out by :func:`layout`: matrices, then vec4s and
structs, then the floats four to a row, the last row filled. Only ``mat4``, ``vec4``,
``float``, structs of whole rows and arrays of such structs are allowed, so every field
sits at the same offset under std140 and under the Metal/Vulkan rules (no vec3, no float
array, no implicit padding); :func:`check_layout` enforces it. :func:`declarations` writes
the GLSL structs from the same lists and :func:`pack` fills a float32 array by name, so the
two cannot disagree.
"""

from dataclasses import dataclass

import numpy as np

_FLOATS = {"mat4": 16, "vec4": 4, "float": 1}


@dataclass(frozen=True)
class Field:
    """One named member of the block or of a :class:`Struct`. ``glsl_type``: ``mat4``,
    ``vec4``, ``float`` or a :class:`Struct`; ``count``: an array of that many structs."""
    glsl_type: object
    name: str
    meaning: str = ""
    count: int = None

    @property
    def struct(self):
        return self.glsl_type if isinstance(self.glsl_type, Struct) else None

    @property
    def floats(self):
        if self.struct is not None:
            return self.struct.floats * (self.count or 1)
        if self.glsl_type not in _FLOATS or self.count is not None:
            raise ValueError(f"{self.name}: {self.glsl_type}"
                             f"{'' if self.count is None else '[]'} is not allowed in the "
                             f"uniform block")
        return _FLOATS[self.glsl_type]


@dataclass(frozen=True)
class Struct:
    """A GLSL struct of whole rows (so it is 16-byte aligned and sized alike under every
    rule), packed from a mapping of its members by name. ``fields`` are laid out as
    given (pass them through :func:`layout`)."""
    name: str
    fields: tuple
    meaning: str = ""

    def __post_init__(self):
        object.__setattr__(self, "fields", tuple(self.fields))
        check_layout(self.fields)

    @property
    def floats(self):
        return sum(field.floats for field in self.fields)


def layout(fields):
    """``fields`` in block order: matrices, then vec4s and structs, then floats four to a
    row, ``pad<i>`` floats filling the last row (each group in the order given)."""
    fields = tuple(fields)
    floats = [f for f in fields if f.glsl_type == "float"]
    rows = [f for f in fields if f.glsl_type == "mat4"]
    rows += [f for f in fields if f.glsl_type not in ("mat4", "float")]
    pads = [Field("float", f"pad{i}", "(row fill)") for i in range(-len(floats) % 4)]
    return tuple(rows + floats + pads)


def check_layout(fields):
    """{name: (offset in floats, size)}; raises ValueError unless every field is a mat4, a
    vec4, a struct (or an array of them) of whole rows, or one of a run of four floats
    starting on a 16-byte row (then std140 and the tighter Metal/Vulkan rules agree and
    nothing is padded implicitly), and no name is used twice."""
    offsets, offset, run = {}, 0, 0
    for field in fields:
        size = field.floats
        if field.glsl_type != "float" and run % 4:
            raise ValueError(f"{field.name}: a row after {run % 4} floats is padded")
        run = run + 1 if field.glsl_type == "float" else 0
        if field.name in offsets:
            raise ValueError(f"{field.name}: twice in the uniform block")
        offsets[field.name] = (offset, size)
        offset += size
    if offset % 4:
        raise ValueError(f"the uniform block ends mid-row ({offset} floats)")
    return offsets


def _structs(fields, found):
    for field in fields:
        struct = field.struct
        if struct is not None and struct not in found:
            _structs(struct.fields, found)
            found.append(struct)
    return found


def struct_names(fields):
    """The names of the structs ``fields`` hold (nested ones too)."""
    return {struct.name for struct in _structs(fields, [])}


def declarations(fields, name="VolumeParams", suffix=""):
    """GLSL declarations of the structs ``fields`` hold, each once, nested ones first, then
    of ``struct <name>`` itself; every struct name is suffixed with ``suffix`` (the
    interleaved pass declares each volume's own)."""
    blocks = []
    for struct in _structs(fields, []) + [Struct(name, fields, "the uniform block")]:
        lines = [f"/* {struct.meaning} (generated from the features' fields, "
                 f"gpu_shaders/features: edit them there) */", f"struct {struct.name}{suffix} {{"]
        for field in struct.fields:
            glsl_type = (field.struct.name + suffix) if field.struct else field.glsl_type
            count = "" if field.count is None else f"[{field.count}]"
            lines.append(f"  {glsl_type} {field.name}{count}; /* {field.meaning} */")
        blocks.append("\n".join(lines + ["};"]) + "\n")
    return "".join(blocks)


def _put(block, offset, field, value):
    struct = field.struct
    if struct is not None:
        elements = [value] if field.count is None else list(value)
        if len(elements) != (field.count or 1):
            raise ValueError(f"{field.name}: {len(elements)} values for {field.count}")
        for index, element in enumerate(elements):
            _fill(block, offset + index * struct.floats, struct.fields, element, field.name)
    elif field.glsl_type == "mat4":
        block[offset:offset + 16] = np.asarray(value, dtype=np.float32).T.ravel()
    elif field.glsl_type == "vec4":
        flat = np.asarray(value, dtype=np.float32).ravel()
        if flat.size > 4:
            raise ValueError(f"{field.name}: {flat.size} values for a vec4")
        block[offset:offset + flat.size] = flat
    else:
        block[offset] = float(value)


def _fill(block, base, fields, values, owner):
    offsets = check_layout(fields)
    names = {f.name for f in fields if not f.name.startswith("pad")}
    missing, unknown = names - set(values), set(values) - names
    if missing or unknown:
        raise ValueError(f"{owner}: missing {sorted(missing)}, unknown {sorted(unknown)}")
    for field in fields:
        if field.name in values:
            _put(block, base + offsets[field.name][0], field, values[field.name])


def pack(fields, values):
    """The block of ``fields`` as float32, every field given by name in ``values``
    (matrices row-major numpy 4x4, written column-major as GLSL reads them; vec4 from up
    to 4 numbers, the rest 0; a struct from a mapping of its members, an array of structs
    from a sequence of them)."""
    block = np.zeros(sum(field.floats for field in fields), dtype=np.float32)
    _fill(block, 0, fields, values, "uniform block")
    return block

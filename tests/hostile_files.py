# SPDX-License-Identifier: GPL-3.0-or-later
"""Preset files and packs a stranger might hand a user (tests of issue 19, items 12-13): a
raw zip writer that can lie in its directory, a deflate stream that inflates 1 MiB to 1 GiB
in milliseconds, and a catalogue of malformed preset files and hostile packs. bpy-free."""

import json
import os
import struct
import zlib
from pathlib import Path

FACTORY = Path(__file__).resolve().parents[1] / "presets"


def valid_preset(preset_id="user.fine"):
    data = json.loads((FACTORY / "smoke" / "smoke.steam.json").read_text())
    data["id"], data["name"] = preset_id, "Fine"
    # pinned, so the malformed variants below can replace it whatever the factory look is
    data["look"]["extinction"] = {"optical_depth": 3.0}
    return data


def deflate(data):
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    return packer.compress(data) + packer.flush()


def bomb_stream(mebibytes, byte=b" "):
    """A raw deflate stream of ``mebibytes`` MiB of ``byte``: after a full flush the
    compressor's output for the same 1 MiB is the same bytes, so 1 GiB costs 20 ms."""
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    chunk = byte * (1 << 20)
    first = packer.compress(chunk) + packer.flush(zlib.Z_FULL_FLUSH)
    repeat = packer.compress(chunk) + packer.flush(zlib.Z_FULL_FLUSH)
    return first + repeat * (mebibytes - 1) + packer.flush(zlib.Z_FINISH)


def raw_zip(path, entries, comment=b""):
    """A zip written by hand, so its directory can say what it likes. ``entries``: dicts
    of name (str or bytes), data (as stored: compressed already for method 8), method (0 or
    8, default 8 with data deflated here when ``plain`` is given), crc, size (declared
    inflated size), flags, external_attr."""
    body, directory, offset = [], [], 0
    for entry in entries:
        name = entry["name"].encode("utf-8") if isinstance(entry["name"], str) \
            else entry["name"]
        if "plain" in entry:
            plain = entry["plain"]
            method = entry.get("method", 8)
            data = deflate(plain) if method == 8 else plain
            crc, size = zlib.crc32(plain), len(plain)
        else:
            data, method = entry["data"], entry.get("method", 8)
            crc, size = entry.get("crc", 0), entry.get("size", 0)
        crc, size = entry.get("crc", crc), entry.get("size", size)
        flags = entry.get("flags", 0)
        local = struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, flags, method, 0, 0, crc,
                            len(data), size, len(name), 0) + name + data
        body.append(local)
        directory.append(struct.pack("<4s6H3L5H2L", b"PK\x01\x02", 20, 20, flags, method, 0,
                                     0, crc, len(data), size, len(name), 0, 0, 0, 0,
                                     entry.get("external_attr", 0), offset) + name)
        offset += len(local)
    count = len(entries)
    directory = b"".join(directory)
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, count, count, len(directory),
                      offset, len(comment)) + comment
    Path(path).write_bytes(b"".join(body) + directory + end)
    return Path(path)


def _replace(text, old, new):
    assert old in text, old
    return text.replace(old, new)


def _nested(depth):
    return "[" * depth + "]" * depth


def _with(change):
    data = valid_preset()
    change(data)
    return json.dumps(data)


def _set(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return change


def malformed_files(folder):
    """Write one malformed preset file of each kind into ``folder``: [(kind, path)]. Each
    must be left out of the library with an error naming it; none may stop the rest."""
    folder = Path(folder)
    made = []

    def text(kind, name, content, encoding="utf-8"):
        path = folder / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode(encoding))
        made.append((kind, path))

    valid = json.dumps(valid_preset())
    text("400-digit number", "n400.json",
         _replace(valid, '"optical_depth": 3.0', '"optical_depth": ' + "9" * 400))
    text("5000-digit number", "n5000.json",
         _replace(valid, '"optical_depth": 3.0', '"optical_depth": ' + "9" * 5000))
    text("5000-digit float", "f5000.json",
         _replace(valid, '"optical_depth": 3.0', '"optical_depth": 1' + "0" * 5000 + ".0"))
    text("100 000-deep lists", "deep_list.json", _nested(100000))
    text("100 000-deep objects", "deep_object.json", '{"a":' * 100000 + "1" + "}" * 100000)
    text("deep inside a valid preset", "deep_inside.json",
         _replace(valid, '"tags": [', '"tags": [' + _nested(40) + ","))
    text("latin-1 bytes", "latin1.json", _replace(valid, '"Fine"', '"Fumée"'), "latin-1")
    text("UTF-16", "utf16.json", valid, "utf-16")
    text("UTF-32", "utf32.json", valid, "utf-32")
    text("generator name a list", "gen_list.json", _with(_set(["generator", "name"], ["x"])))
    text("generator name an object", "gen_dict.json",
         _with(_set(["generator", "name"], {"a": 1})))
    text("generator parameters a list", "gen_params.json",
         _with(_set(["generator", "parameters"], [1, 2])))
    text("empty file", "empty.json", "")
    text("null", "null.json", "null")
    text("a string", "string.json", '"preset"')
    text("an array", "array.json", "[1, 2, 3]")
    text("NaN literal", "nan.json", _replace(valid, '"optical_depth": 3.0', '"optical_depth": NaN'))
    text("Infinity literal", "inf.json",
         _replace(valid, '"optical_depth": 3.0', '"optical_depth": Infinity'))
    text("1e400", "e400.json", _replace(valid, '"optical_depth": 3.0', '"optical_depth": 1e400'))
    text("-1e400", "e400neg.json",
         _replace(valid, '"anisotropy": 0.2', '"anisotropy": -1e400'))
    text("name with a newline", "newline.json", _with(_set(["name"], "Fine\nrm -rf")))
    text("name with a bidi override", "bidi.json", _with(_set(["name"], "Fine\u202eexe.gpj")))
    text("name of 10 000 characters", "long_name.json", _with(_set(["name"], "F" * 10000)))
    text("blank name", "blank.json", _with(_set(["name"], "   ")))
    text("NUL in the description", "nul.json", _with(_set(["description"], "a\u0000b")))
    text("zero-width joiner in a tag", "zwj.json", _with(_set(["tags"], ["fi\u200dre"])))
    text("lone surrogate in the name", "surrogate.json",
         _replace(valid, '"name": "Fine"', '"name": "\\ud800"'))
    text("33 ramp stops", "stops33.json", _with(_set(["look", "ramp"], {
        "positions": [i / 32 for i in range(33)], "colours": [[1, 1, 1, 0.5]] * 33})))
    text("10 000 ramp stops", "stops10000.json", _with(_set(["look", "ramp"], {
        "positions": [i / 9999 for i in range(10000)], "colours": [[1, 1, 1, 0.5]] * 10000})))
    text("ramp positions strings", "pos_strings.json", _with(_set(["look", "ramp"], {
        "positions": ["0", "1"], "colours": [[1, 1, 1, 0.5]] * 2})))
    text("ramp colour nested", "colour_nested.json", _with(_set(["look", "ramp"], {
        "positions": [0, 1], "colours": [[[1], 1, 1, 0.5]] * 2})))
    text("ramp position 1e308", "pos_huge.json", _with(_set(["look", "ramp"], {
        "positions": [0, 1e308], "colours": [[1, 1, 1, 0.5]] * 2})))
    text("id with a path", "traversal.json", _with(_set(["id"], "../../evil")))
    text("a factory preset's id", "shadow.json", _with(_set(["id"], "fire.campfire")))
    text("the id of another user file", "zz_duplicate.json",
         _with(_set(["id"], "user.aa_original")))
    (folder / "aa_original.json").write_text(_with(_set(["id"], "user.aa_original")))
    text("1000 isosurfaces", "iso1000.json", _with(_set(["isosurfaces"], [
        {"value": 0.5, "colour": [1, 1, 1], "opacity": 0.5}] * 1000)))
    text("schema version of 30 digits", "schema30.json",
         _replace(valid, '"schema_version": 1', '"schema_version": ' + "1" * 30))
    text("schema version a float", "schema_float.json",
         _replace(valid, '"schema_version": 1', '"schema_version": 1e10'))
    text("boolean for a number", "bool.json",
         _with(_set(["render", "sampling_rate"], True)))
    text("1000 tags", "tags1000.json", _with(_set(["tags"], ["t"] * 1000)))
    text("negative seed", "seed.json", _with(_set(["generator", "seed"], -1)))
    text("truncated JSON", "truncated.json", valid[: len(valid) // 2])
    text("trailing garbage", "trailing.json", valid + " }{")
    text("raw control byte in a string", "control.json",
         _replace(valid, '"Fine"', '"Fi\x01ne"'))
    text("look not an object", "look.json", _with(_set(["look"], 12345)))
    text("emission ramp of 33 stops", "emission33.json", _with(_set(["look", "emission"], {
        "grid": "flame", "strength": 1.0, "ramp": {
            "positions": [i / 32 for i in range(33)], "colours": [[1, 1, 1, 0]] * 33}})))
    text("grid name with a newline", "grid.json", _with(_set(["look", "emission"], {
        "grid": "fl\name", "strength": 1.0, "blackbody": {"kelvin": [1000, 2000]}})))
    text("over 256 KiB", "big.json", valid[:-1] + " " * (300 * 1024) + "}")
    sparse = folder / "sparse.json"
    with open(sparse, "wb") as stream:
        stream.truncate(2 * 1024 ** 3)                  # 2 GiB, no blocks: never read
    made.append(("2 GiB sparse file", sparse))
    os.symlink(folder / "gone.json", folder / "broken_link.json")
    made.append(("broken symlink", folder / "broken_link.json"))
    os.symlink("/dev/zero", folder / "dev_zero.json")
    made.append(("link to /dev/zero", folder / "dev_zero.json"))
    os.mkfifo(folder / "fifo.json")
    made.append(("named pipe", folder / "fifo.json"))
    (folder / "folder.json").mkdir()                  # a folder: looked into, not read
    os.symlink("/", folder / "root")                   # a link to a folder: not followed
    return made


def hostile_packs(folder):
    """Write hostile preset packs into ``folder``: [(kind, path, expected message)]. Each
    must be refused (naming the pack) without writing anything anywhere; all but the
    factory hijack (a valid pack, refused by the import) already by ``read_pack``."""
    folder = Path(folder)
    fine = json.dumps(valid_preset()).encode()
    packs = []

    def pack(kind, name, entries, expected, comment=b""):
        packs.append((kind, raw_zip(folder / name, entries, comment), expected))

    pack("1 MiB inflating to 1 GiB", "bomb.zip",
         [{"name": "user.bomb.json", "data": bomb_stream(1024), "size": 1024 ** 3}],
         "declares 1073741824 bytes")
    pack("declares 2 KiB, inflates to 1 GiB", "liar.zip",
         [{"name": "user.liar.json", "data": bomb_stream(1024), "size": 2048}],
         "inflates beyond the 2048 bytes it declares")
    empty = deflate(b"{}")
    pack("60 000 members", "members.zip",
         [{"name": f"user.m{i}.json", "data": empty, "crc": zlib.crc32(b"{}"), "size": 2}
          for i in range(60000)], "has 60000 members")
    pack("path traversal", "traversal.zip",
         [{"name": "../../outside.json", "plain": fine}], "at its top level")
    pack("absolute path", "absolute.zip",
         [{"name": str(folder.parent / "absolute.json"), "plain": fine}], "at its top level")
    pack("a folder in the pack", "nested.zip",
         [{"name": "presets/user.fine.json", "plain": fine}], "at its top level")
    pack("backslash path", "backslash.zip",
         [{"name": "..\\..\\user.fine.json", "plain": fine}], "at its top level")
    pack("two members of one name", "twice.zip",
         [{"name": "user.fine.json", "plain": fine}] * 2, "two members of this name")
    pack("member name and id differ", "mismatch.zip",
         [{"name": "user.other.json", "plain": fine}], "does not match")
    pack("encrypted member", "encrypted.zip",
         [{"name": "user.fine.json", "plain": fine, "flags": 1}], "encrypted")
    pack("bzip2 member", "bzip2.zip",
         [{"name": "user.fine.json", "data": fine, "method": 12, "size": len(fine)}],
         "compression method 12")
    ihdr = struct.pack(">2L5B", 60000, 60000, 8, 6, 0, 0, 0)
    png = (b"\x89PNG\r\n\x1a\n" + struct.pack(">L", 13) + b"IHDR" + ihdr
           + struct.pack(">L", zlib.crc32(b"IHDR" + ihdr)))
    pack("thumbnail declaring 60000x60000", "png_bomb.zip",
         [{"name": "user.fine.json", "plain": fine}, {"name": "user.fine.png", "plain": png}],
         "60000x60000 pixels")
    pack("script as a thumbnail", "script.zip",
         [{"name": "user.fine.json", "plain": fine},
          {"name": "user.fine.png", "plain": b"import os; os.remove('/')"}], "not a PNG")
    pack("symlink member", "symlink.zip",
         [{"name": "user.fine.json", "plain": b"/etc/passwd",
           "external_attr": (0o120777 << 16)}], "not JSON")
    pack("one bad member among good ones", "mixed.zip",
         [{"name": "user.fine.json", "plain": fine},
          {"name": "user.bad.json", "plain": fine.replace(b'"Fine"', b'"F\\u202eine"')
           .replace(b'"user.fine"', b'"user.bad"')}], "user.bad.json: name")
    pack("a factory preset's id with another look", "hijack.zip",
         [{"name": "fire.campfire.json",
           "plain": json.dumps(dict(valid_preset(), id="fire.campfire")).encode()}],
         "a factory preset has this id")
    (folder / "noise.zip").write_bytes(os.urandom(4096))
    packs.append(("random bytes", folder / "noise.zip", "not a zip"))
    good = raw_zip(folder / "good.zip", [{"name": "user.fine.json", "plain": fine}])
    (folder / "truncated.zip").write_bytes(good.read_bytes()[:-30])
    good.unlink()
    packs.append(("truncated zip", folder / "truncated.zip", "not a zip"))
    with open(folder / "huge.zip", "wb") as stream:
        stream.truncate(64 * 1024 ** 2)
    packs.append(("64 MiB pack", folder / "huge.zip", "a preset pack holds at most"))
    return packs

# SPDX-License-Identifier: GPL-3.0-or-later
"""Preset packs (.zip) from strangers, checked before anything is inflated (bpy-free).

A pack (``read_pack``) is checked from its zip directory before anything is inflated: its
size, member count, member names (``<id>.json`` / ``<id>.png`` at the top level: no paths)
and declared sizes; members are read with a cap and refused when they inflate beyond what
they declare. Each member is then read as a file is (``core.preset_files``). Any failure is
a ``PresetError`` naming the pack and the member; nothing of a refused pack is returned.
"""

from __future__ import annotations

import os
import re
import stat
import struct
import zipfile
import zlib
from pathlib import Path

from .preset_files import MAX_FILE_BYTES, MAX_THUMBNAIL_BYTES, parse_preset, thumbnail_problem
from .presets import ID_PATTERN, PresetError
from .ramp_stops import show

__all__ = ["read_pack"]

MAX_PACK_BYTES = 16 * 1024 * 1024
MAX_PACK_MEMBERS = 256
MAX_PACK_INFLATED = 64 * 1024 * 1024
MAX_DIRECTORY_ENTRY = 1024           # bytes of one member's zip directory record, generously

# a member's name: a preset id (ID_PATTERN) and .json or .png, nothing else
_MEMBER = re.compile(f"^(?P<id>{ID_PATTERN.pattern[1:-1]})\\.(?P<ext>json|png)$")


def _directory_entries(stream):
    """(member count, directory bytes) the zip's end record declares (read before zipfile
    parses the central directory, so a pack of a million members costs nothing), None when
    there is no end record."""
    stream.seek(0, os.SEEK_END)
    size = stream.tell()
    stream.seek(max(0, size - 65557))          # the record, after at most a 64 KiB comment
    tail = stream.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        return None
    _sig, _disk, _cd_disk, _on_disk, total, cd_size, _cd_offset, _comment = \
        struct.unpack("<4s4H2LH", tail[at:at + 22])
    return total, cd_size


def _member_bytes(stream, member, source, pack_path):
    """The bytes of ``member`` inflated here with a cap at its declared size (zipfile only
    parses the directory): one that inflates beyond the size it declares, or to less, or
    fails its checksum, is refused; at most the declared size plus one byte is inflated."""
    stream.seek(member.header_offset)
    header = stream.read(30)
    if len(header) != 30 or header[:4] != b"PK\x03\x04":
        raise PresetError(f"{source}: its local header is missing", pack_path)
    name_length, extra_length = struct.unpack("<2H", header[26:30])
    stream.seek(member.header_offset + 30 + name_length + extra_length)
    raw = stream.read(member.compress_size)          # at most the pack's size
    if len(raw) != member.compress_size:
        raise PresetError(f"{source}: the pack is cut short", pack_path)
    if member.compress_type == zipfile.ZIP_STORED:
        data = raw
    else:
        inflater = zlib.decompressobj(-15)
        data = inflater.decompress(raw, member.file_size + 1)
        if len(data) > member.file_size or inflater.unconsumed_tail or not inflater.eof:
            raise PresetError(f"{source}: inflates beyond the {member.file_size} bytes it "
                              "declares", pack_path)
    if len(data) != member.file_size:
        raise PresetError(f"{source}: holds {len(data)} bytes, not the {member.file_size} it "
                          "declares", pack_path)
    if zlib.crc32(data) != member.CRC:
        raise PresetError(f"{source}: fails its checksum (a damaged pack)", pack_path)
    return data


def read_pack(path):
    """([preset], {id: thumbnail PNG bytes}) of the preset pack (a .zip) at ``path``, every
    preset validated; PresetError naming the pack (and the member) otherwise. Checked from
    the zip directory before anything is inflated: the pack's size (MAX_PACK_BYTES), its
    member count (MAX_PACK_MEMBERS), member names (``<id>.json`` and ``<id>.png`` at the top
    level, each once: no folders, no ``..``), methods (stored or deflated, unencrypted) and
    declared sizes (MAX_FILE_BYTES a preset, MAX_THUMBNAIL_BYTES a thumbnail,
    MAX_PACK_INFLATED in all). A member is inflated with a cap at its declared size
    (``_member_bytes``): one that inflates beyond it is cut off there and refuses the pack."""
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as error:
        raise PresetError(f"{path}: cannot be read: {error.strerror or error}", path) from None
    if not stat.S_ISREG(info.st_mode):
        raise PresetError(f"{path}: not a plain file", path)
    if info.st_size > MAX_PACK_BYTES:
        raise PresetError(f"{path}: is {info.st_size} bytes; a preset pack holds at most "
                          f"{MAX_PACK_BYTES}", path)
    presets, thumbnails = [], {}
    try:
        with open(path, "rb") as stream:
            declared = _directory_entries(stream)
            if declared is None:
                raise PresetError(f"{path}: not a preset pack (not a zip file)", path)
            entries, directory_bytes = declared
            if entries > MAX_PACK_MEMBERS:
                raise PresetError(f"{path}: has {entries} members; a pack holds at most "
                                  f"{MAX_PACK_MEMBERS}", path)
            if directory_bytes > MAX_PACK_MEMBERS * MAX_DIRECTORY_ENTRY:
                raise PresetError(f"{path}: its zip directory is {directory_bytes} bytes, "
                                  f"more than {MAX_PACK_MEMBERS} members need", path)
            stream.seek(0)
            with zipfile.ZipFile(stream) as pack:
                members = pack.infolist()
                if len(members) > MAX_PACK_MEMBERS:
                    raise PresetError(f"{path}: has {len(members)} members; a pack holds at "
                                      f"most {MAX_PACK_MEMBERS}", path)
                names, total = set(), 0
                for member in members:
                    source = f"{path}:{show(member.filename, 80)}"
                    match = _MEMBER.match(member.filename)
                    if match is None:
                        raise PresetError(f"{source}: a pack holds only <id>.json presets "
                                          "and <id>.png thumbnails, at its top level", path)
                    if member.filename in names:
                        raise PresetError(f"{source}: two members of this name", path)
                    names.add(member.filename)
                    if member.flag_bits & 0x1:
                        raise PresetError(f"{source}: encrypted", path)
                    if member.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                        raise PresetError(f"{source}: compression method "
                                          f"{member.compress_type} (stored or deflated only)",
                                          path)
                    limit = (MAX_FILE_BYTES if match["ext"] == "json"
                             else MAX_THUMBNAIL_BYTES)
                    if member.file_size > limit:
                        raise PresetError(f"{source}: declares {member.file_size} bytes; at "
                                          f"most {limit}", path)
                    total += member.file_size
                    if total > MAX_PACK_INFLATED:
                        raise PresetError(f"{path}: inflates to over {MAX_PACK_INFLATED} "
                                          "bytes", path)
                for member in members:
                    source = f"{path}:{member.filename}"
                    data = _member_bytes(stream, member, source, path)
                    pid, ext = _MEMBER.match(member.filename).group("id", "ext")
                    if ext == "png":
                        problem = thumbnail_problem(data)
                        if problem is not None:
                            raise PresetError(f"{source}: {problem}", path)
                        thumbnails[pid] = data
                        continue
                    preset = parse_preset(data, source)
                    if preset["id"] != pid:
                        raise PresetError(f"{source}: id {preset['id']!r} does not match the "
                                          f"member's name ({pid}.json)", path)
                    presets.append(preset)
    except PresetError:
        raise
    except (OSError, EOFError, RuntimeError, NotImplementedError, ValueError,
            zipfile.BadZipFile, zipfile.LargeZipFile) as error:
        raise PresetError(f"{path}: not a readable preset pack: {error}", path) from None
    except Exception as error:   # noqa: BLE001 - zlib.error and whatever a hostile zip raises
        raise PresetError(f"{path}: not a readable preset pack: {type(error).__name__}: "
                          f"{error}", path) from None
    orphans = sorted(set(thumbnails) - {preset["id"] for preset in presets})
    if orphans:
        raise PresetError(f"{path}:{orphans[0]}.png: a thumbnail of no preset in the pack",
                          path)
    return presets, thumbnails

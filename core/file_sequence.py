# SPDX-License-Identifier: GPL-3.0-or-later
"""Numbered file sequences (``smoke_0001.vdb`` …, image slices), bpy-free.

A sequence is the contiguous run of files next to the chosen one with the same prefix,
suffix, extension (case-insensitive) and number of digits. Blender plays a Volume sequence
by putting the frame's number in place of the file's (``frame_offset`` shifts it); with the
CLIP mode the importer sets, frames outside the run draw nothing, as in Blender.
"""

import os
import re


def natural_key(name):
    """Sort key that orders ``slice_2`` before ``slice_10``."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t.lower())
            for t in re.split(r"(\d+)", os.path.basename(name)) if t]


def frame_parts(path):
    """(directory, prefix, digits, suffix, ext) when the file stem contains a number (the last
    one is the frame), else None."""
    directory, base = os.path.split(path)
    stem, ext = os.path.splitext(base)
    m = re.fullmatch(r"(.*?)(\d+)(\D*)", stem)
    if not m:
        return None
    return directory, m.group(1), m.group(2), m.group(3), ext


def display_name(path, strip_frame=False):
    """A name for what ``path`` holds: the file or folder name without extension; with
    ``strip_frame`` a numbered file's name without its frame number and the separators
    before it (``smoke_0042.vdb`` -> ``smoke``), kept whole when nothing else is left.
    ``"Volume"`` when the name is empty."""
    base = os.path.basename(os.path.normpath(path))
    if not os.path.isdir(path):
        base = os.path.splitext(base)[0]
    parts = frame_parts(path) if strip_frame else None
    if parts is not None:
        trimmed = parts[1].rstrip("_.- ")
        if trimmed:
            base = trimmed
    return base or "Volume"

def numbered_path(path, number):
    """``path`` with its frame number (the last run of digits) replaced by ``number``, padded
    to the same width; ``path`` itself when it has no number."""
    parts = frame_parts(path)
    if parts is None:
        return path
    directory, prefix, digits, suffix, ext = parts
    return os.path.join(directory, prefix + str(number).zfill(len(digits)) + suffix + ext)


def played_paths(path, is_sequence, frame_duration, frame_offset):
    """Every file a Blender Volume with this ``filepath`` plays over the whole timeline: the
    file itself and, for a sequence, the numbers ``frame_offset + 1`` … ``frame_offset +
    frame_duration`` in its place (Blender's rule: each of the clip, extend, repeat and
    ping-pong modes maps every scene frame into that run; ``blender.volume_source
    .sequence_frame`` says which). Numbers below 0 are not files. Whether they exist is not
    checked: a missing frame is still one the volume plays."""
    paths = [path]
    if is_sequence and frame_parts(path) is not None:
        for number in range(frame_offset + 1, frame_offset + max(0, frame_duration) + 1):
            if number >= 0:
                candidate = numbered_path(path, number)
                if candidate != path:
                    paths.append(candidate)
    return paths


def _numbered_files(path):
    parts = frame_parts(path)
    if parts is None:
        return None
    directory, prefix, digits, suffix, ext = parts
    pattern = re.compile(re.escape(prefix) + r"(\d{%d})" % len(digits) + re.escape(suffix)
                         + re.escape(ext), re.IGNORECASE)
    try:
        names = os.listdir(directory or ".")
    except OSError:
        return None
    frames = {}
    for name in names:
        m = pattern.fullmatch(name)
        if m:
            frames[int(m.group(1))] = os.path.join(directory, name)
    return frames if int(digits) in frames else None


def frame_sequence(path):
    """The contiguous run of numbered files around ``path``: ``(first_frame, [paths])``, or
    ``(None, [path])`` for a file without a number or without neighbours."""
    frames = _numbered_files(path)
    if frames is None:
        return None, [path]
    frame = int(frame_parts(path)[2])
    first = last = frame
    while first - 1 in frames:
        first -= 1
    while last + 1 in frames:
        last += 1
    if first == last:
        return None, [path]
    return first, [frames[f] for f in range(first, last + 1)]


def frame_span(path):
    """The whole numbered sequence ``path`` belongs to, gaps included:
    ``(first, last, {frame: path}, [gap frames])``, or None when it has no numbered
    neighbour."""
    frames = _numbered_files(path)
    if frames is None or len(frames) < 2:
        return None
    first, last = min(frames), max(frames)
    gaps = [f for f in range(first, last + 1) if f not in frames]
    return first, last, frames, gaps

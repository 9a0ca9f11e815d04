# SPDX-License-Identifier: GPL-3.0-or-later
"""Which reader reads which file: the formats by name and file extension, and
:func:`read_volume`, the one dispatcher. A new format is a module with a reader and one
:class:`VolumeFormat` entry here."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

from .common import VolumeFile, VolumeReadError
from .npy import read_npy
from .nrrd import read_nrrd
from .raw import read_raw


@dataclass(frozen=True)
class VolumeFormat:
    """name: the format's key in :data:`READERS`; label: how messages name it; extensions:
    lower case, with the dot; reader: ``reader(path, **options) -> VolumeFile``; required:
    options the file cannot supply itself (a RAW file has no header)."""

    name: str
    label: str
    extensions: tuple
    reader: Callable[..., VolumeFile]
    required: tuple = ()


FORMATS = (
    VolumeFormat("npy", "NumPy", (".npy",), read_npy),
    VolumeFormat("raw", "RAW", (".raw",), read_raw, required=("shape", "dtype")),
    VolumeFormat("nrrd", "NRRD", (".nrrd", ".nhdr"), read_nrrd),
)
#: Format name -> :class:`VolumeFormat`.
FORMATS_BY_NAME = {f.name: f for f in FORMATS}
#: Format name -> reader function.
READERS = {f.name: f.reader for f in FORMATS}
#: File extension (lower case, with the dot) -> format name.
EXTENSIONS = {ext: f.name for f in FORMATS for ext in f.extensions}
#: File extensions :func:`read_volume` dispatches on (lower case, with the dot).
SUPPORTED_EXTENSIONS = tuple(EXTENSIONS)


def format_of(path):
    """The format name for ``path``'s extension (case-insensitive), or None."""
    return EXTENSIONS.get(os.path.splitext(os.fspath(path))[1].lower())


def read_volume(path, **options) -> VolumeFile:
    """Read a volume file, dispatching on its extension (case-insensitive).

    ``.npy`` -> :func:`read_npy`, ``.raw`` -> :func:`read_raw` (``shape`` and ``dtype`` are
    required options), ``.nrrd`` / ``.nhdr`` -> :func:`read_nrrd`. ``options`` are passed to
    the reader (an option the reader does not take is a ``TypeError``).
    """
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    name = EXTENSIONS.get(ext)
    if name is None:
        raise VolumeReadError(
            p, f"unsupported file type {ext or '(no extension)'!r}; supported: "
               f"{', '.join(SUPPORTED_EXTENSIONS)}")
    fmt = FORMATS_BY_NAME[name]
    missing = [k for k in fmt.required if k not in options]
    if missing:
        raise VolumeReadError(p, f"a {fmt.label} file needs {' and '.join(missing)} "
                                 "(no header to read them from)")
    return fmt.reader(p, **options)

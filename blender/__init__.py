# SPDX-License-Identifier: GPL-3.0-or-later
"""Conversions between Blender data and the bpy-free core, and the extension's own files."""

from . import tables, volume_files


def register():
    volume_files.register()
    tables.register()


def unregister():
    tables.unregister()
    volume_files.unregister()

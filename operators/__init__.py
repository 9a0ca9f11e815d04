# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: enable a volume, read its range, isosurface list, table bake and EXR export, matching
material, the files volumes play (clean-up, packing for a farm), File > Import, and the
effects library (bpy layer, kept thin)."""

from . import volume_ops
from . import volume_files
from . import import_volume
from . import effects

_modules = [volume_ops, volume_files, import_volume, effects]


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()

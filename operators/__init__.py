# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: enable a volume, read its range, isosurface list, table bake and EXR export, matching
material, file clean-up, File > Import, and the effects library (bpy layer, kept thin)."""

from . import volume_ops
from . import import_volume
from . import effects

_modules = [volume_ops, import_volume, effects]


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()

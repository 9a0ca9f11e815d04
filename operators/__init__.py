# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: import, bake, export, add effect, isosurface list (bpy layer, kept thin)."""

from . import volume_ops
from . import import_volume

_modules = [volume_ops, import_volume]


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()

# SPDX-License-Identifier: GPL-3.0-or-later
"""The 3D viewport's N-panel (Volumes tab) and its isosurface list; the import file handler lives
with its operator in operators/import_volume.py."""

from . import panel

_modules = [panel]


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()

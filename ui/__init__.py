# SPDX-License-Identifier: GPL-3.0-or-later
"""N-panel, UI lists, preset menus, file handler."""

from . import panel

_modules = [panel]


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()

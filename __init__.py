# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-Integrated Volumes: registration only; everything else lives in the sub-packages."""

from . import properties, renderer, operators, ui

# Order matters: properties before the classes that point at them, UI last.
_modules = (properties, renderer, operators, ui)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()

# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-Integrated Volumes: registration only; everything else lives in the sub-packages.

The sub-packages are imported inside register() so that importing this package has no side
effects (test runners and tools may import it under another name)."""


def _modules():
    from . import blender, properties, renderer, operators, ui
    # Order matters: properties before the classes that point at them, UI last.
    return (properties, blender, renderer, operators, ui)


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()

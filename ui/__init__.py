# SPDX-License-Identifier: GPL-3.0-or-later
"""N-panel, UI lists, preset menus, file handler."""
import bpy

classes = ()

register, unregister = bpy.utils.register_classes_factory(classes)

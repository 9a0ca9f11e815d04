# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: import, bake, export, add effect, isosurface list (bpy layer, kept thin)."""
import bpy

classes = ()

register, unregister = bpy.utils.register_classes_factory(classes)

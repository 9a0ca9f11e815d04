# SPDX-License-Identifier: GPL-3.0-or-later
"""Settings stored on Blender data (``volume.piv``)."""

import bpy

classes = ()

register, unregister = bpy.utils.register_classes_factory(classes)

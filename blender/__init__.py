# SPDX-License-Identifier: GPL-3.0-or-later
"""Conversions between Blender data and the bpy-free core."""

# SPDX-License-Identifier: GPL-3.0-or-later
"""GPU drawing: render engine, viewport draw handler and the per-volume GPU textures."""

from . import engine, viewport


def register():
    engine.register()
    viewport.register()


def unregister():
    viewport.unregister()
    engine.unregister()

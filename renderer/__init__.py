# SPDX-License-Identifier: GPL-3.0-or-later
"""GPU drawing: render engine, viewport draw handler, GPU resource caches."""

from . import engine


def register():
    engine.register()


def unregister():
    engine.unregister()

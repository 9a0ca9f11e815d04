# SPDX-License-Identifier: GPL-3.0-or-later
"""Camera set-up and the per-frame loop over visible volumes, shared by viewport and render."""


def draw_for_render(engine, depsgraph, width, height):
    """Draw every visible volume of ``depsgraph`` for the scene camera into the bound target."""
    # The volume drawing core is added by the renderer work; the skeleton draws the clear only.
    return None

# SPDX-License-Identifier: GPL-3.0-or-later
"""A curved ramp at high extinction, as an artist sets it: the knot budget keeps it to
~1000 knots (was 12 289), the panel states what that cost, and the picture is the one the
unlimited ramp gives (CPU reference of both, same camera)."""

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

EASE4 = ([0.0, 0.3, 0.7, 1.0],
         [(0.0, 0.0, 0.0, 0.0), (1.0, 0.5, 0.2, 0.6), (0.2, 0.4, 1.0, 0.1), (1.0, 1.0, 1.0, 1.0)])


def test_a_knot_limited_ramp_says_so_and_draws_the_unlimited_picture(addon):
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    from preintegrated_volumes.core.reference import render_reference
    from preintegrated_volumes.core.colorramp import MAX_KNOT_INTERVALS
    from preintegrated_volumes.core.transfer import TransferFunction
    from test_ui import draw_all_panels
    x, y, z = np.meshgrid(*(np.linspace(-1.0, 1.0, 12),) * 3, indexing="ij")
    field = np.clip(1.0 - np.sqrt(x * x + y * y + z * z), 0.0, 1.0).astype(np.float32)
    obj = rh.add_volume(field, voxel_size=0.2, ramp=(*EASE4, "EASE"), extinction=1e4)
    bpy.context.view_layer.objects.active = obj
    tf = volume_transfer_function(obj.data)
    assert tf.knot_limited and tf.knots.size - 1 <= MAX_KNOT_INTERVALS
    labels = [text for kind, text in draw_all_panels(bpy.context) if kind == "label"]
    assert any("interval limit" in t and f"{tf.optical_depth_error:.1e}" in t
               for t in labels), labels
    rh.place_camera((0.3, -5.0, 0.4), lens=50)
    pixels, camera = rh.render(24, 24)      # F12 renders (planning and bake bounded)
    assert pixels[..., 3].max() > 0.9
    unlimited = TransferFunction.from_ramp(*EASE4, "EASE", extinction=1e4,
                                           max_intervals=None)
    assert unlimited.knots.size == 12289
    from preintegrated_volumes.blender.volume_source import load_object_data
    from preintegrated_volumes.core.volume import VolumeGrid
    data = load_object_data(obj)
    grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size,
                      object_matrix=data.centred_matrix(np.array(obj.matrix_world)))
    limited_image = render_reference(grid, tf, camera)
    unlimited_image = render_reference(grid, unlimited, camera)
    from preintegrated_volumes.core import metrics
    # What the budget changes is far below what the renderer's own table and sampling do at
    # this extinction (measured: RMSE 4.9e-6 against 7.6e-4; the largest pixel change 1.2e-2
    # where a ray grazes the opaque edge).
    budget_effect = metrics.rmse(limited_image, unlimited_image)
    renderer_error = metrics.rmse(pixels, unlimited_image)
    assert budget_effect <= 1e-4 and budget_effect <= 0.05 * renderer_error

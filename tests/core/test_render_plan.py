# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-frame geometry (core/render_plan.py), bpy-free: camera-independent table ranges and
the ray caster's midpoint split."""

import math

import numpy as np
import pytest

from preintegrated_volumes.core import render_plan
from preintegrated_volumes.core.camera import Camera

BOX_MIN, BOX_SIZE, VOXEL = (-1.0, -1.0, -1.0), (2.0, 2.0, 2.0), (0.125, 0.125, 0.125)


def _camera():
    return Camera.perspective((0.3, -4.5, 0.8), (0, 0, 0), (0, 0, 1), 40.0, 64, 64)


def _plan(**kwargs):
    return render_plan.plan_frame("RAYCAST", _camera(), np.eye(4), BOX_MIN, BOX_SIZE, VOXEL,
                                  1.0, "VOXEL_PLANES", **kwargs)


def test_split_plan_serves_half_lengths_and_keeps_the_planes():
    """The split ray caster looks up only half segments: the table range is halved; planes,
    spacing and the loop bound are those of the unsplit plan."""
    whole, split = _plan(), _plan(split=True)
    assert not whole.split and split.split
    np.testing.assert_allclose(split.table_range, 0.5 * np.array(whole.table_range))
    assert (split.slab_plane, split.slab_spacing, split.max_segments) == \
        (whole.slab_plane, whole.slab_spacing, whole.max_segments)
    assert math.isclose(whole.table_range[0], 0.125)
    assert math.isclose(whole.table_range[1], 0.125 * render_plan.OBJECT_SLAB_MAX_STRETCH)


@pytest.mark.parametrize("technique, samples", [("RAYCAST", "RAY"), ("RAYCAST", "VOXEL_PLANES"),
                                                ("VIEW_SLABS", "RAY"),
                                                ("OBJECT_SLABS", "RAY")])
def test_table_range_does_not_depend_on_the_camera(technique, samples):
    """Zoom, another lens, another aspect or another view never change the stack."""
    cameras = [Camera.perspective((0.3, -4.5, 0.8), (0, 0, 0), (0, 0, 1), fov, w, h)
               for fov, w, h in ((40.0, 64, 64), (65.0, 64, 64), (40.0, 160, 90))]
    cameras.append(Camera.perspective((4.0, 1.0, -2.0), (0, 0, 0), (0, 0, 1), 30.0, 64, 64))
    rotated = np.eye(4)
    rotated[:3, :3] = [[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]]
    for matrix in (np.eye(4), rotated):
        ranges = {render_plan.plan_frame(technique, c, matrix, BOX_MIN, BOX_SIZE, VOXEL, 1.0,
                                         samples).table_range for c in cameras}
        assert len(ranges) == 1


def test_anisotropic_voxels_span_both_spacings():
    """Object-aligned stacks pick the axis facing the view, so the range covers the smallest
    and the largest plane spacing (stretched) whichever axis is chosen."""
    first, last = render_plan.table_range("OBJECT_SLABS", np.eye(4), (0.1, 0.2, 0.4), 2.0)
    assert math.isclose(first, 0.05) and math.isclose(last, 0.2 * render_plan.OBJECT_SLAB_MAX_STRETCH)
    with pytest.raises(ValueError):
        render_plan.table_range("SLABS", np.eye(4), (0.1, 0.1, 0.1))


def test_fixed_steps_and_slabs_never_split():
    camera = _camera()
    fixed = render_plan.plan_frame("RAYCAST", camera, np.eye(4), BOX_MIN, BOX_SIZE, VOXEL,
                                   1.0, "RAY", split=True)
    slabs = render_plan.plan_frame("OBJECT_SLABS", camera, np.eye(4), BOX_MIN, BOX_SIZE,
                                   VOXEL, 1.0, "VOXEL_PLANES", split=True)
    assert not fixed.split and not slabs.split
    assert slabs.table_range[0] == pytest.approx(0.125)
    assert fixed.table_range == (0.125, 0.125)


@pytest.mark.parametrize("args, expected", [
    (("RAYCAST", "VOXEL_PLANES", "PRE_INTEGRATED", "DVR", True), True),
    (("RAYCAST", "VOXEL_PLANES", "PRE_INTEGRATED", "MIXED", True), True),
    (("RAYCAST", "VOXEL_PLANES", "PRE_INTEGRATED", "ISOSURFACES", True), False),
    (("RAYCAST", "VOXEL_PLANES", "PRE_INTEGRATED", "DVR", False), False),
    (("RAYCAST", "VOXEL_PLANES", "POST_CLASSIFIED", "DVR", True), False),
    (("RAYCAST", "RAY", "PRE_INTEGRATED", "DVR", True), False),
    (("OBJECT_SLABS", "VOXEL_PLANES", "PRE_INTEGRATED", "DVR", True), False),
])
def test_which_settings_split(args, expected):
    assert render_plan.splits_segments(*args) is expected

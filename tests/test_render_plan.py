"""Per-frame geometry (core/render_plan.py), bpy-free: the ray caster's midpoint split."""

import math

import numpy as np
import pytest

from core import render_plan
from core.camera import Camera

BOX_MIN, BOX_SIZE, VOXEL = (-1.0, -1.0, -1.0), (2.0, 2.0, 2.0), (0.125, 0.125, 0.125)


def _camera():
    return Camera.perspective((0.3, -4.5, 0.8), (0, 0, 0), (0, 0, 1), 40.0, 64, 64)


def _plan(**kwargs):
    return render_plan.plan_frame("RAYCAST", _camera(), np.eye(4), BOX_MIN, BOX_SIZE, VOXEL,
                                  1.0, "VOXEL_PLANES", **kwargs)


def test_split_plan_bakes_half_lengths_and_keeps_the_planes():
    """The split ray caster looks up only half segments: the same layer count over half
    the lengths; planes, spacing and the loop bound are those of the unsplit plan."""
    whole, split = _plan(), _plan(split=True)
    assert not whole.split and split.split
    np.testing.assert_allclose(split.table.lengths(), 0.5 * whole.table.lengths())
    assert split.table.count == whole.table.count
    assert (split.slab_plane, split.slab_spacing, split.max_segments) == \
        (whole.slab_plane, whole.slab_spacing, whole.max_segments)
    assert math.isclose(whole.table.first, 0.125)


def test_fixed_steps_and_slabs_never_split():
    camera = _camera()
    fixed = render_plan.plan_frame("RAYCAST", camera, np.eye(4), BOX_MIN, BOX_SIZE, VOXEL,
                                   1.0, "RAY", split=True)
    slabs = render_plan.plan_frame("OBJECT_SLABS", camera, np.eye(4), BOX_MIN, BOX_SIZE,
                                   VOXEL, 1.0, "VOXEL_PLANES", split=True)
    assert not fixed.split and not slabs.split
    assert slabs.table.first == pytest.approx(0.125)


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

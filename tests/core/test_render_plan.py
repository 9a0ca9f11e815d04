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


def test_overlap_groups_join_boxes_that_touch_through_a_chain():
    boxes = [((0, 0, 0), (1, 1, 1)), ((5, 5, 5), (6, 6, 6)), ((0.5, 0.5, 0.5), (2, 2, 2)),
             ((2, 0, 0), (3, 1, 1)), ((5.5, 9, 5), (6, 10, 6))]
    assert render_plan.overlap_groups(boxes) == [[0, 2, 3], [1], [4]]
    assert render_plan.overlap_groups([]) == []


def test_world_bounds_of_a_rotated_box():
    angle = math.pi / 4
    matrix = np.eye(4)
    matrix[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    matrix[:3, 3] = (1.0, 2.0, 3.0)
    lower, upper = render_plan.world_bounds(matrix, (-1, -1, -1), (2, 2, 2))
    np.testing.assert_allclose(lower, (1 - math.sqrt(2), 2 - math.sqrt(2), 2))
    np.testing.assert_allclose(upper, (1 + math.sqrt(2), 2 + math.sqrt(2), 4))


def test_overlapping_view_slabs_share_planes_and_interleave_slab_by_slab():
    """Two boxes of different voxel sizes: the finer spacing for both, planes at the same
    eye distances, each global slab drawn for every volume holding it before the next."""
    camera = _camera()
    coarse = np.eye(4)
    fine = np.eye(4)
    fine[:3, 3] = (0.3, 0.2, 0.1)
    spacing = render_plan.shared_slab_spacing([coarse, fine], [(0.25,) * 3, (0.1,) * 3],
                                              [1.0, 1.0])
    assert spacing == pytest.approx(0.1)
    plans = [render_plan.plan_frame("VIEW_SLABS", camera, m, BOX_MIN, (2.0, 2.0, 1.0), v,
                                    slab_spacing=spacing)
             for m, v in ((coarse, (0.25,) * 3), (fine, (0.1,) * 3))]
    for plan in plans:
        assert plan.slab_spacing == pytest.approx(0.1)
        k = plan.farthest_front / spacing
        assert abs(k - round(k)) < 1e-9                       # on the shared planes
    assert plans[0].table_range == render_plan.plan_frame(
        "VIEW_SLABS", camera, coarse, BOX_MIN, (2.0, 2.0, 1.0), (0.25,) * 3).table_range
    order = render_plan.interleaved_slabs(plans)
    assert len(order) == sum(p.slab_count for p in plans)
    globals_ = [k for k, _index, _member in order]
    assert globals_ == sorted(globals_, reverse=True)       # farthest first
    for member, plan in enumerate(plans):
        indices = [index for _k, index, m in order if m == member]
        assert indices == list(range(plan.slab_count))
    with pytest.raises(ValueError, match="share"):
        render_plan.interleaved_slabs([plans[0], render_plan.plan_frame(
            "VIEW_SLABS", camera, coarse, BOX_MIN, BOX_SIZE, (0.25,) * 3)])

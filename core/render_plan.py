# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-frame geometry of the three GPU techniques, bpy-free so it is testable with numpy.

Every technique integrates the same emission–absorption model along each pixel's ray; they
differ only in how the ray is cut into segments:

- ``RAYCAST``: fixed world length ``d`` from the box entry, the last segment shorter.
- ``VIEW_SLABS``: planes perpendicular to the camera's forward axis, ``d`` apart; a
  perspective ray crosses a slab over ``d / cos(theta)``.
- ``OBJECT_SLABS``: the object axis most parallel to the view, planes through voxel centres
  (``sampling_rate`` planes per voxel); rays cross a slab over ``spacing / cos(theta)``, up to
  ``sqrt(3)`` times the spacing when the volume is rotated.

Lengths that vary are served by a small stack of pre-integration tables over length
(``TableLengths``); the shader rescales the two nearest layers to the exact length with the
partial-segment rule and blends them. The range a stack covers (``table_range``) depends on
the volume and the technique, never on the camera: zooming, another lens or a resized
viewport re-bakes nothing. Lengths past the range's end (far off-axis perspective rays) are
rescaled from the last layer; ``core.table_plan`` measures the error of that rule.

Plane functions are given in object space, ``q(p) = dot(plane[:3], p) + plane[3]``, scaled so
that ``q`` is a world-space distance along the plane normal; slabs are numbered from the
farthest (drawn first, so premultiplied over-blending composites back to front).
"""

from dataclasses import dataclass
import math

import numpy as np

TECHNIQUES = ("OBJECT_SLABS", "VIEW_SLABS", "RAYCAST")

# Length ranges of the stacks, as multiples of the base length. Object-aligned slabs (and the
# ray caster's voxel planes) are crossed over at most sqrt(3) spacings by a ray towards the
# box centre when the best axis is chosen; 2 leaves room for perspective rays up to ~30 deg
# off that ray. View-aligned slabs: 1/cos of the ray's angle to the view axis, 1.5 covers
# 48 deg (a 24 mm lens's corners).
OBJECT_SLAB_MAX_STRETCH = 2.0
VIEW_SLAB_MAX_STRETCH = 1.5
# The layer spacing when a plan is drawn without a chosen stack (the CPU model of tests).
LAYER_STEP = 0.25


@dataclass(frozen=True)
class TableLengths:
    first: float     # length of layer 0 (world units)
    spacing: float   # length step between layers (0 with one layer)
    count: int

    def lengths(self):
        return self.first + self.spacing * np.arange(self.count)

    @classmethod
    def of(cls, lengths):
        """From ascending, evenly spaced lengths (a ``table_plan.TableChoice``'s)."""
        lengths = tuple(float(v) for v in lengths)
        spacing = lengths[1] - lengths[0] if len(lengths) > 1 else 0.0
        return cls(lengths[0], spacing, len(lengths))

    @classmethod
    def spanning(cls, first, last, step=LAYER_STEP):
        """Layers from ``first`` to ``last`` no more than ``step``·first apart."""
        if last <= first * (1.0 + 1e-6):
            return cls(first, 0.0, 1)
        count = int(math.ceil((last / first - 1.0) / step)) + 1
        return cls(first, (last - first) / (count - 1), count)


@dataclass(frozen=True)
class FramePlan:
    technique: str
    segment_length: float        # nominal d, world units
    table_range: tuple           # (first, last) segment lengths the table stack must serve
    slab_plane: tuple = (0.0, 0.0, 0.0, 0.0)
    farthest_front: float = 0.0  # q of the farthest slab's front plane
    slab_spacing: float = 0.0    # in q units (world distance)
    slab_count: int = 0          # instances to draw (0 for the ray caster)
    max_segments: int = 0        # loop bound for the ray caster
    split: bool = False          # ray caster: every segment integrated as its two halves


def box_corners(box_min, box_size):
    box_min = np.asarray(box_min, dtype=np.float64)
    box_size = np.asarray(box_size, dtype=np.float64)
    bits = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=np.float64)
    return box_min + bits * box_size


def world_voxel_lengths(object_matrix, voxel_size):
    """World length of one voxel step along each object axis."""
    linear = np.asarray(object_matrix, dtype=np.float64)[:3, :3]
    return np.linalg.norm(linear, axis=0) * np.asarray(voxel_size, dtype=np.float64)


def nominal_segment_length(object_matrix, voxel_size, sampling_rate):
    if not sampling_rate > 0:
        raise ValueError(f"sampling_rate must be > 0, got {sampling_rate}")
    return float(world_voxel_lengths(object_matrix, voxel_size).min() / sampling_rate)


def _view_axis(camera, centre_world):
    """Unit direction the slabs must face: forward for orthographic, eye->centre otherwise."""
    forward = camera.forward
    if not camera.is_orthographic:
        towards = centre_world - camera.eye
        norm = np.linalg.norm(towards)
        if norm > 1e-12:
            return towards / norm
    return forward


def _axis_spacings(object_matrix, voxel_size, sampling_rate):
    """World spacing of the planes through voxel centres along each object axis."""
    gradients = np.linalg.inv(np.asarray(object_matrix, dtype=np.float64))[:3, :3]
    return (np.asarray(voxel_size, dtype=np.float64) / sampling_rate
            / np.linalg.norm(gradients, axis=1))


def table_range(technique, object_matrix, voxel_size, sampling_rate=1.0, ray_samples="RAY",
                split=False):
    """(first, last) segment lengths a technique's table stack serves for this volume,
    independent of the camera (so a camera change never re-bakes). ``split``: the ray
    caster's midpoint split looks up half segments, so the range is halved."""
    if technique not in TECHNIQUES:
        raise ValueError(f"unknown technique {technique!r}; expected one of {TECHNIQUES}")
    d = nominal_segment_length(object_matrix, voxel_size, sampling_rate)
    if technique == "RAYCAST" and ray_samples == "RAY":
        return d, d
    if technique == "VIEW_SLABS":
        return d, d * VIEW_SLAB_MAX_STRETCH
    spacings = _axis_spacings(object_matrix, voxel_size, sampling_rate)
    scale = 0.5 if split and technique == "RAYCAST" and ray_samples == "VOXEL_PLANES" else 1.0
    return (float(spacings.min() * scale),
            float(spacings.max() * OBJECT_SLAB_MAX_STRETCH * scale))


def _slab_range(plane, corners_object, spacing, anchor):
    q = corners_object @ plane[:3] + plane[3]
    k_near = math.floor((q.min() - anchor) / spacing)
    k_far = math.floor((q.max() - anchor) / spacing)
    # Slab k spans [anchor + k·spacing, anchor + (k+1)·spacing]; all that touch the box.
    return anchor + k_far * spacing, k_far - k_near + 1


def splits_segments(technique, ray_samples, classification, mode="DVR", enabled=True):
    """Whether the ray caster integrates each segment as its two halves (the midpoint split
    of ``plan_frame``): voxel-plane samples, pre-integrated DVR or mixed, switch on."""
    return (bool(enabled) and technique == "RAYCAST" and ray_samples == "VOXEL_PLANES"
            and classification == "PRE_INTEGRATED" and mode != "ISOSURFACES")


def plan_frame(technique, camera, object_matrix, box_min, box_size, voxel_size,
               sampling_rate=1.0, ray_samples="RAY", split=False, slab_spacing=None):
    """Everything the shaders need besides textures, for one volume and one camera.

    ``camera`` is a :class:`core.camera.Camera`; ``object_matrix`` maps object to world;
    ``box_min``/``box_size``/``voxel_size`` are in object space. ``ray_samples`` (ray
    caster only): ``"RAY"`` fixed steps from the box entry, or ``"VOXEL_PLANES"`` samples
    where the ray crosses the planes through voxel centres of the object-aligned stack
    facing the view: trilinear reconstruction is bilinear there and linear between planes
    along the stack axis, so no sample skips a kink of that axis.

    ``split`` (ray caster with ``"VOXEL_PLANES"`` only, see :func:`splits_segments`): along
    a ray the trilinear scalar is still cubic between the planes (all three coordinates
    change), not linear as pre-integration assumes, so the shader also samples each
    segment's midpoint and integrates the two halves; the table stack then holds half
    lengths (same layer count, half the lengths), since no whole segment is looked up.

    ``slab_spacing`` (view-aligned slabs only): the spacing of a set of planes shared with
    overlapping volumes (:func:`shared_slab_spacing`) instead of this volume's own; the
    table range stays the volume's own, so joining or leaving a group never re-bakes.
    """
    if technique not in TECHNIQUES:
        raise ValueError(f"unknown technique {technique!r}; expected one of {TECHNIQUES}")
    object_matrix = np.asarray(object_matrix, dtype=np.float64)
    d = nominal_segment_length(object_matrix, voxel_size, sampling_rate)
    corners = box_corners(box_min, box_size)
    world_corners = corners @ object_matrix[:3, :3].T + object_matrix[:3, 3]
    centre_world = world_corners.mean(axis=0)
    diagonal = float(np.linalg.norm(world_corners.max(axis=0) - world_corners.min(axis=0)))

    if ray_samples not in ("RAY", "VOXEL_PLANES"):
        raise ValueError(f"unknown ray_samples {ray_samples!r}")
    lengths = table_range(technique, object_matrix, voxel_size, sampling_rate, ray_samples,
                          split)
    if technique == "RAYCAST" and ray_samples == "RAY":
        return FramePlan(technique, d, lengths, max_segments=int(math.ceil(diagonal / d)) + 2)

    world_to_object = np.linalg.inv(object_matrix)
    if technique == "VIEW_SLABS":
        forward = camera.forward
        # q(p_obj) = dot(forward, M·p_obj + t - eye): world distance in front of the eye.
        plane = np.concatenate([object_matrix[:3, :3].T @ forward,
                                [forward @ (object_matrix[:3, 3] - camera.eye)]])
        # Anchored at the eye, so every volume with the same spacing has the same planes.
        spacing = float(slab_spacing) if slab_spacing else d
        far_front, count = _slab_range(plane, corners, spacing, 0.0)
        return FramePlan(technique, spacing, lengths, tuple(plane), far_front, spacing, count)

    # OBJECT_SLABS: the stack whose planes face the viewer most directly.
    view_axis = _view_axis(camera, centre_world)
    gradients = world_to_object[:3, :3]            # row a: world gradient of x_obj[a]
    gradient_norms = np.linalg.norm(gradients, axis=1)
    facing = np.abs(gradients @ view_axis) / gradient_norms
    axis = int(np.argmax(facing))
    sign = 1.0 if gradients[axis] @ view_axis >= 0.0 else -1.0
    plane = np.zeros(4)
    plane[axis] = sign / gradient_norms[axis]     # q in world units along the plane normal
    spacing = float(voxel_size[axis] / sampling_rate / gradient_norms[axis])
    first_centre = box_min[axis] + 0.5 * voxel_size[axis]
    anchor = plane[axis] * first_centre            # slices pass through voxel centres
    far_front, count = _slab_range(plane, corners, spacing, anchor)
    if technique == "RAYCAST":
        # Same planes, marched per pixel: slab_count 0, segments capped at the stack's
        # longest length where a ray runs nearly parallel to the planes (the cap is the
        # whole segment's; with ``split`` the stack holds halves, so the cap is twice the
        # longest layer).
        return FramePlan(technique, spacing, lengths, tuple(plane), far_front, spacing, 0,
                         max_segments=int(math.ceil(diagonal / spacing * 1.75)) + 4,
                         split=bool(split))
    return FramePlan(technique, spacing, lengths, tuple(plane), far_front, spacing, count)


def world_bounds(object_matrix, box_min, box_size):
    """(lower, upper) corners of the world axis-aligned box around a volume's box."""
    object_matrix = np.asarray(object_matrix, dtype=np.float64)
    world = box_corners(box_min, box_size) @ object_matrix[:3, :3].T + object_matrix[:3, 3]
    return world.min(axis=0), world.max(axis=0)


def overlap_groups(bounds):
    """Indices of ``bounds`` [(lower, upper)] grouped into connected sets of overlapping
    boxes (touching counts), each group and the groups in first-index order. Volumes in
    different groups are apart, so whole-object order composites them correctly; a group
    must be integrated interleaved."""
    parent = list(range(len(bounds)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, (lo_a, hi_a) in enumerate(bounds):
        for j in range(i + 1, len(bounds)):
            lo_b, hi_b = bounds[j]
            if np.all(np.asarray(lo_a) <= hi_b) and np.all(np.asarray(lo_b) <= hi_a):
                parent[root(j)] = root(i)
    groups = {}
    for i in range(len(bounds)):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values())


def shared_slab_spacing(object_matrices, voxel_sizes, sampling_rates):
    """The spacing of the one set of view-aligned planes that overlapping volumes share:
    the finest of their own (no volume is sampled more coarsely than it asks)."""
    return min(nominal_segment_length(m, v, r)
               for m, v, r in zip(object_matrices, voxel_sizes, sampling_rates))


def interleaved_slabs(plans):
    """(global slab, local slab index, plan index) in drawing order for view-aligned plans
    with one shared spacing: farthest global slab first, every plan's slab there before
    the next one (plans in the given order within a slab)."""
    spacing = plans[0].slab_spacing
    if any(abs(p.slab_spacing - spacing) > 1e-9 * spacing for p in plans):
        raise ValueError("interleaved slab stacks must share one plane spacing")
    farthest = [int(round(p.farthest_front / spacing)) for p in plans]
    order = []
    for k in range(max(farthest), min(f - p.slab_count + 1 for f, p in zip(farthest, plans)) - 1,
                   -1):
        for member, (far, plan) in enumerate(zip(farthest, plans)):
            index = far - k
            if 0 <= index < plan.slab_count:
                order.append((k, index, member))
    return order


def screen_rectangle(view_projection, object_matrix, box_min, box_size, margin_pixels,
                     width, height):
    """NDC rectangle (x0, y0, x1, y1) covering the box's projection, whole screen when any
    corner is behind the eye (the camera is in or beside the box)."""
    corners = box_corners(box_min, box_size)
    world = np.c_[corners, np.ones(8)] @ (np.asarray(view_projection) @ object_matrix).T
    if np.any(world[:, 3] <= 1e-6):
        return (-1.0, -1.0, 1.0, 1.0)
    ndc = world[:, :2] / world[:, 3:4]
    pad = np.array([2.0 * margin_pixels / width, 2.0 * margin_pixels / height])
    lo = np.clip(ndc.min(axis=0) - pad, -1.0, 1.0)
    hi = np.clip(ndc.max(axis=0) + pad, -1.0, 1.0)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

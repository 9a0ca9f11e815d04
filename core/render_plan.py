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
partial-segment rule and blends them.

Plane functions are given in object space, ``q(p) = dot(plane[:3], p) + plane[3]``, scaled so
that ``q`` is a world-space distance along the plane normal; slabs are numbered from the
farthest (drawn first, so premultiplied over-blending composites back to front).
"""

from dataclasses import dataclass
import math

import numpy as np

TECHNIQUES = ("OBJECT_SLABS", "VIEW_SLABS", "RAYCAST")

# Length-stack resolution: neighbouring layers differ by at most this fraction of the base
# length. Both neighbours are rescaled to the exact length before blending (the "ratio" rule
# of core.preintegration.lookup_length), so 4 layers over sqrt(3) give the same Fig. 10
# errors as 7 (RMSE 2.70e-3 either way) at half the bake time.
LAYER_STEP = 0.25
# Object-aligned slabs are crossed over at most sqrt(3) spacings when the best axis is chosen;
# perspective rays off the centre can exceed it slightly, handled by rescaling the last layer.
OBJECT_SLAB_MAX_STRETCH = math.sqrt(3.0)


@dataclass(frozen=True)
class TableLengths:
    first: float     # length of layer 0 (world units)
    spacing: float   # length step between layers (0 with one layer)
    count: int

    def lengths(self):
        return self.first + self.spacing * np.arange(self.count)


@dataclass(frozen=True)
class FramePlan:
    technique: str
    segment_length: float        # nominal d, world units
    table: TableLengths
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


def _stretch_layers(base, max_stretch):
    """Layers from ``base`` to ``base * max_stretch`` no more than LAYER_STEP·base apart."""
    if max_stretch <= 1.0 + 1e-6:
        return TableLengths(base, 0.0, 1)
    count = int(math.ceil((max_stretch - 1.0) / LAYER_STEP)) + 1
    return TableLengths(base, base * (max_stretch - 1.0) / (count - 1), count)


def _view_axis(camera, centre_world):
    """Unit direction the slabs must face: forward for orthographic, eye->centre otherwise."""
    forward = camera.forward
    if not camera.is_orthographic:
        towards = centre_world - camera.eye
        norm = np.linalg.norm(towards)
        if norm > 1e-12:
            return towards / norm
    return forward


def _max_off_axis_stretch(camera):
    """1/cos of the widest angle between a pixel ray and the forward axis."""
    if camera.is_orthographic:
        return 1.0
    corners = np.array([[x, y] for x in (-1.0, 1.0) for y in (-1.0, 1.0)])
    near = camera.unproject_ndc(np.c_[corners, -np.ones(4)])
    far = camera.unproject_ndc(np.c_[corners, np.ones(4)])
    directions = far - near
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    cosines = directions @ camera.forward
    return float(1.0 / max(cosines.min(), 1e-3))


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
               sampling_rate=1.0, ray_samples="RAY", split=False):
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
    """
    if technique not in TECHNIQUES:
        raise ValueError(f"unknown technique {technique!r}; expected one of {TECHNIQUES}")
    object_matrix = np.asarray(object_matrix, dtype=np.float64)
    d = nominal_segment_length(object_matrix, voxel_size, sampling_rate)
    corners = box_corners(box_min, box_size)
    world_corners = corners @ object_matrix[:3, :3].T + object_matrix[:3, 3]
    centre_world = world_corners.mean(axis=0)
    diagonal = float(np.linalg.norm(world_corners.max(axis=0) - world_corners.min(axis=0)))

    if technique == "RAYCAST" and ray_samples == "RAY":
        return FramePlan(technique, d, TableLengths(d, 0.0, 1),
                         max_segments=int(math.ceil(diagonal / d)) + 2)
    if ray_samples not in ("RAY", "VOXEL_PLANES"):
        raise ValueError(f"unknown ray_samples {ray_samples!r}")

    world_to_object = np.linalg.inv(object_matrix)
    if technique == "VIEW_SLABS":
        forward = camera.forward
        # q(p_obj) = dot(forward, M·p_obj + t - eye): world distance in front of the eye.
        plane = np.concatenate([object_matrix[:3, :3].T @ forward,
                                [forward @ (object_matrix[:3, 3] - camera.eye)]])
        far_front, count = _slab_range(plane, corners, d, 0.0)
        table = _stretch_layers(d, _max_off_axis_stretch(camera))
        return FramePlan(technique, d, table, tuple(plane), far_front, d, count)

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
    stretch = min(OBJECT_SLAB_MAX_STRETCH * _max_off_axis_stretch(camera), 3.0)
    table = _stretch_layers(spacing, stretch)
    if technique == "RAYCAST":
        # Same planes, marched per pixel: slab_count 0, segments capped at the stack's
        # longest length where a ray runs nearly parallel to the planes (the cap is the
        # whole segment's; with ``split`` the stack holds halves, so the cap is twice the
        # longest layer).
        split = bool(split)
        if split:
            table = TableLengths(0.5 * table.first, 0.5 * table.spacing, table.count)
        return FramePlan(technique, spacing, table, tuple(plane), far_front, spacing, 0,
                         max_segments=int(math.ceil(diagonal / spacing * 1.75)) + 4,
                         split=split)
    return FramePlan(technique, spacing, table, tuple(plane), far_front, spacing, count)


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

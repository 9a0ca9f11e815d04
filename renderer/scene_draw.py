# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-frame loop shared by the viewport and the render engine: which volumes are
visible, their cached resources, the groups of overlapping volumes (drawn interleaved, see
:func:`interleaving`), far-to-near order between groups, and the opaque meshes' depth."""

from dataclasses import dataclass

import numpy as np
import bpy
import gpu
from gpu_extras.batch import batch_for_shader
from mathutils import Matrix

from ..core import render_plan
from ..core.camera import Camera
from ..core.table_cache import baker
from ..blender import fluid_cache, lights, media_meshes, ramp, render_pass as passes, volume_source
from ..blender.vdb import MissingVolumeData
from ..blender.ramp import emission_transfer_function, volume_transfer_function
from ..blender.settings import check_settings, snapshot
from ..gpu_shaders import variants
from . import resources, volume_draw


def numpy_matrix(matrix):
    return np.array([list(row) for row in matrix], dtype=np.float64)


def any_enabled():
    """Whether any Volume or fluid-domain mesh has pre-integrated display on (cheap test
    before a viewport redraw does any work)."""
    return (any(v.piv.enabled for v in bpy.data.volumes)
            or any(m.piv.enabled for m in bpy.data.meshes))


def visible_volumes(depsgraph, viewport_view_layer=None):
    """(evaluated object, original settings owner, world matrix) of each drawn volume: Volume
    objects and fluid gas domains with pre-integrated display on."""
    for instance in depsgraph.object_instances:
        obj = instance.object
        if obj.type not in ("VOLUME", "MESH"):
            continue
        original = obj.original
        owner = volume_source.settings_owner(original)
        if owner is None or not owner.piv.enabled:
            continue
        if viewport_view_layer is not None and not original.visible_get(
                view_layer=viewport_view_layer):
            continue
        yield obj, owner, numpy_matrix(instance.matrix_world)


def _distance(camera, matrix):
    return float(np.linalg.norm(matrix[:3, 3] - camera.eye))


class FrameStats:
    """Figures of the last drawn frame, for the statistics panel."""
    volumes = 0
    gpu_bytes = 0
    table_bake_ms = 0.0
    table_method = ""
    provisional = False   # some volume shows a fast table until its exact stack is baked
    bake_progress = None  # fraction of the exact stacks being baked, None when none is
    warnings = ()
    missing = ()          # volumes not drawn: data unreadable, a setting not drawable
    whole_object = ()     # overlapping volumes that could not be interleaved


def _prepare(obj, volume, camera, world, depsgraph, interactive, warnings, missing,
             scene=None, render_pass=None):
    """The :class:`PreparedVolume` of one volume, or None: nothing due this frame, or the
    reason it cannot be drawn as the scene asks appended to ``missing`` (data that cannot be
    read, a setting no volume can be drawn with, a texture no GPU size takes), which fails
    a final render (docs/design.md §5). A texture the GPU refuses is retried at half
    resolution."""
    while True:
        try:
            check_settings(volume, obj.original.name)
            data = volume_source.load_object_data(obj, depsgraph)
            if data is None:
                return None
            settings = snapshot(volume, depsgraph, data.world_centre(world), scene)
            if settings.drawn_mode is None:
                return None   # isosurface mode with no enabled surface: nothing to draw
            tf = volume_transfer_function(volume)
            data, settings, tf = passes.for_volume(obj, data, settings, tf, world, camera,
                                                   depsgraph.scene, render_pass)
            emission_tf = emission_transfer_function(volume) if settings.emission else None
            return _prepared(volume.name, passes.owner_key(volume.name_full, render_pass),
                             data, settings, tf, emission_tf, camera, world, interactive,
                             warnings)
        except (MissingVolumeData, ValueError) as error:
            missing.append(str(error))
            return None
        except resources.TextureAllocationError as error:
            if not volume_source.reduce_edge_limit(volume, data.scalar.shape):
                missing.append(f"{volume.name}: not drawn, the GPU refused its textures")
                return None
            warnings.append(f"{volume.name}: the GPU refused a {data.scalar.shape} texture "
                            f"({error}); drawn at half resolution")


def _prepared(name, owner, data, settings, tf, emission_tf, camera, world, interactive,
              warnings):
    """Plan and textures of one volume's ``data`` drawn with ``settings`` (the part shared
    by volumes and medium meshes); ``owner`` keys its GPU resources and table bakes."""
    matrix = data.object_matrix(world)
    plan = render_plan.plan_frame(
        settings.technique, camera, matrix, data.box_min, data.box_size,
        data.voxel_size, settings.sampling_rate, settings.ray_samples,
        settings.splits)
    textures = resources.cache.textures_for(owner).update(
        data, tf, settings, plan, owner, interactive, emission_tf, world=world)
    warnings.extend(data.warnings)
    if textures.warning:
        warnings.append(f"{name}: {textures.warning}")
    return PreparedVolume(name, textures, matrix, settings, data, world, tf)


def visible_media(depsgraph, viewport_view_layer=None):
    """(evaluated object, world matrix) of each mesh drawn as a medium (a fog box, a domain's
    even glow: ``blender.media_meshes``)."""
    for instance in depsgraph.object_instances:
        obj = instance.object
        if obj.type != "MESH" or not media_meshes.drawn_as_medium(obj.original):
            continue
        if viewport_view_layer is not None and not obj.original.visible_get(
                view_layer=viewport_view_layer):
            continue
        yield obj, numpy_matrix(instance.matrix_world)


def _prepare_medium(obj, world, camera, depsgraph, interactive, warnings, scene,
                    render_pass=None):
    """The :class:`PreparedVolume` of a medium mesh, or None (the reason in ``warnings``);
    what its material's medium cannot follow is a warning of the frame too. A flipbook's
    LIGHT and MOTION passes leave media out (a domain's even glow emits, it has no
    extinction to light or to weigh motion by); its DARK pass draws them unlit."""
    if render_pass is not None and render_pass.kind != "DARK":
        return None
    try:
        medium, reason = media_meshes.medium_of(obj, depsgraph, scene)
        if medium is None:
            if reason:
                warnings.append(reason)
            return None
        warnings.extend(medium.notes)
        settings = passes.pass_settings(medium.settings, render_pass)
        return _prepared(medium.name, passes.owner_key(medium.owner, render_pass),
                         medium.data, settings, medium.tf, medium.emission_tf, camera, world,
                         interactive, warnings)
    except (ValueError, resources.TextureAllocationError) as error:   # MissingVolumeData too:
        warnings.append(f"{obj.name}: its volume material is not drawn ({error})")  # the
        return None                                     # domain itself reports missing data


@dataclass
class PreparedVolume:
    name: str
    textures: object      # resources.VolumeTextures
    matrix: object        # box space -> world
    settings: object      # core.volume_settings.VolumeSettings
    data: object          # blender.volume_source.VolumeData
    world: object = None  # the object's world matrix
    tf: object = None     # the main field's transfer function

    @property
    def technique(self):
        return self.settings.technique

    def caster(self):
        """(key, reference_media.Medium) of this volume as a shadow caster."""
        from ..core.reference_media import Medium
        from ..core.volume import VolumeGrid
        placement = np.asarray(self.data.centred_matrix(self.world))
        key = (self.name, self.data.key, self.tf.digest(), placement.round(9).tobytes())
        grid = VolumeGrid(self.data.scalar, voxel_size=self.data.voxel_size,
                          object_matrix=placement)
        return key, Medium(grid, self.tf)

    def bounds(self):
        return render_plan.world_bounds(self.matrix, self.textures.box_min,
                                        self.textures.box_size)


def interleaving(group):
    """How a group of overlapping volumes is drawn: ("single" | "raycast" | "view_slabs",
    None) or ("whole_object", the reason interleaving is not possible)."""
    if len(group) == 1:
        return "single", None
    techniques = {member.technique for member in group}
    if techniques == {"RAYCAST"}:
        if len(group) > variants.MAX_INTERLEAVED:
            return "whole_object", (f"{len(group)} overlapping ray-cast volumes, at most "
                                    f"{variants.MAX_INTERLEAVED} are integrated together")
        units = variants.InterleavedVariant.textures_needed(
            [variants.VolumeVariant.of(m.settings, m.textures.plan) for m in group])
        if units > variants.MAX_TEXTURE_UNITS:
            return "whole_object", (f"together they need {units} textures, at most "
                                    f"{variants.MAX_TEXTURE_UNITS} are bound in one pass")
        return "raycast", None
    if techniques == {"VIEW_SLABS"}:
        return "view_slabs", None
    if "OBJECT_SLABS" in techniques:
        return "whole_object", ("object-aligned slabs cannot interleave, each volume has "
                                "its own planes: use the Ray Caster or View-Aligned Slabs")
    return "whole_object", "they use different techniques; give them one technique"


def _draw_group(group, camera, scene_depth, warnings, ordered=False):
    """Draw one group of overlapping volumes (farthest first within the group when it
    cannot interleave); returns the names drawn whole-object."""
    how, reason = interleaving(group)
    if how == "single":
        volume_draw.draw_volume(group[0].textures, group[0].settings, camera, group[0].matrix,
                                scene_depth)
    elif how == "raycast":
        volume_draw.draw_interleaved([(m.textures, m.settings, m.matrix) for m in group],
                                     camera, scene_depth, ordered)
    elif how == "view_slabs":
        spacing = render_plan.shared_slab_spacing(
            [m.matrix for m in group], [m.data.voxel_size for m in group],
            [m.settings.sampling_rate for m in group])
        members = []
        for m in group:
            plan = render_plan.plan_frame(
                "VIEW_SLABS", camera, m.matrix, m.data.box_min, m.data.box_size,
                m.data.voxel_size, m.settings.sampling_rate, slab_spacing=spacing)
            members.append((m.textures, m.settings, m.matrix, plan))
        volume_draw.draw_shared_slabs(members, camera, scene_depth)
    else:
        names = ", ".join(m.name for m in group)
        warnings.append(f"{names}: overlap but are drawn whole-object, one over another "
                        f"({reason})")
        for m in group:
            volume_draw.draw_volume(m.textures, m.settings, camera, m.matrix, scene_depth)
        return [m.name for m in group]
    return []


def draw_volumes(depsgraph, camera, scene_depth, report=None, view_layer=None,
                 interactive=False, render_pass=None):
    """Draw every visible volume for ``camera`` into the bound target: groups of
    overlapping volumes farthest first, each group interleaved where its technique allows.
    ``interactive``: the viewport, where tables may be provisional while a ramp is edited.
    Final renders also draw meshes whose material is a volume (fog boxes) as the media they
    are; the viewport leaves them to EEVEE, which shows them itself. ``render_pass``: a
    flipbook's pass (``blender.render_pass``), final renders only."""
    items = list(visible_volumes(depsgraph, view_layer))
    media = [] if interactive else list(visible_media(depsgraph, view_layer))
    warnings, missing = [], []
    gpu_bytes = 0
    bake_ms = 0.0
    FrameStats.provisional = False
    progress = []
    prepared = []
    # the scene's lights, read once for every scattering volume of the frame
    scene = (lights.read_scene(depsgraph) if media or any(volume.piv.scattering
                                                          for _obj, volume, _world in items)
             else None)
    # volumes and media far to near by origin distance (apart groups composite in order)
    candidates = sorted([(item[2], item) for item in items] + [(m[1], m) for m in media],
                        key=lambda pair: -_distance(camera, pair[0]))
    for _world, item in candidates:
        if len(item) == 3:
            member = _prepare(*item[:2], camera, item[2], depsgraph, interactive, warnings,
                              missing, scene, render_pass)
        else:
            member = _prepare_medium(item[0], item[1], camera, depsgraph, interactive,
                                     warnings, scene, render_pass)
        if member is None:
            continue
        prepared.append(member)
        textures = member.textures
        gpu_bytes += sum(textures.gpu_bytes.values())
        FrameStats.provisional |= textures.provisional
        if textures.bake_progress is not None:
            progress.append(textures.bake_progress)
        if textures.table_bake_ms >= bake_ms:
            bake_ms, FrameStats.table_method = textures.table_bake_ms, textures.table_method
    # Scattering volumes are shadowed by the others too.
    lit = [member for member in prepared if member.settings.lights]
    if lit and len(prepared) > 1:
        casters = {member.name: member.caster() for member in prepared}
        for member in lit:
            member.textures.apply_casters(member.data, member.settings, member.world,
                                          [c for name, c in casters.items()
                                           if name != member.name])
    elif lit:
        lit[0].textures.apply_casters(lit[0].data, lit[0].settings, lit[0].world, [])
    # Apart volumes are drawn whole, farthest first; overlapping ones together.
    whole_object = []
    for group in render_plan.overlap_groups([member.bounds() for member in prepared]):
        whole_object += _draw_group([prepared[i] for i in group], camera, scene_depth,
                                    warnings, getattr(depsgraph.scene, "piv_overlap",
                                                      "EXACT") == "FAST")
    FrameStats.whole_object = tuple(whole_object)
    FrameStats.volumes = len(items) + len(media)
    FrameStats.gpu_bytes, FrameStats.table_bake_ms = gpu_bytes, bake_ms
    FrameStats.warnings = tuple(missing + warnings)
    FrameStats.missing = tuple(missing)
    FrameStats.bake_progress = min(progress) if progress else None
    if report is not None:
        for warning in warnings:
            report({"WARNING"}, warning)
    return tuple(missing)


def is_opaque_mesh(obj):
    """Meshes drawn as solids: not fluid domains (their box holds the simulation) and not
    meshes whose every material is volume-only (media: ``blender.media_meshes``)."""
    return fluid_cache.fluid_modifier(obj) is None and not media_meshes.is_medium_mesh(obj)


def draw_meshes(depsgraph, camera):
    """Opaque meshes in their viewport display colour with a headlight, so volumes are
    occluded by (and composited in front of) scene geometry in final renders."""
    shader = gpu.shader.from_builtin("SMOOTH_COLOR")
    view_projection = camera.view_projection
    gpu.state.depth_test_set("LESS_EQUAL")
    gpu.state.depth_mask_set(True)
    gpu.matrix.push()
    gpu.matrix.push_projection()
    try:
        gpu.matrix.load_identity()
        gpu.matrix.load_projection_matrix(Matrix(view_projection.tolist()))
        for instance in depsgraph.object_instances:
            obj = instance.object
            if obj.type != "MESH" or not is_opaque_mesh(obj.original):
                continue
            mesh = obj.data
            mesh.calc_loop_triangles()
            if not mesh.loop_triangles:
                continue
            matrix = numpy_matrix(instance.matrix_world)
            vertices = np.empty((len(mesh.vertices), 3), dtype=np.float32)
            mesh.vertices.foreach_get("co", vertices.ravel())
            world = vertices @ matrix[:3, :3].T + matrix[:3, 3]
            triangles = np.empty((len(mesh.loop_triangles), 3), dtype=np.int32)
            mesh.loop_triangles.foreach_get("vertices", triangles.ravel())
            corners = world[triangles]                               # (T, 3, 3)
            normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
            # A directional headlight along the view axis, two-sided.
            light = np.abs(normals @ camera.forward)
            base = np.asarray(obj.color[:3], dtype=np.float32)
            if obj.active_material is not None:
                base = np.asarray(obj.active_material.diffuse_color[:3], dtype=np.float32)
            colours = (0.2 + 0.8 * light)[:, None] * base[None, :]
            colours = np.repeat(np.c_[colours, np.ones(len(colours))], 3, axis=0)
            # float32 explicitly: float64 arrays upload as garbage without an error.
            batch = batch_for_shader(shader, "TRIS", {"pos": corners.reshape(-1, 3).astype(np.float32),
                                                      "color": colours.astype(np.float32)})
            batch.draw(shader)
    finally:
        gpu.matrix.pop_projection()
        gpu.matrix.pop()
        gpu.state.depth_test_set("NONE")
        gpu.state.depth_mask_set(False)


def render_camera(depsgraph, width, height):
    scene = depsgraph.scene
    camera_object = scene.camera.evaluated_get(depsgraph)
    view = numpy_matrix(camera_object.matrix_world.inverted())
    projection = numpy_matrix(camera_object.calc_matrix_camera(
        depsgraph, x=width, y=height, scale_x=scene.render.pixel_aspect_x,
        scale_y=scene.render.pixel_aspect_y))
    return Camera(view, projection, width, height)


def draw_for_render(engine, depsgraph, targets):
    """Meshes, then volumes over them, into ``targets`` (see offscreen.FrameTargets)."""
    camera = render_camera(depsgraph, targets.width, targets.height)
    with targets.opaque.bind():
        draw_meshes(depsgraph, camera)
    with targets.transparent.bind():
        missing = draw_volumes(depsgraph, camera, targets.depth, report=engine.report,
                               render_pass=passes.active())
    return camera, missing


def forget_deleted(live_names):
    """Free GPU and CPU caches of volumes that were deleted."""
    resources.cache.prune(live_names)
    volume_source.forget(live_names)
    media_meshes.forget(live_names)
    ramp.forget(live_names)
    baker.prune(live_names)

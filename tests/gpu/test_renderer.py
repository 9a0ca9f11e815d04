# SPDX-License-Identifier: GPL-3.0-or-later
"""GPU renderer through PIV_RENDER (Mesa llvmpipe without a GPU) against closed forms and
the CPU reference renderer. Thresholds are stated per test; measured values are in the
comments so a regression shows how far it moved."""

import math

import numpy as np
import pytest
import bpy

import render_helpers as rh

pytestmark = pytest.mark.gpu

TECHNIQUES = ("RAYCAST", "VIEW_SLABS", "OBJECT_SLABS")
CLASSIFICATIONS = ("PRE_INTEGRATED", "POST_CLASSIFIED", "PRE_CLASSIFIED")
SOFT_RAMP = ([0.0, 0.3, 0.6, 1.0],
             [(0, 0, 0, 0), (0.2, 0.4, 1.0, 0.3), (1.0, 0.5, 0.1, 0.8), (1, 1, 1, 1)])


def _metrics():
    from preintegrated_volumes.core import metrics
    return metrics


def _set(obj, technique, classification, rate=1.0):
    piv = obj.data.piv
    piv.technique, piv.classification, piv.sampling_rate = technique, classification, rate


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_homogeneous_box_is_beer_lambert(addon, technique):
    """Constant scalar, constant ramp: alpha = 1 - exp(-tau L) and colour = c·alpha exactly,
    for every classification, axis-aligned and rotated (chord length per pixel). Bound 1e-3
    (measured ~1e-6)."""
    from preintegrated_volumes.core.reference import beer_lambert_box
    from preintegrated_volumes.core.volume import VolumeGrid
    colour, tau = np.array([1.0, 0.5, 0.25]), 0.3
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp(tuple(colour)), extinction=tau)
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    expected_centre = np.r_[colour, 1.0] * (1 - math.exp(-tau * 2.0))
    for rotation in ((0, 0, 0), (0.4, 0.7, 0.2)):
        obj.rotation_euler = rotation
        bpy.context.view_layer.update()
        for classification in CLASSIFICATIONS:
            _set(obj, technique, classification)
            pixels, camera = rh.render(32, 32)
            grid = VolumeGrid(np.full((8, 8, 8), 0.5), 0.25, np.array(obj.matrix_world))
            closed_form = beer_lambert_box(grid, camera, tau, colour)
            assert np.abs(pixels - closed_form).max() < 1e-3, (rotation, classification)
            if rotation == (0, 0, 0):
                np.testing.assert_allclose(pixels[16, 16], expected_centre, atol=1e-4)


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_smooth_volume_matches_reference(addon, technique):
    """A smooth field, rotated, in perspective: pre-integrated and post-classified at 4
    samples per voxel are within 2e-3 max abs of the converged reference (measured <=1.1e-3);
    at 1 per voxel within 3e-2. Pre-classified converges to its own model: within 2e-3 of the
    pre-classified reference at 4 per voxel."""
    from preintegrated_volumes.core import fields
    from preintegrated_volumes.core.reference import render_reference
    from preintegrated_volumes.core.volume import VolumeGrid
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    from preintegrated_volumes.blender.volume_source import load_object_data
    metrics = _metrics()
    obj = rh.add_volume(fields.sphere_distance(16, 0.45), voxel_size=0.125, ramp=SOFT_RAMP,
                        extinction=3.0)
    obj.rotation_euler = (0.3, 0.5, 0.2)
    rh.place_camera((3, -4, 2.5), lens=50)
    reference = None
    for classification in CLASSIFICATIONS:
        for rate, bound in ((1.0, 3e-2), (4.0, 2e-3)):
            _set(obj, technique, classification, rate)
            pixels, camera = rh.render(40, 40)
            if reference is None:
                reference = rh.reference(obj, camera)
                grid = VolumeGrid(load_object_data(obj).scalar, 0.125,
                                  np.array(obj.matrix_world))
                pre_reference = render_reference(grid, volume_transfer_function(obj.data),
                                                 camera, classification="pre_classified")
            target = pre_reference if classification == "PRE_CLASSIFIED" else reference
            if classification == "PRE_CLASSIFIED" and rate == 1.0:
                bound = 3e-2
            error = metrics.max_abs(pixels, target)
            assert error < bound, (classification, rate, error)


@pytest.mark.parametrize("technique", TECHNIQUES)
@pytest.mark.parametrize("projection", ("ortho", "perspective"))
def test_camera_inside_the_volume(addon, technique, projection):
    """The eye inside the box: rays start at the near plane; within 3e-3 of the reference at
    4 samples per voxel (pre-integrated)."""
    from preintegrated_volumes.core import fields
    obj = rh.add_volume(fields.sphere_distance(16, 0.45), voxel_size=0.125, ramp=SOFT_RAMP,
                        extinction=2.0)
    if projection == "ortho":
        rh.place_camera((0.1, -0.3, 0.2), target=(0.1, 1.0, 0.2), ortho_scale=1.5)
    else:
        rh.place_camera((0.1, -0.3, 0.2), target=(0.1, 1.0, 0.2), lens=20)
    _set(obj, technique, "PRE_INTEGRATED", 4.0)
    pixels, camera = rh.render(32, 32)
    reference = rh.reference(obj, camera)
    assert reference[12:20, 12:20, 3].min() > 0.05  # the view is inside the volume
    assert _metrics().max_abs(pixels, reference) < 3e-3


def _add_plane(z, colour, size=4.0):
    bpy.ops.mesh.primitive_plane_add(size=size, location=(0, 0, z))
    plane = bpy.context.active_object
    material = bpy.data.materials.new("PlaneColour")
    material.diffuse_color = (*colour, 1.0)
    plane.data.materials.append(material)
    return plane


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_mesh_in_front_hides_and_mesh_behind_does_not(addon, technique):
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp((1.0, 0.5, 0.25)), extinction=0.5)
    _set(obj, technique, "PRE_INTEGRATED")
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    volume_only, _ = rh.render(32, 32)
    volume_alpha = 1 - math.exp(-0.5 * 2.0)

    front = _add_plane(2.0, (0.0, 1.0, 0.0))   # between camera and volume
    pixels, _ = rh.render(32, 32)
    # Headlit mesh facing the camera: 0.2 + 0.8·1 of its colour, the volume invisible.
    np.testing.assert_allclose(pixels[16, 16], (0.0, 1.0, 0.0, 1.0), atol=1e-4)
    bpy.data.objects.remove(front)

    behind = _add_plane(-2.0, (0.0, 1.0, 0.0))
    pixels, _ = rh.render(32, 32)
    expected = volume_only[16, 16] + (1 - volume_alpha) * np.array([0, 1, 0, 1])
    np.testing.assert_allclose(pixels[16, 16], expected, atol=1e-4)
    bpy.data.objects.remove(behind)

    inside = _add_plane(0.0, (0.0, 1.0, 0.0))   # cuts the volume in half: half the path
    pixels, _ = rh.render(32, 32)
    half_alpha = 1 - math.exp(-0.5 * 1.0)
    expected = np.r_[np.array([1.0, 0.5, 0.25]) * half_alpha, half_alpha] \
        + (1 - half_alpha) * np.array([0, 1, 0, 1])
    np.testing.assert_allclose(pixels[16, 16], expected, atol=1e-3)


@pytest.mark.parametrize("technique", ("VIEW_SLABS", "OBJECT_SLABS"))
def test_rotation_sweep_has_no_stack_switch_artefact(addon, technique):
    """Turn the volume through the 45° stack switch: the error against the reference stays
    below 2.5e-3 RMSE at every angle (measured <=1.2e-3) and does not jump at the switch."""
    from preintegrated_volumes.core import fields
    metrics = _metrics()
    obj = rh.add_volume(fields.sphere_distance(16, 0.45), voxel_size=0.125, ramp=SOFT_RAMP,
                        extinction=3.0)
    _set(obj, technique, "PRE_INTEGRATED", 1.0)
    rh.place_camera((0, -4, 1), lens=50)
    errors = []
    for degrees in (0, 20, 40, 44, 46, 50, 70, 90):
        obj.rotation_euler = (0.0, 0.0, math.radians(degrees))
        bpy.context.view_layer.update()
        pixels, camera = rh.render(32, 32)
        errors.append(metrics.rmse(pixels, rh.reference(obj, camera)))
    assert max(errors) < 2.5e-3, errors
    # the switch (44° -> 46°) changes the error no more than the other neighbouring angles
    assert abs(errors[4] - errors[3]) < 1.5e-3, errors


def test_transparent_film_alpha_and_world_background(addon):
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp((1.0, 0.5, 0.25)), extinction=0.5)
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    transparent, _ = rh.render(32, 32, transparent=True)
    alpha = 1 - math.exp(-1.0)
    assert transparent[16, 16, 3] == pytest.approx(alpha, abs=1e-5)
    assert transparent[0, 0, 3] == 0.0  # outside the box: fully transparent
    world = (0.1, 0.2, 0.3)
    opaque, _ = rh.render(32, 32, transparent=False, world=world)
    expected = transparent + (1 - transparent[..., 3:4]) * np.r_[world, 1.0]
    np.testing.assert_allclose(opaque, expected, atol=1e-5)


FIG10_VARIANTS = (("RAYCAST", "VOXEL_PLANES"), ("RAYCAST", "RAY"), ("VIEW_SLABS", "RAY"),
                  ("OBJECT_SLABS", "RAY"))


def test_fig10_preintegration_beats_post_classification(addon, tmp_path):
    """The paper's Fig. 10 case: a spherical-harmonic field on 16³ voxels, a random 24-stop
    ramp, about 15 slabs across. Where samples lie on the planes through voxel centres —
    object-aligned slabs (the paper's setting) and the ray caster's default voxel-plane
    sampling — pre-integrated at 1 sample per voxel is at least as close to the reference as
    post-classified at 4 per voxel (RMSE measured 2.70e-3 slabs and ray caster, 6.95e-4 ray
    caster with its midpoint split, vs 3.43e-3). Samples off those
    planes (view-aligned slabs, fixed-step rays) meet trilinear kinks between samples, which
    pre-integration's linear-scalar assumption cannot see: there pre-integration at 1 per
    voxel halves the error of post-classification at 1 per voxel (measured 1.2e-2 vs 2.4e-2)
    and matches post-classification at 4 per voxel from 2 per voxel on (measured 2.9e-3 vs
    3.1e-3). Saves the image grid (rows: variants; columns: pre-classified 1, post 1, post 4,
    pre-integrated 1, pre-integrated 2, reference) to out/fig10_grid.png."""
    from preintegrated_volumes.core import fields
    metrics = _metrics()
    positions, rgba = fields.random_high_frequency_ramp(seed=0, stops=24)
    obj = rh.add_volume(fields.spherical_harmonic(16), voxel_size=1 / 8,
                        ramp=(positions, rgba), extinction=4.0)
    rh.place_camera((0.3, -4.5, 0.8), lens=50)
    rows, reference = [], None
    for technique, ray_samples in FIG10_VARIANTS:
        obj.data.piv.ray_samples = ray_samples
        errors, images = {}, []
        for classification, rate in (("PRE_CLASSIFIED", 1.0), ("POST_CLASSIFIED", 1.0),
                                     ("POST_CLASSIFIED", 4.0), ("PRE_INTEGRATED", 1.0),
                                     ("PRE_INTEGRATED", 2.0)):
            _set(obj, technique, classification, rate)
            pixels, camera = rh.render(64, 64)
            if reference is None:
                reference = rh.reference(obj, camera)
            errors[classification, rate] = metrics.rmse(pixels, reference)
            images.append(pixels)
        rows.append(np.concatenate(images + [reference], axis=1))
        pre1 = errors["PRE_INTEGRATED", 1.0]
        post1 = errors["POST_CLASSIFIED", 1.0]
        post4 = errors["POST_CLASSIFIED", 4.0]
        variant = (technique, ray_samples, errors)
        assert pre1 < errors["PRE_CLASSIFIED", 1.0] / 2, variant
        if technique == "OBJECT_SLABS" or ray_samples == "VOXEL_PLANES":
            assert pre1 <= post4, variant
        else:
            assert pre1 < 0.6 * post1, variant
            assert errors["PRE_INTEGRATED", 2.0] <= 1.1 * post4, variant
    grid = np.concatenate(rows[::-1], axis=0)   # row 0 is the bottom: first variant on top
    rh.save_png(grid, "fig10_grid.png")


def test_oversized_volume_is_downsampled_with_a_warning(addon, monkeypatch):
    from preintegrated_volumes.renderer import scene_draw
    from preintegrated_volumes.blender import volume_source
    monkeypatch.setattr(volume_source, "MAX_TEXTURE_EDGE", 8)
    obj = rh.add_volume(np.full((20, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp(), extinction=0.3)
    rh.place_camera((0, 0, 5), ortho_scale=6.0)
    volume_source.forget()
    pixels, _ = rh.render(32, 32)
    assert any("1/3 resolution" in w for w in scene_draw.FrameStats.warnings)
    data = volume_source.load_object_data(obj)
    assert data.scalar.shape == (7, 8, 8)   # thin axes are not downsampled
    np.testing.assert_allclose(data.box_size, (5.0, 2.0, 2.0))   # the box keeps its size
    np.testing.assert_allclose(pixels[16, 16, 3], 1 - math.exp(-0.3 * 2.0), atol=1e-4)


def test_gpu_resources_freed_on_delete_and_unregister(addon):
    from preintegrated_volumes.renderer import resources
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), ramp=rh.linear_ramp())
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    rh.render(16, 16)
    assert len(resources.cache) == 1
    volume = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.volumes.remove(volume)
    bpy.context.view_layer.update()    # depsgraph update handler prunes deleted volumes
    assert len(resources.cache) == 0
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), ramp=rh.linear_ramp())
    rh.render(16, 16)
    assert len(resources.cache) == 1
    addon.unregister()
    assert len(resources.cache) == 0
    addon.register()


def test_ramp_edit_rebakes_without_user_action(addon):
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp((1.0, 0.0, 0.0)), extinction=0.5)
    rh.place_camera((0, 0, 5), ortho_scale=3.0)
    red, _ = rh.render(16, 16)
    ramp = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp
    for element in ramp.elements:
        element.color = (0.0, 0.0, 1.0, 1.0)
    blue, _ = rh.render(16, 16)
    assert red[8, 8, 0] > 0.3 and red[8, 8, 2] == 0.0
    assert blue[8, 8, 2] > 0.3 and blue[8, 8, 0] == 0.0


def test_viewport_path_matches_the_render_engine(addon, gpu_run):
    """The draw handler's path (depth read back from the bound framebuffer, then the shared
    drawing core) gives the render engine's image for the same camera, mesh included."""
    from mathutils import Matrix
    from preintegrated_volumes.renderer import scene_draw, viewport
    from preintegrated_volumes.renderer.offscreen import render_to_array
    obj = rh.add_volume(np.full((8, 8, 8), 0.5, np.float32), voxel_size=0.25,
                        ramp=rh.linear_ramp((1.0, 0.5, 0.25)), extinction=0.5)
    obj.rotation_euler = (0.3, 0.2, 0.1)
    plane = _add_plane(0.2, (0.0, 1.0, 0.0), size=1.0)   # cuts into the volume
    rh.place_camera((1, -1, 5), lens=35)
    rendered, camera = rh.render(40, 32)

    def job():
        depsgraph = bpy.context.evaluated_depsgraph_get()

        def draw(targets):
            with targets.opaque.bind():
                scene_draw.draw_meshes(depsgraph, camera)
                viewport.draw_view(depsgraph, Matrix(camera.view_matrix.tolist()),
                                   Matrix(camera.projection_matrix.tolist()), 40, 32)
        return render_to_array(40, 32, draw)

    viewport_image = gpu_run(job)
    assert rendered[..., 1].max() > 0.5          # the mesh is there
    np.testing.assert_allclose(viewport_image, rendered, atol=1e-5)


def test_viewport_never_waits_for_a_bake_and_a_camera_change_bakes_nothing(addon, gpu_run,
                                                                        monkeypatch):
    """Interactive drawing: while a ramp is dragged each redraw shows a provisional one-layer
    integral-function table (a local update, bit-identical to a full build) and the exact
    stack is baked on the worker; once it is there the viewport draws exactly what a final
    render draws. Zooming (another projection) re-bakes nothing."""
    from preintegrated_volumes.core.preintegration import build_table
    from preintegrated_volumes.core.table_cache import baker
    from preintegrated_volumes.blender.ramp import volume_transfer_function
    from preintegrated_volumes.renderer import resources, viewport
    now = [100.0]
    monkeypatch.setattr(resources, "clock", lambda: now[0])
    # a settle delay no loaded machine outruns: the exact bake must still be pending after
    # each draw of the drag (wait_idle below makes it due at once)
    monkeypatch.setattr(resources, "EDIT_SETTLE_SECONDS", 30.0)
    obj = rh.add_volume(np.linspace(0, 1, 512, dtype=np.float32).reshape(8, 8, 8),
                        voxel_size=0.25, ramp=rh.linear_ramp((1.0, 0.0, 0.0)), extinction=1.0)
    rh.place_camera((0, 0, 5), lens=50.0)
    _pixels, camera = rh.render(16, 16)
    ramp = obj.data.piv.ramp_tree.nodes["PIV Ramp"].color_ramp

    def draw_interactive(projection):
        return rh.viewport_image(camera, 16, projection)   # the draw handler's own path

    textures = resources.cache.textures_for(obj.data.name_full)
    assert textures.table_method == "EXACT" and not textures.provisional
    for green in (0.2, 0.4, 0.6):      # a drag: edits 50 ms apart
        now[0] += 0.05
        ramp.elements[1].color = (1.0, green, 0.0, 1.0)
        gpu_run(lambda: draw_interactive(camera.projection_matrix))
        assert textures.table_method == "INTEGRAL" and textures.provisional
        assert baker.busy()            # the draw returned before the exact bake (it waits
        assert textures.table_lengths.count == 1   # for the edit to settle) even started
        tf = volume_transfer_function(obj.data)
        np.testing.assert_array_equal(
            textures._provisional_table,
            build_table(tf, textures.table_lengths.first, textures.table_size, "integral"))
    assert bpy.app.timers.is_registered(viewport._poll_baker)
    assert baker.wait_idle(30.0)
    image = gpu_run(lambda: draw_interactive(camera.projection_matrix))
    assert textures.table_method == "EXACT" and not textures.provisional
    rendered, _camera = rh.render(16, 16)
    np.testing.assert_allclose(image, rendered, atol=1e-5)
    finished = baker.finished
    wider = camera.projection_matrix.copy()
    wider[0, 0] *= 0.7
    wider[1, 1] *= 0.7                 # a 35 mm lens instead of 50 mm
    gpu_run(lambda: draw_interactive(wider))
    assert not baker.busy() and baker.finished == finished
    assert textures.table_method == "EXACT" and not textures.provisional
    viewport.stop_watching_baker()


def test_voxel_plane_ray_caster_cuts_rays_like_the_object_aligned_stack(addon):
    """Same planes, same segments: the single-pass ray caster with voxel-plane samples and
    without the midpoint split gives the object-aligned slab image (to 1e-4; measured ~1e-6)
    with early termination."""
    from preintegrated_volumes.core import fields
    positions, rgba = fields.random_high_frequency_ramp(seed=3, stops=12)
    obj = rh.add_volume(fields.spherical_harmonic(16), voxel_size=1 / 8,
                        ramp=(positions, rgba), extinction=4.0)
    obj.rotation_euler = (0.3, 0.1, 0.6)
    rh.place_camera((0.3, -4.5, 0.8), lens=50)
    images = {}
    for technique in ("OBJECT_SLABS", "RAYCAST"):
        _set(obj, technique, "PRE_INTEGRATED", 1.0)
        obj.data.piv.ray_samples = "VOXEL_PLANES"
        obj.data.piv.split_segments = False
        images[technique] = rh.render(48, 48)[0]
    assert _metrics().max_abs(images["OBJECT_SLABS"], images["RAYCAST"]) < 1e-4


@pytest.mark.parametrize("rotation, mode, bound", [((0, 0, 0), "DVR", 0.4),
                                                   ((0.3, 0.1, 0.6), "DVR", 0.4),
                                                   ((0.3, 0.1, 0.6), "MIXED", 0.5)])
def test_midpoint_split_cuts_the_linear_scalar_error(addon, rotation, mode, bound):
    """Between voxel-centre planes the trilinear scalar along a ray is cubic, not linear as a
    table lookup assumes. Splitting every segment at its sampled midpoint (the default)
    brings the Fig. 10 case at one sample per voxel closer to the converged reference:
    RMSE at most ``bound`` times the unsplit one (measured 0.25 axis-aligned, 0.30 rotated,
    0.37 rotated and mixed with an isosurface, whose crossing stays linear per half)."""
    from preintegrated_volumes.core import fields
    metrics = _metrics()
    positions, rgba = fields.random_high_frequency_ramp(seed=0, stops=24)
    obj = rh.add_volume(fields.spherical_harmonic(16), voxel_size=1 / 8,
                        ramp=(positions, rgba), extinction=4.0, mode=mode)
    if mode == "MIXED":
        iso = obj.data.piv.isosurfaces.add()
        iso.value, iso.colour, iso.opacity = 0.6, (1.0, 1.0, 1.0), 0.5
    obj.rotation_euler = rotation
    rh.place_camera((0.3, -4.5, 0.8), lens=50)
    _set(obj, "RAYCAST", "PRE_INTEGRATED", 1.0)
    assert obj.data.piv.ray_samples == "VOXEL_PLANES" and obj.data.piv.split_segments
    errors, reference = {}, None
    for split in (False, True):
        obj.data.piv.split_segments = split
        pixels, camera = rh.render(48, 48)
        if reference is None:
            reference = rh.reference(obj, camera)
        errors[split] = metrics.rmse(pixels, reference)
    assert errors[True] <= bound * errors[False], errors


def test_refused_texture_is_retried_at_half_resolution(addon, monkeypatch):
    """There is no 3D-texture size query: a texture the GPU refuses makes the volume drop to
    half resolution with a warning, never a crash."""
    from preintegrated_volumes.renderer import scene_draw, textures
    from preintegrated_volumes.blender import volume_source
    real = textures.volume_texture

    def small_gpu(data, **kwargs):
        if max(data.shape[:3]) > 8:
            raise SystemError("GPUTexture: could not allocate")   # what the gpu module does
        return real(data, **kwargs)

    monkeypatch.setattr(textures, "volume_texture", small_gpu)
    obj = rh.add_volume(np.full((32, 16, 16), 0.5, np.float32), voxel_size=0.125,
                        ramp=rh.linear_ramp(), extinction=0.3)
    rh.place_camera((0, 0, 5), ortho_scale=6.0)
    pixels, _ = rh.render(32, 32)
    assert any("refused" in w for w in scene_draw.FrameStats.warnings)
    assert volume_source.load_object_data(obj).scalar.shape == (8, 8, 8)
    np.testing.assert_allclose(pixels[16, 16, 3], 1 - math.exp(-0.3 * 2.0), atol=1e-4)


def test_a_frame_does_not_depend_on_the_settings_drawn_before(addon):
    """Switching classification and rate back and forth gives the same pixels as drawing the
    state afresh (a stale table stack once capped the ray caster's segments at its length:
    RMSE 3e-2 and three times the frame time)."""
    from preintegrated_volumes.core import fields
    positions, rgba = fields.random_high_frequency_ramp(seed=0)
    obj = rh.add_volume(fields.spherical_harmonic(16), voxel_size=1 / 8,
                        ramp=(positions, rgba), extinction=4.0)
    rh.place_camera((0.3, -4.5, 0.8))
    piv = obj.data.piv
    for classification in ("PRE_CLASSIFIED", "POST_CLASSIFIED"):
        piv.classification, piv.sampling_rate = classification, 1.0
        fresh, _ = rh.render(32, 32)
        piv.classification, piv.sampling_rate = "PRE_INTEGRATED", 4.0
        rh.render(32, 32)
        piv.classification, piv.sampling_rate = classification, 1.0
        again, _ = rh.render(32, 32)
        np.testing.assert_array_equal(again, fresh)

# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene set-up shared by renderer tests and benchmarks: a volume from an array, a camera, a
render through PIV_RENDER, and the CPU reference of the same view. Needs the add-on loaded
as ``preintegrated_volumes`` (tools/addon_loader.py) and registered."""


import numpy as np
import bpy
from mathutils import Matrix, Vector



def set_world_colour(scene, rgb):
    """A world of one colour (the Background node too, where the world has nodes)."""
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.color = rgb
    tree = scene.world.node_tree
    if tree is not None:
        node = next(n for n in tree.nodes if n.type == "BACKGROUND")
        node.inputs["Color"].default_value = (*rgb, 1.0)
        node.inputs["Strength"].default_value = 1.0


def ensure_camera(scene):
    """Blender refuses to render without a camera; add a plain one when the scene has none."""
    if scene.camera is None:
        camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(camera)
        scene.camera = camera
    return scene.camera


def add_volume(array, voxel_size=0.25, ramp=None, extinction=1.0, **settings):
    from preintegrated_volumes import api
    obj = api.add_volume(array, name="TestVolume", voxel_size=voxel_size)
    if ramp is not None:
        positions, rgba = ramp[:2]
        interpolation = ramp[2] if len(ramp) > 2 else "LINEAR"
        api.set_ramp(obj, positions, rgba, extinction=extinction, interpolation=interpolation)
    else:
        obj.data.piv.extinction = extinction
    for key, value in settings.items():
        setattr(obj.data.piv, key, value)
    return obj


def add_flame_grid(obj, flame, name="flame"):
    """Rewrite ``obj``'s VDB file with a second grid ``name`` on the density grid's transform
    (zeros inactive, so its dense box may be smaller and offset: placed by index)."""
    from preintegrated_volumes.blender import vdb
    openvdb = vdb.openvdb_module()
    path = bpy.path.abspath(obj.data.filepath)
    density = openvdb.read(path, "density")
    grid = openvdb.FloatGrid()
    grid.copyFromArray(np.ascontiguousarray(flame, dtype=np.float32))
    grid.transform = density.transform
    grid.name = name
    new_path = path[:-4] + "_fire.vdb"
    openvdb.write(new_path, grids=[density, grid])
    obj.data.filepath = new_path
    obj.data.piv.emission_grid = name
    bpy.context.view_layer.update()
    return new_path


def fluid_domain(cache_directory, frames=(1, 16), remove_lights=False, **domain_settings):
    """Quick Smoke (Smoke + Fire) on a 0.4-scaled cube, as the shared Mantaflow cache was
    made, its cache pointed at ``cache_directory`` (frames ``frames``); the emitter removed,
    and the factory light too with ``remove_lights``. Blender cannot bake here (this wheel's
    Mantaflow aborts the process when it evaluates a domain whose cache settings change, and
    cannot bake in background mode), so the modifier's own evaluation is switched off: the
    extension reads the cache files itself. ``domain_settings`` (FluidDomainSettings names)
    are set before the cache is pointed at, since changing a simulation setting frees the
    domain's cache, which deletes its files."""
    bpy.ops.wm.read_factory_settings(use_empty=False)   # the add-on stays registered
    if remove_lights:
        for obj in [o for o in bpy.data.objects if o.type == "LIGHT"]:
            bpy.data.objects.remove(obj)
    cube = bpy.data.objects["Cube"]
    cube.scale = (0.4, 0.4, 0.4)
    for obj in list(bpy.context.view_layer.objects.selected):
        obj.select_set(False)
    cube.select_set(True)
    bpy.context.view_layer.objects.active = cube
    bpy.ops.object.quick_smoke(style="BOTH")
    domain = next(o for o in bpy.data.objects if o.name.startswith("Smoke Domain"))
    modifier = next(m for m in domain.modifiers if m.type == "FLUID")
    modifier.show_viewport = modifier.show_render = False
    settings = modifier.domain_settings
    settings.cache_type = "ALL"
    settings.resolution_max = 40
    settings.cache_frame_start, settings.cache_frame_end = frames
    for name, value in domain_settings.items():
        setattr(settings, name, value)
    settings.cache_directory = str(cache_directory)
    bpy.data.objects.remove(cube)
    return domain


def place_camera(eye, target=(0.0, 0.0, 0.0), ortho_scale=None, lens=50.0,
                 clip=(0.01, 100.0)):
    scene = bpy.context.scene
    camera = ensure_camera(scene)
    eye, target = Vector(eye), Vector(target)
    camera.location = eye
    camera.rotation_euler = (target - eye).to_track_quat("-Z", "Y").to_euler()
    data = camera.data
    data.clip_start, data.clip_end = clip
    if ortho_scale is not None:
        data.type = "ORTHO"
        data.ortho_scale = ortho_scale
    else:
        data.type = "PERSP"
        data.lens = lens
    bpy.context.view_layer.update()
    return camera


def render(width=48, height=48, transparent=True, world=(0.0, 0.0, 0.0)):
    """Render with PIV_RENDER; returns (pixels (H, W, 4) row 0 bottom, core Camera)."""
    from preintegrated_volumes.renderer.engine import LastRender
    scene = bpy.context.scene
    scene.render.engine = "PIV_RENDER"
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = transparent
    if not transparent:
        set_world_colour(scene, world)
    LastRender.pixels = None
    bpy.ops.render.render()
    assert LastRender.pixels is not None
    return LastRender.pixels, LastRender.camera


def _media_of(obj):
    """(VolumeGrid of the main field, the core.reference_media media of ``obj``, settings):
    the main field and, with an Emission Field, the glowing one."""
    from preintegrated_volumes.core.volume import VolumeGrid
    from preintegrated_volumes.core.reference_media import Medium, co_located
    from preintegrated_volumes.blender.ramp import (emission_transfer_function,
                                                    volume_transfer_function)
    from preintegrated_volumes.blender.settings import snapshot
    from preintegrated_volumes.blender.volume_source import load_object_data
    volume = obj.data
    data = load_object_data(obj)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    grid = VolumeGrid(data.scalar, voxel_size=data.voxel_size,
                      object_matrix=data.centred_matrix(matrix))
    settings = snapshot(volume, bpy.context.evaluated_depsgraph_get(),
                        data.world_centre(matrix))
    media = [Medium(grid, volume_transfer_function(volume), settings.scattering,
                    data.colour if settings.colour else None)]
    if settings.emission and data.emission is not None:
        media.append(Medium(co_located(grid, data.emission), emission_transfer_function(volume)))
    return grid, media, settings


def viewport_image(camera, size, projection=None):
    """What the 3D viewport's draw handler draws for ``camera`` (a core Camera) into a
    ``size``² target, through its own path (``viewport.draw_view``, interactive tables);
    ``projection`` replaces the camera's. Run it inside a GPU context (the ``gpu_run``
    fixture)."""
    from preintegrated_volumes.renderer import viewport
    from preintegrated_volumes.renderer.offscreen import render_to_array
    depsgraph = bpy.context.evaluated_depsgraph_get()
    window = camera.projection_matrix if projection is None else projection

    def draw(targets):
        with targets.opaque.bind():
            viewport.draw_view(depsgraph, Matrix(camera.view_matrix.tolist()),
                               Matrix(np.asarray(window).tolist()), size, size)
    return render_to_array(size, size, draw)


def reference(obj, camera, step=None, depth=None):
    """The converged CPU image of the same volume, transfer function, mode, isosurfaces,
    lighting and camera: the renderer's own settings snapshot, handed to the reference."""
    from preintegrated_volumes.core.reference import render_reference
    grid, media, settings = _media_of(obj)
    if len(media) > 1 or settings.scattering is not None:
        return reference_scene([obj], camera, step=step, depth=depth)
    return render_reference(grid, media[0].tf, camera, step=step,
                            depth=depth, mode=settings.drawn_mode or "ISOSURFACES",
                            shading=settings.shading, lighting=settings.lighting,
                            isosurfaces=list(settings.isosurfaces))


def reference_scene(objects, camera, step=None, depth=None, shadow_step=None):
    """The converged CPU image of several volumes together (each with its Emission Field
    when on, scattering the scene's lights when it scatters, with shadow rays through every
    medium): every medium along each ray at once (core.reference_media.render_media)."""
    from preintegrated_volumes.core.reference_media import render_media
    media, lighting = [], None
    for obj in objects:
        _grid, obj_media, settings = _media_of(obj)
        if settings.shaded or (settings.drawn_mode or "DVR") != "DVR":
            raise NotImplementedError("the multi-media reference has no shading/isosurfaces")
        media += obj_media
        lighting = settings.scene_lighting or lighting
    return render_media(media, camera, step=step, depth=depth, lighting=lighting,
                        shadow_step=shadow_step)


def png_output(scene, size, filepath):
    """PIV_RENDER to ``size``² RGBA PNGs at ``filepath`` on transparent film with the
    Standard view transform, so written pixels are the renderer's premultiplied values."""
    scene.render.engine = "PIV_RENDER"
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"
    scene.render.filepath = str(filepath)


def output_path(name):
    """out/<name> in the repository (git-ignored), for images a person should look at."""
    from addon_loader import REPO_ROOT
    directory = REPO_ROOT / "out"
    directory.mkdir(exist_ok=True)
    return directory / name


def save_png(pixels, name, background=0.0):
    """Premultiplied linear pixels (row 0 bottom) over a grey ``background`` as a PNG in
    out/, for a person to look at."""
    over = pixels[..., :3] + background * (1.0 - pixels[..., 3:4])
    rgba = np.concatenate([over, np.ones_like(pixels[..., 3:4])], axis=-1)
    image = bpy.data.images.new(name, rgba.shape[1], rgba.shape[0], float_buffer=True)
    image.pixels.foreach_set(rgba.astype(np.float32).ravel())
    image.filepath_raw = str(output_path(name))
    image.file_format = "PNG"
    image.save()
    bpy.data.images.remove(image)


def linear_ramp(colour=(1.0, 0.5, 0.25), alpha=1.0):
    return ([0.0, 1.0], [(*colour, alpha), (*colour, alpha)])

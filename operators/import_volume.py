# SPDX-License-Identifier: GPL-3.0-or-later
"""File > Import > Volume for Pre-Integrated Rendering, and drag-and-drop into the viewport.

What each kind of file becomes (docs/design.md §3, §6):

* ``.vdb`` is linked as it is: a new Volume datablock pointing at the file (no copy, spacing
  and transform kept). A file name ending in a frame number (``smoke_0042.vdb``) with
  neighbours of the same pattern becomes a sequence that follows the scene frame, with
  Blender's own convention (the first file plays at frame 1; the run is
  :func:`core.file_sequence.frame_sequence`). The grid and the data range (over every file
  of the sequence) follow the one rule of :mod:`blender.vdb` (docs/design.md §4).
* ``.npy``, ``.raw``, ``.nrrd`` / ``.nhdr`` are read by :mod:`core.readers`, optionally
  downsampled, and written to a VDB through :func:`api.add_volume`.
* TIFF stacks (one multi-page file), several selected image slices, one numbered slice (its
  neighbours are found), or a folder of images are read by :mod:`blender.image_stack`
  (Blender's bundled OpenImageIO, one image per z slice), then written like the above.

This module holds the operator, its rollback and its dialog; what a file holds is read by
the modules above.

An import either completes or changes nothing: on any error the objects, volumes, ramp node
trees and VDB files it created are removed again, the error names the file at fault and the
operator returns ``{'CANCELLED'}``. Several files in one call are one transaction.
"""

import os
import traceback

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, IntVectorProperty, StringProperty)
from bpy_extras.io_utils import ImportHelper

from .. import api
from ..blender.ramp import ensure_ramp_node
from ..core.readers import (VolumeReadError, data_range, downsample_factor_for, format_of,
                            read_volume)
from ..core.file_sequence import display_name, frame_sequence, natural_key
from ..blender import look, vdb
from ..blender.image_stack import (IMAGE_EXTENSIONS, STACK_EXTENSIONS, image_stack_paths,
                                   is_folder, read_image_stack)
from ..blender.volume_source import MAX_TEXTURE_EDGE

VDB_EXTENSIONS = (".vdb",)
# core.readers' formats (core.readers.SUPPORTED_EXTENSIONS), in the order the dialog's
# filter and the messages list them.
READER_EXTENSIONS = (".nrrd", ".nhdr", ".npy", ".raw")
# What the FileHandler accepts (dropping a single PNG/JPEG is left to Blender's image drop).
HANDLER_EXTENSIONS = VDB_EXTENSIONS + READER_EXTENSIONS + STACK_EXTENSIONS
FILTER_GLOB = ";".join("*" + e for e in HANDLER_EXTENSIONS + IMAGE_EXTENSIONS[2:])

_AUTO_GRID = "__AUTO__"


# ------------------------------------------------------------------------------------------
# file kinds


def file_kind(path):
    """'VDB', 'READER', 'IMAGE', 'FOLDER' or None (unknown / nothing selected)."""
    if not path:
        return None
    if is_folder(path):
        return "FOLDER"
    ext = os.path.splitext(path)[1].lower()
    if ext in VDB_EXTENSIONS:
        return "VDB"
    if format_of(path) is not None:  # a format core.readers reads
        return "READER"
    if ext in IMAGE_EXTENSIONS:
        return "IMAGE"
    return None


# ------------------------------------------------------------------------------------------
# the dialog's grid list (grids and the rule from blender/vdb.py)


_grid_items_cache = {}


def grid_enum_items(path):
    """EnumProperty items: 'Automatic' (:func:`blender.vdb.default_grid`) then the scalar
    grids of ``path`` in file order (only 'Automatic' when it cannot be read). Cached:
    Blender needs the strings kept alive."""
    key = None
    if path and os.path.isfile(path) and file_kind(path) == "VDB":
        try:
            st = os.stat(path)
            key = (path, st.st_mtime_ns, st.st_size)
        except OSError:
            key = None
    if key in _grid_items_cache:
        return _grid_items_cache[key]
    scalar = []
    if key is not None:
        try:
            grids = vdb.list_grids(path)
        except VolumeReadError:
            grids = []
        scalar = vdb.scalar_grids(grids)
        auto = vdb.default_grid(grids)
    else:
        auto = None
    items = [(_AUTO_GRID, "Automatic",
              "The 'density' grid, else the first scalar grid of the file"
              + (f" (here: '{auto}')" if auto else ""))]
    items += [(n, n, f"Grid '{n}' ({k} values)") for n, k in scalar]
    if len(_grid_items_cache) > 32:
        _grid_items_cache.clear()
    _grid_items_cache[key] = items
    return items


def _grid_items(self, _context):
    return grid_enum_items(_operator_first_path(self))


# ------------------------------------------------------------------------------------------
# the operator


def _operator_first_path(op):
    names = [f.name for f in op.files if f.name] if hasattr(op, "files") else []
    if names:
        return os.path.join(op.directory or os.path.dirname(op.filepath), names[0])
    return op.filepath or op.directory


class _Cancel(Exception):
    """Import aborted with a message naming the file."""


class PIV_OT_import_volume(bpy.types.Operator, ImportHelper):
    """Import a volume (OpenVDB, NRRD, NumPy, RAW, TIFF stack or image folder) for
    pre-integrated rendering"""
    bl_idname = "piv.import_volume"
    bl_label = "Volume for Pre-Integrated Rendering"
    bl_options = {'REGISTER', 'UNDO', 'PRESET'}

    filename_ext = ".vdb"
    # SKIP_SAVE: a path remembered from the last run must not look like a dropped file.
    filepath: StringProperty(
        name="File Path", subtype='FILE_PATH', options={'HIDDEN', 'SKIP_SAVE', 'SKIP_PRESET'},
        description="Volume file, numbered slice or folder of image slices to import")
    filter_glob: StringProperty(default=FILTER_GLOB, options={'HIDDEN', 'SKIP_PRESET'})
    filter_folder: BoolProperty(default=True, options={'HIDDEN', 'SKIP_PRESET'})
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE', 'SKIP_PRESET'})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement,
                              options={'HIDDEN', 'SKIP_SAVE', 'SKIP_PRESET'})

    # OpenVDB
    grid_name: StringProperty(
        name="Grid Name", default="", options={'SKIP_SAVE', 'SKIP_PRESET'},
        description="Grid to render, by name (overrides Grid; empty: the Grid choice, else "
                    "'density' or the first scalar grid)")
    use_sequence: BoolProperty(
        name="Detect Sequence", default=True,
        description="A VDB file name ending in a frame number, with numbered neighbours, "
                    "becomes a sequence that follows the scene frame")
    use_relative_path: BoolProperty(
        name="Relative Path", default=True,
        description="Link VDB files with a path relative to the saved .blend file")

    # RAW
    raw_dimensions: IntVectorProperty(
        name="Dimensions", size=3, default=(64, 64, 64), min=1, soft_max=4096,
        description="Voxels along x, y and z of a RAW file")
    raw_dtype: EnumProperty(
        name="Data Type", default="uint8",
        items=(("uint8", "8-bit Unsigned", "unsigned char"),
               ("int8", "8-bit Signed", "signed char"),
               ("uint16", "16-bit Unsigned", "unsigned short"),
               ("int16", "16-bit Signed", "short"),
               ("uint32", "32-bit Unsigned", "unsigned int"),
               ("int32", "32-bit Signed", "int"),
               ("float32", "32-bit Float", "float"),
               ("float64", "64-bit Float", "double")),
        description="Element type of a RAW file")
    raw_endianness: EnumProperty(
        name="Byte Order", default="little",
        items=(("little", "Little Endian", "Least significant byte first (x86, ARM)"),
               ("big", "Big Endian", "Most significant byte first")),
        description="Byte order of multi-byte RAW values")
    raw_header_bytes: IntProperty(
        name="Header Offset", default=0, min=-1,
        description="Bytes to skip at the start of a RAW file (-1: the data is the last "
                    "x·y·z·size bytes of the file)")
    raw_axis_order: EnumProperty(
        name="Axis Order", default="C",
        items=(("C", "X fastest", "x varies fastest in the file, then y, then z (most "
                                  "RAW dumps, VTK, NRRD)"),
               ("F", "Z fastest", "z varies fastest in the file, then y, then x")),
        description="Order of the voxels in a RAW file")

    # geometry and data
    spacing: FloatVectorProperty(
        name="Spacing", size=3, default=(1.0, 1.0, 1.0), min=1e-9, soft_min=1e-4,
        precision=4, subtype='XYZ',
        description="Voxel size in Blender units (RAW, NumPy and image slices; NRRD and "
                    "OpenVDB files keep their own)")
    image_channel: EnumProperty(
        name="Channel", default="LUMINANCE",
        items=(("LUMINANCE", "Luminance", "Greyscale images as they are; RGB images by "
                                          "Rec. 709 luminance"),
               ("FIRST", "First Channel", "The first channel (red of RGB)")),
        description="Which value of a slice pixel becomes the scalar")
    range_mode: EnumProperty(
        name="Data Range", default="MINMAX",
        items=(("MINMAX", "Min / Max", "Map the data minimum to 0 and the maximum to 1"),
               ("PERCENTILE", "Percentile", "Map the low and high percentiles to 0 and 1 "
                                            "(ignores outliers)")),
        description="Which data values map to the ends of the transfer function")
    percentile_low: FloatProperty(
        name="Low", default=0.5, min=0.0, max=100.0, precision=2, subtype='PERCENTAGE',
        description="Percentile mapped to scalar 0")
    percentile_high: FloatProperty(
        name="High", default=99.5, min=0.0, max=100.0, precision=2, subtype='PERCENTAGE',
        description="Percentile mapped to scalar 1")
    downsample_auto: BoolProperty(
        name="Auto Downsample", default=False,
        description=f"Downsample just enough to fit the {MAX_TEXTURE_EDGE}³ texture limit")
    downsample: IntProperty(
        name="Downsample", default=1, min=1, max=64,
        description="Box-filter by this factor per axis before writing the VDB (1: full "
                    "resolution); OpenVDB files are linked as they are")

    # Items come from the selected file. EnumProperty takes no 'SKIP_PRESET', but SKIP_SAVE
    # also keeps a property out of operator presets (is_skip_preset), so a preset never names
    # a grid that another file lacks.
    grid: EnumProperty(
        name="Grid", items=_grid_items, options={'SKIP_SAVE'},
        description="Scalar grid of the VDB file to render")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    # -- UI -----------------------------------------------------------------------------

    def invoke(self, context, event):
        props = self.properties
        dropped = props.is_property_set("filepath") or (
            props.is_property_set("directory") and any(f.name for f in self.files))
        if dropped:  # drag and drop (FileHandler) or a script: options in a popup
            names = [f.name for f in self.files if f.name]
            title = (f"Import {len(names)} files" if len(names) > 1
                     else os.path.basename(_operator_first_path(self)) or self.bl_label)
            return context.window_manager.invoke_props_dialog(
                self, confirm_text="Import", title=title, translate=False)
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def draw(self, context):
        draw_options(self.layout, self)

    # -- import ---------------------------------------------------------------------------

    def execute(self, context):
        snapshot = _Snapshot()
        created, warnings = [], []
        wm = context.window_manager
        wm.progress_begin(0, 100)
        current = _operator_first_path(self)
        try:
            jobs = self._jobs()
            for index, (kind, path, extra) in enumerate(jobs):
                current = path

                def progress(done, total, _i=index):
                    wm.progress_update(int(100 * (_i + done / max(total, 1)) / len(jobs)))

                if kind == "VDB":
                    obj = self._link_vdb(context, path, extra, warnings)
                else:
                    obj = self._write_volume(kind, path, extra, warnings, snapshot, progress)
                created.append(obj)
                progress(1, 1)
            self._place(context, created)
        except MemoryError:
            snapshot.rollback()
            self.report({'ERROR'}, f"{current}: not enough memory to import this volume; "
                                   "set a Downsample factor (or Auto Downsample)")
            return {'CANCELLED'}
        except (VolumeReadError, _Cancel) as error:
            snapshot.rollback()
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        except Exception as error:  # a library error we did not foresee: still no changes
            snapshot.rollback()
            traceback.print_exc()
            self.report({'ERROR'}, f"{current}: import failed ({type(error).__name__}: {error})")
            return {'CANCELLED'}
        finally:
            wm.progress_end()
        for message in warnings:
            self.report({'WARNING'}, message)
        self.report({'INFO'}, "Imported " + ", ".join(obj.name for obj in created))
        return {'FINISHED'}

    def _jobs(self):
        """[(kind, path, extra)] for everything selected; one image stack at most."""
        directory = self.directory
        names = [f.name for f in self.files if f.name]
        if names:
            base = directory or os.path.dirname(self.filepath)
            paths = [os.path.join(base, n) for n in names]
        elif self.filepath:
            paths = [self.filepath]
        elif directory:
            paths = [directory]
        else:
            raise _Cancel("No file selected")
        # A folder accepted in the file browser arrives as a filepath ending in a separator.
        paths = [bpy.path.abspath(p) for p in paths]
        jobs, images, seen = [], [], set()
        for path in paths:
            kind = file_kind(path)
            if kind is None:
                raise VolumeReadError(path, "unsupported file type; supported: "
                                            + ", ".join(HANDLER_EXTENSIONS + IMAGE_EXTENSIONS[2:])
                                            + " or a folder of images")
            if kind not in ("FOLDER",) and not os.path.isfile(path):
                raise VolumeReadError(path, "file not found")
            if kind == "VDB":
                if path in seen:
                    continue
                first, run = frame_sequence(path) if self.use_sequence else (None, [path])
                seen.update(run)
                jobs.append(("VDB", path, (first, run)))
            elif kind == "READER":
                jobs.append(("READER", path, None))
            elif kind == "FOLDER":
                jobs.append(("IMAGES", path, image_stack_paths(path)))
            else:
                images.append(path)
        if len(images) == 1:
            jobs.append(("IMAGES", images[0], image_stack_paths(images[0])))
        elif images:
            images.sort(key=natural_key)
            jobs.append(("IMAGES", images[0], images))
        return jobs

    def _range_options(self):
        mode = "percentile" if self.range_mode == "PERCENTILE" else "minmax"
        if mode == "percentile" and not self.percentile_low < self.percentile_high:
            raise _Cancel(f"percentile low ({self.percentile_low}) must be below high "
                          f"({self.percentile_high})")
        return mode, self.percentile_low, self.percentile_high

    def _read(self, kind, path, extra, progress):
        spacing = tuple(self.spacing)
        if kind == "IMAGES":
            return read_image_stack(extra, spacing, self.image_channel, progress)
        fmt = format_of(path)
        if fmt == "raw":
            return read_volume(path, shape=tuple(self.raw_dimensions), dtype=self.raw_dtype,
                               endianness=self.raw_endianness,
                               header_bytes=self.raw_header_bytes, spacing=spacing,
                               order=self.raw_axis_order)
        if fmt == "npy":
            return read_volume(path, spacing=spacing)
        return read_volume(path)  # NRRD: the header gives the spacing

    def _write_volume(self, kind, path, extra, warnings, snapshot, progress):
        mode, low, high = self._range_options()
        volume_file = self._read(kind, path, extra, lambda d, t: progress(0.6 * d / t, 1))
        progress(0.6, 1)
        factor = int(self.downsample)
        if self.downsample_auto:
            factor = max(factor, downsample_factor_for(volume_file.shape, MAX_TEXTURE_EDGE))
        if factor > 1:
            volume_file = volume_file.downsampled(factor)
        progress(0.7, 1)
        shape = volume_file.shape
        if max(shape) > MAX_TEXTURE_EDGE:
            suggest = factor * downsample_factor_for(shape, MAX_TEXTURE_EDGE)
            warnings.append(
                f"{path}: {'x'.join(map(str, shape))} voxels exceed the {MAX_TEXTURE_EDGE}³ "
                f"texture limit and will be drawn at reduced resolution; import with "
                f"Downsample {suggest} (or Auto Downsample) to control the filtering")
        lo, hi = data_range(volume_file.data, mode, low, high)
        progress(0.8, 1)
        if kind == "IMAGES" and file_kind(path) != "FOLDER" and len(extra) > 1:
            name = display_name(extra[0], strip_frame=True)
        else:
            name = display_name(path)
        snapshot.watch_cache()
        obj = api.add_volume(volume_file.data, name=name, voxel_size=volume_file.voxel_size,
                             value_range=(lo, hi))
        snapshot.files.append(bpy.path.abspath(obj.data.filepath))
        return obj

    def _link_vdb(self, context, path, extra, warnings):
        first, run = extra
        mode, low, high = self._range_options()
        name = self.grid_name.strip()
        if not name and self.grid != _AUTO_GRID:
            name = self.grid
        name = vdb.choose_grid(path, name or None)
        files = run
        vdb.check_finite(path, name)   # the selected frame: refuse NaN/inf now, not at render
        # One range for the whole sequence, so the ramp means the same on every frame.
        (lo, hi), shape = vdb.sequence_value_range(files, name, mode, low, high)
        if max(shape) > MAX_TEXTURE_EDGE:
            suggest = downsample_factor_for(shape, MAX_TEXTURE_EDGE)
            warnings.append(
                f"{path}: grid {name!r} ({'x'.join(map(str, shape))} voxels) exceeds the "
                f"{MAX_TEXTURE_EDGE}³ texture limit and is drawn at 1/{suggest} resolution")

        display = display_name(path, strip_frame=first is not None)
        volume = bpy.data.volumes.new(display)
        filepath = files[0] if first is not None else path
        if self.use_relative_path and bpy.data.filepath:
            try:
                filepath = bpy.path.relpath(filepath)
            except ValueError:  # another drive on Windows
                pass
        volume.filepath = filepath
        if first is not None:
            # Blender's convention: the file numbered `first` plays at frame 1.
            volume.is_sequence = True
            volume.frame_start = 1
            volume.frame_duration = len(run)
            volume.frame_offset = first - 1
            volume.sequence_mode = 'CLIP'
        volume.piv.grid_name = name
        volume.piv.value_min, volume.piv.value_max = lo, hi
        ensure_ramp_node(volume)
        volume.piv.enabled = True
        obj = bpy.data.objects.new(display, volume)
        context.collection.objects.link(obj)
        # A simulation's frames get the look Use Pre-Integrated Display gives its domain.
        summary = look.apply_look(obj, volume, files, name, (lo, hi))
        if summary:
            warnings.extend(f"{display}: {line}" for line in volume.piv.material_notes.splitlines())
        return obj

    def _place(self, context, objects):
        if not objects:
            return
        cursor = context.scene.cursor.location
        view_layer = context.view_layer
        for obj in list(view_layer.objects.selected):
            obj.select_set(False)
        for obj in objects:
            obj.location = cursor
            obj.select_set(True)
        view_layer.objects.active = objects[-1]


# ------------------------------------------------------------------------------------------
# rollback


class _Snapshot:
    """What existed before an import, so a failed one can remove everything it made: new
    objects, volumes and node trees (ramps) in bpy.data, and new files in the VDB cache."""

    def __init__(self):
        self.ids = {name: {block.session_uid for block in getattr(bpy.data, name)}
                    for name in ("objects", "volumes", "node_groups")}
        self.files = []
        self.cache = None  # (directory, names before) once a VDB is about to be written

    def watch_cache(self):
        if self.cache is None:
            directory = api.cache_directory()
            self.cache = (directory, set(os.listdir(directory)))

    def rollback(self):
        for name in ("objects", "volumes", "node_groups"):
            collection = getattr(bpy.data, name)
            for block in [b for b in collection if b.session_uid not in self.ids[name]]:
                collection.remove(block)
        files = list(self.files)
        if self.cache is not None and os.path.isdir(self.cache[0]):
            directory, before = self.cache
            files += [os.path.join(directory, n) for n in set(os.listdir(directory)) - before]
        for path in set(files):
            try:
                os.remove(path)
            except OSError:
                pass
        self.files.clear()


# ------------------------------------------------------------------------------------------
# UI


def draw_options(layout, op):
    """The operator's options, showing only what the selected file type uses."""
    kind = file_kind(_operator_first_path(op))
    fmt = format_of(_operator_first_path(op) or "")
    layout.use_property_split = True
    layout.use_property_decorate = False

    if kind in (None, "VDB"):
        header, body = layout.panel("PIV_import_vdb", default_closed=False)
        header.label(text="OpenVDB")
        if body:
            body.prop(op, "grid")
            body.prop(op, "grid_name")
            body.prop(op, "use_sequence")
            body.prop(op, "use_relative_path")
    if kind is None or fmt == "raw":
        header, body = layout.panel("PIV_import_raw", default_closed=False)
        header.label(text="RAW")
        if body:
            body.prop(op, "raw_dimensions")
            body.prop(op, "raw_dtype")
            body.prop(op, "raw_endianness")
            body.prop(op, "raw_header_bytes")
            body.prop(op, "raw_axis_order")
    if kind in (None, "IMAGE", "FOLDER"):
        header, body = layout.panel("PIV_import_images", default_closed=False)
        header.label(text="Image Slices")
        if body:
            body.prop(op, "image_channel")
    header, body = layout.panel("PIV_import_data", default_closed=False)
    header.label(text="Data")
    if body:
        if kind != "VDB" and fmt != "nrrd":
            body.prop(op, "spacing")
        body.prop(op, "range_mode")
        if op.range_mode == "PERCENTILE":
            col = body.column(align=True)
            col.prop(op, "percentile_low")
            col.prop(op, "percentile_high")
        if kind != "VDB":
            body.prop(op, "downsample_auto")
            row = body.row()
            row.enabled = not op.downsample_auto
            row.prop(op, "downsample")


def menu_func_import(self, context):
    self.layout.operator(PIV_OT_import_volume.bl_idname, text=PIV_OT_import_volume.bl_label)


class PIV_FH_volume(bpy.types.FileHandler):
    bl_idname = "PIV_FH_volume"
    bl_label = "Volume for Pre-Integrated Rendering"
    bl_import_operator = "piv.import_volume"
    bl_file_extensions = ";".join(HANDLER_EXTENSIONS)

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == 'VIEW_3D'


classes = (PIV_OT_import_volume, PIV_FH_volume)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(menu_func_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_func_import)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    _grid_items_cache.clear()

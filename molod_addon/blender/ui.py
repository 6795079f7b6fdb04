"""Panels: the 3D view sidebar's "molod" tab, the MOLOD engine's render settings, the
File > Import, File > External Data and View > Cameras entries."""

import os
import time

import bpy
import numpy as np

from . import colour_panel, external_data, operators, viewport
from . import scene as molod_scene
from .styles import BLENDER_STYLES
from ..core.errors import LodFormatError
from ..core.framing import view_distances
from ..core.settings import belonging_to, shown

__all__ = ["CLASSES", "menu_import", "menu_cameras", "menu_external_data", "lod_place",
           "statistics_lines"]


class MOLOD_PT_data_sets(bpy.types.Panel):
    bl_label = "molod"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "molod"

    def draw(self, context):
        layout = self.layout
        row = layout.row(align=True)
        row.operator(operators.MOLOD_OT_import_structure.bl_idname, text="Import Structure",
                     icon="IMPORT")
        row.operator(operators.MOLOD_OT_open_lod.bl_idname, text="Open .lod",
                     icon="FILE_FOLDER")
        obj = context.active_object
        if obj is None or not obj.molod.lod_path:
            layout.label(text="Select a data set (an Empty with a .lod)")
            return
        path = external_data.lod_file(obj)
        try:
            summary = molod_scene.open_dataset(path).summary()
        except LodFormatError as error:
            _draw_unopened(layout, obj, path, str(error))
        else:
            column = layout.column(align=True)
            for line in summary:
                column.label(text=line)
            # where the file is, and a button to its folder: a path field in the narrow
            # sidebar shows only the path's middle
            row = column.row()
            row.label(text=lod_place(path))
            row.operator("wm.path_open", text="", icon="FILEBROWSER",
                         emboss=False).filepath = os.path.dirname(path)
            for message in viewport.last_errors:
                if message.startswith(path):  # the place is shown above: the problem alone
                    layout.label(text=message[len(path):].lstrip(": ").capitalize(),
                                 icon="ERROR")
            _draw_outside_the_blend(layout, obj, path)
        layout.operator(operators.MOLOD_OT_camera_frame_selected.bl_idname,
                        text="Frame with Camera", icon="VIEW_CAMERA")


def _draw_unopened(layout, obj, path, error):
    """Why the active data set's file does not open, its path (to point it at the file
    elsewhere), what it was built from, and Rebuild."""
    box = layout.box()
    column = box.column(align=True)
    problem = "The .lod file is missing" if not os.path.exists(path) else (
        error[len(path):].lstrip(": ").capitalize())
    column.label(text=problem, icon="ERROR")
    box.prop(obj.molod, "lod_path", text="")
    source = obj.molod.source
    if not source.kept:
        column.label(text="No structure file is kept to rebuild it")
        column.label(text="from: import the structure again")
        return
    built = f"Built from {os.path.basename(source.path) or source.pdb_id}"
    if source.assembly:
        built += f", assembly {source.assembly}"
    column.label(text=built, icon="FILE")
    box.prop(source, "path", text="")
    box.operator(operators.MOLOD_OT_rebuild_lod.bl_idname, text="Rebuild", icon="FILE_REFRESH")


def lod_place(path):
    """Where the .lod file at `path` is kept, in a few words that fit the sidebar."""
    folder = os.path.dirname(os.path.abspath(path))
    if bpy.data.filepath:
        blend_folder = os.path.dirname(os.path.abspath(bpy.data.filepath))
        if external_data.blend_relative(path, blend_folder) is not None:
            return "File beside the .blend"
    if folder == str(operators.user_cache_dir()):
        return "File in the user cache"
    return f"File in {os.path.basename(folder) or folder}"


def _draw_outside_the_blend(layout, obj, path):
    """A data set of a saved .blend whose file lies outside its folder does not travel with
    it: say so, with the operator that collects it."""
    if not bpy.data.filepath or external_data.library_of(obj) is not None:
        return
    folder = os.path.dirname(os.path.abspath(bpy.data.filepath))
    if external_data.blend_relative(path, folder) is not None:
        return
    column = layout.column(align=True)
    column.label(text="Outside the .blend's folder", icon="INFO")
    column.operator(operators.MOLOD_OT_collect_lod_files.bl_idname,
                    text="Collect Beside the .blend", icon="PACKAGE")


def _choice(layout, data, name):
    """An enum setting with its name beside it (without a property split, the sidebar's
    layout, a menu shows only the chosen item)."""
    row = layout.row()
    row.label(text=data.bl_rna.properties[name].name)
    row.prop(data, name, text="")


def _draw_settings_of(layout, data, name):
    """The settings of `data` that belong to its setting `name` (a mode's, a style's or an
    effect's: :func:`core.settings.belonging_to`) and that panels show for the choices it
    has made (:func:`core.settings.shown`)."""
    for setting in belonging_to(name):
        if not shown(setting, data):
            continue
        if setting.kind == "ENUM":
            _choice(layout, data, setting.name)
        else:
            layout.prop(data, setting.name, slider=setting.slider)


class _DataSetSubpanel:
    """A subpanel of the molod tab about the active data set, shown only when there is one."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "molod"
    bl_parent_id = "MOLOD_PT_data_sets"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and bool(context.active_object.molod.lod_path)


class MOLOD_PT_colour(_DataSetSubpanel, bpy.types.Panel):
    bl_label = "Colour"
    bl_order = 0

    def draw(self, context):
        layout = self.layout  # no property split: the sidebar is too narrow for its labels
        settings = context.active_object.molod
        _choice(layout, settings, "colour_scheme")
        _choice(layout, settings, "coarse_colour")
        colour_panel.draw_colour(layout, settings)


class MOLOD_PT_level_of_detail(_DataSetSubpanel, bpy.types.Panel):
    bl_label = "Level of detail"
    bl_order = 2

    def draw(self, context):
        layout = self.layout  # no property split: the sidebar is too narrow for its labels
        settings = context.active_object.molod
        _choice(layout, settings, "lod_mode")
        layout.prop(settings, "basic_level")
        _draw_settings_of(layout, settings, "lod_mode")
        if settings.lod_mode == "DISTANCE":
            _draw_view_distance(layout, context)
        elif settings.lod_mode == "FRAMERATE":
            _draw_framerate(layout, context.active_object.name)
        layout.prop(settings, "gpu_budget_mb")
        _choice(layout, settings, "style")  # the colour scheme: the Colour panel
        _draw_settings_of(layout, settings, "style")
        layout.prop(settings, "frustum_culling")
        layout.prop(settings, "occlusion_culling")
        _choice(layout, settings, "debug_overlay")
        layout.operator(operators.MOLOD_OT_realize.bl_idname, icon="POINTCLOUD_DATA")
        layout.operator(operators.MOLOD_OT_place_lattice.bl_idname, icon="MOD_ARRAY")


def _draw_view_distance(layout, context):
    """How far this 3D view is from the active data set, in Å along the view direction, as
    Distance mode measures it (nothing outside a 3D view or for a file that cannot be read)."""
    region = context.region_data
    if region is None or not hasattr(region, "view_matrix"):
        return
    try:
        box_min, box_max, model = molod_scene.dataset_box(context.active_object)
    except LodFormatError:
        return  # the data set's panel says why
    centre, nearest = view_distances(box_min, box_max, np.array(region.view_matrix) @ model)
    column = layout.column(align=True)  # two short lines: the sidebar is narrow
    column.label(text=f"View is {centre:,.0f} Å from the centre" if centre >= 0 else
                 f"The centre is {-centre:,.0f} Å behind the view", icon="DRIVER_DISTANCE")
    column.label(text=f"and {nearest:,.0f} Å from the nearest page", icon="BLANK1")


#: The frame-rate mode's phases, as icons.
_FRAMERATE_ICONS = {"MEASURING": "TIME", "COARSER": "TRIA_DOWN", "HOLDING": "CHECKMARK",
                    "COARSEST": "INFO", "FLOOR": "ERROR"}


def _draw_framerate(layout, name):
    """What the frame-rate mode of data set `name` measured and will do next: it acts only on
    frames drawn (the 3D views redraw by themselves while it measures)."""
    state = viewport.framerate_state(name)
    column = layout.column(align=True)
    if state is None:
        column.label(text="Measures once a 3D view draws it", icon="TIME")
        return
    first, second = state.lines(time.perf_counter())
    column.label(text=first, icon=_FRAMERATE_ICONS[state.phase])
    column.label(text=second, icon="BLANK1")


class MOLOD_PT_statistics(_DataSetSubpanel, bpy.types.Panel):
    bl_label = "Last frame"
    bl_order = 3

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        try:
            molod_scene.open_dataset(external_data.lod_file(obj))
        except LodFormatError:
            layout.label(text="Not drawn: its .lod file does not open")
            return
        stats = viewport.last_stats.get(obj.name)
        if stats is None:
            layout.label(text="Not drawn yet")
            return
        column = layout.column(align=True)
        for text, icon in statistics_lines(stats, obj.molod.style):
            column.label(text=text, icon=icon)


def statistics_lines(stats, style):
    """The Last frame panel's lines, (text, icon), for a frame's `stats` (the renderer's
    FrameStats as a dict) drawn in `style`: each short enough for the sidebar."""
    lines = [(f"Pages: {stats['pages_visible']:,} seen of {stats['pages_total']:,}", "NONE"),
             (f"    {stats['pages_resident']:,} on the GPU", "NONE"),
             (f"Points: {stats['points_drawn']:,}", "NONE"),
             (f"    of {stats['points_total']:,} atoms", "NONE")]
    lines += [(f"    level {level}: {count:,}", "NONE")
              for level, count in sorted(stats["points_drawn_per_level"].items())]
    if stats["points_occluded"]:
        lines += [(f"Hidden: {stats['points_occluded']:,} points", "NONE"),
                  (f"    in {stats['occlusion_passes']} passes", "NONE")]
    lines.append((f"Uploaded: {stats['pages_uploaded']:,} pages", "NONE"))
    lines.append((f"GPU: {stats['gpu_bytes'] / 1e6:,.0f} MB", "NONE"))
    if stats["pages_overflow"]:
        lines += [(f"{stats['pages_overflow']:,} pages over the budget", "INFO"),
                  ("drawn coarsely", "BLANK1")]
    lines += BLENDER_STYLES[style].statistics(stats)
    lines.append((f"Frame: {stats['frame_ms']:.1f} ms", "NONE"))
    lines.append((f"    CPU {stats['plan_ms']:.1f} ms, {stats['gpu_waits']} GPU waits", "NONE"))
    return lines


def _draw_shading(layout, settings):
    """Ambient occlusion and edges (scene settings), in the sidebar and render settings."""
    for toggle in ("ambient_occlusion", "edges"):
        layout.prop(settings, toggle)
        column = layout.column()
        column.active = getattr(settings, toggle)
        _draw_settings_of(column, settings, toggle)


class MOLOD_PT_effects(bpy.types.Panel):
    bl_label = "Effects"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "molod"
    bl_parent_id = "MOLOD_PT_data_sets"
    bl_order = 1  # open, after Colour: what a first picture looks like is set there

    def draw(self, context):
        layout = self.layout  # no property split: the sidebar is too narrow for its labels
        settings = context.scene.molod
        _draw_shading(layout, settings)
        region = context.region_data
        if region is not None and region.view_perspective == "CAMERA":
            layout.label(text="Depth of field: the camera's own",
                         icon="CAMERA_DATA")
        else:
            layout.prop(settings, "viewport_dof")
            column = layout.column()
            column.active = settings.viewport_dof
            _draw_settings_of(column, settings, "viewport_dof")
        layout.prop(settings, "dof_max_coc")


class MOLOD_PT_render(bpy.types.Panel):
    bl_label = "molod"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {"MOLOD"}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        settings = context.scene.molod
        layout.prop(settings, "supersampling")
        layout.prop(context.scene.render, "film_transparent")
        layout.prop(settings, "framerate_in_renders")
        _draw_shading(layout, settings)
        layout.label(text="Depth of field: the camera's (its Object Data properties)",
                     icon="CAMERA_DATA")
        layout.prop(settings, "dof_max_coc")


def menu_cameras(self, context):
    self.layout.separator()
    self.layout.operator(operators.MOLOD_OT_camera_frame_selected.bl_idname)


def menu_external_data(self, context):
    self.layout.separator()
    self.layout.operator(operators.MOLOD_OT_collect_lod_files.bl_idname)


def menu_import(self, context):
    self.layout.operator(operators.MOLOD_OT_import_structure.bl_idname,
                         text="Molecular structure (molod)")
    self.layout.operator(operators.MOLOD_OT_open_lod.bl_idname,
                         text="Level-of-detail file (molod .lod)")


CLASSES = (MOLOD_PT_data_sets, MOLOD_PT_colour, MOLOD_PT_effects, MOLOD_PT_level_of_detail,
           MOLOD_PT_statistics, MOLOD_PT_render)

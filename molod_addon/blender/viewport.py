"""
The 3D viewport: a ``SpaceView3D`` draw handler that draws every visible data set with the
renderer, depth-composited with the rest of the scene, in every 3D view and every shading
mode; in Rendered mode only with the MOLOD engine (Cycles and EEVEE draw realized points).

Blender redraws a 3D view when its view or the scene changes (a data set's settings are
object properties, so changing one redraws); nothing is drawn or uploaded otherwise. The
renderer keeps its pages between redraws, so a redraw of an unchanged view uploads nothing.
"""

import bpy
import numpy as np

from . import scene as molod_scene
from ..core.frame import FRAME_KEYS

__all__ = ["register", "unregister", "draw_scene", "last_stats", "last_errors"]

#: Statistics of each data set's last viewport frame, by object name, in the JSON form of
#: ``FrameStats.as_dict`` (the panel shows them).
last_stats = {}
#: Messages of the last viewport frame about data sets that could not be drawn (each names
#: its file).
last_errors = []

_handle = None


def register():
    global _handle
    if _handle is None:
        _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_VIEW")


def unregister():
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, "WINDOW")
        _handle = None
    molod_scene.release_renderer("viewport")  # its GPU pages go with it
    last_stats.clear()
    last_errors.clear()


def draw_scene(depsgraph, view, projection, size, target, visible=None, target_has_depth=True,
               view_lens_mm=None):
    """
    Draw the data sets of `depsgraph` into `target` with depth, as the 3D view does, with the
    scene's ambient occlusion and edges, and depth of field: the camera's when the view looks
    through the scene camera, the scene's viewport setting otherwise.

    Parameters
    ----------
    depsgraph : bpy.types.Depsgraph
    view, projection : ndarray, shape=(4, 4)
        The 3D view's view and window matrices.
    size : (int, int)
        The region's width and height in pixels.
    target : GPUFrameBuffer
        The 3D view's framebuffer, where add-ons draw (see
        :meth:`~..render.renderer.Renderer.draw`).
    visible : callable, optional
        ``visible(object)`` -> bool, the 3D view's own visibility of an object.
    target_has_depth : bool
        False where the view gives add-ons no depth (Material Preview without overlays).
    view_lens_mm : float, optional
        The focal length of a view that does not look through the scene camera (the 3D
        view's lens); None: the view is the camera's.

    Returns
    -------
    FrameStats
        The renderer's statistics of the frame.
    """
    errors = []
    items = molod_scene.scene_items(depsgraph, errors.append, visible)
    scene = depsgraph.scene
    try:
        if view_lens_mm is None:
            depth_of_field = molod_scene.camera_depth_of_field(depsgraph, view,
                                                               scene.molod.dof_max_coc)
        else:
            depth_of_field = molod_scene.view_depth_of_field(scene, view, view_lens_mm)
    except ValueError as error:
        errors.append(f"{error}; the view is drawn without it")
        depth_of_field = None
    stats = molod_scene.renderer("viewport").draw(
        items, view, projection, size, target=target, target_is_overlay=True,
        target_has_depth=target_has_depth, depth_of_field=depth_of_field,
        **molod_scene.screen_effects(scene))
    _remember([item.name for item in items], stats, errors + stats.errors)
    return stats


def _draw():
    context = bpy.context
    space = context.space_data
    if space.shading.type == "RENDERED" and context.scene.render.engine != "MOLOD":
        return  # Cycles or EEVEE draw the view (with realized points)
    region, region_data = context.region, context.region_data
    import gpu

    # Blender 4.3 gives POST_VIEW handlers an empty depth buffer in Material Preview without
    # overlays (measured in tests/gui): draw over the scene there rather than not at all
    has_depth = space.overlay.show_overlays or space.shading.type not in ("MATERIAL", "RENDERED")
    stats = draw_scene(
        context.evaluated_depsgraph_get(), np.array(region_data.view_matrix),
        np.array(region_data.window_matrix), (region.width, region.height),
        gpu.state.active_framebuffer_get(),
        visible=lambda obj: obj.visible_in_viewport_get(space), target_has_depth=has_depth,
        view_lens_mm=None if region_data.view_perspective == "CAMERA" else space.lens)
    if stats.items:
        for other in context.area.regions:  # the sidebar's live statistics
            if other.type == "UI":
                other.tag_redraw()


def _remember(names, stats, errors):
    for message in errors:
        if message not in last_errors:  # once, not on every redraw
            print(f"molod: {message}")
    last_errors[:] = errors
    # the frame's time and its surface lists (shared by the surface data sets) with each
    frame = {key: getattr(stats, key) for key in FRAME_KEYS}
    for name, item in zip(names, stats.items):
        last_stats[name] = dict(item.as_dict(), **frame)

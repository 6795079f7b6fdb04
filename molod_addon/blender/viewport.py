"""
The 3D viewport: a ``SpaceView3D`` draw handler that draws every visible data set with the
renderer, depth-composited with the rest of the scene, in every 3D view in Wireframe, Solid
and Material Preview shading. In Rendered shading the engine draws the view: with the MOLOD
engine its ``view_draw`` calls :func:`draw_rendered` (the frame F12 renders, and only the data
sets), Cycles and EEVEE draw realized points; the handler then draws nothing.

Blender redraws a 3D view when its view or the scene changes (a data set's settings are
object properties, so changing one redraws); nothing is drawn or uploaded otherwise, except
while a data set's frame-rate mode measures or is about to go coarser: it acts only on frames
drawn, so a timer redraws the 3D views until it has settled. Every frame uploads all the
pages it needs, so no view waits for pages to stream in. The renderer keeps its pages between
redraws, so a redraw of an unchanged view uploads nothing.
"""

import time

import bpy
import numpy as np

from . import scene as molod_scene
from ..core.frame import FRAME_KEYS

__all__ = ["register", "unregister", "draw_scene", "draw_rendered", "framerate_state",
           "last_stats", "last_errors", "last_framerate"]

#: Statistics of each data set's last viewport frame, by object name, in the JSON form of
#: ``FrameStats.as_dict`` (the panel shows them).
last_stats = {}
#: Messages of the last viewport frame about data sets that could not be drawn (each names
#: its file).
last_errors = []
#: Each data set in the frame-rate mode, by object name: (its
#: :class:`~..core.lod.FrameRateState` as of its last frame, ``time.perf_counter()`` then).
last_framerate = {}

#: Seconds between the redraws the frame-rate timer asks for while a mode measures.
FRAMERATE_REDRAW_S = 0.05
#: A frame-rate state not drawn for this long (plus two of its frames) is forgotten: its data
#: set is hidden, deleted or in no open 3D view.
FRAMERATE_STALE_S = 5.0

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
    if bpy.app.timers.is_registered(_framerate_redraw):
        bpy.app.timers.unregister(_framerate_redraw)
    molod_scene.release_renderer("viewport")  # its GPU pages go with it
    last_stats.clear()
    last_errors.clear()
    last_framerate.clear()


def draw_scene(depsgraph, view, projection, size, target, visible=None, target_has_depth=True,
               view_lens_mm=None, rendered=False):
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
    rendered : bool
        The MOLOD engine's Rendered shading: the frame as F12 renders it (the scene's
        supersampling, over the world colour unless the film is transparent) over what
        `target` holds (Blender clears it); `target` is the view's scene-linear render
        buffer, which Blender shows through the scene's view transform, as it shows a
        render. `target_has_depth` is ignored (Blender draws no other object there).

    Returns
    -------
    FrameStats
        The renderer's statistics of the frame.
    """
    errors = []
    items = molod_scene.scene_items(depsgraph, errors.append, visible)
    scene = depsgraph.scene
    if rendered:
        if not scene.render.film_transparent:
            target.clear(color=molod_scene.world_colour(scene))
        options = dict(supersampling=scene.molod.supersampling, target_is_overlay=False,
                       target_has_depth=False)
    else:
        options = dict(target_is_overlay=True, target_has_depth=target_has_depth)
    try:
        if view_lens_mm is None:
            depth_of_field = molod_scene.camera_depth_of_field(depsgraph, view,
                                                               scene.molod.dof_max_coc)
        else:
            depth_of_field = molod_scene.view_depth_of_field(scene, view, view_lens_mm)
    except ValueError as error:
        errors.append(f"{error}; the view is drawn without it")
        depth_of_field = None
    renderer = molod_scene.renderer("viewport")  # one for every view: their pages are shared
    stats = renderer.draw(items, view, projection, size, target=target,
                          depth_of_field=depth_of_field, **options,
                          **molod_scene.screen_effects(scene))
    _remember([item.name for item in items], stats, errors + stats.errors)
    _remember_framerate(renderer, items)
    return stats


def draw_rendered(context, depsgraph):
    """
    The MOLOD engine's Rendered shading of the 3D view of `context` (its
    ``RenderEngine.view_draw``): the visible data sets as F12 renders them, with the render
    settings, into the view's render buffer, which Blender has bound.
    """
    import gpu

    if context.space_data.shading.type != "RENDERED":
        return  # (Material Preview is EEVEE's; the draw handler composites there)
    _draw_view(context, depsgraph, gpu.state.active_framebuffer_get(), rendered=True)


def _draw():
    context = bpy.context
    space = context.space_data
    if space.shading.type == "RENDERED":
        return  # the engine draws the view: MOLOD's view_draw, Cycles or EEVEE realized points
    import gpu

    # Blender 4.3 gives POST_VIEW handlers an empty depth buffer in Material Preview without
    # overlays (measured in tests/gui): draw over the scene there rather than not at all
    has_depth = space.overlay.show_overlays or space.shading.type != "MATERIAL"
    _draw_view(context, context.evaluated_depsgraph_get(), gpu.state.active_framebuffer_get(),
               target_has_depth=has_depth)


def _draw_view(context, depsgraph, target, **options):
    """Draw the data sets into the 3D view of `context` (:func:`draw_scene` `options`)."""
    space, region, region_data = context.space_data, context.region, context.region_data
    stats = draw_scene(
        depsgraph, np.array(region_data.view_matrix), np.array(region_data.window_matrix),
        (region.width, region.height), target,
        visible=lambda obj: obj.visible_in_viewport_get(space),
        view_lens_mm=None if region_data.view_perspective == "CAMERA" else space.lens,
        **options)
    if stats.items:
        for other in context.area.regions:  # the sidebar's live statistics
            if other.type == "UI":
                other.tag_redraw()


def framerate_state(name):
    """The :class:`~..core.lod.FrameRateState` of data set object `name` in the frame-rate
    mode as of its last frame in a 3D view, or None."""
    entry = last_framerate.get(name)
    return None if entry is None else entry[0]


def _remember_framerate(renderer, items):
    """Keep the frame-rate state of each item in that mode, and redraw while one adapts."""
    now = time.perf_counter()
    for item in items:
        state = renderer.framerate_state(item) if item.lod.mode == "FRAMERATE" else None
        if state is None:
            last_framerate.pop(item.name, None)
        else:
            last_framerate[item.name] = (state, now)
    if (any(state.adapting for state, _ in last_framerate.values())
            and not bpy.app.timers.is_registered(_framerate_redraw)):
        bpy.app.timers.register(_framerate_redraw, first_interval=FRAMERATE_REDRAW_S)


def _framerate_redraw():
    """Timer: while a data set's frame-rate mode measures or is about to go coarser, redraw
    the 3D views (and their sidebars); ends once every such mode has settled."""
    now = time.perf_counter()
    adapting = []
    for name, (state, drawn_at) in list(last_framerate.items()):
        obj = bpy.data.objects.get(name)
        frame = 1 / state.fps if state.fps else 0.0
        if (obj is None or obj.molod.lod_mode != "FRAMERATE"
                or now - drawn_at > FRAMERATE_STALE_S + 2 * frame):
            del last_framerate[name]  # deleted, in another mode, or not drawn any more
        elif state.adapting:
            adapting.append(state)
    if not adapting:
        return None
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
    if any(state.phase == "MEASURING" for state in adapting):
        return FRAMERATE_REDRAW_S
    # below the target, waiting out the hold: a redraw a second keeps the sidebar's countdown
    return max(FRAMERATE_REDRAW_S, min(1.0, *(state.wait_seconds(now) for state in adapting)))


def _remember(names, stats, errors):
    for message in errors:
        if message not in last_errors:  # once, not on every redraw
            print(f"molod: {message}")
    last_errors[:] = errors
    # the frame's time and its surface lists (shared by the surface data sets) with each
    frame = {key: getattr(stats, key) for key in FRAME_KEYS}
    for name, item in zip(names, stats.items):
        last_stats[name] = dict(item.as_dict(), **frame)

"""
The MOLOD render engine: F12, ``bpy.ops.render.render()`` and ``blender -b ... -E MOLOD``, and
the 3D view's Rendered shading.

It renders the scene camera at the render resolution with the same renderer as the viewport
and writes the Combined pass (transparent film supported) and the Depth pass. In a 3D view in
Rendered shading it draws the same frame for the view (:func:`.viewport.draw_rendered`): the
render settings, the data sets only (Blender draws no other object for an engine's Rendered
view). Material Preview is EEVEE's, as with Cycles, and the viewport's draw handler
composites the data sets there.

A render's frame is a function of the scene at that frame alone, so that a render farm that
splits an animation into frame ranges, each rendered by a process of its own, gets the frames
one process renders: Auto's levels and blends follow from the frame's own camera, the page
cache changes only what is uploaded, and Frame-rate mode, which adapts to the machine's speed
and to the frames drawn before, is drawn as Auto unless the scene's *Frame-rate mode in
renders* asks it to adapt (:func:`as_rendered`); either way the render says so.
"""

import dataclasses

import bpy
import numpy as np

from . import external_data, viewport
from . import scene as molod_scene

__all__ = ["MolodRenderEngine", "last_frame", "as_rendered", "CLASSES"]

#: The last frame an engine rendered: "colour" (h, w, 4), "depth" (h, w, view distance in
#: Blender units, 1e10 where empty), "stats" (:meth:`FrameStats.as_dict`), "view",
#: "projection", "lod_modes" (the LOD mode each data set was drawn in, by object name). For
#: scripts and tests.
last_frame = {}


class MolodRenderEngine(bpy.types.RenderEngine):
    bl_idname = "MOLOD"
    bl_label = "molod"
    bl_use_gpu_context = True
    bl_use_preview = False
    bl_use_eevee_viewport = True  # Material Preview: EEVEE, with the draw handler's composite

    def view_update(self, context, depsgraph):
        """The scene changed (Blender calls this on every depsgraph update of a Rendered
        view): draw it anew. Nothing to prepare, since :meth:`view_draw` reads the evaluated
        scene every time and the viewport's renderer keeps its GPU pages between frames;
        the redraw is what makes a changed world colour, film or render setting show."""
        self.tag_redraw()

    def view_draw(self, context, depsgraph):
        """Rendered shading: the frame F12 renders, for the 3D view of `context`."""
        viewport.draw_rendered(context, depsgraph)

    def _not_drawn(self, line):
        """A data set whose file cannot be opened is left out of the frame, which is
        rendered and written with the rest: a warning, as Blender gives for a missing image
        (an error would make Blender drop the frame: ``blender -b -f 1`` writes none and
        exits with status 1). F12 shows it in the status bar; a background render says it
        on stderr once, not on every frame (Blender would print a report on stdout)."""
        if bpy.app.background:
            external_data.say(line)
        else:
            self.report({"WARNING"}, line)

    def update_render_passes(self, scene=None, renderlayer=None):
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        if renderlayer.use_pass_z:
            self.register_pass(scene, renderlayer, "Depth", 1, "Z", "VALUE")

    def render(self, depsgraph):
        scene = depsgraph.scene
        scale = scene.render.resolution_percentage / 100
        width = int(scene.render.resolution_x * scale)
        height = int(scene.render.resolution_y * scale)
        view, projection = molod_scene.camera_matrices(depsgraph, width, height)
        if view is None:
            self.report({"ERROR"}, "molod: the scene has no camera to render from")
            return
        items, lod_modes, notes = as_rendered(
            molod_scene.scene_items(depsgraph, self._not_drawn),
            scene.molod.framerate_in_renders)
        for line in notes:  # on stderr once per background process, as a missing file
            if bpy.app.background:
                external_data.say(line)
            else:
                self.report({"INFO"}, line)
        try:
            depth_of_field = molod_scene.camera_depth_of_field(depsgraph, view,
                                                               scene.molod.dof_max_coc)
        except ValueError as error:
            self.report({"ERROR"}, f"molod: {error}; rendered without it")
            depth_of_field = None
        renderer = molod_scene.renderer("render")
        stats = renderer.draw(items, view, projection, (width, height),
                              supersampling=scene.molod.supersampling,
                              depth_of_field=depth_of_field,
                              **molod_scene.screen_effects(scene))
        for message in stats.errors:
            self.report({"ERROR"}, message)
        colour, window_depth = renderer.read_frame()
        depth = _view_distance(window_depth, projection)
        if not scene.render.film_transparent:  # premultiplied colour over the world colour
            background = np.array(molod_scene.world_colour(scene), np.float32)
            colour = colour + background * (1 - colour[..., 3:4])
        last_frame.clear()
        last_frame.update(colour=colour, depth=depth, stats=stats.as_dict(), view=view,
                          projection=projection, lod_modes=lod_modes)

        result = self.begin_result(0, 0, width, height)
        layer = result.layers[0]
        layer.passes["Combined"].rect = colour.reshape(-1, 4)
        if "Depth" in layer.passes:
            layer.passes["Depth"].rect = depth.reshape(-1, 1)
        self.end_result(result)
        if not bpy.app.background:
            # F12 in a window renders as a job, in a GPU context of its own: free the GPU
            # objects made there while it is current (framebuffers are not shared between
            # contexts; freed later from the window's, at F3 or quitting, they crashed
            # Blender). Background renders keep them for the next frame.
            molod_scene.release_renderer("render")


def as_rendered(items, framerate_in_renders):
    """
    The draw items as a render draws them.

    Parameters
    ----------
    items : list of DrawItem
    framerate_in_renders : {"AUTO", "ADAPT"}
        The scene's setting: items in Frame-rate mode are drawn in Auto mode (at their own
        error in pixels), or adapt over the frames this process renders.

    Returns
    -------
    items : list of DrawItem
    lod_modes : dict of str to str
        The LOD mode each item is drawn in, by name.
    notes : list of str
        One line for each item in Frame-rate mode: which mode it was drawn in, and why.
    """
    rendered, lod_modes, notes = [], {}, []
    for item in items:
        if item.lod.mode == "FRAMERATE":
            if framerate_in_renders == "ADAPT":
                notes.append(f"{item.name} is in Frame-rate mode and the scene's renders adapt "
                             "it: frames depend on the machine's speed and on the frames this "
                             "process rendered before")
            else:
                item = dataclasses.replace(item, lod=dataclasses.replace(item.lod, mode="AUTO"))
                notes.append(f"{item.name} is in Frame-rate mode, which a render cannot "
                             "reproduce (it adapts to the machine's speed): renders draw it in "
                             f"Auto mode ({item.lod.error_pixels:g} px)")
        rendered.append(item)
        lod_modes[item.name] = item.lod.mode
    return rendered, lod_modes, notes


def _view_distance(window_depth, projection):
    """Blender's Z pass: distance along the view axis (Blender units), 1e10 where empty."""
    ndc = window_depth.astype(np.float64) * 2 - 1
    inverse = np.linalg.inv(projection)
    # only z and w of the unprojected point matter; x = y = 0 gives the same depth
    z = inverse[2, 2] * ndc + inverse[2, 3]
    w = inverse[3, 2] * ndc + inverse[3, 3]
    distance = (-z / w).astype(np.float32)
    distance[window_depth >= 1.0] = 1e10
    return distance


CLASSES = (MolodRenderEngine,)

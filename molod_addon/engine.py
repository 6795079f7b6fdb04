"""
The MOLOD render engine: F12, ``bpy.ops.render.render()`` and ``blender -b ... -E MOLOD``.

It renders the scene camera at the render resolution with the same renderer as the viewport
and writes the Combined pass (transparent film supported) and the Depth pass.
"""

import json
import os

import bpy
import numpy as np

from . import shaders
from .dataset import Dataset, DatasetError
from .renderer import DrawItem, Renderer

__all__ = ["MolodRenderEngine", "scene_items", "camera_matrices", "open_dataset", "release",
           "last_frame", "CLASSES"]

#: The last frame an engine rendered: "colour" (h, w, 4), "depth" (h, w, view distance in
#: Blender units, 1e10 where empty), "stats", "view", "projection". For scripts and tests.
last_frame = {}

_DATASETS = {}
_RENDERER = None
# Scenes may carry an exact camera as JSON {"view": 4x4, "projection": 4x4} (row-major) in
# this custom property, so that two renders can be compared pixel for pixel.
CAMERA_OVERRIDE = "molod_camera"


def open_dataset(path):
    """The :class:`Dataset` of a ``.lod`` path, opened once per session and again when the
    file is rebuilt or comes back after it was gone."""
    path = os.path.abspath(bpy.path.abspath(os.fspath(path)))
    try:
        stat = os.stat(path)
        version = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        version = None  # gone: the opened dataset (if any) warns and stops drawing
    opened = _DATASETS.get(path)
    if opened is None or (version is not None and (opened[0] != version or opened[1].gone)):
        opened = _DATASETS[path] = (version, Dataset(path))
    return opened[1]


def scene_items(depsgraph, report, visible=None):
    """
    A :class:`DrawItem` per visible data set object of the evaluated scene.

    Parameters
    ----------
    depsgraph : bpy.types.Depsgraph
    report : callable
        Called with a message for each data set that cannot be drawn.
    visible : callable, optional
        ``visible(object)`` -> bool, a further filter on the original objects (a 3D view's
        local view and collection visibility).
    """
    items = []
    for instance in depsgraph.object_instances:
        # settings from the original object: the evaluated copy does not see settings that
        # scripts change until something else re-evaluates the object
        original = instance.object.original
        settings = getattr(original, "molod", None)
        if settings is None or not settings.lod_path:
            continue
        if visible is not None and not visible(original):
            continue
        try:
            dataset = open_dataset(settings.lod_path)
        except DatasetError as error:
            report(str(error))
            continue
        offset = np.eye(4)
        offset[:3, 3] = settings.origin_offset
        items.append(DrawItem(
            dataset=dataset, model_matrix=np.array(instance.matrix_world) @ offset,
            lod=settings.lod_settings(), colour_scheme=settings.colour_scheme.lower(),
            gpu_budget_mb=settings.gpu_budget_mb, overlay=settings.debug_overlay,
            cull=settings.frustum_culling, occlusion=settings.occlusion_culling,
            name=original.name))
    return items


def release():
    """Drop the renderer's GPU pages, the opened data sets and the compiled programs."""
    global _RENDERER
    _RENDERER = None
    _DATASETS.clear()
    last_frame.clear()
    shaders.release()


def _renderer():
    global _RENDERER
    if _RENDERER is None:
        _RENDERER = Renderer()
    return _RENDERER


class MolodRenderEngine(bpy.types.RenderEngine):
    bl_idname = "MOLOD"
    bl_label = "molod"
    bl_use_gpu_context = True
    bl_use_preview = False

    def update_render_passes(self, scene=None, renderlayer=None):
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        if renderlayer.use_pass_z:
            self.register_pass(scene, renderlayer, "Depth", 1, "Z", "VALUE")

    def render(self, depsgraph):
        scene = depsgraph.scene
        scale = scene.render.resolution_percentage / 100
        width = int(scene.render.resolution_x * scale)
        height = int(scene.render.resolution_y * scale)
        view, projection = camera_matrices(depsgraph, width, height)
        if view is None:
            self.report({"ERROR"}, "molod: the scene has no camera to render from")
            return
        items = scene_items(depsgraph, lambda message: self.report({"ERROR"}, message))
        renderer = _renderer()
        stats = renderer.draw(items, view, projection, (width, height),
                              supersampling=scene.molod.supersampling)
        for message in stats["errors"]:
            self.report({"ERROR"}, message)
        colour, window_depth = renderer.read_frame()
        depth = _view_distance(window_depth, projection)
        if not scene.render.film_transparent:  # premultiplied colour over the world colour
            background = np.array(list(scene.world.color) + [1.0] if scene.world
                                  else [0.05, 0.05, 0.05, 1.0], np.float32)
            colour = colour + background * (1 - colour[..., 3:4])
        last_frame.clear()
        last_frame.update(colour=colour, depth=depth, stats=stats, view=view,
                          projection=projection)

        result = self.begin_result(0, 0, width, height)
        layer = result.layers[0]
        layer.passes["Combined"].rect = colour.reshape(-1, 4)
        if "Depth" in layer.passes:
            layer.passes["Depth"].rect = depth.reshape(-1, 1)
        self.end_result(result)


def camera_matrices(depsgraph, width, height):
    """
    View and projection matrices of the scene camera for a `width` × `height` render (or of
    the scene's exact-camera override); (None, None) without a camera.
    """
    scene = depsgraph.scene
    if CAMERA_OVERRIDE in scene:
        camera = json.loads(scene[CAMERA_OVERRIDE])
        return np.array(camera["view"]), np.array(camera["projection"])
    if scene.camera is None:
        return None, None
    camera = scene.camera.evaluated_get(depsgraph)
    view = np.array(camera.matrix_world.inverted())
    projection = np.array(camera.calc_matrix_camera(
        depsgraph, x=width, y=height, scale_x=scene.render.pixel_aspect_x,
        scale_y=scene.render.pixel_aspect_y))
    return view, projection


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

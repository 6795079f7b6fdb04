"""
Blender scenes as the renderer sees them: the one cache of data sets opened this session,
the renderers of the 3D views and of the render engine, and the draw items (with their chain
groups' :class:`~..core.colouring.ChainStyle`) and camera matrices of a scene.
"""

import json
import os
from dataclasses import replace

import bpy
import numpy as np

from . import external_data
from ..core.colouring import ChainStyle
from ..core.dataset import Dataset
from ..core.dof import DepthOfField
from ..core.effects import AmbientOcclusion, Edges
from ..core.errors import LodFormatError
from ..core.frame import DrawItem
from ..core.palette import copy_tint
from ..core.placement import lattice_indices, lattice_offsets
from ..core.units import BLENDER_UNITS_PER_ANGSTROM
from ..render import shaders
from ..render.renderer import Renderer

__all__ = ["open_dataset", "dataset_box", "place_lattice", "renderer", "scene_items",
           "chain_style", "camera_matrices", "camera_depth_of_field", "view_depth_of_field",
           "screen_effects", "world_colour", "release", "release_renderer", "CAMERA_OVERRIDE"]

#: Scenes may carry an exact camera as JSON {"view": 4x4, "projection": 4x4} (row-major) in
#: this custom property, so that two renders can be compared pixel for pixel.
CAMERA_OVERRIDE = "molod_camera"

# path -> ((mtime_ns, size) or None, Dataset)
_DATASETS = {}
# "viewport" or "render" -> Renderer: each keeps its own GPU pages
_RENDERERS = {}


def open_dataset(path):
    """
    The :class:`~..core.dataset.Dataset` of a ``.lod`` path (``//`` relative to the .blend
    allowed), opened once per session and again when the file is rebuilt or comes back after
    it was gone.

    Raises
    ------
    LodFormatError
        The file cannot be opened (the message names it), or it is gone since it was
        opened: its GPU pages are dropped, and it is opened anew once it is back.
    """
    path = os.path.abspath(bpy.path.abspath(os.fspath(path)))
    try:
        stat = os.stat(path)
        version = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        version = None
    opened = _DATASETS.get(path)
    if opened is not None and version is None:  # gone since: said as one never there is
        del _DATASETS[path]
        for drawing in _RENDERERS.values():
            drawing.forget(opened[1])
        raise LodFormatError(f"{path}: no such file")
    if opened is None or opened[0] != version or opened[1].gone:
        opened = _DATASETS[path] = (version, Dataset(path))
    return opened[1]


def dataset_box(obj):
    """
    The page boxes of data set object `obj` (of its atoms, level 0) and the matrix from its
    ``.lod``'s coordinates to world (the object's world matrix after its origin offset).

    Returns
    -------
    box_min, box_max : ndarray, dtype=float32, shape=(n_pages, 3)
        Å.
    model_matrix : ndarray, dtype=float64, shape=(4, 4)

    Raises
    ------
    LodFormatError
        The file cannot be opened (the message names it).
    """
    dataset = open_dataset(external_data.lod_file(obj))
    offset = np.eye(4)
    offset[:3, 3] = obj.molod.origin_offset
    return (dataset.level_box_min[:, 0], dataset.level_box_max[:, 0],
            np.array(obj.matrix_world) @ offset)


def place_lattice(source, count, low, high):
    """
    The copies of data set `source` (an Empty) that make it a `count` × `count` × `count`
    lattice, spaced by its atoms' bounds `low` .. `high` (Å, (3,)) along its own axes: Empties
    of the same ``.lod`` with its settings, linked to its first collection and named by their
    place (``NAME [i,j,k]``); `source` is the first corner.

    Returns
    -------
    list of bpy.types.Object
        The count³ − 1 copies.
    """
    bpy.context.view_layer.update()  # the source's matrix_world, also just after it was made
    offsets = lattice_offsets(count, low, high)
    collection = (source.users_collection or [bpy.context.collection])[0]
    to_world = np.array(source.matrix_world.to_3x3())
    width = len(str(count - 1))
    copies = []
    for index, offset in zip(lattice_indices(count)[1:].tolist(), offsets[1:]):
        copy = source.copy()
        copy.name = f"{source.name} [{','.join(f'{i:0{width}d}' for i in index)}]"
        world = source.matrix_world.copy()
        world.translation = np.array(world.translation) + to_world @ offset
        copy.matrix_world = world
        collection.objects.link(copy)
        copies.append(copy)
    return copies


def renderer(name):
    """The session's renderer `name` ("viewport" for the 3D views, "render" for the render
    engine), made on first use."""
    if name not in _RENDERERS:
        _RENDERERS[name] = Renderer()
    return _RENDERERS[name]


def release_renderer(name):
    """Drop renderer `name` and its GPU pages."""
    _RENDERERS.pop(name, None)


def release():
    """Drop the renderers' GPU pages, the opened data sets and the compiled programs."""
    _RENDERERS.clear()
    _DATASETS.clear()
    shaders.release()


def scene_items(depsgraph, report, visible=None):
    """
    A :class:`~..core.frame.DrawItem` per visible data set object of the evaluated scene.

    Parameters
    ----------
    depsgraph : bpy.types.Depsgraph
    report : callable
        Called with one line for each ``.lod`` file that cannot be opened, naming it, the
        data sets that draw it and what makes it again
        (:func:`.external_data.unopened_line`).
    visible : callable, optional
        ``visible(object)`` -> bool, a further filter on the original objects (a 3D view's
        local view and collection visibility); an instance's is its instancer's.
    """
    items, unopened = [], {}
    made = {}  # original object -> its DrawItem at the origin (None: its file does not open)
    for instance in depsgraph.object_instances:
        # settings from the original object: the evaluated copy does not see settings that
        # scripts change until something else re-evaluates the object
        original = instance.object.original
        settings = getattr(original, "molod", None)
        if settings is None or not settings.lod_path:
            continue
        # an instance (of a collection, Geometry Nodes, particles) is seen where its
        # instancer is: its source may be in a collection the view layer excludes
        shown_by = instance.parent.original if instance.is_instance else original
        if visible is not None and not visible(shown_by):
            continue
        key = original.as_pointer()
        if key not in made:  # once per object, however many instances it has
            made[key] = _item_at_origin(original, settings, unopened)
        if made[key] is not None:
            items.append(_placed(made[key], np.array(instance.matrix_world)))
    for error, objects in unopened.items():
        report(external_data.unopened_line(objects, error))
    return items


def _placed(item, matrix_world):
    """`item` (at its object's origin) where `matrix_world` puts it; by chain, in the shade of
    its cell (:func:`~..core.palette.copy_tint`), so that copies side by side differ."""
    model_matrix = matrix_world @ item.model_matrix
    tint = item.tint
    if item.colouring.scheme == "CHAIN":
        tint = copy_tint(model_matrix, *item.dataset.atom_bounds())
    return replace(item, model_matrix=model_matrix, tint=tint)


def _item_at_origin(original, settings, unopened):
    """The DrawItem of data set object `original` (its ``molod`` `settings`) with its origin
    offset as its model matrix; None, and its error noted in `unopened`, where its file does
    not open."""
    try:
        dataset = open_dataset(external_data.lod_file(original))
    except LodFormatError as error:
        unopened.setdefault(str(error), []).append(original)
        return None
    offset = np.eye(4)
    offset[:3, 3] = settings.origin_offset
    return DrawItem(
        dataset=dataset, model_matrix=offset, lod=settings.lod_settings(),
        colour_scheme=settings.colour_scheme, coarse_colour=settings.coarse_colour,
        chain_style=chain_style(settings), gpu_budget_mb=settings.gpu_budget_mb,
        overlay=settings.debug_overlay, cull=settings.frustum_culling,
        occlusion=settings.occlusion_culling, name=original.name, style=settings.style,
        sharpness=settings.sharpness)


def chain_style(settings):
    """The :class:`~..core.colouring.ChainStyle` of a data set object's chain groups
    (`settings`, its ``molod``; listed by :func:`.colour_panel.sync_chain_groups`)."""
    groups = settings.chain_groups
    return ChainStyle.of([g.name for g in groups if not g.show],
                         {g.name: tuple(g.colour) for g in groups if g.use_colour})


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


def camera_depth_of_field(depsgraph, view, max_coc):
    """
    The thin lens of the scene camera's depth of field (``camera.data.dof``, as Cycles and
    EEVEE read it), or None when it is off.

    The focus distance is the focus object's depth along the view axis, or
    ``dof.focus_distance``; the focal length is ``lens`` mm in Blender units of 1 m, as Cycles
    takes it. `max_coc` is the largest circle of confusion drawn (pixels).

    Raises
    ------
    ValueError
        The camera's settings make no lens (a focus nearer than the focal length, a camera
        that is not a perspective one); the message is one line.
    """
    camera = depsgraph.scene.camera
    if camera is None or not camera.data.dof.use_dof:
        return None
    if camera.data.type != "PERSP":
        raise ValueError("depth of field needs a perspective camera (this one is "
                         f"{camera.data.type.lower()})")
    dof = camera.data.dof
    if dof.focus_object is not None:
        focus = _view_depth(view, dof.focus_object.evaluated_get(depsgraph).matrix_world
                            .translation)
    else:
        focus = float(dof.focus_distance)
    return DepthOfField(focus_distance=focus, fstop=float(dof.aperture_fstop),
                        focal_length=camera.data.lens / 1000, max_coc=float(max_coc))


def view_depth_of_field(scene, view, lens_mm):
    """
    The thin lens of a 3D view that does not look through the camera: the scene's molod
    settings (focus at the 3D cursor's depth along the view axis, or at a distance), the
    view's own lens; None when they are off. Raises ValueError as
    :func:`camera_depth_of_field`.
    """
    settings = scene.molod
    if not settings.viewport_dof:
        return None
    if settings.viewport_dof_focus == "CURSOR":
        focus = _view_depth(view, scene.cursor.location)
    else:
        focus = settings.viewport_dof_distance * BLENDER_UNITS_PER_ANGSTROM
    return DepthOfField(focus_distance=focus, fstop=settings.viewport_dof_fstop,
                        focal_length=lens_mm / 1000, max_coc=settings.dof_max_coc)


def _view_depth(view, point):
    """Depth along the view axis of world `point` (3 numbers) under `view`."""
    return float(-(np.asarray(view) @ np.array([*point, 1.0]))[2])


def world_colour(scene):
    """The linear RGBA (alpha 1) a render shows behind the molecules when its film is not
    transparent: the world's colour, or a dark grey for a scene without a world."""
    if scene.world is None:
        return (0.05, 0.05, 0.05, 1.0)
    return (*(float(c) for c in scene.world.color), 1.0)


def screen_effects(scene):
    """
    The scene's ambient occlusion and edges (``scene.molod``), as the keyword arguments
    ``ambient_occlusion`` and ``edges`` of :meth:`~..render.renderer.Renderer.draw`; their
    lengths in Å at the data sets' import scale.
    """
    settings = scene.molod
    angstrom = BLENDER_UNITS_PER_ANGSTROM
    occlusion = edges = None
    if settings.ambient_occlusion:
        occlusion = AmbientOcclusion(radius=settings.ao_radius * angstrom,
                                     intensity=settings.ao_intensity)
    if settings.edges:
        edges = Edges(depth_jump=settings.edge_depth_jump * angstrom,
                      outline_width=settings.outline_width,
                      outline_strength=settings.outline_strength,
                      halo_width=settings.halo_width, halo_strength=settings.halo_strength,
                      jump_pixels=settings.edge_jump_pixels, depth_cue=settings.depth_cue,
                      full_height=settings.edge_full_height)
    return {"ambient_occlusion": occlusion, "edges": edges}

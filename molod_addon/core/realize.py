"""
The points a camera needs, over one frame or many, and their Gaussian surface as a mesh, as
plain arrays: what "Realize for Cycles/EEVEE" turns into Blender geometry. The same culling of
pages and LOD choice as the renderer (:mod:`.selection`); each page gives the level nearest its
blended level, the finest any frame needs. Points the
camera cannot see are kept (no occlusion culling): a path tracer shows them in reflections and
shadows. No ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass

import numpy as np

from ._preprocess import unpack_points
from .selection import select_pages
from .surface_mesh import field_grid, grid_spacing, surface_nets, vertex_colours

__all__ = ["needed_levels", "realized_points", "RealizedSurface", "realized_surface",
           "unpack_rgba8"]


def needed_levels(item, views, output_height):
    """
    The pages any of `views` needs and the finest level any of them draws each at.

    Parameters
    ----------
    item : DrawItem
        The data set, its LOD settings and its culling.
    views : sequence of (ndarray, ndarray)
        Model-view (the data set's object space, Å, to view) and projection matrices, shape
        (4, 4): the camera at each frame the points are for (one for a still).
    output_height : int
        Height in pixels of the render the points are for.

    Returns
    -------
    pages, levels : ndarray, dtype=int64, shape=(k,)
        Page ids in ascending order, and the level of each: the one nearest its blended level,
        the finest over the views.
    """
    dataset = item.dataset
    finest = np.full(dataset.n_pages, dataset.n_levels, np.int64)  # n_levels: not needed
    for model_view, projection in views:
        selection = select_pages(dataset, item.lod, np.asarray(model_view, np.float64),
                                 projection, output_height, item.cull,
                                 error_scale=item.error_scale)
        level = np.minimum(selection.fine + (selection.blend >= 0.5), dataset.n_levels - 1)
        np.minimum.at(finest, np.asarray(selection.pages, np.int64), level)
    pages = np.flatnonzero(finest < dataset.n_levels)
    return pages, finest[pages]


def realized_points(item, views, output_height):
    """
    Parameters
    ----------
    item : DrawItem
        The data set, its LOD settings and colouring (points of hidden chains are left
        out).
    views : sequence of (ndarray, ndarray)
        Model-view and projection matrices of the camera at each frame the points are for
        (see :func:`needed_levels`): their union, each page at the finest level any needs.
    output_height : int
        Height in pixels of the render the points are for.

    Returns
    -------
    position : ndarray, dtype=float32, shape=(n, 3)
        Centres in the file's coordinates, Å.
    radius : ndarray, dtype=float32, shape=(n,)
        Å.
    colour : ndarray, dtype=float32, shape=(n, 4)
        Linear RGBA, 0..1.
    """
    dataset, colouring = item.dataset, item.colouring
    positions, radii, colours = [], [], []
    for page, page_level in zip(*needed_levels(item, views, output_height)):
        position, radius, _, _ = unpack_points(dataset.points(page, page_level))
        position = dataset.placed(page, position)
        words = dataset.colours(page, page_level, colouring)
        shown = words != 0  # alpha 0: a hidden chain, left out as the viewport leaves it
        positions.append(position[shown])
        radii.append(radius[shown])
        colours.append(unpack_rgba8(words[shown]))
    if not positions:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.float32), np.zeros((0, 4), np.float32)
    return np.concatenate(positions), np.concatenate(radii), np.concatenate(colours)


@dataclass(frozen=True)
class RealizedSurface:
    """
    Attributes
    ----------
    vertices : ndarray, dtype=float32, shape=(v, 3)
        In the file's coordinates, Å.
    quads : ndarray, dtype=int32, shape=(q, 4)
        Counter-clockwise seen from outside.
    colour : ndarray, dtype=float32, shape=(v, 4)
        Linear RGBA, 0..1.
    spacing : float
        The grid spacing the surface was sampled at, Å.
    points : int
        The points (atoms or clusters) whose surface it is.
    """

    vertices: np.ndarray
    quads: np.ndarray
    colour: np.ndarray
    spacing: float
    points: int


def realized_surface(item, views, output_height, spacing):
    """
    The Gaussian surface (sharpness ``item.sharpness``) of the points :func:`realized_points`
    gives, as a closed quad mesh coloured as the GPU surface is.

    Parameters
    ----------
    item, views, output_height
        As :func:`realized_points`.
    spacing : float
        Grid spacing, Å; raised as far as needed to stay within
        :data:`.surface_mesh.MAX_GRID_NODES` (``RealizedSurface.spacing`` says).

    Returns
    -------
    RealizedSurface
    """
    position, radius, colour = realized_points(item, views, output_height)
    if len(position) == 0:
        return RealizedSurface(np.zeros((0, 3), np.float32), np.zeros((0, 4), np.int32),
                               np.zeros((0, 4), np.float32), float(spacing), 0)
    spacing = grid_spacing(position, radius, item.sharpness, spacing)
    mesh = surface_nets(field_grid(position, radius, item.sharpness, spacing))
    colours = vertex_colours(mesh.vertices, position, radius, item.sharpness, colour)
    return RealizedSurface(mesh.vertices, mesh.quads, colours, spacing, len(position))


def unpack_rgba8(words):
    """Packed RGBA8 words (uint32, (n,), red in the lowest byte) -> float32 (n, 4) in 0..1."""
    words = np.asarray(words, dtype=np.uint32)
    channels = np.stack([(words >> shift) & 0xFF for shift in (0, 8, 16, 24)], axis=1)
    return (channels / 255).astype(np.float32)

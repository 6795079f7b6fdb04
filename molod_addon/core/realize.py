"""
The points a view needs, and their Gaussian surface as a mesh, as plain arrays: what "Realize
for Cycles/EEVEE" turns into Blender geometry. The same culling of pages and LOD choice as the
renderer (:mod:`.selection`); each page gives the level nearest its blended level. Points the
camera cannot see are kept (no occlusion culling): a path tracer shows them in reflections and
shadows. No ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass

import numpy as np

from ._preprocess import unpack_points
from .selection import select_pages
from .surface_mesh import field_grid, grid_spacing, surface_nets, vertex_colours

__all__ = ["realized_points", "RealizedSurface", "realized_surface", "unpack_rgba8"]


def realized_points(item, view, projection, output_height):
    """
    Parameters
    ----------
    item : DrawItem
        The data set, its model matrix, LOD settings and colour scheme.
    view, projection : ndarray, shape=(4, 4)
        World to view, view to clip (the scene camera's).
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
    dataset = item.dataset
    model_view = np.asarray(view, np.float64) @ np.asarray(item.model_matrix, np.float64)
    selection = select_pages(dataset, item.lod, model_view, projection, output_height,
                             item.cull, error_scale=item.error_scale)
    level = np.minimum(selection.fine + (selection.blend >= 0.5), dataset.n_levels - 1)
    positions, radii, colours = [], [], []
    for page, page_level in zip(selection.pages, level):
        position, radius, _, _ = unpack_points(dataset.points(page, page_level))
        positions.append(position)
        radii.append(radius)
        colours.append(unpack_rgba8(dataset.colours(page, page_level, item.colour_scheme)))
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


def realized_surface(item, view, projection, output_height, spacing):
    """
    The Gaussian surface (sharpness ``item.sharpness``) of the points :func:`realized_points`
    gives, as a closed quad mesh coloured as the GPU surface is.

    Parameters
    ----------
    item, view, projection, output_height
        As :func:`realized_points`.
    spacing : float
        Grid spacing, Å; raised as far as needed to stay within
        :data:`.surface_mesh.MAX_GRID_NODES` (``RealizedSurface.spacing`` says).

    Returns
    -------
    RealizedSurface
    """
    position, radius, colour = realized_points(item, view, projection, output_height)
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

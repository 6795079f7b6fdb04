"""
The points a camera needs, over one frame or many, and their Gaussian surface as a mesh, as
plain arrays: what "Realize for Cycles/EEVEE" turns into Blender geometry. The same culling of
pages and LOD choice as the renderer (:mod:`.selection`); each page gives the level nearest its
blended level, the finest any frame needs. Points the
camera cannot see are kept (no occlusion culling): a path tracer shows them in reflections and
shadows. No ``bpy``, no ``gpu``.

An instanced data set can also be realized as prototypes and their placements
(:func:`realized_prototypes`): each look of a stored page (its level and colours) once, in
its prototype's coordinates, with the transform of every copy that shows it, so that
Blender's instances hold the points of the prototypes, not of every copy.
"""

from dataclasses import dataclass

import numpy as np

from ._preprocess import ROTATION_TOLERANCE, rotation_deviation, unpack_points
from .frame import look_keys
from .selection import select_pages
from .surface_mesh import field_grid, grid_spacing, surface_nets, vertex_colours

__all__ = ["needed_levels", "realized_points", "RealizedPrototype", "realized_prototypes",
           "instance_placements", "RealizedSurface", "realized_surface", "unpack_rgba8"]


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
class RealizedPrototype:
    """
    The points of one stored page at one level in one colour class, and the copies that show
    them.

    Attributes
    ----------
    stored_page, level, colour_class : int
        What the copies share: the stored page, the level they are drawn at and the class of
        copies whose chains take the same colours (:meth:`.dataset.Dataset.chain_classes`).
    position : ndarray, dtype=float32, shape=(m, 3)
        Centres in the prototype's coordinates, Å.
    radius : ndarray, dtype=float32, shape=(m,)
        Å.
    colour : ndarray, dtype=float32, shape=(m, 4)
        Linear RGBA, 0..1.
    pages : ndarray, dtype=int64, shape=(k,)
        The data set's pages (copies of `stored_page`) it stands for, ascending.
    transforms : ndarray, dtype=float64, shape=(k, 4, 4)
        Prototype coordinates to the file's (Å) of each of `pages`.
    """

    stored_page: int
    level: int
    colour_class: int
    position: np.ndarray
    radius: np.ndarray
    colour: np.ndarray
    pages: np.ndarray
    transforms: np.ndarray

    @property
    def placed_points(self):
        """Points of every copy together: ``len(position) * len(pages)``."""
        return len(self.position) * len(self.pages)


def realized_prototypes(item, views, output_height):
    """
    What :func:`realized_points` gives, as prototypes and their placements: the pages
    :func:`needed_levels` chooses, grouped by what they look like (stored page, level and
    colour class), each group's points read once from its first page. Placing each group's
    points by each of its transforms gives :func:`realized_points`' points (in another
    order).

    Parameters
    ----------
    item, views, output_height
        As :func:`realized_points`.

    Returns
    -------
    tuple of RealizedPrototype
        By colour class, then stored page, then level (the order of
        :func:`.frame.look_keys`); a group whose points are all hidden is left out.
    """
    dataset, colouring = item.dataset, item.colouring
    pages, levels = needed_levels(item, views, output_height)
    classes = dataset.chain_classes(colouring)[0][dataset.page_instance[pages]]
    stored = dataset.stored_page[pages]
    look = look_keys(dataset, pages, levels, colouring)  # the renderer's slot and class
    _, first, count = np.unique(look, return_index=True, return_counts=True)
    order = np.argsort(look, kind="stable")  # pages ascending within each look
    prototypes = []
    for members, i in zip(np.split(pages[order], np.cumsum(count)[:-1]), first):
        page, level = pages[i], int(levels[i])
        position, radius, _, _ = unpack_points(dataset.points(page, level))
        words = dataset.colours(page, level, colouring)
        shown = words != 0  # a hidden chain, left out as realized_points leaves it
        if not shown.any():
            continue
        prototypes.append(RealizedPrototype(
            int(stored[i]), level, int(classes[i]),
            position[shown], radius[shown], unpack_rgba8(words[shown]), members,
            dataset.page_transform(members)))
    return tuple(prototypes)


def instance_placements(transforms):
    """
    Rigid transforms as translation, rotation and scale, what Blender's *Instance on
    Points* takes per point.

    Parameters
    ----------
    transforms : ndarray, shape=(k, 4, 4)
        ``[R | t]`` with R orthonormal (the file's instances are checked to be, within
        ``ROTATION_TOLERANCE``); a reflection (det R = -1) is allowed.

    Returns
    -------
    translation : ndarray, dtype=float64, shape=(k, 3)
        t, in the transforms' units.
    quaternion : ndarray, dtype=float64, shape=(k, 4)
        Unit quaternions (w, x, y, z), w >= 0, of the rotation ``sign * R``, the nearest
        rotation where R is not exactly orthonormal.
    sign : ndarray, dtype=float64, shape=(k,)
        +1, or -1 for a reflection: a uniform scale, so that ``sign * rotation`` is R.

    Raises
    ------
    ValueError
        A transform is not rigid (R is not orthonormal within ``ROTATION_TOLERANCE``, 1e-3,
        or the last row is not (0, 0, 0, 1)).
    """
    transforms = np.asarray(transforms, np.float64).reshape(-1, 4, 4)
    rotation = transforms[:, :3, :3]
    rigid = rotation_deviation(rotation) <= ROTATION_TOLERANCE  # NaN compares False
    if (transforms[:, 3] != [0, 0, 0, 1]).any() or not rigid.all():
        raise ValueError("an instance transform is not a rotation and a translation")
    sign = np.sign(np.linalg.det(rotation))
    return transforms[:, :3, 3].copy(), _quaternions(rotation * sign[:, None, None]), sign


def _quaternions(rotation):
    """
    Unit quaternions (w, x, y, z), w >= 0, float64 (k, 4), of rotation matrices (k, 3, 3):
    the eigenvector of the largest eigenvalue of Bar-Itzhack's symmetric 4 x 4 matrix, which
    is exact for a rotation and the nearest rotation's for a matrix that is almost one, with
    no case of a small divisor (trace near -1) to treat apart.
    """
    m = rotation
    xx, xy, xz = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    yx, yy, yz = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    zx, zy, zz = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    k = np.stack([
        np.stack([xx - yy - zz, yx + xy, zx + xz, zy - yz], axis=1),
        np.stack([yx + xy, yy - xx - zz, zy + yz, xz - zx], axis=1),
        np.stack([zx + xz, zy + yz, zz - xx - yy, yx - xy], axis=1),
        np.stack([zy - yz, xz - zx, yx - xy, xx + yy + zz], axis=1)], axis=1) / 3
    _, vectors = np.linalg.eigh(k)
    x, y, z, w = np.moveaxis(vectors[:, :, -1], 1, 0)  # eigh: eigenvalues ascending
    quaternion = np.stack([w, x, y, z], axis=1)
    return quaternion * np.where(w < 0, -1.0, 1.0)[:, None]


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

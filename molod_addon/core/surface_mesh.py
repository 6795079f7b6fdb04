"""
A quad mesh of the Gaussian surface of :mod:`.surface`, for "Realize for Cycles/EEVEE":
the field sampled on a regular grid, contoured by surface nets (S. Gibson, "Constrained
Elastic SurfaceNets", 1998, without the relaxation): one vertex in every grid cell the
surface passes through, at the mean of the cell's edge crossings, and one quad for every grid
edge the surface crosses, joining the four cells around it. The mesh is closed (every edge
bounds an even number of quads: two, or four where two sheets touch in one cell), its quads
face outwards, and every vertex lies in a cell the surface passes through.

Pure numpy, with scipy's k-d tree for vertex colours: no ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass

import numpy as np

from .surface import INFLUENCE_N, influence_radius

__all__ = ["MAX_GRID_NODES", "Grid", "field_grid", "sample_field", "grid_spacing", "SurfaceMesh",
           "surface_nets", "vertex_colours"]

#: The most grid nodes one mesh samples (4 bytes each, plus the contouring's temporaries).
MAX_GRID_NODES = 2**27
# (point, node) pairs evaluated at once while sampling the field
_CHUNK_PAIRS = 2**22


@dataclass(frozen=True)
class Grid:
    """
    The field F = Σᵢ exp(sᵢ (1 − ‖x − cᵢ‖² / rᵢ²)) at the nodes of a regular grid; the
    surface is F = 1 (for one sharpness s, F is the density over its iso-value e^(−s)).

    Attributes
    ----------
    field : ndarray, dtype=float32, shape=(nx, ny, nz)
    origin : ndarray, shape=(3,), Å
        Position of node (0, 0, 0).
    spacing : float, Å
    """

    field: np.ndarray
    origin: np.ndarray
    spacing: float


def grid_spacing(centres, radii, sharpness, finest, max_nodes=MAX_GRID_NODES, n=INFLUENCE_N):
    """
    The grid spacing a mesh of these points uses: `finest` (Å), or the smallest spacing at
    which the grid has at most `max_nodes` nodes.

    Returns
    -------
    float, Å
    """
    centres, radii, sharpness, reach = _points(centres, radii, sharpness, n)
    low, high = _bounds(centres, reach)
    # nodes ≈ prod(extent / h) <= max_nodes: solve for h on the volume, then step up
    spacing = max(float(finest), float(np.cbrt(np.prod(high - low) / max_nodes)))
    while np.prod(_grid_shape(low, high, spacing), dtype=np.float64) > max_nodes:
        spacing *= 1.05
    return spacing


def field_grid(centres, radii, sharpness, spacing, n=INFLUENCE_N):
    """
    Sample the field of the points on a grid that holds every sphere of influence with one
    empty node to spare on each side (so that the surface is closed).

    Parameters
    ----------
    centres : ndarray, shape=(m, 3), Å
    radii : ndarray, shape=(m,), Å
    sharpness : float or ndarray, shape=(m,)
        sᵢ of each point.
    spacing : float, Å
    n : float
        A point is summed within its sphere of influence (:func:`.influence_radius`), as on
        the GPU.

    Returns
    -------
    Grid
    """
    centres, radii, sharpness, reach = _points(centres, radii, sharpness, n)
    if len(radii) == 0:
        raise ValueError("no points to make a surface of")
    low, high = _bounds(centres, reach)
    origin = low - spacing
    shape = _grid_shape(low, high, spacing)
    if np.prod(shape, dtype=np.float64) > MAX_GRID_NODES:
        raise ValueError(f"a grid of {shape[0]}×{shape[1]}×{shape[2]} nodes at {spacing:.3g} Å "
                         f"is more than {MAX_GRID_NODES:,} nodes")
    field = sample_field(origin, spacing, shape, centres, radii, sharpness, n)
    return Grid(field, origin, float(spacing))


def sample_field(origin, spacing, shape, centres, radii, sharpness, n=INFLUENCE_N):
    """
    The field at the nodes ``origin + index · spacing`` (Å) of a grid of `shape`, which must
    hold every point's sphere of influence; parameters as :func:`field_grid`.

    Returns
    -------
    ndarray, dtype=float32, shape=`shape`
    """
    centres, radii, sharpness, reach = _points(centres, radii, sharpness, n)
    origin = np.asarray(origin, np.float64)
    low, high = _bounds(centres, reach)
    if (low < origin).any() or (high > origin + (np.array(shape) - 1) * spacing).any():
        raise ValueError("the grid does not hold every sphere of influence")
    field = np.zeros(shape, np.float32)
    flat = field.reshape(-1)
    strides = np.array([shape[1] * shape[2], shape[2], 1])
    half = np.ceil(reach / spacing).astype(np.int64)
    # points of the same stencil half-width share one list of node offsets
    for k in np.unique(half):
        offsets = _ball_offsets(int(k))
        members = np.flatnonzero(half == k)
        rows = max(1, _CHUNK_PAIRS // len(offsets))
        for start in range(0, len(members), rows):
            point = members[start:start + rows]
            base = np.rint((centres[point] - origin) / spacing).astype(np.int64)
            node = base[:, None, :] + offsets[None]
            delta = origin + node * spacing - centres[point, None, :]
            d2 = np.einsum("poj,poj->po", delta, delta)
            near = d2 <= reach[point, None] ** 2
            value = np.exp(sharpness[point, None] * (1.0 - d2 / radii[point, None] ** 2))
            np.add.at(flat, (node @ strides)[near], value[near].astype(np.float32))
    return field


def _points(centres, radii, sharpness, n):
    """The points as float64 arrays (m, 3), (m,), (m,) and their spheres' of influence
    radii (m,)."""
    centres = np.asarray(centres, np.float64).reshape(-1, 3)
    radii = np.asarray(radii, np.float64).reshape(-1)
    sharpness = np.broadcast_to(np.asarray(sharpness, np.float64), radii.shape)
    return centres, radii, sharpness, influence_radius(radii, sharpness, n=n)


def _bounds(centres, reach):
    """The box (low, high), Å, that holds every sphere of influence."""
    return (centres - reach[:, None]).min(axis=0), (centres + reach[:, None]).max(axis=0)


def _grid_shape(low, high, spacing):
    """Nodes per axis of :func:`field_grid`'s grid over the box: an empty node to spare on
    each side."""
    return tuple(int(k) for k in np.ceil((high - low) / spacing) + 3)


def _ball_offsets(k):
    """Integer offsets that reach every node within k spacings of a point whose nearest node
    is the origin (the point lies within √3/2 spacings of it)."""
    axis = np.arange(-k, k + 1)
    offsets = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    return offsets[np.einsum("oj,oj->o", offsets, offsets) <= (k + np.sqrt(3) / 2) ** 2]


@dataclass(frozen=True)
class SurfaceMesh:
    """
    Attributes
    ----------
    vertices : ndarray, dtype=float32, shape=(v, 3), Å
    quads : ndarray, dtype=int32, shape=(q, 4)
        Vertex indices, counter-clockwise seen from outside.
    """

    vertices: np.ndarray
    quads: np.ndarray


def surface_nets(grid, iso=1.0):
    """
    Contour ``grid.field == iso`` (inside: ``field >= iso``).

    Returns
    -------
    SurfaceMesh
    """
    field = grid.field
    inside = field >= iso
    cells = np.array(field.shape) - 1
    cell_strides = np.array([cells[1] * cells[2], cells[2], 1])
    edge_points, quads_cells, flips = [], [], []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        low = [slice(None)] * 3
        high = [slice(None)] * 3
        low[axis], high[axis] = slice(0, -1), slice(1, None)
        crossing = np.argwhere(inside[tuple(low)] != inside[tuple(high)])
        step = np.zeros(3, np.int64)
        step[axis] = 1
        f0 = field[tuple(crossing.T)]
        f1 = field[tuple((crossing + step).T)]
        t = (iso - f0) / (f1 - f0)
        points = crossing.astype(np.float64)
        points[:, axis] += t
        # the four cells around the edge, counter-clockwise about +axis
        around = np.zeros((4, 3), np.int64)
        around[:, u] = (-1, 0, 0, -1)
        around[:, v] = (-1, -1, 0, 0)
        edge_points.append(points)
        quads_cells.append((crossing[:, None, :] + around[None]) @ cell_strides)
        # the quad faces +axis when the inside lies before the edge's end
        flips.append(~inside[tuple(crossing.T)])
    quads = np.concatenate(quads_cells)
    del quads_cells
    active = np.unique(quads)
    quads = np.searchsorted(active, quads).astype(np.int32)  # cell -> vertex
    edge_points = np.concatenate(edge_points)
    # each crossing adds its point to the vertex of each of its four cells
    count = np.zeros(len(active))
    total = np.zeros((len(active), 3))
    for corner in range(4):
        count += np.bincount(quads[:, corner], minlength=len(active))
        for j in range(3):
            total[:, j] += np.bincount(quads[:, corner], edge_points[:, j], len(active))
    mean = total / count[:, None]
    flip = np.concatenate(flips)
    quads[flip] = quads[flip][:, ::-1]
    vertices = (grid.origin + mean * grid.spacing).astype(np.float32)
    return SurfaceMesh(vertices, quads)


def vertex_colours(vertices, centres, radii, sharpness, colours, neighbours=8):
    """
    The colour of the surface at each vertex: the mean of the nearest points' colours weighted
    by what each adds to the field there, as the GPU surface colours a pixel.

    Parameters
    ----------
    vertices : ndarray, shape=(v, 3), Å
    centres : ndarray, shape=(m, 3), Å
    radii : ndarray, shape=(m,), Å
    sharpness : float or ndarray, shape=(m,)
    colours : ndarray, shape=(m, c)
        Any channels (linear RGBA, say).
    neighbours : int
        Points (nearest by centre) that colour a vertex.

    Returns
    -------
    ndarray, dtype=float32, shape=(v, c)
    """
    from scipy.spatial import cKDTree

    centres = np.asarray(centres, np.float64)
    radii = np.asarray(radii, np.float64)
    sharpness = np.broadcast_to(np.asarray(sharpness, np.float64), radii.shape)
    colours = np.asarray(colours, np.float64)
    k = min(neighbours, len(centres))
    tree = cKDTree(centres)
    mixed = np.empty((len(vertices), colours.shape[1]), np.float32)
    rows = max(1, _CHUNK_PAIRS // (k * colours.shape[1]))
    for start in range(0, len(vertices), rows):
        distance, point = tree.query(vertices[start:start + rows], k=k)
        distance, point = distance.reshape(-1, k), point.reshape(-1, k)
        exponent = sharpness[point] * (1.0 - distance**2 / radii[point] ** 2)
        # relative weights: subtracting each vertex's largest exponent keeps exp() finite
        weight = np.exp(exponent - exponent.max(axis=1, keepdims=True))
        mixed[start:start + rows] = (np.einsum("vk,vkc->vc", weight, colours[point])
                                     / weight.sum(axis=1)[:, None])
    return mixed

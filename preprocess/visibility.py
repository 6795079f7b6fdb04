"""
How much of each atom of a page is seen from outside the page: what a coarse point's colour is
weighted by, so that a cluster shows the colour of the atoms one sees rather than of those
buried under them (docs/benchmarks.md, "Coarse levels where Auto draws them").

The atoms are seen along 14 directions (the 3 axes and the 4 body diagonals, both ways) in
parallel projection on a grid of :data:`CELL_ANGSTROM`: an atom's share of a direction is the
number of grid cells of its disc where its sphere is the nearest surface, over the cells of its
disc; its visibility is the mean over the directions. Only the page's own atoms hide one
another (a page's neighbours, and an instanced prototype's copies, are not there), so atoms at
a page's edge count as seen. Pure numpy, vectorised over atoms; no loop over atoms.
"""

import numpy as np

__all__ = ["CELL_ANGSTROM", "DIRECTIONS", "visible_fraction"]

#: The grid's cell, Å: an atom's disc of 1.7 Å radius covers about 9 cells (against 0.5 Å:
#: a correlation of 0.993 over the atoms of 1sva's page, at a fifth of the time).
CELL_ANGSTROM = 1.0
#: The axes the atoms are seen along, each both ways (unit vectors).
DIRECTIONS = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, 1, -1], [1, -1, 1],
                       [-1, 1, 1]], np.float64)
DIRECTIONS /= np.linalg.norm(DIRECTIONS, axis=1)[:, None]


def visible_fraction(position, radius, cell=CELL_ANGSTROM):
    """
    The share of each atom seen from outside the group of atoms, along :data:`DIRECTIONS`.

    Parameters
    ----------
    position : ndarray, shape=(n, 3), Å
        Atom centres.
    radius : ndarray, shape=(n,), Å
        Atom radii.
    cell : float, optional
        The grid's cell, Å.

    Returns
    -------
    ndarray, dtype=float64, shape=(n,)
        In 0..1: 0 for an atom hidden from every direction, 1 for a lone atom (and for one
        too small to cover a cell's centre).

    Examples
    --------
    >>> lone = visible_fraction(np.zeros((1, 3)), np.array([1.7]))
    >>> float(np.round(lone[0], 2))
    1.0
    """
    position = np.asarray(position, np.float64)
    radius = np.asarray(radius, np.float64)
    n = len(position)
    if n == 0:
        return np.zeros(0)
    span = int(np.ceil(radius.max() / cell))
    seen = np.zeros(n)
    cells = np.zeros(n)
    for axis in DIRECTIONS:
        across, up = _plane_basis(axis)
        atom, key, height = _covered_cells(position @ across / cell, position @ up / cell,
                                           radius / cell, span)
        height *= cell
        depth = (position @ axis).astype(np.float32)[atom]
        n_cells = int(key.max()) + 1 if len(key) else 0
        if n_cells > 4 * len(key):  # a sparse page: number the cells it covers
            _, key = np.unique(key, return_inverse=True)
            n_cells = int(key.max()) + 1
        for nearness in (depth + height, height - depth):
            # per cell, the surface nearest a viewer far along +axis (then -axis) is seen
            nearest = np.full(n_cells, -np.inf, np.float32)
            np.maximum.at(nearest, key, nearness)
            seen += np.bincount(atom[nearness == nearest[key]], minlength=n)
        cells += 2 * np.bincount(atom, minlength=n)
    # an atom smaller than a cell may cover none: it is seen (nothing is that small but H)
    return np.where(cells > 0, seen / np.maximum(cells, 1), 1.0)


#: Atoms whose grid cells :func:`_covered_cells` lays out at once: it bounds the memory a
#: page's visibility takes (a few hundred bytes per atom), whatever the page's atoms.
_ATOMS_AT_ONCE = 256


def _covered_cells(a, b, radius, span):
    """
    The grid cells whose centres lie within each atom's disc, in grid units.

    Parameters
    ----------
    a, b : ndarray, shape=(n,)
        The atoms' centres across the direction, in cells.
    radius : ndarray, shape=(n,)
        Their radii, in cells.
    span : int
        At least the largest radius, in cells.

    Returns
    -------
    atom : ndarray, dtype=int32, shape=(k,)
        The atom of each covered cell.
    key : ndarray, dtype=int64, shape=(k,)
        The cell's number on the grid (0 .. its cells - 1).
    height : ndarray, dtype=float32, shape=(k,)
        The sphere's height over the cell's centre, in cells.
    """
    offset_a, offset_b = (values.ravel() for values in np.meshgrid(
        np.arange(-span, span + 1), np.arange(-span, span + 1), indexing="ij"))
    low_a, low_b = np.floor(a.min()) - span, np.floor(b.min()) - span
    width = int(np.floor(b.max()) + span - low_b) + 1
    atoms, keys, heights = [], [], []
    for start in range(0, len(a), _ATOMS_AT_ONCE):
        part = slice(start, start + _ATOMS_AT_ONCE)
        cell_a = np.floor(a[part])[:, None] + offset_a
        cell_b = np.floor(b[part])[:, None] + offset_b
        off_axis = (cell_a + 0.5 - a[part, None]) ** 2 + (cell_b + 0.5 - b[part, None]) ** 2
        inside = off_axis < radius[part, None] ** 2
        # int32 atoms and float32 heights: half the memory of a page's covered cells, which
        # is what the out-of-core build's peak holds per page
        atoms.append((start + np.nonzero(inside)[0]).astype(np.int32))
        keys.append(((cell_a[inside] - low_a) * width + (cell_b[inside] - low_b)).astype(
            np.int64))
        heights.append(np.sqrt((radius[part, None] ** 2 - off_axis)[inside]).astype(np.float32))
    return np.concatenate(atoms), np.concatenate(keys), np.concatenate(heights)


def _plane_basis(axis):
    """Two unit vectors across `axis` (unit), at right angles to it and each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    across = np.cross(axis, helper)
    across /= np.linalg.norm(across)
    return across, np.cross(axis, across)

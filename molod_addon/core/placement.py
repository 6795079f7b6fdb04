"""
Where a new data set goes: at the 3D cursor, unless something is already there. No ``bpy``.
"""

import numpy as np

from .framing import box_points

__all__ = ["place_beside", "world_box", "lattice_indices", "lattice_offsets", "MAX_GRID"]

#: The most copies along each axis of a lattice (:func:`lattice_offsets`): 16³ = 4,096.
MAX_GRID = 16

#: The gap left beside an occupied box, as a fraction of the new box's width along x.
GAP = 0.1


def world_box(box_min, box_max, model_matrix):
    """
    The world-space bounding box of local boxes under `model_matrix`.

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
        Local boxes (e.g. a data set's pages, Å).
    model_matrix : ndarray, shape=(4, 4)
        Local to world.

    Returns
    -------
    ndarray, dtype=float64, shape=(2, 3)
        Its lowest and highest corner, world units.
    """
    world = box_points(np.min(box_min, axis=0)[None], np.max(box_max, axis=0)[None],
                       model_matrix)
    return np.stack([world.min(axis=0), world.max(axis=0)])


def place_beside(half_size, at, occupied):
    """
    The centre of a new box of `half_size` that lands at `at` unless it would overlap a box of
    `occupied`; then it moves along +x past every occupied box, so that a second import of
    the same structure stands beside the first instead of inside it.

    Parameters
    ----------
    half_size : array_like, shape=(3,)
        Half the new box's extent, world units.
    at : array_like, shape=(3,)
        Where it goes when free (the 3D cursor).
    occupied : array_like, shape=(k, 2, 3)
        World boxes (lowest, highest corner) of what is already there.

    Returns
    -------
    ndarray, dtype=float64, shape=(3,)
    """
    half_size, centre = np.asarray(half_size, np.float64), np.array(at, np.float64)
    occupied = np.asarray(occupied, np.float64).reshape(-1, 2, 3)
    overlaps = ((occupied[:, 0] < centre + half_size) & (occupied[:, 1] > centre - half_size))
    if not overlaps.all(axis=1).any():
        return centre
    centre[0] = occupied[:, 1, 0].max() + (1 + 2 * GAP) * half_size[0]
    return centre


def lattice_offsets(n, low, high):
    """
    Where the copies of an n × n × n lattice of a data set go: spaced by its size, so that
    their boxes touch, the first where the data set is.

    Parameters
    ----------
    n : int
        Copies along each axis, 1 .. :data:`MAX_GRID`.
    low, high : array_like, shape=(3,)
        The data set's bounds (Å).

    Returns
    -------
    ndarray, dtype=float64, shape=(n³, 3)
        Offsets (Å), x fastest.
    """
    spacing = np.asarray(high, np.float64) - np.asarray(low, np.float64)
    return lattice_indices(n) * spacing


def lattice_indices(n):
    """Each copy's (x, y, z) index in an n × n × n lattice (n in 1 .. :data:`MAX_GRID`), x
    fastest: int64, (n³, 3)."""
    if not 1 <= n <= MAX_GRID:
        raise ValueError(f"a lattice has 1..{MAX_GRID} copies along each axis (got {n})")
    index = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return index[:, ::-1]

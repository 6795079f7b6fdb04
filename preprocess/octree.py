"""
The density octree that divides atoms into pages (thesis 3.2.1).

A node holding more than ``max_atoms_per_page`` atoms splits into eight at the centre of its
atoms' bounding box; leaves are the pages. Splitting at the centre of the *atoms'* box rather
than of the cell guarantees progress: along every axis where the atoms are not all equal, both
halves receive atoms. Only atoms that coincide in all three coordinates cannot be separated in
space; such a node is cut into equal runs of atoms instead, so the build always terminates.
"""

import numpy as np

__all__ = ["MAX_ATOMS_PER_PAGE", "build_pages"]

#: The most atoms a page may hold: parent ids have 15 bits (see :mod:`.pointcode`).
MAX_ATOMS_PER_PAGE = 1 << 15

_OCTANT_WEIGHT = np.array([1, 2, 4], dtype=np.uint8)


def build_pages(position, max_atoms_per_page=MAX_ATOMS_PER_PAGE):
    """
    Divide atoms into pages of at most `max_atoms_per_page` atoms each.

    Parameters
    ----------
    position : ndarray, dtype=float32, shape=(n, 3)
        Atom centres in Å; must be finite.
    max_atoms_per_page : int
        1 .. :data:`MAX_ATOMS_PER_PAGE`.

    Returns
    -------
    order : ndarray, dtype=int64, shape=(n,)
        Atom indices sorted by page; page ``p`` holds ``order[page_starts[p]:page_starts[p+1]]``.
        Pages come in depth-first octant order, so neighbouring pages are close in space.
    page_starts : ndarray, dtype=int64, shape=(n_pages + 1,)
        Offsets into `order`, with an exclusive stop.
    page_depth : ndarray, dtype=uint8, shape=(n_pages,)
        Depth of each page in the octree (the root is 0).
    """
    if not 1 <= max_atoms_per_page <= MAX_ATOMS_PER_PAGE:
        raise ValueError(f"max_atoms_per_page must lie in 1..{MAX_ATOMS_PER_PAGE}")
    n = len(position)
    order = np.arange(n, dtype=np.int64)
    starts, depths = [], []
    # Depth-first over (start, stop, depth) ranges of `order`; children are pushed in reverse
    # so that they are visited in octant order.
    stack = [(0, n, 0)]
    while stack:
        start, stop, depth = stack.pop()
        count = stop - start
        if count <= max_atoms_per_page:
            if count:
                starts.append(start)
                depths.append(depth)
            continue
        index = order[start:stop]
        points = position[index].astype(np.float64)
        centre = (points.min(axis=0) + points.max(axis=0)) / 2
        octant = ((points >= centre) * _OCTANT_WEIGHT).sum(axis=1, dtype=np.uint8)
        counts = np.bincount(octant, minlength=8)
        if counts.max() == count:
            # All atoms coincide: split into equal runs that share one place.
            runs = -(-count // max_atoms_per_page)
            bounds = start + (np.arange(runs + 1) * count) // runs
            for run_start, run_stop in zip(bounds[-2::-1], bounds[:0:-1]):
                stack.append((int(run_start), int(run_stop), depth + 1))
            continue
        order[start:stop] = index[np.argsort(octant, kind="stable")]
        bounds = start + np.concatenate(([0], np.cumsum(counts)))
        for child in range(7, -1, -1):
            stack.append((int(bounds[child]), int(bounds[child + 1]), depth + 1))
    page_starts = np.array(starts + [n], dtype=np.int64)
    return order, page_starts, np.array(depths, dtype=np.uint8)

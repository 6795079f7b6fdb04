"""
A copy of a data set drawn as a whole, by one record instead of one per page: the levels
above the page (:func:`whole_levels`).

* **Level 0, its pages' coarsest spheres**: every page's one sphere of the coarsest level,
  placed where the copy's instances put it, as one page. A copy whose pages would all take
  the coarsest level (Auto's level at its nearest point with its pages' largest errors is
  the coarsest: :func:`~.selection.select_copies`) draws exactly these spheres page by page,
  so drawing them as a whole changes nothing but the cost: one record, no choice per page.
  Each sphere's parent is its sphere of level 1 (one of them its heir), so that a copy
  blends from level 0 into level 1 as pages blend into their parents
  (:data:`WHOLE_BLEND_START`): the copy grows into its few spheres over a range of
  distances instead of in one frame.
* **Level 1, a few spheres**: the copy's box cut into :data:`GROUP_CELLS` cells a side,
  one sphere around the coarsest spheres of the pages whose centres lie in each cell (1M4X:
  56 spheres for 1,680 pages).
* **Level 2, one sphere around it**: the sphere around every coarsest sphere of the copy.

A copy takes the coarsest of levels 1 and 2 whose spheres' largest diameter projects to at
most :data:`SPHERE_PIXELS` times Auto's budget at its nearest point: a copy a few pixels
across shows as a few discs of its outer size whatever it holds, and is a few points instead
of its pages' thousands. (That is a screen-space rule, not Auto's error: a sphere's error,
its diameter, is the size of what it stands for.)

Each is placed relative to the copy's centre (:func:`copy_centre`), whose view position the
CPU works out in float64 as it does for a page's origin. Pure numpy: no ``bpy``, no ``gpu``.
"""

import weakref
from dataclasses import dataclass

import numpy as np

from ._preprocess import RADIUS_MAX, pack_points, unpack_points

__all__ = ["WholeLevel", "whole_levels", "copy_centre", "SPHERE_PIXELS", "GROUP_CELLS",
           "WHOLE_BLEND_START"]

#: A copy whose spheres of a level above the page project to at most this many times Auto's
#: budget (in pixels) across is drawn at that level.
SPHERE_PIXELS = 4.0
#: Cells per side of a copy's box whose pages level 1 above the page groups into a sphere.
GROUP_CELLS = 4
#: A copy drawn whole at level 0 blends into level 1 from where level 1's spheres project
#: to this many times their threshold (:data:`SPHERE_PIXELS` times Auto's budget) to where
#: they reach it: over a factor of 1.5 in distance (1M4X turns whole at level 0 1.84 times
#: nearer than at level 1, so it starts unblended).
WHOLE_BLEND_START = 1.5


@dataclass(frozen=True)
class WholeLevel:
    """
    One level above the page.

    Attributes
    ----------
    spheres : ndarray, dtype=uint32, shape=(k, 4)
        Packed points relative to :func:`copy_centre` (each its own parent).
    groups : ndarray, dtype=int64, shape=(n_pages,)
        The sphere each page's coarsest sphere belongs to (what gives its colour).
    error : float
        Å: the largest distance of a point of its spheres from an atom (0 for level 0,
        whose spheres are the pages' own; the largest diameter of its spheres above).
    low, high : ndarray, dtype=float64, shape=(3,)
        The box around its spheres, relative to :func:`copy_centre`, Å.
    """

    spheres: np.ndarray
    groups: np.ndarray
    error: float
    low: np.ndarray
    high: np.ndarray


def copy_centre(dataset):
    """The centre of the box around every page of `dataset`, float64, (3,), Å: where a whole
    copy's points are drawn relative to."""
    return _shapes(dataset)[0]


def whole_levels(dataset):
    """The levels above the page of `dataset` (:class:`WholeLevel` each: level 0 its pages'
    coarsest spheres, then a few spheres and one sphere, where a radius code can hold them);
    made once per data set."""
    return _shapes(dataset)[1]


def _levels_above(dataset):
    """The centre and the :class:`WholeLevel` list of `dataset`."""
    low, high = dataset.box_min.min(axis=0), dataset.box_max.max(axis=0)
    centre = (low.astype(np.float64) + high.astype(np.float64)) / 2
    spheres = dataset.top_spheres()
    position, radius, _, _ = unpack_points(spheres)
    transform = dataset.page_transform(np.arange(dataset.n_pages))
    placed = (np.einsum("nij,nj->ni", transform[:, :3, :3], position.astype(np.float64))
              + transform[:, :3, 3] - centre)
    radius = radius.astype(np.float64)
    above = [level for level in (
        _group_spheres(placed, radius, *_cells(placed, GROUP_CELLS)),
        _group_spheres(placed, radius, np.zeros(dataset.n_pages, np.int64), 1))
        if level.error < np.inf]
    page_spheres = spheres.copy()
    page_spheres[:, :3] = placed.astype("<f4").view(np.uint32)
    page_spheres[:, 3] &= np.uint32(0xFFFF)  # the radius; parent 0, no heir, unless:
    low, high = (placed - radius[:, None]).min(axis=0), (placed + radius[:, None]).max(axis=0)
    if above:  # each sphere's parent: its sphere of the next level; its largest the heir
        groups = above[0].groups
        order = np.lexsort((-radius, groups))
        heir = np.zeros(dataset.n_pages, bool)
        heir[order[np.flatnonzero(np.diff(groups[order], prepend=-1))]] = True
        page_spheres[:, 3] |= ((groups.astype(np.uint32) << 16)
                               | (heir.astype(np.uint32) << 31))
        # (blending, the spheres reach the next level's)
        low, high = np.minimum(low, above[0].low), np.maximum(high, above[0].high)
    pages = np.arange(dataset.n_pages)
    return centre, [WholeLevel(page_spheres, pages, 0.0, low, high)] + above


def _cells(placed, cells):
    """The cell of a `cells`³ grid over the box of `placed` ((n, 3)) each point lies in,
    numbered over the cells that hold one (int64, (n,)), and how many cells do."""
    low, high = placed.min(axis=0), placed.max(axis=0)
    index = np.clip(((placed - low) / np.maximum(high - low, 1e-9) * cells).astype(np.int64),
                    0, cells - 1)
    used, groups = np.unique((index[:, 0] * cells + index[:, 1]) * cells + index[:, 2],
                             return_inverse=True)
    return groups.astype(np.int64), len(used)


def _group_spheres(placed, radius, groups, n_groups):
    """The spheres around the coarsest spheres (`placed`, `radius`) of each group: at the
    centre of their box, enclosing them all."""
    low = np.full((n_groups, 3), np.inf)
    high = np.full((n_groups, 3), -np.inf)
    np.minimum.at(low, groups, placed - radius[:, None])
    np.maximum.at(high, groups, placed + radius[:, None])
    centre = (low + high) / 2
    reach = np.zeros(n_groups)
    np.maximum.at(reach, groups, np.linalg.norm(placed - centre[groups], axis=1) + radius)
    if reach.max() > RADIUS_MAX:  # no radius code holds it
        return WholeLevel(np.zeros((0, 4), np.uint32), groups, np.inf, low.min(0), high.max(0))
    spheres = pack_points(centre, reach, np.zeros(n_groups, np.int64), np.zeros(n_groups, bool))
    return WholeLevel(spheres, groups, float(2 * reach.max()),
                      (centre - reach[:, None]).min(axis=0), (centre + reach[:, None]).max(axis=0))


_SHAPES = weakref.WeakKeyDictionary()


def _shapes(dataset):
    if dataset not in _SHAPES:
        _SHAPES[dataset] = _levels_above(dataset)
    return _SHAPES[dataset]

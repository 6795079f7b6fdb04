"""
Which pages of a data set a view needs, and at which level: frustum culling of page boxes
followed by the LOD choice of :mod:`.lod`, for every copy of the data set at once (the
Empties of one file: duplicates, a lattice). The renderer draws this selection; "Realize"
turns the same selection of one copy into Blender geometry. No ``bpy``, no ``gpu``.

Culling is hierarchical: each copy's box (around all its pages) against its frustum first,
so that a copy outside is culled whole and a copy wholly inside needs no test of its pages;
only the pages of a copy that the frustum cuts go through the hierarchy of page boxes
(:class:`~.frustum.BoxHierarchy`). The LOD choice is made once for a copy whose pages all
take the same level (:func:`copy_levels_agree`: Auto's levels only grow with the distance
and fall with the error, so the level at its nearest point with its pages' largest errors
and the level at its farthest with their smallest bound every page's), else page by page;
either way each page gets the level :func:`~.lod.page_levels` gives it.

An instanced file's copies are planned by blocks of pages where they are given
(:mod:`.blocks`): the blocks' boxes against each copy's frustum instead of the hierarchy, and
a block far enough for its depth extent is one entry at the level of its nearest point.
"""

import weakref
from dataclasses import dataclass

import numpy as np

from .blocks import BLOCK_DEPTH_RATIO
from .frustum import (box_in_frustums, box_view_depth, boxes_in_frustums, boxes_visible,
                      pixels_per_unit)
from .lod import page_levels
from .wholes import SPHERE_PIXELS, WHOLE_BLEND_START, whole_levels

__all__ = ["PageSelection", "CopySelection", "select_pages", "select_copies"]


@dataclass(frozen=True)
class PageSelection:
    """
    Attributes
    ----------
    pages : ndarray, dtype=int64, shape=(n,)
        Visible pages, nearest first.
    fine : ndarray, dtype=int64, shape=(n,)
        The finer of the two levels each page is drawn with.
    blend : ndarray, dtype=float64, shape=(n,)
        How far each page has blended from `fine` towards ``fine + 1`` (0 at the last level).
    scale : float
        View units per Å of the model-view matrix.
    """

    pages: np.ndarray
    fine: np.ndarray
    blend: np.ndarray
    scale: float


@dataclass(frozen=True)
class CopySelection:
    """
    The visible pages of every copy of a data set: one entry per copy and page, copy after
    copy, each copy's pages in ascending order.

    Attributes
    ----------
    copy, pages : ndarray, dtype=int64, shape=(n,)
        The copy (an index into the model-views selected for) and the page of each entry.
    fine : ndarray, dtype=int64, shape=(n,)
    blend : ndarray, dtype=float64, shape=(n,)
        As in :class:`PageSelection`.
    near, far : ndarray, dtype=float64, shape=(n,)
        View depth of the nearest point of the page's level-0 box (its atoms), at least 0,
        view units: what its level is chosen by; and of its farthest point.
    scale : ndarray, dtype=float64, shape=(n_copies,)
        View units per Å of each copy's model-view.
    copies_tested : int
        Copies whose pages were tested one by one against the frustum (those it cuts).
    whole : ndarray, dtype=int64, shape=(n_copies,)
        The level above the page each copy is drawn at as a whole (:mod:`.wholes`), -1 for
        one drawn page by page; a copy drawn whole has no entries. Level 0, its pages'
        coarsest spheres, where every page would take the coarsest level; a coarser one
        where its error projects within Auto's budget.
    copy_near, copy_far : ndarray, dtype=float64, shape=(n_copies,)
        View depth of the nearest (at least 0) and farthest point of each copy's box.
    whole_blend : ndarray, dtype=float64, shape=(n_copies,)
        How far a copy drawn whole at level 0 has blended into level 1 (0 for the others).
    block : ndarray, dtype=int64, shape=(n,)
        The block (:mod:`.blocks`) an entry stands for, -1 for one page: the entries of
        pages come first, copy after copy, then those of blocks, whose `pages` is the
        block's key page and `near`, `far` the depths of its atoms' box.
    """

    copy: np.ndarray
    pages: np.ndarray
    fine: np.ndarray
    blend: np.ndarray
    near: np.ndarray
    far: np.ndarray
    scale: np.ndarray
    copies_tested: int = 0
    whole: np.ndarray = None
    copy_near: np.ndarray = None
    copy_far: np.ndarray = None
    whole_blend: np.ndarray = None
    block: np.ndarray = None

    def __len__(self):
        return len(self.pages)

    def pages_of(self, blocks):
        """How many pages each entry stands for (1, or its block's count): int64, (n,)."""
        if blocks is None or self.block is None:
            return np.ones(len(self.pages), np.int64)
        return np.where(self.block >= 0, blocks.count.take(np.maximum(self.block, 0)), 1)


def select_pages(dataset, lod, model_view, projection, output_height, cull=True,
                 framerate_level=0, error_scale=1.0):
    """
    The selection of one copy (:func:`select_copies` with one model-view), nearest first.

    Parameters
    ----------
    dataset : Dataset
    lod : LodSettings
    model_view, projection : ndarray, shape=(4, 4)
        Object (Å) to view, view to clip.
    output_height : int
        Height in pixels of the image the LOD is chosen for.
    cull : bool
        Skip pages whose boxes lie outside the view frustum.
    framerate_level : int
        FRAMERATE mode: the level of :class:`~.lod.FrameRateLevel`.
    error_scale : float
        AUTO counts each level's recorded error this many times.

    Returns
    -------
    PageSelection
    """
    selection = select_copies(dataset, lod, np.asarray(model_view, np.float64)[None],
                              projection, output_height, cull, framerate_level, error_scale)
    order = np.argsort(selection.near, kind="stable")
    return PageSelection(pages=selection.pages[order], fine=selection.fine[order],
                         blend=selection.blend[order], scale=float(selection.scale[0]))


def select_copies(dataset, lod, model_views, projection, output_height, cull=True,
                  framerate_level=0, error_scale=1.0, wholes=False, hidden=None, blocks=None):
    """
    Cull the pages of every copy and choose their levels (the arguments as for
    :func:`select_pages`, with `model_views` of shape (n_copies, 4, 4)).

    Parameters
    ----------
    wholes : bool
        Draw copies as wholes where that is exact (every page would take the coarsest
        level) or within Auto's budget (one sphere): see :mod:`.wholes`.
    hidden : ndarray of bool, shape=(n_pages,), optional
        Pages left out before anything is planned of them (a hidden ingredient's:
        :meth:`.dataset.Dataset.hidden_pages`). A copy is then never drawn whole, as its
        wholes hold the hidden pages' spheres too.
    blocks : PageBlocks, optional
        Plan the copies in view block by block (:mod:`.blocks`): a block far enough for its
        depth extent is one entry, the others' pages are planned one by one (not with
        `hidden`, nor in DISTANCE mode, whose levels are the pages' own).

    Returns
    -------
    CopySelection
    """
    model_views = np.asarray(model_views, np.float64).reshape(-1, 4, 4)
    projection = np.asarray(projection, np.float64)
    clips = projection @ model_views
    scale = np.abs(np.linalg.det(model_views[:, :3, :3])) ** (1 / 3)
    geometry = _geometry(dataset)
    n_copies = len(clips)
    if cull:
        outside, inside = box_in_frustums(geometry.low, geometry.high, clips)
    else:
        outside, inside = np.zeros(n_copies, bool), np.ones(n_copies, bool)
    copy_near, copy_far = box_view_depth(geometry.low[None], geometry.high[None], model_views)
    copy_near, copy_far = np.maximum(copy_near[:, 0], 0.0), copy_far[:, 0]
    whole, whole_blend = np.full(n_copies, -1, np.int64), np.zeros(n_copies)
    if wholes and hidden is None:
        whole, whole_blend = _wholes(dataset, lod, projection, output_height, ~outside,
                                     copy_near, copy_far, scale, framerate_level, error_scale)
        inside &= whole < 0
        outside |= whole >= 0  # (no pages of their own)
    cut = np.flatnonzero(~inside & ~outside)
    copies_tested = len(cut)
    if blocks is not None and hidden is None and lod.mode != "DISTANCE":
        block_part, expanded = _block_entries(dataset, lod, blocks, projection, output_height,
                                              model_views, clips, np.flatnonzero(~outside),
                                              scale, framerate_level, error_scale)
        inside, cut = np.zeros(n_copies, bool), cut[:0]
    else:
        empty = np.zeros(0, np.int64)
        block_part, expanded = None, (empty, empty, np.zeros(0, bool))
    page_part = _page_entries(dataset, lod, projection, output_height, model_views, clips,
                              inside, cut, expanded, scale, framerate_level, error_scale,
                              hidden)
    copies = dict(whole=whole, copy_near=copy_near, copy_far=copy_far, whole_blend=whole_blend)
    parts = [part for part in (page_part, block_part) if part is not None]
    if not parts:
        empty = np.zeros(0, np.int64)
        return CopySelection(empty, empty, empty, np.zeros(0), np.zeros(0), np.zeros(0),
                             scale, copies_tested, block=empty, **copies)
    joined = [np.concatenate(arrays) for arrays in zip(*parts)]
    return CopySelection(*joined[:6], scale, copies_tested, block=joined[6], **copies)


def _block_entries(dataset, lod, blocks, projection, output_height, model_views, clips,
                   copies, scale, framerate_level, error_scale):
    """
    The entries of the blocks of `copies` (int64: those not outside the frustum, nor drawn
    whole) that are not outside the frustum and whose depth extent is within
    :data:`~.blocks.BLOCK_DEPTH_RATIO` of their nearest depth, as the arrays of a
    :class:`CopySelection` (copy, key page, fine, blend, near, far, block), or None; and the
    pages of the other blocks not outside it, to be planned page by page: (copy, page,
    whether the frustum may cut its box), by copy.
    """
    outside, inside = boxes_in_frustums(blocks.low, blocks.high, clips[copies])
    near, far = box_view_depth(blocks.atoms_low, blocks.atoms_high, model_views[copies])
    # (a block the frustum cuts is drawn whole too: the vertex stage culls what lies off
    # the screen, and the page by page test would cost more than it saves)
    compact = ~outside & (near > 0) & (far - near <= BLOCK_DEPTH_RATIO * near)
    row, block = np.nonzero(~compact & ~outside)
    pages, index = blocks.page_entries(block)
    expanded = (copies[row].take(index), pages, ~inside[row, block].take(index))
    row, block = np.nonzero(compact)
    if not len(block):
        return None, expanded
    copy, near, far = copies[row], near[row, block], far[row, block]
    key_page = blocks.key_page[block]
    level = _levels_at(dataset, lod, projection, output_height, near, scale[copy],
                       dataset.error[key_page], framerate_level, error_scale)
    fine, blend = _fine_and_blend(level, dataset.n_levels - 1)
    return (copy, key_page, fine, blend, near, far, block), expanded


def _page_entries(dataset, lod, projection, output_height, model_views, clips, inside, cut,
                  expanded, scale, framerate_level, error_scale, hidden):
    """The entries of single pages, copy after copy: every page of a copy `inside` (bool,
    (n_copies,)), those the hierarchy keeps of a copy the frustum cuts (`cut`, its
    indices) and the `expanded` pages (copy, page, tested, by copy) of blocks planned page
    by page;
    as the arrays of a :class:`CopySelection` (copy, page, fine, blend, near, far, block),
    or None."""
    n_pages, n_copies = dataset.n_pages, len(clips)
    geometry = _geometry(dataset)
    cut_copy, cut_pages, cut_inside = dataset.hierarchy.visible_in(clips[cut])
    cut_copy = cut[cut_copy]
    expanded_copy, expanded_pages, expanded_tested = expanded
    cut_counts = np.bincount(cut_copy, minlength=n_copies)
    counts = (np.where(inside, n_pages, 0) + cut_counts
              + np.bincount(expanded_copy, minlength=n_copies))
    copy = np.repeat(np.arange(n_copies), counts)
    pages = np.empty(len(copy), np.int64)
    tested = np.zeros(len(copy), bool)  # entries whose page box the frustum may cut
    # (a copy is inside, cut or planned by blocks: its entries come from one of them)
    source = np.repeat(np.where(inside, 0, np.where(cut_counts > 0, 1, 2)), counts)
    pages[source == 0] = np.tile(np.arange(n_pages), int(inside.sum()))
    pages[source == 1], tested[source == 1] = cut_pages, ~cut_inside  # (both by copy)
    pages[source == 2], tested[source == 2] = expanded_pages, expanded_tested
    if hidden is not None:
        shown = ~hidden[pages]
        copy, pages, tested = copy[shown], pages[shown], tested[shown]
        counts = np.bincount(copy, minlength=n_copies)
    seen = np.flatnonzero(counts)
    if not len(seen):
        return None
    # the depth of every page's atoms under each copy seen, then of the entries
    row = np.zeros(n_copies, np.int64)
    row[seen] = np.arange(len(seen))
    near, far = box_view_depth(geometry.atoms_low, geometry.atoms_high, model_views[seen])
    index = row[copy] * n_pages + pages
    near, far = np.maximum(near.ravel().take(index), 0.0), far.ravel().take(index)
    level = _levels(dataset, lod, projection, output_height, copy, pages, near, seen, counts,
                    scale, framerate_level, error_scale)
    top = dataset.n_levels - 1
    fine, blend = _fine_and_blend(level, top)
    if tested.any():  # the boxes of the two levels drawn, of pages the frustum cuts
        entries = np.flatnonzero(tested)
        page, low_level = pages[entries], fine[entries]
        coarse = np.minimum(low_level + 1, top)
        low = np.minimum(dataset.level_box_min[page, low_level],
                         dataset.level_box_min[page, coarse])
        high = np.maximum(dataset.level_box_max[page, low_level],
                          dataset.level_box_max[page, coarse])
        shown = boxes_visible(low, high, clips[copy[entries]])
        if not shown.all():
            keep = np.ones(len(pages), bool)
            keep[entries] = shown
            copy, pages, fine, blend, near, far = (
                a[keep] for a in (copy, pages, fine, blend, near, far))
    return copy, pages, fine, blend, near, far, np.full(len(pages), -1, np.int64)


def _fine_and_blend(level, top):
    """The finer level drawn (int64) and the blend towards the next of each of `level`
    (float, at most `top`, the coarsest: its blend is 0)."""
    fine = np.minimum(np.floor(level).astype(np.int64), top)
    return fine, np.where(fine < top, level - fine, 0.0)


def copy_levels_agree(low_level, high_level):
    """Whether the bounds of a copy's levels (at its nearest point with its pages' largest
    errors, at its farthest with their smallest) are one level: then every page of the copy
    takes it (Auto's levels are monotonic: ``tests/core/test_lod_monotonic.py``)."""
    return np.asarray(low_level) == np.asarray(high_level)


def _levels_at(dataset, lod, projection, output_height, distance, copy_scale, error,
               framerate_level, error_scale):
    """:func:`~.lod.page_levels` of pages at `distance` (view units) with `error` (Å, (n,
    n_levels)) under copies of `copy_scale` (view units per Å)."""
    pixels = pixels_per_unit(projection, output_height, np.maximum(distance, 1e-6)) * copy_scale
    return page_levels(lod, dataset.n_levels, distance / copy_scale, pixels,
                       error * error_scale, framerate_level)


def _wholes(dataset, lod, projection, output_height, candidate, near, far, scale,
            framerate_level, error_scale):
    """The level above the page each copy (of the `candidate` ones) is drawn at as a whole,
    -1 where none (:attr:`CopySelection.whole`), and how far one at level 0 has blended into
    level 1 (:attr:`CopySelection.whole_blend`)."""
    geometry = _geometry(dataset)
    n = len(near)
    top = dataset.n_levels - 1
    # every page's level lies between these (Auto's levels are monotonic)
    finest = _levels_at(dataset, lod, projection, output_height, near, scale,
                        np.broadcast_to(geometry.error_high, (n, dataset.n_levels)),
                        framerate_level, error_scale)
    coarsest = _levels_at(dataset, lod, projection, output_height, far, scale,
                          np.broadcast_to(geometry.error_low, (n, dataset.n_levels)),
                          framerate_level, error_scale)
    whole = np.where(candidate & copy_levels_agree(finest, coarsest) & (finest == top), 0, -1)
    above = whole_levels(dataset)
    if lod.mode == "AUTO" and len(above) > 1:  # a few spheres where they are a few pixels
        pixels = pixels_per_unit(projection, output_height, np.maximum(near, 1e-6)) * scale
        for level in range(1, len(above)):  # the coarsest that is small enough wins
            small = (near > 0) & (above[level].error * pixels
                                  <= SPHERE_PIXELS * lod.error_pixels)
            whole = np.where(candidate & small, level, whole)
        # level 0 grows into level 1 as level 1's spheres near their threshold
        share = above[1].error * pixels / (SPHERE_PIXELS * lod.error_pixels)
        blend = np.clip((WHOLE_BLEND_START - share) / (WHOLE_BLEND_START - 1), 0.0, 1.0)
        return whole, np.where(whole == 0, blend, 0.0)
    return whole, np.zeros(n)


def _levels(dataset, lod, projection, output_height, copy, pages, near, seen, counts, scale,
            framerate_level, error_scale):
    """The level (float) of each entry: once per copy whose pages agree, else per page."""
    n_levels = dataset.n_levels
    geometry = _geometry(dataset)

    def levels_at(distance, copy_scale, error):
        return _levels_at(dataset, lod, projection, output_height, distance, copy_scale,
                          error, framerate_level, error_scale)

    starts = np.concatenate([[0], np.cumsum(counts[seen])])[:-1]
    nearest = np.minimum.reduceat(near, starts)
    farthest = np.maximum.reduceat(near, starts)
    copy_scale = scale[seen]
    low = levels_at(nearest, copy_scale, np.broadcast_to(geometry.error_high,
                                                         (len(seen), n_levels)))
    high = levels_at(farthest, copy_scale, np.broadcast_to(geometry.error_low,
                                                           (len(seen), n_levels)))
    agree = copy_levels_agree(low, high)
    level = np.repeat(low, counts[seen])
    alone = ~np.repeat(agree, counts[seen])
    if alone.any():
        level[alone] = levels_at(near[alone], scale[copy[alone]],
                                 dataset.error[pages[alone]])
    return level


@dataclass(frozen=True)
class _Geometry:
    """What selection needs of a data set's pages as a whole, made once per data set."""

    low: np.ndarray  # (3,) the box around every page, Å
    high: np.ndarray
    atoms_low: np.ndarray  # (n_pages, 3) the box of each page's atoms, float64, Å
    atoms_high: np.ndarray
    error_high: np.ndarray  # (n_levels,) the largest and smallest error of a page per level
    error_low: np.ndarray


_GEOMETRY = weakref.WeakKeyDictionary()


def _geometry(dataset):
    if dataset not in _GEOMETRY:
        error = np.asarray(dataset.error, np.float64)
        _GEOMETRY[dataset] = _Geometry(
            dataset.box_min.min(axis=0).astype(np.float64),
            dataset.box_max.max(axis=0).astype(np.float64),
            dataset.level_box_min[:, 0].astype(np.float64),
            dataset.level_box_max[:, 0].astype(np.float64),
            error.max(axis=0), error.min(axis=0))
    return _GEOMETRY[dataset]

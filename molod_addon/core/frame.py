"""
The frame plan: what one frame draws of each item, and the arrays each GPU upload needs, all
worked out without a GPU; and the frame's statistics.

The items of a frame (a data set with its placement and settings each) come in groups of
copies (:func:`copy_groups`: the Empties of one file with the same settings, such as a
lattice), and each group is planned at once (:func:`plan_copies`): its copies' pages are
culled and their levels chosen together (:mod:`.selection`), and the data set's
:class:`Residency` (its LRU cache of page slots, :mod:`.page_cache`, and its frame-rate level)
assigns the slots they share. :func:`frame_draws` then orders every entry of every plan into
the frame's instanced draws, one sequence of depth bands for all of them. The render layer
turns the plans into textures and draw calls; it reads points and colours only through
:func:`page_arrays` and :func:`overview_arrays`.

Pure numpy: no ``bpy``, no ``gpu``.
"""

import weakref
from dataclasses import dataclass, field, fields

import numpy as np

from . import palette
from .blocks import BLOCK_BIT, BLOCK_PAGES, page_blocks
from .colouring import DEFAULT_COARSE, ChainStyle, Colouring
from .frustum import box_view_depth
from .lod import FrameRateLevel, LodSettings
from ._preprocess import unpack_points
from .occlusion import MAX_BANDS, axis_orders, depth_layers, tile_size
from .page_cache import CachePlan, PageCache
from .selection import CopySelection, select_copies
from .sprites import sprite_scales
from .styles import DEFAULT_STYLE, STYLES
from .surface import DEFAULT_SHARPNESS
from .wholes import copy_centre, whole_levels

__all__ = ["DrawItem", "Residency", "copy_groups", "CopiesPlan", "plan_copies", "PageArrays",
           "page_arrays", "whole_arrays", "page_origins", "look_keys", "class_pages",
           "stored_origins", "origin_in_view", "nearest_depth", "FrameDraws", "Run",
           "frame_draws", "instance_texels",
           "stored_page_texels", "RECORD_TEXELS", "COPY_TEXELS", "INSTANCE_TEXELS",
           "STORED_TEXELS", "OVERVIEW", "WHOLE", "page_colours", "overview_arrays",
           "FrameStats", "FRAME_KEYS", "BYTES_PER_POINT", "COLOUR_BYTES",
           "ORDER_BYTES_PER_POINT"]

#: GPU bytes of a point's colour (RGBA8), one for each class of copies in an instanced slot.
COLOUR_BYTES = 4
#: GPU bytes per point: 16 for the packed point and 4 for its colour.
BYTES_PER_POINT = 16 + COLOUR_BYTES
#: GPU bytes per point of a level drawn from a slot for its place in the page's order along
#: each axis (:func:`.occlusion.axis_orders`: three 16-bit indices).
ORDER_BYTES_PER_POINT = 6


@dataclass(frozen=True)
class DrawItem:
    """
    One data set to draw.

    Attributes
    ----------
    dataset : Dataset
    model_matrix : ndarray, shape=(4, 4)
        Object space (Å) to world space.
    lod : LodSettings
    colour_scheme : {"ELEMENT", "CHAIN", "RESIDUE", "ENTITY", "BFACTOR"}
        Upper case, as every enumeration of molod (LOD modes, overlays) and Blender's. A
        scheme the file has no field for is drawn by element (the UI says why).
    coarse_colour : {"MAJORITY", "MEAN"}
        How a coarse point gets one colour from its atoms (:mod:`.colouring`).
    chain_style : ChainStyle
        Chain groups hidden or in a colour of the user's.
    gpu_budget_mb : float
        GPU memory for this data set's page slots, MB.
    overlay : {"NONE", "AGE", "LEVEL"}
        Debug overlay of page boxes: by LRU age (green recent, red old) or by level drawn.
    cull : bool
        Skip pages whose boxes lie outside the view frustum.
    occlusion : bool
        Skip blocks of points hidden behind points drawn nearer (:mod:`.occlusion`); the
        image stays the same.
    name : str
        What the caller calls it (the Blender object's name), for its statistics.
    style : str
        The id of its render style (a key of :data:`.styles.STYLES`): van der Waals
        spheres, or the Gaussian surface of the points drawn (:mod:`.surface`).
    sharpness : float
        SURFACE: the Gaussian's sharpness s (> 0; larger is closer to the spheres).
    tint : tuple of 3 float
        Linear-light factors on every colour drawn: the shade of this copy of the data set
        (:func:`.palette.copy_tint`), so that copies side by side differ.
    """

    dataset: object
    model_matrix: np.ndarray
    lod: LodSettings = LodSettings()
    colour_scheme: str = "CHAIN"
    coarse_colour: str = DEFAULT_COARSE
    chain_style: ChainStyle = ChainStyle()
    gpu_budget_mb: float = 2048.0
    overlay: str = "NONE"
    cull: bool = True
    occlusion: bool = True
    name: str = ""
    style: str = DEFAULT_STYLE
    sharpness: float = DEFAULT_SHARPNESS
    tint: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        if self.style not in STYLES:
            raise ValueError(f"unknown style '{self.style}' (choose from {', '.join(STYLES)})")
        if not self.sharpness > 0:  # (false for nan too)
            raise ValueError(f"the surface's sharpness must be > 0 (got {self.sharpness})")

    @property
    def error_scale(self):
        """How many times Auto counts a level's recorded error: its style's
        (:attr:`.styles.Style.error_scale`)."""
        return STYLES[self.style].error_scale

    @property
    def colouring(self):
        """The :class:`~.colouring.Colouring` the item is drawn with (by element where the
        file lacks its scheme's field)."""
        scheme = self.colour_scheme
        if scheme not in getattr(self.dataset, "colour_schemes", (scheme,)):
            scheme = "ELEMENT"
        return Colouring(scheme, self.coarse_colour, self.chain_style)

    @property
    def slot_key(self):
        """What the page slots' sizes depend on: items with the same key can take over each
        other's GPU pages, recolouring them (:attr:`residency_key` without the colouring)."""
        return (self.dataset, min(self.lod.basic_level, self.dataset.n_levels - 1),
                float(self.gpu_budget_mb))

    @property
    def copies_key(self):
        """What an item shares with the copies it is planned and drawn with
        (:func:`copy_groups`): every setting but its placement and name (as given: cheap
        enough for thousands of Empties a frame)."""
        return (id(self.dataset), self.lod, self.colour_scheme, self.coarse_colour,
                self.chain_style, self.gpu_budget_mb, self.overlay, self.cull, self.occlusion,
                self.style, self.sharpness)

    @property
    def residency_key(self):
        """What the page slots depend on: items with the same key share their GPU pages
        (duplicated objects, one data set in two views)."""
        return (*self.slot_key, self.colouring)


class Residency:
    """
    What a data set keeps between frames for one set of slot parameters
    (:attr:`DrawItem.residency_key`): the LRU cache of its page slots and its frame-rate
    level. Slots are sized for the basic level and the next coarser one; the overview (one
    sphere per page, always resident) comes out of the budget first.

    A slot holds what a key names (:meth:`keys`). In a flattened data set the key is the
    page, and a page drawn at another level fills its slot again. In an instanced one the
    copies of a stored page share it: the key is the stored page and its level, so one copy
    drawn near and another far hold two slots, and every copy at one level draws from one.
    Its colours are those of each class of copies that look alike
    (:meth:`~.dataset.Dataset.chain_classes`), one after the other: a copy's points are
    coloured by its class's (:func:`page_colours`).
    """

    def __init__(self, item):
        dataset, lod = item.dataset, item.lod
        basic = min(lod.basic_level, dataset.n_levels - 1)
        coarser = min(basic + 1, dataset.n_levels - 1)
        # (a colour of each class a point: the most classes, by chain)
        extra_colours = COLOUR_BYTES * (dataset.chain_classes("CHAIN")[1] - 1)
        self.slot_bytes = int((BYTES_PER_POINT + ORDER_BYTES_PER_POINT + extra_colours)
                              * dataset.counts[:, basic].max()
                              + (BYTES_PER_POINT + extra_colours)
                              * dataset.counts[:, coarser].max())
        self.overview_bytes = BYTES_PER_POINT * int(dataset.counts[:, -1].sum())
        budget = item.gpu_budget_mb * 1e6 - self.overview_bytes
        n_slots = int(max(budget, 0) // self.slot_bytes)
        if dataset.instanced:
            n_keys = len(dataset.stored_box_min) * dataset.n_levels
        else:
            n_keys = dataset.n_pages
        self.cache = PageCache(n_keys, min(n_slots, n_keys))
        self.framerate = FrameRateLevel(basic, dataset.n_levels - 1)

    @staticmethod
    def keys(dataset, pages, levels):
        """The slot key of each of `pages` drawn at `levels` (int arrays)."""
        pages = np.asarray(pages, np.int64)
        if not dataset.instanced:
            return pages
        return dataset.stored_page[pages] * dataset.n_levels + np.asarray(levels, np.int64)


def look_keys(dataset, pages, levels, colouring):
    """What each of `pages` drawn at `levels` (int arrays) looks like in `colouring`: its slot
    key (:meth:`Residency.keys`) and, in an instanced data set, the class of its copy
    (:meth:`~.dataset.Dataset.chain_classes`); pages of one look draw the same points in the
    same colours."""
    keys = Residency.keys(dataset, pages, levels)
    if not dataset.instanced:
        return keys
    classes, _ = dataset.chain_classes(colouring)
    n_keys = len(dataset.stored_box_min) * dataset.n_levels
    return classes[dataset.page_instance[np.asarray(pages, np.int64)]] * n_keys + keys


def copy_groups(items):
    """
    The items as groups of copies planned together: those of one data set whose settings are
    the same (:attr:`DrawItem.copies_key`), differing only in placement and name, such as a
    lattice of Empties or duplicated objects.

    Returns
    -------
    list of list of int
        The indices into `items` of each group, groups in the order of their first item.
    """
    groups = {}
    for index, item in enumerate(items):
        groups.setdefault(item.copies_key, []).append(index)
    return list(groups.values())


@dataclass
class CopiesPlan:
    """
    What one frame draws of a group of copies (:func:`copy_groups`): every copy's visible
    pages, planned at once.

    Attributes
    ----------
    items : list of DrawItem
        The copies; they share every setting but the placement.
    residency : Residency
    model_views : ndarray, shape=(n_copies, 4, 4)
        Each copy's object (Å) to view.
    selection : CopySelection
        Visible pages of every copy, with their levels and blends; an *entry* is one page
        of one copy.
    cache : CachePlan
        Slots to fill (by key, :meth:`Residency.keys`), keys drawn from slots and keys
        drawn from the overview.
    keys : ndarray, dtype=int64, shape=(n,)
        The slot key of each entry.
    slotted : ndarray, dtype=bool, shape=(n,)
        Entries drawn from their slots; the others are drawn at the coarsest level, from
        the overview (over the budget, or their upload failed; see :meth:`retire`).
    blocks : PageBlocks or None
        The blocks the selection's block entries stand for (:mod:`.blocks`).
    """

    items: list
    residency: Residency
    model_views: np.ndarray
    selection: CopySelection
    cache: CachePlan
    keys: np.ndarray
    slotted: np.ndarray
    blocks: object = None

    @property
    def item(self):
        """The first copy: what the copies share."""
        return self.items[0]

    @property
    def drawn(self):
        """The pages of the entries drawn from slots, those of a block's each (int64)."""
        return self._pages_of_entries(self.slotted)

    @property
    def overflow(self):
        """The pages of the entries drawn from the overview, those of a block's each
        (int64)."""
        return self._pages_of_entries(~self.slotted)

    def _pages_of_entries(self, mask):
        """The pages the entries of `mask` (bool, (n,)) stand for (int64)."""
        selection = self.selection
        single = mask & (selection.block < 0)
        pages = selection.pages[single]
        if self.blocks is None or not (mask & ~single).any():
            return pages
        block_pages, _ = self.blocks.page_entries(selection.block[mask & ~single])
        return np.concatenate([pages, block_pages])

    def entry_pages(self):
        """How many pages each entry stands for: int64, (n,)."""
        return self.selection.pages_of(self.blocks)

    def records(self):
        """Records each copy draws: its entries, and one for a copy drawn whole; int64,
        (n_copies,)."""
        selection = self.selection
        return (np.bincount(selection.copy, minlength=len(self.items))
                + (selection.whole >= 0))

    def pages_visible(self):
        """Pages each copy draws: its entries' (a block's pages each), or all of a copy drawn
        whole; int64, (n_copies,)."""
        selection, n_pages = self.selection, self.item.dataset.n_pages
        return (np.bincount(selection.copy, weights=self.entry_pages(),
                            minlength=len(self.items)).astype(np.int64)
                + n_pages * (selection.whole >= 0))

    def nearest_entry(self, key):
        """The entry with slot key `key` nearest the camera: the one an upload is for."""
        entries = np.flatnonzero(self.keys == key)
        return int(entries[np.argmin(self.selection.near[entries])])

    def upload_arrays(self):
        """The uploads of the plan, one at a time: ``(key, slot, PageArrays)``, each of the
        page of the nearest entry with that key."""
        item = self.item
        colouring = item.colouring
        for key, slot, level in self.cache.uploads:
            page = int(self.selection.pages[self.nearest_entry(key)])
            yield key, slot, page_arrays(item.dataset, page, level, colouring)

    def uploads_by_copy(self):
        """How many of the uploads each copy asked for (the copy of the upload's nearest
        entry): int64, (n_copies,)."""
        copies = [int(self.selection.copy[self.nearest_entry(key)])
                  for key, _, _ in self.cache.uploads]
        return np.bincount(np.asarray(copies, np.int64), minlength=len(self.items))

    def retire(self, keys):
        """The slots of `keys` could not be filled (they are retired): draw their entries
        from the overview."""
        if len(keys):
            self.slotted &= self.residency.cache.page_slot[self.keys] >= 0

    def drawn_levels(self):
        """The level each entry is drawn at: its slot's, or the coarsest for one drawn
        from the overview; int64, (n,)."""
        cache, dataset = self.residency.cache, self.item.dataset
        levels = cache.page_level.take(self.keys)
        levels[~self.slotted] = dataset.n_levels - 1
        return levels

    def drawn_blends(self, levels):
        """The blend of each entry drawn at `levels` (:meth:`drawn_levels`): its own where
        that is its level, else 0 (the overview's spheres, and the copies of a flattened
        file's page whose slot holds the finer level another copy asked for)."""
        return np.where(levels == self.selection.fine, self.selection.blend, 0.0)

    def points_of(self, levels):
        """Points of each entry drawn at `levels` (a block's, of all its pages): int64,
        (n,)."""
        counts = self.item.dataset.counts
        return (counts.ravel().take(self.selection.pages * counts.shape[1] + levels)
                * self.entry_pages())


def plan_copies(items, residency, view, projection, output_height, frame_seconds=None,
                now=0.0, frame=None):
    """
    Plan the frame of a group of copies: cull, choose levels, assign slots (the cache's LRU
    state moves on).

    Parameters
    ----------
    items : list of DrawItem
        Copies of one data set with the same settings (:func:`copy_groups`).
    residency : Residency
        Theirs, kept by the caller between frames.
    view, projection : ndarray, shape=(4, 4)
        World to view, view to clip.
    output_height : int
        Height in pixels of the image the levels are chosen for.
    frame_seconds : float, optional
        Duration of the previous frame (FRAMERATE mode), None for the first.
    now : float
        Seconds on a monotonic clock (FRAMERATE mode).
    frame : int, optional
        The renderer's frame number, shared by the plans of one frame
        (:meth:`.page_cache.PageCache.plan`).

    Returns
    -------
    CopiesPlan
    """
    item = items[0]
    lod, dataset = item.lod, item.dataset
    model_views = np.asarray(view, np.float64) @ np.array(
        [np.asarray(copy.model_matrix, np.float64) for copy in items]).reshape(-1, 4, 4)
    if lod.mode == "FRAMERATE" and frame_seconds is not None:
        residency.framerate.update(frame_seconds, now, lod.target_fps, lod.framerate_floor)
    hidden = dataset.hidden_pages(item.chain_style)
    blocks = _blocks_for(item) if hidden is None else None
    selection = select_copies(dataset, lod, model_views, projection, output_height, item.cull,
                              residency.framerate.level, item.error_scale, wholes=True,
                              hidden=hidden, blocks=blocks)
    keys = Residency.keys(dataset, selection.pages, selection.fine)
    n_keys = len(residency.cache.page_slot)
    # each key once, as important as its nearest entry; an instanced file's key holds its
    # level, a flattened file's page takes the finest level a copy asks of it
    nearest = np.full(n_keys, np.inf)
    np.minimum.at(nearest, keys, selection.near)
    wanted = np.flatnonzero(nearest < np.inf)
    wanted = wanted[np.argsort(nearest[wanted], kind="stable")]
    if dataset.instanced:
        levels = wanted % dataset.n_levels
    else:
        finest = np.full(n_keys, dataset.n_levels, np.int64)
        np.minimum.at(finest, keys, selection.fine)
        levels = finest[wanted]
    cache = residency.cache.plan(wanted, levels, frame)
    drawn = np.zeros(n_keys, bool)
    drawn[cache.drawn] = True
    return CopiesPlan(items, residency, model_views, selection, cache, keys, drawn[keys],
                      blocks)


def _blocks_for(item):
    """The :class:`~.blocks.PageBlocks` `item`'s copies are planned by, or None: an instanced
    data set's, but for the overlay of page boxes (which shows pages) and DISTANCE mode
    (whose levels are each page's own)."""
    dataset = item.dataset
    if not dataset.instanced or item.overlay != "NONE" or item.lod.mode == "DISTANCE":
        return None
    return page_blocks(dataset, _placed_origins(dataset))


def nearest_depth(plan):
    """
    The nearest view depth (view units) that anything `plan` draws may reach: the nearest
    corner of its entries' page boxes (of every level), grown by the reach of its style
    around the largest sphere a box can hold (half its smallest side; the surface's spheres
    of influence, :attr:`.styles.Style.reach_in_radii`). inf when it draws nothing; 0 or
    less where a box reaches the camera plane.
    """
    dataset, selection = plan.item.dataset, plan.selection
    reach = STYLES[plan.item.style].reach_in_radii(plan.item)
    nearest = np.inf
    for level, above in enumerate(whole_levels(dataset)):
        copies = selection.whole == level
        if copies.any():  # the box around its spheres, grown by the reach of the largest
            model_views = plan.model_views[copies]
            low, high = above.low + copy_centre(dataset), above.high + copy_centre(dataset)
            near, _ = box_view_depth(low[None], high[None], model_views)
            largest = above.error / 2
            if level == 0:  # its pages' spheres, grown into level 1's as they blend
                largest = max([_largest_sphere(dataset)]
                              + [next_level.error / 2 for next_level in
                                 whole_levels(dataset)[1:2]])
            near = near[:, 0] - (reach - 1) * largest * np.abs(model_views[:, 2, :3]).sum(axis=1)
            nearest = min(nearest, float(near.min()))
    if not len(selection):
        return nearest
    # Only the entries whose atoms' box (its depth known: selection.near) lies near the
    # nearest one's can hold the nearest box (a crowd has 10^5 entries, a few of them
    # such): each side of an entry's box, grown, lies within `apart` Å of its atoms' box, so
    # their nearest depths differ by at most apart·|axis| (|axis|: the most a copy's view
    # depth changes per Å along the three axes together), and an entry whose atoms lie
    # 2·apart·|axis| behind the nearest atoms (clamped at 0, as their depths are) is behind
    # that entry's box.
    apart = _box_apart(dataset, plan.blocks) + max(reach - 1, 0.0) * _largest_sphere(dataset)
    axis = np.abs(plan.model_views[:, 2, :3]).sum(axis=1).max()
    index = np.flatnonzero(selection.near <= selection.near.min() + 2 * apart * axis)
    pages, copy, block = (a.take(index) for a in (selection.pages, selection.copy,
                                                  selection.block))
    # the boxes where the pages are placed (a copy's encloses it: never farther than it),
    # or the blocks', under each entry's copy
    blocked = block >= 0
    low = dataset.box_min[pages].astype(np.float64)
    high = dataset.box_max[pages].astype(np.float64)
    if blocked.any():
        low[blocked] = plan.blocks.low[block[blocked]]
        high[blocked] = plan.blocks.high[block[blocked]]
    rows = plan.model_views[copy, 2]  # the view depth is -(row . (p, 1))
    near = (-(np.einsum("ni,ni->n", (low + high) / 2, rows[:, :3]) + rows[:, 3])
            - np.einsum("ni,ni->n", (high - low) / 2, np.abs(rows[:, :3])))
    if reach != 1.0:  # each box grown by a margin on every side, nearer by it times |axis|
        margin = (reach - 1) * (dataset.box_max[pages] - dataset.box_min[pages]).min(axis=1) / 2
        near = near - margin * np.abs(rows[:, :3]).sum(axis=1)
    return min(nearest, float(near.min()))


_APART = weakref.WeakKeyDictionary()


def _box_apart(dataset, blocks):
    """The most (Å) a side of a page's box, or of a block's of `blocks` (None: none), lies
    from the same side of its atoms' box, over the data set (the pages' made once)."""
    if dataset not in _APART:
        _APART[dataset] = float(max(
            np.abs(dataset.box_min - dataset.level_box_min[:, 0]).max(initial=0.0),
            np.abs(dataset.box_max - dataset.level_box_max[:, 0]).max(initial=0.0)))
    if blocks is None:
        return _APART[dataset]
    return max(_APART[dataset], float(np.abs(blocks.low - blocks.atoms_low).max(initial=0.0)),
               float(np.abs(blocks.high - blocks.atoms_high).max(initial=0.0)))


def _largest_sphere(dataset):
    """The radius (Å) of the largest sphere a page's box can hold (half its smallest side)
    over every page of `dataset`."""
    return float((dataset.box_max - dataset.box_min).min(axis=1).max()) / 2


@dataclass(frozen=True)
class PageArrays:
    """
    What the GPU holds of one page at one level.

    Attributes
    ----------
    level : int
    points, parents : ndarray, dtype=uint32, shape=(k, 4) and (m, 4)
        Packed points of the level and of the next coarser one (:mod:`preprocess.pointcode`).
    colours, parent_colours : ndarray, dtype=uint32, shape=(k,) and (m,)
        RGBA8 of each (:meth:`~.dataset.Dataset.colours`).
    order : ndarray, dtype=uint32, shape=(ceil(3 k / 2),)
        The points sorted along each axis, two indices a word
        (:func:`~.occlusion.axis_orders`).
    """

    level: int
    points: np.ndarray
    parents: np.ndarray
    colours: np.ndarray
    parent_colours: np.ndarray
    order: np.ndarray

    @property
    def nbytes(self):
        """GPU bytes of the page's two levels (their colours of every class)."""
        return (BYTES_PER_POINT * (len(self.points) + len(self.parents))
                + COLOUR_BYTES * (len(self.colours) - len(self.points)
                                  + len(self.parent_colours) - len(self.parents))
                + ORDER_BYTES_PER_POINT * len(self.points))


def page_arrays(dataset, page, level, colouring):
    """The :class:`PageArrays` of `page` at `level` of `dataset`, coloured by `colouring`
    (a :class:`~.colouring.Colouring` or a scheme's name)."""
    parent_level = min(level + 1, dataset.n_levels - 1)
    points = dataset.points(page, level)
    return PageArrays(level, points, dataset.points(page, parent_level),
                      *page_colours(dataset, page, level, colouring),
                      axis_orders(unpack_points(points)[0]))


def whole_arrays(dataset, level, colouring):
    """
    Level `level` above the page of `dataset` (:func:`.wholes.whole_levels`) as one page: a
    :class:`PageArrays` of the coarsest level, each sphere coloured as the item's coarse
    rule colours its pages' coarsest spheres (at level 0, as the overview colours them);
    level 0's parents are level 1's spheres, the others' their own.
    """
    levels = whole_levels(dataset)
    whole = levels[level]
    _, page_colours = overview_arrays(dataset, colouring)

    def coloured(above):  # the colours of a level's spheres, from its pages'
        if above is levels[0]:
            return page_colours
        rule = (palette.mean_colours if getattr(colouring, "coarse", "MEAN") == "MEAN"
                else palette.majority_colours)
        return rule(page_colours, above.groups, len(above.spheres))

    # level 0 blends into level 1 (its parents); the coarser ones into nothing
    parent = levels[level + 1] if level == 0 and len(levels) > 1 else whole
    return PageArrays(dataset.n_levels - 1, whole.spheres, parent.spheres, coloured(whole),
                      coloured(parent), axis_orders(unpack_points(whole.spheres)[0]))


def page_origins(dataset):
    """
    The origin of each page: the centre of its stored box, as float32 (Å, in its
    prototype's coordinates for an instanced data set; shape (n_pages, 3)).

    The shaders place a page's points relative to it: a float32 point minus a float32 origin
    near it is exact (Sterbenz), and the origin's view-space position is worked out in
    float64 (:func:`origin_in_view`), so no float32 sum of large terms (a structure 10⁶ Å
    from the origin, seen from close by, cancels 10⁶ Å against 10⁶ Å) ever rounds away the
    ångströms that are drawn.
    """
    return stored_origins(dataset)[dataset.stored_page]


def stored_origins(dataset):
    """The origin of each stored page (:func:`page_origins`): float32, (n_stored, 3), Å."""
    centre = (dataset.stored_box_min.astype(np.float64)
              + dataset.stored_box_max.astype(np.float64)) / 2
    return centre.astype(np.float32)


def origin_in_view(model_view, origin):
    """Where `origin` (Å, (3,)) lies in view space under `model_view`, in float64."""
    model_view = np.asarray(model_view, np.float64)
    return model_view[:3, :3] @ np.asarray(origin, np.float64) + model_view[:3, 3]


#: RGBA32F texels of one record of :func:`frame_draws` (an entry drawn).
RECORD_TEXELS = 2
#: RGBA32F texels of one copy (:attr:`FrameDraws.copies`) and one instance
#: (:func:`instance_texels`).
COPY_TEXELS = INSTANCE_TEXELS = 3
#: RGBA32F texels of one stored page (:func:`stored_page_texels`).
STORED_TEXELS = 3
#: The slot of the runs drawn from the overview, and of those of copies drawn whole at level
#: 0 above the page (:mod:`.wholes`): level w is slot ``WHOLE - w`` (:attr:`FrameDraws.runs`).
OVERVIEW, WHOLE = -1, -2


def instance_texels(dataset, colouring):
    """
    What the vertex stage reads of each instance: the rotation of its transform (prototype
    to data set coordinates), column by column in xyz, and in the first texel's w the bits
    (uint32) of its class of copies in `colouring` (:meth:`~.dataset.Dataset.chain_classes`:
    which of its slot's colours it takes); float32, (n_instances + 1, 3, 4). A flattened file
    has one, the identity; the last is the identity of a copy drawn whole (class 0).
    """
    rotations = np.concatenate([dataset.instance_transform[:, :3, :3], np.eye(3)[None]])
    texels = np.zeros((len(rotations), INSTANCE_TEXELS, 4), np.float32)
    texels[:, :, :3] = np.swapaxes(rotations, 1, 2)
    classes, _ = dataset.chain_classes(colouring)
    texels[:-1, 0, 3] = classes[:len(rotations) - 1].astype(np.uint32).view(np.float32)
    return texels


def stored_page_texels(dataset):
    """
    What the GPU reads of each stored page: its origin (:func:`stored_origins`) and the box
    around every sphere of every level (Å, its prototype's coordinates): float32,
    (n_stored + n_wholes, 3, 4), texels origin, lowest and highest corner. Those after the
    file's are a copy drawn whole at each level above the page (:func:`.wholes.whole_levels`:
    origin 0, its points relative to :func:`.wholes.copy_centre`).
    """
    n_stored, wholes = len(dataset.stored_box_min), whole_levels(dataset)
    texels = np.zeros((n_stored + len(wholes), STORED_TEXELS, 4), np.float32)
    texels[:n_stored, 0, :3] = stored_origins(dataset)
    texels[:n_stored, 1, :3] = dataset.stored_box_min
    texels[:n_stored, 2, :3] = dataset.stored_box_max
    for level, whole in enumerate(wholes):
        texels[n_stored + level, 1, :3], texels[n_stored + level, 2, :3] = whole.low, whole.high
    return texels


@dataclass
class FrameDraws:
    """
    Every draw of points of a frame, in the order they are drawn, and what the vertex stage
    reads of each: the frame's plans draw together, in one sequence of depth bands nearest
    first (:func:`~.occlusion.depth_layers`) over the entries of all their copies, where
    their items cull by occlusion (those that do not are drawn first, untested). Each run
    of records is one instanced draw: every entry of a plan drawn from one slot (the copies
    of one stored page at one level) in one band, of pages or of blocks, or from the
    overview.

    Attributes
    ----------
    records : ndarray, dtype=float32, shape=(n, RECORD_TEXELS, 4)
        Per entry drawn, in drawing order: texel 0, the view-space position of its page's
        origin worked out in float64 (:func:`origin_in_view`) and its blend; texel 1, the
        bits (uint32) of the index of its first point in the texture it is drawn from (0
        for a slot, the page for the overview), of its copy (in :attr:`copies`), of its
        instance and of its stored page.
    copies : ndarray, dtype=float32, shape=(n_copies, COPY_TEXELS, 4)
        Per copy of the frame (the items of every plan, in order): its model-view's
        rotation and scale, column by column in xyz, in the first texel's w the view units
        per Å, in the second's the bits of its :attr:`DrawItem.tint` packed as RGBA8.
    runs : list of Run
    copy_base : list of int
        The index in :attr:`copies` of each plan's first copy.
    levels : int
        The most levels of the plans' data sets (points drawn are counted per copy and
        level: copy ``c``'s level ``l`` is counter ``c * levels + l``).
    occlusion_bands : int
        Depth bands of the items that cull by occlusion.
    selected : ndarray, dtype=int64, shape=(n_copies, levels)
        The points the runs hold of each copy at each level.
    """

    records: np.ndarray
    copies: np.ndarray
    runs: list
    copy_base: list
    levels: int
    occlusion_bands: int
    selected: np.ndarray


@dataclass(frozen=True)
class Run:
    """
    Records ``first:first + n`` of :attr:`FrameDraws.records`, drawn by one instanced draw.

    Attributes
    ----------
    plan : int
        The plan (an index into the frame's plans).
    slot : int
        Its slot, or :data:`OVERVIEW`.
    level : int
    band : int
        Its depth band, -1 for items that do not cull by occlusion.
    first, n : int
    block_pages : int
        0 where each record is a page's, else :data:`~.blocks.BLOCK_PAGES`: each is a
        block's, whose pages the vertex stage walks.
    sprite_scale : float
        The largest :func:`~.sprites.sprite_scales` of its records: whether its points may
        be drawn as sprites (:func:`~.sprites.sprite_limit`).
    """

    plan: int
    slot: int
    level: int
    band: int
    first: int
    n: int
    block_pages: int = 0
    sprite_scale: float = np.inf


def _packed_tints(items):
    """The items' tints as RGBA8 words (red lowest, as GLSL's unpackUnorm4x8 reads them),
    each word's bits as a float32."""
    tints = np.array([item.tint for item in items], np.float64).reshape(-1, 3)
    byte = np.rint(np.clip(tints, 0.0, 1.0) * 255).astype(np.uint32)
    return (byte[:, 0] | (byte[:, 1] << 8) | (byte[:, 2] << 16)).view(np.float32)


def frame_draws(plans, projection, width, height):
    """
    The frame's :class:`FrameDraws`: every entry of `plans` (:class:`CopiesPlan`) drawn
    from a slot or from the overview, and every copy drawn whole, ordered by band and run.

    Parameters
    ----------
    plans : list of CopiesPlan
    projection : ndarray, shape=(4, 4)
        View to clip, as the frame's depth target holds it.
    width, height : int
        Pixels of the targets.
    """
    projection = np.asarray(projection, np.float64)
    copy_base = np.concatenate([[0], np.cumsum([len(plan.items) for plan in plans])])
    levels = max((plan.item.dataset.n_levels for plan in plans), default=1)
    copies = np.zeros((int(copy_base[-1]), COPY_TEXELS, 4), np.float32)
    selected = np.zeros(len(copies) * levels, np.int64)
    parts, groups = [], 0
    for index, plan in enumerate(plans):
        base = int(copy_base[index])
        copies[base:base + len(plan.items), :, :3] = np.swapaxes(
            plan.model_views[:, :3, :3], 1, 2)
        copies[base:base + len(plan.items), 0, 3] = plan.selection.scale
        copies[base:base + len(plan.items), 1, 3] = _packed_tints(plan.items)
        part = _plan_records(plan, base, projection, width, height)
        selected += np.bincount(part["copy"] * levels + part["level"],
                                weights=part["points"], minlength=len(selected)).astype(np.int64)
        # the runs of the plan: its slots in use (and the overview, the wholes), of pages
        # and of blocks, numbered on
        lowest = WHOLE - len(whole_levels(plan.item.dataset)) + 1
        run_of = 2 * (part["slot"] - lowest) + part["blocked"]
        used = np.zeros(2 * (plan.residency.cache.n_slots - lowest), np.int64)
        used[run_of] = 1
        number = np.cumsum(used) - 1
        part["group"] = groups + number[run_of]
        groups += int(number[-1]) + 1
        part["band"] = np.full(len(part["copy"]), -1, np.int64)
        parts.append(part)
    entries = _joined(parts, ("centre", "blend", "first", "copy", "instance", "stored", "slot",
                              "level", "group", "band", "blocked", "sprite_scale"))
    n = len(entries["copy"]) if entries else 0
    records = np.zeros((n, RECORD_TEXELS, 4), np.float32)
    if not n:
        return FrameDraws(records, copies, [], copy_base[:-1].tolist(), levels, 0,
                          selected.reshape(len(copies), levels))
    occluding = [part for part in parts if "pixels" in part]
    if occluding:  # one sequence of bands over every copy of the items that cull
        near = np.concatenate([part["near"] for part in occluding])
        extent = np.concatenate([part["far"] for part in occluding]) - near
        layers = depth_layers(near, np.concatenate([part["pixels"] for part in occluding]),
                              width, height, tile_size(extent, near, projection, height))
        if len(occluding) == len(parts):
            entries["band"] = layers.astype(np.int64)
        else:
            mask = np.concatenate([np.full(len(part["copy"]), "pixels" in part)
                                   for part in parts])
            entries["band"][mask] = layers
    records[:, 0, :3] = entries["centre"]
    records[:, 0, 3] = entries["blend"]
    ids = records[:, 1].view(np.uint32)
    for column, name in enumerate(("first", "copy", "instance", "stored")):
        ids[:, column] = entries[name]
    # by band (the untested first), then by run
    key = (entries["band"] + 1) * groups + entries["group"]
    order = np.argsort(key.astype(np.uint16) if (MAX_BANDS + 1) * groups < 1 << 16 else key,
                       kind="stable")
    records, key = np.take(records, order, axis=0), key.take(order)
    bounds = np.flatnonzero(np.diff(key, prepend=-1, append=-1))
    first = order[bounds[:-1]]  # each run's first entry, in plan order
    starts = np.cumsum([0] + [len(part["copy"]) for part in parts])
    plan_of = np.searchsorted(starts, first, side="right") - 1
    sprite_scale = np.maximum.reduceat(entries["sprite_scale"].take(order), bounds[:-1])
    runs = [Run(int(plan), int(slot), int(level), int(layer), int(a), int(b - a),
                BLOCK_PAGES * int(blocked), float(scale))
            for plan, slot, level, layer, a, b, blocked, scale in zip(
                plan_of, entries["slot"][first], entries["level"][first],
                entries["band"][first], bounds[:-1], bounds[1:], entries["blocked"][first],
                sprite_scale)]
    bands = int(entries["band"].max()) + 1 if occluding else 0
    return FrameDraws(records, copies, runs, copy_base[:-1].tolist(), levels, bands,
                      selected.reshape(len(copies), levels))


def _plan_records(plan, base, projection, width, height):
    """What each record of `plan` holds, entries then copies drawn whole, as arrays: the
    view position (float64) of the origin of its page (or of its block's reference), the
    blend, the first point, the copy (from `base`), the instance (or the block with
    :data:`~.blocks.BLOCK_BIT` set) and the stored page; its slot, level, points drawn,
    nearest and farthest depth, and whether it is a block's."""
    selection, dataset = plan.selection, plan.item.dataset
    level = plan.drawn_levels()
    slot = plan.residency.cache.page_slot.take(plan.keys)
    slot[~plan.slotted] = OVERVIEW
    if plan.item.occlusion:
        centre, clip = _origins_in_view(plan, projection)
        pixels = _pixels_of_clip(clip, width, height)
    else:
        centre, pixels = _origins_in_view(plan), None
    blocked = selection.block >= 0
    instance = dataset.page_instance.take(selection.pages)
    instance[blocked] = BLOCK_BIT | selection.block[blocked]
    # the nearest a sphere's centre may lie: its box's, within `apart` Å of its atoms'
    # (nearest_depth)
    axis = np.abs(plan.model_views[:, 2, :3]).sum(axis=1).take(selection.copy)
    nearest = selection.near - _box_apart(dataset, plan.blocks) * axis
    part = dict(centre=centre, blend=plan.drawn_blends(level),
                first=np.where(plan.slotted | blocked, 0, selection.pages),
                copy=base + selection.copy, instance=instance,
                stored=dataset.stored_page.take(selection.pages), slot=slot, level=level,
                points=plan.points_of(level), near=selection.near, far=selection.far,
                blocked=blocked.astype(np.int64),
                sprite_scale=sprite_scales(nearest, selection.scale.take(selection.copy),
                                           projection))
    if pixels is not None:
        part["pixels"] = pixels
    whole = np.flatnonzero(selection.whole >= 0)
    if not len(whole):
        return part
    # a copy drawn whole: one record at its centre, by the identity instance and the stored
    # page after the file's of its level above the page (stored_page_texels)
    above = selection.whole[whole]
    model_views = plan.model_views[whole]
    n_stored, top = len(dataset.stored_box_min), dataset.n_levels - 1
    sizes = np.array([len(level.spheres) for level in whole_levels(dataset)])
    wholes = dict(
        centre=np.einsum("nij,j->ni", model_views[:, :3, :3], copy_centre(dataset))
        + model_views[:, :3, 3], blend=selection.whole_blend[whole],
        first=np.zeros(len(whole), int),
        copy=base + whole, instance=np.full(len(whole), dataset.n_instances),
        stored=n_stored + above, slot=WHOLE - above, level=np.full(len(whole), top),
        points=sizes[above], near=selection.copy_near[whole], far=selection.copy_far[whole],
        blocked=np.zeros(len(whole), np.int64),
        sprite_scale=sprite_scales(_wholes_nearest(dataset, model_views),
                                   selection.scale.take(whole), projection))
    if pixels is not None:
        wholes["pixels"] = _pixels(wholes["centre"], projection, width, height)
    return {name: np.concatenate([part[name], wholes[name]]) for name in part}


def _wholes_nearest(dataset, model_views):
    """The nearest view depth the centre of a copy's sphere drawn whole may reach, at any
    level above the page, for the copies of `model_views`: the nearest of the box around
    every such sphere (view units, (n,))."""
    levels = whole_levels(dataset)
    low = np.min([level.low for level in levels], axis=0) + copy_centre(dataset)
    high = np.max([level.high for level in levels], axis=0) + copy_centre(dataset)
    return box_view_depth(low[None], high[None], model_views)[0][:, 0]


def _joined(parts, names):
    """The arrays `names` of `parts` (dicts of arrays), each part's after the one before."""
    if len(parts) == 1:
        return {name: parts[0][name] for name in names}
    return {name: np.concatenate([part[name] for part in parts]) for name in names} \
        if parts else None


def _origins_in_view(plan, projection=None):
    """Where the origin of each entry's page (or its block's reference) lies in view space
    (float64, (n, 3)): the page's origin placed in the data set (by its instance) and turned
    by its copy's model-view, in float64; with `projection`, also its clip x, y and w
    ((n, 3))."""
    selection, dataset = plan.selection, plan.item.dataset
    every = _placed_origins(dataset)
    rows = plan.model_views[:, :3, :]  # (n_copies, 3, 4)
    if projection is not None:
        rows = np.concatenate([rows, projection[[0, 1, 3]] @ plan.model_views], axis=1)
    out = np.empty((len(selection), rows.shape[1]))
    blocked = selection.block >= 0
    pages, copy = selection.pages[~blocked], selection.copy[~blocked]
    seen = np.flatnonzero(np.bincount(copy, minlength=len(plan.items)))
    if len(seen) * dataset.n_pages <= 2 * len(pages):  # most pages of each copy seen
        row = np.zeros(len(plan.items), np.int64)
        row[seen] = np.arange(len(seen))
        # (n_pages, 4) @ (4, k n_seen): every page under every copy seen, at once
        turn = rows[seen].transpose(2, 0, 1).reshape(4, -1)
        placed = every @ turn[:3] + turn[3]
        out[~blocked] = np.take(placed.reshape(-1, rows.shape[1]),
                                pages * len(seen) + row[copy], axis=0)
    else:
        out[~blocked] = _turned(rows, copy, np.take(every, pages, axis=0))
    if blocked.any():
        out[blocked] = _turned(rows, selection.copy[blocked],
                               plan.blocks.reference[selection.block[blocked]])
    return out if projection is None else (out[:, :3], out[:, 3:])


def _turned(rows, copy, points):
    """`points` ((n, 3), Å) under the rows (n_copies, k, 4) of each one's `copy`: (n, k)."""
    turn = np.take(rows, copy, axis=0)
    return np.einsum("nij,nj->ni", turn[:, :, :3], points) + turn[:, :, 3]


_PLACED = weakref.WeakKeyDictionary()


def _placed_origins(dataset):
    """Each page's origin where its instance places it, in the data set's coordinates:
    float64, (n_pages, 3), Å (made once per data set)."""
    if dataset not in _PLACED:
        origin = page_origins(dataset).astype(np.float64)
        transform = dataset.page_transform(np.arange(dataset.n_pages))
        _PLACED[dataset] = np.einsum("nij,nj->ni", transform[:, :3, :3], origin) + \
            transform[:, :3, 3]
    return _PLACED[dataset]


def _pixels_of_clip(clip, width, height):
    """Where points of clip x, y and w ((n, 3)) lie on the screen, pixels; (n, 2)."""
    w = clip[:, 2]
    w = np.where(np.abs(w) > 1e-30, w, 1e-30)
    return (clip[:, :2] / w[:, None] + 1) * (np.array([width, height]) / 2)


def _pixels(view_points, projection, width, height):
    """Where view-space points lie on the screen, pixels (row 0 at the bottom); (n, 2)."""
    view_points = np.asarray(view_points, np.float64)
    x, y, z = view_points.T
    w = projection[3, 0] * x + projection[3, 1] * y + projection[3, 2] * z + projection[3, 3]
    w = np.where(np.abs(w) > 1e-30, w, 1e-30)
    pixels = np.empty((len(view_points), 2))
    for axis, size in ((0, width), (1, height)):
        row = projection[axis]
        pixels[:, axis] = ((row[0] * x + row[1] * y + row[2] * z + row[3]) / w + 1) * size / 2
    return pixels


def page_colours(dataset, page, level, colouring):
    """
    The colours of `page` at `level` and at the next coarser level (its parents), as
    :class:`PageArrays` holds them: what a new colouring uploads again. In an instanced data
    set, those of each class of copies of its stored page (:func:`class_pages`), class after
    class, each as many as the level's points (0, alpha 0, for a class without such a copy).
    """
    parent_level = min(level + 1, dataset.n_levels - 1)
    if not dataset.instanced:
        return (dataset.colours(page, level, colouring),
                dataset.colours(page, parent_level, colouring))
    pages = class_pages(dataset, colouring)[dataset.stored_page[page]]

    def every_class(at):
        count = int(dataset.counts[page, at])
        return np.concatenate([dataset.colours(int(other), at, colouring) if other >= 0
                               else np.zeros(count, np.uint32) for other in pages])

    return every_class(level), every_class(parent_level)


def class_pages(dataset, colouring):
    """A page of each stored page in each class of copies of an instanced `dataset`
    (:meth:`~.dataset.Dataset.chain_classes` in `colouring`), -1 where the class has none:
    int64, (n_stored, n_classes). Classes of the chain scheme are made once per data set."""
    classes, n_classes = dataset.chain_classes(colouring)
    tables = _CLASS_PAGES.setdefault(dataset, {})
    key = classes.tobytes()
    if key not in tables:
        table = np.full((len(dataset.stored_box_min), n_classes), -1, np.int64)
        pages = np.arange(dataset.n_pages)[::-1]  # (the first page of each wins)
        table[dataset.stored_page[pages], classes[dataset.page_instance[pages]]] = pages
        tables[key] = table
    return tables[key]


_CLASS_PAGES = weakref.WeakKeyDictionary()


def overview_arrays(dataset, colouring, pages=None):
    """
    The coarsest level of every page, page after page: packed points (uint32, (n_pages, 4),
    in each page's prototype coordinates) and their RGBA8 colours (uint32, (n_pages,)); with
    `pages`, only those pages' colours (uint32, (len(pages),)) and no points. The copies of a
    stored page that look alike are coloured once.
    """
    top = dataset.n_levels - 1
    every = pages is None
    pages = np.arange(dataset.n_pages) if every else np.asarray(pages, np.int64)
    keys = look_keys(dataset, pages, np.full(len(pages), top), colouring)
    unique, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    colours = np.array([dataset.colours(int(pages[i]), top, colouring)[0] for i in first],
                       np.uint32)[inverse.ravel()]
    if not every:
        return colours
    return dataset.top_spheres(), colours


@dataclass
class FrameStats:
    """
    What a frame did, summed over its items; :attr:`items` holds each item's own. The keys
    of :meth:`as_dict` are those of ``python -m molod_addon render --stats``.

    Attributes
    ----------
    points_total, pages_total : int
        Atoms and pages of the data sets.
    points_drawn : int
        Points drawn, at every level.
    points_drawn_per_level : dict of int to int
        Points drawn by level.
    points_selected : int
        Points of the visible pages at their levels (drawn + occluded).
    points_occluded : int
        Points of blocks skipped as hidden, or wholly off screen.
    occlusion_passes : int
        Depth bands drawn.
    draw_calls : int
        Draws of points by the impostor pass: each draws every copy of a stored page held
        at one level (or their blocks of one depth band), or every sphere of the overview.
    sprite_draw_calls : int
        Those of the impostor pass that drew point sprites (:mod:`.sprites`).
    pages_visible, pages_resident, pages_uploaded, pages_overflow : int
        Pages inside the view, in GPU slots, uploaded this frame, drawn coarsest for want
        of a slot.
    records : int
        What the CPU planned and the GPU reads, one record each: a page of a copy, a block
        of pages (:mod:`.blocks`) or a copy drawn whole.
    pages_recoloured : int
        Resident pages whose colours alone were uploaded again this frame (a new colour
        scheme, coarse rule, or chains shown, hidden or recoloured).
    gpu_bytes, slots : int
        GPU memory of the pages, and page slots. The frame's count the pages that items of
        one file share (duplicated objects) once; pages_resident too.
    surface_entries, surface_capacity, surface_overflow : int
        The Gaussian surface's list entries pushed this frame, the entries the storage
        holds, and those left out for want of room (frame totals; 0 in items).
    surface_max_list : int
        Longest list of one pixel.
    surface_points : int
        Points drawn as spheres of influence to build the lists.
    frame_ms : float
        Wall time of the frame, GPU included.
    plan_ms : float
        molod's own CPU time from the camera to the frame's last draw submitted: the CPU
        time of the thread that draws, less its time inside the ``gpu`` calls that draw,
        upload, clear and read back (``render/gpu_clock.py``; with a GPU those return at
        once, with Mesa's llvmpipe they do the GPU's work on the CPU). The frame rate's
        ceiling on any GPU is 1000 / plan_ms.
    gpu_waits : int
        Readbacks before the frame's last draw, each of which waits for the GPU to finish
        what was submitted before it (the read of the finished frame that ends it is not
        one).
    errors : list of str
        One line for each data set that could not be drawn (each names its file).
    items : list of FrameStats
    """

    points_total: int = 0
    points_drawn: int = 0
    points_drawn_per_level: dict = field(default_factory=dict)
    points_selected: int = 0
    points_occluded: int = 0
    occlusion_passes: int = 0
    draw_calls: int = 0
    sprite_draw_calls: int = 0
    pages_total: int = 0
    pages_visible: int = 0
    pages_resident: int = 0
    pages_uploaded: int = 0
    pages_overflow: int = 0
    records: int = 0
    pages_recoloured: int = 0
    gpu_bytes: int = 0
    slots: int = 0
    surface_entries: int = 0
    surface_capacity: int = 0
    surface_overflow: int = 0
    surface_max_list: int = 0
    surface_points: int = 0
    frame_ms: float = 0.0
    plan_ms: float = 0.0
    gpu_waits: int = 0
    errors: list = field(default_factory=list)
    items: list = field(default_factory=list)

    def count_level(self, level, points):
        """Add `points` drawn at `level`."""
        if points:
            self.points_drawn_per_level[level] = (
                self.points_drawn_per_level.get(level, 0) + int(points))
            self.points_drawn += int(points)

    def add(self, item):
        """Add an item's statistics to the frame's (all but frame_ms) and keep them."""
        self.add_all([item])

    def add_all(self, items):
        """Add the statistics of `items` to the frame's (all but frame_ms) and keep them."""
        for name in _COUNTS:
            setattr(self, name, getattr(self, name) + sum(getattr(item, name)
                                                          for item in items))
        for item in items:
            for level, points in item.points_drawn_per_level.items():
                self.points_drawn_per_level[level] = (
                    self.points_drawn_per_level.get(level, 0) + points)
            self.errors.extend(item.errors)
        self.items.extend(items)

    def as_dict(self):
        """The documented JSON form: levels as strings, in increasing order; items without
        their own items."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["points_drawn_per_level"] = {
            str(level): points for level, points in sorted(self.points_drawn_per_level.items())}
        values["errors"] = list(self.errors)
        values["items"] = [{key: value for key, value in item.as_dict().items()
                            if key != "items"} for item in self.items]
        return values


#: What a frame has as a whole rather than per item: its time, its CPU time and waits, its
#: draw calls and occlusion passes (a group of copies is drawn together), and its surface
#: lists.
FRAME_KEYS = ("frame_ms", "plan_ms", "gpu_waits", "draw_calls", "sprite_draw_calls",
              "occlusion_passes") + tuple(
    f.name for f in fields(FrameStats) if f.name.startswith("surface_"))
#: What the items' statistics add up to in the frame's.
_COUNTS = tuple(f.name for f in fields(FrameStats) if f.type is int and f.name not in FRAME_KEYS)

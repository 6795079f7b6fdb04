"""
Pages on the GPU: the textures of each resident page, the overview (one sphere per page,
always resident), and the store that keeps them between frames for every data set and set
of slot parameters. Textures are made from the arrays of :mod:`..core.frame`; nothing here
reads a ``.lod``.

Points live in RGBA32F textures and colours in R32F textures, their bits written verbatim
(shaders read them with ``floatBitsToUint``): Blender cannot fill integer textures from
Python.
"""

from dataclasses import dataclass

import numpy as np

from .gpu_clock import CLOCK
from ..core.frame import (BYTES_PER_POINT, Residency, draw_records, overview_arrays,
                          page_colours, page_origins)

__all__ = ["GpuPage", "Overview", "ResidentPages", "SlotDraws", "PageStore", "word_texture",
           "TEXTURE_WIDTH"]

#: Texels per row of the point and colour textures.
TEXTURE_WIDTH = 4096


class GpuPage:
    """
    One page at one level: the textures of its points and colours and those of the next
    coarser level (the parents, addressed with the same width), and its blocks' boxes (Å).

    Parameters
    ----------
    arrays : PageArrays

    Raises
    ------
    RuntimeError
        Blender could not allocate a texture (GPU memory is out).
    """

    def __init__(self, arrays):
        self.level = arrays.level
        self.count = len(arrays.points)
        self.width = max(1, min(self.count, TEXTURE_WIDTH))
        self.points = _point_texture(arrays.points, self.width)
        self.parents = _point_texture(arrays.parents, self.width)
        self.recolour(arrays.colours, arrays.parent_colours)
        self.blocks, self.blended_blocks = arrays.blocks, arrays.blended_blocks
        self.origin = arrays.origin  # the points are drawn relative to it
        self.nbytes = arrays.nbytes

    def recolour(self, colours, parent_colours):
        """Replace the colour textures (the points stay)."""
        self.colours = word_texture(colours, self.width)
        self.parent_colours = word_texture(parent_colours, self.width)


class Overview:
    """The coarsest level of every page, indexed by page: what pages without a slot are
    drawn with."""

    def __init__(self, dataset, colouring):
        points, self._words = overview_arrays(dataset, colouring)
        self.width = max(1, min(len(points), TEXTURE_WIDTH))
        self.points = _point_texture(points, self.width)
        self.colours = word_texture(self._words, self.width)
        self.origins = page_origins(dataset)  # each page's sphere is drawn relative to its own
        self.nbytes = BYTES_PER_POINT * len(points)

        self._stale = np.zeros(len(points), bool)  # spheres of an earlier colouring

    def mark_stale(self, pages=None):
        """The spheres of `pages` (all: None) are of an earlier colouring."""
        self._stale[slice(None) if pages is None else pages] = True

    def refresh(self, dataset, colouring, pages):
        """Colour the stale spheres among `pages` (those about to be drawn) by `colouring`."""
        pages = np.asarray(pages, np.int64)
        pages = pages[self._stale[pages]]
        if len(pages):
            self._words = self._words.copy()
            self._words[pages] = overview_arrays(dataset, colouring, pages)
            self._stale[pages] = False
            self.colours = word_texture(self._words, self.width)


class ResidentPages:
    """What the GPU holds of one data set for one set of slot parameters: its
    :class:`~..core.frame.Residency`, overview and filled slots."""

    def __init__(self, item):
        self.residency = Residency(item)
        self.colouring = item.colouring
        self.overview = Overview(item.dataset, self.colouring)
        self.slots = {}
        self.frame = 0  # the store's last frame that used these pages
        self.recoloured = 0  # resident pages whose colours the last upload replaced
        self._stale = set()  # slots whose colours are of an earlier colouring

    def recolour(self, item):
        """
        Take `item`'s colouring. The resident pages (and the overview's spheres) it changes
        keep their points and get its colours when they are next drawn (:meth:`upload`):
        a new scheme or coarse rule changes every page, showing, hiding or recolouring
        chains only the pages that hold them.
        """
        colouring, dataset = item.colouring, item.dataset
        if colouring == self.colouring:
            return
        changed = dataset.changed_chains(self.colouring, colouring)
        self.colouring = colouring
        slot_page = self.residency.cache.slot_page
        # an instanced data set's slots hold stored pages shared by copies: all are stale
        self._stale.update(slot for slot in self.slots if slot_page[slot] >= 0 and (
            dataset.instanced or dataset.page_has_chains(int(slot_page[slot]), changed)))
        self.overview.mark_stale(None if changed is None else [
            page for page in range(dataset.n_pages) if dataset.page_has_chains(page, changed)])

    @property
    def nbytes(self):
        return self.overview.nbytes + sum(page.nbytes for page in self.slots.values())

    def upload(self, plan):
        """
        Fill the slots `plan` asks for. A slot whose textures Blender cannot allocate is
        retired and its page drawn as overflow (:meth:`~..core.frame.ItemPlan.retire`).

        Returns
        -------
        uploaded : int
            Pages uploaded.
        error : str or None
            What the user should know when slots were retired.
        """
        cache = self.residency.cache
        retired = []
        for key, slot, arrays in plan.upload_arrays():
            self._stale.discard(slot)  # filled in the current colouring
            try:
                self.slots[slot] = GpuPage(arrays)
            except RuntimeError:  # Blender could not allocate the textures: GPU memory is out
                cache.retire(slot)
                self.slots.pop(slot, None)
                retired.append(key)
        plan.retire(retired)
        self.recoloured = self._refresh(plan)
        if not retired:
            return len(plan.cache.uploads), None
        return len(plan.cache.uploads) - len(retired), (
            f"{plan.item.dataset.path}: the GPU ran out of memory below the budget of "
            f"{plan.item.gpu_budget_mb:g} MB; {cache.usable} page slots remain and the other "
            "pages are drawn coarsely (lower the GPU budget)")

    def _refresh(self, plan):
        """Give the pages `plan` draws that are stale (:meth:`recolour`) the current colours,
        uploading their colour textures alone; returns how many slots it recoloured."""
        dataset, slot_of = plan.item.dataset, self.residency.cache.page_slot
        recoloured = 0
        # a key's pages all look alike: the first drawn gives its colours
        drawn = zip(plan.drawn.tolist(), plan.drawn_keys.tolist()) if self._stale else ()
        for page, key in drawn:
            slot = int(slot_of[key])
            if slot in self._stale:
                gpu_page = self.slots[slot]
                gpu_page.recolour(*page_colours(dataset, page, gpu_page.level, self.colouring))
                self._stale.discard(slot)
                recoloured += 1
        self.overview.refresh(dataset, self.colouring, plan.overflow)
        return recoloured

    def drawn_pages(self, plan):
        """The pages `plan` draws from slots, grouped by slot (:class:`SlotDraws`)."""
        slot_of = self.residency.cache.page_slot
        keys = plan.drawn_keys
        # groups in the order of their first page (nearest first), pages in plan order
        unique, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        by_first = np.argsort(first, kind="stable")
        rank = np.empty(len(unique), np.int64)
        rank[by_first] = np.arange(len(unique))
        group = rank[inverse.ravel()]
        order = np.argsort(group, kind="stable")
        counts = np.bincount(group, minlength=len(unique))
        return SlotDraws(
            pages=[self.slots[slot_of[key]] for key in unique[by_first].tolist()],
            starts=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            blends=np.asarray(plan.blends(), np.float32).reshape(-1)[order],
            model_views=plan.page_model_views(plan.drawn[order]))


@dataclass
class SlotDraws:
    """
    The pages one item draws from slots, grouped by slot: every page of a group (the copies
    of a stored page at one level that look alike) is drawn from the group's
    :class:`GpuPage` by one instanced draw.

    Attributes
    ----------
    pages : list of GpuPage
        Each group's.
    starts : ndarray, dtype=int64, shape=(g + 1,)
        Group k holds pages ``starts[k]:starts[k + 1]`` of the arrays below.
    blends : ndarray, dtype=float32, shape=(n,)
        Each page's blend towards its parents.
    model_views : ndarray, shape=(n, 4, 4)
        Each page's prototype coordinates (Å) to view, float64.
    """

    pages: list
    starts: np.ndarray
    blends: np.ndarray
    model_views: np.ndarray

    def __len__(self):
        return len(self.blends)

    @property
    def group(self):
        """The group of each page: int64, (n,)."""
        return np.repeat(np.arange(len(self.pages)), np.diff(self.starts))

    def records(self):
        """The pages' :func:`~..core.frame.draw_records`, in order."""
        origins = np.array([page.origin for page in self.pages], np.float32).reshape(-1, 3)
        return draw_records(self.model_views, origins[self.group], self.blends)


class PageStore:
    """The :class:`ResidentPages` of every data set and slot parameters drawn lately."""

    def __init__(self):
        self._entries = {}
        self.frame = 0

    def next_frame(self):
        self.frame += 1

    def pages_for(self, item):
        """The resident pages of `item`, shared by every item with the same
        :attr:`~..core.frame.DrawItem.residency_key`. An item whose colouring changed takes
        over its pages of the last frame and recolours them as they are drawn
        (:meth:`ResidentPages.recolour`) instead of uploading them again."""
        key = item.residency_key
        entry = self._entries.get(key)
        if entry is None:
            # the file's pages that no item drew with this frame: a new colouring takes over
            # those of the same slots, a new basic level or budget rebuilds the slots
            idle = [k for k in self._entries if k[0].path == item.dataset.path
                    and self._entries[k].frame != self.frame]
            same_slots = [k for k in idle if k[:-1] == item.slot_key]
            if same_slots:
                entry = self._entries.pop(same_slots[0])
                idle.remove(same_slots[0])
            for other in idle:
                del self._entries[other]
            if entry is None:
                entry = ResidentPages(item)
            self._entries[key] = entry
        entry.recolour(item)
        entry.frame = self.frame
        return entry

    def resident(self, item):
        """The resident pages of `item` when it has some, else None (nothing is made)."""
        return self._entries.get(item.residency_key)

    def forget(self, dataset):
        """Drop the pages of every data set opened from `dataset`'s file."""
        for key in [k for k in self._entries if k[0].path == dataset.path]:
            del self._entries[key]


def _point_texture(points, width):
    """An RGBA32F texture `width` texels wide holding packed points bit for bit."""
    data = np.ascontiguousarray(points, dtype=np.uint32).view(np.float32)
    return float_texture(data.reshape(-1, 4), width, "RGBA32F")


def word_texture(words, width):
    """An R32F texture `width` texels wide holding uint32 words bit for bit."""
    data = np.ascontiguousarray(words, dtype=np.uint32).view(np.float32)
    return float_texture(data.reshape(-1, 1), width, "R32F")


def float_texture(texels, width, format):
    """A `format` texture `width` texels wide of `texels` ((n, channels) float32), the last
    row padded with zeros."""
    import gpu

    rows = max(1, -(-len(texels) // width))
    padded = np.zeros((rows * width, texels.shape[1]), np.float32)
    padded[: len(texels)] = texels
    buffer = gpu.types.Buffer("FLOAT", padded.size, padded.ravel())
    with CLOCK.call():
        return gpu.types.GPUTexture((width, rows), format=format, data=buffer)

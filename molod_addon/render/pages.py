"""
Pages on the GPU: the textures of each resident page, the overview (one sphere per page,
always resident), the tables the vertex stage places pages by (each instance's rotation,
each stored page's origin and box), and the store that keeps them between frames for every
data set and set of slot parameters. Textures are made from the arrays of
:mod:`..core.frame`; nothing here reads a ``.lod``.

Points live in RGBA32F textures and colours in R32F textures, their bits written verbatim
(shaders read them with ``floatBitsToUint``): Blender cannot fill integer textures from
Python.
"""

import numpy as np

from ..core.blocks import block_texels
from ..core.frame import (BYTES_PER_POINT, Residency, instance_texels, overview_arrays,
                          page_colours, stored_page_texels, whole_arrays)
from ..core.sprites import largest_radius
from ..core.wholes import whole_levels
from .gpu_clock import CLOCK

__all__ = ["GpuPage", "Overview", "ResidentPages", "PageStore", "word_texture",
           "float_texture", "table_texture", "TEXTURE_WIDTH", "TABLE_WIDTH"]

#: Texels per row of the point and colour textures.
TEXTURE_WIDTH = 4096
#: Texels per row of the textures of tables (records, copies, instances, stored pages, page
#: flags, counters): entry i of k texels each starts at texel i * k, (index % TABLE_WIDTH,
#: index // TABLE_WIDTH).
TABLE_WIDTH = 4096


class GpuPage:
    """
    One page at one level: the textures of its points and colours and those of the next
    coarser level (the parents, addressed with the same width), and of its points sorted
    along each axis (:func:`~..core.occlusion.axis_orders`).

    Parameters
    ----------
    arrays : PageArrays

    Attributes
    ----------
    largest_radius : float
        Å, of its points and their parents: whether they may be drawn as sprites
        (:mod:`~..core.sprites`).

    Raises
    ------
    RuntimeError
        Blender could not allocate a texture (GPU memory is out).
    """

    def __init__(self, arrays):
        self.level = arrays.level
        self.count = len(arrays.points)
        self.parent_count = len(arrays.parents)
        self.width = max(1, min(self.count, TEXTURE_WIDTH))
        self.points = _point_texture(arrays.points, self.width)
        self.parents = _point_texture(arrays.parents, self.width)
        self.recolour(arrays.colours, arrays.parent_colours)
        self.order = word_texture(arrays.order, self.width)
        self.nbytes = arrays.nbytes
        # (a blending point's radius lies between its own and its parent's)
        self.largest_radius = max(largest_radius(arrays.points),
                                  largest_radius(arrays.parents))

    def recolour(self, colours, parent_colours):
        """Replace the colour textures (the points stay)."""
        self.colours = word_texture(colours, self.width)
        self.parent_colours = word_texture(parent_colours, self.width)


class Overview:
    """The coarsest level of every page, indexed by page: what pages without a slot are
    drawn with (`largest_radius`: Å, of its spheres, as :class:`GpuPage`'s)."""

    def __init__(self, dataset, colouring):
        points, self._words = overview_arrays(dataset, colouring)
        self.width = max(1, min(len(points), TEXTURE_WIDTH))
        self.points = _point_texture(points, self.width)
        self.colours = word_texture(self._words, self.width)
        self.nbytes = BYTES_PER_POINT * len(points)
        self.largest_radius = largest_radius(points)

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
    :class:`~..core.frame.Residency`, overview and filled slots, the two pages of a copy
    drawn whole (:mod:`..core.wholes`: its pages' coarsest spheres, its one sphere), and the
    tables of its instances' rotations and its stored pages' origins and boxes
    (:func:`~..core.frame.instance_texels`, :func:`~..core.frame.stored_page_texels`)."""

    def __init__(self, item):
        self.residency = Residency(item)
        self.colouring = item.colouring
        self.overview = Overview(item.dataset, self.colouring)
        self.instances = table_texture(instance_texels(item.dataset, self.colouring))
        self.stored = table_texture(stored_page_texels(item.dataset))
        self._dataset = item.dataset
        self._wholes = None  # GpuPages of the levels above the page, made when first drawn
        self._block_tables = {}  # the table of each PageBlocks drawn (by id), when first drawn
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
        self._wholes = None
        # (the class of each copy, which of its slot's colours it takes, is the colouring's)
        self.instances = table_texture(instance_texels(dataset, colouring))
        slot_page = self.residency.cache.slot_page
        # an instanced data set's slots hold stored pages shared by copies: all are stale
        self._stale.update(slot for slot in self.slots if slot_page[slot] >= 0 and (
            dataset.instanced or dataset.page_has_chains(int(slot_page[slot]), changed)))
        self.overview.mark_stale(None if changed is None else [
            page for page in range(dataset.n_pages) if dataset.page_has_chains(page, changed)])

    @property
    def wholes(self):
        """The pages of a copy drawn whole at each level above the page, in the current
        colouring (:class:`GpuPage` each, :func:`~..core.wholes.whole_levels`)."""
        if self._wholes is None:
            self._wholes = [GpuPage(whole_arrays(self._dataset, level, self.colouring))
                            for level in range(len(whole_levels(self._dataset)))]
        return self._wholes

    def block_table(self, blocks):
        """The table of `blocks` (:func:`~..core.blocks.block_texels`), made when first
        drawn; the stored pages' table (which is then not read) where `blocks` is None."""
        if blocks is None:
            return self.stored
        if id(blocks) not in self._block_tables:
            # (the blocks are kept with their table: an id stays theirs while they live)
            self._block_tables[id(blocks)] = (blocks, table_texture(
                block_texels(blocks, self._dataset.page_instance)))
        return self._block_tables[id(blocks)][1]

    @property
    def nbytes(self):
        """GPU bytes of the overview, the wholes and the slots (the small tables left
        out)."""
        wholes = sum(page.nbytes for page in self._wholes) if self._wholes else 0
        return (self.overview.nbytes + wholes
                + sum(page.nbytes for page in self.slots.values()))

    def upload(self, plan):
        """
        Fill the slots `plan` asks for. A slot whose textures Blender cannot allocate is
        retired and its page drawn as overflow (:meth:`~..core.frame.CopiesPlan.retire`).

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
        """Give the slots `plan` draws that are stale (:meth:`recolour`) the current colours,
        uploading their colour textures alone; returns how many slots it recoloured."""
        dataset, slot_of = plan.item.dataset, self.residency.cache.page_slot
        recoloured = 0
        if self._stale:
            # a key's pages share their points, and its colours are every class's
            # (page_colours): its nearest entry gives them
            for key in np.unique(plan.keys[plan.slotted]).tolist():
                slot = int(slot_of[key])
                if slot in self._stale:
                    gpu_page = self.slots[slot]
                    page = int(plan.selection.pages[plan.nearest_entry(key)])
                    gpu_page.recolour(*page_colours(dataset, page, gpu_page.level,
                                                    self.colouring))
                    self._stale.discard(slot)
                    recoloured += 1
        self.overview.refresh(dataset, self.colouring, np.unique(plan.overflow))
        return recoloured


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


def table_texture(table):
    """An RGBA32F texture of a table ((n, k, 4) float32: n entries of k texels each),
    :data:`TABLE_WIDTH` texels wide."""
    return float_texture(np.asarray(table, np.float32).reshape(-1, 4), TABLE_WIDTH, "RGBA32F")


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

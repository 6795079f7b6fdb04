"""
Pages on the GPU: the textures of each resident page, the overview (one sphere per page,
always resident), and the store that keeps them between frames for every data set and set
of slot parameters. Textures are made from the arrays of :mod:`..core.frame`; nothing here
reads a ``.lod``.

Points live in RGBA32F textures and colours in R32F textures, their bits written verbatim
(shaders read them with ``floatBitsToUint``): Blender cannot fill integer textures from
Python.
"""

import numpy as np

from ..core.frame import BYTES_PER_POINT, Residency, overview_arrays

__all__ = ["GpuPage", "Overview", "ResidentPages", "PageStore", "word_texture",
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
        self.colours = word_texture(arrays.colours, self.width)
        self.parent_colours = word_texture(arrays.parent_colours, self.width)
        self.blocks, self.blended_blocks = arrays.blocks, arrays.blended_blocks
        self.nbytes = arrays.nbytes


class Overview:
    """The coarsest level of every page, indexed by page: what pages without a slot are
    drawn with."""

    def __init__(self, dataset, colour_scheme):
        points, colours = overview_arrays(dataset, colour_scheme)
        self.width = max(1, min(len(points), TEXTURE_WIDTH))
        self.points = _point_texture(points, self.width)
        self.colours = word_texture(colours, self.width)
        self.nbytes = BYTES_PER_POINT * len(points)


class ResidentPages:
    """What the GPU holds of one data set for one set of slot parameters: its
    :class:`~..core.frame.Residency`, overview and filled slots."""

    def __init__(self, item):
        self.residency = Residency(item)
        self.overview = Overview(item.dataset, item.colour_scheme)
        self.slots = {}
        self.frame = 0  # the store's last frame that used these pages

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
        for page, slot, arrays in plan.upload_arrays():
            try:
                self.slots[slot] = GpuPage(arrays)
            except RuntimeError:  # Blender could not allocate the textures: GPU memory is out
                cache.retire(slot)
                self.slots.pop(slot, None)
                retired.append(page)
        plan.retire(retired)
        if not retired:
            return len(plan.cache.uploads), None
        return len(plan.cache.uploads) - len(retired), (
            f"{plan.item.dataset.path}: the GPU ran out of memory below the budget of "
            f"{plan.item.gpu_budget_mb:g} MB; {cache.usable} page slots remain and the other "
            "pages are drawn coarsely (lower the GPU budget)")

    def drawn_pages(self, plan):
        """(blend, GpuPage) of each page `plan` draws from a slot, in its order."""
        slot_of = self.residency.cache.page_slot
        return [(blend, self.slots[slot_of[page]])
                for blend, page in zip(plan.blends(), plan.drawn.tolist())]


class PageStore:
    """The :class:`ResidentPages` of every data set and slot parameters drawn lately."""

    def __init__(self):
        self._entries = {}
        self.frame = 0

    def next_frame(self):
        self.frame += 1

    def pages_for(self, item):
        """The resident pages of `item`, shared by every item with the same
        :attr:`~..core.frame.DrawItem.residency_key`."""
        key = item.residency_key
        if key not in self._entries:
            # a new basic level, scheme or budget rebuilds the slots; the file's other pages
            # go unless another item drew with them this frame
            for other in [k for k in self._entries if k[0].path == item.dataset.path]:
                if self._entries[other].frame != self.frame:
                    del self._entries[other]
            self._entries[key] = ResidentPages(item)
        self._entries[key].frame = self.frame
        return self._entries[key]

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
    return gpu.types.GPUTexture((width, rows), format=format, data=buffer)

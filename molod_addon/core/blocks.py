"""
Blocks of pages: the pages of an instanced data set that share a stored page (one slot key
at each level, :meth:`~.frame.Residency.keys`), gathered into blocks of
at most :data:`BLOCK_PAGES` by halving their box again and again, so that each block is a
compact patch of the data set.

A copy of the data set that lies wholly inside the view frustum is planned block by block
instead of page by page (:func:`~.selection.select_copies`): one entry, one choice of level
and one record per block, and the vertex stage walks the block's pages itself
(``shaders/impostor.vert.glsl``). Its pages take the level of the block's nearest point:
never coarser than each would take on its own (Auto's levels grow with the distance, and the
pages of a block have one stored page's errors), at most a little finer; a block whose depth
extent is more than :data:`BLOCK_DEPTH_RATIO` of its nearest depth (a close view) is planned
page by page, so that cost stays within that.

Pure numpy: no ``bpy``, no ``gpu``.
"""

import weakref
from dataclasses import dataclass

import numpy as np

__all__ = ["PageBlocks", "page_blocks", "block_texels", "BLOCK_PAGES", "BLOCK_DEPTH_RATIO",
           "BLOCK_TEXELS", "BLOCK_BIT", "NO_INSTANCE"]

#: Pages of a block (the last block of a stored page and class may hold fewer).
BLOCK_PAGES = 16
#: A block is planned as one where its depth extent is at most this share of its nearest
#: depth: its farthest page then takes a level chosen for at most this much nearer.
BLOCK_DEPTH_RATIO = 0.4
#: RGBA32F texels of a block in :func:`block_texels`: its box, then two per page.
BLOCK_TEXELS = 2 + 2 * BLOCK_PAGES
#: Set in a record's instance field (:func:`~.frame.frame_draws`) where it is a block's.
BLOCK_BIT = 1 << 31
#: The instance field of a block's unused page places.
NO_INSTANCE = 0xFFFFFFFF


@dataclass(frozen=True)
class PageBlocks:
    """
    Attributes
    ----------
    pages : ndarray, dtype=int64, shape=(n_blocks, size)
        The pages of each block, -1 past its last.
    count : ndarray, dtype=int64, shape=(n_blocks,)
        Pages of each block.
    key_page : ndarray, dtype=int64, shape=(n_blocks,)
        Its first page: every page of a block has its slot key, points and errors.
    reference : ndarray, dtype=float64, shape=(n_blocks, 3)
        The centre of the block's box, Å, in the data set's coordinates: where its pages are
        placed relative to.
    low, high : ndarray, dtype=float64, shape=(n_blocks, 3)
        The box around every level of its pages, Å.
    atoms_low, atoms_high : ndarray, dtype=float64, shape=(n_blocks, 3)
        The box around its pages' atoms (level 0), Å: what its depth is measured by.
    offset : ndarray, dtype=float64, shape=(n_blocks, size, 3)
        Each page's origin (:func:`~.frame.page_origins`, placed by its instance) less the
        block's reference, Å; 0 past its last page.
    """

    pages: np.ndarray
    count: np.ndarray
    key_page: np.ndarray
    reference: np.ndarray
    low: np.ndarray
    high: np.ndarray
    atoms_low: np.ndarray
    atoms_high: np.ndarray
    offset: np.ndarray

    def __len__(self):
        return len(self.count)

    def page_entries(self, blocks):
        """The pages of `blocks` (int64, (k,)), block after block: int64, (sum of counts,);
        and the place in `blocks` each came from."""
        pages = self.pages[blocks]
        used = pages >= 0
        return pages[used], np.repeat(np.arange(len(blocks)), used.sum(axis=1))


def page_blocks(dataset, placed_origins, size=BLOCK_PAGES):
    """
    The :class:`PageBlocks` of an instanced `dataset`, its pages' placed origins given
    (float64, (n_pages, 3), Å), of at most `size` pages (the renderer's are
    :data:`BLOCK_PAGES`, the shaders' layout; others are for ``bench/bench_scale.py``); made
    once per data set and size.
    """
    per_dataset = _BLOCKS.setdefault(dataset, {})
    if size not in per_dataset:
        per_dataset[size] = _blocks(dataset, placed_origins, size)
    return per_dataset[size]


def _blocks(dataset, placed, size):
    # the pages of each stored page, then cut (a loop over blocks, made once per data set:
    # a few per thousand pages)
    by_stored = np.argsort(dataset.stored_page, kind="stable")
    starts = np.flatnonzero(np.diff(dataset.stored_page[by_stored], prepend=-1))[1:]
    chunks = [chunk for pages in np.split(by_stored, starts)
              for chunk in _split(pages, placed, size)]
    n_blocks = len(chunks)
    count = np.array([len(chunk) for chunk in chunks], np.int64)
    order = np.concatenate(chunks)
    block = np.repeat(np.arange(n_blocks), count)
    place = np.arange(len(order)) - np.repeat(np.cumsum(count) - count, count)
    pages = np.full((n_blocks, size), -1, np.int64)
    pages[block, place] = order

    def union(low, high):
        lows = np.full((n_blocks, 3), np.inf)
        highs = np.full((n_blocks, 3), -np.inf)
        np.minimum.at(lows, block, np.asarray(low, np.float64)[order])
        np.maximum.at(highs, block, np.asarray(high, np.float64)[order])
        return lows, highs

    low, high = union(dataset.box_min, dataset.box_max)
    atoms_low, atoms_high = union(dataset.level_box_min[:, 0], dataset.level_box_max[:, 0])
    reference = (low + high) / 2
    offset = np.zeros((n_blocks, size, 3))
    offset[block, place] = placed[order] - reference[block]
    return PageBlocks(pages, count, pages[:, 0].copy(), reference, low, high, atoms_low,
                      atoms_high, offset)


def _split(pages, placed, size):
    """`pages` (int64) cut into blocks of at most `size` by halving the longest side of
    their origins' box (`placed`, (n_pages, 3), Å) at the median, again and again: compact
    blocks, each as full as the halves allow."""
    blocks, todo = [], [pages]
    while todo:
        part = todo.pop()
        if len(part) <= size:
            blocks.append(part)
            continue
        points = placed[part]
        axis = int(np.argmax(points.max(axis=0) - points.min(axis=0)))
        # a half of whole blocks where there are more than two: fewer part-filled blocks
        half = (len(part) // 2 // size * size if len(part) > 2 * size else len(part) // 2)
        order = np.argsort(points[:, axis], kind="stable")
        todo += [part[order[half:]], part[order[:half]]]
    return blocks


def block_texels(blocks, page_instance):
    """
    What the vertex stages read of each block: its box relative to its reference (texels 0
    and 1: lowest and highest corner), then per page place its origin relative to the
    reference with the bits (uint32) of its instance in w (:data:`NO_INSTANCE` past its last
    page), and the bits of the page in x; float32, (n_blocks, BLOCK_TEXELS, 4), Å.
    `page_instance`: the instance of each page (int64, (n_pages,)).
    """
    if blocks.pages.shape[1] != BLOCK_PAGES:
        raise ValueError(f"the shaders read blocks of {BLOCK_PAGES} pages, not "
                         f"{blocks.pages.shape[1]}")
    texels = np.zeros((len(blocks), BLOCK_TEXELS, 4), np.float32)
    texels[:, 0, :3] = blocks.low - blocks.reference
    texels[:, 1, :3] = blocks.high - blocks.reference
    places = np.zeros((len(blocks), BLOCK_PAGES, 2, 4), np.float32)
    places[:, :, 0, :3] = blocks.offset
    bits = places.view(np.uint32)
    page = np.maximum(blocks.pages, 0)
    bits[:, :, 0, 3] = np.where(blocks.pages >= 0, page_instance[page], NO_INSTANCE)
    bits[:, :, 1, 0] = page
    texels[:, 2:] = places.reshape(len(blocks), 2 * BLOCK_PAGES, 4)
    return texels


_BLOCKS = weakref.WeakKeyDictionary()

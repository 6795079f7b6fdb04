"""
The LRU cache of GPU page slots (thesis 4.1.1–4.1.2): which page lives in which slot at which
level, which slots to fill this frame, and which visible pages do not fit.

Pure bookkeeping, no ``gpu``: the renderer applies the plan. Slots are sized for the basic
level, so a page at any coarser level fits in one; changing the render level re-fills slots,
changing the basic level means a new cache.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["CachePlan", "PageCache"]


@dataclass(frozen=True)
class CachePlan:
    """
    Attributes
    ----------
    drawn : ndarray, dtype=int64
        Visible pages that have a slot this frame, in priority order.
    uploads : list of (page, slot, level)
        Slots to fill before drawing (new pages, or resident pages at another level).
    evicted : list of int
        Pages whose slots were given to others.
    overflow : ndarray, dtype=int64
        Visible pages without a slot: the renderer draws them at the coarsest level.
    """

    drawn: np.ndarray
    uploads: list
    evicted: list
    overflow: np.ndarray


class PageCache:
    """
    Parameters
    ----------
    n_pages : int
        Pages of the data set.
    n_slots : int
        Slots the GPU budget allows.
    """

    def __init__(self, n_pages, n_slots):
        self.n_slots = int(n_slots)
        self.page_slot = np.full(n_pages, -1, np.int64)
        self.page_level = np.full(n_pages, -1, np.int64)
        self.slot_page = np.full(self.n_slots, -1, np.int64)
        self.slot_used = np.full(self.n_slots, -1, np.int64)  # frame of last use
        self.slot_retired = np.zeros(self.n_slots, bool)
        self.frame = 0

    @property
    def usable(self):
        """Slots that can hold pages (all but those retired)."""
        return self.n_slots - int(self.slot_retired.sum())

    def retire(self, slot):
        """Give up a slot for good (the GPU could not allocate it); its page, if any, loses
        its place and is drawn as overflow from then on."""
        page = self.slot_page[slot]
        if page >= 0:
            self.page_slot[page] = -1
            self.page_level[page] = -1
        self.slot_page[slot] = -1
        self.slot_retired[slot] = True

    def plan(self, visible, level, frame=None):
        """
        Assign slots for one frame.

        Parameters
        ----------
        visible : ndarray, dtype=int, shape=(n,)
            Visible pages, most important first.
        level : ndarray, dtype=int, shape=(n,)
            The level each visible page must hold.
        frame : int, optional
            The caller's frame number. The plans of several items that share the cache in
            one frame (duplicated objects) give the same number, so that none takes a slot
            another draws in that frame; None counts each plan as a frame of its own.

        Returns
        -------
        CachePlan
        """
        self.frame = self.frame + 1 if frame is None else int(frame)
        visible = np.asarray(visible, dtype=np.int64)
        level = np.asarray(level, dtype=np.int64)
        wanted, wanted_level = visible[: self.usable], level[: self.usable]
        overflow = [visible[self.usable:]]
        uploads, evicted = [], []
        resident = self.page_slot[wanted] >= 0
        # keep what is resident first, so that no wanted page loses its slot to another
        self.slot_used[self.page_slot[wanted[resident]]] = self.frame
        for page, page_level in zip(wanted[resident], wanted_level[resident]):
            if self.page_level[page] != page_level:
                self.page_level[page] = page_level
                uploads.append((int(page), int(self.page_slot[page]), int(page_level)))
        for page, page_level in zip(wanted[~resident], wanted_level[~resident]):
            slot = self._free_slot()
            if slot is None:  # every slot is drawn this frame, by this item or another
                overflow.append(np.array([page], np.int64))
                continue
            old = self.slot_page[slot]
            if old >= 0:
                self.page_slot[old] = -1
                self.page_level[old] = -1
                evicted.append(int(old))
            self.slot_page[slot] = page
            self.slot_used[slot] = self.frame
            self.page_slot[page] = slot
            self.page_level[page] = page_level
            uploads.append((int(page), int(slot), int(page_level)))
        overflow = np.concatenate(overflow)
        if len(overflow) > len(visible) - len(wanted):
            wanted = wanted[self.page_slot[wanted] >= 0]
        return CachePlan(wanted, uploads, evicted, overflow)

    def age(self):
        """Frames since each resident page was last drawn (-1 for pages not resident)."""
        age = np.full(len(self.page_slot), -1, np.int64)
        resident = self.page_slot >= 0
        age[resident] = self.frame - self.slot_used[self.page_slot[resident]]
        return age

    @property
    def resident(self):
        """Number of pages in slots."""
        return int((self.slot_page >= 0).sum())

    def _free_slot(self):
        """An empty slot, else the least recently used one not drawn this frame; None when
        every slot is drawn this frame."""
        empty = np.flatnonzero((self.slot_page < 0) & ~self.slot_retired)
        if len(empty):
            return int(empty[0])
        candidates = np.flatnonzero((self.slot_used < self.frame) & ~self.slot_retired)
        if not len(candidates):
            return None
        return int(candidates[np.argmin(self.slot_used[candidates])])

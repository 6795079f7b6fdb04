"""
A frame's draws of points as textures the vertex stages read (:class:`FrameTables`): the
records of every entry drawn and the placement of every copy (:class:`~..core.frame.FrameDraws`),
the flags of the page test, and the counters of the points culled, which are read once,
after the frame's last draw (:meth:`FrameTables.read_culled`): that read ends the frame and
is its only wait for the GPU unless a surface is drawn.
"""

import numpy as np

from ..core.blocks import BLOCK_PAGES
from .gpu_clock import CLOCK
from .pages import TABLE_WIDTH, table_texture

__all__ = ["FrameTables", "COUNTER_LANES"]

#: Counters per copy and level: a point adds to the one of its instance index modulo
#: COUNTER_LANES (a power of two), so that concurrent atomic adds rarely meet.
COUNTER_LANES = 8


class FrameTables:
    """
    Parameters
    ----------
    draws : FrameDraws
    targets : TargetSet
        Where the flags and counters live (kept between frames of a size and cleared).

    Attributes
    ----------
    records, copies : GPUTexture
        :attr:`~..core.frame.FrameDraws.records` and ``copies``, :data:`~.pages.TABLE_WIDTH`
        texels wide.
    flags : GPUTexture
        R8, :data:`~..core.blocks.BLOCK_PAGES` texels per record, one per page of a block's
        (the first of a page's): the page test's verdict (1 drawn, 0 hidden).
    culled, surface_culled : GPUTexture
        R32UI, :data:`COUNTER_LANES` texels per copy and level: the points the impostor
        pass and the surface's lists culled.
    lists : ndarray, dtype=bool, shape=(n_copies,) or None
        The copies the surface's lists drew, once the surface pass has drawn them.
    """

    def __init__(self, draws, targets):
        self.draws = draws
        self.lists = None
        self.records = table_texture(_at_least_one(draws.records))
        self.copies = table_texture(_at_least_one(draws.copies))
        rows = max(1, -(-len(draws.records) * BLOCK_PAGES // TABLE_WIDTH))
        self.flags = targets.texture(f"page_flags_{rows}", (TABLE_WIDTH, rows), "R8")
        self._n_counters = max(1, len(draws.copies) * draws.levels * COUNTER_LANES)
        size = (TABLE_WIDTH, -(-self._n_counters // TABLE_WIDTH))
        self.culled = targets.texture(f"culled_{size[1]}", size, "R32UI")
        self.surface_culled = targets.texture(f"surface_culled_{size[1]}", size, "R32UI")
        with CLOCK.call():
            self.culled.clear(format="UINT", value=(0,))
            self.surface_culled.clear(format="UINT", value=(0,))

    def read_culled(self, which="impostor"):
        """
        The points culled of each copy at each level (``"impostor"``: by the impostor pass;
        ``"surface"``: by the surface's lists): int64, (n_copies, levels). A read of the
        GPU: call it once the frame is drawn.
        """
        texture = self.culled if which == "impostor" else self.surface_culled
        draws = self.draws
        with CLOCK.call():
            buffer = texture.read()
        # (Buffer's numpy view has Fortran strides: its memory order is the texels' order)
        counts = np.asarray(buffer).ravel(order="K")[:self._n_counters].astype(np.int64)
        return counts.reshape(len(draws.copies), draws.levels, COUNTER_LANES).sum(axis=2) \
            if len(draws.copies) else np.zeros((0, draws.levels), np.int64)


def _at_least_one(table):
    """`table`, or one zero entry where it is empty (a texture needs a texel)."""
    table = np.asarray(table, np.float32)
    return table if len(table) else np.zeros((1,) + table.shape[1:], np.float32)

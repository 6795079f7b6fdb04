"""
An opened ``.lod`` file as the renderer sees it: page boxes, level sizes and errors, and the
points and colours of one page at one level, read when asked for.

Pure Python and numpy: no ``bpy``, no ``gpu``.
"""

import os

import numpy as np

from . import palette
from ._preprocess import LodFile

__all__ = ["Dataset"]


class Dataset:
    """
    Parameters
    ----------
    path : str or Path
        A ``.lod`` file.

    Raises
    ------
    LodFormatError
        Here and from every read of a page: the file is missing, truncated or corrupt (the
        message is one line that names it).

    Attributes
    ----------
    path : str
    n_pages, n_levels : int
    box_min, box_max : ndarray, dtype=float32, shape=(n_pages, 3)
        Bounds of every sphere of each page at every level, Å.
    level_box_min, level_box_max : ndarray, dtype=float32, shape=(n_pages, n_levels, 3)
        The same per level.
    counts : ndarray, dtype=int64, shape=(n_pages, n_levels)
        Points per page and level.
    error : ndarray, dtype=float32, shape=(n_pages, n_levels)
        Largest deviation of each level's spheres from their atoms (Å): the Hausdorff
        distance between an atom's ball and its sphere, at most; see :mod:`preprocess.levels`.
    """

    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        self._lod = LodFile(self.path)
        pages = self._lod.pages
        self.n_pages = len(pages)
        self.n_levels = self._lod.n_levels
        self.box_min = pages["box_min"].copy()
        self.box_max = pages["box_max"].copy()
        self.level_box_min = pages["level_box_min"].copy()
        self.level_box_max = pages["level_box_max"].copy()
        self.counts = pages["count"].astype(np.int64)
        self.error = pages["error_max"].copy()
        self.metadata = self._lod.metadata
        self._element_colours = palette.element_colours(self.metadata["element_symbols"])
        self._gone = False

    @property
    def points_total(self):
        """Level-0 points (atoms) of the data set."""
        return int(self.counts[:, 0].sum())

    @property
    def gone(self):
        """The file disappeared while open (see :meth:`available`); open it anew to draw it
        again once it is back."""
        return self._gone

    def summary(self):
        """
        What the data set is, for a user: where it came from, how large it is.

        Returns
        -------
        list of str
            Its source file and assembly (or model), its atoms, pages and levels, and the
            size of its file on disk.
        """
        source = self.metadata.get("source", {})
        assembly = self.metadata.get("assembly")
        made_of = (f"assembly {assembly}" if assembly is not None
                   else f"model {self.metadata.get('model', 1)} as deposited")
        on_disk = os.path.getsize(self.path) if not self._gone else 0
        atoms, pages = _counted(self.points_total, "atom"), _counted(self.n_pages, "page")
        return [f"{source.get('name') or 'no source file'}, {made_of}",
                f"{atoms} in {pages}, {self.n_levels} levels",
                f"{on_disk / 1e6:,.1f} MB on disk" if on_disk else "file gone"]

    def available(self):
        """False once the file has disappeared from disk (the caller says so, once)."""
        if not self._gone and not os.path.exists(self.path):
            self._gone = True
        return not self._gone

    def points(self, page, level):
        """Packed points (uint32, shape (k, 4)) of one page and level; see
        :mod:`preprocess.pointcode`."""
        return np.ascontiguousarray(self._lod.points(page, level))

    def colours(self, page, level, scheme):
        """
        Colour of each point of one page and level. By element, a point has the mean colour
        (in linear light) of its atoms, so a coarse level keeps the hue the atoms blend to on
        screen; by chain, the colour of its representative atom's chain (a cluster rarely
        spans chains, and a mix of chain colours would show a chain that does not exist).

        Parameters
        ----------
        scheme : {"ELEMENT", "CHAIN"}

        Returns
        -------
        ndarray, dtype=uint32, shape=(k,)
            RGBA8 packed little-endian (red in the lowest byte), as GLSL's
            ``unpackUnorm4x8`` reads it.
        """
        atom = self._lod.representative_atoms(page, level)
        fields = self._lod.atom_fields(page)
        if scheme == "ELEMENT":
            atom_colours = self._element_colours[fields["element"]]
            if level == 0:
                return atom_colours
            return palette.mean_colours(atom_colours, self._atom_clusters(page, level))
        if scheme == "CHAIN":
            return palette.chain_colours(fields["chain"][atom])
        raise ValueError(f"unknown colour scheme '{scheme}'")

    def _atom_clusters(self, page, level):
        """The point of `level` that each atom of the page belongs to, by following parent
        ids up from the atoms; int64, (n_atoms,). The last level is one sphere per page, so
        it needs no walk (and drawing it for every page then reads no other level)."""
        if level == self.n_levels - 1:
            return np.zeros(int(self.counts[page, 0]), np.int64)
        cluster = None
        for below in range(level):
            parent = (self.points(page, below)[:, 3] >> 16) & 0x7FFF
            cluster = parent if cluster is None else parent[cluster]
        return cluster.astype(np.int64)


def _counted(n, noun):
    return f"{n:,} {noun}" + ("" if n == 1 else "s")

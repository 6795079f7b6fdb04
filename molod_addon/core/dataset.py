"""
An opened ``.lod`` file as the renderer sees it: page boxes, level sizes and errors, and the
points and colours of one page at one level, read when asked for.

Pure Python and numpy: no ``bpy``, no ``gpu``.
"""

import os

import numpy as np

from . import palette
from ._preprocess import LodFile
from .colouring import SCHEME_NEEDS, SCHEMES, Colouring, chain_groups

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
        self._residue_colours = palette.residue_colours(self.metadata.get("residue_names", ()))
        self._gone = False
        self._chain_groups = None
        self._chain_tables = {}  # ChainStyle -> (hidden, override) per chain
        self._page_chains = {}  # page -> its chains (sorted), once its colours were made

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
            Its source file and assembly (or model), the assembly's name where the file
            gives one, its atoms, pages and levels, and the size of its file on disk.
        """
        source = self.metadata.get("source", {})
        assembly = self.metadata.get("assembly")
        made_of = (f"assembly {assembly}" if assembly is not None
                   else f"model {self.metadata.get('model', 1)} as deposited")
        name = self.metadata.get("assembly_name")  # absent in files built before it was kept
        on_disk = os.path.getsize(self.path) if not self._gone else 0
        atoms, pages = _counted(self.points_total, "atom"), _counted(self.n_pages, "page")
        return [f"{source.get('name') or 'no source file'}, {made_of}",
                *([f"“{name}”"] if name else []),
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

    @property
    def colour_schemes(self):
        """The schemes of :data:`.colouring.SCHEMES` this file has the fields for (a file
        built before residue names, entities and B-factors were stored has Element and
        Chain only)."""
        present = self._lod.optional_fields
        return tuple(scheme for scheme in SCHEMES
                     if scheme not in SCHEME_NEEDS or SCHEME_NEEDS[scheme][0] in present)

    def missing_for(self, scheme):
        """Why `scheme` cannot colour this file, in a sentence for the UI; None when it can."""
        if scheme in self.colour_schemes:
            return None
        what = SCHEME_NEEDS[scheme][1]
        source = self.metadata.get("source", {})
        if source.get("sha256"):  # built from a structure file, by an older molod
            return (f"This .lod has no {what}: it was built before they were stored. "
                    "Import its structure file again to colour by them")
        return f"This .lod has no {what} (its atoms were not read from a structure file)"

    @property
    def bfactor_range(self):
        """The B-factors drawn blue and red (Å²): the data set's 5th and 95th percentiles;
        None for a file without B-factors."""
        table = self.metadata.get("b_factor")
        return None if table is None else (float(table["p5"]), float(table["p95"]))

    @property
    def chain_groups(self):
        """The chain groups of the file (:func:`.colouring.chain_groups`): names, the group
        of each chain, and chains per group."""
        if self._chain_groups is None:
            self._chain_groups = chain_groups(self.metadata["chain_names"],
                                              self.metadata.get("assembly"))
        return self._chain_groups

    def colours(self, page, level, colouring="ELEMENT"):
        """
        Colour of each point of one page and level.

        An atom takes its scheme's colour, or its chain group's colour of the user's; a coarse
        point (a cluster) takes, by the MAJORITY rule, the colour most of its shown atoms
        have (ties go to its representative atom's), by the MEAN rule their mean colour in
        linear light; by B-factor, the colour of its shown atoms' mean B-factor (where most
        of them are not in a colour of the user's). A point is hidden (alpha 0) when most of
        its atoms are in hidden chain groups.

        Parameters
        ----------
        colouring : Colouring or str
            A scheme name stands for that scheme with the default rule, every chain shown.

        Returns
        -------
        ndarray, dtype=uint32, shape=(k,)
            RGBA8 packed little-endian (red in the lowest byte), as GLSL's
            ``unpackUnorm4x8`` reads it; 0 (alpha 0) for a hidden point.

        Raises
        ------
        ValueError
            An unknown scheme or rule, or a scheme whose field the file lacks
            (:meth:`missing_for` says why).
        """
        if isinstance(colouring, str):
            colouring = Colouring(colouring)
        scheme = colouring.scheme
        if scheme not in self.colour_schemes:
            raise ValueError(f"{self.path}: {self.missing_for(scheme)}")
        fields = self._lod.atom_fields(page)
        chain = fields["chain"]
        if page not in self._page_chains:
            self._page_chains[page] = np.unique(chain)
        hidden_chain, own_chain = self._chain_style_tables(colouring.chains)
        shown = None if hidden_chain is None else ~hidden_chain[chain]
        own = None if own_chain is None else own_chain[chain]
        if scheme == "BFACTOR":
            low, high = self.bfactor_range
            atom_words = palette.bfactor_colours(fields["b_factor"], low, high)
        else:
            atom_words = self._scheme_words(fields, scheme)
        if own is not None:
            atom_words = np.where(own != 0, own, atom_words)
        if level == 0:
            return atom_words if shown is None else np.where(shown, atom_words, np.uint32(0))
        cluster = self._atom_clusters(page, level)
        n_points = int(self.counts[page, level])
        kept = slice(None) if shown is None else shown
        preferred = atom_words[self._lod.representative_atoms(page, level)]
        if scheme == "BFACTOR":
            words = self._bfactor_clusters(fields["b_factor"], own, cluster, kept, n_points,
                                           preferred)
        elif colouring.coarse == "MEAN":
            words = palette.mean_colours(atom_words[kept], cluster[kept], n_points)
        else:
            words = palette.majority_colours(atom_words[kept], cluster[kept], n_points,
                                             preferred)
        if shown is None:
            return words
        # shown where at least half of its atoms are
        counted = np.bincount(cluster, minlength=n_points)
        visible = 2 * np.bincount(cluster[shown], minlength=n_points) >= counted
        return np.where(visible, words, np.uint32(0))

    def changed_chains(self, before, after):
        """
        The chains whose colours differ between two colourings of this file.

        Returns
        -------
        ndarray of int or None
            Chain indices; None when every chain may differ (another scheme or rule).
        """
        if (before.scheme, before.coarse) != (after.scheme, after.coarse):
            return None
        names, group, _ = self.chain_groups
        changed = before.chains.differs(after.chains)
        return np.flatnonzero(np.isin(np.array(names, dtype=object)[group],
                                      np.array(sorted(changed), dtype=object)))

    def page_has_chains(self, page, chains):
        """Whether `page` holds an atom of `chains` (None: any chain); reads the page's
        atom fields the first time it is asked (colouring it records them too)."""
        if chains is None:
            return True
        if page not in self._page_chains:
            self._page_chains[page] = np.unique(self._lod.atom_fields(page)["chain"])
        return bool(np.isin(self._page_chains[page], chains).any())

    def _scheme_words(self, fields, scheme):
        """Each atom's colour by a categorical scheme; uint32, (n_atoms,)."""
        if scheme == "ELEMENT":
            return self._element_colours[fields["element"]]
        if scheme == "CHAIN":
            return palette.chain_colours(fields["chain"])
        if scheme == "RESIDUE":
            return self._residue_colours[fields["residue_name"]]
        return palette.entity_colours(fields["entity"])

    def _bfactor_clusters(self, b_factor, own, cluster, kept, n_points, preferred):
        """By B-factor, the colour of each cluster's mean B-factor over its shown atoms,
        or, where most of those are in a colour of the user's, the most frequent of those."""
        b_factor, cluster_kept = b_factor[kept].astype(np.float64), cluster[kept]
        free = np.ones(len(cluster_kept), bool) if own is None else own[kept] == 0
        count = np.bincount(cluster_kept[free], minlength=n_points)
        total = np.bincount(cluster_kept[free], b_factor[free], minlength=n_points)
        low, high = self.bfactor_range
        words = palette.bfactor_colours(total / np.maximum(count, 1), low, high)
        if own is None:
            return words
        owned = ~free
        majority_owned = 2 * np.bincount(cluster_kept[owned], minlength=n_points) > (
            np.bincount(cluster_kept, minlength=n_points))
        mode = palette.majority_colours(own[kept][owned], cluster_kept[owned], n_points,
                                        preferred)
        return np.where(majority_owned, mode, words)

    def _chain_style_tables(self, chains):
        """Per chain of the file: hidden (bool) and the user's colour (packed, 0 for none),
        each None when no chain is hidden or recoloured; cached per style."""
        if not chains:
            return None, None
        if chains not in self._chain_tables:
            names, group, _ = self.chain_groups
            by_name = {name: index for index, name in enumerate(names)}
            hidden_group = np.zeros(len(names), bool)
            hidden_group[[by_name[n] for n in chains.hidden if n in by_name]] = True
            own_group = np.zeros(len(names), np.uint32)
            for name, rgb in chains.colours:
                if name in by_name:
                    own_group[by_name[name]] = palette.pack_rgba8(rgb)
            self._chain_tables[chains] = (hidden_group[group] if chains.hidden else None,
                                          own_group[group] if chains.colours else None)
            if len(self._chain_tables) > 16:  # styles come and go as the user clicks
                del self._chain_tables[next(iter(self._chain_tables))]
        return self._chain_tables[chains]

    def _atom_clusters(self, page, level):
        """The point of `level` that each atom of the page belongs to, by following parent
        ids up from the atoms; int64, (n_atoms,). The last level is one sphere per page, so
        it needs no walk (and drawing it for every page then reads no other level)."""
        if level == self.n_levels - 1:
            return np.zeros(int(self.counts[page, 0]), np.int64)
        if level == 0:
            return np.arange(int(self.counts[page, 0]), dtype=np.int64)
        cluster = None
        for below in range(level):
            parent = (self.points(page, below)[:, 3] >> 16) & 0x7FFF
            cluster = parent if cluster is None else parent[cluster]
        return cluster.astype(np.int64)


def _counted(n, noun):
    return f"{n:,} {noun}" + ("" if n == 1 else "s")

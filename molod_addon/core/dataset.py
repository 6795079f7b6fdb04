"""
An opened ``.lod`` file as the renderer sees it: page boxes, level sizes and errors, and the
points and colours of one page at one level, read when asked for.

Pure Python and numpy: no ``bpy``, no ``gpu``.
"""

import functools
import os

import numpy as np

from . import palette
from ._preprocess import LodFile, as_matrices, transformed_boxes
from .colouring import SCHEME_NEEDS, SCHEMES, Colouring, chain_groups
from .frustum import BoxHierarchy
from .lod import level_errors

__all__ = ["Dataset", "SEEN_FLOOR"]

#: What an atom hidden from every direction counts for in a coarse point's mean colour, against
#: 1 more for one seen whole (``visibility``), so that buried atoms still count a little.
#: Measured on 1sva against converged pictures (docs/benchmarks.md, "Coarse levels where
#: Auto draws them"): against counting every atom alike, level 1 comes 0.07 SSIM nearer at the
#: 1080p far view's scale and 0.01 where Auto draws it, but 0.04 farther at 4 times that.
SEEN_FLOOR = 0.1


#: The first molod preprocess that stored residue names, entities and B-factors.
OPTIONAL_FIELDS_SINCE = (0, 2, 0)


def _built_by(metadata):
    """The version of molod preprocess that built a file (from its ``created_by``,
    ``molod preprocess 0.4.0``), as a tuple; (0,) where it says none."""
    words = str(metadata.get("created_by", "")).split()
    try:
        return tuple(int(part) for part in words[-1].split("."))
    except (IndexError, ValueError):
        return (0,)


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

    Its pages are those of the scene the file describes. A flattened file's are the pages it
    stores. An instanced file's are each instance's copy of its prototype's pages, instance
    after instance: page ``v`` is the stored page :attr:`stored_page` ``[v]`` placed by the
    transform of instance :attr:`page_instance` ``[v]``; its boxes enclose it where it is
    placed, and its points are read in its prototype's coordinates (:meth:`points`).

    Attributes
    ----------
    path : str
    n_pages, n_levels : int
    instanced : bool
        The file stores instances (version 2).
    stored_page, page_instance : ndarray, dtype=int64, shape=(n_pages,)
        Each page's stored page and instance (for a flattened file: the page itself, and 0).
    instance_transform : ndarray, dtype=float64, shape=(n_instances, 4, 4)
        Prototype coordinates (Å) to the data set's (one identity for a flattened file).
    stored_box_min, stored_box_max : ndarray, dtype=float32, shape=(n_stored, 3)
        The stored pages' boxes, Å, in their own coordinates.
    box_min, box_max : ndarray, dtype=float32, shape=(n_pages, 3)
        Bounds of every sphere of each page at every level, Å.
    level_box_min, level_box_max : ndarray, dtype=float32, shape=(n_pages, n_levels, 3)
        The same per level.
    counts : ndarray, dtype=int64, shape=(n_pages, n_levels)
        Points per page and level.
    error : ndarray, dtype=float32, shape=(n_pages, n_levels)
        The error Auto counts for each level (Å, :func:`.lod.level_errors`): three times the
        mean displacement of its atoms from their spheres' centres, or, in files built before
        molod preprocess 0.5, the largest deviation of its spheres from their atoms (the
        Hausdorff bound; see :mod:`preprocess.levels`).
    """

    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        self._lod = LodFile(self.path)
        pages = self._lod.pages
        self.n_levels = self._lod.n_levels
        self.metadata = self._lod.metadata
        self.instanced = self._lod.instances is not None
        self._place_pages(pages)
        self.n_pages = len(self.stored_page)
        self.counts = pages["count"].astype(np.int64)[self.stored_page]
        self.error = level_errors(pages["error_max"], self._lod.displacement)[self.stored_page]
        self._element_colours = palette.element_colours(self.metadata["element_symbols"])
        self._residue_colours = palette.residue_colours(self.metadata.get("residue_names", ()))
        self._gone = False
        self._chain_groups = None
        self._chain_tables = {}  # ChainStyle -> (hidden, override) per chain
        self._page_chains = {}  # page -> its chains (sorted), once its colours were made
        self._chain_class = None  # chain_classes by chain, once asked for

    def _place_pages(self, pages):
        """The scene's pages: the stored ones, or each instance's copy of its prototype's,
        with their boxes where they are placed."""
        self.stored_box_min, self.stored_box_max = pages["box_min"], pages["box_max"]
        if not self.instanced:
            self.stored_page = np.arange(len(pages), dtype=np.int64)
            self.page_instance = np.zeros(len(pages), np.int64)
            self.instance_transform = np.eye(4)[None]
            self._instance_chains = None
            self.box_min, self.box_max = pages["box_min"].copy(), pages["box_max"].copy()
            self.level_box_min = pages["level_box_min"].copy()
            self.level_box_max = pages["level_box_max"].copy()
            return
        lod = self._lod
        prototype = lod.instances["prototype"].astype(np.int64)
        first, end = lod.prototype_pages[prototype].T
        sizes = end - first
        self.page_instance = np.repeat(np.arange(len(prototype)), sizes)
        starts = np.cumsum(sizes) - sizes
        self.stored_page = (np.arange(int(sizes.sum())) - np.repeat(starts, sizes)
                            + np.repeat(first, sizes))
        transform = lod.instances["transform"][self.page_instance]
        self.instance_transform = as_matrices(lod.instances["transform"])
        self.box_min, self.box_max = transformed_boxes(
            pages["box_min"][self.stored_page], pages["box_max"][self.stored_page], transform)
        n, levels = len(self.stored_page), self.n_levels
        low, high = transformed_boxes(
            pages["level_box_min"][self.stored_page].reshape(-1, 3),
            pages["level_box_max"][self.stored_page].reshape(-1, 3),
            np.repeat(transform, levels, axis=0))
        self.level_box_min, self.level_box_max = (low.reshape(n, levels, 3),
                                                  high.reshape(n, levels, 3))
        # chain j of instance i's prototype: the file's chain chains[start[i] + j]
        chain_counts = np.array([len(p["chains"]) for p in self.metadata["prototypes"]])
        per_instance = chain_counts[prototype]
        self._instance_chains = (lod.instance_chains.astype(np.int64),
                                 np.cumsum(per_instance) - per_instance)

    @functools.cached_property
    def hierarchy(self):
        """The page boxes (:attr:`box_min`, :attr:`box_max`) in a
        :class:`~.frustum.BoxHierarchy`: culling that grows with the pages in view, not with
        the copies of an instanced file."""
        return BoxHierarchy(self.box_min, self.box_max)

    @property
    def n_instances(self):
        """Instances of the scene (1 for a flattened file)."""
        return len(self.instance_transform)

    @property
    def points_total(self):
        """Level-0 points (atoms) of the data set: every instance's."""
        return int(self.counts[:, 0].sum())

    def atom_bounds(self):
        """Lowest and highest corner (Å, float64, (3,) each) of the atoms' spheres: exact
        for both kinds of file (the copies' page boxes of an instanced one enclose them
        loosely)."""
        if self.instanced:  # the build's exact bounds of every copy's atoms
            bounds = self.metadata["bounds"]
            return np.array(bounds["min"], np.float64), np.array(bounds["max"], np.float64)
        return (self.level_box_min[:, 0].min(axis=0).astype(np.float64),
                self.level_box_max[:, 0].max(axis=0).astype(np.float64))

    def page_transform(self, pages):
        """Prototype coordinates to the data set's of `pages` (int array): float64,
        (len(pages), 4, 4)."""
        return self.instance_transform[self.page_instance[np.asarray(pages, np.int64)]]

    def placed(self, page, position):
        """Positions in `page`'s prototype coordinates (Å, (n, 3)) where the page is placed:
        in the data set's coordinates, float32 (unchanged for a flattened file)."""
        if not self.instanced:
            return position
        transform = self.instance_transform[self.page_instance[page]]
        placed = np.asarray(position, np.float64) @ transform[:3, :3].T + transform[:3, 3]
        return placed.astype(np.float32)

    def chain_classes(self, colouring):
        """
        Which instances' pages look the same under `colouring`: a class per instance
        (int64, (n_instances,)), and the number of classes. By chain, copies differ where
        their chains take other colours of the palette; by any other scheme they all look
        alike (a chain group hidden or recoloured is the same chain of every copy).
        """
        scheme = colouring if isinstance(colouring, str) else colouring.scheme
        if not self.instanced or scheme != "CHAIN":
            return np.zeros(self.n_instances, np.int64), 1
        if self._chain_class is None:
            self._chain_class = self._chain_palette_classes()
        return self._chain_class

    def _chain_palette_classes(self):
        """By chain: a class per instance of those whose chains take the same palette
        colours (and prototype), and the number of classes."""
        chains, start = self._instance_chains
        words = palette.chain_colours(chains)
        prototype = self._lod.instances["prototype"].astype(np.int64)
        keys = {}
        classes = np.array([keys.setdefault((int(p), words[a:a + n].tobytes()), len(keys))
                            for p, a, n in zip(prototype, start, np.diff(
                                np.append(start, len(chains))))], np.int64)
        return classes, len(keys)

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
            gives one, its atoms, pages and levels (an instanced file's copies and what it
            stores), and the size of its file on disk.
        """
        source = self.metadata.get("source", {})
        assembly = self.metadata.get("assembly")
        made_of = (f"assembly {assembly}" if assembly is not None
                   else f"model {self.metadata.get('model', 1)} as deposited")
        name = self.metadata.get("assembly_name")  # absent in files built before it was kept
        on_disk = os.path.getsize(self.path) if not self._gone else 0
        if self.instanced:  # its pages are the copies': say what is stored, and how
            copies = _counted(self.n_instances, "copy", "copies")
            units = len(self.metadata["prototypes"])
            of = (f"{self.metadata['atoms']:,} atoms" if units == 1 else
                  f"{units} units ({self.metadata['atoms']:,} atoms)")
            size = [f"{_counted(self.points_total, 'atom')}, {self.n_levels} levels",
                    f"{copies} of {of}", self.pages_said()]
        else:
            size = [f"{_counted(self.points_total, 'atom')} in {self.pages_said()}, "
                    f"{self.n_levels} levels"]
        return [f"{source.get('name') or 'no source file'}, {made_of}",
                *([f"“{name}”"] if name else []), *size,
                f"{on_disk / 1e6:,.1f} MB on disk" if on_disk else "file gone"]

    def pages_said(self):
        """Its pages for a user, the same in the import's report and the sidebar: an
        instanced file's are its copies' pages, of which it stores fewer ("1,680 pages,
        1 stored")."""
        pages = _counted(self.n_pages, "page")
        if not self.instanced:
            return pages
        return f"{pages}, {len(self.stored_box_min):,} stored"

    def available(self):
        """False once the file has disappeared from disk (the caller says so, once)."""
        if not self._gone and not os.path.exists(self.path):
            self._gone = True
        return not self._gone

    def points(self, page, level):
        """Packed points (uint32, shape (k, 4)) of one page and level, in its prototype's
        coordinates (:meth:`page_transform` places them); see :mod:`preprocess.pointcode`."""
        return np.ascontiguousarray(self._lod.points(int(self.stored_page[page]), level))

    def top_spheres(self):
        """The one sphere of each page's coarsest level, packed (uint32, (n_pages, 4)), in
        its prototype's coordinates; each stored page is read once."""
        top = self.n_levels - 1
        stored = np.concatenate([self._lod.points(page, top)
                                 for page in range(len(self.stored_box_min))])
        return np.ascontiguousarray(stored[self.stored_page])

    @property
    def colour_schemes(self):
        """The schemes of :data:`.colouring.SCHEMES` this file has the fields for (a file
        built before residue names, entities and B-factors were stored has Element and
        Chain only)."""
        present = self._lod.optional_fields
        return tuple(scheme for scheme in SCHEMES
                     if (scheme != "INGREDIENT" or self.ensemble)
                     and (scheme not in SCHEME_NEEDS or SCHEME_NEEDS[scheme][0] in present))

    def missing_for(self, scheme):
        """Why `scheme` cannot colour this file, in a sentence for the UI; None when it can."""
        if scheme in self.colour_schemes:
            return None
        if scheme == "INGREDIENT":
            return ("This .lod has no ingredients: it is not an ensemble (a PetWorld model), "
                    "or was built flattened")
        what = SCHEME_NEEDS[scheme][1]
        source = self.metadata.get("source", {})
        if not source.get("sha256"):
            return f"This .lod has no {what} (its atoms were not read from a structure file)"
        if _built_by(self.metadata) < OPTIONAL_FIELDS_SINCE:
            return (f"This .lod has no {what}: it was built before they were stored. "
                    "Import its structure file again to colour by them")
        # a build that stores them found none, or not for every atom
        return (f"The structure has no {what}: {source.get('name') or 'its file'} does not "
                "give them for every atom")

    @property
    def bfactor_range(self):
        """The B-factors drawn blue and red (Å²): the data set's 5th and 95th percentiles;
        None for a file without B-factors."""
        table = self.metadata.get("b_factor")
        return None if table is None else (float(table["p5"]), float(table["p95"]))

    @property
    def ensemble(self):
        """Whether the file is an ensemble of ingredients (a PetWorld model read per model,
        :mod:`preprocess.structure`): its prototypes name the ingredient each holds."""
        return any("ingredient" in p for p in self.metadata.get("prototypes", ()))

    @property
    def chain_groups(self):
        """The chain groups of the file (:func:`.colouring.chain_groups`): names, the group
        of each chain, and chains per group; an ensemble's groups are its ingredients."""
        if self._chain_groups is None:
            self._chain_groups = chain_groups(self.metadata["chain_names"],
                                              self.metadata.get("assembly"), self.ensemble)
        return self._chain_groups

    @property
    def ingredients(self):
        """
        An ensemble's ingredients, in the order of its chain groups (one group each), or
        None for another file.

        Returns
        -------
        names : tuple of str
        copies : ndarray, dtype=int64, shape=(n_ingredients,)
            Copies of each placed in the scene.
        atoms : ndarray, dtype=int64, shape=(n_ingredients,)
            Atoms of each in the scene, over all its copies.
        """
        if not self.ensemble:
            return None
        names = self.chain_groups[0]
        index = {name: i for i, name in enumerate(names)}
        copies = np.zeros(len(names), np.int64)
        atoms = np.zeros(len(names), np.int64)
        for prototype in self.metadata["prototypes"]:
            i = index[prototype["ingredient"]]
            copies[i] += prototype["instances"]
            atoms[i] += prototype["instances"] * prototype["atoms"]
        return names, copies, atoms

    def colours(self, page, level, colouring="ELEMENT"):
        """
        Colour of each point of one page and level.

        An atom takes its scheme's colour, or its chain group's colour of the user's; a coarse
        point (a cluster) takes, by the MAJORITY rule, the colour most of its shown atoms
        have (ties go to its representative atom's), by the MEAN rule their mean colour in
        linear light as they are seen: each atom counts by :data:`SEEN_FLOOR` plus the share
        of it seen from outside its page (the file's ``visibility``; equally in files built
        before it), so that a cluster shows the colour of its surface rather than of the
        atoms buried under it; by B-factor, the colour of its shown atoms' mean B-factor,
        counted the same way (where most of them are not in a colour of the user's). A point
        is hidden (alpha 0) when most of its atoms are in hidden chain groups.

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
        fields = self._lod.atom_fields(int(self.stored_page[page]))
        chain = self._file_chains(page, fields["chain"])
        fields = dict(fields, chain=chain)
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
        seen = None if "visibility" not in fields else (
            SEEN_FLOOR + fields["visibility"][kept] / 255.0)
        preferred = atom_words[self._lod.representative_atoms(int(self.stored_page[page]),
                                                              level)]
        if scheme == "BFACTOR":
            words = self._bfactor_clusters(fields["b_factor"], own, cluster, kept, n_points,
                                           preferred, seen)
        elif colouring.coarse == "MEAN":
            words = palette.mean_colours(atom_words[kept], cluster[kept], n_points, seen)
        else:
            words = palette.majority_colours(atom_words[kept], cluster[kept], n_points,
                                             preferred)
        if shown is None:
            return words
        # shown where at least half of its atoms are
        counted = np.bincount(cluster, minlength=n_points)
        visible = 2 * np.bincount(cluster[shown], minlength=n_points) >= counted
        return np.where(visible, words, np.uint32(0))

    def hidden_pages(self, chains):
        """
        The pages of copies whose chains are all hidden by `chains` (a
        :class:`~.colouring.ChainStyle`): a hidden ingredient's or chain's copies, which a
        frame leaves out before it plans them.

        Returns
        -------
        ndarray, dtype=bool, shape=(n_pages,) or None
            None where nothing is hidden, or the file is flattened (its pages mix chains:
            their hidden points are left out when drawn).
        """
        hidden_chain, _ = self._chain_style_tables(chains)
        if hidden_chain is None or self._instance_chains is None:
            return None
        chains_of, start = self._instance_chains
        shown = np.add.reduceat(~hidden_chain[chains_of], start) if len(chains_of) else (
            np.zeros(0, np.int64))
        # an instance without chains cannot be reduced: reduceat repeats its neighbour's
        empty = np.diff(np.append(start, len(chains_of))) == 0
        hidden_instance = (shown == 0) & ~empty
        return hidden_instance[self.page_instance]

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
            stored = int(self.stored_page[page])
            self._page_chains[page] = np.unique(
                self._file_chains(page, self._lod.atom_fields(stored)["chain"]))
        return bool(np.isin(self._page_chains[page], chains).any())

    def _file_chains(self, page, chain):
        """The file's chain (index into ``chain_names``) of each of `page`'s atoms, whose
        stored `chain` indexes their prototype's chains in an instanced file."""
        if self._instance_chains is None:
            return chain
        chains, start = self._instance_chains
        return chains[start[self.page_instance[page]] + chain.astype(np.int64)]

    def _scheme_words(self, fields, scheme):
        """Each atom's colour by a categorical scheme; uint32, (n_atoms,)."""
        if scheme == "ELEMENT":
            return self._element_colours[fields["element"]]
        if scheme == "CHAIN":
            return palette.chain_colours(fields["chain"])
        if scheme == "INGREDIENT":  # the Chain palette, by the chain's group
            return palette.chain_colours(self.chain_groups[1][fields["chain"]])
        if scheme == "RESIDUE":
            return self._residue_colours[fields["residue_name"]]
        return palette.entity_colours(fields["entity"])

    def _bfactor_clusters(self, b_factor, own, cluster, kept, n_points, preferred, seen=None):
        """By B-factor, the colour of each cluster's mean B-factor over its shown atoms
        (each counted by `seen`, float (shown atoms,), or equally), or, where most of those
        are in a colour of the user's, the most frequent of those."""
        b_factor, cluster_kept = b_factor[kept].astype(np.float64), cluster[kept]
        free = np.ones(len(cluster_kept), bool) if own is None else own[kept] == 0
        weight = np.ones(len(cluster_kept)) if seen is None else seen
        count = np.bincount(cluster_kept[free], weight[free], minlength=n_points)
        total = np.bincount(cluster_kept[free], b_factor[free] * weight[free],
                            minlength=n_points)
        low, high = self.bfactor_range
        words = palette.bfactor_colours(total / np.where(count > 0, count, 1), low, high)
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


def _counted(n, noun, plural=None):
    return f"{n:,} {noun if n == 1 else plural or noun + 's'}"

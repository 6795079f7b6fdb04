"""
Building a ``.lod`` file from atoms held in memory: divide them into pages, cluster each page
(:mod:`.clustering`), write. An assembly read as instances (:class:`.structure.Instances`) is
built the same way, each prototype's pages once, with the table of its copies.

Results are collected in page order, so the file depends neither on the number of workers nor
on where the pages were clustered; the out-of-core build (:mod:`.outofcore`) writes the same
file from the same atoms.
"""

from contextlib import closing

import numpy as np

from .clustering import clustered_pages
from .instancing import placed_bounds
from .lodfile import (ATOM_FIELDS, INSTANCE_DTYPE, OPTIONAL_ATOM_FIELDS, VERSION_INSTANCED,
                      VISIBILITY_CRC, LodWriter, atom_fields_crc, instance_table_crc)
from .lodparts import (N_LEVELS, READ_OPTIONAL_FIELDS, b_factor_table, check_positions,
                       displacement_section, entity_table, file_metadata, page_summary,
                       page_table, visibility_crc, visibility_table)
from .octree import build_pages
from .pointcode import unpack_points
from .structure import Atoms

__all__ = ["build_from_atoms", "build_instanced", "PagesInMemory"]


def build_from_atoms(atoms, output, source, options, progress=None, read=None):
    """
    Build the ``.lod`` file `output` from :class:`.structure.Atoms`.

    Parameters
    ----------
    atoms : Atoms
    output : str or Path
    source : dict
        The file's ``source`` metadata (``path``, ``sha256``, ...).
    options : BuildOptions
    progress : callable, optional
        Called as ``progress(stage, done, total)`` while the build runs.
    read : ReadReport, optional
        What reading the atoms found (the ``altloc`` and ``assembly_name`` metadata); None for
        atoms not read from a file.

    Returns
    -------
    dict
        The metadata written to the file.
    """
    check_positions(atoms.position, source.get("name") or output)
    report = progress or (lambda stage, done, total: None)
    report("dividing into pages", 0, 1)
    order, page_starts, page_depth = build_pages(atoms.position, options.max_atoms_per_page)
    return _build(output, atoms.take(order), page_starts, page_depth, source, options, report,
                  read)


def build_instanced(instances, output, source, options, progress=None, read=None):
    """
    Build an instanced ``.lod`` file from :class:`.structure.Instances`: each prototype's
    pages and levels once, its pages after those of the prototypes before it, and the
    instance table (a prototype and a transform per copy, :data:`.lodfile.INSTANCE_DTYPE`)
    with each instance's chains. The stored atoms' ``chain`` indexes their prototype's chains
    (the metadata's ``prototypes[p].chains``); ``chain_names`` are the assembly's, as a
    flattened build names them. Parameters as for :func:`build_from_atoms`.
    """
    for prototype in instances.prototypes:
        check_positions(prototype.position, source.get("name") or output)
    report = progress or (lambda stage, done, total: None)
    report("dividing into pages", 0, 1)
    paged, starts, depths, page_ranges = [], [0], [], []
    for prototype in instances.prototypes:
        order, page_starts, page_depth = build_pages(prototype.position,
                                                     options.max_atoms_per_page)
        paged.append(prototype.take(order))
        page_ranges.append([len(depths), len(depths) + len(page_depth)])
        starts.extend((starts[-1] + page_starts[1:]).tolist())
        depths.extend(page_depth.tolist())

    def copies(metadata, pages):
        """The instance table's sections, and the metadata that describes it."""
        records = np.zeros(len(instances), INSTANCE_DTYPE)
        chains = instances.chains.astype("<u4")
        records["prototype"] = instances.prototype
        records["transform"][:, :, :3] = instances.rotation
        records["transform"][:, :, 3] = instances.translation
        # the atoms' bounds: a prototype's coarse spheres reach beyond the copies around it
        low, high = placed_bounds([_atom_spheres(pages[first:end])
                                   for first, end in page_ranges], records)
        metadata.update(
            version=VERSION_INSTANCED,
            chain_names=list(instances.chain_names),
            bounds={"min": low.tolist(), "max": high.tolist()},
            prototypes=[{"pages": pages_of, "atoms": len(prototype),
                         "chains": list(prototype.chain_names),
                         "instances": int((instances.prototype == p).sum()),
                         **_ingredient(instances.ingredients, p)}
                        for p, (prototype, pages_of) in enumerate(zip(paged, page_ranges))],
            instances={"count": len(instances), "atoms": instances.atoms,
                       "crc": instance_table_crc(records, chains)})
        return {"instances": records, "instance_chains": chains}

    return _build(output, _concatenated(paged), np.array(starts, np.int64),
                  np.array(depths, np.uint8), source, options, report, read, copies)


def _build(output, atoms, page_starts, page_depth, source, options, report, read,
           extra_sections=None):
    """
    Cluster the pages of `atoms` (in page order, page ``i`` from ``page_starts[i]``, at
    octree depth ``page_depth[i]``) and write the file.

    `extra_sections`, optional: ``extra_sections(metadata, pages)`` adds to the metadata
    what the sections it returns (name -> array) need, given the clustered pages.
    """
    pages = _clustered(atoms, page_starts, options, report, output)
    report("writing", 0, 1)
    # the visibility comes from the pages' clustering, the other fields from the atoms
    fields = dict(_atom_fields(atoms),
                  visibility=np.concatenate([page["visibility"] for page in pages]))
    summaries = [page_summary(page) for page in pages]
    table = page_table(summaries, page_depth, _atom_crcs(fields, page_starts))
    displacement, displacement_table = displacement_section(summaries)
    visibility_crcs = np.array([visibility_crc(page["visibility"]) for page in pages], "<u4")
    metadata = file_metadata(len(atoms), dict(_atom_tables(atoms),
                                              visibility=visibility_table(visibility_crcs)),
                             table, source, options, read)
    metadata["displacement"] = displacement_table
    extra = {} if extra_sections is None else extra_sections(metadata, pages)
    _write(output, table, pages, fields, metadata,
           {VISIBILITY_CRC: visibility_crcs, "displacement": displacement, **extra})
    report("done", 1, 1)
    return metadata


def _ingredient(ingredients, prototype):
    """The metadata of an ensemble's prototype: its ``model`` and ``ingredient`` (name);
    nothing for other assemblies (`ingredients` None, :attr:`.structure.Instances.ingredients`)."""
    if ingredients is None:
        return {}
    model, name = ingredients[prototype]
    return {"model": model, "ingredient": name}


def _concatenated(atoms):
    """One :class:`.structure.Atoms` of several that share their tables (the prototypes of
    one model); the chain table is the first's (each keeps its own chain indices)."""
    first = atoms[0]

    def joined(name):
        values = [getattr(a, name) for a in atoms]
        return None if values[0] is None else np.concatenate(values)

    return Atoms(*(joined(name) for name in ("position", "radius", "element", "chain",
                                              "residue")),
                 first.element_symbols, first.chain_names, joined("residue_name"),
                 first.residue_names, joined("entity"), first.entities, joined("b_factor"))


class PagesInMemory:
    """
    The atoms of a build's pages, held in memory: what the clustering reads a page from.

    `position` (float32, (n, 3), Å) and `radius` (float32, (n,), Å) are the atoms in page
    order; page ``i`` is ``page_starts[i]:page_starts[i + 1]``. The out-of-core build reads
    its pages from files instead (:class:`.outofcore.PagedAtoms`), through the same member.
    """

    def __init__(self, position, radius, page_starts):
        self.position, self.radius, self.page_starts = position, radius, page_starts

    def page_atoms(self, index):
        """Positions (float32, (k, 3), Å) and radii (float32, (k,), Å) of page `index`."""
        start, stop = self.page_starts[index], self.page_starts[index + 1]
        return self.position[start:stop], self.radius[start:stop]


def _clustered(atoms, page_starts, options, report, output):
    """The :func:`.lodparts.pack_page` result of every page, in page order
    (:func:`.clustering.clustered_pages`)."""
    results = [None] * (len(page_starts) - 1)
    pages = PagesInMemory(atoms.position, atoms.radius, page_starts)
    with closing(clustered_pages(pages, page_starts, options, report, output)) as clustered:
        for index, result in clustered:
            results[index] = result
    return results


def _atom_crcs(fields, page_starts):
    """The CRC of each page's atom fields (:func:`.lodfile.atom_fields_crc`) of `fields`
    (:func:`_atom_fields`, in page order); uint32, (pages,)."""
    return np.array([atom_fields_crc({name: values[start:stop]
                                      for name, values in fields.items()})
                     for start, stop in zip(page_starts[:-1], page_starts[1:])], np.uint32)


def _atom_fields(atoms):
    """The per-atom sections of `atoms`: those of :data:`.lodfile.ATOM_FIELDS` and the
    optional ones the atoms have (residue names, entities, B-factors; the visibility is the
    clustering's)."""
    return {name: getattr(atoms, name).astype(dtype) for name, dtype in
            (*ATOM_FIELDS.items(), *((n, OPTIONAL_ATOM_FIELDS[n]) for n in READ_OPTIONAL_FIELDS))
            if getattr(atoms, name) is not None}


def _atom_tables(atoms):
    """The metadata's tables of what atom fields index: ``element_symbols``,
    ``chain_names`` and those of the optional fields the atoms have
    (:data:`.lodfile.OPTIONAL_TABLES`): residue names, entities, and the B-factors' range
    and 5th and 95th percentiles (Å², what the B-factor colours span)."""
    tables = {"element_symbols": list(atoms.element_symbols),
              "chain_names": list(atoms.chain_names)}
    if atoms.residue_name is not None:
        tables["residue_names"] = list(atoms.residue_names)
    if atoms.entity is not None:
        tables["entities"] = entity_table(atoms.entities)
    if atoms.b_factor is not None:
        p5, p95 = np.percentile(atoms.b_factor, [5, 95])
        tables["b_factor"] = b_factor_table(p5, p95, atoms.b_factor.min(), atoms.b_factor.max())
    return tables


def _write(output, table, pages, fields, metadata, extra_sections):
    """Write the file (atomically, :class:`.lodfile.LodWriter`): the page table, each level's
    points and representative atoms, the atom `fields`, `extra_sections`, the metadata."""
    with LodWriter(output) as writer:
        writer.write_section("pages", table)
        for level in range(N_LEVELS):
            writer.write_section(f"points_{level}", np.concatenate(
                [page["points"][level] for page in pages]))
            writer.write_section(f"atom_{level}", np.concatenate(
                [page["atom"][level] for page in pages]))
        for name, values in fields.items():
            writer.write_section(name, values)
        for name, values in extra_sections.items():
            writer.write_section(name, values)
        writer.finish(metadata)


def _atom_spheres(pages):
    """The centres (Å, (m, 3)) and radii (Å, (m,)) of the atoms of clustered pages
    (:func:`.lodparts.pack_page` results), as they are drawn."""
    spheres = [unpack_points(page["points"][0])[:2] for page in pages]
    return (np.concatenate([centre for centre, _ in spheres]),
            np.concatenate([radius for _, radius in spheres]))

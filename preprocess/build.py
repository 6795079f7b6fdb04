"""
Building a ``.lod`` file from a structure file: read, divide into pages, cluster each page,
write.

Pages are clustered independently, so they are spread over worker processes; results are
collected in page order, so the file does not depend on the number of workers.
"""

import hashlib
import zlib
from contextlib import closing
from pathlib import Path

import numpy as np

from . import __version__
from .errors import InputError
from .formats import MAX_COORDINATE
from .levels import CUTOFFS, DEFAULT_RADIUS_RULE, METHODS, RADIUS_RULES, page_levels
from .instancing import placed_bounds, round_outward
from .lodfile import (ATOM_FIELDS, INSTANCE_DTYPE, OPTIONAL_ATOM_FIELDS, VERSION_FLAT,
                      VERSION_INSTANCED, LodWriter, atom_fields_crc, instance_table_crc,
                      page_dtype, page_level_crc)
from .octree import MAX_ATOMS_PER_PAGE, build_pages
from .pointcode import RADIUS_MAX, RADIUS_MIN, pack_points, unpack_points
from .structure import MAX_ASSEMBLY_ATOMS, Atoms, read_instances, read_structure
from .workers import supervised_pages

__all__ = ["DEFAULT_METHOD", "DEFAULT_RADIUS_RULE", "build_lod", "build_lod_from_atoms",
           "build_instanced_lod"]

#: Linkage used unless asked otherwise; chosen from `make bench-preprocess` (docs/benchmarks.md).
DEFAULT_METHOD = "centroid"
N_LEVELS = len(CUTOFFS) + 2


def build_lod(source, output, assembly=None, model=1, max_atoms_per_page=MAX_ATOMS_PER_PAGE,
              method=DEFAULT_METHOD, jobs=1, progress=None, max_atoms=MAX_ASSEMBLY_ATOMS,
              altloc="first", radius_rule=DEFAULT_RADIUS_RULE, scheduler=None, flatten=False,
              memory_limit=None):
    """
    Build the ``.lod`` file `output` from the structure file `source`.

    An assembly is stored as instances (:func:`build_instanced_lod`): what its operators copy
    once, and a transform per copy; `flatten` stores every copy's atoms instead. With
    `memory_limit`, the deposited model of an mmCIF file is read in chunks and built out of
    core (:mod:`.outofcore`), into the same file.

    Parameters
    ----------
    source, output : str or Path
    assembly : str, optional
        Biological assembly to expand; the deposited model when omitted.
    model : int
    max_atoms_per_page : int
        1 .. 32768.
    method : str
        Linkage, one of :data:`.levels.METHODS`.
    jobs : int
        Worker processes for clustering (the workers of the cluster when `scheduler` is
        ``"local"``; unused for the address of a running cluster).
    scheduler : str, optional
        Cluster the pages on ``dask.distributed`` (:mod:`.distributed`): ``"local"`` starts
        a ``LocalCluster`` of `jobs` workers, ``"tcp://HOST:PORT"`` uses a running cluster.
        None clusters in local processes. The file is the same byte for byte either way.
    progress : callable, optional
        Called as ``progress(stage, done, total)`` while the build runs.
    max_atoms : int
        The most atoms `assembly` may expand to (refused before its copies are made); for an
        instanced build, the most atoms its prototypes may hold.
    altloc : {"first", "occupancy", "all"}
        Atoms at alternate locations: the first location of each residue, the one of highest
        occupancy in each residue, or every location as an atom of its own. What it did is
        stored as the ``altloc`` metadata (counted in the model, before `assembly` copies it).
    radius_rule : str
        How a coarse point's radius follows from its atoms, one of
        :data:`.levels.RADIUS_RULES`; stored as the ``parameters.radius_rule`` metadata.
    flatten : bool
        Store every copy of `assembly` as atoms of its own (the file of molod before 0.4).
    memory_limit : int, optional
        Bytes of memory the build may hold (:func:`.outofcore.in_core_atoms_for`); None
        builds in memory.

    Returns
    -------
    dict
        The metadata written to the file.
    """
    _check_parameters(max_atoms_per_page, method, jobs, radius_rule)
    source = Path(source)
    if memory_limit is not None:
        return _build_out_of_core(source, output, assembly, model, max_atoms_per_page, method,
                                  jobs, progress, altloc, radius_rule, scheduler, memory_limit)
    _check_scheduler(scheduler)
    report = progress or (lambda stage, done, total: None)
    report("reading", 0, 1)
    instanced = assembly is not None and not flatten
    if instanced:
        atoms, read = read_instances(source, assembly, model, max_atoms, altloc)
    else:
        atoms, read = read_structure(source, assembly, model, max_atoms, altloc,
                                     return_report=True)
    build = build_instanced_lod if instanced else build_lod_from_atoms
    return build(atoms, output, _described(source), assembly, model, max_atoms_per_page, method,
                 jobs, progress, read.altlocs.as_dict(), read.assembly_name, radius_rule,
                 scheduler)


def _build_out_of_core(source, output, assembly, model, max_atoms_per_page, method, jobs,
                       progress, altloc, radius_rule, scheduler, memory_limit):
    """:func:`build_lod` with `memory_limit`: the deposited model of an mmCIF file, read in
    chunks (:class:`.formats.cif_chunks.CIFChunks`) and built out of core."""
    from .formats import structure_format
    from .formats.cif_chunks import CIFChunks
    from .outofcore import build_lod_out_of_core, in_core_atoms_for

    if assembly is not None:
        raise InputError(f"{source}: --memory-limit builds the deposited model; an assembly "
                         "is stored as instances, which need little memory: build it without "
                         "--memory-limit")
    format = structure_format(source)
    if format != "mmCIF":
        raise InputError(f"{source}: --memory-limit reads mmCIF files (.cif, .mmcif, "
                         f"optionally .gz) in chunks, not {format}: convert it, or build "
                         "without --memory-limit")
    in_core_atoms = in_core_atoms_for(memory_limit, jobs)
    report = progress or (lambda stage, done, total: None)
    report("reading", 0, 1)
    reader = CIFChunks(source, model, altloc, report)
    return build_lod_out_of_core(
        reader.chunks(), output, _described(source), in_core_atoms, None, model,
        max_atoms_per_page, method, jobs, progress, lambda: reader.altlocs.as_dict(), "",
        radius_rule, scheduler, reader.table_order)


def _described(source):
    """The ``source`` metadata of a structure file."""
    return {"path": str(source.resolve()), "name": source.name, "bytes": source.stat().st_size,
            "sha256": file_sha256(source)}


def build_lod_from_atoms(atoms, output, source, assembly=None, model=1,
                         max_atoms_per_page=MAX_ATOMS_PER_PAGE, method=DEFAULT_METHOD, jobs=1,
                         progress=None, altloc=None, assembly_name="",
                         radius_rule=DEFAULT_RADIUS_RULE, scheduler=None):
    """
    Build a ``.lod`` file from :class:`.structure.Atoms` already in memory.

    `source` is the dict stored as the file's ``source`` metadata (``path``, ``sha256``, ...);
    `altloc`, the ``altloc`` one (:meth:`.structure.AltLocations.as_dict`; None for atoms
    not read from a file); `assembly_name`, the file's description of `assembly`. Other
    parameters as for :func:`build_lod`.
    """
    _check_parameters(max_atoms_per_page, method, jobs, radius_rule)
    _check_positions(atoms.position, source.get("name") or output)
    report = progress or (lambda stage, done, total: None)
    report("dividing into pages", 0, 1)
    order, page_starts, page_depth = build_pages(atoms.position, max_atoms_per_page)
    atoms = atoms.take(order)
    pages = _cluster_pages(atoms, page_starts, method, radius_rule, jobs, report, scheduler,
                           output)
    report("writing", 0, 1)
    fields = _atom_fields(atoms)
    table = _page_table([_page_summary(page) for page in pages], page_depth,
                        _atom_crcs(fields, page_starts))
    metadata = _metadata(len(atoms), _atom_tables(atoms), table, source, assembly,
                         assembly_name, model, max_atoms_per_page, method, altloc, radius_rule)
    metadata["bounds"] = _bounds(table["level_box_min"][:, 0], table["level_box_max"][:, 0])
    _write(output, table, pages, fields, metadata)
    report("done", 1, 1)
    return metadata


def build_instanced_lod(instances, output, source, assembly=None, model=1,
                        max_atoms_per_page=MAX_ATOMS_PER_PAGE, method=DEFAULT_METHOD, jobs=1,
                        progress=None, altloc=None, assembly_name="",
                        radius_rule=DEFAULT_RADIUS_RULE, scheduler=None):
    """
    Build an instanced ``.lod`` file from :class:`.structure.Instances`: each prototype's
    pages and levels once, its pages after those of the prototypes before it, and the
    instance table (a prototype and a transform per copy, :data:`.lodfile.INSTANCE_DTYPE`)
    with each instance's chains. The stored atoms' ``chain`` indexes their prototype's chains
    (the metadata's ``prototypes[p].chains``); ``chain_names`` are the assembly's, as a
    flattened build names them. Parameters as for :func:`build_lod_from_atoms`.
    """
    _check_parameters(max_atoms_per_page, method, jobs, radius_rule)
    for prototype in instances.prototypes:
        _check_positions(prototype.position, source.get("name") or output)
    report = progress or (lambda stage, done, total: None)
    report("dividing into pages", 0, 1)
    paged, starts, depths, page_ranges = [], [0], [], []
    for prototype in instances.prototypes:
        order, page_starts, page_depth = build_pages(prototype.position, max_atoms_per_page)
        paged.append(prototype.take(order))
        page_ranges.append([len(depths), len(depths) + len(page_depth)])
        starts.extend((starts[-1] + page_starts[1:]).tolist())
        depths.extend(page_depth.tolist())
    atoms = _concatenated(paged)
    page_starts, page_depth = np.array(starts, np.int64), np.array(depths, np.uint8)
    pages = _cluster_pages(atoms, page_starts, method, radius_rule, jobs, report, scheduler,
                           output)
    report("writing", 0, 1)
    fields = _atom_fields(atoms)
    table = _page_table([_page_summary(page) for page in pages], page_depth,
                        _atom_crcs(fields, page_starts))
    metadata = _metadata(len(atoms), _atom_tables(atoms), table, source, assembly,
                         assembly_name, model, max_atoms_per_page, method, altloc, radius_rule)
    records, chains = np.zeros(len(instances), INSTANCE_DTYPE), instances.chains.astype("<u4")
    records["prototype"] = instances.prototype
    records["transform"][:, :, :3] = instances.rotation
    records["transform"][:, :, 3] = instances.translation
    # the atoms' bounds: a prototype's coarse spheres reach beyond the copies around it
    low, high = placed_bounds([_atom_spheres(pages[first:end]) for first, end in page_ranges],
                              records)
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
    _write(output, table, pages, fields, metadata,
           {"instances": records, "instance_chains": chains})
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


def _page_table(pages, page_depth, atom_crc):
    """The page table (:func:`.lodfile.page_dtype`) of clustered pages: `pages` are their
    :func:`_page_summary`, `page_depth` their octree depths and `atom_crc` the CRC of each
    page's atom fields (:func:`_atom_crcs`)."""
    table = np.zeros(len(pages), page_dtype(N_LEVELS))
    table["depth"] = page_depth
    counts = np.array([page["count"] for page in pages], np.int64).reshape(-1, N_LEVELS)
    table["count"] = counts
    table["offset"] = np.cumsum(counts, axis=0) - counts
    for name in _LEVEL_COLUMNS:
        table[name] = [page[name] for page in pages]
    table["box_min"] = table["level_box_min"].min(axis=1)
    table["box_max"] = table["level_box_max"].max(axis=1)
    table["atom_crc"] = atom_crc
    return table


# What the page table keeps of a clustered page besides its point counts.
_LEVEL_COLUMNS = ("error_max", "error_mean", "crc", "level_box_min", "level_box_max")


def _page_summary(page):
    """What the page table needs of a :func:`_pack_page` result: the point count of each
    level and the per-level columns, without the points."""
    return {"count": [len(points) for points in page["points"]],
            **{name: page[name] for name in _LEVEL_COLUMNS}}


def _atom_crcs(fields, page_starts):
    """The CRC of each page's atom fields (:func:`.lodfile.atom_fields_crc`) of `fields`
    (:func:`_atom_fields`, in page order); uint32, (pages,)."""
    return np.array([atom_fields_crc({name: values[start:stop]
                                      for name, values in fields.items()})
                     for start, stop in zip(page_starts[:-1], page_starts[1:])], np.uint32)


def _atom_fields(atoms):
    """The per-atom sections of `atoms`: those of :data:`.lodfile.ATOM_FIELDS` and the
    optional ones the atoms have (residue names, entities, B-factors)."""
    return {name: getattr(atoms, name).astype(dtype) for name, dtype in
            (*ATOM_FIELDS.items(), *OPTIONAL_ATOM_FIELDS.items())
            if getattr(atoms, name) is not None}


def _write(output, table, pages, fields, metadata, extra_sections=None):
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
        for name, values in (extra_sections or {}).items():
            writer.write_section(name, values)
        writer.finish(metadata)


def _atom_spheres(pages):
    """The centres (Å, (m, 3)) and radii (Å, (m,)) of the atoms of clustered pages
    (:func:`_pack_page` results), as they are drawn."""
    spheres = [unpack_points(page["points"][0])[:2] for page in pages]
    return (np.concatenate([centre for centre, _ in spheres]),
            np.concatenate([radius for _, radius in spheres]))


def _bounds(low, high):
    """The metadata's ``bounds`` of boxes (Å, (n, 3) each): those of the atoms' spheres
    (the pages' level-0 boxes), what a view is framed by."""
    return {"min": np.min(low, axis=0).tolist(), "max": np.max(high, axis=0).tolist()}


def file_sha256(path):
    """SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_parameters(max_atoms_per_page, method, jobs, radius_rule=DEFAULT_RADIUS_RULE):
    if not 1 <= max_atoms_per_page <= MAX_ATOMS_PER_PAGE:
        raise InputError(
            f"--max-atoms-per-page must lie in 1..{MAX_ATOMS_PER_PAGE} (got {max_atoms_per_page}):"
            " parent ids have 15 bits")
    if method not in METHODS:
        raise InputError(f"unknown clustering method '{method}' (choose from {', '.join(METHODS)})")
    if radius_rule not in RADIUS_RULES:
        raise InputError(f"unknown radius rule '{radius_rule}' "
                         f"(choose from {', '.join(RADIUS_RULES)})")
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1 (got {jobs})")


def _check_positions(position, name, first=0):
    """Refuse atoms a ``.lod`` cannot hold: not finite, or beyond ±:data:`MAX_COORDINATE` Å.
    The readers name the first such atom of a file; atoms from a script are checked here,
    before anything is computed or written. `first` is the index of the first of them
    (a chunk's place in the whole)."""
    outside = ~(np.abs(position) <= MAX_COORDINATE).all(axis=1)  # NaN compares False
    if outside.any():
        raise InputError(f"{name}: {int(outside.sum())} atom(s) not finite or beyond "
                         f"±{MAX_COORDINATE:g} Å (first: atom "
                         f"{first + int(np.flatnonzero(outside)[0])})")


def _check_scheduler(scheduler):
    """Connect to the Dask `scheduler` (when one is given) before anything is read, which
    may take minutes (:func:`.distributed.check_scheduler`)."""
    if scheduler is not None:
        # imported only here: the add-on and the plain build never need dask
        from .distributed import check_scheduler

        check_scheduler(scheduler)


class PagesInMemory:
    """
    The atoms of a build's pages, held in memory: what the clustering reads a page from.

    `position` (float32, (n, 3), Å) and `radius` (float32, (n,), Å) are the atoms in page
    order; page ``i`` is ``page_starts[i]:page_starts[i + 1]``. The out-of-core build reads
    its pages from files instead (:class:`.outofcore.PagedAtoms`), through the same two
    members.
    """

    def __init__(self, position, radius, page_starts):
        self.position, self.radius, self.page_starts = position, radius, page_starts

    def page_atoms(self, index):
        """Positions (float32, (k, 3), Å) and radii (float32, (k,), Å) of page `index`."""
        start, stop = self.page_starts[index], self.page_starts[index + 1]
        return self.position[start:stop], self.radius[start:stop]


# Inputs of the worker processes, set before they fork so that they share them.
_WORK = {}


def _cluster_pages(atoms, page_starts, method, radius_rule, jobs, report, scheduler, output):
    """The :func:`_pack_page` result of every page, in page order (see
    :func:`clustered_pages`)."""
    results = [None] * (len(page_starts) - 1)
    pages = PagesInMemory(atoms.position, atoms.radius, page_starts)
    with closing(clustered_pages(pages, page_starts, method, radius_rule, jobs, report,
                                 scheduler, output)) as clustered:
        for index, result in clustered:
            results[index] = result
    return results


def clustered_pages(pages, page_starts, method, radius_rule, jobs, report, scheduler, output):
    """
    Cluster every page, in `jobs` local processes (:func:`.workers.supervised_pages`) or,
    when `scheduler` is given, on Dask (:mod:`.distributed`), and yield
    ``(index, packed levels)`` (:func:`_pack_page`) as each page is done, in no particular
    order.

    `pages` gives a page's atoms (:class:`PagesInMemory` or :class:`.outofcore.PagedAtoms`);
    `page_starts` (int, (pages + 1,)) are their offsets, which order the work; `output` is
    the file being built, as an error names it.
    """
    n_pages = len(page_starts) - 1
    # Largest pages first keeps both workers busy to the end; results are put back in order.
    schedule = np.argsort(-np.diff(page_starts), kind="stable")
    if scheduler is not None:
        # imported only here: the add-on and the plain build never need dask
        from .distributed import cluster_pages_on_dask

        yield from cluster_pages_on_dask(pages, schedule, method, radius_rule, scheduler, jobs,
                                         report)
        return
    _WORK.update(pages=pages, method=method, radius_rule=radius_rule)
    try:
        clustered = (((index, _page_result(index)) for index in schedule)
                     if jobs == 1 or n_pages == 1 else
                     supervised_pages(_page_result, schedule.tolist(), jobs, output))
        with closing(clustered):
            for done, (index, result) in enumerate(clustered, 1):
                report("clustering pages", done, n_pages)
                yield index, result
    finally:
        _WORK.clear()


def _page_result(index):
    """The levels of page `index` packed as they are stored, from :data:`_WORK`."""
    position, radius = _WORK["pages"].page_atoms(index)
    return _pack_page(position, radius, _WORK["method"], _WORK["radius_rule"])


def _pack_page(page_position, page_radius, method, radius_rule):
    """
    Levels of one page, packed as they are stored: a dict of per-level lists (``points``,
    ``atom``, ``crc``, ``level_box_min``, ``level_box_max``, ``error_max``, ``error_mean``).

    `page_position` (float32, shape (n, 3), Å) and `page_radius` (float32, shape (n,), Å)
    are the page's atoms; the local workers and the Dask tasks both call this, so that the
    file does not depend on where a page was clustered.
    """
    levels = page_levels(page_position, page_radius, method, radius_rule=radius_rule)
    points, atom, crc, box_min, box_max = [], [], [], [], []
    for number, level in enumerate(levels):
        # level 0 keeps the atoms' own float32 coordinates bit for bit
        position = page_position if number == 0 else level.position
        packed = pack_points(position, level.radius, level.parent, level.heir)
        drawn_position, drawn_radius, _, _ = unpack_points(packed)
        drawn_position = drawn_position.astype(np.float64)
        drawn_radius = drawn_radius.astype(np.float64)[:, None]
        box_min.append(round_outward((drawn_position - drawn_radius).min(axis=0), -np.inf))
        box_max.append(round_outward((drawn_position + drawn_radius).max(axis=0), np.inf))
        representative = level.atom.astype("<u2")
        points.append(packed)
        atom.append(representative)
        crc.append(page_level_crc(packed, representative))
    return {
        "points": points, "atom": atom, "crc": crc,
        "level_box_min": box_min, "level_box_max": box_max,
        "error_max": [level.error_max for level in levels],
        "error_mean": [level.error_mean for level in levels],
    }


def _metadata(n_atoms, atom_tables, table, source, assembly, assembly_name, model,
              max_atoms_per_page, method, altloc, radius_rule):
    """The file's metadata (without ``bounds``, the instanced build's entries and the
    section list): `atom_tables` as :func:`_atom_tables` gives them."""
    counts = table["count"].astype(np.int64)
    atom_counts = counts[:, 0]
    levels = []
    for level in range(N_LEVELS):
        levels.append({
            "level": level,
            "points": int(counts[:, level].sum()),
            "cutoff": None if level in (0, N_LEVELS - 1) else CUTOFFS[level - 1],
            "error_max": float(table["error_max"][:, level].max()),
            "error_mean": float(np.average(table["error_mean"][:, level], weights=atom_counts)),
        })
    return {
        "format": "molod-lod",
        "version": VERSION_FLAT,
        "created_by": f"molod preprocess {__version__}",
        "source": source,
        "assembly": assembly,
        "assembly_name": assembly_name,
        "model": model,
        "altloc": altloc,
        "parameters": {
            "max_atoms_per_page": max_atoms_per_page,
            "method": method,
            "cutoffs": list(CUTOFFS),
            # files without it were built with thesis eq. 3.2 (molod preprocess < 0.3)
            "radius_rule": radius_rule,
            "radius_code": {"scale": "log", "min": RADIUS_MIN, "max": RADIUS_MAX, "bits": 16},
        },
        "atoms": n_atoms,
        "pages": len(table),
        "levels": levels,
        **atom_tables,
        "pages_crc": zlib.crc32(table.tobytes()),
    }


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


def entity_table(entities):
    """The metadata's ``entities``: (id, description) pairs as dicts."""
    return [{"id": str(entity_id), "description": str(description)}
            for entity_id, description in entities]


def b_factor_table(p5, p95, low, high):
    """The metadata's ``b_factor``: 5th and 95th percentiles, least and greatest (Å²)."""
    return {"p5": float(p5), "p95": float(p95), "min": float(low), "max": float(high)}

"""
Building a ``.lod`` file out of core (``build --memory-limit``): the atoms come in chunks and
go to files, the octree divides them through files, the pages are clustered from files and
the ``.lod`` is written from them, so that the build's memory is bounded by a setting, not
by the number of atoms.

The stages, all in a spill folder beside the output (``.NAME.PID.TOKEN.spill``, held by the
build while it runs and removed at the end whatever ends it, and by a later build where a
killed one left it: :mod:`.temporaries`):

1. Reading: each chunk (an :class:`.structure.Atoms` with tables of its own) is appended
   to one file of atom records (:func:`record_dtype`); its element, chain, residue-name and
   entity codes become codes of tables shared by all chunks.
2. Dividing into pages: a node of the octree (a file of records) of more than
   ``in_core_atoms`` atoms is split at the centre of its atoms' box into eight files, a
   chunk at a time; a smaller one is divided in memory by :func:`.octree.build_pages`. Both
   keep the atoms' order within an octant, as :func:`.octree.build_pages` does, so the
   pages, their order and their atoms are those of an in-memory build. Pages are appended
   to one file per atom field, in page order, with their final codes.
3. Clustering: each page's atoms are read from those files (:class:`PagedAtoms`) by the
   workers (by the client, for Dask), and each page's levels are appended to one file per
   level as they come back.
4. Writing: each section of the ``.lod`` is copied from those files, in page order, a part
   at a time (:meth:`.lodfile.LodWriter.write_section_chunks`).

Nothing is memory-mapped: the spill files are read with ``pread`` into memory that is freed
after each part, so what the build holds is what it computes with.

The file is the same, byte for byte, as :func:`.inmemory.build_from_atoms` makes from the
same atoms (tested).
"""

import os
from contextlib import ExitStack, closing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .clustering import check_scheduler, clustered_pages
from .errors import InputError
from .lodfile import (ATOM_FIELDS, OPTIONAL_ATOM_FIELDS, VISIBILITY_CRC, LodWriter,
                      atom_fields_crc)
from .lodparts import (N_LEVELS, READ_OPTIONAL_FIELDS, b_factor_table, check_positions,
                       displacement_section, entity_table, file_metadata, page_summary,
                       page_table, visibility_crc, visibility_table)
from .octree import build_pages
from .temporaries import Held, remove_stale_temporaries

__all__ = ["IN_CORE_BYTES_PER_ATOM", "BASE_BYTES", "WORKER_BYTES", "in_core_atoms_for",
           "record_dtype", "PagedAtoms", "build_from_chunks"]

#: Bytes per atom of dividing a node of the octree in memory: its records, the records in
#: page order, :func:`.octree.build_pages`' float64 copy of the positions, order and octants
#: (measured peak: docs/benchmarks.md, "Out-of-core build").
IN_CORE_BYTES_PER_ATOM = 160
#: What a build holds whatever its size: Python, numpy and fastcluster, the page table.
BASE_BYTES = 200 * 10**6
#: What each clustering worker holds: one page (at most 32,768 atoms) and its levels.
WORKER_BYTES = 100 * 10**6
#: The smallest node divided in memory (fewer atoms would make the build mostly file I/O).
MIN_IN_CORE_ATOMS = 1 << 20

# The tables of what atom codes index, and the record field of each.
_TABLES = {"element_symbols": "element", "chain_names": "chain",
           "residue_names": "residue_name", "entities": "entity"}


def in_core_atoms_for(memory_limit, jobs):
    """
    The largest node of the octree divided in memory within `memory_limit` bytes, with
    `jobs` clustering workers beside it.

    Raises
    ------
    InputError
        The limit leaves less than :data:`MIN_IN_CORE_ATOMS` atoms' room.
    """
    room = memory_limit - BASE_BYTES - jobs * WORKER_BYTES
    atoms = room // IN_CORE_BYTES_PER_ATOM
    if atoms < MIN_IN_CORE_ATOMS:
        least = BASE_BYTES + jobs * WORKER_BYTES + MIN_IN_CORE_ATOMS * IN_CORE_BYTES_PER_ATOM
        raise InputError(f"--memory-limit {memory_limit / 1e6:,.0f} MB is too small for a "
                         f"build with --jobs {jobs}: it needs at least {least / 1e6:,.0f} MB")
    return int(atoms)


def record_dtype():
    """
    One atom as the spill files hold it: position (3 × f4, Å), radius (f4, Å), element and
    chain codes, residue (i4), and the optional fields, present or not: residue name and
    entity codes and B-factor (f4, Å²). Codes are u4 until the tables are final.
    """
    return np.dtype([("position", "<f4", (3,)), ("radius", "<f4"), ("element", "<u4"),
                     ("chain", "<u4"), ("residue", "<i4"), ("residue_name", "<u4"),
                     ("entity", "<u4"), ("b_factor", "<f4")])


class PagedAtoms:
    """
    The atoms of an out-of-core build's pages, in the spill folder: what the clustering reads
    a page from (as :class:`.inmemory.PagesInMemory` holds them in memory).

    Each call opens the files, so that a forked worker reads through descriptors of its own.
    """

    def __init__(self, folder, page_starts):
        self.folder, self.page_starts = folder, page_starts

    def page_atoms(self, index):
        """Positions (float32, (k, 3), Å) and radii (float32, (k,), Å) of page `index`."""
        start, stop = int(self.page_starts[index]), int(self.page_starts[index + 1])
        return (_read_rows(self.folder / "paged.position", np.dtype("<f4"), (3,), start, stop),
                _read_rows(self.folder / "paged.radius", np.dtype("<f4"), (), start, stop))


@dataclass
class _Spilled:
    """What stage 1 left: the records' file, their count and box, the tables in the order
    the chunks brought their names, and which optional fields every chunk had."""

    path: object
    count: int = 0
    low: np.ndarray = field(default_factory=lambda: np.full(3, np.inf, np.float32))
    high: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf, np.float32))
    tables: dict = field(default_factory=lambda: {name: {} for name in _TABLES})
    present: dict = field(default_factory=lambda: dict.fromkeys(READ_OPTIONAL_FIELDS, True))


def build_from_chunks(chunks, output, source, in_core_atoms, options, progress=None, read=None,
                      table_order=None):
    """
    Build a ``.lod`` file from atoms that come in chunks, holding at most about
    `in_core_atoms` atoms in memory at a time (:func:`in_core_atoms_for` of a limit).

    Parameters
    ----------
    chunks : iterable of Atoms
        The atoms, a part at a time, each with tables (element symbols, chain names, residue
        names, entities) of its own; names that two chunks share are one. An optional field
        that some chunk lacks is left out of the file.
    in_core_atoms : int
        The most atoms of a node of the octree divided in memory; larger nodes are split
        through files.
    options : BuildOptions
    progress : callable, optional
        Called as ``progress(stage, done, total)`` while the build runs.
    read : callable, optional
        Gives the :class:`.structure.ReadReport` of the chunks once they are read (a reader
        counts the alternate locations as it reads); None for atoms not read from a file.
    table_order : dict, optional
        Table name (``element_symbols``, ``chain_names``, ``residue_names``, ``entities``)
        -> sort key of its entries; tables not named keep the order in which the chunks
        brought their entries.
    Others : as for :func:`.inmemory.build_from_atoms`.

    Returns
    -------
    dict
        The metadata written to the file.
    """
    check_scheduler(options.scheduler)
    report = progress or (lambda stage, done, total: None)
    output = Path(output)
    try:
        remove_stale_temporaries(output)
        spill = Held(output, folder=True)  # no other build's cleanup takes it while held
    except OSError as error:
        raise InputError(f"{output}: cannot write ({error.strerror})") from None
    folder = spill.path
    try:
        spilled = _spill(chunks, folder, source.get("name") or output)
        if spilled.count == 0:
            raise InputError(f"{source.get('name') or output}: contains no atoms")
        tables, codes = _final_tables(spilled, table_order or {})
        fields = [*ATOM_FIELDS, *(name for name in READ_OPTIONAL_FIELDS
                                  if spilled.present[name])]
        report("dividing into pages", 0, spilled.count)
        paging = _Paging(folder, fields, codes, report, spilled.count)
        with closing(paging):
            _divide(spilled, options.max_atoms_per_page,
                    max(in_core_atoms, options.max_atoms_per_page), paging)
        page_starts = np.array(paging.starts + [spilled.count], np.int64)
        summaries, spill_rows, visibility_crcs = _cluster(folder, page_starts, options, report,
                                                          output)
        report("writing", 0, 1)
        table = page_table(summaries, np.array(paging.depths, np.uint8),
                           np.array(paging.atom_crcs, np.uint32))
        if "b_factor" in fields:
            tables["b_factor"] = _b_factor_table(folder / "paged.b_factor", spilled.count)
        tables["visibility"] = visibility_table(visibility_crcs)
        fields.append("visibility")  # the last of the file's atom fields, as in memory
        metadata = file_metadata(spilled.count, tables, table, source, options,
                                 None if read is None else read())
        displacement, metadata["displacement"] = displacement_section(summaries)
        _write(output, folder, table, spill_rows, fields, spilled.count, metadata,
               {VISIBILITY_CRC: visibility_crcs, "displacement": displacement})
    except OSError as error:  # a full disk, a file that cannot be read: one line
        raise InputError(f"{output}: out-of-core build stopped: {error.strerror or error}"
                         f" ({error.filename or folder})") from None
    finally:
        spill.remove()
    report("done", 1, 1)
    return metadata


def _spill(chunks, folder, name):
    """Stage 1: append every chunk's atoms to ``folder/atoms`` as records, with codes of
    shared tables; each chunk's positions are checked (:func:`.lodparts.check_positions`),
    atoms named by their place in the whole."""
    spilled = _Spilled(folder / "atoms")
    dtype = record_dtype()
    with open(spilled.path, "wb") as file:
        for chunk in chunks:
            position = np.asarray(chunk.position, np.float32)
            check_positions(position, name, spilled.count)
            records = np.zeros(len(chunk), dtype)
            records["position"] = position
            records["radius"] = chunk.radius
            records["residue"] = chunk.residue
            for table, column in _TABLES.items():
                names = getattr(chunk, table)
                if names is None or getattr(chunk, column) is None:
                    continue
                known = spilled.tables[table]
                lookup = np.array([known.setdefault(_entry(entry), len(known))
                                   for entry in names], np.uint32)
                records[column] = lookup[getattr(chunk, column)]
            for optional in READ_OPTIONAL_FIELDS:
                present = getattr(chunk, optional) is not None
                spilled.present[optional] &= present
                if present and optional == "b_factor":
                    records["b_factor"] = chunk.b_factor
            if len(chunk):
                spilled.low = np.minimum(spilled.low, position.min(axis=0))
                spilled.high = np.maximum(spilled.high, position.max(axis=0))
            file.write(memoryview(records).cast("B"))
            spilled.count += len(chunk)
    return spilled


def _entry(entry):
    """A table entry as a key: a name, or an entity's (id, description)."""
    return tuple(entry) if isinstance(entry, (tuple, list)) else str(entry)


def _final_tables(spilled, table_order):
    """
    The metadata's tables (``element_symbols``, ``chain_names`` and the optional fields'
    names) and, for each record field of codes, the final code of each spilled code
    (int64 lookup), sorted by `table_order` where it names a table.

    Residue names and entities beyond two-byte codes are left out, as an in-memory build
    leaves them.
    """
    tables, codes = {}, {}
    for table, column in _TABLES.items():
        entries = list(spilled.tables[table])
        order = list(range(len(entries)))
        if table in table_order:
            order.sort(key=lambda index: table_order[table](entries[index]))
        lookup = np.empty(len(entries), np.int64)
        lookup[order] = np.arange(len(entries))
        codes[column] = lookup
        ordered = [entries[index] for index in order]
        if column in OPTIONAL_ATOM_FIELDS:
            if not spilled.present[column] or len(entries) > 1 << 16:
                spilled.present[column] = False
                continue
            tables[table] = entity_table(ordered) if table == "entities" else ordered
        else:
            tables[table] = ordered
    if len(tables["element_symbols"]) > 1 << 8:
        raise InputError(f"{len(tables['element_symbols'])} element symbols: a .lod holds at "
                         "most 256")
    return tables, codes


class _Paging:
    """Stage 2's output: the pages' atoms appended to one file per field (final codes, the
    ``.lod``'s dtypes), and each page's first atom, octree depth and atom-field CRC."""

    def __init__(self, folder, fields, codes, report, total):
        self.fields, self.codes, self.report, self.total = fields, codes, report, total
        self.starts, self.depths, self.atom_crcs = [], [], []
        self.placed = 0
        self._stack = ExitStack()
        self._files = {name: self._stack.enter_context(open(folder / f"paged.{name}", "wb"))
                       for name in ("position", "radius", *fields)}

    def add(self, records, page_starts, page_depth):
        """Append pages: `records` (in page order), the pages' offsets into them (with an
        exclusive stop) and their depths in the whole octree."""
        values = {"position": records["position"], "radius": records["radius"]}
        for name in self.fields:
            column = records[name]
            if name in self.codes:
                column = self.codes[name][column]
            values[name] = column.astype(_field_dtype(name))
        for name, file in self._files.items():
            file.write(memoryview(np.ascontiguousarray(values[name])).cast("B"))
        for start, stop, depth in zip(page_starts[:-1], page_starts[1:], page_depth):
            self.starts.append(self.placed + int(start))
            self.depths.append(int(depth))
            self.atom_crcs.append(atom_fields_crc({name: values[name][start:stop]
                                                   for name in self.fields}))
        self.placed += len(records)
        self.report("dividing into pages", self.placed, self.total)

    def close(self):
        self._stack.close()


def _field_dtype(name):
    return ATOM_FIELDS.get(name) or OPTIONAL_ATOM_FIELDS[name]


def _divide(spilled, max_atoms_per_page, in_core_atoms, paging):
    """
    Stage 2: divide the spilled atoms into pages as :func:`.octree.build_pages` does,
    depth first in octant order, nodes of more than `in_core_atoms` atoms through files.
    """
    dtype = record_dtype()
    chunk_atoms = max(in_core_atoms // 4, 1)
    # (file, atoms, box low, box high, depth); children pushed in reverse octant order
    stack = [(spilled.path, spilled.count, spilled.low, spilled.high, 0)]
    serial = 0
    while stack:
        path, count, low, high, depth = stack.pop()
        if count <= in_core_atoms:
            records = np.fromfile(path, dtype)
            order, page_starts, page_depth = build_pages(records["position"],
                                                         max_atoms_per_page)
            paging.add(records[order], page_starts, page_depth + depth)
        elif (low == high).all():
            # All atoms coincide: equal runs that share one place, as build_pages makes them.
            runs = -(-count // max_atoms_per_page)
            bounds = (np.arange(runs + 1) * count) // runs
            for start, stop in zip(bounds[:-1], bounds[1:]):
                records = _read_rows(path, dtype, (), int(start), int(stop))
                paging.add(records, np.array([0, stop - start]), [depth + 1])
        else:
            centre = (low.astype(np.float64) + high.astype(np.float64)) / 2
            children = []
            with ExitStack() as files:
                outputs = []
                for octant in range(8):
                    serial += 1
                    outputs.append(files.enter_context(open(path.with_name(f"node-{serial}"),
                                                            "wb")))
                    children.append([path.with_name(f"node-{serial}"), 0,
                                     np.full(3, np.inf, np.float32),
                                     np.full(3, -np.inf, np.float32), depth + 1])
                with open(path, "rb") as source:
                    while True:
                        records = np.fromfile(source, dtype, chunk_atoms)
                        if not len(records):
                            break
                        points = records["position"].astype(np.float64)
                        octant = ((points >= centre) * [1, 2, 4]).sum(axis=1)
                        for index in np.unique(octant):
                            part = records[octant == index]
                            outputs[index].write(memoryview(part).cast("B"))
                            child = children[index]
                            child[1] += len(part)
                            child[2] = np.minimum(child[2], part["position"].min(axis=0))
                            child[3] = np.maximum(child[3], part["position"].max(axis=0))
            for child in reversed(children):
                if child[1]:
                    stack.append(tuple(child))
                else:
                    child[0].unlink()
        path.unlink()


def _cluster(folder, page_starts, options, report, output):
    """
    Stage 3: cluster every page from the paged files, appending each page's points and
    representative atoms to ``level-L.points`` and ``level-L.atom`` as it comes back, and
    writing its atoms' visibility in page order to ``paged.visibility`` (`output`: the
    ``.lod``, as an error names it).

    Returns
    -------
    summaries : list of dict
        :func:`.lodparts.page_summary` of each page, in page order.
    spill_rows : ndarray, dtype=int64, shape=(pages, levels)
        The first row of each page's points in each level's files.
    visibility_crcs : ndarray, dtype=uint32, shape=(pages,)
        Each page's :func:`.lodparts.visibility_crc`.
    """
    n_pages = len(page_starts) - 1
    summaries = [None] * n_pages
    spill_rows = np.zeros((n_pages, N_LEVELS), np.int64)
    crcs = np.zeros(n_pages, "<u4")
    rows = np.zeros(N_LEVELS, np.int64)
    with ExitStack() as stack:
        points = [stack.enter_context(open(folder / f"level-{level}.points", "wb"))
                  for level in range(N_LEVELS)]
        atoms = [stack.enter_context(open(folder / f"level-{level}.atom", "wb"))
                 for level in range(N_LEVELS)]
        visibility = stack.enter_context(open(folder / "paged.visibility", "wb"))
        clustered = stack.enter_context(closing(clustered_pages(
            PagedAtoms(folder, page_starts), page_starts, options, report, output)))
        for index, page in clustered:
            summaries[index] = page_summary(page)
            spill_rows[index] = rows
            for level in range(N_LEVELS):
                points[level].write(memoryview(page["points"][level]).cast("B"))
                atoms[level].write(memoryview(page["atom"][level]).cast("B"))
                rows[level] += len(page["atom"][level])
            visibility.seek(int(page_starts[index]))  # pages may come back in any order
            visibility.write(memoryview(page["visibility"]).cast("B"))
            crcs[index] = visibility_crc(page["visibility"])
    return summaries, spill_rows, crcs


def _write(output, folder, table, spill_rows, fields, n_atoms, metadata, page_sections):
    """Stage 4: the ``.lod`` from the spill files, section by section in the order of
    :func:`.inmemory._write`, a page (or a chunk of atoms) at a time."""
    counts = table["count"].astype(np.int64)
    with LodWriter(output) as writer:
        writer.write_section("pages", table)
        for level in range(N_LEVELS):
            for name, dtype, row in (("points", np.dtype("<u4"), (4,)),
                                     ("atom", np.dtype("<u2"), ())):
                path = folder / f"level-{level}.{name}"
                parts = (_read_rows(path, dtype, row, first, first + count)
                         for first, count in zip(spill_rows[:, level], counts[:, level]))
                writer.write_section_chunks(f"{name}_{level}", dtype,
                                            (int(counts[:, level].sum()), *row), parts)
        for name in fields:
            dtype = _field_dtype(name)
            writer.write_section_chunks(name, dtype, (n_atoms,),
                                        _chunks(folder / f"paged.{name}", dtype, n_atoms))
        for name, values in page_sections.items():
            writer.write_section(name, values)
        writer.finish(metadata)


def _b_factor_table(path, count):
    """The metadata's ``b_factor`` of the B-factors in `path` (float32, `count`), with the
    5th and 95th percentiles exactly as ``numpy.percentile`` gives them (linear), from three
    passes over the file (its range, then :func:`_order_statistics`) instead of a sort in
    memory."""
    low, high = np.inf, -np.inf
    for values in _chunks(path, np.dtype("<f4"), count):
        low, high = min(low, values.min()), max(high, values.max())
    virtual = [(count - 1) * np.float64(q) for q in (0.05, 0.95)]
    below = [int(np.floor(v)) for v in virtual]
    # both percentiles' neighbours from one selection
    neighbours = _order_statistics(path, count, [rank for first in below
                                                 for rank in (first, min(first + 1, count - 1))])
    percentiles = []
    for v, first, a, b in zip(virtual, below, neighbours[0::2], neighbours[1::2]):
        gamma = np.asarray(v - first)
        a, b = np.asarray(a), np.asarray(b)
        # numpy's linear interpolation (numpy.lib.function_base._lerp), step for step
        difference = b - a
        value = a + difference * gamma
        if gamma >= 0.5:
            value = b - difference * (1 - gamma)
        percentiles.append(value)
    return b_factor_table(*percentiles, np.float32(low), np.float32(high))


def _order_statistics(path, count, ranks):
    """The values (float32) of the given 0-based `ranks` among the `count` float32 values in
    `path`, by a radix selection over their order-preserving 32-bit keys: the key's upper
    16 bits in one pass, its lower 16 bits within the chosen bucket in a second."""
    def keys(values):
        bits = values.view(np.uint32)
        return np.where(bits >> 31, ~bits, bits | np.uint32(1 << 31))

    upper = np.zeros(1 << 16, np.int64)
    for values in _chunks(path, np.dtype("<f4"), count):
        upper += np.bincount(keys(values) >> 16, minlength=1 << 16)
    before = np.cumsum(upper) - upper
    buckets = [int(np.searchsorted(np.cumsum(upper), rank, side="right")) for rank in ranks]
    lower = {bucket: np.zeros(1 << 16, np.int64) for bucket in buckets}
    for values in _chunks(path, np.dtype("<f4"), count):
        key = keys(values)
        for bucket, histogram in lower.items():
            histogram += np.bincount(key[key >> 16 == bucket] & 0xFFFF, minlength=1 << 16)
    result = []
    for rank, bucket in zip(ranks, buckets):
        low16 = int(np.searchsorted(np.cumsum(lower[bucket]), rank - before[bucket],
                                    side="right"))
        key = np.uint32((bucket << 16) | low16)
        bits = ~key if not key >> 31 else key & np.uint32(0x7FFFFFFF)
        result.append(np.array([bits], np.uint32).view(np.float32)[0])
    return result


def _chunks(path, dtype, count, rows=1 << 22):
    """The `count` values of `dtype` in `path`, `rows` at a time."""
    for first in range(0, count, rows):
        yield _read_rows(path, dtype, (), first, min(first + rows, count))


def _read_rows(path, dtype, row, first, stop):
    """Rows `first` .. `stop` of a file of rows of `dtype` and shape `row`, read with
    ``pread`` (no mapping)."""
    size = dtype.itemsize * int(np.prod(row, dtype=np.int64))
    descriptor = os.open(path, os.O_RDONLY)
    try:
        data = os.pread(descriptor, (stop - first) * size, first * size)
    finally:
        os.close(descriptor)
    if len(data) != (stop - first) * size:
        raise InputError(f"{path}: spill file shorter than written")
    return np.frombuffer(data, dtype).reshape(stop - first, *row)

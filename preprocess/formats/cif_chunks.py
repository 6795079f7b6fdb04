"""
The atoms of an mmCIF file a chunk at a time (``build --memory-limit``), for files larger
than memory: biotite reads a whole file.

A first pass finds the ``atom_site`` loop and keeps every other line (the categories
besides the atoms, small), which biotite parses; a second reads the loop's rows in blocks,
splits each block into tokens with numpy and makes each chunk into an
:class:`~preprocess.structure.Atoms` of the deposited model, as
:func:`~preprocess.structure.read_structure` makes it from biotite's model (author chain ids,
residue numbers and names, element symbols, alternate locations resolved per residue, the
entity of each atom and its description, B-factors where every row has one), so that an
out-of-core build writes the file an in-memory one does.

Rows are one per line, of values without whitespace inside quotes, as PDBx writers write
``atom_site``; a file whose rows are not is refused with one line. Chunks end between
residues and models, since alternate locations are resolved per residue.
"""

import gzip
import io
import warnings

import numpy as np

from ..elements import canonical_symbols, vdw_radii
from ..errors import InputError
from ._common import ALTLOC_POLICIES, MAX_COORDINATE, AltLocations, one_line
from .datanames import AmbiguousNames, DataNames
from .pdbx import (entity_category, entity_description, fully_decoded,
                   missing_atom_site_column)

__all__ = ["ROWS_PER_CHUNK", "CIFChunks"]

#: Rows read at a time (a block of 128 bytes per row, about what PDBx writers write).
ROWS_PER_CHUNK = 1 << 17
# The loop's rows end at a line that starts another category, loop, block or comment.
_ROWS_END = (b"\n#", b"\nloop_", b"\n_", b"\ndata_", b"\nglobal_")
_NO_ALTLOC = (b".", b"?", b" ", b"")
# Whether each byte value separates CIF tokens: space, tab, line feed, carriage return.
_WHITESPACE = np.zeros(256, bool)
_WHITESPACE[list(b" \t\n\r")] = True


class CIFChunks:
    """
    The atoms of model `model` of an mmCIF file (``.cif``/``.mmcif``, optionally ``.gz``),
    read a chunk at a time.

    Iterate :meth:`chunks` once; then :attr:`altlocs` says what the alternate-location
    policy did, and :attr:`table_order` orders the tables of the chunks as
    :func:`~preprocess.structure.read_structure` orders them
    (:func:`.outofcore.build_from_chunks`'s `table_order`).

    Raises
    ------
    InputError
        As :func:`~preprocess.structure.read_structure` for the deposited model, and rows
        that are not one per line of plain values.
    """

    def __init__(self, path, model=1, altloc="first", report=None):
        if altloc not in ALTLOC_POLICIES:
            raise InputError(f"unknown alternate-location policy '{altloc}' (choose from "
                             f"{', '.join(ALTLOC_POLICIES)})")
        self.path, self.model, self.policy = path, model, altloc
        self.report = report or (lambda stage, done, total: None)
        self.compressed = str(path).lower().endswith(".gz")
        self.columns, self.entity_order, self.altlocs = [], {}, None
        self.table_order = {"element_symbols": str, "chain_names": str, "residue_names": str,
                            "entities": self._entity_key}

    def _entity_key(self, entry):
        """Entities in the order of the ``entity`` category, then those it lacks by id."""
        return self.entity_order.get(entry[0], (len(self.entity_order), ""))[0], entry[0]

    # --- the first pass: where the rows are, and everything else ---

    def _open(self):
        return gzip.open(self.path, "rb") if self.compressed else open(self.path, "rb")

    def _scan(self):
        """The ``atom_site`` column names, the byte range of its rows (in the decompressed
        text) and the file's other lines."""
        header, columns = [], []
        rows_start = rows_end = None
        # the names the in-memory reader checks, checked the same way (rows are skipped)
        names = DataNames()
        with self._open() as file:
            offset = 0
            for line in file:
                if rows_start is None and columns and not line.startswith(b"_atom_site."):
                    rows_start = offset
                    rows_end = _end_of_rows(file, rows_start)
                    file.seek(rows_end)
                    offset = rows_end
                    names.values()
                    if header and header[-1].strip() == b"loop_":
                        header.pop()
                    continue
                offset += len(line)
                try:
                    names.feed(line.decode("utf-8", "replace"))
                except AmbiguousNames as error:
                    raise InputError(f"{self.path}: cannot be read as mmCIF: {error}") from None
                if rows_start is None and line.startswith(b"_atom_site."):
                    if not header or header[-1].strip() != b"loop_":
                        raise InputError(f"{self.path}: atom_site is not a loop; build it "
                                         "without --memory-limit")
                    columns.append(line.split()[0][len(b"_atom_site."):].decode())
                    continue
                header.append(line)
        if not columns:
            raise InputError(f"{self.path}: not a structure (no atom_site)")
        if rows_start is None or rows_end <= rows_start:
            raise InputError(f"{self.path}: contains no atoms")
        missing = missing_atom_site_column(columns)
        if missing is not None:
            raise InputError(f"{self.path}: atom_site has no {missing}")
        return columns, rows_start, rows_end, b"".join(header)

    def _entity_descriptions(self, header):
        """Entity id -> (its place in the ``entity`` category, its description)."""
        import biotite.structure.io.pdbx as pdbx

        try:
            # decoded whole, as the in-memory reader decodes it: a damaged category is
            # refused here too
            return entity_category(fully_decoded(
                pdbx.CIFFile.read(io.StringIO(header.decode("utf-8", "replace")))).block)
        except Exception as error:  # biotite raises many types for malformed input
            raise InputError(f"{self.path}: cannot be read as mmCIF: {one_line(error)}") from None

    # --- the second pass: the rows, a chunk at a time ---

    def chunks(self):
        """
        Yield the model's atoms as :class:`~preprocess.structure.Atoms`, each chunk with
        tables of its own (sorted, as the whole model's are). The file is first read once
        through for where its rows are (no time is spent before the first chunk is asked
        for: a build checks its other settings first).
        """
        self.columns, self.rows_start, self.rows_end, header = self._scan()
        self.entity_order = self._entity_descriptions(header)
        state = _ModelState()
        with_altloc = left_out = 0
        row = 0  # rows of the loop before this block
        with self._open() as file:
            file.seek(self.rows_start)
            # `pending`: bytes read from `position` on and not yet made into atoms
            position, pending = self.rows_start, b""
            while True:
                table, pending, last = self._read_rows(file, position, pending, row)
                # the rows of the last residue wait for the next block, which may go on with it
                cut = len(table) if last or not len(table) else self._last_residue(table)
                if cut < len(table):
                    kept = table.offset(cut)
                    pending = table.data[kept:].tobytes() + pending
                    table = table.head(cut)
                else:
                    kept = len(table.data)
                position += kept
                if len(table):
                    atoms, (with_altloc_here, left_out_here) = self._atoms(table, state, row)
                    with_altloc += with_altloc_here
                    left_out += left_out_here
                    row += len(table)
                    yield atoms
                self.report("reading", position - self.rows_start,
                            self.rows_end - self.rows_start)
                if last:
                    break
        if self.model > state.models:
            raise InputError(f"{self.path}: no model {self.model} (the file has "
                             f"{state.models})")
        if not state.atoms:
            raise InputError(f"{self.path}: contains no atoms")
        self.altlocs = AltLocations(self.policy, with_altloc, left_out)

    def _last_residue(self, table):
        """Where the rows of the last residue (of the last model) of `table` begin: the
        next block may go on with it. A residue of more than 4 × :data:`ROWS_PER_CHUNK`
        rows is cut where the block ends, unless it has alternate locations (which are
        resolved per residue)."""
        same = np.ones(len(table), bool)
        for name in ("pdbx_PDB_model_num", self._chain_column, self._residue_column,
                     "pdbx_PDB_ins_code"):
            if name in self.columns:
                key = table.column(name)
                same &= key == key[-1]
        changed = np.flatnonzero(~same)
        cut = changed[-1] + 1 if len(changed) else 0
        if cut == 0 and len(table) >= 4 * ROWS_PER_CHUNK:
            altloc = self._column(table, "label_alt_id", b".")
            if not np.isin(altloc, _NO_ALTLOC).all():
                raise InputError(f"{self.path}: a residue of more than {len(table):,} rows "
                                 "with alternate locations; build it without --memory-limit")
            cut = len(table)
        return cut

    @property
    def _chain_column(self):
        return "auth_asym_id" if "auth_asym_id" in self.columns else "label_asym_id"

    @property
    def _residue_column(self):
        return "auth_seq_id" if "auth_seq_id" in self.columns else "label_seq_id"

    def _read_rows(self, file, position, pending, first_row):
        """
        The next block of rows (:class:`_Rows`): `pending` (bytes from offset `position`
        on, read before) and :data:`ROWS_PER_CHUNK` × 128 bytes more, up to its last whole
        line; the bytes after that line, and whether this block ends the rows.

        The bytes after the block are kept rather than read again: a gzip stream cannot
        seek back without decompressing again from its start.
        """
        more = min(ROWS_PER_CHUNK * 128, self.rows_end - position - len(pending))
        block = pending + (file.read(more) if more > 0 else b"")
        last = position + len(block) >= self.rows_end
        pending = b""
        if not last:
            cut = block.rfind(b"\n") + 1
            if cut == 0:
                raise InputError(f"{self.path}: an atom_site row longer than "
                                 f"{len(block):,} bytes")
            block, pending = block[:cut], block[cut:]
        table = _Rows(np.frombuffer(block, np.uint8), self.columns)
        rows = block.count(b"\n") + (not block.endswith(b"\n"))
        if table.tokens != rows * len(self.columns):  # blank lines, or values with spaces
            rows = sum(1 for line in block.splitlines() if line.strip())
        if table.tokens != rows * len(self.columns) or not table.quotes_closed():
            raise InputError(
                f"{self.path}: atom_site rows near row {first_row + 1:,} are not one per line "
                "of values without spaces; build it without --memory-limit")
        return table, pending, last

    def _column(self, table, name, default=None):
        """Column `name` of the rows `table`, quotes removed; `default` where the loop has
        no such column (None: it must have it)."""
        if name not in self.columns:
            if default is None:
                raise InputError(f"{self.path}: atom_site has no {name}")
            return np.full(len(table), default, dtype=bytes)
        return table.column(name)

    def _atoms(self, table, state, first_row):
        """The Atoms of model :attr:`model` among rows `table` (none, where they are all of
        other models), and (atoms with an alternate location, atoms the policy left out)."""
        models = self._column(table, "pdbx_PDB_model_num", b"1")
        keep = state.select(models, self.model)
        entity = self._column(table, "label_entity_id", b"?")
        b_column = self._column(table, "B_iso_or_equiv", b"?")
        # per row of the whole loop, as biotite's completeness checks look at every model
        if _masked(entity).any():
            raise InputError(f"{self.path}: atom_site rows without label_entity_id (first: "
                             f"row {first_row + int(np.flatnonzero(_masked(entity))[0]) + 1:,}); "
                             "build it without --memory-limit")
        # a block without rows of the model still says, with no atoms, that B-factors lack
        with_b_factor = not _masked(b_column).any()

        def column(name, default=None):  # of the model's rows
            return self._column(table, name, default)[keep]

        entity, b_column = entity[keep], b_column[keep]
        xyz = [column(axis) for axis in ("Cartn_x", "Cartn_y", "Cartn_z")]
        missing = _masked(np.stack(xyz, 1)).any(axis=1)
        if missing.any():
            raise InputError(f"{self.path}: {int(missing.sum())} atom(s) of model {self.model} "
                             "without coordinates (first: atom_site row "
                             f"{first_row + int(np.flatnonzero(keep)[np.flatnonzero(missing)[0]]) + 1})")
        altloc = column("label_alt_id", b".")
        chain = column(self._chain_column)
        residue = _integers(column(self._residue_column))
        insertion = column("pdbx_PDB_ins_code", b"?")
        insertion = np.where(_masked(insertion), b"", insertion)
        starts = _residue_starts(chain, residue, insertion)
        with_altloc = int((~np.isin(altloc, _NO_ALTLOC)).sum())
        chosen = np.ones(len(chain), bool)
        if with_altloc and self.policy != "all":
            if self.policy == "occupancy" and "occupancy" in self.columns:
                occupancy = column("occupancy").astype(np.float64)
                chosen = _highest_occupancy_altloc(altloc, occupancy, starts)
            else:
                chosen = _first_altloc(altloc, starts)
        counts = (with_altloc, int((~chosen).sum()))
        position = np.stack([column[chosen].astype(np.float32) for column in xyz], 1)
        self._check_coordinates(position, first_row)
        res_name = column("auth_comp_id" if "auth_comp_id" in self.columns
                          else "label_comp_id")[chosen]
        state.atoms += len(position)
        return self._make_atoms(position, column("type_symbol")[chosen],
                                chain[chosen], residue[chosen], res_name, entity[chosen],
                                b_column[chosen] if with_b_factor else None), counts

    def _check_coordinates(self, position, first_row):
        bad = ~np.isfinite(position).all(axis=1) | (np.abs(position).max(axis=1)
                                                     > MAX_COORDINATE)
        if bad.any():
            raise InputError(f"{self.path}: {int(bad.sum())} atom(s) with non-finite "
                             f"coordinates or ones beyond ±{MAX_COORDINATE:g} Å (first near "
                             f"atom_site row {first_row + 1:,})")

    def _make_atoms(self, position, element, chain, residue, res_name, entity, b_column):
        from ..structure import Atoms

        tokens, token_code = _codes(element)
        element_symbols, symbol_code = np.unique(canonical_symbols(tokens), return_inverse=True)
        element_code = symbol_code[token_code]
        radius_by_symbol, untabulated = vdw_radii(element_symbols)
        if len(untabulated):
            warnings.warn(f"{self.path}: atom(s) of element(s) {', '.join(untabulated)} "
                          "have no tabulated van der Waals radius")
        chain_names, chain_code = _codes(chain)
        residue_names, residue_code = _codes(res_name)
        entity_ids, entity_code = _codes(entity)
        entities = []
        for entity_id in entity_ids:
            text = self.entity_order.get(entity_id, (0, ""))[1]
            entities.append((entity_id, entity_description(entity_id, text)))
        b_factor = None
        if b_column is not None:
            b_factor = b_column.astype(np.float64).astype(np.float32)
            if not np.isfinite(b_factor).all():
                warnings.warn(f"{self.path}: atom(s) without a finite B-factor; the file is "
                              "stored without B-factors")
                b_factor = None
        return Atoms(
            position=position, radius=radius_by_symbol[element_code],
            element=element_code.astype(np.uint8), chain=chain_code.astype(np.uint32),
            residue=residue, element_symbols=tuple(element_symbols.tolist()),
            chain_names=tuple(chain_names), residue_name=residue_code.astype(np.uint16),
            residue_names=tuple(residue_names),
            entity=entity_code.astype(np.uint16), entities=tuple(entities),
            b_factor=b_factor)


class _Rows:
    """
    A block of ``atom_site`` rows, as bytes and where each token starts and ends (found
    with numpy over the bytes, without a Python object per token). A column becomes an
    array (bytes, quotes removed) when first asked for, so that columns the build does not
    read cost nothing.
    """

    def __init__(self, data, columns, starts=None, ends=None):
        self.data, self.columns = data, columns  # data: the block's bytes, uint8
        if starts is None:
            token = np.zeros(len(self.data) + 2, np.int8)
            token[1:-1] = ~_WHITESPACE[self.data]
            edges = np.diff(token)
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        self.starts, self.ends, self._arrays = starts, ends, {}

    @property
    def tokens(self):
        return len(self.starts)

    def __len__(self):
        return len(self.starts) // len(self.columns)

    def column(self, name):
        if name not in self._arrays:
            index = self.columns.index(name)
            self._arrays[name] = _unquoted(_gathered(
                self.data, self.starts[index::len(self.columns)],
                self.ends[index::len(self.columns)]))
        return self._arrays[name]

    def quotes_closed(self):
        """Whether every token that opens a quote closes it (a value without spaces): one
        that does not is part of a quoted value with spaces, or a damaged one."""
        first = self.data[self.starts]
        opens = (first == ord("'")) | (first == ord('"'))
        closes = (self.ends - self.starts >= 2) & (self.data[self.ends - 1] == first)
        return bool((closes | ~opens).all())

    def offset(self, row):
        """Where row `row` begins in the bytes (its first token)."""
        return int(self.starts[row * len(self.columns)])

    def head(self, rows):
        """The first `rows` rows."""
        width = len(self.columns)
        head = _Rows(self.data, self.columns, self.starts[:rows * width],
                     self.ends[:rows * width])
        head._arrays = {name: array[:rows] for name, array in self._arrays.items()}
        return head


def _gathered(data, starts, ends):
    """The tokens ``data[starts[i]:ends[i]]`` as a bytes array, each padded with zero bytes
    to the longest (as numpy's bytes arrays are)."""
    if not len(starts):
        return np.zeros(0, "S1")
    width = int((ends - starts).max())
    index = starts[:, None] + np.arange(width)
    inside = index < ends[:, None]
    taken = np.where(inside, data[np.minimum(index, len(data) - 1)], 0).astype(np.uint8)
    return taken.view(f"S{width}").ravel()


class _ModelState:
    """Which model each row belongs to, across chunks: models are numbered by the first
    appearance of each distinct ``pdbx_PDB_model_num``, as biotite numbers them."""

    def __init__(self):
        self.seen, self.models, self.atoms = set(), 0, 0

    def select(self, numbers, model):
        """Mask of the rows (their model numbers, bytes) of model `model` (from 1)."""
        values, first = np.unique(numbers, return_index=True)
        new = [(index, value) for index, value in zip(first.tolist(), values.tolist())
               if value not in self.seen]
        starts = np.zeros(len(numbers), np.int64)
        for index, value in new:
            starts[index] = 1
            self.seen.add(value)
        ordinal = self.models + np.cumsum(starts)
        self.models += len(new)
        return ordinal == model


def _end_of_rows(file, start):
    """The offset where the rows that begin at `start` end: the start of
    the first line that begins another category, loop, block or comment, or the end."""
    file.seek(start)
    tail = b"\n"
    offset = start
    while True:
        block = file.read(1 << 24)
        if not block:
            return offset
        text = tail + block
        ends = [index for index in (text.find(mark) for mark in _ROWS_END) if index >= 0]
        if ends:
            return offset - len(tail) + min(ends) + 1
        tail = text[-8:]
        offset += len(block)


def _unquoted(column):
    """Values of a token column without the quotes that enclose some (found by their first
    byte: numpy's string functions loop in Python)."""
    column = np.ascontiguousarray(column)
    if not len(column):
        return column
    first = column.view(np.uint8).reshape(len(column), -1)[:, 0]
    quoted = np.flatnonzero((first == ord("'")) | (first == ord('"')))
    if len(quoted):
        column = column.copy()
        column[quoted] = [token[1:-1] if len(token) > 1 and token[-1:] == token[:1] else token
                          for token in column[quoted].tolist()]
    return column


def _masked(column):
    """Where a token column holds ``?`` or ``.`` (no value)."""
    return (column == b"?") | (column == b".")


def _codes(column):
    """The distinct values of a token column, as str and sorted, and each row's index into
    them (bytes sort as the str they encode, UTF-8 keeping code point order)."""
    values, code = np.unique(column, return_inverse=True)
    return [value.decode("utf-8", "replace") for value in values.tolist()], code


def _integers(column):
    """Integer tokens; ``?`` and ``.`` become -1, as biotite reads them."""
    values = np.where(_masked(column), b"-1", column)
    return values.astype(np.int64).astype(np.int32)


def _residue_starts(chain, residue, insertion):
    """Start of each residue (where chain, number or insertion code changes), with an
    exclusive stop."""
    change = np.ones(len(chain), bool)
    change[1:] = (chain[1:] != chain[:-1]) | (residue[1:] != residue[:-1]) \
        | (insertion[1:] != insertion[:-1])
    return np.append(np.flatnonzero(change), len(chain))


def _residue_index(starts):
    index = np.zeros(starts[-1], np.int64)
    index[starts[1:-1]] = 1
    return np.cumsum(index)


def _first_altloc(altloc, starts):
    """biotite's ``filter_first_altloc``: atoms without an alternate location, and those of
    the first lettered one of their residue."""
    keep = np.isin(altloc, _NO_ALTLOC)
    lettered = np.char.isalpha(altloc)
    residue = _residue_index(starts)
    first_of = np.full(len(starts) - 1, b"", dtype=altloc.dtype)
    residues, first = np.unique(residue[lettered], return_index=True)
    first_of[residues] = altloc[lettered][first]
    return keep | (lettered & (altloc == first_of[residue]))


def _highest_occupancy_altloc(altloc, occupancy, starts):
    """biotite's ``filter_highest_occupancy_altloc``: atoms without an alternate location,
    and those of the lettered one of highest summed occupancy in their residue (the first
    in alphabetical order on ties)."""
    keep = np.isin(altloc, _NO_ALTLOC)
    lettered = np.char.isalpha(altloc)
    residue = _residue_index(starts)
    ids = np.unique(altloc[lettered])
    code = np.searchsorted(ids, altloc[lettered])
    sums = np.zeros((len(starts) - 1, len(ids)))
    np.add.at(sums, (residue[lettered], code), occupancy[lettered])
    present = np.zeros_like(sums, bool)
    present[residue[lettered], code] = True
    sums[~present] = -np.inf
    best = ids[np.argmax(sums, axis=1)] if len(ids) else np.zeros(len(sums), altloc.dtype)
    has = present.any(axis=1)
    return keep | (lettered & has[residue] & (altloc == best[residue]))

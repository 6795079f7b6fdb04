"""
The ``.lod`` file: a store of pages and their levels of detail, read a page at a time.

Layout (all little-endian, every section aligned to 64 bytes)::

    header     64 bytes: magic, version, file size, offset/size/CRC-32 of the metadata
    pages      the page table, one record per page (:func:`page_dtype`)
    points_L   for each level L: the packed points of all pages, page after page (16 B each)
    atom_L     for each level L: a representative atom (index within its page) per point (u2)
    element, chain, residue
               per atom (level 0, page after page): element code (u1), chain index (u4),
               residue number (i4)
    residue_name, entity, b_factor, visibility
               optional, per atom as above: residue name code (u2, into the metadata's
               ``residue_names``), entity index (u2, into ``entities``), B-factor (f4, Å²;
               its percentiles in ``b_factor``), the share of the atom seen from outside its
               page (u1, 0..255 for 0..1, :mod:`.visibility`; how in ``visibility``); a file
               has each exactly when its metadata has that table
    visibility_crc
               with ``visibility``: the CRC-32 of each page's visibility (u4 per page; the
               metadata's ``visibility`` table gives this section's CRC-32), which the atom
               CRC leaves out so that older readers check the fields they know
    displacement
               optional, per page and level (f4, Å, (pages, levels)): the mean distance of
               the page's atoms from their sphere's centre, what Auto counts (files built by
               molod preprocess 0.5 on; the metadata's ``displacement`` gives its CRC-32)
    instances, instance_chains
               version 2 (instanced) only: one record per instance (:data:`INSTANCE_DTYPE`:
               its prototype and transform) and the assembly chain of each instance's chains
               (u4, instance after instance)
    metadata   UTF-8 JSON: source, parameters, levels, bounds, tables and the section list

Version 1 stores atoms as they are placed. Version 2 stores an assembly as instances: the
pages hold each prototype (what the assembly's operators copy) once, prototype after
prototype (the metadata's ``prototypes``: each one's page range, atoms and chains), and the
instance table places the copies; a stored atom's ``chain`` indexes its prototype's chains.

The file knows only bytes, dtypes and offsets; what the fields mean is documented in
:mod:`.pointcode` and :mod:`.levels`. Each page carries one CRC-32 per level (over its points
and atom indices) and one over its atom fields (the optional ones included where the file
has them: a file without them keeps the CRCs it always had), so a reader checks exactly what
it reads; :mod:`.lodcheck` has the checks of structure and index ranges that CRCs cannot
make.
"""

import json
import os
import stat
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError, LodFormatError
from .lodcheck import (FileDefect, check_atom_fields, check_displacement, check_instances,
                       check_metadata, check_page_level, check_page_table, check_points_in_box,
                       check_sections)

__all__ = ["MAGIC", "VERSION_FLAT", "VERSION_INSTANCED", "ATOM_FIELDS",
           "OPTIONAL_ATOM_FIELDS", "OPTIONAL_TABLES", "OPTIONAL_PAGE_SECTIONS", "VISIBILITY_CRC",
           "INSTANCE_DTYPE",
           "page_dtype", "optional_fields", "instance_table_crc", "checked_output", "LodWriter",
           "LodFile"]

MAGIC = b"MOLODLOD"
#: Files of atoms as placed, and instanced files; molod reads both.
VERSION_FLAT, VERSION_INSTANCED = 1, 2
#: One instance: its prototype, and ``[R | t]`` placing the prototype's atom x at
#: ``R @ x + t`` (Å; R a rotation).
INSTANCE_DTYPE = np.dtype([("prototype", "<u4"), ("transform", "<f8", (3, 4))])
_HEADER = struct.Struct("<8sIIQQQI")  # magic, version, header size, file size, meta off/size/crc
_HEADER_SIZE = 64
_ALIGN = 64

#: Per-atom sections and their dtypes.
ATOM_FIELDS = {"element": np.dtype("u1"), "chain": np.dtype("<u4"), "residue": np.dtype("<i4")}
#: Optional per-atom sections, their dtypes and the metadata table each comes with (a file
#: has the section exactly when its metadata has the table; see :data:`.lodcheck.OPTIONAL_SCHEMA`).
OPTIONAL_ATOM_FIELDS = {"residue_name": np.dtype("<u2"), "entity": np.dtype("<u2"),
                        "b_factor": np.dtype("<f4"), "visibility": np.dtype("u1")}
OPTIONAL_TABLES = {"residue_name": "residue_names", "entity": "entities",
                   "b_factor": "b_factor", "visibility": "visibility"}
#: Optional sections of one value per page and level, each with a metadata table of the same
#: name (its CRC-32: the page table's CRC does not cover it).
OPTIONAL_PAGE_SECTIONS = {"displacement": np.dtype("<f4")}
#: The CRC-32 of each page's ``visibility`` (u4, (pages,)), a section that comes with that
#: field; the metadata's ``visibility`` table holds the CRC-32 of this section.
VISIBILITY_CRC = "visibility_crc"
_ATOM_INDEX_DTYPE = np.dtype("<u2")


def page_dtype(n_levels):
    """
    Record of one page in the page table.

    Fields: ``box_min``/``box_max`` (3 × f4, Å: bounds of every sphere of the page at every
    level), ``level_box_min``/``level_box_max`` (the same per level; coarse spheres reach
    further than the atoms, so a renderer culls with the box of the levels it draws),
    ``depth`` (octree depth), ``offset`` (u8 per level: first point of the page in
    that level's section), ``count`` (u4 per level), ``error_max``/``error_mean`` (f4 per
    level, Å, see :mod:`.levels`), ``crc`` (u4 per level) and ``atom_crc`` (u4).
    """
    return np.dtype([
        ("box_min", "<f4", (3,)), ("box_max", "<f4", (3,)),
        ("level_box_min", "<f4", (n_levels, 3)), ("level_box_max", "<f4", (n_levels, 3)),
        ("depth", "u1"),
        ("offset", "<u8", (n_levels,)), ("count", "<u4", (n_levels,)),
        ("error_max", "<f4", (n_levels,)), ("error_mean", "<f4", (n_levels,)),
        ("crc", "<u4", (n_levels,)), ("atom_crc", "<u4"),
    ])


def page_level_crc(points, atom):
    """CRC-32 of one page's points (uint32, (k, 4)) and atom indices (uint16, (k,))."""
    return zlib.crc32(atom.tobytes(), zlib.crc32(np.ascontiguousarray(points).tobytes()))


def instance_table_crc(instances, chains):
    """CRC-32 of an instanced file's ``instances`` and ``instance_chains`` sections."""
    return zlib.crc32(np.ascontiguousarray(chains).tobytes(),
                      zlib.crc32(np.ascontiguousarray(instances).tobytes()))


def atom_fields_crc(fields):
    """CRC-32 of one page's atom fields: those of :data:`ATOM_FIELDS`, then those of
    :data:`OPTIONAL_ATOM_FIELDS` that `fields` has, each in its table's order, but the
    ``visibility`` (which has its own, ``visibility_crc``: a reader from before it checks the
    atom CRC over the fields it knows, and must find it). Without optional fields it is the
    CRC files have always had."""
    crc = 0
    for name in (*ATOM_FIELDS, *(n for n in OPTIONAL_ATOM_FIELDS
                                 if n in fields and n != "visibility")):
        crc = zlib.crc32(np.ascontiguousarray(fields[name]).tobytes(), crc)
    return crc


def optional_fields(metadata):
    """The optional per-atom fields (:data:`OPTIONAL_ATOM_FIELDS`) a file with this metadata
    has, in their table's order."""
    return [name for name, table in OPTIONAL_TABLES.items() if table in metadata]


def checked_output(path):
    """
    The file a ``.lod`` of `path` is written to, checked before any work
    (:func:`.temporaries.writable_output`: a regular file or none, or this user's link to
    one, in a folder that takes a new file).

    Returns
    -------
    Path

    Raises
    ------
    InputError
        One line naming `path`: what is there is not a file, or its folder cannot be
        written.
    """
    # imported here: writing needs fcntl (POSIX), reading a .lod does not
    from .temporaries import writable_output

    try:
        return writable_output(path)
    except ValueError as error:
        raise InputError(f"{path}: {error}") from None
    except OSError as error:
        raise InputError(f"{path}: cannot write ({error.strerror or error})") from None


class LodWriter:
    """
    Write a ``.lod`` file atomically: to a temporary beside `path`, held by this build
    (:class:`.temporaries.Held`) and renamed on success, removed on any failure, so an
    interrupted build never leaves a ``.lod`` behind (and one killed outright leaves a
    temporary that the next build removes).

    Use as a context manager; call :meth:`write_section` for each section in order, then
    :meth:`finish` with the metadata.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._temporary = None
        self._sections = {}
        self._file = None

    def __enter__(self):
        # imported here: writing needs fcntl (POSIX), reading a .lod does not
        from .temporaries import Held, remove_stale_temporaries

        self.path = checked_output(self.path)  # again: what is there may have changed
        try:
            remove_stale_temporaries(self.path)
            # unpredictable, and created only where nothing is (not even a link): a link
            # planted at the name cannot make the build write through it
            self._temporary = Held(self.path)
        except OSError as error:
            raise LodFormatError(f"{self.path}: cannot write ({error.strerror})") from None
        try:  # an interrupt before the with-block owns the file must not leave it behind
            self._file = os.fdopen(self._temporary.descriptor, "wb", closefd=False)
            self._file.write(bytes(_HEADER_SIZE))
        except BaseException:
            self._close()
            raise
        return self

    def write_section(self, name, array):
        """Append `array` (C order, little-endian dtype) as section `name`."""
        self.write_section_chunks(name, array.dtype, array.shape, [array])

    def write_section_chunks(self, name, dtype, shape, chunks):
        """Append section `name` of `dtype` (little-endian) and `shape` from `chunks`:
        arrays of `dtype` whose rows, one after the other, are the section's, so that a
        section larger than memory is written a part at a time."""
        self._pad()
        dtype = np.dtype(dtype)
        self._sections[name] = {
            "offset": self._file.tell(), "dtype": dtype.descr if dtype.names else dtype.str,
            "shape": list(shape),
        }
        written = 0
        for chunk in chunks:
            if chunk.dtype != dtype:
                raise ValueError(f"section {name}: a part of dtype {chunk.dtype}, not {dtype}")
            self._file.write(memoryview(np.ascontiguousarray(chunk)).cast("B"))
            written += chunk.nbytes
        if written != dtype.itemsize * int(np.prod(shape, dtype=np.int64)):
            raise ValueError(f"section {name}: {written} bytes written for shape {shape}")

    def finish(self, metadata):
        self._pad()
        metadata = dict(metadata, sections=self._sections)
        blob = json.dumps(metadata, separators=(",", ":")).encode()
        offset = self._file.tell()
        self._file.write(blob)
        size = self._file.tell()
        self._file.seek(0)
        self._file.write(_HEADER.pack(MAGIC, metadata["version"], _HEADER_SIZE, size, offset,
                                      len(blob), zlib.crc32(blob)))
        self._file.flush()
        os.fsync(self._file.fileno())
        # renamed while still held, so no other build's cleanup can take it in between
        os.replace(self._temporary.path, self.path)
        self._file.close()
        self._temporary.release()

    def __exit__(self, kind, value, traceback):
        self._close()
        if isinstance(value, OSError):
            raise LodFormatError(f"{self.path}: cannot write ({value.strerror or value})") from None
        return False

    def _close(self):
        """Close the file and remove the temporary (nothing once :meth:`finish` renamed
        it)."""
        try:
            if self._file is not None and not self._file.closed:
                self._file.close()
        finally:
            self._temporary.remove()

    def _pad(self):
        self._file.write(bytes(-self._file.tell() % _ALIGN))


class LodFile:
    """
    An opened ``.lod`` file. Opening reads and checks the header, the metadata (against
    :data:`.lodcheck.SCHEMA`) and the page table (against the sections it indexes); the points
    of a page's level are read from disk when asked for, and checked against their CRC and
    their index ranges on first use.

    Pages are read with ``pread`` from the descriptor opened here, never through a memory
    mapping: a file truncated or rewritten in place while open cannot fault the process (a
    mapping raises SIGBUS there). A file replaced by rename keeps being read as it was opened;
    one changed in place is refused from then on (open it again).

    Attributes
    ----------
    path : Path
    metadata : dict
    pages : ndarray of :func:`page_dtype`, shape=(n_pages,)
    n_levels : int
    optional_fields : tuple of str
        The optional per-atom fields it has (:data:`OPTIONAL_ATOM_FIELDS`), empty for files
        built before them.
    instances : ndarray of :data:`INSTANCE_DTYPE`, shape=(k,), or None
        The instance table of a version 2 file; None for version 1.
    displacement : ndarray, dtype=float32, shape=(n_pages, n_levels), or None
        The mean displacement of each page's atoms at each level (Å); None for files built
        before molod preprocess 0.5.
    instance_chains : ndarray, dtype=uint32, or None
        The assembly chain of each instance's chains, instance after instance.
    prototype_pages : ndarray, dtype=int64, shape=(n_prototypes, 2), or None
        First and end page of each prototype.
    """

    def __init__(self, path):
        self.path = Path(path)
        try:
            self._descriptor = os.open(self.path, os.O_RDONLY | getattr(os, "O_BINARY", 0))
        except FileNotFoundError:
            raise LodFormatError(f"{self.path}: no such file") from None
        except OSError as error:
            raise LodFormatError(f"{self.path}: cannot read ({error.strerror})") from None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self):
        opened = os.fstat(self._descriptor)
        if not stat.S_ISREG(opened.st_mode):
            raise LodFormatError(f"{self.path}: not a .lod file (not a regular file)")
        self._version = _file_version(opened)
        size = opened.st_size
        if size < _HEADER_SIZE:
            raise LodFormatError(f"{self.path}: not a .lod file (only {size} bytes)")
        magic, version, header_size, file_size, meta_offset, meta_size, meta_crc = (
            _HEADER.unpack(self._read(0, _HEADER.size)))
        if magic != MAGIC:
            raise LodFormatError(f"{self.path}: not a .lod file (wrong magic number)")
        if version not in (VERSION_FLAT, VERSION_INSTANCED):
            raise LodFormatError(
                f"{self.path}: .lod version {version} is not supported (this molod reads "
                f"versions {VERSION_FLAT} and {VERSION_INSTANCED}); rebuild it from its "
                "structure file")
        if size < file_size:
            raise LodFormatError(f"{self.path}: truncated ({size} of {file_size} bytes)")
        if size > file_size or meta_offset + meta_size != file_size or meta_offset < _HEADER_SIZE:
            raise LodFormatError(f"{self.path}: corrupt header (sizes do not match)")
        blob = self._read(meta_offset, meta_size)
        if zlib.crc32(blob) != meta_crc:
            raise LodFormatError(f"{self.path}: corrupt metadata (checksum mismatch)")
        self.metadata = self._decoded(blob)
        try:
            check_metadata(self.metadata, version)
            self.n_levels = len(self.metadata["levels"])
            expected = _expected_sections(self.metadata, page_dtype(self.n_levels))
            check_sections(self.metadata["sections"], expected, _HEADER_SIZE, meta_offset,
                           {**OPTIONAL_TABLES, VISIBILITY_CRC: "visibility",
                            **{name: name for name in OPTIONAL_PAGE_SECTIONS}})
        except FileDefect as defect:
            raise LodFormatError(f"{self.path}: corrupt metadata ({defect})") from None
        self._sections = {name: (self.metadata["sections"][name]["offset"], dtype, shape)
                          for name, (dtype, shape) in expected.items()}
        self.pages = self._rows("pages", 0, self.metadata["pages"])
        if zlib.crc32(self.pages.tobytes()) != self.metadata["pages_crc"]:
            raise LodFormatError(f"{self.path}: corrupt page table (checksum mismatch)")
        try:
            check_page_table(self.pages, self.metadata)
        except FileDefect as defect:
            raise LodFormatError(f"{self.path}: corrupt page table ({defect})") from None
        self.displacement = None
        if "displacement" in self.metadata:
            self._open_displacement()
        self._visibility_crcs = None
        if "visibility" in self.metadata:
            self._visibility_crcs = self._rows(VISIBILITY_CRC, 0, len(self.pages))
            if zlib.crc32(self._visibility_crcs.tobytes()) != self.metadata["visibility"]["crc"]:
                raise LodFormatError(f"{self.path}: corrupt visibility (checksum mismatch)")
        self._verified = np.zeros((len(self.pages), self.n_levels), bool)
        self._atoms_verified = np.zeros(len(self.pages), bool)
        #: The optional per-atom fields the file has (:data:`OPTIONAL_ATOM_FIELDS`).
        self.optional_fields = tuple(optional_fields(self.metadata))
        self.instances = self.instance_chains = self.prototype_pages = None
        # what a page's chain indices index: the file's chains, or its prototype's
        self._page_chains = np.full(len(self.pages), len(self.metadata["chain_names"]))
        if version == VERSION_INSTANCED:
            self._open_instances()

    def _open_displacement(self):
        """Read the ``displacement`` section and check it: its CRC, and finite values
        (:func:`.lodcheck.check_displacement`)."""
        values = self._rows("displacement", 0, len(self.pages))
        if zlib.crc32(values.tobytes()) != self.metadata["displacement"]["crc"]:
            raise LodFormatError(f"{self.path}: corrupt displacement (checksum mismatch)")
        try:
            check_displacement(values, self.pages["error_mean"])
        except FileDefect as defect:
            raise LodFormatError(f"{self.path}: corrupt displacement ({defect})") from None
        self.displacement = values

    def _open_instances(self):
        metadata = self.metadata
        self.instances = self._rows("instances", 0, metadata["instances"]["count"])
        self.instance_chains = self._rows("instance_chains", 0,
                                          self._sections["instance_chains"][2][0])
        crc = instance_table_crc(self.instances, self.instance_chains)
        if crc != metadata["instances"]["crc"]:
            raise LodFormatError(f"{self.path}: corrupt instance table (checksum mismatch)")
        try:
            check_instances(metadata, self.pages, self.instances, self.instance_chains)
        except FileDefect as defect:
            raise LodFormatError(f"{self.path}: corrupt instance table ({defect})") from None
        self.prototype_pages = np.array([p["pages"] for p in metadata["prototypes"]], np.int64)
        for (first, end), prototype in zip(self.prototype_pages, metadata["prototypes"]):
            self._page_chains[first:end] = len(prototype["chains"])

    def __len__(self):
        return len(self.pages)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        self.close()
        return False

    def __del__(self):
        self.close()

    def points(self, page, level):
        """
        Packed points of one page at one level.

        Returns
        -------
        ndarray, dtype=uint32, shape=(k, 4)
            See :func:`.pointcode.unpack_points`; read-only.
        """
        return self._page_level(page, level)[0]

    def representative_atoms(self, page, level):
        """Index (within the page) of the atom that stands for each point; uint16, (k,)."""
        return self._page_level(page, level)[1]

    def atom_fields(self, page):
        """Element code, chain index and residue number of the page's atoms (level 0), and
        the optional fields the file has (:attr:`optional_fields`), as a dict of read-only
        arrays of length ``pages["count"][page, 0]``."""
        record = self.pages[page]
        start, count = int(record["offset"][0]), int(record["count"][0])
        fields = {name: self._rows(name, start, count)
                  for name in (*ATOM_FIELDS, *self.optional_fields)}
        if not self._atoms_verified[page]:
            if atom_fields_crc(fields) != record["atom_crc"] or (
                    "visibility" in fields and zlib.crc32(fields["visibility"].tobytes())
                    != self._visibility_crcs[page]):
                raise LodFormatError(f"{self.path}: page {page} is corrupt (atom fields)")
            try:
                check_atom_fields(fields, len(self.metadata["element_symbols"]),
                                  int(self._page_chains[page]),
                                  len(self.metadata.get("residue_names", ())),
                                  len(self.metadata.get("entities", ())))
            except FileDefect as defect:
                raise LodFormatError(f"{self.path}: page {page} is corrupt ({defect})") from None
            self._atoms_verified[page] = True
        return fields

    def verify(self):
        """
        Check every page's checksums and index ranges, and that every sphere lies in its
        page's box for its level (what opening the file cannot check without reading every
        point).

        Returns
        -------
        list of str
            One line per corrupt page and level; empty when the file is intact.
        """
        problems = []
        for page in range(len(self.pages)):
            for level in range(self.n_levels):
                try:
                    points, _ = self._page_level(page, level)
                    check_points_in_box(points, self.pages["level_box_min"][page, level],
                                        self.pages["level_box_max"][page, level], level)
                except FileDefect as defect:
                    problems.append(f"{self.path}: page {page} is corrupt ({defect})")
                except LodFormatError as error:
                    problems.append(str(error))
            try:
                self.atom_fields(page)
            except LodFormatError as error:
                problems.append(str(error))
        return problems

    def close(self):
        """Close the file; later reads raise."""
        descriptor, self._descriptor = getattr(self, "_descriptor", None), None
        if descriptor is not None:
            os.close(descriptor)

    def _decoded(self, blob):
        """The metadata as JSON; a one-line error for bytes that are not."""
        try:
            return json.loads(blob)
        except RecursionError:
            reason = "nested too deeply"
        except ValueError:  # JSONDecodeError and UnicodeDecodeError
            reason = "not JSON"
        raise LodFormatError(f"{self.path}: corrupt metadata ({reason})")

    def _page_level(self, page, level):
        record = self.pages[page]
        start, count = int(record["offset"][level]), int(record["count"][level])
        points = self._rows(f"points_{level}", start, count)
        atom = self._rows(f"atom_{level}", start, count)
        if not self._verified[page, level]:
            if page_level_crc(points, atom) != record["crc"][level]:
                raise LodFormatError(f"{self.path}: page {page} is corrupt (level {level})")
            try:
                check_page_level(points, atom, record["count"], level)
            except FileDefect as defect:
                raise LodFormatError(f"{self.path}: page {page} is corrupt ({defect})") from None
            self._verified[page, level] = True
        return points, atom

    def _rows(self, name, first, count):
        """Rows `first` .. `first + count` of section `name` (checked to lie in it when the
        page table was), read from the file as a read-only array."""
        offset, dtype, shape = self._sections[name]
        row_size = dtype.itemsize * int(np.prod(shape[1:], dtype=np.int64))
        data = self._read(offset + first * row_size, count * row_size)
        return np.frombuffer(data, dtype).reshape((count, *shape[1:]))

    def _read(self, offset, size):
        """`size` bytes at `offset`, from the file as it was opened."""
        if self._descriptor is None:
            raise LodFormatError(f"{self.path}: closed")
        if _file_version(os.fstat(self._descriptor)) != self._version:
            raise LodFormatError(f"{self.path}: changed on disk since it was opened; "
                                 "open it again")
        data = os.pread(self._descriptor, size, offset)
        if len(data) != size:  # shortened between the check and the read
            raise LodFormatError(f"{self.path}: changed on disk since it was opened; "
                                 "open it again")
        return data


def _file_version(status):
    """What changes when a file is written in place: its size and modification time (not its
    change time, which unlinking it, as a rebuild's rename does, changes too)."""
    return status.st_size, status.st_mtime_ns


def _expected_sections(metadata, page_record):
    """
    Dtype and shape of every section a file with this metadata has.

    Parameters
    ----------
    metadata : dict
        Checked by :func:`.lodcheck.check_metadata`.
    page_record : numpy.dtype
        :func:`page_dtype` of the metadata's level count.

    Returns
    -------
    dict
        Section name -> (dtype, shape), in the order the build writes them.
    """
    sections = {"pages": (page_record, (metadata["pages"],))}
    for level, entry in enumerate(metadata["levels"]):
        sections[f"points_{level}"] = (np.dtype("<u4"), (entry["points"], 4))
        sections[f"atom_{level}"] = (_ATOM_INDEX_DTYPE, (entry["points"],))
    for name, dtype in ATOM_FIELDS.items():
        sections[name] = (dtype, (metadata["atoms"],))
    for name in optional_fields(metadata):
        sections[name] = (OPTIONAL_ATOM_FIELDS[name], (metadata["atoms"],))
    if "visibility" in metadata:
        sections[VISIBILITY_CRC] = (np.dtype("<u4"), (metadata["pages"],))
    for name, dtype in OPTIONAL_PAGE_SECTIONS.items():
        if name in metadata:
            sections[name] = (dtype, (metadata["pages"], len(metadata["levels"])))
    if "instances" in metadata:
        count = metadata["instances"]["count"]
        chains = sum(len(p["chains"]) * p["instances"] for p in metadata["prototypes"])
        sections["instances"] = (INSTANCE_DTYPE, (count,))
        sections["instance_chains"] = (np.dtype("<u4"), (chains,))
    return sections

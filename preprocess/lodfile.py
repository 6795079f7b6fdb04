"""
The ``.lod`` file: a memory-mappable store of pages and their levels of detail.

Layout (all little-endian, every section aligned to 64 bytes)::

    header     64 bytes: magic, version, file size, offset/size/CRC-32 of the metadata
    pages      the page table, one record per page (:func:`page_dtype`)
    points_L   for each level L: the packed points of all pages, page after page (16 B each)
    atom_L     for each level L: a representative atom (index within its page) per point (u2)
    element, chain, residue
               per atom (level 0, page after page): element code (u1), chain index (u4),
               residue number (i4)
    metadata   UTF-8 JSON: source, parameters, levels, bounds, tables and the section list

The file knows only bytes, dtypes and offsets; what the fields mean is documented in
:mod:`.pointcode` and :mod:`.levels`. Each page carries one CRC-32 per level (over its points
and atom indices) and one over its atom fields, so a reader checks exactly what it reads.
"""

import glob
import json
import os
import secrets
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import LodFormatError

__all__ = ["MAGIC", "VERSION", "page_dtype", "LodWriter", "LodFile"]

MAGIC = b"MOLODLOD"
VERSION = 1
_HEADER = struct.Struct("<8sIIQQQI")  # magic, version, header size, file size, meta off/size/crc
_HEADER_SIZE = 64
_ALIGN = 64
# flags of the temporary file: a new file, failing where any file or link is at its name
_CREATE_NEW = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
               | getattr(os, "O_BINARY", 0))

#: Per-atom sections and their dtypes.
ATOM_FIELDS = {"element": np.dtype("u1"), "chain": np.dtype("<u4"), "residue": np.dtype("<i4")}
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


def atom_fields_crc(fields):
    """CRC-32 of one page's atom fields, in :data:`ATOM_FIELDS` order."""
    crc = 0
    for name in ATOM_FIELDS:
        crc = zlib.crc32(np.ascontiguousarray(fields[name]).tobytes(), crc)
    return crc


def _remove_stale_partials(path):
    """Remove the temporary files that earlier builds of `path` left when they could not
    clean up (killed with SIGKILL, the machine stopped): those whose process is gone."""
    for stale in path.parent.glob(f".{glob.escape(path.name)}.*.partial"):
        pid = stale.name[len(path.name) + 2:].split(".", 1)[0]
        if pid.isdigit() and not _process_alive(int(pid)):
            stale.unlink(missing_ok=True)


def _process_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's
        return True
    return True


class LodWriter:
    """
    Write a ``.lod`` file atomically: to a temporary name beside `path`, renamed on success and
    removed on any failure, so an interrupted build never leaves a ``.lod`` behind.

    Use as a context manager; call :meth:`write_section` for each section in order, then
    :meth:`finish` with the metadata.
    """

    def __init__(self, path):
        self.path = Path(path)
        # unpredictable, and created only where nothing is (not even a link): a link planted
        # at the name cannot make the build write through it
        self._temporary = self.path.with_name(
            f".{self.path.name}.{os.getpid()}.{secrets.token_hex(8)}.partial")
        self._sections = {}
        self._file = None

    def __enter__(self):
        _remove_stale_partials(self.path)
        try:
            descriptor = os.open(self._temporary, _CREATE_NEW, 0o666)
        except OSError as error:
            raise LodFormatError(f"{self.path}: cannot write ({error.strerror})") from None
        try:  # an interrupt before the with-block owns the file must not leave it behind
            self._file = os.fdopen(descriptor, "wb")
            self._file.write(bytes(_HEADER_SIZE))
        except BaseException:
            if self._file is None:
                os.close(descriptor)
            else:
                self._file.close()
            self._temporary.unlink(missing_ok=True)
            raise
        return self

    def write_section(self, name, array):
        """Append `array` (C order, little-endian dtype) as section `name`."""
        self._pad()
        array = np.ascontiguousarray(array)
        self._sections[name] = {
            "offset": self._file.tell(), "dtype": array.dtype.descr if array.dtype.names
            else array.dtype.str, "shape": list(array.shape),
        }
        self._file.write(memoryview(array).cast("B"))

    def finish(self, metadata):
        self._pad()
        metadata = dict(metadata, sections=self._sections)
        blob = json.dumps(metadata, separators=(",", ":")).encode()
        offset = self._file.tell()
        self._file.write(blob)
        size = self._file.tell()
        self._file.seek(0)
        self._file.write(_HEADER.pack(MAGIC, VERSION, _HEADER_SIZE, size, offset, len(blob),
                                      zlib.crc32(blob)))
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._temporary, self.path)

    def __exit__(self, kind, value, traceback):
        if not self._file.closed:
            self._file.close()
        if self._temporary.exists():
            self._temporary.unlink()
        if isinstance(value, OSError):
            raise LodFormatError(f"{self.path}: cannot write ({value.strerror or value})") from None
        return False

    def _pad(self):
        self._file.write(bytes(-self._file.tell() % _ALIGN))


class LodFile:
    """
    An opened ``.lod`` file. Opening reads the header, metadata and page table only; the
    points of a page's level are mapped from disk when asked for, and checked against their
    CRC on first use.

    Attributes
    ----------
    path : Path
    metadata : dict
    pages : ndarray of :func:`page_dtype`, shape=(n_pages,)
    n_levels : int
    """

    def __init__(self, path):
        self.path = Path(path)
        try:
            size = self.path.stat().st_size
        except OSError:
            raise LodFormatError(f"{self.path}: no such file") from None
        if size < _HEADER_SIZE:
            raise LodFormatError(f"{self.path}: not a .lod file (only {size} bytes)")
        with open(self.path, "rb") as file:
            header = file.read(_HEADER.size)
            magic, version, header_size, file_size, meta_offset, meta_size, meta_crc = (
                _HEADER.unpack(header))
            if magic != MAGIC:
                raise LodFormatError(f"{self.path}: not a .lod file (wrong magic number)")
            if version != VERSION:
                raise LodFormatError(
                    f"{self.path}: .lod version {version} is not supported (this molod reads "
                    f"version {VERSION}); rebuild it from its structure file")
            if size < file_size:
                raise LodFormatError(
                    f"{self.path}: truncated ({size} of {file_size} bytes)")
            if size > file_size or meta_offset + meta_size != file_size:
                raise LodFormatError(f"{self.path}: corrupt header (sizes do not match)")
            file.seek(meta_offset)
            blob = file.read(meta_size)
        if zlib.crc32(blob) != meta_crc:
            raise LodFormatError(f"{self.path}: corrupt metadata (checksum mismatch)")
        self._map = np.memmap(self.path, dtype=np.uint8, mode="r")
        try:
            self.metadata = json.loads(blob)
            self._sections = {
                name: self._section(name, spec, meta_offset)
                for name, spec in self.metadata["sections"].items()
            }
            self.n_levels = len(self.metadata["levels"])
            self.pages = np.array(self._sections["pages"])
            pages_crc = self.metadata["pages_crc"]
        except (KeyError, ValueError, TypeError):
            raise LodFormatError(f"{self.path}: corrupt metadata (missing or malformed fields)") from None
        if zlib.crc32(self.pages.tobytes()) != pages_crc:
            raise LodFormatError(f"{self.path}: corrupt page table (checksum mismatch)")
        self._verified = np.zeros((len(self.pages), self.n_levels), bool)
        self._atoms_verified = np.zeros(len(self.pages), bool)

    def __len__(self):
        return len(self.pages)

    def points(self, page, level):
        """
        Packed points of one page at one level.

        Returns
        -------
        ndarray, dtype=uint32, shape=(k, 4)
            See :func:`.pointcode.unpack_points`; a read-only view of the file.
        """
        return self._page_level(page, level)[0]

    def representative_atoms(self, page, level):
        """Index (within the page) of the atom that stands for each point; uint16, (k,)."""
        return self._page_level(page, level)[1]

    def atom_fields(self, page):
        """Element code, chain index and residue number of the page's atoms (level 0), as a
        dict of arrays of length ``pages["count"][page, 0]``."""
        record = self.pages[page]
        start, count = int(record["offset"][0]), int(record["count"][0])
        fields = {name: self._sections[name][start:start + count] for name in ATOM_FIELDS}
        if not self._atoms_verified[page]:
            if atom_fields_crc(fields) != record["atom_crc"]:
                raise LodFormatError(f"{self.path}: page {page} is corrupt (atom fields)")
            self._atoms_verified[page] = True
        return fields

    def verify(self):
        """
        Check every page's checksums.

        Returns
        -------
        list of str
            One line per corrupt page and level; empty when the file is intact.
        """
        problems = []
        for page in range(len(self.pages)):
            for level in range(self.n_levels):
                try:
                    self._page_level(page, level)
                except LodFormatError as error:
                    problems.append(str(error))
            try:
                self.atom_fields(page)
            except LodFormatError as error:
                problems.append(str(error))
        return problems

    def close(self):
        """Release the mapping; later reads raise."""
        self._sections.clear()
        self._map = None

    def _section(self, name, spec, end):
        """A read-only view of section `name` as its dtype and shape."""
        if isinstance(spec["dtype"], list):  # a record: [name, dtype(, shape)] per field
            dtype = np.dtype([(f[0], f[1], tuple(f[2])) if len(f) == 3 else (f[0], f[1])
                              for f in spec["dtype"]])
        else:
            dtype = np.dtype(spec["dtype"])
        start = int(spec["offset"])
        stop = start + int(np.prod(spec["shape"])) * dtype.itemsize
        if stop > end:
            raise LodFormatError(f"{self.path}: corrupt section table ({name})")
        return self._map[start:stop].view(dtype).reshape(spec["shape"])

    def _page_level(self, page, level):
        record = self.pages[page]
        start, count = int(record["offset"][level]), int(record["count"][level])
        points = self._sections[f"points_{level}"][start:start + count]
        atom = self._sections[f"atom_{level}"][start:start + count]
        if not self._verified[page, level]:
            if page_level_crc(points, atom) != record["crc"][level]:
                raise LodFormatError(f"{self.path}: page {page} is corrupt (level {level})")
            self._verified[page, level] = True
        return points, atom

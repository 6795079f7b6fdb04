"""
Structure file formats: one module per format, one reader class each, and the one table that
maps a file's ending to its format.

Every reader has the same methods (see :class:`~preprocess.formats._common.Reader`):
``model_count()``, ``model_atoms(model, altloc)``, ``list_assemblies()`` and
``assembly_parts(assembly_id, asym)``, so that nothing outside this package asks which format
a file is. biotite is imported only when a file is read.
"""

from pathlib import Path

from ..errors import InputError, file_kind
from ._common import (ALTLOC_POLICIES, MAX_ASSEMBLY_ATOMS, MAX_COORDINATE, AltLocations,
                      AssemblyTooLarge, Part, Reader, one_line)
from .pdb import PDBReader
from .pdbx import BinaryCIFReader, CIFReader

__all__ = ["FORMATS", "open_structure", "structure_format", "format_from_name", "Part",
           "Reader", "AltLocations", "ALTLOC_POLICIES", "AssemblyTooLarge",
           "MAX_ASSEMBLY_ATOMS", "MAX_COORDINATE"]

#: Recognised file name endings (before an optional ``.gz``) and the format each means.
FORMATS = {".pdb": "PDB", ".ent": "PDB", ".cif": "mmCIF", ".mmcif": "mmCIF", ".bcif": "BinaryCIF"}

#: The reader of each format named in :data:`FORMATS`.
_READERS = {reader.format: reader for reader in (PDBReader, CIFReader, BinaryCIFReader)}

# What an unknown ending is told to be instead: ".pdb, .ent, .cif, .mmcif or .bcif".
_EXPECTED = ", ".join(list(FORMATS)[:-1]) + " or " + list(FORMATS)[-1]


def open_structure(path):
    """
    Open a structure file with the reader of its format.

    Parameters
    ----------
    path : str or Path
        A ``.pdb``/``.ent``, ``.cif``/``.mmcif`` or ``.bcif`` file, each optionally ``.gz``
        (the ending decides the format, case-insensitively).

    Returns
    -------
    Reader
        A :class:`~preprocess.formats.pdb.PDBReader`,
        :class:`~preprocess.formats.pdbx.CIFReader` or
        :class:`~preprocess.formats.pdbx.BinaryCIFReader` holding the parsed file.

    Raises
    ------
    InputError
        The file is missing, empty, of an unknown format or cannot be parsed as its format.
    """
    path = Path(path)
    format = structure_format(path)
    try:
        return _READERS[format].read(path, _ending(path)[1])
    except Exception as error:  # biotite raises many types for malformed input
        raise InputError(f"{path}: cannot be read as {format}: {one_line(error)}") from None


def structure_format(path):
    """
    The format of structure file `path` (a name of :data:`FORMATS`), from its ending.

    Raises
    ------
    InputError
        The file is missing, not a regular file (a folder, a FIFO, a device), empty or of an
        unknown format.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: {file_kind(path.stat().st_mode)}, not a structure file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: file is empty")
    format = format_from_name(path)
    if format is None:
        raise InputError(
            f"{path}: unknown format '{''.join(path.suffixes) or path.name}' "
            f"(expected {_EXPECTED}, optionally .gz)"
        )
    return format


def format_from_name(path):
    """The format (a name of :data:`FORMATS`) that the ending of `path` means, or None."""
    return FORMATS.get(_ending(Path(path))[0])


def _ending(path):
    """
    The format ending of `path`, lower case, and whether a ``.gz`` follows it.

    ``1sva.CIF.gz`` -> ``(".cif", True)``; ``x.gz`` -> ``("", True)``; ``x`` -> ``("", False)``.
    """
    suffixes = [s.lower() for s in path.suffixes]
    compressed = suffixes[-1:] == [".gz"]
    if compressed:
        suffixes = suffixes[:-1]
    return (suffixes[-1] if suffixes else ""), compressed

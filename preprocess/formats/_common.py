"""
What every format reader shares: the :class:`Part` it describes an assembly with, the
:class:`Reader` base that checks a model the same way for every format, and the one-line
rendering of biotite's errors.
"""

import gzip
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["Part", "Reader", "AssemblyTooLarge", "MAX_ASSEMBLY_ATOMS", "check_assembly_size",
           "one_line"]

#: The most atoms an assembly may expand to unless the caller allows more: about 11 GB at the
#: build's peak of some 110 bytes per atom (1M4X assembly 1, 16.3 M atoms, peaks at 1.8 GB).
MAX_ASSEMBLY_ATOMS = 10**8


class AssemblyTooLarge(InputError):
    """An assembly that would expand to more atoms than allowed, refused before anything of
    that size is allocated; `atoms` and `copies` say how large it is."""

    def __init__(self, message, atoms, copies):
        super().__init__(message)
        self.atoms = atoms
        self.copies = copies


def check_assembly_size(path, assembly_id, atoms, copies, max_atoms):
    """Raise :class:`AssemblyTooLarge` when `atoms` (the assembly's, `copies` copies of parts of
    the model) exceed `max_atoms`. Each format calls it before it makes the copies' operators
    (:meth:`Part.atoms` counts a part's)."""
    if atoms > max_atoms:
        raise AssemblyTooLarge(
            f"{path}: assembly '{assembly_id}' expands to {atoms:,} atoms ({copies:,} copies), "
            f"more than the limit of {max_atoms:,} (preprocess build --max-atoms raises it)",
            atoms, copies)


@dataclass(frozen=True)
class Part:
    """
    Atoms of a model that a set of operators copies (one REMARK 350 chain list or one
    ``pdbx_struct_assembly_gen`` row).

    Attributes
    ----------
    mask : ndarray, dtype=bool, shape=(m,)
        Which of the model's `m` atoms the operators apply to.
    rotation : ndarray, dtype=float64, shape=(k, 3, 3)
        Rotation (or any linear part) of each of the `k` operators.
    translation : ndarray, dtype=float64, shape=(k, 3)
        Translation of each operator, in Å, applied after `rotation`.
    operator_names : tuple of str
        `k` names, e.g. ``"12"``, or ``"1x61"`` for a product of operators; ``""`` for the
        identity of the deposited model.
    """

    mask: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    operator_names: tuple

    @property
    def atoms(self):
        """Atoms of its copies: the selected atoms times the operators."""
        return len(self.operator_names) * int(self.mask.sum())


#: The largest coordinate magnitude accepted, Å (0.1 mm: beyond whole cells; float32 keeps
#: 0.01 Å there).
MAX_COORDINATE = 1e6


class Reader:
    """
    One opened structure file of one format.

    A subclass sets `format` (its name in :data:`preprocess.formats.FORMATS`) and `mode` (how
    its files are opened), and implements :meth:`_parse`, :meth:`model_count`,
    :meth:`_structure`, :meth:`list_assemblies` and :meth:`_parts`; the checks every format
    needs (model range, empty models, missing, non-finite or far-off coordinates, unknown
    assemblies) live here so that they, and their messages, are the same for all formats; a
    format whose files can leave a coordinate out says where in :meth:`_missing_coordinates`.

    Attributes
    ----------
    path : Path
        The file, for error messages.
    file : object
        The biotite file object parsed from it.
    """

    #: The format's name, as in :data:`preprocess.formats.FORMATS`.
    format = None
    #: The mode files of this format are opened in (``"rt"`` or ``"rb"``).
    mode = "rt"

    def __init__(self, path, file):
        self.path = path
        self.file = file

    @classmethod
    def read(cls, path, compressed):
        """
        Parse `path` (gzip-compressed when `compressed`) as this format.

        Raises whatever the parser raises for malformed input; the caller words it.
        """
        opener = gzip.open if compressed else open
        with opener(path, cls.mode) as stream:
            return cls(path, cls._parse(stream))

    def model_atoms(self, model):
        """
        Model `model` as a biotite ``AtomArray`` (with ``label_asym_id`` for PDBx files).

        Parameters
        ----------
        model : int
            Model number, starting at 1.

        Raises
        ------
        InputError
            The file is not a structure, has no atoms, no such model, or atoms without
            coordinates, with non-finite ones or ones beyond ±:data:`MAX_COORDINATE` Å (they
            would be drawn nowhere, or at the origin, or ruin the precision of all others).
        """
        try:
            count = self.model_count()
        except Exception as error:
            raise InputError(f"{self.path}: not a structure ({one_line(error)})") from None
        if count == 0:
            raise InputError(f"{self.path}: contains no atoms")
        if not 1 <= model <= count:
            raise InputError(f"{self.path}: no model {model} (the file has {count})")
        missing, where = self._missing_coordinates(model)
        if missing:
            raise InputError(f"{self.path}: {missing} atom(s) of model {model} without "
                             f"coordinates (first: {where})")
        try:
            atoms = self._structure(model)
        except Exception as error:
            raise InputError(f"{self.path}: cannot read model {model}: {one_line(error)}") from None
        if atoms.array_length() == 0:
            raise InputError(f"{self.path}: contains no atoms")
        finite = np.isfinite(atoms.coord).all(axis=1)
        if not finite.all():
            first = int(np.flatnonzero(~finite)[0])
            raise InputError(
                f"{self.path}: {int((~finite).sum())} atom(s) with non-finite coordinates "
                f"(first: atom {first + 1}, {atoms.atom_name[first]} of residue "
                f"{atoms.res_name[first]} {atoms.res_id[first]})"
            )
        far = np.abs(atoms.coord).max(axis=1) > MAX_COORDINATE
        if far.any():
            first = int(np.flatnonzero(far)[0])
            raise InputError(
                f"{self.path}: {int(far.sum())} atom(s) with coordinates beyond "
                f"±{MAX_COORDINATE:g} Å (first: atom {first + 1}, {atoms.atom_name[first]} at "
                f"({', '.join(f'{v:.4g}' for v in atoms.coord[first])}))"
            )
        return atoms

    def _missing_coordinates(self, model):
        """How many atoms of `model` the file gives no coordinate for, and where the first
        is; (0, None) for formats that cannot leave one out."""
        return 0, None

    def assembly_parts(self, assembly_id, asym, max_atoms=MAX_ASSEMBLY_ATOMS):
        """
        The parts (atom selection + operators) that build assembly `assembly_id`.

        Parameters
        ----------
        assembly_id : str or int
        asym : AtomArray, shape=(m,)
            The model the assembly is built from, as :meth:`model_atoms` returns it.
        max_atoms : int
            The most atoms the assembly may expand to.

        Returns
        -------
        list of Part
            Their masks have shape ``(m,)``.

        Raises
        ------
        InputError
            The file defines no such assembly, or defines it badly.
        AssemblyTooLarge
            It expands to more than `max_atoms` (found before its copies are made).
        """
        assembly_id = str(assembly_id)
        if assembly_id not in self.list_assemblies():
            available = ", ".join(self.list_assemblies()) or "none"
            raise InputError(f"{self.path}: no assembly '{assembly_id}' (available: {available})")
        return self._parts(assembly_id, asym, max_atoms)

    # The format-specific part: one small method each.

    @staticmethod
    def _parse(stream):
        """The biotite file object read from the open `stream`."""
        raise NotImplementedError

    def model_count(self):
        """Number of models in the file."""
        raise NotImplementedError

    def list_assemblies(self):
        """Assembly id -> description (``""`` where the format has none)."""
        raise NotImplementedError

    def _structure(self, model):
        """Model `model` (checked to exist) as a biotite ``AtomArray``."""
        raise NotImplementedError

    def _parts(self, assembly_id, asym, max_atoms):
        """The parts of assembly `assembly_id` (checked to exist), refused with
        :func:`check_assembly_size` beyond `max_atoms`; see :meth:`assembly_parts`."""
        raise NotImplementedError


def one_line(error):
    """`error`'s message on one line (biotite's span several), or its type when it has none."""
    text = " ".join(str(error).split())
    return text or type(error).__name__

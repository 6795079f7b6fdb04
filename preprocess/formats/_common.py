"""
What every format reader shares: the :class:`Part` it describes an assembly with, the
:class:`Reader` base that checks a model, and resolves its alternate locations
(:class:`AltLocations`), the same way for every format, and the one-line rendering of
biotite's errors.
"""

import gzip
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError

__all__ = ["Part", "Reader", "AltLocations", "ALTLOC_POLICIES", "AssemblyTooLarge",
           "MAX_ASSEMBLY_ATOMS", "check_assembly_size", "chain_entities", "first_five",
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


def check_assembly_size(path, assembly_id, atoms, copies, max_atoms, max_copies=None):
    """Raise :class:`AssemblyTooLarge` when `atoms` (the assembly's, `copies` copies of parts of
    the model) exceed `max_atoms`, or `copies` exceed `max_copies` (None: any number). Each
    format calls it before it makes the copies' operators (:meth:`Part.atoms` counts a
    part's)."""
    if max_copies is not None and copies > max_copies:
        raise AssemblyTooLarge(
            f"{path}: assembly '{assembly_id}' has {copies:,} copies, more than the limit of "
            f"{max_copies:,} instances", atoms, copies)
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
    model : int, optional
        The model whose chains the operators copy, where the row names one (an ensemble,
        :meth:`Reader.assembly_models`); None where they copy the model asked for.
    """

    mask: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    operator_names: tuple
    model: int = None

    @property
    def atoms(self):
        """Atoms of its copies: the selected atoms times the operators."""
        return len(self.operator_names) * int(self.mask.sum())


#: How alternate locations are resolved, as biotite's ``altloc`` option: keep the first
#: location of each residue, the one of highest occupancy in each residue, or every one as an
#: atom of its own.
ALTLOC_POLICIES = ("first", "occupancy", "all")

# Alternate location ids that mean "none" (PDB blank, PDBx '.' and '?').
_NO_ALTLOC = [".", "?", " ", ""]


@dataclass(frozen=True)
class AltLocations:
    """
    What the alternate-location policy did to one model (the asymmetric unit, before any
    assembly copies it).

    Attributes
    ----------
    policy : str
        One of :data:`ALTLOC_POLICIES`.
    atoms_with_altloc : int
        Atom records of the model with an alternate location id (not blank, ``.`` or ``?``).
    left_out : int
        Of those, how many the policy left out (0 for ``"all"``).
    """

    policy: str
    atoms_with_altloc: int
    left_out: int

    def as_dict(self):
        """``{"policy": ..., "atoms_with_altloc": ..., "left_out": ...}``, as the ``.lod``
        metadata stores it."""
        return asdict(self)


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

    def model_atoms(self, model, altloc="first"):
        """
        Model `model` as a biotite ``AtomArray`` (with ``label_asym_id`` for PDBx files),
        its alternate locations resolved by `altloc`.

        Parameters
        ----------
        model : int
            Model number, starting at 1.
        altloc : {"first", "occupancy", "all"}
            Which alternate locations to keep (see :data:`ALTLOC_POLICIES`).

        Returns
        -------
        atoms : AtomArray, shape=(m,)
            The kept atoms, coordinates in Å.
        altlocs : AltLocations
            How many atoms of the model have alternate locations, and how many were left out.

        Raises
        ------
        InputError
            The file is not a structure, has no atoms, no such model, or atoms without
            coordinates, with non-finite ones or ones beyond ±:data:`MAX_COORDINATE` Å (they
            would be drawn nowhere, or at the origin, or ruin the precision of all others);
            or `altloc` is not a policy.
        """
        if altloc not in ALTLOC_POLICIES:
            raise InputError(f"unknown alternate-location policy '{altloc}' (choose from "
                             f"{', '.join(ALTLOC_POLICIES)})")
        try:
            count = self.model_count()
        except InputError:
            raise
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
            atoms = self._structure(model, altloc)
        except Exception as error:
            raise InputError(f"{self.path}: cannot read model {model}: {one_line(error)}") from None
        atoms, altlocs = _resolve_altlocs(atoms, altloc)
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
        return atoms, altlocs

    def assembly_atoms(self, assembly_id, model, altloc="first"):
        """
        The atoms assembly `assembly_id` is built from: model `model`, or, where the
        assembly's rows bind their operators to models (an ensemble of ingredients,
        :meth:`assembly_models`), every model they name.

        Parameters
        ----------
        assembly_id : str or None
            None for the deposited model.
        model : int
            The model read where the assembly names none.
        altloc : {"first", "occupancy", "all"}

        Returns
        -------
        atoms : AtomArray, shape=(m,)
            As :meth:`model_atoms`; an ensemble's models one after another, with an
            ``ensemble_model`` annotation (each atom's model number) and its chains named
            ``<ingredient>/<chain>`` (:meth:`ingredient_names`), so that the same chain id
            in two models names two chains.
        altlocs : AltLocations
            Summed over the models read.

        Raises
        ------
        InputError
            As :meth:`model_atoms`; also an assembly row that names a model the file lacks.
        """
        models = None if assembly_id is None else self.assembly_models(self._known(assembly_id))
        if models is None:
            return self.model_atoms(model, altloc)
        from biotite.structure import concatenate

        count = self.model_count()
        lacking = [m for m in models if not 1 <= m <= count]
        if lacking:
            raise InputError(f"{self.path}: assembly '{assembly_id}' copies model {lacking[0]}, "
                             f"which the file lacks (it has {count})")
        names = self.ingredient_names()
        read, altlocs = [], []
        for number in models:
            atoms, found = self.model_atoms(number, altloc)
            atoms.set_annotation("ensemble_model", np.full(atoms.array_length(), number))
            atoms.chain_id = np.char.add(f"{names[number]}/", atoms.chain_id.astype(str))
            read.append(atoms)
            altlocs.append(found)
        return concatenate(read), AltLocations(
            altloc, sum(a.atoms_with_altloc for a in altlocs), sum(a.left_out for a in altlocs))

    def assembly_models(self, assembly_id):
        """The models (sorted, unique) whose chains assembly `assembly_id`'s rows copy, where
        its rows name models; None where they copy the model the caller reads (every
        standard file)."""
        return None

    def assembly_reading(self, assembly_id, asym):
        """
        How assembly `assembly_id`'s rows are read, for ``inspect``: ``models``, the column
        that binds rows to models (None where the rows copy the model read), and ``chains``,
        what their chain lists name.

        `asym` is what :meth:`assembly_atoms` gave for it.
        """
        return {"models": None, "chains": self._chain_reading(assembly_id, asym)}

    def _chain_reading(self, assembly_id, asym):
        """What assembly `assembly_id`'s chain lists name (an ``atom_site`` column, or the
        format's field)."""
        raise NotImplementedError

    def ingredient_names(self):
        """Model number -> the name of the ingredient it holds in an ensemble: the file's
        name for it where it gives every model a distinct one, else ``model N``."""
        return {number: f"model {number}" for number in range(1, self.model_count() + 1)}

    def _missing_coordinates(self, model):
        """How many atoms of `model` the file gives no coordinate for, and where the first
        is; (0, None) for formats that cannot leave one out."""
        return 0, None

    def entities(self, asym):
        """
        The entity (molecule) of each atom of a model, as Mol* and ChimeraX name them: one
        per distinct polymer, one per kind of ligand, one for the water.

        Parameters
        ----------
        asym : AtomArray, shape=(m,)
            As :meth:`model_atoms` returns it.

        Returns
        -------
        code : ndarray, dtype=int64, shape=(m,)
            Index of each atom's entity in `table`.
        table : list of (str, str)
            Each entity's id and description, in the order of their ids in the file.
        """
        return chain_entities(asym, {})

    def assembly_parts(self, assembly_id, asym, max_atoms=MAX_ASSEMBLY_ATOMS, max_copies=None):
        """
        The parts (atom selection + operators) that build assembly `assembly_id`.

        Parameters
        ----------
        assembly_id : str or int
        asym : AtomArray, shape=(m,)
            The model the assembly is built from, as :meth:`model_atoms` returns it.
        max_atoms : int
            The most atoms the assembly may expand to.
        max_copies : int, optional
            The most copies (operators, summed over its parts) it may have.

        Returns
        -------
        list of Part
            Their masks have shape ``(m,)``.

        Raises
        ------
        InputError
            The file defines no such assembly, or defines it badly.
        AssemblyTooLarge
            It expands to more than `max_atoms`, or has more than `max_copies` copies (found
            before its copies are made).
        """
        return self._parts(self._known(assembly_id), asym, max_atoms, max_copies)

    def _known(self, assembly_id):
        """`assembly_id` as a string, refused where the file defines no such assembly."""
        assembly_id = str(assembly_id)
        if assembly_id not in self.list_assemblies():
            available = ", ".join(self.list_assemblies()) or "none"
            raise InputError(f"{self.path}: no assembly '{assembly_id}' (available: {available})")
        return assembly_id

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

    def _structure(self, model, altloc):
        """Model `model` (checked to exist) as a biotite ``AtomArray`` with every alternate
        location and an ``altloc_id`` annotation, and an ``occupancy`` one when `altloc` is
        ``"occupancy"`` and the file has occupancies."""
        raise NotImplementedError

    def _parts(self, assembly_id, asym, max_atoms, max_copies):
        """The parts of assembly `assembly_id` (checked to exist), refused with
        :func:`check_assembly_size` beyond `max_atoms` or `max_copies`; see
        :meth:`assembly_parts`."""
        raise NotImplementedError


def _resolve_altlocs(atoms, policy):
    """
    Keep the alternate locations of `atoms` that `policy` asks for, with biotite's own
    filters (those its readers apply).

    Parameters
    ----------
    atoms : AtomArray, shape=(n,)
        Every atom record of a model, with an ``altloc_id`` annotation (and ``occupancy`` for
        ``"occupancy"``; without it the first location is kept, as biotite does).
    policy : {"first", "occupancy", "all"}

    Returns
    -------
    atoms : AtomArray, shape=(m,)
    altlocs : AltLocations
    """
    from biotite.structure import filter_first_altloc, filter_highest_occupancy_altloc

    altloc_ids = atoms.altloc_id
    with_altloc = int(np.count_nonzero(~np.isin(altloc_ids, _NO_ALTLOC)))
    # biotite's filters walk the residues in Python: skipped when there is nothing to choose
    if with_altloc and policy != "all":
        if policy == "occupancy" and "occupancy" in atoms.get_annotation_categories():
            keep = filter_highest_occupancy_altloc(atoms, altloc_ids, atoms.occupancy)
        else:
            keep = filter_first_altloc(atoms, altloc_ids)
        left_out = int(np.count_nonzero(~keep))
        atoms = atoms[keep]
    else:
        left_out = 0
    return atoms, AltLocations(policy, with_altloc, left_out)


#: Residue names of water (PDB and PDBx; D2O and two older spellings).
WATER_NAMES = ("HOH", "WAT", "H2O", "DOD")


def chain_entities(asym, molecules):
    """
    Entities of a model whose file does not give them per atom (PDB files), as Mol* makes
    them: the polymer atoms of a chain belong to its molecule (`molecules`, from COMPND), or
    to an entity of that chain alone; the other hetero residues form one entity per residue
    name, and the water one.

    Parameters
    ----------
    asym : AtomArray, shape=(m,)
    molecules : dict
        Chain id -> (molecule id, description).

    Returns
    -------
    code, table
        As :meth:`Reader.entities`: polymers first (by molecule id, then chain), then
        ligands (by name), then water; only entities that have atoms.
    """
    water = np.isin(asym.res_name, WATER_NAMES)
    polymer = ~water & ~asym.hetero
    chain_ids, chain_code = np.unique(asym.chain_id, return_inverse=True)
    names, name_code = np.unique(asym.res_name, return_inverse=True)
    rows = {}  # (order, id, description) -> index

    def entity(order, entity_id, description):
        return rows.setdefault((order, entity_id, description), len(rows))

    by_chain = np.array([entity((0, *_id_order(molecules[c][0])), *molecules[c])
                         if c in molecules else entity((1, index), f"chain {c}", f"chain {c}")
                         for index, c in enumerate(chain_ids.tolist())], np.int64)
    by_name = np.array([entity((3,), "water", "water") if name in WATER_NAMES
                        else entity((2, name), name, name) for name in names.tolist()], np.int64)
    code = np.where(polymer, by_chain[chain_code], by_name[name_code])
    keys = list(rows)
    order = sorted(range(len(keys)), key=lambda index: keys[index][0])
    rank = np.empty(len(keys), np.int64)
    rank[order] = np.arange(len(keys))
    used, code = np.unique(rank[code], return_inverse=True)
    return code, [keys[order[index]][1:] for index in used.tolist()]


def _id_order(entity_id):
    """Ids sort as numbers where they are, before those that are not."""
    return (0, int(entity_id), "") if entity_id.isdigit() else (1, 0, entity_id)


def first_five(names):
    """``a, b, c, d, e and 7 more``: the first five of `names` and how many others, for a
    message that names what is wrong without listing thousands."""
    return ", ".join(names[:5]) + (f" and {len(names) - 5:,} more" if len(names) > 5 else "")


def one_line(error):
    """`error`'s message on one line (biotite's span several), or its type when it has none."""
    text = " ".join(str(error).split())
    return text or type(error).__name__

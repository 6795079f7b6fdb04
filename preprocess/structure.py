"""
Reading molecular structures (PDB, mmCIF, BinaryCIF, each optionally gzip-compressed) into
compact atom arrays, with biological assemblies expanded.

Files are parsed by biotite, through the reader of their format (:mod:`preprocess.formats`),
which also describes each assembly as parts: atom selections, each with its operators
(:class:`~preprocess.formats.Part`). Assemblies are expanded here rather than with biotite's
``get_assembly`` because that builds every copy as a full ``AtomArray`` with string
annotations, which does not fit in memory for assemblies of 10^7 atoms; we keep only the
fields molod draws and transform coordinates in vectorised chunks.
"""

import warnings
from dataclasses import dataclass

import numpy as np

from .elements import canonical_symbols, vdw_radii
from .errors import InputError
from .instancing import rotation_deviation
from .lodcheck import MAX_INSTANCES, ROTATION_TOLERANCE
from .formats import (ALTLOC_POLICIES, FORMATS, MAX_ASSEMBLY_ATOMS, MAX_COORDINATE,
                      AltLocations, AssemblyTooLarge, Part, open_structure)

__all__ = ["Atoms", "Instances", "ReadReport", "read_structure", "read_instances", "joined_atoms",
           "inspect_structure", "list_assemblies", "FORMATS", "MAX_ASSEMBLY_ATOMS",
           "MAX_INSTANCES", "AssemblyTooLarge", "AltLocations", "ALTLOC_POLICIES"]

# Largest number of atoms transformed in one vectorised step while expanding an assembly;
# bounds the float64 temporaries to ~100 MB.
_EXPAND_CHUNK_ATOMS = 4_000_000


@dataclass(frozen=True)
class Atoms:
    """
    The atoms of a structure, as the rest of molod uses them.

    Attributes
    ----------
    position : ndarray, dtype=float32, shape=(n, 3)
        Atom centres in Å.
    radius : ndarray, dtype=float32, shape=(n,)
        Van der Waals radii in Å.
    element : ndarray, dtype=uint8, shape=(n,)
        Index of each atom's element in `element_symbols`.
    chain : ndarray, dtype=uint32, shape=(n,)
        Index of each atom's chain in `chain_names`. Each copy of a chain in an assembly is a
        chain of its own, named ``<chain>_<operator>``.
    residue : ndarray, dtype=int32, shape=(n,)
        Residue sequence number (author numbering).
    element_symbols : tuple of str
    chain_names : tuple of str
    residue_name : ndarray, dtype=uint16, shape=(n,), optional
        Index of each atom's residue name (``ALA``, ``DG``, ``HOH``) in `residue_names`.
    residue_names : tuple of str, optional
    entity : ndarray, dtype=uint16, shape=(n,), optional
        Index of each atom's entity (molecule) in `entities`.
    entities : tuple of (str, str), optional
        Each entity's id and description (PDBx ``entity.id`` and ``pdbx_description``).
    b_factor : ndarray, dtype=float32, shape=(n,), optional
        Isotropic B-factor in Å² (for predicted models, the confidence stored in its place).

    The optional fields are None where the source has none of them (atoms made by a script,
    a file without B-factors).
    """

    position: np.ndarray
    radius: np.ndarray
    element: np.ndarray
    chain: np.ndarray
    residue: np.ndarray
    element_symbols: tuple
    chain_names: tuple
    residue_name: np.ndarray = None
    residue_names: tuple = None
    entity: np.ndarray = None
    entities: tuple = None
    b_factor: np.ndarray = None

    def __len__(self):
        return len(self.position)

    def take(self, index):
        """Atoms at `index` (an index or mask array), sharing the symbol and chain tables."""
        def taken(values):
            return None if values is None else values[index]

        return Atoms(
            self.position[index], self.radius[index], self.element[index], self.chain[index],
            self.residue[index], self.element_symbols, self.chain_names,
            taken(self.residue_name), self.residue_names, taken(self.entity), self.entities,
            taken(self.b_factor),
        )


def joined_atoms(chunks):
    """
    One :class:`Atoms` of chunks that each have tables of their own (element symbols, chain
    names, residue names, entities): a name two chunks share is one entry, each table in the
    order its names first come, as the out-of-core build joins them; an optional field that
    some chunk lacks is left out.

    Parameters
    ----------
    chunks : iterable of Atoms

    Returns
    -------
    Atoms
    """
    chunks = list(chunks)
    if len(chunks) == 1:
        return chunks[0]

    def joined(codes_name, table_name):
        present = [getattr(chunk, codes_name) is not None for chunk in chunks]
        if not all(present):
            return None, None
        names, codes = {}, []
        dtype = getattr(chunks[0], codes_name).dtype
        for chunk in chunks:
            table = getattr(chunk, table_name)
            code_of = np.array([names.setdefault(name, len(names)) for name in table], dtype)
            codes.append(code_of[getattr(chunk, codes_name)])
        return np.concatenate(codes), tuple(names)

    def stacked(name):
        values = [getattr(chunk, name) for chunk in chunks]
        return None if any(value is None for value in values) else np.concatenate(values)

    element, element_symbols = joined("element", "element_symbols")
    chain, chain_names = joined("chain", "chain_names")
    residue_name, residue_names = joined("residue_name", "residue_names")
    entity, entities = joined("entity", "entities")
    return Atoms(stacked("position"), stacked("radius"), element, chain, stacked("residue"),
                 element_symbols, chain_names, residue_name, residue_names, entity, entities,
                 stacked("b_factor"))


@dataclass(frozen=True)
class ReadReport:
    """
    What :func:`read_structure` found besides the atoms.

    Attributes
    ----------
    altlocs : AltLocations
        Atoms with alternate locations and those left out, counted in the model (the
        asymmetric unit), before an assembly copies it.
    assembly_name : str
        The file's description of the assembly, as words (``""`` for the deposited model or
        where the file gives none, as PDB files do).
    """

    altlocs: AltLocations
    assembly_name: str


@dataclass(frozen=True)
class Instances:
    """
    An assembly as what it copies: each distinct atom selection of its operators (a
    prototype) once, in the model's coordinates, and each copy as a prototype with a rigid
    transform.

    Attributes
    ----------
    prototypes : tuple of Atoms
        The atoms of each prototype, in the model's order. Their `chain` indexes the
        prototype's own chains, whose `chain_names` are the model's chain ids.
    prototype : ndarray, dtype=int64, shape=(k,)
        Each instance's prototype, instances in the order a flattened build copies them
        (part by part, operator by operator).
    rotation : ndarray, dtype=float64, shape=(k, 3, 3)
    translation : ndarray, dtype=float64, shape=(k, 3)
        Each instance places its prototype's atom x at ``rotation @ x + translation`` (Å).
    chains : ndarray, dtype=uint32, shape=(c,)
        The assembly chain (index into `chain_names`) of each instance's chains, instance
        after instance: chain j of instance i's prototype is ``chains[s + j]``, s the number
        of chains of the instances before it.
    chain_names : tuple of str
        The assembly's chains, ``<chain>_<operator>``, named and ordered as a flattened build
        (:func:`read_structure`) names them.
    ingredients : tuple of (int, str) or None
        In an ensemble (an assembly whose rows copy models of their own), each prototype's
        model and the name of the ingredient it holds
        (:meth:`~.formats.Reader.ingredient_names`); None for every other assembly.
    """

    prototypes: tuple
    prototype: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    chains: np.ndarray
    chain_names: tuple
    ingredients: tuple = None

    def __len__(self):
        return len(self.prototype)

    @property
    def atoms(self):
        """Atoms of every copy together (what a flattened build holds)."""
        sizes = np.array([len(p) for p in self.prototypes], np.int64)
        return int(sizes[self.prototype].sum())


def read_instances(path, assembly, model=1, max_atoms=MAX_ASSEMBLY_ATOMS, altloc="first",
                   max_instances=MAX_INSTANCES):
    """
    Read a biological assembly as prototypes and instances (:class:`Instances`), without
    copying its atoms.

    Parameters
    ----------
    path : str or Path
    assembly : str
        Assembly id.
    model : int
    max_atoms : int
        The most atoms the prototypes may hold together (what is stored).
    altloc : {"first", "occupancy", "all"}
        As for :func:`read_structure`.
    max_instances : int
        The most copies the assembly may have, refused before their operators are formed.

    Returns
    -------
    instances : Instances
    report : ReadReport

    Raises
    ------
    InputError
        As :func:`read_structure`; also an operator that is not a rotation (a scale, a shear,
        a singular or non-finite matrix: build it with ``--flatten``), or one that places the
        atoms beyond ±:data:`~.formats.MAX_COORDINATE` Å.
    """
    source = open_structure(path)
    asym, altlocs = source.assembly_atoms(assembly, model, altloc)
    parts = source.assembly_parts(assembly, asym, max_atoms=np.iinfo(np.int64).max,
                                  max_copies=max_instances)
    name = _words(source.list_assemblies()[str(assembly)])
    parts = [part for part in parts if part.mask.any()]
    if not parts:
        raise InputError(f"{path}: assembly '{assembly}' selects no atoms of model {model}")
    masks, models = {}, {}  # a selection copied by several parts is one prototype
    for part in parts:
        masks.setdefault(part.mask.tobytes(), part.mask)
        models.setdefault(part.mask.tobytes(), part.model)
    stored = sum(int(mask.sum()) for mask in masks.values())
    if stored > max_atoms:
        raise AssemblyTooLarge(f"{path}: assembly '{assembly}' stores {stored:,} atoms, more "
                               f"than the limit of {max_atoms:,} (preprocess build --max-atoms "
                               "raises it)", stored, sum(len(p.operator_names) for p in parts))
    entities = source.entities(asym)
    prototypes = [_expand(path, asym, [_identity_part(asym, mask)], entities)
                  for mask in masks.values()]
    index_of = {key: index for index, key in enumerate(masks)}
    chain_ids, chain_code = np.unique(asym.chain_id, return_inverse=True)
    chain_names, prototype, rotation, translation, chains = {}, [], [], [], []
    for part in parts:
        p = index_of[part.mask.tobytes()]
        present = np.unique(chain_code[part.mask])
        _check_rigid(path, part)
        low, high = prototypes[p].position.min(axis=0), prototypes[p].position.max(axis=0)
        corners = np.array(np.meshgrid(*zip(low, high), indexing="ij")).reshape(3, -1).T
        placed = np.einsum("kij,mj->kmi", part.rotation, corners.astype(np.float64))
        _check_placed(path, placed + part.translation[:, None, :], part.operator_names)
        table = _chain_table(part, present, chain_ids, chain_names)
        prototype.append(np.full(len(part.operator_names), p, np.int64))
        rotation.append(part.rotation)
        translation.append(part.translation)
        chains.append(table[:, present].reshape(-1))
    instances = Instances(
        prototypes=tuple(prototypes), prototype=np.concatenate(prototype),
        rotation=np.concatenate(rotation).astype(np.float64),
        translation=np.concatenate(translation).astype(np.float64),
        chains=np.concatenate(chains).astype(np.uint32), chain_names=tuple(chain_names),
        ingredients=_ingredients(source, models.values()))
    return instances, ReadReport(altlocs, name)


def _ingredients(source, models):
    """(model, ingredient name) of each of `models` (those of an ensemble's prototypes), or
    None where they are not an ensemble's (all None)."""
    models = list(models)
    if all(model is None for model in models):
        return None
    names = source.ingredient_names()
    return tuple((model, names[model]) for model in models)


def _check_rigid(path, part):
    """Refuse operators of `part` that are not rotations (within
    :data:`ROTATION_TOLERANCE`): an instance may only turn and move its prototype."""
    bad = ~(rotation_deviation(part.rotation) <= ROTATION_TOLERANCE)  # NaN compares False
    if bad.any():
        raise InputError(
            f"{path}: assembly operator {part.operator_names[int(np.flatnonzero(bad)[0])]} is "
            f"not a rotation (singular, scaled, sheared or not finite; {int(bad.sum())} "
            "operator(s) are); build it with --flatten")


def read_structure(path, assembly=None, model=1, max_atoms=MAX_ASSEMBLY_ATOMS, altloc="first",
                   return_report=False):
    """
    Read the atoms of one model of a structure file, optionally as a biological assembly.

    Parameters
    ----------
    path : str or Path
        A ``.pdb``/``.ent``, ``.cif``/``.mmcif`` or ``.bcif`` file, each optionally ``.gz``.
    assembly : str, optional
        Assembly id (REMARK 350 ``BIOMOLECULE`` or ``pdbx_struct_assembly.id``) to expand;
        the deposited coordinates when omitted.
    model : int
        Model number, starting at 1.
    max_atoms : int
        The most atoms an assembly may expand to; a larger one is refused before its copies
        are made.
    altloc : {"first", "occupancy", "all"}
        Atoms at alternate locations: keep the first location of each residue, the one of
        highest occupancy in each residue, or every location as an atom of its own
        (biotite's ``altloc``).
    return_report : bool
        Also return a :class:`ReadReport`.

    Returns
    -------
    atoms : Atoms
    report : ReadReport
        Only with `return_report`.

    Raises
    ------
    InputError
        The file is missing, empty, of an unknown format, not a structure, has no atoms,
        non-finite coordinates, or no such model or assembly, or the assembly is malformed or
        larger than `max_atoms` (:class:`~.formats.AssemblyTooLarge`), or `altloc` is not one
        of :data:`ALTLOC_POLICIES`.
    """
    atoms, report = _read(open_structure(path), assembly, model, max_atoms, altloc)
    return (atoms, report) if return_report else atoms


def _read(source, assembly, model, max_atoms, altloc):
    """:func:`read_structure` of an opened file: the atoms and their :class:`ReadReport`."""
    asym, altlocs = source.assembly_atoms(assembly, model, altloc)
    if assembly is None:
        parts, name = [_identity_part(asym)], ""
    else:
        parts = source.assembly_parts(assembly, asym, max_atoms)
        name = _words(source.list_assemblies()[str(assembly)])
    atoms = _expand(source.path, asym, parts, source.entities(asym))
    if len(atoms) == 0:
        raise InputError(f"{source.path}: assembly '{assembly}' selects no atoms of model "
                         f"{model}")
    return atoms, ReadReport(altlocs, name)


def list_assemblies(path):
    """
    The biological assemblies a structure file defines, without reading its atoms.

    Returns
    -------
    dict
        Assembly id -> description (empty for PDB files, whose REMARK 350 has none).
    """
    return open_structure(path).list_assemblies()


def inspect_structure(path, assembly=None, model=1, altloc="first"):
    """
    Describe a structure file without building anything from it.

    Returns
    -------
    dict
        ``file``, ``format``, ``models``, ``model``, ``assembly``, ``atoms`` and ``chains`` (of
        the chosen model or assembly), ``bounds`` (``min``/``max`` in Å), ``elements``
        (symbol -> count), ``altloc`` (:meth:`AltLocations.as_dict`, counted in the models
        read, before an assembly copies them) and ``assemblies``: each with ``id``, ``name``,
        ``operators``, ``chains`` (None for one too large to build), ``atoms``, ``reading``
        (how its rows were read, :meth:`~.formats.Reader.assembly_reading`) and
        ``ingredients`` (for an ensemble, each model's ``model``, ``name``, ``atoms`` of one
        copy and ``copies``; None for any other assembly).
    """
    source = open_structure(path)
    atoms, report = _read(source, assembly, model, MAX_ASSEMBLY_ATOMS, altloc)
    symbols, counts = np.unique(atoms.element, return_counts=True)
    return {
        "file": str(path),
        "format": source.format,
        "models": source.model_count(),
        "model": model,
        "assembly": assembly,
        "atoms": len(atoms),
        "chains": int(len(np.unique(atoms.chain))),
        "bounds": {
            "min": [float(v) for v in atoms.position.min(axis=0)],
            "max": [float(v) for v in atoms.position.max(axis=0)],
        },
        "elements": {atoms.element_symbols[s]: int(c) for s, c in zip(symbols, counts)},
        "altloc": report.altlocs.as_dict(),
        "assemblies": _describe_assemblies(source, model, altloc),
    }


def _describe_assemblies(source, model, altloc):
    """Each assembly of `source` with its size (id, name as words, operators, chains, atoms),
    how its rows were read and, for an ensemble, its ingredients, counted from its parts
    without making its copies. Each is counted in the atoms it is built from (model `model`,
    or an ensemble's models)."""
    assemblies, read = [], {}
    for assembly_id, name in source.list_assemblies().items():
        models = source.assembly_models(assembly_id)
        key = None if models is None else tuple(models)
        if key not in read:
            read[key] = source.assembly_atoms(None if key is None else assembly_id, model,
                                              altloc)[0]
        asym = read[key]
        ingredients = None
        try:
            parts = source.assembly_parts(assembly_id, asym)
            operators = sum(len(p.operator_names) for p in parts)
            atoms = sum(p.atoms for p in parts)
            chains = sum(len(p.operator_names) * len(np.unique(asym.chain_id[p.mask]))
                         for p in parts)
            if models is not None:
                ingredients = _describe_ingredients(parts, source.ingredient_names())
        except AssemblyTooLarge as error:  # counted, not built
            operators, atoms, chains = error.copies, error.atoms, None
        assemblies.append({"id": assembly_id, "name": _words(name),
                           "operators": operators, "chains": chains, "atoms": atoms,
                           "reading": source.assembly_reading(assembly_id, asym),
                           "ingredients": ingredients})
    return assemblies


def _describe_ingredients(parts, names):
    """Each model an ensemble's `parts` copy, in model order: its number, ingredient name,
    atoms of one copy (those its rows select) and copies (its rows' operators)."""
    ingredients = []
    for model in sorted({part.model for part in parts}):
        own = [part for part in parts if part.model == model]
        selected = np.logical_or.reduce([part.mask for part in own])
        ingredients.append({"model": model, "name": names[model],
                            "atoms": int(selected.sum()),
                            "copies": sum(len(part.operator_names) for part in own)})
    return ingredients


def _words(description):
    """A PDBx description as words: ``author_defined_assembly`` -> ``author defined
    assembly``."""
    return description.replace("_", " ")


def _identity_part(asym, mask=None):
    """The deposited model (or the atoms of `mask`) as one part: copied once, unmoved."""
    mask = np.ones(asym.array_length(), bool) if mask is None else mask
    return Part(mask, np.eye(3)[None], np.zeros((1, 3)), ("",))


def _chain_table(part, present, chain_ids, chain_names):
    """
    The assembly chain of each (operator, model chain) of `part`: uint32, shape (k, number of
    model chains), filled for the model chains `present` in the part. New names
    (``<chain>_<operator>``, or the chain id for the unnamed identity) are added to
    `chain_names` (name -> index) in operator order, then chain order.
    """
    table = np.zeros((len(part.operator_names), len(chain_ids)), np.uint32)
    for k, op_name in enumerate(part.operator_names):
        for c in present:
            name = f"{chain_ids[c]}_{op_name}" if op_name else str(chain_ids[c])
            table[k, c] = chain_names.setdefault(name, len(chain_names))
    return table


def _elements(asym):
    """
    The model's element symbols (sorted, unique), each atom's index into them and each
    symbol's van der Waals radius (Å); warns, with a count, of elements without a tabulated
    radius.
    """
    symbols = canonical_symbols(asym.element)
    element_symbols, element_code = np.unique(symbols, return_inverse=True)
    radius_by_symbol, untabulated = vdw_radii(element_symbols)
    if len(untabulated):
        count = int(np.isin(symbols, untabulated).sum())
        warnings.warn(
            f"{count} atom(s) of element(s) {', '.join(untabulated)} have no tabulated "
            f"van der Waals radius; drawn at {radius_by_symbol[np.isin(element_symbols, untabulated)][0]:.2f} Å"
        )
    return element_symbols, element_code, radius_by_symbol


def _check_placed(path, placed, operator_names):
    """Refuse copies that operators place where no atom can be: not finite, or beyond
    ±:data:`~.formats.MAX_COORDINATE` Å (`placed`: float64, (k, m, 3), one row per operator),
    before they are cast to float32."""
    outside = ~(np.abs(placed) <= MAX_COORDINATE).all(axis=(1, 2))  # NaN compares False
    if outside.any():
        raise InputError(
            f"{path}: assembly operator {operator_names[int(np.flatnonzero(outside)[0])]} places "
            f"atoms beyond ±{MAX_COORDINATE:g} Å ({int(outside.sum())} operator(s) do)")


def _expand(path, asym, parts, entities=None):
    """
    Apply each part's operators to its atoms.

    Parameters
    ----------
    path : str or Path
        The file, for error messages.
    asym : AtomArray, shape=(m,)
        The model, coordinates in Å; its ``res_name`` and, where it has one, ``b_factor``
        annotation are kept per atom.
    parts : list of Part
        Masks of shape ``(m,)``; copies are laid out part by part, operator by operator, each
        copy in the model's atom order.
    entities : (ndarray, tuple), optional
        Each model atom's entity index and the entities' (id, description), as
        :meth:`.formats.Reader.entities` gives them.

    Returns
    -------
    Atoms
    """
    element_symbols, element_code, radius_by_symbol = _elements(asym)
    chain_ids, chain_code = np.unique(asym.chain_id, return_inverse=True)
    coord = asym.coord.astype(np.float64)
    residue = asym.res_id.astype(np.int32)

    total = sum(p.atoms for p in parts)
    position = np.empty((total, 3), np.float32)
    chain = np.empty(total, np.uint32)
    atom_index = np.empty(total, np.int64)
    chain_names = {}
    start = 0
    for part in parts:
        selected = np.flatnonzero(part.mask)
        m = len(selected)
        if m == 0:
            continue
        # chain index of (operator, model chain): new names only for chains this part has
        table = _chain_table(part, np.unique(chain_code[selected]), chain_ids, chain_names)
        ops_per_chunk = max(1, _EXPAND_CHUNK_ATOMS // m)
        for k0 in range(0, len(part.operator_names), ops_per_chunk):
            k1 = min(k0 + ops_per_chunk, len(part.operator_names))
            rotated = np.einsum("kij,mj->kmi", part.rotation[k0:k1], coord[selected])
            rotated += part.translation[k0:k1, None, :]
            _check_placed(path, rotated, part.operator_names[k0:k1])
            stop = start + (k1 - k0) * m
            position[start:stop] = rotated.reshape(-1, 3)
            chain[start:stop] = table[k0:k1, chain_code[selected]].reshape(-1)
            atom_index[start:stop] = np.tile(selected, k1 - k0)
            start = stop
    return Atoms(
        position=position,
        radius=radius_by_symbol[element_code][atom_index],
        element=element_code.astype(np.uint8)[atom_index],
        chain=chain,
        residue=residue[atom_index],
        element_symbols=tuple(str(s) for s in element_symbols),
        chain_names=tuple(chain_names),
        **_colour_fields(path, asym, atom_index, entities),
    )


def _colour_fields(path, asym, atom_index, entities):
    """
    The optional fields of :class:`Atoms` for the atoms `atom_index` of the model `asym`:
    residue names (their table sorted), entities (when given) and B-factors (when the model
    has them, all finite; a model with any other is left without, with a warning).
    """
    residue_names, residue_code = np.unique(asym.res_name, return_inverse=True)
    fields = {}
    if len(residue_names) <= 1 << 16:  # codes of two bytes
        fields.update(residue_name=residue_code.astype(np.uint16)[atom_index],
                      residue_names=tuple(str(name) for name in residue_names))
    if entities is not None and len(entities[1]) <= 1 << 16:
        entity_code, table = entities
        fields.update(entity=np.asarray(entity_code, np.uint16)[atom_index],
                      entities=tuple(table))
    if "b_factor" in asym.get_annotation_categories():
        b_factor = asym.b_factor.astype(np.float32)
        if np.isfinite(b_factor).all():
            fields["b_factor"] = b_factor[atom_index]
        else:
            warnings.warn(f"{path}: {int((~np.isfinite(b_factor)).sum())} atom(s) without a "
                          "finite B-factor; the file is stored without B-factors")
    return fields

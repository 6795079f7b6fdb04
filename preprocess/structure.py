"""
Reading molecular structures (PDB, mmCIF, BinaryCIF, each optionally gzip-compressed) into
compact atom arrays, with biological assemblies expanded.

Files are parsed by biotite. Assemblies are expanded here rather than with biotite's
``get_assembly`` because that builds every copy as a full ``AtomArray`` with string
annotations, which does not fit in memory for assemblies of 10^7 atoms; we keep only the
fields molod draws and transform coordinates in vectorised chunks.
"""

import gzip
import itertools
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .elements import canonical_symbols, vdw_radii
from .errors import InputError

__all__ = ["Atoms", "read_structure", "inspect_structure", "list_assemblies", "FORMATS"]

#: Recognised file name endings (before an optional ``.gz``) and the format each means.
FORMATS = {".pdb": "PDB", ".ent": "PDB", ".cif": "mmCIF", ".mmcif": "mmCIF", ".bcif": "BinaryCIF"}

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
    """

    position: np.ndarray
    radius: np.ndarray
    element: np.ndarray
    chain: np.ndarray
    residue: np.ndarray
    element_symbols: tuple
    chain_names: tuple

    def __len__(self):
        return len(self.position)

    def take(self, index):
        """Atoms at `index` (an index or mask array), sharing the symbol and chain tables."""
        return Atoms(
            self.position[index], self.radius[index], self.element[index], self.chain[index],
            self.residue[index], self.element_symbols, self.chain_names,
        )


def read_structure(path, assembly=None, model=1):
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

    Returns
    -------
    Atoms

    Raises
    ------
    InputError
        The file is missing, empty, of an unknown format, not a structure, has no atoms,
        non-finite coordinates, or no such model or assembly.
    """
    source = _Source.open(path)
    asym = source.model_atoms(model)
    if assembly is None:
        parts = [_identity_part(asym)]
    else:
        parts = source.assembly_parts(assembly, asym)
    atoms = _expand(path, asym, parts)
    if len(atoms) == 0:
        raise InputError(f"{path}: assembly '{assembly}' selects no atoms of model {model}")
    return atoms


def list_assemblies(path):
    """
    The biological assemblies a structure file defines, without reading its atoms.

    Returns
    -------
    dict
        Assembly id -> description (empty for PDB files, whose REMARK 350 has none).
    """
    return _Source.open(path).list_assemblies()


def inspect_structure(path, assembly=None, model=1):
    """
    Describe a structure file without building anything from it.

    Returns
    -------
    dict
        ``file``, ``format``, ``models``, ``model``, ``assembly``, ``atoms`` and ``chains`` (of
        the chosen model or assembly), ``bounds`` (``min``/``max`` in Å), ``elements``
        (symbol -> count) and ``assemblies`` (each with ``id``, ``name``, ``operators`` and
        ``atoms``).
    """
    source = _Source.open(path)
    asym = source.model_atoms(model)
    assemblies = []
    for assembly_id, name in source.list_assemblies().items():
        parts = source.assembly_parts(assembly_id, asym)
        assemblies.append({
            "id": assembly_id,
            "name": name,
            "operators": sum(len(p.operator_names) for p in parts),
            "atoms": int(sum(len(p.operator_names) * int(p.mask.sum()) for p in parts)),
        })
    atoms = read_structure(path, assembly, model)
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
        "assemblies": assemblies,
    }


@dataclass(frozen=True)
class _Part:
    """Atoms of the model that a set of operators copies (one REMARK 350 chain list or one
    ``pdbx_struct_assembly_gen`` row)."""

    mask: np.ndarray          # bool, shape=(m,): which model atoms the operators apply to
    rotation: np.ndarray      # float64, shape=(k, 3, 3)
    translation: np.ndarray   # float64, shape=(k, 3), Å
    operator_names: tuple     # k names, e.g. "12" or "1x61" for a product


def _identity_part(asym):
    return _Part(np.ones(asym.array_length(), bool), np.eye(3)[None], np.zeros((1, 3)), ("",))


class _Source:
    """One opened structure file; hides the differences between PDB and PDBx formats."""

    def __init__(self, path, format, file):
        self.path = path
        self.format = format
        self.file = file

    @classmethod
    def open(cls, path):
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        if path.stat().st_size == 0:
            raise InputError(f"{path}: file is empty")
        suffixes = [s.lower() for s in path.suffixes]
        compressed = bool(suffixes) and suffixes[-1] == ".gz"
        ending = suffixes[-2] if compressed and len(suffixes) > 1 else (
            suffixes[-1] if suffixes and not compressed else "")
        if ending not in FORMATS:
            raise InputError(
                f"{path}: unknown format '{''.join(path.suffixes) or path.name}' "
                "(expected .pdb, .ent, .cif, .mmcif or .bcif, optionally .gz)"
            )
        format = FORMATS[ending]
        try:
            file = _parse(path, format, compressed)
        except Exception as error:  # biotite raises many types for malformed input
            raise InputError(f"{path}: cannot be read as {format}: {_one_line(error)}") from None
        return cls(path, format, file)

    def model_count(self):
        if self.format == "PDB":
            return self.file.get_model_count()
        import biotite.structure.io.pdbx as pdbx
        return pdbx.get_model_count(self.file)

    def model_atoms(self, model):
        """Model `model` as a biotite AtomArray, with ``label_asym_id`` for PDBx files."""
        import biotite.structure.io.pdbx as pdbx

        try:
            count = self.model_count()
        except Exception as error:
            raise InputError(f"{self.path}: not a structure ({_one_line(error)})") from None
        if count == 0:
            raise InputError(f"{self.path}: contains no atoms")
        if not 1 <= model <= count:
            raise InputError(f"{self.path}: no model {model} (the file has {count})")
        try:
            if self.format == "PDB":
                atoms = self.file.get_structure(model=model)
            else:
                atoms = pdbx.get_structure(self.file, model=model, extra_fields=["label_asym_id"])
        except Exception as error:
            raise InputError(f"{self.path}: cannot read model {model}: {_one_line(error)}") from None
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
        return atoms

    def list_assemblies(self):
        """Assembly id -> description (PDB files have no descriptions)."""
        if self.format == "PDB":
            return {assembly_id: "" for assembly_id in _pdb_remark_350(self.path, self.file)}
        import biotite.structure.io.pdbx as pdbx
        block = self.file.block
        if "pdbx_struct_assembly_gen" not in block or "pdbx_struct_oper_list" not in block:
            return {}
        return pdbx.list_assemblies(self.file)

    def assembly_parts(self, assembly_id, asym):
        """The parts (atom selection + operators) that build assembly `assembly_id`."""
        assembly_id = str(assembly_id)
        if self.format == "PDB":
            groups = _pdb_remark_350(self.path, self.file).get(assembly_id)
            if groups is None:
                self._missing_assembly(assembly_id)
            return [
                _Part(np.isin(asym.chain_id, chains), rotation, translation, names)
                for chains, rotation, translation, names in groups
            ]
        if assembly_id not in self.list_assemblies():
            self._missing_assembly(assembly_id)
        return _pdbx_parts(self.path, self.file.block, assembly_id, asym)

    def _missing_assembly(self, assembly_id):
        available = ", ".join(self.list_assemblies()) or "none"
        raise InputError(f"{self.path}: no assembly '{assembly_id}' (available: {available})")


def _parse(path, format, compressed):
    import biotite.structure.io.pdb as pdb
    import biotite.structure.io.pdbx as pdbx

    opener = gzip.open if compressed else open
    if format == "BinaryCIF":
        with opener(path, "rb") as stream:
            return pdbx.BinaryCIFFile.read(stream)
    with opener(path, "rt") as stream:
        return pdb.PDBFile.read(stream) if format == "PDB" else pdbx.CIFFile.read(stream)


def _one_line(error):
    text = " ".join(str(error).split())
    return text or type(error).__name__


def _pdb_remark_350(path, pdb_file):
    """
    Assemblies of a PDB file from its REMARK 350 BIOMT records.

    Returns
    -------
    dict
        Assembly id -> list of ``(chains, rotation (k, 3, 3), translation (k, 3), names)``,
        one entry per "APPLY THE FOLLOWING TO CHAINS" block.
    """
    lines = pdb_file.get_remark(350) or []
    assemblies = {}
    chains, rows, serials = None, [], []

    def close_group():
        if chains is None or not rows:
            return
        if len(rows) % 3:
            raise InputError(f"{path}: REMARK 350 BIOMT rows do not come in threes")
        matrix = np.array(rows, dtype=np.float64).reshape(-1, 3, 4)
        assemblies[current].append(
            (chains, matrix[:, :, :3], matrix[:, :, 3], tuple(serials[::3]))
        )

    current = None
    for line in lines:
        text = line.strip()
        if text.startswith("BIOMOLECULE:"):
            close_group()
            current, chains, rows, serials = text.split(":", 1)[1].strip(), None, [], []
            assemblies[current] = []
        elif current is None:
            continue
        elif text.startswith("APPLY THE FOLLOWING TO CHAINS:"):
            close_group()
            chains, rows, serials = _chain_list(text), [], []
        elif text.startswith("AND CHAINS:") and chains is not None and not rows:
            chains = chains + _chain_list(text)
        elif text.startswith("BIOMT"):
            fields = text.split()
            try:
                serials.append(fields[1])
                rows.append([float(v) for v in fields[2:6]])
            except (IndexError, ValueError):
                raise InputError(f"{path}: malformed REMARK 350 line '{text}'") from None
    close_group()
    return {key: groups for key, groups in assemblies.items() if groups}


def _chain_list(text):
    return [c.strip() for c in text.split(":", 1)[1].split(",") if c.strip()]


def _pdbx_parts(path, block, assembly_id, asym):
    gen = block["pdbx_struct_assembly_gen"]
    operators = _pdbx_operators(path, block["pdbx_struct_oper_list"])
    parts = []
    for row_id, expression, asym_ids in zip(
        gen["assembly_id"].as_array(str),
        gen["oper_expression"].as_array(str),
        gen["asym_id_list"].as_array(str),
    ):
        if row_id != assembly_id:
            continue
        steps = _operator_expression(path, expression)
        missing = {op for step in steps for op in step} - operators.keys()
        if missing:
            raise InputError(
                f"{path}: assembly '{assembly_id}' uses undefined operators {sorted(missing)}"
            )
        products = list(itertools.product(*steps))
        matrices = np.array([_compose(operators, product) for product in products])
        mask = np.isin(asym.label_asym_id, [a.strip() for a in asym_ids.split(",")])
        parts.append(_Part(
            mask, matrices[:, :3, :3], matrices[:, :3, 3], tuple("x".join(p) for p in products)
        ))
    return parts


def _pdbx_operators(path, category):
    """Operator id -> 4×4 affine matrix (Å) from ``pdbx_struct_oper_list``."""
    try:
        ids = category["id"].as_array(str)
        matrix = np.zeros((len(ids), 4, 4))
        matrix[:, 3, 3] = 1
        for i in range(3):
            matrix[:, i, 3] = category[f"vector[{i + 1}]"].as_array(np.float64)
            for j in range(3):
                matrix[:, i, j] = category[f"matrix[{i + 1}][{j + 1}]"].as_array(np.float64)
    except (KeyError, ValueError) as error:
        raise InputError(f"{path}: malformed pdbx_struct_oper_list ({_one_line(error)})") from None
    return dict(zip(ids, matrix))


def _operator_expression(path, expression):
    """
    Split an ``oper_expression`` into its factors.

    ``"(1-60)(61-88)"`` -> ``[["1", ..., "60"], ["61", ..., "88"]]``; ``"1,3,5-7"`` -> one factor.
    A product applies its factors right to left, as a product of matrices does.
    """
    groups = [g for g in expression.replace(")", "(").split("(") if g.strip()]
    steps = []
    for group in groups:
        ids = []
        for item in group.split(","):
            item = item.strip()
            if "-" in item:
                first, last = item.split("-", 1)
                try:
                    ids.extend(str(i) for i in range(int(first), int(last) + 1))
                except ValueError:
                    raise InputError(f"{path}: bad operator range '{item}'") from None
            elif item:
                ids.append(item)
        steps.append(ids)
    return steps


def _compose(operators, product):
    matrix = np.eye(4)
    for op_id in product:
        matrix = matrix @ operators[op_id]
    return matrix


def _expand(path, asym, parts):
    """Apply each part's operators to its atoms; returns :class:`Atoms`."""
    symbols = canonical_symbols(asym.element)
    element_symbols, element_code = np.unique(symbols, return_inverse=True)
    radius_by_symbol, untabulated = vdw_radii(element_symbols)
    if len(untabulated):
        count = int(np.isin(symbols, untabulated).sum())
        warnings.warn(
            f"{count} atom(s) of element(s) {', '.join(untabulated)} have no tabulated "
            f"van der Waals radius; drawn at {radius_by_symbol[np.isin(element_symbols, untabulated)][0]:.2f} Å"
        )
    chain_ids, chain_code = np.unique(asym.chain_id, return_inverse=True)
    coord = asym.coord.astype(np.float64)
    residue = asym.res_id.astype(np.int32)

    total = sum(len(p.operator_names) * int(p.mask.sum()) for p in parts)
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
        present = np.unique(chain_code[selected])
        table = np.zeros((len(part.operator_names), len(chain_ids)), np.uint32)
        for k, op_name in enumerate(part.operator_names):
            for c in present:
                name = f"{chain_ids[c]}_{op_name}" if op_name else str(chain_ids[c])
                table[k, c] = chain_names.setdefault(name, len(chain_names))
        ops_per_chunk = max(1, _EXPAND_CHUNK_ATOMS // m)
        for k0 in range(0, len(part.operator_names), ops_per_chunk):
            k1 = min(k0 + ops_per_chunk, len(part.operator_names))
            rotated = np.einsum("kij,mj->kmi", part.rotation[k0:k1], coord[selected])
            rotated += part.translation[k0:k1, None, :]
            stop = start + (k1 - k0) * m
            position[start:stop] = rotated.reshape(-1, 3)
            chain[start:stop] = table[k0:k1, chain_code[selected]].reshape(-1)
            atom_index[start:stop] = np.tile(selected, k1 - k0)
            start = stop
    if not np.isfinite(position).all():
        raise InputError(f"{path}: coordinates overflow single precision after applying the assembly")
    return Atoms(
        position=position,
        radius=radius_by_symbol[element_code][atom_index],
        element=element_code.astype(np.uint8)[atom_index],
        chain=chain,
        residue=residue[atom_index],
        element_symbols=tuple(str(s) for s in element_symbols),
        chain_names=tuple(chain_names),
    )

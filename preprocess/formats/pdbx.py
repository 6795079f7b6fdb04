"""
PDBx files, as text (mmCIF: ``.cif``, ``.mmcif``) or binary (BinaryCIF: ``.bcif``): both
hold the same categories, so they share one reader and differ only in how they are parsed.
Assemblies come from ``pdbx_struct_assembly_gen`` and ``pdbx_struct_oper_list``.

Mesoscale models (PetWorld's, from cellPACK) hold one ingredient per model and bind each
``pdbx_struct_assembly_gen`` row to a model with the non-standard column ``PDB_model_num``:
such an assembly is an ensemble, whose rows copy the chains of their own models.
"""

import itertools
import math

import numpy as np

from ..errors import InputError
from ._common import Part, Reader, check_assembly_size, first_five, one_line
from .datanames import DataNames, check_binary_names

__all__ = ["PDBxReader", "CIFReader", "BinaryCIFReader", "entity_category",
           "entity_description", "fully_decoded", "missing_atom_site_column", "MODEL_COLUMN", "CHAIN_FIELDS",
           "ATOM_SITE_COLUMNS", "ATOM_SITE_EITHER"]

#: The column of ``pdbx_struct_assembly_gen`` that binds a row to a model (PetWorld's).
MODEL_COLUMN = "PDB_model_num"
#: What a row's ``asym_id_list`` may name, in the order they are tried: the standard meaning
#: (``label_asym_id``), then the author's chain ids, which PetWorld's lists hold.
CHAIN_FIELDS = ("label_asym_id", "auth_asym_id")
#: The ``atom_site`` columns an atom needs, in either reader (biotite's and the chunked one),
#: so that both read a file or both refuse it: these, and of each pair in
#: :data:`ATOM_SITE_EITHER` the author's or the label.
ATOM_SITE_COLUMNS = ("group_PDB", "type_symbol", "Cartn_x", "Cartn_y", "Cartn_z",
                     "pdbx_PDB_model_num", "pdbx_PDB_ins_code")
ATOM_SITE_EITHER = (("auth_asym_id", "label_asym_id"), ("auth_comp_id", "label_comp_id"),
                    ("auth_atom_id", "label_atom_id"), ("auth_seq_id", "label_seq_id"))


class PDBxReader(Reader):
    """A PDBx file of either encoding; atoms carry ``label_asym_id``, which assemblies
    select by."""

    def model_count(self):
        import biotite.structure.io.pdbx as pdbx

        if "atom_site" in self.file.block:
            missing = missing_atom_site_column(self.file.block["atom_site"])
            if missing is not None:
                raise InputError(f"{self.path}: atom_site has no {missing}")
        return pdbx.get_model_count(self.file)

    def _structure(self, model, altloc):
        import biotite.structure.io.pdbx as pdbx
        atom_site = self.file.block["atom_site"]
        # the chains assembly rows may name, where the file has them
        fields = [name for name in CHAIN_FIELDS if name in atom_site]
        if altloc == "occupancy" and "occupancy" in atom_site:
            fields.append("occupancy")
        # for colours: entity (molecule) and B-factor, where every atom gives one
        fields += [name for name, column in (("label_entity_id", "label_entity_id"),
                                             ("b_factor", "B_iso_or_equiv"))
                   if _complete(atom_site, column)]
        if "label_alt_id" not in atom_site:  # biotite's altloc="all" needs the column
            atoms = pdbx.get_structure(self.file, model=model, extra_fields=fields)
            atoms.set_annotation("altloc_id", np.full(atoms.array_length(), "."))
            return atoms
        return pdbx.get_structure(self.file, model=model, altloc="all", extra_fields=fields)

    def _missing_coordinates(self, model):
        # '?' or '.' in a coordinate column: biotite would read it as 0.0, the origin
        atom_site = self.file.block["atom_site"]
        rows = np.ones(atom_site.row_count, bool)
        if "pdbx_PDB_model_num" in atom_site:
            rows = atom_site["pdbx_PDB_model_num"].as_array(int, -1) == model
        missing = np.zeros_like(rows)
        for axis in ("Cartn_x", "Cartn_y", "Cartn_z"):
            mask = atom_site[axis].mask if axis in atom_site else None
            if mask is not None:
                missing |= np.asarray(mask.array) != 0
        missing &= rows
        if not missing.any():
            return 0, None
        return int(missing.sum()), f"atom_site row {int(np.flatnonzero(missing)[0]) + 1}"

    def entities(self, asym):
        if "label_entity_id" not in asym.get_annotation_categories():
            return super().entities(asym)
        ids, code = np.unique(asym.label_entity_id, return_inverse=True)
        described = entity_category(self.file.block)
        table = []
        for entity_id in ids.tolist():
            index, text = described.get(entity_id, (len(described), ""))
            table.append((index, entity_id, entity_description(entity_id, text)))
        order = sorted(range(len(table)), key=lambda i: table[i][0])
        rank = np.empty(len(table), np.int64)
        rank[order] = np.arange(len(table))
        return rank[code], [table[i][1:] for i in order]

    def list_assemblies(self):
        import biotite.structure.io.pdbx as pdbx
        block = self.file.block
        # an assembly is built from these two categories, so without them there is none to
        # offer, whatever pdbx_struct_assembly lists
        if "pdbx_struct_assembly_gen" not in block or "pdbx_struct_oper_list" not in block:
            return {}
        return pdbx.list_assemblies(self.file)

    def assembly_models(self, assembly_id):
        models = {model for model, _, _, _ in _assembly_rows(self.path, self.file.block,
                                                               assembly_id)}
        return None if models == {None} else sorted(models)

    def assembly_reading(self, assembly_id, asym):
        models = self.assembly_models(assembly_id)
        return {**super().assembly_reading(assembly_id, asym),
                "models": None if models is None else MODEL_COLUMN}

    def _chain_reading(self, assembly_id, asym):
        rows = list(_assembly_rows(self.path, self.file.block, assembly_id))
        return _chain_field(self.path, assembly_id, rows, asym)

    def ingredient_names(self):
        names = super().ingredient_names()
        block = self.file.block
        if "pdbx_model" in block and "name" in block["pdbx_model"]:
            given = block["pdbx_model"]["name"].as_array(str).tolist()
            # rows in model order; names only where each model has its own
            if len(given) == len(names) and len(set(given)) == len(given) and all(
                    name not in ("", "?", ".") for name in given):
                return dict(zip(names, given))
        return names

    def _parts(self, assembly_id, asym, max_atoms, max_copies):
        return _pdbx_parts(self.path, self.file.block, assembly_id, asym, max_atoms, max_copies)


def entity_category(block):
    """Entity id -> (its place in the block's ``entity`` category, its description as
    given); empty without the category."""
    if "entity" not in block:
        return {}
    category = block["entity"]
    listed = category["id"].as_array(str).tolist()
    texts = (category["pdbx_description"].as_array(str).tolist()
             if "pdbx_description" in category else listed)
    return {entity_id: (index, text) for index, (entity_id, text)
            in enumerate(zip(listed, texts))}


def entity_description(entity_id, text):
    """An entity's description: its text, or ``entity ID`` where the file gives none."""
    return text if text not in ("", "?", ".") else f"entity {entity_id}"


class CIFReader(PDBxReader):
    """An mmCIF (text) file."""

    format = "mmCIF"
    mode = "rt"

    @staticmethod
    def _parse(stream):
        import biotite.structure.io.pdbx as pdbx

        text = stream.read()
        names = DataNames()
        for line in text.splitlines():
            names.feed(line)
        return fully_decoded(pdbx.CIFFile.deserialize(text))


class BinaryCIFReader(PDBxReader):
    """A BinaryCIF (MessagePack) file."""

    format = "BinaryCIF"
    mode = "rb"

    @staticmethod
    def _parse(stream):
        import biotite.structure.io.pdbx as pdbx
        import msgpack

        content = msgpack.unpackb(stream.read(), use_list=True, raw=False)
        check_binary_names(content)
        return fully_decoded(pdbx.BinaryCIFFile.deserialize(content))


def missing_atom_site_column(columns):
    """The first ``atom_site`` column (or pair, ``auth_seq_id or label_seq_id``) that an atom
    needs and `columns` (names, or a category) lack; None where none is missing."""
    for name in ATOM_SITE_COLUMNS:
        if name not in columns:
            return name
    for pair in ATOM_SITE_EITHER:
        if not any(name in columns for name in pair):
            return " or ".join(pair)
    return None


def _complete(category, column):
    """Whether `category` has `column` with a value in every row (none '?' or '.')."""
    if column not in category:
        return False
    mask = category[column].mask
    return mask is None or not np.asarray(mask.array).any()


def fully_decoded(file):
    """`file` with every category and column decoded. biotite decodes them when first used,
    so a damaged one would raise in whichever step touches it first; decoded here, it is
    reported as a file that cannot be read."""
    for block in file.values():
        for name in block:
            try:
                category = block[name]
                for column in category:
                    category[column]
            except Exception as error:  # biotite's DeserializationError hides the cause
                cause = error.__context__ or error
                raise ValueError(f"malformed {name} ({one_line(cause)})") from None
    return file


def _pdbx_parts(path, block, assembly_id, asym, max_atoms, max_copies=None):
    """
    One :class:`Part` per ``pdbx_struct_assembly_gen`` row of assembly `assembly_id`, in the
    file's order; its atoms are those of its model (the row's ``PDB_model_num``, where it
    names one) whose chain its ``asym_id_list`` names (:func:`_chain_field`). The assembly's
    size is checked against `max_atoms` and `max_copies` before any operator product is formed.
    """
    operators = _pdbx_operators(path, block)
    rows = list(_assembly_rows(path, block, assembly_id))
    field = _chain_field(path, assembly_id, rows, asym)
    selected = []
    for model, expression, asym_ids, _ in rows:
        steps = _operator_expression(path, expression, len(operators))
        missing = sorted({op for step in steps for op in step} - operators.keys())
        if missing:
            raise InputError(f"{path}: assembly '{assembly_id}' uses {len(missing):,} "
                             f"undefined operators ({first_five(missing)})")
        mask = _in_model(asym, model) & np.isin(getattr(asym, field), asym_ids)
        selected.append((steps, mask, model))
    copies = [math.prod(len(step) for step in steps) for steps, _, _ in selected]
    check_assembly_size(path, assembly_id,
                        sum(n * int(mask.sum()) for n, (_, mask, _) in zip(copies, selected)),
                        sum(copies), max_atoms, max_copies)
    parts = []
    for steps, mask, model in selected:
        products = list(itertools.product(*steps))
        matrices = np.array([_compose(operators, product) for product in products])
        parts.append(Part(mask, matrices[:, :3, :3], matrices[:, :3, 3],
                          tuple("x".join(p) for p in products), model))
    return parts


def _in_model(asym, model):
    """Which atoms of `asym` belong to `model` (every atom for None: a standard row)."""
    if model is None:
        return np.ones(asym.array_length(), bool)
    return asym.ensemble_model == model


def _chain_field(path, assembly_id, rows, asym):
    """
    Which ``atom_site`` column the chain lists of `rows` name: the first of
    :data:`CHAIN_FIELDS` in which every listed chain has atoms in its row's model. The file
    decides, not its name: PetWorld's lists hold ``auth_asym_id``s, which its
    ``label_asym_id``s do not all match.

    Raises
    ------
    InputError
        Neither column holds every listed chain: the row where the better of the two
        (fewer chains without atoms) first fails is named, with those chains.
    """
    unmatched = {}  # field -> (row, model, chains without atoms) of each row that fails
    for field in (f for f in CHAIN_FIELDS if f in asym.get_annotation_categories()):
        values = getattr(asym, field)
        unmatched[field] = [
            (row, model, missing) for model, _, asym_ids, row in rows
            if (missing := sorted(set(asym_ids) - set(values[_in_model(asym, model)])))]
        if not unmatched[field]:
            return field
    failing = min(unmatched.values(), key=lambda fails: sum(len(m) for _, _, m in fails))
    row, model, missing = failing[0]
    where = "" if model is None else f" of model {model}"
    raise InputError(f"{path}: assembly '{assembly_id}': pdbx_struct_assembly_gen row {row} "
                     f"lists chains that match no atom{where} ({first_five(missing)})")


def _assembly_rows(path, block, assembly_id):
    """
    ``(model, oper_expression, asym ids, row)`` of each ``pdbx_struct_assembly_gen`` row of
    `assembly_id`: the model its ``PDB_model_num`` names (None without the column), its
    chain ids as a list and its place in the category (from 1). A row without operators or
    chains, or whose model is not a number, is malformed.
    """
    from biotite.file import DeserializationError

    names = ["assembly_id", "oper_expression", "asym_id_list"]
    try:
        gen = block["pdbx_struct_assembly_gen"]
        names += [MODEL_COLUMN] if MODEL_COLUMN in gen else []
        columns = [gen[name] for name in names]
        values = [column.as_array(str) for column in columns]
        given = [column.mask.array if column.mask is not None else None for column in columns]
    except (DeserializationError, KeyError, ValueError) as error:
        raise InputError(f"{path}: malformed pdbx_struct_assembly_gen "
                         f"({one_line(error)})") from None
    models = values[3] if len(values) > 3 else [None] * len(values[0])
    for row, (row_id, expression, asym_ids, model) in enumerate(zip(*values[:3], models), 1):
        if row_id != assembly_id:
            continue
        if any(mask is not None and mask[row - 1] != 0 for mask in given[1:3]):
            raise InputError(f"{path}: assembly '{assembly_id}': a pdbx_struct_assembly_gen "
                             "row gives no operators or no chains ('?' or '.')")
        if model is not None:
            if not model.strip().isdigit():  # '?' and '.' among them
                raise InputError(f"{path}: assembly '{assembly_id}': pdbx_struct_assembly_gen "
                                 f"row {row} names model '{model}', not a model number")
            model = int(model)
        yield model, expression, [a.strip() for a in asym_ids.split(",")], row


def _pdbx_operators(path, block):
    """Operator id -> 4×4 affine matrix (float64, translation in Å) from
    ``pdbx_struct_oper_list``."""
    from biotite.file import DeserializationError

    try:
        category = block["pdbx_struct_oper_list"]
        ids = category["id"].as_array(str)
        matrix = np.zeros((len(ids), 4, 4))
        matrix[:, 3, 3] = 1
        for i in range(3):
            matrix[:, i, 3] = category[f"vector[{i + 1}]"].as_array(np.float64)
            for j in range(3):
                matrix[:, i, j] = category[f"matrix[{i + 1}][{j + 1}]"].as_array(np.float64)
    except (DeserializationError, KeyError, ValueError) as error:
        raise InputError(f"{path}: malformed pdbx_struct_oper_list ({one_line(error)})") from None
    return dict(zip(ids, matrix))


def _operator_expression(path, expression, defined):
    """
    Split an ``oper_expression`` into its factors.

    ``"(1-60)(61-88)"`` -> ``[["1", ..., "60"], ["61", ..., "88"]]``; ``"1,3,5-7"`` -> one factor.
    A product applies its factors right to left, as a product of matrices does. A range longer
    than the `defined` operators of the file is refused before it is spelled out.
    """
    groups = [g for g in expression.replace(")", "(").split("(") if g.strip()]
    if not groups:
        raise InputError(f"{path}: an operator expression '{expression}' lists no operators")
    steps = []
    for group in groups:
        ids = []
        for item in group.split(","):
            item = item.strip()
            if "-" in item:
                first, last = item.split("-", 1)
                try:
                    first, last = int(first), int(last)
                except ValueError:
                    raise InputError(f"{path}: bad operator range '{item}'") from None
                if last < first:
                    raise InputError(f"{path}: operator range '{item}' runs backwards")
                if last - first + 1 > defined:  # more than exist: some are undefined
                    raise InputError(f"{path}: operator range '{item}' names "
                                     f"{last - first + 1:,} operators; the file defines "
                                     f"{defined:,}")
                ids.extend(str(i) for i in range(first, last + 1))
            elif item:
                ids.append(item)
        if not ids:
            raise InputError(f"{path}: an operator expression '{expression}' lists no "
                             "operators")
        steps.append(ids)
    return steps


def _compose(operators, product):
    """The 4×4 matrix of applying the operators of `product` right to left."""
    matrix = np.eye(4)
    for op_id in product:
        matrix = matrix @ operators[op_id]
    return matrix

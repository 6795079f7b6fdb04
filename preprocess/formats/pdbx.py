"""
PDBx files, as text (mmCIF: ``.cif``, ``.mmcif``) or binary (BinaryCIF: ``.bcif``): both
hold the same categories, so they share one reader and differ only in how they are parsed.
Assemblies come from ``pdbx_struct_assembly_gen`` and ``pdbx_struct_oper_list``.
"""

import itertools
import math

import numpy as np

from ..errors import InputError
from ._common import Part, Reader, check_assembly_size, one_line

__all__ = ["PDBxReader", "CIFReader", "BinaryCIFReader", "entity_category",
           "entity_description"]


class PDBxReader(Reader):
    """A PDBx file of either encoding; atoms carry ``label_asym_id``, which assemblies
    select by."""

    def model_count(self):
        import biotite.structure.io.pdbx as pdbx
        return pdbx.get_model_count(self.file)

    def _structure(self, model, altloc):
        import biotite.structure.io.pdbx as pdbx
        atom_site = self.file.block["atom_site"]
        fields = ["label_asym_id"]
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
        return _decoded(pdbx.CIFFile.read(stream))


class BinaryCIFReader(PDBxReader):
    """A BinaryCIF (MessagePack) file."""

    format = "BinaryCIF"
    mode = "rb"

    @staticmethod
    def _parse(stream):
        import biotite.structure.io.pdbx as pdbx
        return _decoded(pdbx.BinaryCIFFile.read(stream))


def _complete(category, column):
    """Whether `category` has `column` with a value in every row (none '?' or '.')."""
    if column not in category:
        return False
    mask = category[column].mask
    return mask is None or not np.asarray(mask.array).any()


def _decoded(file):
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
    file's order; its atoms are those whose ``label_asym_id`` the row lists. The assembly's
    size is checked against `max_atoms` and `max_copies` before any operator product is formed.
    """
    operators = _pdbx_operators(path, block)
    rows = []
    for expression, asym_ids in _assembly_rows(path, block, assembly_id):
        steps = _operator_expression(path, expression, len(operators))
        missing = sorted({op for step in steps for op in step} - operators.keys())
        if missing:
            shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5:,} more"
                                              if len(missing) > 5 else "")
            raise InputError(f"{path}: assembly '{assembly_id}' uses {len(missing):,} "
                             f"undefined operators ({shown})")
        mask = np.isin(asym.label_asym_id, [a.strip() for a in asym_ids.split(",")])
        rows.append((steps, mask))
    copies = [math.prod(len(step) for step in steps) for steps, _ in rows]
    check_assembly_size(path, assembly_id,
                        sum(n * int(mask.sum()) for n, (_, mask) in zip(copies, rows)),
                        sum(copies), max_atoms, max_copies)
    parts = []
    for steps, mask in rows:
        products = list(itertools.product(*steps))
        matrices = np.array([_compose(operators, product) for product in products])
        parts.append(Part(
            mask, matrices[:, :3, :3], matrices[:, :3, 3], tuple("x".join(p) for p in products)
        ))
    return parts


def _assembly_rows(path, block, assembly_id):
    """(oper_expression, asym_id_list) of each ``pdbx_struct_assembly_gen`` row of
    `assembly_id`; a row without either is malformed."""
    from biotite.file import DeserializationError

    try:
        gen = block["pdbx_struct_assembly_gen"]
        columns = [gen[name] for name in ("assembly_id", "oper_expression", "asym_id_list")]
        values = [column.as_array(str) for column in columns]
        given = [column.mask.array if column.mask is not None else None for column in columns]
    except (DeserializationError, KeyError, ValueError) as error:
        raise InputError(f"{path}: malformed pdbx_struct_assembly_gen "
                         f"({one_line(error)})") from None
    for row, (row_id, expression, asym_ids) in enumerate(zip(*values)):
        if row_id != assembly_id:
            continue
        if any(mask is not None and mask[row] != 0 for mask in given[1:]):
            raise InputError(f"{path}: assembly '{assembly_id}': a pdbx_struct_assembly_gen "
                             "row gives no operators or no chains ('?' or '.')")
        yield expression, asym_ids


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

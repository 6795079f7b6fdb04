"""
PDB files (``.pdb``, ``.ent``): atoms through biotite's ``PDBFile``, assemblies from the
REMARK 350 BIOMT records, which biotite does not expose as matrices.
"""

from functools import cached_property

import numpy as np

from ..errors import InputError
from ._common import Part, Reader, chain_entities, check_assembly_size, first_five

__all__ = ["PDBReader"]


class PDBReader(Reader):
    """A PDB file; its assemblies are named by REMARK 350 ``BIOMOLECULE`` and have no
    descriptions."""

    format = "PDB"
    mode = "rt"

    @staticmethod
    def _parse(stream):
        import biotite.structure.io.pdb as pdb
        return pdb.PDBFile.read(stream)

    def model_count(self):
        return self.file.get_model_count()

    def _structure(self, model, altloc):
        # occupancies are parsed whatever is asked; only kept when needed
        extra_fields = ["occupancy"] if altloc == "occupancy" else []
        try:
            return self.file.get_structure(model=model, altloc="all",
                                           extra_fields=extra_fields + ["b_factor"])
        except ValueError:  # blank B-factor columns: the atoms without them
            return self.file.get_structure(model=model, altloc="all", extra_fields=extra_fields)

    def entities(self, asym):
        # the molecules of COMPND (MOL_ID, MOLECULE, CHAIN), which biotite does not parse
        return chain_entities(asym, _compnd_molecules(self.file.lines))

    def list_assemblies(self):
        return {assembly_id: "" for assembly_id in self._remark_350}

    def _chain_reading(self, assembly_id, asym):
        return "REMARK 350 chain ids"

    def _parts(self, assembly_id, asym, max_atoms, max_copies):
        # BIOMT rows are written out one by one, so their matrices are no larger than the
        # file: the size is checked once they are read, before any atom is copied
        groups = self._remark_350[assembly_id]
        for chains, *_ in groups:
            # a chain without atoms would make the assembly silently smaller
            missing = sorted(set(chains) - set(asym.chain_id.tolist()))
            if missing:
                raise InputError(f"{self.path}: assembly '{assembly_id}': REMARK 350 lists "
                                 f"chains that match no atom ({first_five(missing)})")
        parts = [Part(np.isin(asym.chain_id, chains), rotation, translation, names)
                 for chains, rotation, translation, names in groups]
        check_assembly_size(self.path, assembly_id, sum(p.atoms for p in parts),
                            sum(len(p.operator_names) for p in parts), max_atoms, max_copies)
        return parts

    @cached_property
    def _remark_350(self):
        # parsed once per file: listing, checking and expanding an assembly all need it
        # (a malformed REMARK raises, and is not cached, so every call reports it)
        return _pdb_remark_350(self.path, self.file)


def _pdb_remark_350(path, pdb_file):
    """
    Assemblies of a PDB file from its REMARK 350 BIOMT records.

    Returns
    -------
    dict
        Assembly id -> list of ``(chains, rotation (k, 3, 3), translation (k, 3) in Å,
        names)``, one entry per "APPLY THE FOLLOWING TO CHAINS" block; assemblies without
        any BIOMT rows are left out.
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
                if len(fields) < 6:
                    raise ValueError("a BIOMT row holds a serial and four numbers")
                serials.append(fields[1])
                rows.append([float(v) for v in fields[2:6]])
            except ValueError:
                raise InputError(f"{path}: malformed REMARK 350 line '{text}'") from None
    close_group()
    return {key: groups for key, groups in assemblies.items() if groups}


def _compnd_molecules(lines):
    """
    Chain id -> (MOL_ID, MOLECULE) from the COMPND records of a PDB file (its text from
    column 11 on, continued over lines; tokens ``KEY: value`` end with ``;``).
    """
    text = " ".join(line[10:80].strip() for line in lines if line.startswith("COMPND"))
    molecules, current = {}, None
    for token in text.split(";"):
        key, _, value = token.partition(":")
        key, value = key.strip().upper(), value.strip()
        if key == "MOL_ID":
            current = [value, f"molecule {value}"]
        elif current is not None and key == "MOLECULE" and value:
            current[1] = value
        elif current is not None and key == "CHAIN":
            for chain in value.split(","):
                if chain.strip() and chain.strip().upper() != "NULL":
                    molecules[chain.strip()] = current
    return {chain: tuple(molecule) for chain, molecule in molecules.items()}


def _chain_list(text):
    """``"APPLY THE FOLLOWING TO CHAINS: A, B,"`` -> ``["A", "B"]``."""
    return [c.strip() for c in text.split(":", 1)[1].split(",") if c.strip()]

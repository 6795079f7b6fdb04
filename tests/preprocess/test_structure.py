import biotite.structure.io.pdbx as pdbx
import numpy as np
import pytest

from preprocess.elements import DEFAULT_RADIUS, VDW_RADIUS
from preprocess.errors import InputError
from preprocess.structure import inspect_structure, read_structure

from conftest import data_file

# Assembly 1 atom counts of ../shared/data/MANIFEST.md (checked there with gemmi and biotite).
ASSEMBLY_ATOMS = [
    ("1sva.cif.gz", "1", 958_980),
    ("3J6R.pdb", "1", 1_032_840),
    ("1cd3.cif", "1", 591_060),
    ("1f2n.bcif", "1", 283_800),
    ("1RB8.cif.gz", "1", 306_720),
    ("9bhh.bcif.gz", "1", 92_756),
    ("4v5a.cif.gz", "1", 145_243),
]


@pytest.mark.slow
@pytest.mark.parametrize("name, assembly, atoms", ASSEMBLY_ATOMS, ids=lambda v: str(v))
def test_assembly_atom_counts(name, assembly, atoms):
    assert len(read_structure(data_file(name), assembly)) == atoms


@pytest.mark.slow
@pytest.mark.parametrize("name", ["1M4X.cif", "1M4X.pdb"])
def test_operator_products_expand_16m_atoms(name):
    atoms = read_structure(data_file(name), "1")
    assert len(atoms) == 16_284_240
    assert len(np.unique(atoms.chain)) == 5_040  # 1,680 copies of chains A, B, C
    assert atoms.position.dtype == np.float32


@pytest.mark.slow
def test_1m4x_formats_agree():
    """The 1,680 copies of each chain sit at the same places whether built from mmCIF operator
    products or from PDB BIOMT records (which list them in another order)."""
    centres = []
    for name in ("1M4X.cif", "1M4X.pdb"):
        atoms = read_structure(data_file(name), "1")
        count = np.bincount(atoms.chain)
        centres.append(np.stack(
            [np.bincount(atoms.chain, atoms.position[:, k]) for k in range(3)], 1) / count[:, None])
    cif, pdb = centres
    distance = np.linalg.norm(cif[:, None, :] - pdb[None, :, :], axis=2)
    nearest = distance.argmin(axis=1)
    assert len(np.unique(nearest)) == len(cif)  # one to one
    assert distance.min(axis=1).max() < 0.01  # Å


@pytest.mark.slow
@pytest.mark.parametrize("entry", ["1cd3", "1f2n"])
@pytest.mark.parametrize("assembly", [None, "1"])
def test_three_formats_give_identical_atoms(entry, assembly):
    cif, bcif, pdb = (read_structure(data_file(f"{entry}.{ext}"), assembly)
                      for ext in ("cif", "bcif", "pdb"))
    for other in (bcif, pdb):
        assert len(other) == len(cif)
        np.testing.assert_allclose(other.position, cif.position, atol=1e-3)
        np.testing.assert_array_equal(other.radius, cif.radius)
        np.testing.assert_array_equal(other.residue, cif.residue)
        assert [other.element_symbols[e] for e in other.element[::97]] == \
            [cif.element_symbols[e] for e in cif.element[::97]]
        assert [other.chain_names[c] for c in other.chain[::97]] == \
            [cif.chain_names[c] for c in cif.chain[::97]]


@pytest.mark.slow
def test_assembly_matches_biotite_get_assembly():
    ours = read_structure(data_file("1f2n.cif"), "1")
    reference = pdbx.get_assembly(pdbx.CIFFile.read(data_file("1f2n.cif")), "1", model=1)
    assert len(ours) == reference.array_length()
    key = lambda p: np.sort(np.round(p.astype(np.float64), 2) @ [1e10, 1e5, 1.0])
    np.testing.assert_allclose(key(ours.position), key(reference.coord), atol=0.02)


def test_radii_come_from_the_element_table():
    atoms = read_structure(data_file("1f2n.pdb"))
    symbols = np.array(atoms.element_symbols)[atoms.element]
    assert set(symbols) == {"C", "N", "O", "S", "Ca"}
    for symbol in ("C", "N", "O", "S", "Ca"):
        assert np.all(atoms.radius[symbols == symbol] == np.float32(VDW_RADIUS[symbol]))


def test_gzip_bcif_reads(tmp_path):
    atoms = read_structure(data_file("9bhh.bcif.gz"))
    assert len(atoms) == 92_756
    assert "H" in atoms.element_symbols


def test_untabulated_element_warns_and_uses_default(tmp_path):
    path = tmp_path / "fe.pdb"
    path.write_text(
        "HETATM    1 FE   HEM A   1       1.000   2.000   3.000  1.00  0.00          FE\n"
        "ATOM      2  CA  GLY A   2       4.000   2.000   3.000  1.00  0.00           C\nEND\n")
    with pytest.warns(UserWarning, match="1 atom\\(s\\) of element.*Fe.*2.00 Å"):
        atoms = read_structure(path)
    np.testing.assert_array_equal(atoms.radius, np.float32([DEFAULT_RADIUS, VDW_RADIUS["C"]]))


def test_inspect_lists_assemblies_without_expanding_unasked():
    summary = inspect_structure(data_file("1M4X.cif"))
    assert summary["atoms"] == 9_693
    assert summary["chains"] == 3
    first = next(a for a in summary["assemblies"] if a["id"] == "1")
    assert first["operators"] == 1_680
    assert first["atoms"] == 16_284_240


# --- bad input: one line that names the file and the problem ---

def _write(tmp_path, name, content):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


PDB_ATOM = "ATOM      1  CA  GLY A   1    {x:>8}   2.000   3.000  1.00  0.00           C\n"


@pytest.mark.parametrize("name, content, message", [
    ("empty.pdb", "", "file is empty"),
    ("x.xyz", "1\n\nC 0 0 0\n", "unknown format"),
    ("noatoms.pdb", "HEADER    NOTHING\nEND\n", "contains no atoms"),
    ("text.cif", "this is not a structure\n", "not a structure"),
    ("junk.bcif", bytes(range(256)) * 4, "cannot be read as BinaryCIF"),
    ("bad.cif.gz", b"not gzip at all", "cannot be read as mmCIF"),
    ("nan.pdb", PDB_ATOM.format(x="nan"), "non-finite coordinates"),
])
def test_bad_input_is_one_clear_line(tmp_path, name, content, message):
    path = _write(tmp_path, name, content)
    with pytest.raises(InputError, match=message) as raised:
        read_structure(path)
    text = str(raised.value)
    assert "\n" not in text
    assert text.startswith(str(path))


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_structure(tmp_path / "absent.cif")


def test_unknown_assembly_lists_the_available_ones():
    with pytest.raises(InputError, match=r"no assembly '9' \(available: 1, 2, 3, 4, 5, 6, PAU\)"):
        read_structure(data_file("1M4X.cif"), "9")
    with pytest.raises(InputError, match=r"no assembly '7' \(available: 1\)"):
        read_structure(data_file("1M4X.pdb"), "7")


def test_missing_model():
    with pytest.raises(InputError, match="no model 3 \\(the file has 1\\)"):
        read_structure(data_file("1f2n.cif"), model=3)

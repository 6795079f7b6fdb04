"""The optional per-atom sections of a .lod (residue names, entities, B-factors): written from
every format, read back as written, covered by the page's atom CRC, checked against their
tables; and files without them open as they always did."""

import zlib

import numpy as np
import pytest

from preprocess.build import build_lod
from preprocess.errors import LodFormatError
from preprocess.lodfile import ATOM_FIELDS, LodFile, atom_fields_crc
from preprocess.structure import read_structure

from conftest import data_file
from crafted import Crafted


@pytest.fixture(scope="module")
def optional_lod(tmp_path_factory):
    """1f2n's deposited model (4,730 atoms) from mmCIF, in pages of at most 1,000 atoms."""
    path = tmp_path_factory.mktemp("optional") / "1f2n.lod"
    build_lod(data_file("1f2n.cif"), path, max_atoms_per_page=1000)
    return path


def _all_fields(lod):
    fields = [lod.atom_fields(page) for page in range(len(lod))]
    return {name: np.concatenate([f[name] for f in fields]) for name in fields[0]}


def test_the_optional_fields_come_back_as_the_structure_has_them(optional_lod):
    atoms = read_structure(data_file("1f2n.cif"))
    lod = LodFile(optional_lod)
    assert lod.optional_fields == ("residue_name", "entity", "b_factor", "visibility")
    metadata = lod.metadata
    for name, dtype in (("residue_name", "<u2"), ("entity", "<u2"), ("b_factor", "<f4"),
                        ("visibility", "|u1")):
        assert metadata["sections"][name]["dtype"] == dtype
        assert metadata["sections"][name]["shape"] == [len(atoms)]
    assert metadata["entities"] == [{"id": "1", "description": "CAPSID PROTEIN"},
                                    {"id": "2", "description": "CALCIUM ION"},
                                    {"id": "3", "description": "water"}]
    fields = _all_fields(lod)
    # the atoms in page order: compare as multisets
    assert np.array_equal(np.sort(fields["b_factor"]), np.sort(atoms.b_factor))
    names = np.array(metadata["residue_names"])
    assert sorted(names[fields["residue_name"]]) == sorted(
        np.array(atoms.residue_names)[atoms.residue_name])
    assert np.bincount(fields["entity"]).tolist() == np.bincount(atoms.entity).tolist()
    p5, p95 = np.percentile(atoms.b_factor, [5, 95])
    assert metadata["b_factor"] == {"p5": pytest.approx(p5), "p95": pytest.approx(p95),
                                    "min": 2.0, "max": 100.0}
    assert lod.verify() == []


@pytest.mark.parametrize("name", ["1f2n.pdb", "1f2n.bcif"])
def test_pdb_and_binarycif_files_give_the_same_residues_and_b_factors(name, optional_lod,
                                                                        tmp_path):
    path = tmp_path / "other.lod"
    build_lod(data_file(name), path, max_atoms_per_page=1000)
    mine, theirs = _all_fields(LodFile(path)), _all_fields(LodFile(optional_lod))
    for field in ("residue_name", "b_factor"):
        assert np.array_equal(mine[field], theirs[field])
    entities = LodFile(path).metadata["entities"]
    if name.endswith(".pdb"):  # COMPND's molecule, the calcium ions, the water
        assert [e["description"] for e in entities] == ["CAPSID PROTEIN", "CA", "water"]
    else:
        assert entities == LodFile(optional_lod).metadata["entities"]


def test_the_atom_crc_covers_the_optional_fields_and_not_otherwise(optional_lod, tmp_path):
    lod = LodFile(optional_lod)
    fields = lod.atom_fields(0)
    assert atom_fields_crc(fields) == lod.pages["atom_crc"][0]
    assert atom_fields_crc({name: fields[name] for name in ATOM_FIELDS}) != (
        lod.pages["atom_crc"][0])
    # a changed B-factor is damage, found by the CRC
    crafted = Crafted(optional_lod, tmp_path / "damaged.lod")
    crafted.change_rows("b_factor", np.dtype("<f4"),
                        lambda rows: rows.__setitem__(0, rows[0] + 1))
    damaged = LodFile(crafted.write())
    with pytest.raises(LodFormatError, match=r"page 0 is corrupt \(atom fields\)$"):
        damaged.atom_fields(0)


def test_a_reader_from_before_the_visibility_finds_the_atom_crcs_it_knows(optional_lod):
    # molod preprocess 0.4 checks the atom CRC over the fields it knows, in this order; the
    # visibility (0.5) has its own per-page CRC, so that such a reader reads new files
    lod = LodFile(optional_lod)
    assert "visibility" in lod.optional_fields
    for page in range(len(lod)):
        fields = lod.atom_fields(page)
        crc = 0
        for name in (*ATOM_FIELDS, "residue_name", "entity", "b_factor"):
            crc = zlib.crc32(np.ascontiguousarray(fields[name]).tobytes(), crc)
        assert crc == lod.pages["atom_crc"][page]


def _field(name, dtype, value):
    def craft(crafted):
        crafted.change_rows(name, np.dtype(dtype), lambda rows: rows.__setitem__(
            int(crafted.pages["offset"][2, 0]), value(crafted.metadata)))
        crafted.recompute_atoms(2)
        return crafted.write()
    return craft


@pytest.mark.parametrize("craft, problem", [
    (_field("residue_name", "<u2", lambda m: len(m["residue_names"])),
     "page 2 is corrupt (residue_name index out of range)"),
    (_field("entity", "<u2", lambda m: 65535),
     "page 2 is corrupt (entity index out of range)"),
    (_field("b_factor", "<f4", lambda m: np.nan), "page 2 is corrupt (b_factor not finite)"),
])
def test_crafted_optional_fields_are_refused_in_one_line(optional_lod, tmp_path, craft,
                                                           problem):
    path = craft(Crafted(optional_lod, tmp_path / "crafted.lod"))
    lod = LodFile(path)
    with pytest.raises(LodFormatError) as raised:
        lod.atom_fields(2)
    assert str(raised.value) == f"{path}: {problem}"
    assert lod.verify() == [f"{path}: {problem}"]


def _drop_table(crafted):
    del crafted.metadata["residue_names"]
    return crafted.write()


def _drop_section(crafted):
    del crafted.metadata["sections"]["entity"]
    return crafted.write()


def _bad_table(crafted):
    del crafted.metadata["entities"][0]["description"]
    return crafted.write()


def _unordered_percentiles(crafted):
    crafted.metadata["b_factor"]["p5"] = crafted.metadata["b_factor"]["p95"] + 1
    return crafted.write()


def _wrong_dtype(crafted):
    crafted.metadata["sections"]["b_factor"]["dtype"] = "<f8"
    return crafted.write()


@pytest.mark.parametrize("craft, problem", [
    (_drop_table, "section residue_name without its table residue_names"),
    (_drop_section, "section entity is missing"),
    (_bad_table, "entities[0].description is missing"),
    (_unordered_percentiles, "b_factor percentiles are not ordered"),
    (_wrong_dtype, "section b_factor has the wrong dtype"),
])
def test_optional_tables_and_sections_must_agree(optional_lod, tmp_path, craft, problem):
    path = craft(Crafted(optional_lod, tmp_path / "crafted.lod"))
    with pytest.raises(LodFormatError) as raised:
        LodFile(path)
    assert str(raised.value).startswith(f"{path}: corrupt metadata ({problem}")

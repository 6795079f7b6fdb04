"""
Hostile and broken input (issue 15): alternate locations are resolved by a policy the user
chooses (``--altloc``), and what it did is said and stored; a coordinate a BinaryCIF file
leaves out is refused as in mmCIF.

No structure of ../shared/data has alternate locations, so the files with them are 1f2n's
own, with a second location added to four atoms: the side chain atoms CB and OG of serines
51 and 52 of chain A become location A (occupancy 0.40), each followed by a location B
(occupancy 0.60) moved by :data:`SHIFT` Å along x.
"""

import json

import numpy as np
import pytest

from preprocess.build import build_lod
from preprocess.cli import altloc_lines, level_table
from preprocess.lodfile import LodFile
from preprocess.structure import AltLocations, inspect_structure, read_structure

from cli_run import expect_one_line_error, run
from conftest import data_file

#: How far location B lies from location A along x, Å.
SHIFT = 1.5
#: Atoms with a second location, as (residue number, atom name) of chain A.
MOVED = {(51, "CB"), (51, "OG"), (52, "CB"), (52, "OG")}
#: Atoms of 1f2n's model 1 as deposited.
ATOMS = 4730


def _cif_with_altlocs(folder):
    """1f2n.cif with location B added after the rows of :data:`MOVED` (fields as in its
    ``atom_site`` loop: 4 alt id, 10 x, 13 occupancy, 6 chain, 16 residue, 3 atom name)."""
    lines, added = [], ATOMS
    for line in data_file("1f2n.cif").read_text().splitlines():
        fields = line.split()
        if fields[:1] != ["ATOM"] or fields[6] != "A" or (int(fields[16]), fields[3]) \
                not in MOVED:
            lines.append(line)
            continue
        added += 1
        first = [*fields[:4], "A", *fields[5:13], "0.40", *fields[14:]]
        second = [fields[0], str(added), *fields[2:4], "B", *fields[5:10],
                  f"{float(fields[10]) + SHIFT:.3f}", *fields[11:13], "0.60", *fields[14:]]
        lines += [" ".join(first), " ".join(second)]
    path = folder / "1f2n-altloc.cif"
    path.write_text("\n".join(lines) + "\n")
    return path


def _pdb_with_altlocs(folder):
    """1f2n.pdb with the same locations (columns 17: alt id, 31-38: x, 55-60: occupancy)."""
    lines = []
    for line in data_file("1f2n.pdb").read_text().splitlines():
        if not line.startswith("ATOM") or line[21] != "A" \
                or (int(line[22:26]), line[12:16].strip()) not in MOVED:
            lines.append(line)
            continue
        lines.append(f"{line[:16]}A{line[17:54]}  0.40{line[60:]}")
        lines.append(f"{line[:16]}B{line[17:30]}{float(line[30:38]) + SHIFT:8.3f}"
                     f"{line[38:54]}  0.60{line[60:]}")
    path = folder / "1f2n-altloc.pdb"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def altloc_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("altloc")
    return {"mmCIF": _cif_with_altlocs(folder), "PDB": _pdb_with_altlocs(folder)}


@pytest.mark.slow
def test_build_says_what_it_left_out_and_info_shows_it(altloc_files, tmp_path):
    out = tmp_path / "f.lod"
    built = run("build", altloc_files["mmCIF"], "-o", out, "--jobs", "1")
    assert built.returncode == 0, built.stderr
    said = ("alternate locations in model 1: 8 atoms; kept the first location in each residue "
            "(--altloc first), left out 4")
    assert said in built.stdout.splitlines()
    assert f"{ATOMS:,} atoms" in built.stdout

    shown = run("info", out)
    assert shown.returncode == 0, shown.stderr
    assert said in shown.stdout.splitlines()
    summary = json.loads(run("info", out, "--json").stdout)
    assert summary["altloc"] == {"policy": "first", "atoms_with_altloc": 8, "left_out": 4}
    assert summary["atoms"] == ATOMS


@pytest.mark.parametrize("policy, atoms, left_out, said", [
    ("first", ATOMS, 4, "kept the first location in each residue (--altloc first), left out 4"),
    ("occupancy", ATOMS, 4, "kept the location of highest occupancy in each residue "
                            "(--altloc occupancy), left out 4"),
    ("all", ATOMS + 4, 0, "kept every location as an atom of its own (--altloc all)"),
])
def test_each_policy_is_stored_with_its_counts(altloc_files, tmp_path, policy, atoms,
                                               left_out, said):
    out = tmp_path / f"{policy}.lod"
    build_lod(altloc_files["mmCIF"], out, altloc=policy)
    metadata = LodFile(out).metadata
    assert metadata["atoms"] == atoms
    assert metadata["levels"][0]["points"] == atoms
    assert metadata["altloc"] == {"policy": policy, "atoms_with_altloc": 8,
                                  "left_out": left_out}
    assert f"alternate locations in model 1: 8 atoms; {said}" in \
        level_table(metadata).splitlines()


def test_a_file_without_alternate_locations_stores_zeros_and_says_nothing(tmp_path):
    out = tmp_path / "plain.lod"
    build_lod(data_file("1f2n.pdb"), out, altloc="occupancy")
    metadata = LodFile(out).metadata
    assert metadata["altloc"] == {"policy": "occupancy", "atoms_with_altloc": 0, "left_out": 0}
    assert "alternate locations" not in level_table(metadata)


@pytest.mark.slow
@pytest.mark.parametrize("format", ["mmCIF", "PDB"])
def test_occupancy_takes_the_more_occupied_location(altloc_files, format):
    deposited = read_structure(data_file("1f2n.cif"))
    first = read_structure(altloc_files[format], altloc="first")
    occupancy = read_structure(altloc_files[format], altloc="occupancy")
    every, report = read_structure(altloc_files[format], altloc="all", return_report=True)
    assert report.altlocs == AltLocations("all", 8, 0)
    # location A is the deposited one; B, the more occupied, lies SHIFT further along x
    assert np.array_equal(first.position, deposited.position)
    moved = np.flatnonzero((occupancy.position != deposited.position).any(axis=1))
    assert len(moved) == len(MOVED)
    assert np.allclose(occupancy.position[moved] - deposited.position[moved], [SHIFT, 0, 0],
                       atol=1e-3)
    assert len(every) == ATOMS + len(MOVED)


def test_counts_are_the_models_before_the_assembly_copies_them(altloc_files):
    atoms, report = read_structure(altloc_files["mmCIF"], "1", return_report=True)
    altlocs = report.altlocs
    assert report.assembly_name == "complete icosahedral assembly"
    assert len(atoms) == 60 * ATOMS
    assert altlocs == AltLocations("first", 8, 4)
    assert altloc_lines(altlocs.as_dict(), 1, "1") == [
        "alternate locations in model 1 (before the assembly copies it): 8 atoms; kept the "
        "first location in each residue (--altloc first), left out 4"]
    assert inspect_structure(altloc_files["PDB"], altloc="all")["altloc"] == {
        "policy": "all", "atoms_with_altloc": 8, "left_out": 0}


def test_an_unknown_policy_is_refused(tmp_path):
    result = run("build", data_file("1f2n.cif"), "-o", tmp_path / "out.lod", "--altloc", "best")
    expect_one_line_error(result, "--altloc", "best")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_binarycif_coordinate_left_out_is_refused(tmp_path):
    import biotite.structure.io.pdbx as pdbx

    bcif = pdbx.BinaryCIFFile.read(data_file("1f2n.bcif"))
    atom_site = bcif.block["atom_site"]
    y = atom_site["Cartn_y"].as_array(np.float64)
    mask = np.full(len(y), pdbx.MaskValue.PRESENT, np.uint8)
    mask[[4, 9]] = pdbx.MaskValue.MISSING  # '?' in mmCIF
    atom_site["Cartn_y"] = pdbx.BinaryCIFColumn(pdbx.BinaryCIFData(y),
                                                pdbx.BinaryCIFData(mask))
    path = tmp_path / "masked.bcif"
    bcif.write(path)

    result = run("build", path, "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path),
                           "2 atom(s) of model 1 without coordinates (first: atom_site row 5)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["masked.bcif"]

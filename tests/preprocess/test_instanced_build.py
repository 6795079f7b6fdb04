"""Assemblies stored as instances (.lod version 2): what each copy holds, against the
flattened build of the same assembly, and instance tables that must be refused."""

import json
import time

import numpy as np
import pytest

from preprocess.build import build_lod
from preprocess.lodcheck import FileDefect, check_instances
from preprocess.lodfile import INSTANCE_DTYPE, LodFile
from preprocess.pointcode import unpack_points
from preprocess.structure import read_structure

from cli_run import expect_one_line_error, run
from conftest import ASSEMBLY_ROW_1F2N, data_file



def _placed_atoms(lod):
    """Every atom of an instanced file where its instance places it: positions (float64,
    Å), chain names, element symbols and residue numbers, instance after instance."""
    positions, chains, elements, residues = [], [], [], []
    names, symbols = lod.metadata["chain_names"], lod.metadata["element_symbols"]
    starts = np.cumsum([0] + [len(lod.metadata["prototypes"][p]["chains"])
                              for p in lod.instances["prototype"]])
    for index, instance in enumerate(lod.instances):
        first, end = lod.prototype_pages[instance["prototype"]]
        rotation, translation = instance["transform"][:, :3], instance["transform"][:, 3]
        for page in range(first, end):
            position = unpack_points(lod.points(page, 0))[0].astype(np.float64)
            fields = lod.atom_fields(page)
            positions.append(position @ rotation.T + translation)
            own = lod.instance_chains[starts[index] + fields["chain"].astype(np.int64)]
            chains.append(np.array(names, object)[own])
            elements.append(np.array(symbols, object)[fields["element"]])
            residues.append(fields["residue"])
    return (np.concatenate(positions), np.concatenate(chains), np.concatenate(elements),
            np.concatenate(residues))


def _sorted(position, chain, element, residue):
    order = np.lexsort((np.round(position[:, 2], 2), np.round(position[:, 1], 2),
                        np.round(position[:, 0], 2), residue, element.astype(str),
                        chain.astype(str)))
    return position[order], chain[order], element[order], residue[order]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["1f2n.cif", "1f2n.pdb"])
def test_every_atom_of_the_flattened_assembly_is_in_the_instanced_file(tmp_path, name):
    built = build_lod(data_file(name), tmp_path / "instanced.lod", assembly="1", jobs=2)
    assert built["version"] == 2
    assert (built["instances"]["count"], built["instances"]["atoms"]) == (60, 283_800)
    flat = read_structure(data_file(name), "1")
    expected = _sorted(flat.position.astype(np.float64),
                       np.array(flat.chain_names, object)[flat.chain],
                       np.array(flat.element_symbols, object)[flat.element], flat.residue)
    with LodFile(tmp_path / "instanced.lod") as lod:
        assert lod.metadata["atoms"] == 4_730  # the asymmetric unit, stored once
        found = _sorted(*_placed_atoms(lod))
    assert len(found[0]) == len(expected[0]) == 283_800
    assert np.abs(found[0] - expected[0]).max() <= 1e-3
    for got, want in zip(found[1:], expected[1:]):
        assert np.array_equal(got, want)


def test_an_instanced_build_is_the_same_bytes_with_any_number_of_workers(tmp_path):
    one = build_lod(data_file("1f2n.cif"), tmp_path / "one.lod", assembly="1", jobs=1,
                    max_atoms_per_page=1000)
    build_lod(data_file("1f2n.cif"), tmp_path / "two.lod", assembly="1", jobs=2,
              max_atoms_per_page=1000)
    assert one["pages"] > 4  # the prototype is split, so the workers share its pages
    assert (tmp_path / "one.lod").read_bytes() == (tmp_path / "two.lod").read_bytes()


@pytest.mark.slow
def test_the_bounds_are_those_of_the_flattened_atoms(tmp_path):
    instanced = build_lod(data_file("1f2n.cif"), tmp_path / "i.lod", assembly="1", jobs=2)
    flattened = build_lod(data_file("1f2n.cif"), tmp_path / "f.lod", assembly="1", jobs=2,
                          flatten=True)
    assert flattened["version"] == 1 and "instances" not in flattened
    for end in ("min", "max"):
        assert np.allclose(instanced["bounds"][end], flattened["bounds"][end], atol=1e-3)
    # one copy of the unit instead of 60: the file is that much smaller
    assert (tmp_path / "i.lod").stat().st_size * 20 < (tmp_path / "f.lod").stat().st_size


@pytest.mark.slow
def test_info_says_what_the_instances_are(tmp_path):
    out = tmp_path / "i.lod"
    assert run("build", data_file("1f2n.cif"), "--assembly", "1", "-o", out,
               "--jobs", "2").returncode == 0
    text = run("info", out)
    assert text.returncode == 0, text.stderr
    assert ("instanced: 60 copies of 1 part (4,730 atoms): 283,800 atoms in the scene"
            in text.stdout)
    summary = json.loads(run("info", out, "--json", "--verify").stdout)
    assert summary["format_version"] == 2 and summary["verified"] is True
    assert (summary["instances"]["count"], summary["instances"]["atoms"]) == (60, 283_800)
    assert summary["prototypes"] == [{"atoms": 4_730, "chains": ["A", "B", "C"],
                                      "instances": 60}]


@pytest.mark.slow
def test_a_billion_atoms_of_copies_build_in_seconds(tmp_path):
    # 216,000 copies of 1f2n's unit: flattened, 1,021,680,000 atoms (refused above 10⁸)
    path = tmp_path / "cubed.cif"
    path.write_text(data_file("1f2n.cif").read_text().replace(
        ASSEMBLY_ROW_1F2N, "1 '(1-60)(1-60)(1-60)' A,B,C,D,E,F,G,H,I \n"))
    started = time.perf_counter()
    built = build_lod(path, tmp_path / "cubed.lod", assembly="1", jobs=2)
    assert (built["instances"]["count"], built["instances"]["atoms"]) == (216_000,
                                                                          1_021_680_000)
    assert time.perf_counter() - started < 120  # not a hang: about 16 s on this machine
    with LodFile(tmp_path / "cubed.lod") as lod:
        assert len(lod.instances) == 216_000


@pytest.mark.slow
@pytest.mark.parametrize("row, problem", [
    ("1 '(1-60)(1-60)(1-60)(1-60)' A,B,C,D,E,F,G,H,I \n",
     "assembly '1' has 12,960,000 copies, more than the limit of 1,000,000 instances"),
])
def test_too_many_copies_are_refused_before_their_operators_are_made(tmp_path, row, problem):
    path = tmp_path / "many.cif"
    path.write_text(data_file("1f2n.cif").read_text().replace(ASSEMBLY_ROW_1F2N, row))
    started = time.perf_counter()
    result = run("build", path, "--assembly", "1", "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path), problem)
    assert time.perf_counter() - started < 60
    assert sorted(p.name for p in tmp_path.iterdir()) == ["many.cif"]


def _with_biomt(value_of):
    """1f2n.pdb with operator 2's first BIOMT row rewritten by `value_of(numbers)`."""
    lines = data_file("1f2n.pdb").read_text().splitlines(keepends=True)
    row = next(i for i, line in enumerate(lines) if line.startswith("REMARK 350   BIOMT1   2"))
    head, numbers = lines[row][:23], lines[row][23:].split()
    lines[row] = head + "".join(f"{v:>10}" for v in value_of(numbers)) + "\n"
    return "".join(lines)


@pytest.mark.slow
@pytest.mark.parametrize("row, what", [
    (lambda n: ["2.0", n[1], n[2], n[3]], "scaled"),
    (lambda n: ["0.0", "0.0", "0.0", n[3]], "singular"),
    (lambda n: ["nan", n[1], n[2], n[3]], "not finite"),
])
def test_an_operator_that_is_no_rotation_is_one_line(tmp_path, row, what):
    path = tmp_path / f"{what.replace(' ', '_')}.pdb"
    path.write_text(_with_biomt(row))
    result = run("build", path, "--assembly", "1", "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path), "assembly operator 2 is not a rotation",
                          "build it with --flatten")
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_a_damaged_instance_table_is_refused_when_opened(tmp_path):
    path = tmp_path / "i.lod"
    build_lod(data_file("1f2n.cif"), path, assembly="1", jobs=2)
    with LodFile(path) as lod:
        offset = lod.metadata["sections"]["instances"]["offset"]
    with open(path, "r+b") as file:  # one bit of instance 3's transform
        file.seek(offset + 3 * INSTANCE_DTYPE.itemsize + 20)
        byte = file.read(1)
        file.seek(-1, 1)
        file.write(bytes([byte[0] ^ 0x10]))
    expect_one_line_error(run("info", path), str(path),
                          "corrupt instance table (checksum mismatch)")


@pytest.mark.slow
@pytest.mark.parametrize("change, reason", [
    (lambda r: r["transform"].__setitem__((3, 0, 0), np.nan), "a transform is not finite"),
    (lambda r: r["transform"].__setitem__((3, slice(None), slice(0, 3)), 0.0),
     "a transform is not a rotation"),
    (lambda r: r["transform"].__setitem__((3, 0, 3), 1e12), "a transform moves beyond"),
    (lambda r: r["prototype"].__setitem__(3, 7), "an instance of no prototype"),
])
def test_an_instance_table_a_checksum_cannot_catch_is_refused(tmp_path, change, reason):
    # what a hostile writer, who recomputes every CRC, could write
    path = tmp_path / "i.lod"
    build_lod(data_file("1f2n.cif"), path, assembly="1", jobs=2)
    with LodFile(path) as lod:
        records, chains, metadata, pages = (lod.instances.copy(), lod.instance_chains,
                                            lod.metadata, lod.pages)
    change(records)
    with pytest.raises(FileDefect, match=reason):
        check_instances(metadata, pages, records, chains)


def test_negative_counts_in_an_instanced_file_are_refused_before_any_read(tmp_path):
    from preprocess.lodcheck import check_metadata

    path = tmp_path / "i.lod"
    build_lod(data_file("1f2n.cif"), path, assembly="1", jobs=2)
    with LodFile(path) as lod:
        metadata = json.loads(json.dumps(lod.metadata))
    check_metadata(metadata, 2)
    metadata["prototypes"][0]["instances"] = -1  # would make the chains section -3 long
    with pytest.raises(FileDefect, match="counts out of range"):
        check_metadata(metadata, 2)

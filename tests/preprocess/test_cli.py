"""The command line as a user meets it: real processes, their output and exit codes."""

import json

import pytest

from preprocess.lodfile import LodFile

from cli_run import expect_one_line_error, run
from conftest import ASSEMBLY_ROW_1F2N, data_file


@pytest.mark.slow
def test_build_info_and_inspect_json(tmp_path):
    out = tmp_path / "f.lod"
    built = run("build", data_file("1f2n.bcif"), "--assembly", "1", "-o", out, "--jobs", "2")
    assert built.returncode == 0, built.stderr
    assert "clustering pages" in built.stderr  # progress on stderr
    assert "283,800" in built.stdout  # the level table

    info = run("info", out, "--json", "--verify")
    assert info.returncode == 0, info.stderr
    summary = json.loads(info.stdout)
    # an assembly is stored as its unit once and 60 copies of it
    assert summary["levels"][0] == {**summary["levels"][0], "level": 0, "points": 4_730}
    assert summary["instances"]["atoms"] == 283_800
    assert [lv["level"] for lv in summary["levels"]] == list(range(8))
    assert summary["levels"][-1]["points"] == summary["pages"]
    assert summary["verified"] is True

    inspected = run("inspect", data_file("1M4X.pdb"), "--assembly", "1", "--json")
    assert inspected.returncode == 0, inspected.stderr
    described = json.loads(inspected.stdout)
    assert described["atoms"] == 16_284_240
    assert described["chains"] == 5_040
    assert [a["id"] for a in described["assemblies"]] == ["1"]


@pytest.mark.slow
def test_default_output_name_lands_in_the_working_directory(tmp_path):
    built = run("build", data_file("1f2n.pdb"), "--max-atoms-per-page", "8000", cwd=tmp_path)
    assert built.returncode == 0, built.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["1f2n.lod"]


@pytest.mark.slow
@pytest.mark.parametrize("name, content, problem", [
    ("empty.cif", "", "file is empty"),
    ("notes.txt", "hello", "unknown format"),
    ("words.pdb", "HEADER    NOTHING HERE\n", "contains no atoms"),
    ("words.cif", "this is not a structure\n", "not a structure"),
    ("nan.pdb", "ATOM      1  CA  GLY A   1         nan   2.000   3.000  1.00  0.00           C\n",
     "non-finite coordinates"),
    ("far.pdb", "ATOM      1  CA  GLY A   1       1e+20   2.000   3.000  1.00  0.00           C\n",
     "1 atom(s) with coordinates beyond ±1e+06 Å (first: atom 1, CA at (1e+20, 2, 3))"),
    ("unknown.cif", "data_x\nloop_\n" + "".join(
        f"_atom_site.{name}\n" for name in (
            "group_PDB", "id", "type_symbol", "label_atom_id", "label_alt_id", "label_comp_id",
            "label_asym_id", "label_entity_id", "label_seq_id", "pdbx_PDB_ins_code", "Cartn_x",
            "Cartn_y", "Cartn_z", "auth_seq_id", "auth_asym_id", "pdbx_PDB_model_num"))
     + "ATOM 1 C CA . ALA A 1 1 ? 1.0 2.0 3.0 1 A 1\n"
     + "ATOM 2 C CB . ALA A 1 1 ? ? 2.0 3.0 1 A 1\n"
     + "ATOM 3 O O . ALA A 1 1 ? 4.0 . 3.0 1 A 1\n",
     "2 atom(s) of model 1 without coordinates (first: atom_site row 2)"),
])
def test_bad_structures_write_nothing(tmp_path, name, content, problem):
    path = tmp_path / name
    path.write_text(content)
    out = tmp_path / "out.lod"
    result = run("build", path, "-o", out)
    expect_one_line_error(result, str(path), problem)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


@pytest.mark.slow
def test_missing_file_unknown_assembly_and_page_size(tmp_path):
    expect_one_line_error(run("build", tmp_path / "absent.cif", "-o", tmp_path / "o.lod"),
                           "absent.cif", "no such file")
    expect_one_line_error(run("build", data_file("1f2n.cif"), "--assembly", "42",
                               "-o", tmp_path / "o.lod"), "1f2n.cif", "no assembly '42'")
    expect_one_line_error(run("build", data_file("1f2n.cif"), "--max-atoms-per-page", "40000",
                               "-o", tmp_path / "o.lod"), "--max-atoms-per-page", "1..32768")
    expect_one_line_error(run("build", data_file("1f2n.cif"), "--method", "average",
                               "-o", tmp_path / "o.lod"), "unknown clustering method")
    expect_one_line_error(run("inspect", data_file("1f2n.cif"), "--assembly", "X"),
                           "no assembly 'X'")
    expect_one_line_error(run("build"), "required")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_info_refuses_damaged_files(lod_1f2n, tmp_path):
    truncated = tmp_path / "truncated.lod"
    truncated.write_bytes(lod_1f2n.read_bytes()[:100_000])
    expect_one_line_error(run("info", truncated), str(truncated), "truncated")
    garbage = tmp_path / "garbage.lod"
    garbage.write_bytes(b"x" * 1000)
    expect_one_line_error(run("info", garbage), str(garbage), "not a .lod file")

    corrupt = tmp_path / "corrupt.lod"
    data = bytearray(lod_1f2n.read_bytes())
    data[LodFile(lod_1f2n).metadata["sections"]["points_0"]["offset"] + 100] ^= 0xFF
    corrupt.write_bytes(bytes(data))
    result = run("info", corrupt, "--verify")
    assert result.returncode == 1
    assert "corrupt" in result.stderr and "Traceback" not in result.stderr




@pytest.mark.slow
@pytest.mark.parametrize("row, problem", [
    ("1 '(60-1)' A,B,C,D,E,F,G,H,I \n", "operator range '60-1' runs backwards"),
    ("1 ? A,B,C,D,E,F,G,H,I \n", "a pdbx_struct_assembly_gen row gives no operators or no "
                                 "chains ('?' or '.')"),
    ("1 '(1-60)' \n", "malformed pdbx_struct_assembly_gen"),
    ("1 '(100-150)' A,B,C,D,E,F,G,H,I \n",
     "assembly '1' uses 51 undefined operators (100, 101, 102, 103, 104 and 46 more)"),
    ("1 '(1-100000000)' A,B,C,D,E,F,G,H,I \n",
     "operator range '1-100000000' names 100,000,000 operators; the file defines 62"),
    ("1 '()' A,B,C,D,E,F,G,H,I \n", "an operator expression '()' lists no operators"),
])
def test_malformed_assemblies_are_one_line_and_write_nothing(tmp_path, row, problem):
    text = data_file("1f2n.cif").read_text()
    assert ASSEMBLY_ROW_1F2N in text
    path = tmp_path / "bad.cif"
    path.write_text(text.replace(ASSEMBLY_ROW_1F2N, row))
    result = run("build", path, "--assembly", "1", "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path), problem)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.cif"]


@pytest.mark.slow
def test_an_assembly_too_large_is_refused_before_it_is_made_and_inspect_counts_it(tmp_path):
    path = tmp_path / "cubed.cif"
    path.write_text(data_file("1f2n.cif").read_text().replace(
        ASSEMBLY_ROW_1F2N, "1 '(1-60)(1-60)(1-60)' A,B,C,D,E,F,G,H,I \n"))
    # flattened, 4,730 atoms × 216,000 copies would take 11.4 GiB of coordinates alone
    result = run("build", path, "--assembly", "1", "--flatten", "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path), "assembly '1' expands to 1,021,680,000 atoms "
                           "(216,000 copies), more than the limit of 100,000,000 "
                           "(preprocess build --max-atoms raises it)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cubed.cif"]
    lower = run("build", data_file("1f2n.cif"), "--assembly", "1", "--max-atoms", "100000",
                "--flatten", "-o", tmp_path / "out.lod")
    expect_one_line_error(lower, "expands to 283,800 atoms (60 copies), more than the limit "
                                  "of 100,000")
    from_pdb = run("build", data_file("1f2n.pdb"), "--assembly", "1", "--max-atoms", "100000",
                   "--flatten", "-o", tmp_path / "out.lod")  # REMARK 350's, checked alike
    stored = run("build", data_file("1f2n.cif"), "--assembly", "1", "--max-atoms", "4000",
                 "-o", tmp_path / "out.lod")  # instanced: the atoms it stores are counted
    expect_one_line_error(stored, "assembly '1' stores 4,730 atoms, more than the limit of 4,000")
    expect_one_line_error(from_pdb, "assembly '1' expands to ", "more than the limit of 100,000")
    described = json.loads(run("inspect", path, "--json").stdout)
    cubed = next(a for a in described["assemblies"] if a["id"] == "1")
    assert cubed["atoms"] == 1_021_680_000 and cubed["operators"] == 216_000


@pytest.mark.slow
def test_a_biomt_row_without_its_four_numbers_is_one_line(tmp_path):
    lines = data_file("1f2n.pdb").read_text().splitlines(keepends=True)
    row = next(i for i, line in enumerate(lines) if line.startswith("REMARK 350   BIOMT1"))
    lines[row] = lines[row][:45].rstrip() + "\n"  # the serial and three numbers left
    path = tmp_path / "short.pdb"
    path.write_text("".join(lines))
    biomolecule = next(line.split(":")[1].strip() for line in lines
                       if "BIOMOLECULE:" in line)
    result = run("build", path, "--assembly", biomolecule, "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path), "malformed REMARK 350 line 'BIOMT1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.pdb"]


@pytest.mark.slow
def test_an_operator_that_places_atoms_beyond_the_limit_is_one_line(tmp_path):
    lines = data_file("1f2n.pdb").read_text().splitlines(keepends=True)
    row = next(i for i, line in enumerate(lines) if line.startswith("REMARK 350   BIOMT1   2"))
    lines[row] = lines[row][:59] + "1e20".rjust(len(lines[row].rstrip()) - 59) + "\n"
    path = tmp_path / "far.pdb"
    path.write_text("".join(lines))
    result = run("build", path, "--assembly", "1", "-o", tmp_path / "out.lod")
    expect_one_line_error(result, str(path), "assembly operator 2 places atoms beyond "
                                              "±1e+06 Å (1 operator(s) do)")
    assert "Warning" not in result.stderr  # refused before the cast to float32 overflows
    assert sorted(p.name for p in tmp_path.iterdir()) == ["far.pdb"]

"""Mesoscale ensembles: PetWorld's SARS-CoV-2 virion, whose assembly rows each copy the
chains of a model of their own (``PDB_model_num``), named by ``auth_asym_id``; and the rows
that must be refused rather than build a smaller scene."""

import biotite.structure.io.pdbx as pdbx
import numpy as np
import pytest

from preprocess.build import build_lod
from preprocess.lodfile import LodFile
from preprocess.pointcode import unpack_points
from preprocess.structure import inspect_structure, read_instances, read_structure

from cli_run import expect_one_line_error, run
from conftest import ASSEMBLY_ROW_1F2N, INGREDIENTS, VIRION, VIRION_ATOMS, data_file



@pytest.mark.slow
def test_the_virion_is_every_ingredient_times_its_own_operators():
    summary = inspect_structure(data_file(VIRION), "1")
    assert summary["atoms"] == VIRION_ATOMS
    (assembly,) = summary["assemblies"]
    assert (assembly["operators"], assembly["atoms"]) == (696, VIRION_ATOMS)
    assert assembly["reading"] == {"models": "PDB_model_num", "chains": "auth_asym_id"}
    assert [(i["name"], i["model"], i["atoms"], i["copies"])
            for i in assembly["ingredients"]] == INGREDIENTS


def test_a_standard_assembly_reads_label_chains_of_the_model():
    (assembly, *_) = inspect_structure(data_file("1sva.cif.gz"))["assemblies"]
    assert assembly["reading"] == {"models": None, "chains": "label_asym_id"}
    assert assembly["ingredients"] is None
    assert assembly["atoms"] == 958_980


def _operators(path):
    """Operator id -> 3 × 4 ``[R | t]`` of the file's pdbx_struct_oper_list, and each
    assembly row's (model, operator ids), read with biotite alone."""
    block = pdbx.BinaryCIFFile.read(path).block
    table = block["pdbx_struct_oper_list"]
    matrix = np.stack([np.stack([table[f"matrix[{i}][{j}]"].as_array(float) for j in (1, 2, 3)]
                                + [table[f"vector[{i}]"].as_array(float)], axis=-1)
                       for i in (1, 2, 3)], axis=1)
    operators = dict(zip(table["id"].as_array(str), matrix))
    gen = block["pdbx_struct_assembly_gen"]
    rows = []
    for model, expression in zip(gen["PDB_model_num"].as_array(int),
                                 gen["oper_expression"].as_array(str)):
        first, last = map(int, expression.strip("()").split("-"))
        rows.append((int(model), [str(op) for op in range(first, last + 1)]))
    return operators, rows, block


@pytest.mark.slow
def test_each_ingredient_is_placed_by_its_own_operators():
    path = data_file(VIRION)
    instances, _ = read_instances(path, "1")
    operators, rows, block = _operators(path)
    assert [len(p) for p in instances.prototypes] == [atoms for _, _, atoms, _ in INGREDIENTS]
    assert instances.ingredients == tuple((model, name) for name, model, _, _ in INGREDIENTS)
    assert len(instances) == 696 and instances.atoms == VIRION_ATOMS
    copy = 0
    for model, names in rows:
        # the prototype holds model `model`'s atoms, every one of them
        deposited = pdbx.get_structure(pdbx.BinaryCIFFile.read(path), model=model)
        for op in names:
            p = instances.prototype[copy]
            assert instances.ingredients[p][0] == model
            assert np.allclose(instances.rotation[copy], operators[op][:, :3], atol=1e-12)
            assert np.allclose(instances.translation[copy], operators[op][:, 3], atol=1e-9)
            copy += 1
        stored = instances.prototypes[instances.prototype[copy - 1]].position
        assert np.array_equal(np.sort(stored, axis=0),
                              np.sort(deposited.coord.astype(np.float32), axis=0))
    assert copy == 696


@pytest.mark.slow
def test_a_flattened_virion_holds_each_ingredients_copies():
    atoms = read_structure(data_file(VIRION), "1")
    assert len(atoms) == VIRION_ATOMS
    ingredient = np.array([name.split("/")[0] for name in atoms.chain_names])[atoms.chain]
    names, counts = np.unique(ingredient, return_counts=True)
    assert dict(zip(names.tolist(), counts.tolist())) == {
        name: atoms * copies for name, _, atoms, copies in INGREDIENTS}
    # chains are named by ingredient, chain and operator: 1,192 copies of 18 chains
    assert len(atoms.chain_names) == 1_192
    assert "S/A_251" in atoms.chain_names and "membrane_rho/A_620" in atoms.chain_names


@pytest.mark.slow
def test_the_instanced_virion_file_names_its_ingredients(tmp_path):
    out = tmp_path / "virion.lod"
    built = build_lod(data_file(VIRION), out, assembly="1", jobs=2)
    assert (built["instances"]["count"], built["instances"]["atoms"]) == (696, VIRION_ATOMS)
    assert [(p["ingredient"], p["model"], p["atoms"], p["instances"])
            for p in built["prototypes"]] == INGREDIENTS
    with LodFile(out) as lod:
        # an S copy sits where operator 251 puts model 4's atoms
        first, end = lod.prototype_pages[3]
        stored = np.concatenate([unpack_points(lod.points(page, 0))[0]
                                 for page in range(first, end)]).astype(np.float64)
        transform = lod.instances["transform"][250]
    operators, _, _ = _operators(data_file(VIRION))
    assert np.allclose(transform, operators["251"])
    text = run("info", out).stdout
    assert "instanced: 696 copies of 8 ingredients (E 50 × 16,875 atoms" in text
    assert "S 30 × 85,354 atoms" in text and f"{VIRION_ATOMS:,} atoms in the scene" in text
    assert stored.shape == (85_354, 3)


@pytest.mark.slow
def test_inspect_says_how_the_rows_were_read():
    result = run("inspect", data_file(VIRION), "--assembly", "1")
    assert result.returncode == 0, result.stderr
    assert ("an ensemble of 8 ingredients: each row copies chains of the model its "
            "PDB_model_num names, by auth_asym_id") in result.stdout
    assert "ingredient S (model 4): 30 copies of 85,354 atoms" in result.stdout
    standard = run("inspect", data_file("1f2n.cif")).stdout
    assert "rows copy chains of the model read, by label_asym_id" in standard


def _damaged_virion(tmp_path, column, row, value):
    """The virion with one value of its assembly rows changed."""
    file = pdbx.BinaryCIFFile.read(data_file(VIRION))
    gen = file.block["pdbx_struct_assembly_gen"]
    values = gen[column].as_array(str)
    values[row] = value
    gen[column] = values
    path = tmp_path / "virion.bcif"
    file.write(path)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("column, row, value, problem", [
    ("PDB_model_num", 7, "9", "assembly '1' copies model 9, which the file lacks (it has 8)"),
    ("PDB_model_num", 2, "x", "pdbx_struct_assembly_gen row 3 names model 'x', not a model "
                              "number"),
    ("asym_id_list", 3, "A,B,Q", "pdbx_struct_assembly_gen row 4 lists chains that match no "
                                 "atom of model 4 (Q)"),
])
def test_an_ensemble_row_that_cannot_be_read_is_one_line(tmp_path, column, row, value,
                                                          problem):
    path = _damaged_virion(tmp_path, column, row, value)
    for command in ("build", "inspect"):
        result = run(command, path, "--assembly", "1", cwd=tmp_path)
        expect_one_line_error(result, str(path), problem)
    assert not list(tmp_path.glob("*.lod"))


@pytest.mark.slow
def test_a_standard_row_naming_a_chain_without_atoms_is_one_line(tmp_path):
    path = tmp_path / "1f2n.cif"
    path.write_text(data_file("1f2n.cif").read_text().replace(
        ASSEMBLY_ROW_1F2N, "1 '(1-60)'           A,B,C,Q \n"))
    result = run("build", path, "--assembly", "1", cwd=tmp_path)
    expect_one_line_error(result, "pdbx_struct_assembly_gen row 1 lists chains that match no "
                                  "atom (Q)")
    assert not list(tmp_path.glob("*.lod"))

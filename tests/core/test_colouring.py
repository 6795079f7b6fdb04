"""Colour schemes and the colour of coarse points, without a GPU: residue, entity and B-factor
colours, the majority and mean rules, chains hidden or in a colour of the user's, chain
groups of an assembly, and files built before the optional fields existed."""

import numpy as np
import pytest

from molod_addon.core import palette
from molod_addon.core.colouring import ChainStyle, Colouring, chain_groups
from molod_addon.core.dataset import SEEN_FLOOR, Dataset
from molod_addon.core.frame import DrawItem
from preprocess.build import build_lod, build_lod_from_atoms
from preprocess.elements import VDW_RADIUS
from preprocess.lodfile import LodFile
from preprocess.structure import Atoms

from conftest import data_file
from crafted import Crafted

# Three atoms 0.8 Å apart (one cluster from level 1 on: cut at 2 Å), and a fourth 40 Å away.
POSITION = np.array([[0, 0, 0], [0.8, 0, 0], [0.4, 0.7, 0], [40, 0, 0]], np.float32)


def _lod(path, element=("C", "C", "O", "N"), chain=(0, 0, 1, 1), residue_name=None,
         b_factor=None, entity=None):
    symbols = tuple(sorted(set(element)))
    code = np.array([symbols.index(e) for e in element], np.uint8)
    optional = {}
    if residue_name is not None:
        names = tuple(sorted(set(residue_name)))
        optional.update(residue_name=np.array([names.index(n) for n in residue_name],
                                              np.uint16), residue_names=names)
    if entity is not None:
        optional.update(entity=np.array(entity, np.uint16),
                        entities=tuple((str(i + 1), f"molecule {i + 1}")
                                       for i in range(max(entity) + 1)))
    if b_factor is not None:
        optional.update(b_factor=np.array(b_factor, np.float32))
    atoms = Atoms(POSITION, np.array([VDW_RADIUS[e] for e in element], np.float32), code,
                  np.array(chain, np.uint32), np.arange(4, dtype=np.int32), symbols,
                  ("A", "B"), **optional)
    build_lod_from_atoms(atoms, path, {"name": path.name})
    return Dataset(path)


def _seen(dataset):
    """How much each of the first three atoms counts in a coarse point's mean."""
    return SEEN_FLOOR + LodFile(dataset.path).atom_fields(0)["visibility"][:3] / 255.0


def _cluster(dataset, level=1):
    """The level's point the first three atoms form (the first page's atoms in file order)."""
    clusters = dataset._atom_clusters(0, level)
    assert dataset.n_pages == 1 and len(set(clusters[:3].tolist())) == 1
    return int(clusters[0])


def test_a_cluster_takes_the_element_most_of_its_atoms_have_or_their_mean(tmp_path):
    dataset = _lod(tmp_path / "c.lod")
    carbon, oxygen = palette.element_colours(["C", "O"])
    point = _cluster(dataset)
    assert dataset.colours(0, 1, Colouring("ELEMENT", "MAJORITY"))[point] == carbon
    # the mean counts each atom by how much of it is seen (three atoms 0.8 Å apart hide
    # much of one another)
    seen = _seen(dataset)
    assert seen.min() < seen.max()
    mean = palette.mean_colours(np.array([carbon, carbon, oxygen]), np.zeros(3, int),
                                weight=seen)[0]
    assert dataset.colours(0, 1, Colouring("ELEMENT", "MEAN"))[point] == mean
    assert dataset.colours(0, 0, "ELEMENT").tolist()[:3] == [carbon, carbon, oxygen]


def test_majority_ties_go_to_the_preferred_colour_then_the_smallest():
    colours = np.array([5, 7, 7, 5, 9, 9, 3], np.uint32)
    group = np.array([0, 0, 0, 1, 1, 2, 2])
    assert palette.majority_colours(colours, group, 4).tolist() == [7, 5, 3, 0]
    assert palette.majority_colours(colours, group, 4, np.array([5, 9, 9, 1], np.uint32)
                                    ).tolist() == [7, 9, 9, 0]


def test_residue_colours_are_rasmol_amino_and_shapely_nucleotides_others_grey():
    assert palette.residue_colours(["ASP", "GLU", "LYS", "DA", "A", "HOH", "XYZ"]).tolist() == (
        palette.pack_rgba8([(230, 10, 10), (230, 10, 10), (20, 90, 255), (160, 160, 255),
                            (160, 160, 255), palette.OTHER_RESIDUE_RGB,
                            palette.OTHER_RESIDUE_RGB]).tolist())


def test_bfactor_colours_run_blue_white_red_between_the_percentiles(tmp_path):
    b_factor = [10.0, 30.0, 50.0, 90.0]
    dataset = _lod(tmp_path / "b.lod", b_factor=b_factor)
    low, high = dataset.bfactor_range
    assert (low, high) == pytest.approx(tuple(np.percentile(b_factor, [5, 95])))
    blue, white, red = palette.pack_rgba8(palette.BFACTOR_RGB)
    assert palette.bfactor_colours([low - 5, (low + high) / 2, high + 5], low, high).tolist() == [
        blue, white, red]
    # a cluster has the colour of its atoms' mean B-factor as they are seen, whatever the rule
    point = _cluster(dataset)
    expected = palette.bfactor_colours([np.average(b_factor[:3], weights=_seen(dataset))],
                                       low, high)[0]
    for rule in ("MAJORITY", "MEAN"):
        assert dataset.colours(0, 1, Colouring("BFACTOR", rule))[point] == expected


def test_residue_and_entity_schemes_colour_by_their_tables(tmp_path):
    dataset = _lod(tmp_path / "r.lod", residue_name=["ALA", "ALA", "HOH", "GLY"],
                   entity=[0, 0, 1, 0])
    assert dataset.colour_schemes == ("ELEMENT", "CHAIN", "RESIDUE", "ENTITY")
    assert dataset.missing_for("BFACTOR") == (
        "This .lod has no B-factors (its atoms were not read from a structure file)")
    atoms = dataset._lod.atom_fields(0)
    table = np.array(dataset.metadata["residue_names"])
    assert dataset.colours(0, 0, "RESIDUE").tolist() == palette.residue_colours(
        table[atoms["residue_name"]]).tolist()
    assert dataset.colours(0, 0, "ENTITY").tolist() == palette.entity_colours(
        atoms["entity"]).tolist()
    point = _cluster(dataset)
    majority = {scheme: Colouring(scheme, "MAJORITY") for scheme in ("ENTITY", "RESIDUE")}
    assert dataset.colours(0, 1, majority["ENTITY"])[point] == palette.entity_colours(0)
    assert dataset.colours(0, 1, majority["RESIDUE"])[point] == (
        palette.residue_colours(["ALA"])[0])
    # the default rule, the mean: entity 1's colour and entity 2's as much as each is seen
    assert dataset.colours(0, 1, "ENTITY")[point] == palette.mean_colours(
        palette.entity_colours([0, 0, 1]), np.zeros(3, int), weight=_seen(dataset))[0]


def test_hidden_chains_hide_the_clusters_they_are_most_of(tmp_path):
    dataset = _lod(tmp_path / "h.lod")  # chain A: the two carbons; B: the oxygen and the N
    point = _cluster(dataset)
    hide_b = Colouring("ELEMENT", "MEAN", ChainStyle.of(hidden={"B"}))
    atoms = dataset.colours(0, 0, hide_b)
    chain = dataset._lod.atom_fields(0)["chain"]
    assert (atoms[chain == 1] == 0).all() and (atoms[chain == 0] != 0).all()
    # the cluster is two thirds chain A: shown, coloured by its shown atoms alone
    carbon = palette.element_colours(["C"])[0]
    assert dataset.colours(0, 1, hide_b)[point] == carbon
    hide_a = Colouring("ELEMENT", "MAJORITY", ChainStyle.of(hidden={"A"}))
    assert dataset.colours(0, 1, hide_a)[point] == 0
    assert dataset.colours(0, 0, hide_a)[chain == 1].min() > 0


def test_a_colour_of_the_users_replaces_the_schemes_for_its_chain(tmp_path):
    dataset = _lod(tmp_path / "u.lod", b_factor=[10.0, 20.0, 30.0, 40.0])
    red = palette.pack_rgba8([255, 0, 0])
    style = ChainStyle.of(colours={"A": (1.0, 0.0, 0.0)})
    chain = dataset._lod.atom_fields(0)["chain"]
    for scheme in ("ELEMENT", "CHAIN", "BFACTOR"):
        atoms = dataset.colours(0, 0, Colouring(scheme, "MAJORITY", style))
        assert (atoms[chain == 0] == red).all() and (atoms[chain == 1] != red).all()
        # two of the cluster's three atoms are chain A: the cluster is red too
        assert dataset.colours(0, 1, Colouring(scheme, "MAJORITY", style))[
            _cluster(dataset)] == red


def test_changed_chains_name_what_a_new_style_recolours(tmp_path):
    dataset = _lod(tmp_path / "d.lod")
    before = Colouring("CHAIN")
    after = Colouring("CHAIN", chains=ChainStyle.of(hidden={"B"}))
    assert dataset.changed_chains(before, after).tolist() == [1]
    assert dataset.changed_chains(before, Colouring("ELEMENT")) is None
    assert dataset.page_has_chains(0, np.array([1])) and not dataset.page_has_chains(
        0, np.array([], int))


def test_assembly_copies_group_by_the_deposited_chain():
    names, group, copies = chain_groups(["A_1", "B_1", "A_2", "B_2", "C_1x61"], "1")
    assert names == ("A", "B", "C") and group.tolist() == [0, 1, 0, 1, 2]
    assert copies.tolist() == [2, 2, 1]
    # a deposited model's chain ids are taken whole
    assert chain_groups(["A_1", "B"], None)[0] == ("A_1", "B")


def test_a_file_without_the_optional_fields_offers_element_and_chain(tmp_path):
    # as files were built before: no optional fields (and no visibility, molod < 0.5)
    _lod(tmp_path / "new.lod")
    Crafted(tmp_path / "new.lod", tmp_path / "old.lod").as_before_0_5().write()
    dataset = Dataset(tmp_path / "old.lod")
    lod = LodFile(tmp_path / "old.lod")
    assert lod.optional_fields == () and lod.verify() == []
    assert set(lod.metadata["sections"]) == {"pages", "element", "chain", "residue"} | {
        f"{kind}_{level}" for kind in ("points", "atom") for level in range(lod.n_levels)}
    assert dataset.colour_schemes == ("ELEMENT", "CHAIN")
    with pytest.raises(ValueError, match="has no residue names"):
        dataset.colours(0, 0, "RESIDUE")
    # the renderer draws such a data set by element, a cluster in its atoms' mean colour
    item = DrawItem(dataset, np.eye(4), colour_scheme="RESIDUE")
    assert item.colouring.scheme == "ELEMENT"
    carbon, oxygen = palette.element_colours(["C", "O"])
    assert dataset.colours(0, 1, "ELEMENT")[_cluster(dataset)] == palette.mean_colours(
        np.array([carbon, carbon, oxygen]), np.zeros(3, int))[0]


def test_realize_leaves_hidden_chains_out(tmp_path):
    from molod_addon.core.lod import LodSettings
    from molod_addon.core.realize import realized_points

    dataset = _lod(tmp_path / "realize.lod")  # chain B: the oxygen and the far nitrogen
    view = np.eye(4)
    view[:3, 3] = [-20, 0, -100]
    f, near, far = 1 / np.tan(np.radians(20)), 1.0, 1000.0
    projection = np.array([[f, 0, 0, 0], [0, f, 0, 0],
                           [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                           [0, 0, -1, 0]])
    manual = LodSettings(mode="MANUAL", render_level=0.0)
    shown = realized_points(DrawItem(dataset, np.eye(4), lod=manual), [(view, projection)], 500)
    hidden = realized_points(DrawItem(dataset, np.eye(4), lod=manual,
                                      chain_style=ChainStyle.of(hidden={"B"})),
                             [(view, projection)], 500)
    assert len(shown[0]) == 4 and len(hidden[0]) == 2
    assert np.allclose(np.sort(hidden[0][:, 0]), [0.0, 0.8])  # the two carbons of chain A


def test_a_structure_without_b_factors_says_so_and_an_old_file_says_build_again(tmp_path):
    # 1f2n with one atom's B-factor unknown: the build stores none (every atom needs one)
    text = data_file("1f2n.cif").read_text()
    row = "ATOM   1    N  N   . LEU A 1 50  ? 115.155 3.909   179.230 1.00 87.17  "
    assert row in text
    source = tmp_path / "no-b.cif"
    source.write_text(text.replace(row, row.replace(" 87.17  ", " ?      "), 1))
    path = tmp_path / "no-b.lod"
    build_lod(source, path, jobs=1)
    dataset = Dataset(path)
    assert "BFACTOR" not in dataset.colour_schemes
    assert dataset.missing_for("BFACTOR") == (
        "The structure has no B-factors: no-b.cif does not give them for every atom")
    # the same file as a molod before 0.2 wrote it: building again is what helps there
    crafted = Crafted(path, tmp_path / "old.lod")
    crafted.metadata["created_by"] = "molod preprocess 0.1.0"
    assert Dataset(crafted.write()).missing_for("BFACTOR") == (
        "This .lod has no B-factors: it was built before they were stored. Import its "
        "structure file again to colour by them")

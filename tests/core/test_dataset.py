"""The renderer's view of a .lod: boxes, counts, errors, and colours per level."""

import numpy as np
import pytest

from molod_addon.core.colouring import Colouring
from molod_addon.core.dataset import SEEN_FLOOR, Dataset
from molod_addon.core.errors import LodFormatError
from molod_addon.core.palette import chain_colours, element_colours


def _rgb(packed):
    return np.stack([(packed >> s) & 0xFF for s in (0, 8, 16)], 1).astype(np.float64)


def test_coarse_levels_by_the_mean_rule_keep_the_atoms_mean_element_colour(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    page = int(np.argmax(dataset.counts[:, 0]))
    # each atom counts by how much of it is seen from outside the page
    seen = SEEN_FLOOR + dataset._lod.atom_fields(page)["visibility"] / 255.0
    atoms = np.average(_rgb(dataset.colours(page, 0, "ELEMENT")), axis=0, weights=seen)
    mean = Colouring("ELEMENT", "MEAN")
    for level in (1, 2, 4, dataset.n_levels - 1):
        # each point stands for its atoms as they are seen: weighting point colours by their
        # atoms' weights gives back the seen mean colour of the page's atoms (to the rounding
        # of 8-bit channels)
        cluster = dataset._atom_clusters(page, level)
        weight = np.bincount(cluster, seen)
        points = _rgb(dataset.colours(page, level, mean))
        assert np.abs((points * weight[:, None]).sum(0) / weight.sum() - atoms).max() < 0.6


def test_chain_colours_by_the_majority_rule_come_from_an_atom_of_the_cluster(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    page = 0
    cluster = dataset._atom_clusters(page, 3)
    chain = dataset._lod.atom_fields(page)["chain"]
    colours = dataset.colours(page, 3, Colouring("CHAIN", "MAJORITY"))
    for point in range(len(colours)):
        assert colours[point] in chain_colours(chain[cluster == point])


def test_boxes_counts_and_errors(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    assert dataset.points_total == 283_800
    assert np.all(dataset.box_min < dataset.box_max)
    assert np.all(np.diff(dataset.counts, axis=1) <= 0)  # coarser levels have fewer points
    assert np.all(dataset.error[:, 0] == 0) and np.all(dataset.error[:, 1:] > 0)


def test_unknown_colour_scheme(lod_1f2n):
    with pytest.raises(ValueError, match="unknown colour scheme 'rainbow'"):
        Dataset(lod_1f2n).colours(0, 0, "rainbow")


def test_element_palette_is_cpk():
    carbon, oxygen = element_colours(["C", "O"])
    assert carbon & 0xFF == (carbon >> 8) & 0xFF == (carbon >> 16) & 0xFF  # grey
    assert oxygen & 0xFF == 255 and (oxygen >> 8) & 0xFF < 5  # red


def test_not_a_lod(tmp_path):
    path = tmp_path / "x.lod"
    path.write_bytes(b"\x00" * 100)
    with pytest.raises(LodFormatError, match="x.lod: not a .lod file"):
        Dataset(path)


def test_the_summary_says_what_the_data_set_is(lod_1f2n, tmp_path):
    from blender_scene import atoms_lod

    size_mb = lod_1f2n.stat().st_size / 1e6
    assert Dataset(lod_1f2n).summary() == [
        "1f2n.cif, assembly 1", "“complete icosahedral assembly”", "283,800 atoms, 8 levels",
        "60 copies of 4,730 atoms", "60 pages, 1 stored", f"{size_mb:,.1f} MB on disk"]
    one = Dataset(atoms_lod(tmp_path / "one.lod", [[0, 0, 0]]))
    assert one.summary()[:2] == ["one.lod, model 1 as deposited", "1 atom in 1 page, 8 levels"]

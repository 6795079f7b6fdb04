import numpy as np
import pytest

from preprocess.levels import CUTOFFS, METHODS, _monotone_heights, page_levels
from preprocess.octree import build_pages
from preprocess.structure import read_structure

from conftest import data_file


@pytest.fixture(scope="module")
def page():
    """The largest page of 1f2n assembly 1 (a real protein page of ~16k atoms)."""
    atoms = read_structure(data_file("1f2n.cif"), "1")
    order, starts, _ = build_pages(atoms.position)
    largest = int(np.argmax(np.diff(starts)))
    index = order[starts[largest]:starts[largest + 1]]
    return atoms.position[index].astype(np.float64), atoms.radius[index].astype(np.float64)


def _atom_cluster(levels, level):
    """Cluster of each atom at `level`, found by following parent ids up from the atoms."""
    cluster = np.arange(len(levels[0].position))
    for below in levels[:level]:
        cluster = below.parent[cluster]
    return cluster


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_levels_nest_and_link_by_parent_and_heir(page, method):
    position, radius = page
    levels = page_levels(position, radius, method)
    assert len(levels) == len(CUTOFFS) + 2
    counts = [len(level.position) for level in levels]
    assert counts[0] == len(position) and counts[-1] == 1
    assert counts == sorted(counts, reverse=True)
    for level in range(1, len(levels)):
        cluster = _atom_cluster(levels, level)
        # nesting: each point is the mean of exactly the atoms whose parents lead to it
        members = np.bincount(cluster, minlength=counts[level])
        assert members.min() >= 1
        mean = np.stack([np.bincount(cluster, position[:, k]) for k in range(3)], 1)
        np.testing.assert_allclose(mean / members[:, None], levels[level].position, atol=1e-6)
        # the representative atom lies in its point's cluster
        assert np.array_equal(cluster[levels[level].atom], np.arange(counts[level]))
    for child, parent in zip(levels[:-1], levels[1:]):
        assert child.parent.max() < len(parent.position)
        # one heir per parent: the child closest to the parent's centre
        assert np.array_equal(np.bincount(child.parent[child.heir]),
                              np.ones(len(parent.position)))
        distance = np.linalg.norm(child.position - parent.position[child.parent], axis=1)
        closest = np.full(len(parent.position), np.inf)
        np.minimum.at(closest, child.parent, distance)
        np.testing.assert_array_equal(distance[child.heir], closest[child.parent[child.heir]])


def test_cluster_radius_follows_thesis_equation_3_2():
    position = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    radius = np.array([1.5, 1.7])
    levels = page_levels(position, radius, radius_rule="eq3.2")
    level1 = levels[1]
    np.testing.assert_allclose(level1.position, [[0.5, 0, 0]])
    # mean over atoms of (distance to centre + radius)
    assert level1.radius[0] == pytest.approx(((0.5 + 1.5) + (0.5 + 1.7)) / 2)
    # the page sphere covers every atom
    assert levels[-1].radius[0] == pytest.approx(0.5 + 1.7)
    assert levels[0].heir.tolist() == [True, False] or levels[0].heir.tolist() == [False, True]


def test_last_level_covers_all_atoms_and_the_level_below(page):
    position, radius = page
    levels = page_levels(position, radius)
    top = levels[-1]
    reach = np.linalg.norm(position - top.position[0], axis=1) + radius
    below = np.linalg.norm(levels[-2].position - top.position[0], axis=1) + levels[-2].radius
    assert reach.max() <= top.radius[0] + 1e-9
    assert below.max() <= top.radius[0] + 1e-9


def test_inverted_merges_are_raised_to_their_subtree_height():
    # merge 0 joins leaves 0, 1 at 3.0; merge 1 joins it with leaf 2 at 2.0 (an inversion);
    # merge 2 joins leaf 3 at 5.0
    left = np.array([0, 4, 5])
    right = np.array([1, 2, 3])
    height = _monotone_heights(left, right, np.array([3.0, 2.0, 5.0]), 4)
    np.testing.assert_array_equal(height, [3.0, 3.0, 5.0])


def test_single_atom_and_coincident_pages():
    one = page_levels(np.array([[1.0, 2, 3]]), np.array([1.7]))
    assert [len(level.position) for level in one] == [1] * (len(CUTOFFS) + 2)
    assert one[-1].radius[0] == pytest.approx(1.7)
    same = page_levels(np.zeros((500, 3)), np.full(500, 1.5), radius_rule="eq3.2")
    assert [len(level.position) for level in same][1:] == [1] * (len(CUTOFFS) + 1)
    assert same[1].error_max == pytest.approx(0.0)
    # the default volume rule counts coincident atoms as disjoint (R³ = Σr³) and its recorded
    # error says so
    summed = page_levels(np.zeros((500, 3)), np.full(500, 1.5))
    assert summed[1].radius[0] == pytest.approx(1.5 * 500 ** (1 / 3))
    assert summed[1].error_max == pytest.approx(1.5 * 500 ** (1 / 3) - 1.5)


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="unknown clustering method 'average'"):
        page_levels(np.zeros((2, 3)), np.ones(2), "average")

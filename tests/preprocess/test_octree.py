import numpy as np
import pytest

from preprocess.octree import MAX_ATOMS_PER_PAGE, build_pages
from preprocess.structure import read_structure

from conftest import data_file


def _check_partition(position, max_atoms):
    order, starts, depth = build_pages(position.astype(np.float32), max_atoms)
    sizes = np.diff(starts)
    assert np.array_equal(np.sort(order), np.arange(len(position)))  # every atom once
    assert sizes.min() >= 1 and sizes.max() <= max_atoms
    assert len(depth) == len(sizes)
    return order, starts, depth


@pytest.mark.slow
def test_real_capsid_pages_are_full_and_compact():
    atoms = read_structure(data_file("1sva.cif.gz"), "1")
    order, starts, depth = _check_partition(atoms.position, MAX_ATOMS_PER_PAGE)
    assert len(starts) - 1 == 60
    assert depth.min() >= 2  # 958,980 atoms need at least two splits
    # a page is a compact region: its atoms' box is far smaller than the capsid
    capsid = np.ptp(atoms.position, axis=0).max()
    for p in range(len(starts) - 1):
        page = atoms.position[order[starts[p]:starts[p + 1]]]
        assert np.ptp(page, axis=0).max() < 0.6 * capsid


def test_thousands_of_coincident_atoms_terminate():
    position = np.zeros((5000, 3))
    order, starts, depth = _check_partition(position, 1000)
    assert np.diff(starts).tolist() == [1000] * 5


def test_coincident_cluster_inside_spread_atoms():
    rng = np.random.default_rng(1)
    position = np.concatenate([np.full((3000, 3), 7.0), rng.uniform(0, 100, (3000, 3))])
    _check_partition(position, 512)


def test_atoms_on_a_line():
    position = np.zeros((10_000, 3))
    position[:, 0] = np.arange(10_000) * 1.5
    order, starts, _ = _check_partition(position, 1000)
    # each page is an interval of the line
    for p in range(len(starts) - 1):
        x = position[order[starts[p]:starts[p + 1]], 0]
        assert np.ptp(x) < 1.5 * 1000 * 1.01


@pytest.mark.parametrize("n", [1, 2])
def test_one_and_two_atoms(n):
    order, starts, depth = _check_partition(np.arange(3 * n, dtype=float).reshape(n, 3), 1)
    assert len(starts) - 1 == n


def test_huge_coordinates():
    rng = np.random.default_rng(2)
    position = rng.uniform(-1e30, 1e30, (20_000, 3))
    position[:5] = [1e30, 1e30, 1e30]  # and a few coincident at the extreme
    _check_partition(position, 4096)


def test_page_size_limit_is_enforced():
    with pytest.raises(ValueError, match="1..32768"):
        build_pages(np.zeros((10, 3), np.float32), MAX_ATOMS_PER_PAGE + 1)

"""The radius of a coarse point (``--radius-rule``): each rule's defining property on small
hand-made clusters, the Hausdorff bound and the covering last level for every rule on a real
page, the command line option and the ``radius_rule`` metadata (and files without it)."""

import json

import numpy as np
import pytest

from preprocess.build import DEFAULT_RADIUS_RULE, build_lod
from preprocess.cli import info_summary
from preprocess.levels import RADIUS_RULES, page_levels
from preprocess.lodfile import LodFile
from preprocess.octree import build_pages
from preprocess.structure import read_structure

from cli_run import expect_one_line_error, run
from crafted import Crafted
from conftest import data_file

#: One cut between the atoms and the page sphere: every atom of the tests below merges.
WIDE = (20.0,)


def _one_cluster(position, radius, rule):
    """The radius of the one level-1 cluster that `position` (n, 3) forms under `rule`."""
    levels = page_levels(np.asarray(position, float), np.asarray(radius, float),
                         cutoffs=WIDE, radius_rule=rule)
    assert len(levels[1].radius) == 1
    return levels[1].radius[0]


@pytest.fixture(scope="module")
def page():
    """3,000 atoms of the largest page of 1f2n assembly 1 (a real protein)."""
    atoms = read_structure(data_file("1f2n.cif"), "1")
    order, starts, _ = build_pages(atoms.position)
    largest = int(np.argmax(np.diff(starts)))
    index = order[starts[largest]:starts[largest + 1]][:3000]
    return atoms.position[index].astype(np.float64), atoms.radius[index].astype(np.float64)


DISJOINT = ([[0.0, 0, 0], [5.0, 0, 0], [0, 6.0, 0]], [1.5, 1.7, 1.2])


def test_eq_3_2_is_the_mean_of_distance_plus_radius():
    position, radius = [[0.0, 0, 0], [1.0, 0, 0]], [1.5, 1.7]
    assert _one_cluster(position, radius, "eq3.2") == pytest.approx(((0.5 + 1.5) + (0.5 + 1.7)) / 2)


def test_volume_of_disjoint_atoms_is_the_sum_of_their_volumes():
    position, radius = DISJOINT
    volume = _one_cluster(position, radius, "volume")
    assert volume**3 == pytest.approx(np.sum(np.power(radius, 3)), rel=1e-12)


def test_area_disjoint_is_the_root_sum_of_squares():
    position, radius = DISJOINT
    assert _one_cluster(position, radius, "area")**2 == pytest.approx(
        np.sum(np.square(radius)), rel=1e-12)


def test_two_bonded_atoms_by_each_rule():
    # two carbons 1.5 Å apart: eq. 3.2 puts one sphere around both (the mean of 0.75 + 1.7),
    # the volume rule one of their summed volumes, the area rule one of their summed discs
    r, d = 1.7, 1.5
    pair = [[0.0, 0, 0], [d, 0, 0]], [r, r]
    assert _one_cluster(*pair, "eq3.2") == pytest.approx(d / 2 + r)
    assert _one_cluster(*pair, "volume") == pytest.approx(2 ** (1 / 3) * r)
    assert _one_cluster(*pair, "area") == pytest.approx(2 ** (1 / 2) * r)


def test_one_atom_keeps_its_radius_by_every_rule():
    for rule in RADIUS_RULES:
        assert _one_cluster([[1.0, 2, 3]], [1.7], rule) == pytest.approx(1.7)


@pytest.mark.parametrize("rule", RADIUS_RULES)
def test_last_level_covers_everything(page, rule):
    position, radius = page
    levels = page_levels(position, radius, radius_rule=rule)
    top = levels[-1]
    reach = np.linalg.norm(position - top.position[0], axis=1) + radius
    below = np.linalg.norm(levels[-2].position - top.position[0], axis=1) + levels[-2].radius
    assert reach.max() <= top.radius[0] + 1e-9
    assert below.max() <= top.radius[0] + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("rule", RADIUS_RULES)
def test_recorded_error_bounds_the_hausdorff_distance_for_every_rule(page, rule):
    position, radius = page
    levels = page_levels(position, radius, radius_rule=rule)
    rng = np.random.default_rng(7)

    def samples(centre, r, n):
        pick = rng.integers(0, len(centre), n)
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return centre[pick] + direction * (r[pick] * rng.random(n) ** (1 / 3))[:, None]

    def distance_to_union(points, centre, r):
        d = np.linalg.norm(points[:, None, :] - centre[None], axis=2) - r[None]
        return np.maximum(d.min(axis=1), 0)

    for number, spheres in enumerate(levels[1:4], 1):
        in_atoms = samples(position, radius, 2000)
        in_spheres = samples(spheres.position, spheres.radius, 2000)
        worst = max(distance_to_union(in_atoms, spheres.position, spheres.radius).max(),
                    distance_to_union(in_spheres, position, radius).max())
        assert worst <= spheres.error_max
        assert 0 < spheres.error_mean <= spheres.error_max
        # the bound is the largest per-atom ball-to-ball Hausdorff distance, from this R
        cluster = np.arange(len(position))
        for below in levels[:number]:
            cluster = below.parent[cluster]
        per_atom = (np.linalg.norm(position - spheres.position[cluster], axis=1)
                    + np.abs(spheres.radius[cluster] - radius))
        assert spheres.error_max == pytest.approx(per_atom.max())


def test_unknown_rule_is_refused():
    with pytest.raises(ValueError, match="unknown radius rule 'mean'"):
        page_levels(np.zeros((2, 3)), np.ones(2), radius_rule="mean")


@pytest.mark.slow
def test_cli_option_is_recorded_shown_and_checked(tmp_path):
    out = tmp_path / "area.lod"
    built = run("build", data_file("1f2n.pdb"), "-o", out, "--radius-rule", "area",
                "--jobs", "1")
    assert built.returncode == 0, built.stderr
    assert "area radii" in built.stdout
    with LodFile(out) as lod:
        assert lod.metadata["parameters"]["radius_rule"] == "area"
    info = run("info", out, "--json")
    assert json.loads(info.stdout)["parameters"]["radius_rule"] == "area"
    assert "area radii" in run("info", out).stdout

    bad = run("build", data_file("1f2n.pdb"), "-o", tmp_path / "bad.lod", "--radius-rule",
              "mean")
    expect_one_line_error(bad, "unknown radius rule 'mean'", "volume", "eq3.2", "area")
    assert not (tmp_path / "bad.lod").exists()


def _without_radius_rule(source, target):
    """A copy of `source` whose metadata has no ``parameters.radius_rule`` (as files built
    before molod preprocess 0.3 have), its checksums recomputed."""
    crafted = Crafted(source, target)
    del crafted.metadata["parameters"]["radius_rule"]
    return crafted.write()


def test_metadata_round_trip_and_old_files_without_the_rule(tmp_path):
    path = tmp_path / "new.lod"
    metadata = build_lod(data_file("1f2n.pdb"), path, max_atoms_per_page=1000,
                         radius_rule="eq3.2")
    with LodFile(path) as lod:
        assert lod.metadata["parameters"] == metadata["parameters"]
        assert lod.metadata["parameters"]["radius_rule"] == "eq3.2"
    old = _without_radius_rule(path, tmp_path / "old.lod")
    with LodFile(old) as lod:
        assert "radius_rule" not in lod.metadata["parameters"]
        assert info_summary(lod)["parameters"]["radius_rule"] == "eq3.2"
        assert lod.verify() == []
    assert "eq3.2 radii" in run("info", old).stdout


def test_default_rule_and_byte_stable_across_jobs(tmp_path):
    one, two = tmp_path / "one.lod", tmp_path / "two.lod"
    build_lod(data_file("1f2n.pdb"), one, max_atoms_per_page=1000, jobs=1)
    meta = build_lod(data_file("1f2n.pdb"), two, max_atoms_per_page=1000, jobs=2)
    assert meta["parameters"]["radius_rule"] == DEFAULT_RADIUS_RULE
    assert one.read_bytes() == two.read_bytes()

"""Chains shown, hidden and recoloured, on real pixels through the MOLOD engine: a hidden
chain leaves its pixels empty in the sphere and in the surface style, a colour of the user's
shows, and changing either uploads the pages' colours again, not their points."""

import numpy as np
import pytest

from blender_scene import Scene, camera_at, orthographic
from preprocess.build import build_lod_from_atoms
from preprocess.elements import VDW_RADIUS
from preprocess.structure import Atoms

SIZE = (160, 80)


@pytest.fixture(scope="module")
def two_chains(tmp_path_factory):
    """Chain A: four carbons around x = -6 Å; chain B: four carbons around x = +6 Å."""
    offsets = np.array([[0, 0, 0], [1.2, 0, 0], [0, 1.2, 0], [1.2, 1.2, 0]]) - 0.6
    position = np.concatenate([offsets + [-6, 0, 0], offsets + [6, 0, 0]]).astype(np.float32)
    chain = np.repeat(np.array([0, 1], np.uint32), 4)
    atoms = Atoms(position, np.full(8, VDW_RADIUS["C"], np.float32), np.zeros(8, np.uint8),
                  chain, np.arange(8, dtype=np.int32), ("C",), ("A", "B"))
    path = tmp_path_factory.mktemp("chains") / "two_chains.lod"
    build_lod_from_atoms(atoms, path, {"name": path.name})
    return path


def _render(scene):
    # 20 Å wide, 10 Å high: chain A on the left half, chain B on the right
    return scene.render(camera_at(50), orthographic(5.0, 2.0, 1, 100), SIZE)


def _halves(frame):
    covered = frame["colour"][..., 3] > 0
    return covered[:, : SIZE[0] // 2], covered[:, SIZE[0] // 2:]


@pytest.mark.parametrize("style", ["SPHERES", "SURFACE"])
def test_a_hidden_chain_leaves_its_pixels_empty(two_chains, style):
    scene = Scene()
    holder = scene.add(two_chains, style=style, lod_mode="MANUAL", render_level=0.0)
    assert [group.name for group in holder.molod.chain_groups] == ["A", "B"]
    left, right = _halves(_render(scene))
    assert left.sum() > 500 and right.sum() > 500  # both drawn
    holder.molod.chain_groups["B"].show = False
    frame = _render(scene)
    left, right = _halves(frame)
    assert left.sum() > 500 and right.sum() == 0
    assert (frame["depth"][:, SIZE[0] // 2:] == pytest.approx(1e10))  # no depth either


def test_a_colour_of_the_users_shows_and_only_the_colours_are_uploaded_again(two_chains):
    scene = Scene()
    holder = scene.add(two_chains, lod_mode="MANUAL", render_level=0.0)
    _render(scene)
    group = holder.molod.chain_groups["A"]
    group.colour = (1.0, 0.0, 0.0)
    group.use_colour = True
    frame = _render(scene)
    assert frame["stats"]["pages_uploaded"] == 0 and frame["stats"]["pages_recoloured"] == 1
    left, right = _halves(frame)
    colour = frame["colour"][..., :3] / np.maximum(frame["colour"][..., 3:], 1e-6)
    red = colour[:, : SIZE[0] // 2][left]
    grey = colour[:, SIZE[0] // 2:][right]
    # lit red: green and blue stay dark; chain B keeps carbon's grey (equal channels)
    assert np.median(red[:, 0]) > 0.3 and np.median(red[:, 1:]) < 0.02
    assert np.abs(grey[:, 0] - grey[:, 2]).max() < 0.02
    again = _render(scene)["stats"]
    assert again["pages_uploaded"] == 0 and again["pages_recoloured"] == 0


@pytest.fixture(scope="module")
def chain_per_page(tmp_path_factory):
    """Eight clumps of 200 atoms on the corners of a 100 Å cube, one page and one chain
    each (chains A to H)."""
    corners = np.array([[x, y, z] for x in (0, 100) for y in (0, 100) for z in (0, 100)],
                       np.float32)
    rng = np.random.default_rng(5)
    position = np.concatenate([rng.normal(scale=3.0, size=(200, 3)) + c for c in corners])
    chain = np.repeat(np.arange(8, dtype=np.uint32), 200)
    atoms = Atoms(position.astype(np.float32), np.full(1600, VDW_RADIUS["C"], np.float32),
                  np.zeros(1600, np.uint8), chain, np.arange(1600, dtype=np.int32), ("C",),
                  tuple("ABCDEFGH"))
    path = tmp_path_factory.mktemp("chain_pages") / "cube.lod"
    build_lod_from_atoms(atoms, path, {"name": path.name}, max_atoms_per_page=256)
    return path


def test_hiding_a_chain_recolours_only_the_pages_that_hold_it(chain_per_page):
    from blender_scene import perspective

    scene = Scene()
    holder = scene.add(chain_per_page, lod_mode="MANUAL", render_level=1.0)
    view, projection = camera_at(600, x=50, y=50), perspective(np.radians(40), 1.0, 1, 5000)
    first = scene.render(view, projection, (120, 120))
    assert first["stats"]["pages_visible"] == first["stats"]["pages_resident"] == 8
    holder.molod.chain_groups["B"].show = False  # the clump at (0, 0, 100), in front
    hidden = scene.render(view, projection, (120, 120))
    assert hidden["stats"]["pages_uploaded"] == 0 and hidden["stats"]["pages_recoloured"] == 1
    # its pixels are empty, but for what the clump behind it shows there
    covered = lambda frame: int((frame["colour"][..., 3] > 0).sum())
    assert covered(hidden) < covered(first)
    holder.molod.colour_scheme = "CHAIN"  # a new scheme: every page's colours
    assert scene.render(view, projection, (120, 120))["stats"]["pages_recoloured"] == 8

"""A copy turning whole at level 0 (its pages' coarsest spheres as one record,
``core/wholes.py``) must not pop: the frame is the one its pages at the coarsest level give
(``make bench-popping`` measures the other switches)."""

import numpy as np
import pytest

from preprocess.build import build_lod

from molod_addon.core.dataset import Dataset
from molod_addon.core.lod import LodSettings
from molod_addon.core.selection import select_copies

from blender_scene import Scene, look_at, perspective
from conftest import data_file

SIZE = (160, 90)


@pytest.fixture(scope="module")
def lod_1m4x(tmp_path_factory):
    """1M4X assembly 1, instanced (1,680 copies of one 9,693-atom page; a 2 s build): its
    copies far enough for every page's coarsest level turn whole at level 0 first (1f2n's
    go straight to level 1's spheres)."""
    path = tmp_path_factory.mktemp("lod") / "1M4X-assembly1.lod"
    build_lod(data_file("1M4X.cif"), path, assembly="1", jobs=2)
    return path


def _first_whole_view(dataset, projection, level=0, step=1.07):
    """The view, moving back from the data set `step` times a frame, at which Auto first
    draws the copy whole (at `level` or coarser); and the level it is drawn at, and the
    view a frame before."""
    low, high = (np.array(dataset.metadata["bounds"][key]) for key in ("min", "max"))
    centre, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    direction = np.array([0.45, -0.75, 0.48]) / np.linalg.norm([0.45, -0.75, 0.48])
    before = None
    for distance in 3 * radius * step ** np.arange(int(np.log(1e3) / np.log(step))):
        view = look_at(centre + distance * direction, centre)
        whole = select_copies(dataset, LodSettings(mode="AUTO"), view[None], projection,
                              SIZE[1], wholes=True).whole[0]
        if whole >= level:
            return view, int(whole), before
        before = view
    raise AssertionError("no view draws the copy whole")


def test_a_copy_turning_whole_draws_the_frame_its_coarsest_pages_draw(lod_1m4x):
    dataset = Dataset(lod_1m4x)
    projection = perspective(np.radians(25), SIZE[0] / SIZE[1], 10.0, 1e7)
    view, whole, _ = _first_whole_view(dataset, projection)
    assert whole == 0  # a copy far enough for its pages' coarsest level turns whole first
    frames = {}
    for mode, settings in (("auto", dict(lod_mode="AUTO")),
                           ("pages", dict(lod_mode="MANUAL",
                                          render_level=float(dataset.n_levels - 1)))):
        scene = Scene(plain=False)  # a user's defaults: AO, edges, chain colours
        scene.add(lod_1m4x, **settings)
        frames[mode] = scene.render(view, projection, SIZE)["colour"]
    assert (frames["auto"][..., 3] > 0).sum() > 20  # the copy is on screen
    np.testing.assert_array_equal(frames["auto"], frames["pages"])


def test_a_copy_grows_into_its_few_spheres_before_it_turns_to_them(lod_1m4x):
    # level 0's spheres blend into level 1's (their parents) as level 1 nears its threshold:
    # a frame before the switch the picture is nearly level 1's (without the blend, the
    # copy's outline grew by half at once: docs/benchmarks.md, "Popping when copies turn
    # whole")
    dataset = Dataset(lod_1m4x)
    projection = perspective(np.radians(25), SIZE[0] / SIZE[1], 10.0, 1e7)
    view, whole, before = _first_whole_view(dataset, projection, level=1, step=1.01)
    assert whole == 1
    selection = select_copies(dataset, LodSettings(mode="AUTO"), before[None], projection,
                              SIZE[1], wholes=True)
    assert selection.whole[0] == 0 and selection.whole_blend[0] > 0.9
    covered = []
    for camera in (before, view):
        scene = Scene(plain=False)
        scene.add(lod_1m4x, lod_mode="AUTO")
        covered.append((scene.render(camera, projection, SIZE)["colour"][..., 3] > 0).sum())
    assert covered[1] > 10
    assert abs(covered[0] - covered[1]) <= 0.1 * covered[1]

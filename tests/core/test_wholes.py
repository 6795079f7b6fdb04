"""Copies drawn as wholes (core/wholes.py): the levels above the page of 1f2n assembly 1 (60
copies of one stored page) and which copies of a lattice Auto draws whole, without a GPU."""

import numpy as np

from molod_addon.core._preprocess import unpack_points
from molod_addon.core.dataset import Dataset
from molod_addon.core.frame import DrawItem, Residency, plan_copies
from molod_addon.core.lod import LodSettings
from molod_addon.core.placement import lattice_indices
from molod_addon.core.selection import select_copies
from molod_addon.core.wholes import copy_centre, whole_levels

from blender_scene import look_at, perspective


def test_each_level_above_the_page_encloses_the_pages_coarsest_spheres(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    levels = whole_levels(dataset)
    assert [len(level.spheres) for level in levels][::2] == [dataset.n_pages, 1]
    assert 1 < len(levels[1].spheres) < dataset.n_pages
    coarsest, radius, _, _ = unpack_points(levels[0].spheres)
    assert levels[0].error == 0.0
    for level in levels[1:]:
        centre, reach, _, _ = unpack_points(level.spheres)
        mine = centre[level.groups]
        # every page's coarsest sphere lies within its group's sphere (the radius code's
        # rounding, under 1 %, aside)
        assert (np.linalg.norm(coarsest - mine, axis=1) + radius
                <= reach[level.groups] * 1.01 + 1e-3).all()
        assert level.error >= 2 * reach.max() * 0.99
    # the spheres of level 0 are the pages' coarsest, where the copies put them
    top = dataset.n_levels - 1
    page = 17
    position, _, _, _ = unpack_points(dataset.points(page, top))
    placed = dataset.placed(page, position)
    np.testing.assert_allclose(coarsest[page] + copy_centre(dataset), placed[0], atol=1e-2)


def _lattice(dataset, n, spacing):
    """Model-views of an n × n × n lattice of copies `spacing` Å apart, seen from 1.5 lattice
    widths away along z: the view matrix times each copy's model matrix."""
    models = np.tile(np.eye(4), (n ** 3, 1, 1))
    models[:, :3, 3] = lattice_indices(n) * spacing
    middle = (n - 1) * spacing / 2 + copy_centre(dataset)
    view = look_at(middle + [0.0, 0.0, 1.5 * n * spacing], middle, up=(0.0, 1.0, 0.0))
    return view, models


def test_copies_a_few_pixels_across_are_drawn_whole_and_near_ones_page_by_page(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    low, high = dataset.atom_bounds()
    spacing = float((high - low).max())
    view, models = _lattice(dataset, 8, spacing)
    lod = LodSettings(mode="AUTO", error_pixels=1.0)
    projection = perspective(np.radians(40), 1.0, 1.0, 1e5)
    for height in (32, 4000):
        selection = select_copies(dataset, lod, view @ models, projection, height,
                                  wholes=True)
        # 32 px for a lattice 8 copies wide: each copy a few pixels, a few spheres (the
        # farthest, one); at 4000 px the near copies are hundreds of pixels across and drawn
        # page by page
        if height == 32:
            assert (selection.whole >= 1).all() and len(selection) == 0
            assert (selection.whole == len(whole_levels(dataset)) - 1).any()
        else:
            assert (selection.whole == -1).any()
            assert set(np.unique(selection.copy)) == set(np.flatnonzero(selection.whole < 0))
    # without wholes every copy is drawn page by page
    selection = select_copies(dataset, lod, view @ models, projection, 32)
    assert (selection.whole == -1).all() and len(np.unique(selection.copy)) > 256


def test_a_plan_counts_every_page_of_a_copy_drawn_whole_as_visible(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    low, high = dataset.atom_bounds()
    view, models = _lattice(dataset, 8, float((high - low).max()))
    items = [DrawItem(dataset, model, lod=LodSettings(mode="AUTO")) for model in models]
    plan = plan_copies(items, Residency(items[0]), view, perspective(np.radians(40), 1.0, 1.0,
                                                                     1e5), 32)
    assert (plan.selection.whole >= 0).all()
    assert plan.pages_visible().tolist() == [dataset.n_pages] * 512
    assert not len(plan.cache.uploads)  # the wholes are not slots

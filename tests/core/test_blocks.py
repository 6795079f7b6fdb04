"""Blocks of pages (core/blocks.py): how 1f2n assembly 1's 60 copies of one stored page
gather into blocks, and what planning a lattice of copies block by block changes against
page by page: the same pages, never a coarser level, far fewer entries. Without a GPU."""

import numpy as np
import pytest

from molod_addon.core.blocks import BLOCK_PAGES, page_blocks
from molod_addon.core.colouring import ChainStyle
from molod_addon.core.dataset import Dataset
from molod_addon.core.frame import DrawItem, Residency, _placed_origins, plan_copies
from molod_addon.core.lod import LodSettings
from molod_addon.core.placement import lattice_indices
from molod_addon.core.selection import select_copies
from molod_addon.core.wholes import copy_centre

from blender_scene import look_at, perspective


def _blocks(dataset):
    return page_blocks(dataset, _placed_origins(dataset))


def test_blocks_hold_every_page_once_each_of_one_slot_key(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    blocks = _blocks(dataset)
    pages = blocks.pages[blocks.pages >= 0]
    assert sorted(pages.tolist()) == list(range(dataset.n_pages))
    assert (blocks.count <= BLOCK_PAGES).all() and blocks.count.sum() == dataset.n_pages
    # 60 pages of one stored page: 4 blocks (as few as hold them), whatever the colours
    assert len(blocks) == -(-dataset.n_pages // BLOCK_PAGES) == 4
    keys = Residency.keys(dataset, np.maximum(blocks.pages, 0), np.zeros_like(blocks.pages))
    used = blocks.pages >= 0
    assert all(len(set(row[mask].tolist())) == 1 for row, mask in zip(keys, used))
    # each block's box holds its pages' boxes, and its offsets place its pages' origins
    for block in range(len(blocks)):
        mine = blocks.pages[block, used[block]]
        assert (blocks.low[block] <= dataset.box_min[mine] + 1e-3).all()
        assert (blocks.high[block] >= dataset.box_max[mine] - 1e-3).all()
        np.testing.assert_allclose(blocks.reference[block] + blocks.offset[block, used[block]],
                                   _placed_origins(dataset)[mine], atol=1e-6)


def test_blocks_are_compact_patches_of_the_capsid(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    blocks = _blocks(dataset)
    capsid = np.linalg.norm(dataset.box_max.max(axis=0) - dataset.box_min.min(axis=0))
    size = np.linalg.norm(blocks.atoms_high - blocks.atoms_low, axis=1)
    # a quarter of the capsid's surface each: well under its whole size
    assert size.max() < 0.8 * capsid


def _lattice(dataset, n, distance):
    """Model-views of n × n × n copies side by side, seen from `distance` lattice widths."""
    low, high = dataset.atom_bounds()
    spacing = float((high - low).max())
    models = np.tile(np.eye(4), (n ** 3, 1, 1))
    models[:, :3, 3] = lattice_indices(n) * spacing
    middle = (n - 1) * spacing / 2 + copy_centre(dataset)
    view = look_at(middle + [0.3, 0.2, 1.0] / np.linalg.norm([0.3, 0.2, 1.0]) * distance
                   * n * spacing, middle, up=(0.0, 1.0, 0.0))
    return view @ models


def _pages_and_levels(selection, blocks):
    """(copy, page) → level of every page a selection draws, its block entries expanded."""
    single = selection.block < 0
    drawn = {(int(c), int(p)): float(f + b) for c, p, f, b in zip(
        selection.copy[single], selection.pages[single], selection.fine[single],
        selection.blend[single])}
    for entry in np.flatnonzero(~single):
        level = float(selection.fine[entry] + selection.blend[entry])
        for page in blocks.pages[selection.block[entry]]:
            if page >= 0:
                drawn[int(selection.copy[entry]), int(page)] = level
    return drawn


@pytest.mark.parametrize("mode", ["AUTO", "MANUAL"])
def test_planning_by_blocks_draws_the_same_pages_never_coarser(lod_1f2n, mode):
    dataset = Dataset(lod_1f2n)
    blocks = _blocks(dataset)
    model_views = _lattice(dataset, 4, 2.0)
    projection = perspective(np.radians(30), 16 / 9, 1.0, 1e6)
    lod = LodSettings(mode=mode, render_level=2.0, basic_level=0)
    pages = select_copies(dataset, lod, model_views, projection, 540, wholes=False)
    blocked = select_copies(dataset, lod, model_views, projection, 540, wholes=False,
                            blocks=blocks)
    # far fewer entries, most of them blocks
    assert (pages.block < 0).all()
    assert len(blocked) * 5 < len(pages)
    assert (blocked.block >= 0).mean() > 0.8
    by_page, by_block = _pages_and_levels(pages, blocks), _pages_and_levels(blocked, blocks)
    # every page drawn either way is drawn the other way (a block the frustum cuts draws
    # its pages off the screen too: the vertex stage culls them)
    assert set(by_page) <= set(by_block)
    level_page = np.array([by_page[key] for key in by_page])
    level_block = np.array([by_block[key] for key in by_page])
    assert (level_block <= level_page + 1e-9).all()  # never coarser
    if mode == "MANUAL":
        assert (level_block == level_page).all()
    else:  # at most a little finer: a block's farthest point is within 40 % of its nearest
        assert (level_page - level_block).max() < 1.0
        assert np.median(level_page - level_block) < 0.2
    # a block entry stands for its pages' points
    entries = np.flatnonzero(blocked.block >= 0)
    points = dataset.counts[blocked.pages, blocked.fine] * blocked.pages_of(blocks)
    expanded = sum(int(dataset.counts[page, blocked.fine[entry]])
                   for entry in entries for page in blocks.pages[blocked.block[entry]]
                   if page >= 0)
    assert points[entries].sum() == expanded


def test_a_close_view_plans_page_by_page(lod_1f2n):
    # from close to the lattice the blocks near the camera span much of their depth (1f2n's
    # blocks are quarters of a capsid)
    dataset = Dataset(lod_1f2n)
    model_views = _lattice(dataset, 4, 0.6)
    projection = perspective(np.radians(60), 1.0, 1.0, 1e6)
    selection = select_copies(dataset, LodSettings(mode="AUTO"), model_views, projection, 512,
                              blocks=_blocks(dataset))
    single = selection.block < 0
    assert single.any() and (~single).any()
    # the pages planned one by one are those near the camera
    assert np.median(selection.near[single]) < np.median(selection.near[~single])


@pytest.mark.parametrize("setting", ["distance", "hidden", "overlay"])
def test_blocks_are_left_out_where_pages_are_their_own(lod_1f2n, setting):
    dataset = Dataset(lod_1f2n)
    lod = LodSettings(mode="DISTANCE" if setting == "distance" else "AUTO")
    hidden = dataset.chain_groups[0][:1] if setting == "hidden" else ()
    overlay = "LEVEL" if setting == "overlay" else "NONE"
    items = [DrawItem(dataset, model_view, lod=lod, overlay=overlay,
                      chain_style=ChainStyle.of(hidden))
             for model_view in _lattice(dataset, 2, 2.0)]
    plan = plan_copies(items, Residency(items[0]), np.eye(4),
                       perspective(np.radians(30), 1.0, 1.0, 1e6), 256)
    assert len(plan.selection) and (plan.selection.block < 0).all()
    assert plan.blocks is None
    # the same copies otherwise are planned by blocks
    items = [DrawItem(dataset, item.model_matrix) for item in items]
    plan = plan_copies(items, Residency(items[0]), np.eye(4),
                       perspective(np.radians(30), 1.0, 1.0, 1e6), 256)
    assert (plan.selection.block >= 0).any()

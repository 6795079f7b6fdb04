"""Frustum culling through the hierarchy of page boxes: the same pages as testing every box,
at a cost that follows what the view sees."""

import numpy as np
import pytest

from blender_scene import look_at, orthographic, perspective
from molod_addon.core.frustum import FAN_OUT, BoxHierarchy, boxes_visible


def _boxes(n, seed=3):
    """`n` boxes of 2–40 Å scattered over a 1,000 Å cube, as a scene's pages are."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(0.0, 1000.0, (n, 3))
    half = rng.uniform(1.0, 20.0, (n, 3))
    return centre - half, centre + half


VIEWS = {
    "whole, from outside": (look_at(np.array([500.0, -1500.0, 500.0]), np.full(3, 500.0)),
                            perspective(np.radians(40), 1.5, 1.0, 5000.0)),
    "inside, looking along x": (look_at(np.full(3, 500.0), np.array([520.0, 500.0, 500.0])),
                                perspective(np.radians(30), 1.5, 1.0, 5000.0)),
    "a corner, from outside": (look_at(np.full(3, -50.0), np.full(3, -60.0)),
                               perspective(np.radians(20), 1.0, 1.0, 5000.0)),
    "orthographic slab": (look_at(np.array([500.0, 500.0, 1200.0]), np.full(3, 500.0),
                                  up=(0.0, 1.0, 0.0)), orthographic(80.0, 1.0, 1.0, 3000.0)),
}


@pytest.mark.parametrize("name", sorted(VIEWS))
@pytest.mark.parametrize("n", [0, 1, 63, 64, 65, 4096, 50_000])
def test_the_hierarchy_keeps_exactly_the_boxes_a_test_of_each_keeps(name, n):
    low, high = _boxes(n)
    view, projection = VIEWS[name]
    clip = projection @ view
    hierarchy = BoxHierarchy(low, high)
    assert np.array_equal(hierarchy.visible(clip), np.flatnonzero(boxes_visible(low, high, clip)))
    assert hierarchy.visible(clip).dtype == np.int64


def test_culling_cost_follows_what_is_in_view():
    low, high = _boxes(200_000)
    hierarchy = BoxHierarchy(low, high)
    tests = {}
    for name, (view, projection) in VIEWS.items():
        seen = len(hierarchy.visible(projection @ view))
        tests[name] = (seen, hierarchy.tested)
    seen, tested = tests["a corner, from outside"]  # one box or two in view
    assert seen <= 5 and tested <= 3 * FAN_OUT ** 2 // 8  # not 200,000
    seen, tested = tests["inside, looking along x"]  # a narrow cone through the middle
    assert seen < 0.05 * len(low) and tested < 4 * seen + 3 * FAN_OUT ** 2
    seen, tested = tests["whole, from outside"]  # everything: about one test per box
    assert seen > 0.9 * len(low) and tested < 1.1 * len(low)

"""Occlusion culling's pure logic: block boxes, their screen rectangles, the depth pyramid's
test and the drawing order, without a GPU."""

import numpy as np
import pytest

from blender_scene import orthographic, perspective
from molod_addon.core.occlusion import (BLOCK_POINTS, MAX_BANDS, DepthPyramid,
                                        beyond_far_plane, block_boxes, box_windows,
                                        depth_layers, outside_screen)


def test_blocks_bound_their_points_and_every_blend_towards_the_parents():
    rng = np.random.default_rng(1)
    n = 2 * BLOCK_POINTS + 5  # the last block is partial
    position = rng.uniform(-20, 20, (n, 3))
    radius = rng.uniform(1, 2, n)
    parent_position = position + rng.normal(scale=4, size=(n, 3))
    parent_radius = rng.uniform(2, 5, n)
    tight, hull = block_boxes(position, radius, parent_position, parent_radius)
    assert tight.shape == hull.shape == (3, 2, 3)
    for k, start in enumerate(range(0, n, BLOCK_POINTS)):
        rows = slice(start, start + BLOCK_POINTS)
        np.testing.assert_allclose(tight[k, 0], (position[rows] - radius[rows, None]).min(0),
                                   rtol=1e-6)
        np.testing.assert_allclose(tight[k, 1], (position[rows] + radius[rows, None]).max(0),
                                   rtol=1e-6)
    # a sphere a fraction f of the way to its parent (an heir grows, other children shrink)
    block = np.arange(n) // BLOCK_POINTS
    for f in np.linspace(0, 1, 11):
        centre = position + f * (parent_position - position)
        for r in (radius + f * (parent_radius - radius), radius * (1 - f)):
            assert np.all(centre - r[:, None] >= hull[block, 0] - 1e-4)
            assert np.all(centre + r[:, None] <= hull[block, 1] + 1e-4)


def _project(points, model_view, projection, width, height):
    view = points @ model_view[:3, :3].T + model_view[:3, 3]
    clip = view @ projection[:, :3].T + projection[:, 3]
    ndc = clip[:, :3] / clip[:, 3:]
    return (ndc[:, 0] + 1) / 2 * width, (ndc[:, 1] + 1) / 2 * height, ndc[:, 2] * 0.5 + 0.5


@pytest.mark.parametrize("kind", ["perspective", "shifted perspective", "orthographic"])
def test_box_rectangles_contain_every_point_and_the_near_depth_is_the_nearest(kind):
    rng = np.random.default_rng(2)
    if kind == "orthographic":
        projection = orthographic(60, 1.5, 1, 500)
    else:
        projection = perspective(np.radians(50), 1.5, 1, 500)
        if kind == "shifted perspective":
            projection[0, 2] = 0.3  # a camera shift: off-centre frustum
    angle = 0.7
    model_view = np.eye(4)  # a rotated object 200 units in front of the camera
    model_view[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0],
                          [-np.sin(angle), 0, np.cos(angle)]]
    model_view[:3, 3] = [0, 0, -200]
    low = rng.uniform(-60, 60, (50, 3))
    boxes = np.stack([low, low + rng.uniform(1, 15, (50, 3))], axis=1)
    rectangle, near_depth, near, far, testable = box_windows(boxes, model_view, projection,
                                                             300, 200)
    assert testable.all()
    for k in range(len(boxes)):
        inside = boxes[k, 0] + rng.uniform(0, 1, (200, 3)) * (boxes[k, 1] - boxes[k, 0])
        x, y, depth = _project(inside, model_view, projection, 300, 200)
        assert rectangle[k, 0] <= x.min() and x.max() <= rectangle[k, 2]
        assert rectangle[k, 1] <= y.min() and y.max() <= rectangle[k, 3]
        assert near_depth[k] <= depth.min()
    assert np.all(near < far)


def test_a_box_reaching_the_near_plane_is_never_tested():
    projection = perspective(np.radians(50), 1.0, 1, 500)
    model_view = np.eye(4)
    boxes = np.array([[[-1, -1, -3], [1, 1, 3]],            # around the camera
                      [[-1, -1, -20], [1, 1, -10]]], float)  # in front of it
    _, _, _, _, testable = box_windows(boxes, model_view, projection, 100, 100)
    assert testable.tolist() == [False, True]


def test_boxes_off_the_screen_are_outside():
    rectangle = np.array([[-30, 10, -1, 20], [-30, 10, 0.5, 20], [10, 10, 20, 20],
                          [101, 0, 120, 5], [10, 100, 20, 130]], float)
    testable = np.array([True, True, True, True, False])
    np.testing.assert_array_equal(outside_screen(rectangle, testable, 100, 100),
                                  [True, False, False, True, False])


def test_a_box_is_hidden_only_behind_depth_drawn_over_all_its_rectangle():
    depth = np.ones((16, 16), np.float32)  # texels of 4 px: 64 x 64 pixels
    depth[:, :8] = 0.5  # the left half is covered at depth 0.5, the right half is empty
    pyramid = DepthPyramid(depth, texel=4)
    rectangle = np.array([[2, 2, 20, 30],     # in the left half
                          [2, 2, 40, 30],     # reaching into the empty half
                          [2, 2, 20, 30],     # in the left half, in front of the wall
                          [0, 0, 31.9, 63],   # the whole left half
                          [2, 2, 20, 30]])    # near the camera: untested
    near_depth = np.array([0.7, 0.7, 0.3, 0.5001, 0.9])
    testable = np.array([True, True, True, True, False])
    np.testing.assert_array_equal(pyramid.hidden(rectangle, near_depth, testable),
                                  [True, False, False, True, False])
    # a single far texel under a large rectangle keeps the box
    depth[10, 3] = 1.0
    hidden = DepthPyramid(depth, texel=4).hidden(rectangle[:1] * [1, 1, 1, 2], near_depth[:1],
                                                 testable[:1])
    assert hidden.tolist() == [False]


def test_blocks_are_drawn_front_layer_first_in_each_tile():
    # in the first tile, blocks 0.5 and 30 units behind its front block and one far behind;
    # in the third, a far block that is the front layer there
    near = np.array([10.0, 10.5, 40.0, 500.0, 10.0 + 1000])
    rectangle = np.array([[0, 0, 3, 3], [1, 1, 2, 2], [0, 0, 3, 3], [8, 0, 11, 3],
                          [0, 0, 3, 3]], float)
    band = depth_layers(near, rectangle, band_width=5.0, width=16, height=4, tile=4)
    assert band.tolist() == [0, 0, 6, 0, MAX_BANDS - 1]


@pytest.mark.parametrize("projection", [perspective(np.radians(40), 1.0, 10.0, 100.0),
                                        orthographic(20.0, 1.0, 10.0, 100.0)])
def test_blocks_beyond_the_far_plane_are_culled_and_those_reaching_into_it_kept(projection):
    # boxes 2 Å deep on the view axis, their near sides at 95, 99.9, 100.1 and 150 Å
    near_side = np.array([95.0, 99.9, 100.1, 150.0])
    boxes = np.stack([np.stack([[-1, -1, -n - 2] for n in near_side]),
                      np.stack([[1, 1, -n] for n in near_side])], axis=1)
    _, _, near, _, testable = box_windows(boxes, np.eye(4), projection, 100, 100)
    assert np.allclose(near, near_side)
    assert beyond_far_plane(near, testable, projection).tolist() == [False, False, True, True]
    # an infinitely far plane (Blender's viewport can have none) culls nothing
    infinite = projection.copy()
    if projection[3, 3] == 0:
        infinite[2, 2], infinite[2, 3] = -1.0, -20.0
        assert not beyond_far_plane(near, testable, infinite).any()

"""Occlusion culling's pure logic: box rectangles, the depth pyramid's test (the model of the
shaders') and the drawing order in bands, without a GPU."""

import numpy as np
import pytest

from blender_scene import orthographic, perspective
from molod_addon.core.occlusion import (MAX_BANDS, PAGE_SPAN, POINT_SPAN, TILE, DepthPyramid,
                                        box_windows, depth_layers, tile_size)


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


def test_a_box_is_hidden_only_behind_depth_drawn_over_all_its_rectangle():
    depth = np.ones((64, 64), np.float32)  # pixels
    depth[:, :28] = 0.5  # the left 28 columns are covered at depth 0.5, the rest is empty
    pyramid = DepthPyramid(depth)
    assert [level.shape for level in pyramid.levels] == [(64, 64), (8, 8), (1, 1)]
    rectangle = np.array([[2, 2, 6, 6],       # over the wall: the finest level
                          [17, 2, 26, 30],    # over the wall, but wider than PAGE_SPAN
                                              # pixels: the next level, whose texels reach
                                              # the empty part
                          [20, 2, 40, 30],    # reaching into the empty part
                          [2, 2, 6, 6],       # over the wall, in front of it
                          [1, 1, 7.9, 7.9],   # just behind it
                          [2, 2, 6, 6]])      # near the camera: untested
    near_depth = np.array([0.7, 0.7, 0.7, 0.3, 0.5001, 0.9])
    testable = np.array([True, True, True, True, True, False])
    np.testing.assert_array_equal(pyramid.hidden(rectangle, near_depth, testable),
                                  [True, False, False, False, True, False])
    # a single far pixel under a rectangle keeps the box
    depth[4, 5] = 1.0
    assert DepthPyramid(depth).hidden(rectangle[:1], near_depth[:1], testable[:1]).tolist() \
        == [False]


def test_the_test_takes_the_finest_level_where_a_rectangle_spans_fewer_texels_than_it_may():
    pyramid = DepthPyramid(np.full((1024, 1024), 0.5, np.float32))
    near, testable = np.array([0.9]), np.array([True])
    # texels of 1, 8 and 64 pixels: a point spans fewer than 2, a page fewer than 8
    for size, point, page in ((1.5, True, True), (60.0, True, True), (130.0, False, True),
                              (500.0, False, True), (600.0, False, False)):
        rectangle = np.array([[0.0, 0.0, size, size]])
        assert pyramid.hidden(rectangle, near, testable, POINT_SPAN).tolist() == [point]
        assert pyramid.hidden(rectangle, near, testable, PAGE_SPAN).tolist() == [page]


def test_pages_are_drawn_front_layer_first_in_each_tile():
    # four pages centred in the first tile, 10 to 40 units deep, and one alone in the third
    near = np.array([10.0, 11.0, 25.0, 40.0, 500.0])
    centre = np.array([[1, 1], [2, 2], [1, 3], [3, 1], [9, 1]], float)
    band = depth_layers(near, centre, width=16, height=4, tile=4)
    # the first tile's depths in MAX_BANDS bands from its nearest to its farthest page
    assert band.tolist() == [0, (MAX_BANDS * 1) // 30, (MAX_BANDS * 15) // 30,
                             MAX_BANDS - 1, 0]


def test_tiles_are_about_two_pages_across():
    projection = perspective(np.radians(60), 1.0, 1, 1000)
    pixels_per_unit = projection[1, 1] * 200 / 2
    # pages 10 units deep, 100 away: about 10 / 100 of the focal length's pixels each
    size = tile_size(np.full(50, 10.0), np.full(50, 100.0), projection, 200)
    assert size == int(2 * 10.0 / 100.0 * pixels_per_unit)
    assert tile_size(np.full(5, 1e-3), np.full(5, 100.0), projection, 200) == TILE

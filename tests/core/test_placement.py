"""Where a new data set goes: at the cursor, or beside what is already there."""

import numpy as np
import pytest

from molod_addon.core.placement import GAP, lattice_offsets, place_beside, world_box


def test_a_free_place_is_kept():
    occupied = [[[10, 10, 10], [12, 12, 12]]]
    assert np.array_equal(place_beside([1, 1, 1], [0, 0, 0], occupied), [0, 0, 0])
    assert np.array_equal(place_beside([1, 1, 1], [5, 0, 0], np.empty((0, 2, 3))), [5, 0, 0])


def test_an_occupied_place_moves_along_x_past_everything_there():
    occupied = [[[-2, -2, -2], [2, 2, 2]], [[3, -1, -1], [7, 1, 1]]]
    centre = place_beside([2, 2, 2], [0, 0, 0], occupied)
    assert np.allclose(centre, [7 + (1 + 2 * GAP) * 2, 0, 0])
    low, high = centre - 2, centre + 2
    for box in np.array(occupied, float):
        assert not ((box[0] < high) & (box[1] > low)).all()  # no overlap left


def test_boxes_that_only_touch_do_not_count_as_occupied():
    assert np.array_equal(place_beside([1, 1, 1], [0, 0, 0], [[[1, -1, -1], [3, 1, 1]]]),
                          [0, 0, 0])


def test_world_box_follows_rotation_scale_and_translation():
    quarter_turn = np.array([[0, -1, 0, 5], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], float)
    quarter_turn[:3, :3] *= 0.01  # Å to Blender units
    box = world_box(np.array([[0, 0, 0], [100, 0, 0]]), np.array([[10, 20, 30], [110, 20, 30]]),
                    quarter_turn)
    assert np.allclose(box, [[5 - 0.2, 0, 0], [5, 1.1, 0.3]])


def test_a_lattice_spaces_its_copies_by_the_data_sets_size():
    offsets = lattice_offsets(3, [-1.0, 0.0, 2.0], [3.0, 2.0, 3.0])
    assert offsets.shape == (27, 3) and np.array_equal(offsets[0], [0, 0, 0])
    assert np.array_equal(offsets[1], [4, 0, 0])  # x fastest: the next copy touches the first
    assert np.array_equal(offsets[-1], [8, 4, 2])
    assert len({tuple(o) for o in offsets}) == 27
    for n in (0, 17):
        with pytest.raises(ValueError, match=f"1..16 copies along each axis \\(got {n}\\)"):
            lattice_offsets(n, [0, 0, 0], [1, 1, 1])

"""What a coarse point's colour is weighted by: how much of each atom is seen from outside."""

import numpy as np

from preprocess.visibility import visible_fraction


def test_a_lone_atom_is_seen_whole_and_a_buried_one_not_at_all():
    # a small atom inside a large one, and a lone atom far off the axes of the first two
    position = np.array([[0, 0, 0], [0, 0, 0.5], [40, 31, 17]], np.float64)
    seen = visible_fraction(position, np.array([1.7, 1.0, 1.7]))
    assert seen[1] == 0
    assert seen[0] == seen[2] == 1


def test_the_core_of_a_ball_of_atoms_is_hidden_and_its_surface_seen():
    grid = np.stack(np.meshgrid(*[np.arange(-5, 6) * 1.5] * 3, indexing="ij"), -1).reshape(-1, 3)
    ball = grid[np.linalg.norm(grid, axis=1) < 7.6]
    seen = visible_fraction(ball, np.full(len(ball), 1.7))
    depth = np.linalg.norm(ball, axis=1)
    assert seen[depth < 4].max() == 0
    assert seen[depth > 6.5].mean() > 0.1
    # the result does not depend on how many atoms are laid out at once
    assert np.array_equal(visible_fraction(ball[::-1], np.full(len(ball), 1.7)), seen[::-1])

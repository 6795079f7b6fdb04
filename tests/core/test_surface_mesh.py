"""The mesh Realize makes of the Gaussian surface: the sampled field is the model's, a lone
sphere's mesh is that sphere (closed, facing out, of genus 0), two spheres' mesh reaches the
analytic crossings, colours blend by density, and the grid stays within its node budget."""

import numpy as np
import pytest

from molod_addon.core.surface import density, influence_radius, two_sphere_axis_crossings
from molod_addon.core.surface_mesh import (MAX_GRID_NODES, field_grid, grid_spacing,
                                           surface_nets, vertex_colours)


def _edge_uses(quads):
    edges = np.concatenate([quads[:, [i, (i + 1) % 4]] for i in range(4)])
    _, uses = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    return uses


def test_the_field_at_the_nodes_is_the_density_over_its_iso_value_within_the_cut_off():
    rng = np.random.default_rng(3)
    centres, radii, sharpness = rng.uniform(-3, 3, (20, 3)), rng.uniform(1.2, 1.9, 20), 1.5
    grid = field_grid(centres, radii, sharpness, 0.3)
    index = rng.integers(0, grid.field.shape, (500, 3))
    nodes = grid.origin + index * grid.spacing
    expected = density(nodes, centres, radii, sharpness) / np.exp(-sharpness)
    got = grid.field[tuple(index.T)]
    # each point's tail beyond its sphere of influence is under 1/32 of the iso-value
    assert np.all(got <= expected + 1e-4) and np.all(expected - got <= 20 / 32)
    inside = np.linalg.norm(nodes[:, None] - centres[None], axis=-1) < \
        0.5 * influence_radius(radii, sharpness)
    assert np.allclose(got[inside.all(axis=1)], expected[inside.all(axis=1)], rtol=1e-5)


@pytest.mark.parametrize("sharpness", [0.5, 1.5, 10.0])
def test_one_sphere_becomes_a_closed_outward_mesh_on_its_sphere(sharpness):
    radius, spacing = 2.0, 0.25
    mesh = surface_nets(field_grid(np.zeros((1, 3)), [radius], sharpness, spacing))
    distance = np.linalg.norm(mesh.vertices, axis=1)
    assert np.abs(distance - radius).max() < spacing / 4
    corners = mesh.vertices[mesh.quads]
    normal = np.cross(corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1])
    assert np.all(np.einsum("qj,qj->q", normal, corners.mean(axis=1)) > 0)
    uses = _edge_uses(mesh.quads)
    assert np.all(uses == 2)
    # V − E + F = 2: one closed surface without handles
    assert len(mesh.vertices) - len(uses) + len(mesh.quads) == 2


def test_two_spheres_mesh_reaches_the_analytic_axis_crossings_and_blends_colours():
    distance, radius, sharpness, spacing = 3.0, 1.6, 1.5, 0.1
    centres = np.array([[-distance / 2, 0, 0], [distance / 2, 0, 0]])
    mesh = surface_nets(field_grid(centres, [radius, radius], sharpness, spacing))
    crossings = two_sphere_axis_crossings(distance, radius, sharpness)
    assert abs(mesh.vertices[:, 0].max() - float(crossings.outer)) < spacing / 2
    assert abs(-mesh.vertices[:, 0].min() - float(crossings.outer)) < spacing / 2
    # the spheres join: the mesh is one closed surface
    assert np.all(_edge_uses(mesh.quads) == 2)
    assert len(mesh.vertices) - len(_edge_uses(mesh.quads)) + len(mesh.quads) == 2
    red_blue = np.array([[1.0, 0, 0, 1], [0, 0, 1.0, 1]])
    colour = vertex_colours(mesh.vertices, centres, [radius, radius], sharpness, red_blue)
    # red's share is its share of the density at the vertex: all red beyond its centre, even
    # at the waist
    share = np.exp(-sharpness * ((mesh.vertices[:, None] - centres[None]) ** 2).sum(-1)
                   / radius**2)
    assert np.allclose(colour[:, 0], share[:, 0] / share.sum(axis=1), atol=1e-5)
    assert colour[mesh.vertices[:, 0] < -distance / 2, 0].min() > 0.95
    waist = np.abs(mesh.vertices[:, 0]) < spacing / 4
    assert waist.any() and np.allclose(colour[waist, 0], 0.5, atol=0.05)


def test_the_grid_spacing_grows_to_stay_within_the_node_budget():
    centres = np.array([[0.0, 0, 0], [400.0, 300, 200]])
    assert grid_spacing(centres, [1.5, 1.5], 1.5, 1.0, max_nodes=10**12) == 1.0
    spacing = grid_spacing(centres, [1.5, 1.5], 1.5, 0.2, max_nodes=10**6)
    grid = field_grid(centres, [1.5, 1.5], 1.5, spacing)
    assert 10**6 / 2 < grid.field.size <= 10**6 and spacing > 0.2
    with pytest.raises(ValueError, match=f"more than {MAX_GRID_NODES:,} nodes"):
        field_grid(centres, [1.5, 1.5], 1.5, 0.1)

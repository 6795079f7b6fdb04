"""The Gaussian molecular surface and its reference ray-caster: one sphere is exactly itself
from any camera, two spheres match the analytic axis crossings, weights grow a sphere as the
formula says, colours mix by density, and on a random cluster every hit is the first crossing
of the iso-value."""

import time

import numpy as np
import pytest

from blender_scene import camera_at, look_at, orthographic, perspective
from molod_addon.core.surface import (INFLUENCE_N, camera_rays, density, density_gradient,
                                      influence_radius, trace_surface,
                                      two_sphere_axis_crossings)

SIZE = 64
CAMERAS = {"perspective": perspective(np.radians(45), 1.0, 0.1, 100.0),
           "orthographic": orthographic(3.0, 1.0, 0.1, 100.0)}


def _closest_approach(origin, direction, centre):
    """Distance (Å) from `centre` to each half-line origin + t·direction, t ≥ 0."""
    offset = centre - origin
    along = np.maximum(np.einsum("...j,...j->...", offset, direction), 0)
    return np.linalg.norm(offset - along[..., None] * direction, axis=-1)


def _angle(a, b):
    """Angle (radians) between unit vectors, accurate near zero."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...j,...j", a, b))


def _axis_rays(x, z=10.0):
    """Rays along −z through (x, 0, 0)."""
    origin = np.stack([x, np.zeros_like(x), np.full_like(x, z)], axis=-1)
    return origin, np.broadcast_to([0.0, 0.0, -1.0], origin.shape)


@pytest.mark.parametrize("name", CAMERAS)
def test_camera_rays_run_through_pixel_centres_from_the_near_plane(name):
    projection = CAMERAS[name]
    view = look_at(np.array([7.0, -12.0, 5.0]), np.array([0.5, 1.0, -0.5]))
    width, height = 24, 16
    rays = camera_rays(view, projection, width, height)
    assert rays.origin.shape == rays.direction.shape == (height, width, 3)
    np.testing.assert_allclose(np.linalg.norm(rays.direction, axis=-1), 1, atol=1e-12)
    row, col = np.mgrid[0:height, 0:width]
    for t in (0.0, 3.0, 40.0):
        point = rays.origin + t * rays.direction
        clip = np.c_[point.reshape(-1, 3), np.ones(width * height)] @ (projection @ view).T
        ndc = (clip[:, :3] / clip[:, 3:]).reshape(height, width, 3)
        # gl_FragCoord: row 0 at the bottom, pixel centres at +0.5
        np.testing.assert_allclose((ndc[..., 0] + 1) / 2 * width, col + 0.5, atol=1e-9)
        np.testing.assert_allclose((ndc[..., 1] + 1) / 2 * height, row + 0.5, atol=1e-9)
        if t == 0:
            np.testing.assert_allclose(ndc[..., 2], -1, atol=1e-9)
        view_point = point @ view[:3, :3].T + view[:3, 3]
        np.testing.assert_allclose(rays.depth(t), -view_point[..., 2], atol=1e-9)
    np.testing.assert_allclose(rays.depth(0), 0.1, atol=1e-9)  # the near plane


@pytest.mark.parametrize("sharpness", [0.5, 1, 2, 4, 10])
def test_influence_radius_is_where_a_point_adds_one_nth_of_the_iso_value(sharpness):
    radius, weight = np.array([1.7, 1.2, 2.0]), np.array([1.0, 1.0, 3.0])
    reach = influence_radius(radius, sharpness, weight)
    assert np.all(reach > radius)
    term = weight * np.exp(-sharpness * reach**2 / radius**2)
    np.testing.assert_allclose(term, np.exp(-sharpness) / INFLUENCE_N, rtol=1e-12)
    np.testing.assert_allclose(influence_radius(1.7, sharpness, n=1), 1.7)


@pytest.mark.parametrize("name", CAMERAS)
@pytest.mark.parametrize("sharpness", [0.5, 1, 2, 4, 10])
def test_one_sphere_is_exactly_its_sphere(sharpness, name):
    radius, centre = 1.7, np.zeros(3)
    rays = camera_rays(camera_at(20.0), CAMERAS[name], SIZE, SIZE)
    hits = trace_surface(rays.origin, rays.direction, centre[None], [radius], sharpness)
    assert hits.t.shape == hits.hit.shape == (SIZE, SIZE)
    disc = _closest_approach(rays.origin, rays.direction, centre) < radius
    assert disc.sum() > 100  # the sphere covers enough pixels for the test to mean anything
    assert np.count_nonzero(hits.hit != disc) <= 2
    distance = np.linalg.norm(hits.position[hits.hit] - centre, axis=1)
    np.testing.assert_allclose(distance, radius, atol=1e-4)
    expected = (hits.position[hits.hit] - centre) / radius
    assert np.degrees(_angle(hits.normal[hits.hit], expected)).max() < 0.1
    assert np.all(np.isinf(hits.t[~hits.hit])) and np.all(hits.normal[~hits.hit] == 0)
    assert np.all(np.isnan(hits.position[~hits.hit]))
    # the hit is where the ray says: depth in front of the camera, near side of the sphere
    depth = rays.depth(hits.t)[hits.hit]
    np.testing.assert_allclose(depth, 20.0 - hits.position[hits.hit][:, 2], atol=1e-9)
    assert np.all(hits.position[hits.hit][:, 2] >= 0)


def test_two_sphere_axis_crossings_are_roots_of_the_density():
    distance, radius = np.array([0.0, 2.0, 4.0, 4.0, 6.0]), 1.5
    sharpness = np.array([1.0, 2.0, 0.5, 2.0, 4.0])
    cross = two_sphere_axis_crossings(distance, radius, sharpness)
    for d, s, outer, inner, connected in zip(distance, sharpness, *cross):
        centres = [[-d / 2, 0, 0], [d / 2, 0, 0]]
        on_axis = np.array([[outer, 0, 0]] + ([] if connected else [[inner, 0, 0]]))
        np.testing.assert_allclose(density(on_axis, centres, radius, s), np.exp(-s),
                                   rtol=1e-12)
        assert (density([[0, 0, 0]], centres, radius, s)[0] >= np.exp(-s)) == connected
        assert outer > d / 2 and (connected or 0 < inner < d / 2)
    # one sphere counted twice is a sphere of weight 2
    np.testing.assert_allclose(cross.outer[0], 1.5 * np.sqrt(1 + np.log(2) / 1.0))
    assert list(cross.connected) == [True, True, True, False, False]
    # the split happens at ln 2 = s (d²/4r² − 1)
    split = np.log(2) / (4.0**2 / (4 * 1.5**2) - 1)
    assert list(two_sphere_axis_crossings(4.0, 1.5, [split * 0.99, split * 1.01]).connected) \
        == [True, False]


@pytest.mark.slow
@pytest.mark.parametrize("distance", [2.0, 4.0])
@pytest.mark.parametrize("sharpness", [0.5, 2.0])
def test_two_spheres_reach_their_analytic_extent(distance, sharpness):
    radius = 1.5
    cross = two_sphere_axis_crossings(distance, radius, sharpness)
    x = np.arange(-cross.outer - 0.3, cross.outer + 0.3, 5e-4)
    origin, direction = _axis_rays(x)
    centres = [[-distance / 2, 0, 0], [distance / 2, 0, 0]]
    # with so wide an influence cut-off every ray sees both spheres: the surface is exact
    hits = trace_surface(origin, direction, centres, radius, sharpness, n=1e4)
    # a ray along −z through (x, 0, 0) meets the surface iff ρ(x, 0, 0) reaches the iso-value
    # (ρ is largest on the axis): the hit set is [−outer, outer], less (−inner, inner)
    reach = np.abs(x[hits.hit]).max()
    assert cross.outer - 2e-3 <= reach <= cross.outer
    margin = 2e-3
    inside = np.abs(x) < cross.outer - margin
    edge = np.abs(np.abs(x) - cross.outer) < margin
    if not cross.connected:
        inside &= np.abs(x) > cross.inner + margin
        edge |= np.abs(np.abs(x) - cross.inner) < margin
        assert cross.inner - 2e-3 <= np.abs(x[hits.hit]).min() <= cross.inner + 2e-3
    assert np.array_equal(hits.hit[~edge], inside[~edge])
    middle = trace_surface(*_axis_rays(np.array([0.0])), centres, radius, sharpness, n=1e4)
    assert middle.hit[0] == cross.connected
    assert cross.connected == (distance == 2.0 or sharpness == 0.5)
    # with the default cut-off a ray near the extent may not see the far sphere: the extent
    # lies between that of the near sphere alone and the exact one
    hits = trace_surface(origin, direction, centres, radius, sharpness)
    reach = np.abs(x[hits.hit]).max()
    assert distance / 2 + radius - 2e-3 <= reach <= cross.outer


@pytest.mark.parametrize("weight", [2.0, 5.0, 30.0])
@pytest.mark.parametrize("sharpness", [0.5, 2.0, 8.0])
def test_a_weighted_point_is_a_larger_sphere(weight, sharpness):
    radius = 1.7
    grown = radius * np.sqrt(1 + np.log(weight) / sharpness)
    # analytically: w · exp(−s R²/r²) = e^(−s) at R = r sqrt(1 + ln w / s)
    np.testing.assert_allclose(density([[grown, 0, 0]], [[0, 0, 0]], radius, sharpness,
                                       [weight]), np.exp(-sharpness), rtol=1e-12)
    x = np.linspace(-grown - 0.5, grown + 0.5, 401)
    origin, direction = _axis_rays(x)
    hits = trace_surface(origin, direction, [[0, 0, 0]], [radius], sharpness,
                         weights=[weight])
    np.testing.assert_allclose(np.linalg.norm(hits.position[hits.hit], axis=1), grown,
                               atol=1e-4)
    np.testing.assert_array_equal(hits.hit, np.abs(x) < grown)


def test_colour_is_the_density_weighted_mean():
    radius, sharpness = 1.5, 1.0
    centres = np.array([[-radius, 0, 0], [radius, 0, 0]])  # touching at the origin
    colours = np.array([[1.0, 0, 0], [0, 0, 1.0]])  # red, blue
    # both spheres' influence spheres reach every one of these rays (the ray at x = 2.1 would
    # see blue only)
    x = np.array([0.0, -0.7, 0.4, 1.2])
    hits = trace_surface(*_axis_rays(x), centres, radius, sharpness, colours=colours)
    assert hits.hit.all() and hits.colour.shape == (4, 3)
    np.testing.assert_allclose(hits.colour[0], [0.5, 0, 0.5], atol=1e-6)
    # elsewhere the mix follows the two densities at the hit
    term = np.exp(-sharpness * ((hits.position[:, None] - centres)**2).sum(-1) / radius**2)
    blue = term[:, 1] / term.sum(1)
    np.testing.assert_allclose(hits.colour, np.c_[1 - blue, 0 * blue, blue], atol=1e-12)
    assert 0.6 < hits.colour[1, 0] < 0.99 and 0.6 < hits.colour[2, 2] < 0.99
    assert 0.9 < hits.colour[3, 2] < 0.999
    # at red's far pole, 3 r from blue's centre, blue adds e^(−8s) ≈ 3·10⁻⁴ of red's share
    pole = trace_surface([[-10.0, 0, 0]], [[1.0, 0, 0]], centres, radius, sharpness,
                         colours=colours)
    assert pole.position[0, 0] < -2 * radius
    np.testing.assert_allclose(pole.colour[0], [1, 0, 0], atol=1e-3)
    assert pole.colour[0, 2] > 1e-5  # a mean, not the nearest point's colour


def _cluster():
    rng = np.random.default_rng(7)
    return rng.uniform(-7.5, 7.5, (300, 3)), rng.uniform(1.5, 1.9, 300)


@pytest.mark.slow
def test_every_hit_on_a_cluster_is_the_first_crossing():
    centres, radii = _cluster()
    sharpness, size = 2.0, 48
    iso = np.exp(-sharpness)
    rays = camera_rays(look_at(np.array([18.0, -20.0, 12.0]), np.zeros(3)),
                       CAMERAS["perspective"], size, size)
    start = time.perf_counter()
    hits = trace_surface(rays.origin, rays.direction, centres, radii, sharpness,
                         t_max=100.0)
    elapsed = time.perf_counter() - start
    assert elapsed < 10.0
    assert 0.3 * size**2 < hits.hit.sum() < 0.95 * size**2

    origin, direction = rays.origin[hits.hit], rays.direction[hits.hit]
    t, position = hits.t[hits.hit], hits.position[hits.hit]
    # the points each ray sees: those whose influence sphere it crosses (all lie in front),
    # gathered per ray and padded with weight 0
    offset = centres[None] - origin[:, None]
    along = np.einsum("mnj,mj->mn", offset, direction)
    miss2 = (offset**2).sum(-1) - along**2
    reach2 = influence_radius(radii, sharpness)**2
    seen = miss2 < reach2
    slots = np.argsort(~seen, axis=1, kind="stable")[:, :seen.sum(1).max()]
    mine, weight = centres[slots], np.take_along_axis(seen, slots, 1).astype(float)
    mine_r = radii[slots]

    def rho(points):  # (m, B, 3) -> (m, B), from each ray's points only
        d2 = ((points[:, :, None] - mine[:, None])**2).sum(-1)
        return (weight[:, None] * np.exp(-sharpness * d2 / mine_r[:, None]**2)).sum(-1)

    np.testing.assert_allclose(rho(position[:, None])[:, 0], iso, rtol=1e-6)
    assert np.all(rho((position - 1e-3 * direction)[:, None]) < iso)
    # nothing of the surface before the hit: sample from where the ray enters its first
    # influence sphere, 0.01 Å apart (finer than the march step, 0.05 · 1.5 / sqrt(2) Å)
    enter = np.where(seen, along - np.sqrt(np.maximum(reach2 - miss2, 0)), np.inf).min(1)
    assert np.all(enter < t)
    for rows in np.array_split(np.argsort(t - enter), 8):  # rays of similar length together
        count = int(np.ceil((t - enter)[rows].max() / 0.01)) + 1
        ts = enter[rows, None] + np.linspace(0, 1, count) * (t - 1e-3 - enter)[rows, None]
        samples = origin[rows, None] + ts[..., None] * direction[rows, None]
        d2 = ((samples[:, :, None] - mine[rows, None])**2).sum(-1)
        assert np.all((weight[rows, None] * np.exp(-sharpness * d2 / mine_r[rows, None]**2))
                      .sum(-1) < iso)
    # the points a ray does not see only add: the full density is at least the iso-value
    full = density(position, centres, radii, sharpness)
    assert np.all(full >= iso * (1 - 1e-6))
    # normals: outward (against the ray that enters) and along −∇ρ by central differences
    assert np.all(np.einsum("mj,mj->m", hits.normal[hits.hit], direction) < 0)
    h = 1e-5
    grad = np.stack([(rho((position + h * e)[:, None]) - rho((position - h * e)[:, None]))[:, 0]
                     / (2 * h) for e in np.eye(3)], axis=1)
    expected = -grad / np.linalg.norm(grad, axis=1, keepdims=True)
    assert _angle(hits.normal[hits.hit], expected).max() < 1e-5


def test_density_gradient_is_the_derivative_of_density():
    centres, radii = _cluster()
    weights = np.linspace(1, 3, len(radii))
    points = np.random.default_rng(3).uniform(-8, 8, (50, 3))
    h = 1e-5
    numeric = np.stack([(density(points + h * e, centres, radii, 2.0, weights)
                         - density(points - h * e, centres, radii, 2.0, weights)) / (2 * h)
                        for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(density_gradient(points, centres, radii, 2.0, weights), numeric,
                               rtol=1e-6, atol=1e-9 * np.abs(numeric).max())


def test_rays_start_inside_at_t_zero_and_end_at_t_max():
    origin = [[0, 0, 0.5], [0, 0, 10.0]]
    direction = [[0, 0, -1.0]] * 2
    hits = trace_surface(origin, direction, [[0, 0, 0]], [1.7], 2.0)
    np.testing.assert_allclose(hits.t, [0.0, 10 - 1.7], atol=1e-4)
    assert not trace_surface(origin, direction, [[0, 0, 0]], [1.7], 2.0, t_max=8.2).hit[1]
    assert trace_surface(origin, direction, [[0, 0, 0]], [1.7], 2.0, t_max=8.4).hit[1]

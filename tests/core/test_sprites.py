"""When a run's points may be drawn as point sprites: never larger than a driver's point."""

import numpy as np
import pytest

from molod_addon.core.sprites import SPRITE_PIXELS, sprite_limit, sprite_scales


def _perspective(fov, aspect, shift_x=0.0, shift_y=0.0, near=1.0, far=1000.0):
    f = 1 / np.tan(fov / 2)
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1] = f / aspect, f
    p[0, 2], p[1, 2] = shift_x, shift_y  # a lens shift
    p[2, 2], p[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    p[3, 2] = -1
    return p


def _sprite_side(centre, radius, p, width, height):
    """The square the vertex stage draws (shaders/impostor.vert.glsl), pixels; NaN where
    the sphere's rectangle misses the screen."""
    x, y, z = centre.T
    depth = -z

    def bounds(axis):
        root = np.sqrt(np.maximum(axis ** 2 + depth ** 2 - radius ** 2, 0))
        return np.stack([axis * depth - radius * root, axis * depth + radius * root]) \
            / (depth ** 2 - radius ** 2)

    bx = np.clip(bounds(x) * p[0, 0] - p[0, 2], -2, 2)
    by = np.clip(bounds(y) * p[1, 1] - p[1, 2], -2, 2)
    low = np.maximum(np.stack([bx[0], by[0]], 1), -1)
    high = np.minimum(np.stack([bx[1], by[1]], 1), 1)
    extent = (high - low) * 0.5 * np.array([width, height])
    side = extent.max(axis=1) + 1
    return np.where(np.all(low < high, axis=1), side, np.nan)


@pytest.mark.parametrize("fov, aspect, shift, size", [
    (np.radians(30), 16 / 9, (0.0, 0.0), (1920, 1080)),
    (np.radians(120), 1.0, (0.0, 0.0), (512, 512)),
    (np.radians(50), 0.5, (0.4, -0.3), (300, 600)),
])
def test_no_sprite_reaching_the_screen_is_larger_than_the_limit(fov, aspect, shift, size):
    p = _perspective(fov, aspect, *shift)
    limit = sprite_limit(p, *size)
    rng = np.random.default_rng(1)
    depth = rng.uniform(2, 500, 200_000)
    # centres all over the view and a good way beyond its edges
    spread = np.array([(1 + abs(shift[0])) / p[0, 0], (1 + abs(shift[1])) / p[1, 1]]) * 1.5
    lateral = rng.uniform(-1, 1, (len(depth), 2)) * spread * depth[:, None]
    centre = np.column_stack([lateral, -depth])
    radius = limit * depth * rng.uniform(0.5, 1.0, len(depth))  # q at most the limit
    side = _sprite_side(centre, radius, p, *size)
    drawn = np.isfinite(side)
    assert drawn.sum() > 50_000
    assert side[drawn].max() <= SPRITE_PIXELS
    assert side[drawn].max() > 0.75 * SPRITE_PIXELS  # the limit is not far from the truth


def test_an_orthographic_sprite_is_its_diameter_and_within_the_limit():
    p = np.diag([1 / 40.0, 1 / 30.0, -0.01, 1.0])
    limit = sprite_limit(p, 800, 600)
    # 2 r / 80 of the width's 800 pixels, a pixel of margin
    assert limit == pytest.approx((SPRITE_PIXELS - 1) / 20)
    assert 2 * limit / 80 * 800 + 1 == pytest.approx(SPRITE_PIXELS)


def test_a_record_reaching_the_camera_plane_is_never_a_sprite():
    p = _perspective(np.radians(40), 1.0)
    scales = sprite_scales(np.array([10.0, 0.0, -3.0]), np.array([2.0, 2.0, 2.0]), p)
    assert scales[0] == pytest.approx(0.2) and np.isinf(scales[1:]).all()
    assert not 1.5 * scales[1] <= sprite_limit(p, 100, 100)  # (a radius of 1.5 Å)

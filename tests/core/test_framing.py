"""Framing boxes with a camera, and the view's distance to a data set (no bpy): a box projected
through the camera the framing gives touches two opposite edges of the frame within a pixel and
lies inside the other two, whatever the direction, field of view, aspect and lens shift."""

import numpy as np
import pytest

from molod_addon.core.framing import box_points, frame_points, view_distances
from molod_addon.core.frustum import box_view_depth

SIZE = (1920, 1080)


def _frustum(left, right, bottom, top, near=1.0, far=1000.0):
    """glFrustum: the frame's slopes are left/near ... top/near."""
    return np.array([[2 * near / (right - left), 0, (right + left) / (right - left), 0],
                     [0, 2 * near / (top - bottom), (top + bottom) / (top - bottom), 0],
                     [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
                     [0, 0, -1, 0]])


def _ortho(left, right, bottom, top, near=0.1, far=1000.0):
    return np.array([[2 / (right - left), 0, 0, -(right + left) / (right - left)],
                     [0, 2 / (top - bottom), 0, -(top + bottom) / (top - bottom)],
                     [0, 0, -2 / (far - near), -(far + near) / (far - near)],
                     [0, 0, 0, 1]])


def _rotation(seed):
    """A random camera-to-world rotation."""
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _pixels(points, rotation, location, projection, scale=1.0):
    """Pixel coordinates (x right, y up) and depths of world `points` seen by the camera."""
    view = np.eye(4)
    view[:3, :3] = rotation.T
    view[:3, 3] = -rotation.T @ location
    p = np.array(projection, np.float64)
    if p[3, 3]:  # an orthographic frame `scale` times as large (as a larger ortho_scale)
        p[0, 0], p[1, 1] = p[0, 0] / scale, p[1, 1] / scale
    clip = np.c_[points, np.ones(len(points))] @ (p @ view).T
    ndc = clip[:, :2] / clip[:, 3:]
    depth = -(np.c_[points, np.ones(len(points))] @ view[2])
    return (ndc + 1) / 2 * np.array(SIZE), depth


def _check_filled(pixels):
    """Inside the frame within a pixel, touching two opposite edges within a pixel, and
    centred between the other two."""
    low, high = pixels.min(axis=0), pixels.max(axis=0)
    size = np.array(SIZE)
    assert np.all(low > -1) and np.all(high < size + 1), (low, high)
    touching = (np.abs(low) < 1) & (np.abs(high - size) < 1)
    assert touching.any(), (low, high)
    assert np.allclose(low, size - high, atol=1)  # the same margin on both sides


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("kind", ["perspective", "orthographic"])
@pytest.mark.parametrize("frame", [(-0.36, 0.36, -0.2025, 0.2025),  # 50 mm, 16:9, horizontal
                                   (-0.1, 0.1, -0.6, 0.6),          # tall and wide
                                   (-0.2, 0.5, 0.1, 0.4)],          # lens shift
                         ids=["landscape", "portrait", "shifted"])
def test_a_box_fills_the_frame_seen_from_any_direction(seed, kind, frame):
    rng = np.random.default_rng(100 + seed)
    low = rng.uniform(-500, 500, 3)
    box_min, box_max = low[None], (low + rng.uniform(10, 800, 3))[None]
    model = np.diag([0.01, 0.01, 0.01, 1.0])  # Å to Blender units, as a data set
    model[:3, :3] = model[:3, :3] @ _rotation(seed + 50)
    model[:3, 3] = rng.uniform(-20, 20, 3)
    points = box_points(box_min, box_max, model)
    rotation = _rotation(seed)
    projection = (_frustum if kind == "perspective" else _ortho)(*frame)
    framing = frame_points(points, rotation, projection)
    pixels, depth = _pixels(points, rotation, framing.location, projection, framing.scale)
    _check_filled(pixels)
    assert framing.clip_start < depth.min() and depth.max() < framing.clip_end
    assert framing.clip_start > 0 and np.isclose(depth.min(), framing.near)
    if kind == "perspective":
        assert framing.scale == 1.0


def test_two_boxes_are_framed_together_and_the_camera_keeps_its_direction():
    rotation = _rotation(3)
    points = np.concatenate([box_points([[0, 0, 0]], [[1, 1, 1]], np.eye(4)),
                             box_points([[10, 0, 0]], [[11, 2, 1]], np.eye(4))])
    framing = frame_points(points, rotation, _frustum(-0.36, 0.36, -0.2025, 0.2025))
    pixels, _ = _pixels(points, rotation, framing.location,
                        _frustum(-0.36, 0.36, -0.2025, 0.2025))
    _check_filled(pixels)


def test_an_orthographic_frame_grows_by_its_scale_and_the_camera_stands_in_front():
    box = box_points([[-1, -1, -1]], [[1, 1, 1]], np.eye(4))
    framing = frame_points(box, np.eye(3), _ortho(-3, 3, -2, 2))  # looking down -z
    assert framing.scale == pytest.approx(0.5)  # a 2-unit box in a 4-unit-high frame
    assert framing.location == pytest.approx([0, 0, 3])  # its depth (2) in front of it
    assert (framing.near, framing.far) == pytest.approx((2, 4))


def test_the_fit_distance_of_a_cube_is_the_textbook_one():
    # a unit cube seen face on by a 90° field of view: the front face touches the frame
    box = box_points([[-1, -1, -1]], [[1, 1, 1]], np.eye(4))
    framing = frame_points(box, np.eye(3), _frustum(-1, 1, -1, 1))
    assert framing.location == pytest.approx([0, 0, 2])  # front face 1 away, half-size 1
    assert framing.near == pytest.approx(1) and framing.far == pytest.approx(3)


def test_a_frame_without_points_or_a_frame_is_refused():
    with pytest.raises(ValueError, match="no points"):
        frame_points(np.zeros((0, 3)), np.eye(3), _frustum(-1, 1, -1, 1))
    with pytest.raises(ValueError, match="no frame"):
        frame_points(np.zeros((8, 3)), np.eye(3), np.zeros((4, 4)))


def test_the_view_distance_is_what_distance_mode_measures_in_angstrom():
    box_min = np.array([[0, 0, 0], [0, 0, 100]], np.float64)
    box_max = np.array([[100, 100, 100], [100, 100, 200]], np.float64)
    model = np.diag([0.01, 0.01, 0.01, 1.0])  # Å to Blender units
    view = np.eye(4)
    view[:3, 3] = [-0.5, -0.5, -5.0]  # the camera 5 units (500 Å) above z = 0, looking down -z
    centre, nearest = view_distances(box_min, box_max, view @ model)
    assert centre == pytest.approx(500 - 100) and nearest == pytest.approx(500 - 200)
    near, _ = box_view_depth(box_min, box_max, view @ model)
    assert nearest == pytest.approx(near.min() / 0.01)
    view[:3, 3] = [-0.5, -0.5, -1.5]  # within the upper page's depth
    assert view_distances(box_min, box_max, view @ model) == pytest.approx((50, 0))


@pytest.mark.parametrize("seed", range(4))
def test_a_camera_moved_into_the_data_set_keeps_its_points_in_the_clip_range(seed):
    """1sva's framing clipped at 9.9-34.4 m: a camera animated inwards from there saw
    nothing in EEVEE, Cycles and MOLOD. From the framed place to the box's centre, every
    point ahead of the camera by more than a thousandth of the box lies within the range."""
    rng = np.random.default_rng(seed)
    box_min, box_max = np.full((1, 3), -150.0), np.full((1, 3), 150.0)  # a capsid, Å
    model = np.diag([0.01, 0.01, 0.01, 1.0])
    points = box_points(box_min, box_max, model)
    inside = rng.uniform(-1.5, 1.5, (2000, 3))  # Blender units, within the box
    rotation = _rotation(seed)
    framing = frame_points(points, rotation, _frustum(-0.36, 0.36, -0.2025, 0.2025))
    forward = -rotation[:, 2]  # the camera looks down its -z
    centre = np.zeros(3)
    for t in np.linspace(0, 1, 11):
        location = framing.location + t * (centre - framing.location)
        depth = (inside - location) @ forward
        ahead = depth[depth > 3.0 * 1e-3]  # a thousandth of the box's 3-unit side
        assert ahead.size and framing.clip_start <= ahead.min(), t
        assert ahead.max() <= framing.clip_end, t

"""Culling, LOD choice and cache bookkeeping: the renderer's pure logic, without a GPU."""

import numpy as np
import pytest

from molod_addon.core.frustum import box_view_depth, boxes_visible, inverse, pixels_per_unit
from molod_addon.core.lod import BLEND_START, FrameRateLevel, LodSettings, auto_levels, page_levels
from molod_addon.core.page_cache import PageCache


def perspective(fov_y, aspect, near, far):
    f = 1 / np.tan(fov_y / 2)
    return np.array([[f / aspect, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]])


def look_down_z(distance):
    view = np.eye(4)
    view[2, 3] = -distance  # camera at z = distance looking towards -z
    return view


def test_boxes_outside_the_frustum_are_culled():
    projection = perspective(np.radians(60), 1.0, 0.1, 100)
    clip = projection @ look_down_z(10)
    box_min = np.array([[-1, -1, -1], [50, 0, 0], [0, 0, 20], [-30, -1, -1], [2, 2, -60]], float)
    box_max = box_min + 2
    # in front / far right / behind the camera / straddles the left edge / beyond the far plane
    visible = boxes_visible(box_min, box_max, clip)
    np.testing.assert_array_equal(visible, [True, False, False, False, True])
    wide = boxes_visible(np.array([[-30.0, -1, -1]]), np.array([[30.0, 1, 1]]), clip)
    assert wide.tolist() == [True]


def test_box_depth_and_pixel_scale():
    near, far = box_view_depth(np.array([[-1.0, -1, -1]]), np.array([[1.0, 1, 1]]),
                               look_down_z(10))
    assert near[0] == pytest.approx(9) and far[0] == pytest.approx(11)
    projection = perspective(np.radians(90), 1.0, 0.1, 100)
    # at depth 10 with a 90° field of view, 1080 px span 20 units
    assert pixels_per_unit(projection, 1080, np.array([10.0]))[0] == pytest.approx(54)
    ortho = np.diag([0.1, 0.1, -0.01, 1.0])
    assert pixels_per_unit(ortho, 1000, np.array([3.0, 30.0])).tolist() == [50.0, 50.0]


def test_inverse_unprojects_what_the_projections_of_a_frame_project():
    # a perspective with a far near plane (as the depth target's), an off-centre one, an
    # orthographic one, a view, and the matrix that needs its rows exchanged
    off_centre = perspective(np.radians(40), 1.7, 1e4, 1e8)
    off_centre[:2, 2] = (0.3, -0.2)
    orthographic = np.diag([0.01, 0.02, -2e-6, 1.0])
    orthographic[:3, 3] = (0.1, 0.0, -1.0)
    view = look_down_z(7)
    view[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    exchanged = np.eye(4)[[1, 0, 3, 2]]
    for matrix in (perspective(np.radians(50), 1.0, 5e5, 6e5), off_centre, orthographic, view,
                   exchanged):
        point = np.array([123.0, -45.0, -5.5e5, 1.0])
        clip = matrix @ point
        unprojected = inverse(matrix) @ clip
        np.testing.assert_allclose(unprojected / unprojected[3], point, rtol=1e-12)
    with pytest.raises(ValueError, match="singular"):
        inverse(np.diag([1.0, 1.0, 0.0, 1.0]))


def test_auto_picks_the_coarsest_level_within_the_pixel_budget():
    error = np.array([[0.0, 1.0, 3.0, 9.0]] * 4)  # Å per level
    pixels_per_angstrom = np.array([10.0, 0.5, 0.4, 0.05])  # near, middle, middle, far
    level = auto_levels(error, pixels_per_angstrom, error_pixels=1.0)
    # 0.1 Å allowed: level 0, as level 1 (1 Å) is far from fitting; 2 Å: level 1, short of
    # the band where level 2 (3 Å) blends in (from 2.25 Å); 2.5 Å: a third of the way to
    # level 2; 20 Å: the top
    np.testing.assert_allclose(level, [0.0, 1.0, 1 + 1 / 3, 3.0])
    # closer pages never get coarser levels
    assert np.all(np.diff(level) >= 0)


def test_auto_blend_keeps_the_blended_error_within_the_budget():
    error = np.array([[0.0, 2.8, 8.0, 17.6, 36.0, 66.0, 117.0, 158.0]])
    for allowed in np.geomspace(0.5, 200, 400):
        level = auto_levels(error, np.array([1 / allowed]), error_pixels=1.0)[0]
        fine = int(level)
        blended = error[0, fine] + (level - fine) * (error[0, min(fine + 1, 7)] - error[0, fine])
        assert blended <= allowed * (1 + 1e-9)
        if level - fine > 0:
            assert allowed >= BLEND_START * error[0, fine + 1]


def test_manual_and_distance_modes():
    near = np.array([100.0, 450.0, 700.0])
    pixels = np.ones(3)
    error = np.zeros((3, 8))
    manual = page_levels(LodSettings(mode="MANUAL", render_level=2.5, basic_level=1), 8,
                         near, pixels, error)
    np.testing.assert_array_equal(manual, [2.5, 2.5, 2.5])
    raised = page_levels(LodSettings(mode="MANUAL", render_level=0.5, basic_level=2), 8,
                         near, pixels, error)
    np.testing.assert_array_equal(raised, [2, 2, 2])  # never finer than the basic level
    distance = page_levels(LodSettings(mode="DISTANCE", basic_level=1, distance_threshold=500,
                                       distance_tolerance=100), 8, near, pixels, error)
    # pages reaching into the band keep the basic pair; only those beyond it go coarser
    np.testing.assert_array_equal(distance, [1, 1, 2])


def test_frame_rate_mode_lowers_one_level_at_once_then_at_most_every_ten_seconds():
    controller = FrameRateLevel(basic_level=0, top_level=7)
    now = 0.0
    levels = []
    for _ in range(64 * 10):  # 20 fps against a target of 30, for 32 s
        now += 0.05
        levels.append(controller.update(0.05, now, target_fps=30))
    changes = np.flatnonzero(np.diff(levels)) + 1
    # the first drop once a second is measured, then one every 10 s: 1, 11, 21 and 31 s
    assert levels[-1] == 4 and changes[0] * 0.05 <= 1.1
    assert np.all(np.diff(np.array(changes) * 0.05) >= 10.0 - 1e-9)
    fast = FrameRateLevel()
    for step in range(1000):
        fast.update(0.01, step * 0.01, target_fps=30)  # 100 fps: stays
    assert fast.level == 0


def test_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="unknown LOD mode 'FAST'"):
        LodSettings(mode="FAST")


def test_cache_fills_reuses_and_evicts_least_recently_used():
    cache = PageCache(n_pages=10, n_slots=3)
    plan = cache.plan([4, 5, 6], [0, 0, 0])
    assert [u[0] for u in plan.uploads] == [4, 5, 6] and plan.evicted == []
    assert cache.plan([4, 5, 6], [0, 0, 0]).uploads == []  # static view: nothing to upload
    # page 5 changes level: re-filled in the same slot
    slot5 = cache.page_slot[5]
    plan = cache.plan([4, 5, 6], [0, 1, 0])
    assert plan.uploads == [(5, slot5, 1)]
    cache.plan([4, 6], [0, 0])  # page 5 not used this frame
    plan = cache.plan([7, 4, 6], [0, 0, 0])
    assert plan.evicted == [5] and plan.uploads == [(7, slot5, 0)]
    assert cache.age()[5] == -1 and cache.age()[4] == 0


def test_cache_overflow_keeps_the_most_important_pages():
    cache = PageCache(n_pages=10, n_slots=2)
    cache.plan([8, 9], [0, 0])
    plan = cache.plan([1, 2, 8, 9], [0, 0, 0, 0])  # priority order: 1 and 2 first
    assert sorted(plan.drawn.tolist()) == [1, 2]
    assert plan.overflow.tolist() == [8, 9]
    assert sorted(plan.evicted) == [8, 9]


def test_a_retired_slot_is_never_used_again_and_its_page_overflows():
    cache = PageCache(n_pages=10, n_slots=3)
    cache.plan([1, 2, 3], [0, 0, 0])
    slot2 = cache.page_slot[2]
    cache.retire(slot2)
    assert cache.usable == 2 and cache.page_slot[2] == -1
    for _ in range(3):
        plan = cache.plan([1, 2, 3, 4], [0, 0, 0, 0])
        assert plan.overflow.tolist() == [3, 4]  # two slots left for the first two pages
        assert slot2 not in cache.page_slot[plan.drawn]

"""The frame plan and the frame statistics, without a GPU."""

import pytest
import numpy as np

from molod_addon.core.dataset import Dataset
from molod_addon.core.frame import (BYTES_PER_POINT, COLOUR_BYTES, ORDER_BYTES_PER_POINT,
                                    DrawItem, FrameStats, Residency, page_arrays,
                                    plan_copies)
from molod_addon.core.lod import LodSettings

# the keys `python -m molod_addon render --stats` documents (docs/command-line.md), in this order
STATS_KEYS = ["points_total", "points_drawn", "points_drawn_per_level", "points_selected",
              "points_occluded", "occlusion_passes", "draw_calls", "sprite_draw_calls",
              "pages_total", "pages_visible",
              "pages_resident", "pages_uploaded", "pages_overflow", "records", "pages_recoloured",
              "gpu_bytes", "slots",
              "surface_entries", "surface_capacity", "surface_overflow", "surface_max_list",
              "surface_points", "frame_ms", "plan_ms", "gpu_waits", "errors", "items"]


def _camera(distance):
    """Looking down -z from `distance` Å on the z axis, 40° field of view, square."""
    view = np.eye(4)
    view[2, 3] = -distance
    f, near, far = 1 / np.tan(np.radians(20)), 10.0, 10 * distance
    projection = np.array([[f, 0, 0, 0], [0, f, 0, 0],
                           [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                           [0, 0, -1, 0]])
    return view, projection


def plan_item(item, residency, view, projection, height, frame=None):
    """The plan of one item: a group of one copy."""
    return plan_copies([item], residency, view, projection, height, frame=frame)


def _item(lod_1f2n, **settings):
    dataset = Dataset(lod_1f2n)
    centre = (dataset.box_min.min(axis=0) + dataset.box_max.max(axis=0)) / 2
    model = np.eye(4)
    model[:3, 3] = -centre
    return DrawItem(dataset, model, **settings)


@pytest.mark.slow
def test_a_full_view_uploads_every_visible_page_once(lod_1f2n_flat):
    item = _item(lod_1f2n_flat, lod=LodSettings(mode="MANUAL", render_level=1.0))
    residency = Residency(item)
    view, projection = _camera(1500)
    plan = plan_item(item, residency, view, projection, 720)
    visible = plan.selection.pages
    assert len(visible) == item.dataset.n_pages  # the whole capsid is in view
    assert sorted(page for page, _, _ in plan.cache.uploads) == sorted(visible.tolist())
    assert {level for _, _, level in plan.cache.uploads} == {1}
    assert len(plan.overflow) == 0 and len(plan.drawn) == len(visible)
    again = plan_item(item, residency, view, projection, 720)
    assert again.cache.uploads == [] and np.array_equal(again.drawn, plan.drawn)


def test_upload_arrays_hold_the_page_and_its_parents(lod_1f2n):
    item = _item(lod_1f2n, colour_scheme="CHAIN")
    dataset = item.dataset
    arrays = page_arrays(dataset, 0, 1, "CHAIN")
    counts = dataset.counts[0]
    assert arrays.points.shape == (counts[1], 4) and arrays.parents.shape == (counts[2], 4)
    # the colours of each class of copies (by chain, 4), one after the other
    classes, n_classes = dataset.chain_classes("CHAIN")
    assert n_classes == 4
    assert arrays.colours.shape == (n_classes * counts[1],)
    assert arrays.parent_colours.shape == (n_classes * counts[2],)
    for colour_class in range(n_classes):
        page = int(np.flatnonzero(classes[dataset.page_instance] == colour_class)[0])
        mine = slice(colour_class * counts[1], (colour_class + 1) * counts[1])
        assert np.array_equal(arrays.colours[mine], dataset.colours(page, 1, "CHAIN"))
    assert arrays.order.shape == (-(-3 * counts[1] // 2),)
    assert arrays.nbytes == ((BYTES_PER_POINT + COLOUR_BYTES * (n_classes - 1))
                             * (counts[1] + counts[2]) + ORDER_BYTES_PER_POINT * counts[1])


def test_a_budget_for_two_slots_draws_the_rest_from_the_overview(lod_1f2n_flat):
    item = _item(lod_1f2n_flat)
    dataset = item.dataset
    slot_mb = (BYTES_PER_POINT * (dataset.counts[:, 0].max() + dataset.counts[:, 1].max())
               + ORDER_BYTES_PER_POINT * dataset.counts[:, 0].max()
               + BYTES_PER_POINT * dataset.n_pages) / 1e6
    item = _item(lod_1f2n_flat, gpu_budget_mb=2 * slot_mb)
    residency = Residency(item)
    assert residency.cache.n_slots == 2
    plan = plan_item(item, residency, *_camera(1500), 720)
    assert len(plan.drawn) == 2 and len(plan.overflow) == dataset.n_pages - 2
    # an upload that fails gives up its slot: the page joins the overflow
    failed = plan.cache.uploads[0]
    residency.cache.retire(failed[1])
    plan.retire([failed[0]])
    assert len(plan.drawn) == 1 and failed[0] in plan.overflow
    assert len(plan.overflow) == dataset.n_pages - 1


def test_frame_statistics_add_up_and_keep_the_documented_keys():
    frame, first, second = FrameStats(), FrameStats(points_total=10), FrameStats(points_total=5)
    first.count_level(0, 7)
    second.count_level(3, 2)
    second.count_level(0, 1)
    second.errors.append("x.lod: the .lod file is gone; it is no longer drawn")
    frame.add(first)
    frame.add(second)
    assert (frame.points_total, frame.points_drawn) == (15, 10)
    assert frame.points_drawn_per_level == {0: 8, 3: 2}
    values = frame.as_dict()
    assert list(values) == STATS_KEYS
    assert values["points_drawn_per_level"] == {"0": 8, "3": 2}
    assert values["errors"] == second.errors
    assert [list(item) for item in values["items"]] == [STATS_KEYS[:-1]] * 2


def test_a_draw_item_refuses_a_style_or_sharpness_it_cannot_draw(lod_1f2n):
    import pytest

    dataset = Dataset(lod_1f2n)
    for settings, message in [({"style": "CARTOON"}, "unknown style 'CARTOON'"),
                              ({"sharpness": 0.0}, "sharpness must be > 0 (got 0.0)"),
                              ({"sharpness": float("nan")}, "sharpness must be > 0 (got nan)")]:
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            DrawItem(dataset, np.eye(4), **settings)


def test_auto_counts_a_levels_error_two_and_a_half_times_for_the_surface(lod_1f2n):
    """The coarse surface fills pockets deeper than a level's recorded error (docs/user-guide.md, Gaussian
    surface): Auto draws the surface as it would draw spheres at 1 / 2.5 of the pixel
    budget."""
    view, projection = _camera(3000)

    def levels(style, pixels):
        item = _item(lod_1f2n, style=style, lod=LodSettings(mode="AUTO", error_pixels=pixels))
        selection = plan_item(item, Residency(item), view, projection, 720).selection
        return dict(zip(selection.pages.tolist(), (selection.fine + selection.blend).tolist()))

    spheres, surface = levels("SPHERES", 5.0), levels("SURFACE", 5.0)
    as_spheres = levels("SPHERES", 2.0)
    assert surface.keys() == as_spheres.keys()
    assert np.allclose([surface[p] for p in surface], [as_spheres[p] for p in surface])
    assert all(surface[page] <= spheres[page] for page in spheres)
    assert sum(spheres.values()) > sum(surface.values())


def test_duplicates_in_one_frame_keep_each_others_slots(lod_1f2n_flat):
    """Two objects of one file share its slots: the second's plan in the same frame must not
    take a slot the first draws from, or the first would draw the second's page."""
    dataset = Dataset(lod_1f2n_flat)
    slot_mb = (BYTES_PER_POINT * (dataset.counts[:, 0].max() + dataset.counts[:, 1].max())
               + ORDER_BYTES_PER_POINT * dataset.counts[:, 0].max()
               + BYTES_PER_POINT * dataset.n_pages) / 1e6
    first = _item(lod_1f2n_flat, gpu_budget_mb=2 * slot_mb)
    turned = np.diag([-1.0, 1.0, -1.0, 1.0]) @ first.model_matrix  # its far side faces us
    second = DrawItem(first.dataset, turned, gpu_budget_mb=2 * slot_mb)
    residency = Residency(first)
    view, projection = _camera(1500)
    planned = plan_item(first, residency, view, projection, 720, frame=1)
    slots = residency.cache.page_slot[planned.drawn].copy()
    other = plan_item(second, residency, view, projection, 720, frame=1)
    nearest = other.selection.pages[np.argsort(other.selection.near, kind="stable")[:2]]
    assert not set(nearest.tolist()) & set(planned.drawn.tolist())
    assert np.array_equal(residency.cache.page_slot[planned.drawn], slots)  # kept
    assert len(other.drawn) == 0 and len(other.overflow) == len(other.selection.pages)
    # in the next frame it takes them
    again = plan_item(second, residency, view, projection, 720, frame=2)
    assert sorted(again.drawn.tolist()) == sorted(nearest.tolist())


def test_a_draw_record_places_a_page_far_from_the_origin_as_its_model_view_does(lod_1f2n):
    from molod_addon.core.frame import (RECORD_TEXELS, frame_draws, instance_texels,
                                        page_origins)

    angle = 0.7
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                         [0, 0, 1]]) * 0.01  # an Empty's scale
    dataset = Dataset(lod_1f2n)
    page = 17
    origin = page_origins(dataset)[page].astype(np.float64)
    placed = dataset.page_transform([page])[0]
    # the copy 10⁶ Å out, seen from 3 Blender units (300 Å) from its page 17
    model = np.eye(4)
    model[:3, :3] = rotation
    model[:3, 3] = [1e4, -2e4, 5e3]
    near = model[:3, :3] @ (placed[:3, :3] @ origin + placed[:3, 3]) + model[:3, 3]
    view = np.eye(4)
    view[:3, 3] = -near + [0.5, -0.2, -3.0]
    item = DrawItem(dataset, model, lod=LodSettings(mode="MANUAL", render_level=0.0))
    from blender_scene import perspective

    projection = perspective(np.radians(40), 1.0, 0.01, 100.0)
    plan = plan_item(item, Residency(item), view, projection, 200)
    draws = frame_draws([plan], projection, 200, 200)
    assert draws.records.shape[1:] == (RECORD_TEXELS, 4)
    assert draws.records.dtype == np.float32
    ids = draws.records[:, 1].view(np.uint32)
    mine = np.flatnonzero(ids[:, 2] == dataset.page_instance[page])
    assert len(mine) == 1
    record = draws.records[mine[0]]
    # what the vertex stage does: (point - origin) turned by the copy's and the instance's
    # rotation, plus the origin's view position; a point 2 Å from the page's origin lands
    # where float64 puts it
    point = origin.astype(np.float32) + np.float32(2.0)
    turn = (draws.copies[ids[mine[0], 1], :, :3].astype(np.float64).T
            @ instance_texels(dataset, "ELEMENT")[ids[mine[0], 2], :, :3].astype(np.float64).T)
    placed_point = turn @ (point - origin.astype(np.float32)) + record[0, :3]
    exact = (view @ model @ placed)[:3] @ np.append(point.astype(np.float64), 1.0)
    assert np.abs(placed_point - exact).max() < 1e-5  # Blender units: 0.001 Å
    assert draws.copies[0, 0, 3] == np.float32(0.01)  # view units per Å
    assert ids[mine[0], 0] == 0 and ids[mine[0], 3] == dataset.stored_page[page]

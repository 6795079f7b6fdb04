"""An instanced file and the flattened file of the same assembly draw the same picture
(through the MOLOD render engine in the bpy wheel), the instanced one from one stored page."""

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset

from blender_scene import Scene, look_at, perspective


def _render(lod, view, size=(320, 240), **settings):
    scene = Scene()
    scene.add(lod, **settings)
    return scene.render(view, perspective(np.radians(35), size[0] / size[1], 50.0, 3000.0),
                        size)


_MIDDLE = np.array([72.0, 0.0, 73.0])  # 1f2n assembly 1's centre, Å
_VIEW = look_at(_MIDDLE + [180.0, -620.0, 250.0], _MIDDLE)


def _both(lod_1f2n, lod_1f2n_flat, colour, level):
    settings = dict(colour_scheme=colour, lod_mode="MANUAL", basic_level=level,
                    render_level=float(level))
    return (_render(lod, _VIEW, **settings) for lod in (lod_1f2n, lod_1f2n_flat))


@pytest.mark.parametrize("colour", ["ELEMENT", "CHAIN"])
def test_instanced_and_flattened_files_draw_the_same_atoms(lod_1f2n, lod_1f2n_flat, colour):
    from molod_addon.blender.scene import release_renderer

    release_renderer("render")  # a fresh GPU cache: what it uploads is counted below
    instanced, flattened = _both(lod_1f2n, lod_1f2n_flat, colour, 0)
    covered = flattened["colour"][..., 3] > 0
    assert covered.mean() > 0.25  # the capsid fills much of the view
    assert np.array_equal(instanced["colour"][..., 3] > 0, covered)
    differs = np.abs(instanced["colour"] - flattened["colour"]).max(axis=2) > 2 / 255
    assert differs.mean() < 1e-3  # ties between spheres at a few pixels
    depth_error = np.abs(instanced["depth"] - flattened["depth"])[covered]
    assert np.percentile(depth_error, 99.9) < 0.01  # Å
    one, every = instanced["stats"], flattened["stats"]
    assert one["points_total"] == every["points_total"] == 283_800
    # the instanced file uploads one copy to the GPU (by chain, with the colours of each of
    # its 4 classes of copies)
    assert one["pages_uploaded"] == 1
    assert one["gpu_bytes"] * 10 < every["gpu_bytes"]


@pytest.mark.parametrize("colour", ["ELEMENT", "CHAIN"])
def test_far_copies_drawn_by_blocks_draw_the_same_atoms(lod_1f2n, lod_1f2n_flat, colour):
    # from 2,600 Å the instanced file's pages are planned in blocks (core/blocks.py), one
    # record each, and the vertex stage places their pages; the flattened file's page by page
    view = look_at(_MIDDLE + np.array([180.0, -620.0, 250.0]) * 3.8, _MIDDLE)
    settings = dict(colour_scheme=colour, lod_mode="MANUAL", basic_level=0, render_level=0.0)
    frames = []
    for lod in (lod_1f2n, lod_1f2n_flat):
        scene = Scene()
        scene.add(lod, **settings)
        frames.append(scene.render(view, perspective(np.radians(9), 4 / 3, 50.0, 1e4),
                                   (320, 240)))
    instanced, flattened = frames
    assert instanced["stats"]["records"] == 4  # 60 pages in 4 blocks (by chain: a class each)
    assert flattened["stats"]["records"] == flattened["stats"]["pages_visible"] > 20
    covered = flattened["colour"][..., 3] > 0
    assert covered.mean() > 0.2
    assert np.array_equal(instanced["colour"][..., 3] > 0, covered)
    differs = np.abs(instanced["colour"] - flattened["colour"]).max(axis=2) > 2 / 255
    assert differs.mean() < 2e-3  # ties between spheres at a few pixels
    depth_error = np.abs(instanced["depth"] - flattened["depth"])[covered]
    assert np.percentile(depth_error, 99.9) < 0.05  # Å, of 2,600 Å


def test_a_far_lattice_drawn_by_blocks_counts_its_points_as_page_by_page(lod_1f2n,
                                                                          lod_1f2n_flat):
    # 3 × 3 × 3 copies, their blocks (15 pages of 16 places) in several depth bands, each
    # band's pages tested against the depth of those before: what is drawn and culled adds
    # up as for the flattened file, drawn page by page
    view = look_at(_MIDDLE + np.array([300.0, -1000.0, 420.0]) * 7.0, _MIDDLE)
    settings = dict(colour_scheme="CHAIN", lod_mode="MANUAL", basic_level=2, render_level=2.0)
    frames = []
    for lod in (lod_1f2n, lod_1f2n_flat):
        scene = Scene()
        for offset in np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"),
                               -1).reshape(-1, 3):
            scene.add(lod, location=tuple(offset * 400.0), **settings)
        frames.append(scene.render(view, perspective(np.radians(12), 1.0, 50.0, 1e5),
                                   (200, 200)))
    instanced, flattened = (frame["stats"] for frame in frames)
    assert instanced["records"] == 27 * 4 and instanced["pages_visible"] == 27 * 60
    level_2 = int(Dataset(lod_1f2n).counts[:, 2].sum())
    assert instanced["points_selected"] == 27 * level_2
    assert instanced["occlusion_passes"] > 2
    # (blocks fall in depth bands as a whole, so their far pages are tested against less)
    assert 0.8 < instanced["points_drawn"] / flattened["points_drawn"] < 1.6
    covered = [frame["colour"][..., 3] > 0 for frame in frames]
    assert (covered[0] != covered[1]).mean() < 1e-3


def test_coarse_levels_of_instanced_and_flattened_files_look_alike(lod_1f2n, lod_1f2n_flat):
    # a flattened file clusters pages that cut across copies, so its coarse points differ
    instanced, flattened = _both(lod_1f2n, lod_1f2n_flat, "CHAIN", 2)
    one, every = (frame["colour"][..., 3] > 0.5 for frame in (instanced, flattened))
    assert (one & every).sum() / (one | every).sum() > 0.97
    both = one & every
    assert np.abs(instanced["colour"] - flattened["colour"])[both].mean() < 0.05


@pytest.mark.parametrize("occlusion", [False, True])
def test_every_copy_of_a_stored_page_at_one_level_is_one_draw(lod_1f2n, lod_1f2n_flat,
                                                              occlusion):
    settings = dict(colour_scheme="ELEMENT", lod_mode="MANUAL", basic_level=0, render_level=0.0,
                    occlusion_culling=occlusion)
    instanced, flattened = (_render(lod, _VIEW, **settings)["stats"]
                            for lod in (lod_1f2n, lod_1f2n_flat))
    # 60 copies from one slot: one draw, or one per depth band (each of the band's blocks)
    assert instanced["points_drawn_per_level"] == {"0": instanced["points_drawn"]}
    assert instanced["draw_calls"] == max(instanced["occlusion_passes"], 1)
    # the flattened file's pages are drawn one by one
    assert flattened["draw_calls"] >= flattened["pages_visible"] > 20


def test_copies_out_of_view_in_a_lattice_upload_and_draw_nothing(lod_1f2n_flat):
    # 3 × 3 Empties 1,000 Å apart, seen closely from above the middle one's centre; a
    # budget of their own, so that no earlier render left their pages resident
    scene = Scene()
    for x in (-1000.0, 0.0, 1000.0):
        for y in (-1000.0, 0.0, 1000.0):
            scene.add(lod_1f2n_flat, location=(x, y, 0.0), colour_scheme="ELEMENT",
                      gpu_budget_mb=1001.0)
    view = look_at(_MIDDLE + [0.0, 0.0, 400.0], _MIDDLE, up=(0.0, 1.0, 0.0))
    frame = scene.render(view, perspective(np.radians(30), 1.0, 10.0, 5000.0), (160, 160))
    stats = frame["stats"]
    drawing = [item for item in stats["items"] if item["points_drawn"]]
    assert len(stats["items"]) == 9 and len(drawing) == 1
    assert all(item["pages_visible"] == 0 and item["pages_uploaded"] == 0
               for item in stats["items"] if item not in drawing)
    assert stats["pages_uploaded"] == drawing[0]["pages_uploaded"] > 0
    assert stats["points_total"] == 9 * 283_800

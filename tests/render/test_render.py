"""Rendering through the MOLOD render engine in the bpy wheel: the path `blender -b` takes.
Pixels and depths are compared with analytic expectations."""

import os
import warnings

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from molod_addon.core.errors import LodFormatError

from blender_scene import Scene, atoms_lod, camera_at, orthographic, perspective
from conftest import data_file

CARBON = 1.70  # Å


@pytest.fixture
def one_atom(tmp_path):
    return atoms_lod(tmp_path / "one.lod", [[0, 0, 0]])


def _disc(frame):
    covered = frame["colour"][..., 3] > 0
    return covered, np.sqrt(covered.sum() / np.pi)


def test_one_atom_is_a_disc_of_its_projected_radius_with_exact_depth(one_atom):
    scene = Scene()
    scene.add(one_atom)
    distance, fov, size = 20.0, np.radians(30), (200, 160)
    projection = perspective(fov, size[0] / size[1], 0.5, 100)
    frame = scene.render(camera_at(distance), projection, size)
    covered, radius_px = _disc(frame)
    # the silhouette of a sphere seen from distance D subtends asin(r / D)
    expected = np.tan(np.arcsin(CARBON / distance)) / np.tan(fov / 2) * size[1] / 2
    assert abs(radius_px - expected) <= 1.0
    rows, cols = np.nonzero(covered)
    assert abs(rows.mean() - (size[1] - 1) / 2) < 0.5 and abs(cols.mean() - (size[0] - 1) / 2) < 0.5
    centre = frame["depth"][size[1] // 2, size[0] // 2]
    assert centre == pytest.approx(distance - CARBON, abs=0.01)  # the sphere's front
    assert frame["depth"][0, 0] == pytest.approx(1e10)  # nothing there
    stats = frame["stats"]
    assert stats["points_drawn"] == stats["points_total"] == 1


def test_orthographic_disc_and_depth(one_atom):
    scene = Scene()
    scene.add(one_atom)
    size = (160, 160)
    frame = scene.render(camera_at(50), orthographic(8.0, 1.0, 1, 100), size)
    _, radius_px = _disc(frame)
    assert abs(radius_px - CARBON / 8.0 * size[1] / 2) <= 1.0
    assert frame["depth"][80, 80] == pytest.approx(50 - CARBON, abs=0.01)


def test_object_scale_and_a_close_camera(one_atom):
    # 1 Blender unit = 100 Å, camera 1.3 atom radii from the centre: the disc fills the view
    scene = Scene()
    scene.add(one_atom, scale=0.01)
    distance = 1.3 * CARBON * 0.01
    fov, size = np.radians(120), (120, 120)
    frame = scene.render(camera_at(distance), perspective(fov, 1.0, 1e-4, 1.0), size)
    _, radius_px = _disc(frame)
    expected = np.tan(np.arcsin(CARBON * 0.01 / distance)) / np.tan(fov / 2) * size[1] / 2
    assert abs(radius_px - expected) <= 1.0
    assert frame["depth"][60, 60] == pytest.approx(distance - CARBON * 0.01, rel=1e-3)


def test_camera_inside_an_atom_skips_it_and_draws_the_others(tmp_path):
    path = atoms_lod(tmp_path / "two.lod", [[0, 0, 0], [0, 0, -10]])
    scene = Scene()
    scene.add(path)
    frame = scene.render(camera_at(0.5), perspective(np.radians(40), 1.0, 0.01, 100), (100, 100))
    covered, radius_px = _disc(frame)
    # only the far atom shows: 10.5 Å away
    expected = np.tan(np.arcsin(CARBON / 10.5)) / np.tan(np.radians(20)) * 50
    assert abs(radius_px - expected) <= 1.0
    assert frame["depth"][50, 50] == pytest.approx(10.5 - CARBON, abs=0.01)


def test_two_data_sets_interpenetrate_by_depth(tmp_path):
    carbon = atoms_lod(tmp_path / "c.lod", [[-0.8, 0, 0]], ["C"])
    oxygen = atoms_lod(tmp_path / "o.lod", [[0.8, 0, 0.6]], ["O"])
    scene = Scene()
    scene.add(carbon)
    scene.add(oxygen)
    size = (240, 160)
    projection = perspective(np.radians(25), 1.5, 1, 100)
    frame = scene.render(camera_at(15), projection, size)
    # trace both spheres per pixel in numpy and compare which one is in front
    inverse = np.linalg.inv(projection)
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    ndc = np.stack([(xs + 0.5) / size[0] * 2 - 1, (ys + 0.5) / size[1] * 2 - 1], -1)
    far = np.concatenate([ndc, np.ones_like(ndc)], -1) @ inverse.T
    direction = far[..., :3] / far[..., 3:]
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    hits = []
    for centre, radius in (([-0.8, 0, -15], 1.70), ([0.8, 0, -14.4], 1.52)):
        b = direction @ np.array(centre)
        h = b * b - (np.dot(centre, centre) - radius**2)
        hits.append(np.where(h >= 0, b - np.sqrt(np.maximum(h, 0)), np.inf))
    carbon_front = hits[0] < hits[1]
    drawn = frame["colour"][..., 3] > 0
    redder = frame["colour"][..., 0] > 2 * frame["colour"][..., 1]  # oxygen is red
    inside = np.isfinite(np.minimum(*hits))
    # away from the silhouettes and the seam, every pixel shows the nearer sphere
    agree = (redder == ~carbon_front)[inside & drawn]
    assert agree.mean() > 0.99
    assert abs(drawn.sum() - inside.sum()) < 0.02 * inside.sum()


CORNERS = np.array([[x, y, z] for x in (0, 100) for y in (0, 100) for z in (0, 100)], float)


@pytest.fixture(scope="module")
def spread_pages(tmp_path_factory):
    """Eight clumps of 200 atoms on the corners of a 100 Å cube: one page each."""
    rng = np.random.default_rng(3)
    clumps = [rng.normal(scale=3.0, size=(200, 3)) + corner for corner in CORNERS]
    path = tmp_path_factory.mktemp("pages") / "cube.lod"
    return atoms_lod(path, np.concatenate(clumps), max_atoms_per_page=256)


def test_culled_pages_are_neither_drawn_nor_uploaded(spread_pages):
    scene = Scene()
    scene.add(spread_pages, lod_mode="MANUAL", render_level=0.0)
    narrow = perspective(np.radians(20), 1.0, 1, 1000)
    # looking down the column of clumps at x = y = 0 only
    frame = scene.render(camera_at(300), narrow, (120, 120))
    stats = frame["stats"]
    assert stats["pages_total"] == 8
    assert stats["pages_visible"] == 2
    # (the far clump's points that the near one hides are culled one by one)
    assert stats["pages_uploaded"] == 2 and stats["points_selected"] == 400
    # a static camera uploads nothing
    again = scene.render(camera_at(300), narrow, (120, 120))["stats"]
    assert again["pages_uploaded"] == 0 and again["points_drawn"] == stats["points_drawn"]
    # a wider view of the columns x = 0 and x = 100 uploads only the two new pages
    wide = perspective(np.radians(30), 1.0, 1, 1000)
    moved = scene.render(camera_at(300, x=50), wide, (120, 120))["stats"]
    assert moved["pages_visible"] == 4 and moved["pages_uploaded"] == 2
    assert moved["pages_resident"] == 4 and moved["points_selected"] == 800


def test_render_level_reuses_slots_and_blend_ends_match_the_levels(tmp_path):
    path = tmp_path / "1f2n.lod"
    from preprocess.build import build_lod

    build_lod(data_file("1f2n.cif"), path)  # the deposited unit: 4,730 atoms
    scene = Scene()
    holder = scene.add(path, lod_mode="MANUAL", basic_level=1, render_level=1.0)
    projection = perspective(np.radians(35), 1.0, 10, 1000)
    dataset = Dataset(path)
    centre = (dataset.box_min.min(0) + dataset.box_max.max(0)) / 2
    view = camera_at(centre[2] + 150, centre[0], centre[1])
    fine = scene.render(view, projection, (160, 160))
    holder.molod.render_level = 1.9999  # blend ~1 between levels 1 and 2
    blended = scene.render(view, projection, (160, 160))
    assert blended["stats"]["pages_uploaded"] == 0  # same pair of levels, same slots
    holder.molod.render_level = 2.0
    coarse = scene.render(view, projection, (160, 160))
    assert coarse["stats"]["pages_uploaded"] == coarse["stats"]["pages_visible"]
    assert list(coarse["stats"]["points_drawn_per_level"]) == ["2"]
    assert coarse["stats"]["points_selected"] == int(dataset.counts[:, 2].sum())
    holder.molod.render_level = 1.0
    again = scene.render(view, projection, (160, 160))
    for a, b in ((fine, again), (blended, coarse)):
        differ = np.abs(a["colour"] - b["colour"]).max(axis=-1) > 0.02
        assert differ.mean() < 0.002
    assert (np.abs(fine["colour"] - coarse["colour"]).max(axis=-1) > 0.02).mean() > 0.05


def test_a_budget_too_small_draws_coarser_instead_of_failing(spread_pages):
    scene = Scene()
    scene.add(spread_pages, lod_mode="MANUAL", render_level=0.0, gpu_budget_mb=0.001)
    frame = scene.render(camera_at(600, x=50, y=50), perspective(np.radians(40), 1.0, 1, 5000),
                         (120, 120))
    stats = frame["stats"]
    assert stats["pages_visible"] == 8
    assert stats["pages_overflow"] == 8 and stats["slots"] == 0
    assert stats["points_drawn_per_level"] == {"7": 8}  # one sphere per page
    assert (frame["colour"][..., 3] > 0).sum() > 0


def test_gpu_memory_running_out_below_the_budget_draws_coarser_and_says_so(spread_pages,
                                                                         monkeypatch):
    """Blender raises RuntimeError when it cannot allocate a texture; llvmpipe never runs
    out, so the allocation of the third page fails here by arrangement."""
    from molod_addon.render import pages

    allocate, allocated = pages.GpuPage, []

    def failing_after_two(arrays):
        if len(allocated) == 2:
            raise RuntimeError("gpu.texture.new(...) failed with 'unknown error. See console'")
        allocated.append(arrays.level)
        return allocate(arrays)

    monkeypatch.setattr(pages, "GpuPage", failing_after_two)
    scene = Scene()
    scene.add(spread_pages, lod_mode="MANUAL", render_level=0.0)
    view, projection = camera_at(600, x=50, y=50), perspective(np.radians(40), 1.0, 1, 5000)
    with pytest.raises(RuntimeError, match="the GPU ran out of memory below the budget"):
        scene.render(view, projection, (120, 120))  # the engine reports it as an error
    from molod_addon.blender import engine

    stats = engine.last_frame["stats"]
    assert stats["pages_visible"] == 8 and stats["pages_overflow"] == 6
    assert stats["points_drawn_per_level"]["7"] == 6 and len(allocated) == 2
    assert (engine.last_frame["colour"][..., 3] > 0).sum() > 0
    from molod_addon.blender import scene

    scene.release()  # its retired slots would stay with the data set for later tests


def test_missing_and_corrupt_lod_are_reported_and_draw_nothing(tmp_path, one_atom, capfd):
    with pytest.raises(LodFormatError, match="absent.lod: no such file"):
        Dataset(tmp_path / "absent.lod")
    broken = tmp_path / "broken.lod"
    broken.write_bytes(one_atom.read_bytes()[:200])
    with pytest.raises(LodFormatError, match="broken.lod: truncated"):
        Dataset(broken)
    scene = Scene()
    scene.add(broken)
    scene.add(one_atom, location=(5, 0, 0))
    # the render says the broken file (a warning: Blender writes the frame) and still draws
    # the good one
    capfd.readouterr()
    frame = scene.render(camera_at(20), perspective(np.radians(30), 1.0, 0.5, 100), (64, 64))
    [line] = [line for line in capfd.readouterr().err.splitlines() if "molod:" in line]
    assert line.startswith(f"molod: warning: {broken}: truncated")
    assert line.endswith("; 'broken' not drawn")
    assert frame["stats"]["points_drawn"] == 1


def test_a_file_that_disappears_stops_drawing_with_one_message(tmp_path, capfd):
    path = atoms_lod(tmp_path / "gone.lod", [[0, 0, 0]])
    scene = Scene()
    scene.add(path)
    view, projection = camera_at(20), perspective(np.radians(30), 1.0, 0.5, 100)
    assert scene.render(view, projection, (64, 64))["stats"]["points_drawn"] == 1
    os.remove(path)
    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the engine's line only, no Python warning besides
        for _ in range(2):  # said once, not on every frame
            frame = scene.render(view, projection, (64, 64))
            assert frame["stats"]["points_drawn"] == 0
    assert capfd.readouterr().err.splitlines() == [
        f"molod: warning: {path}: the .lod file of 'gone' is missing; it is not drawn"]


def test_a_file_that_comes_back_draws_again(tmp_path):
    path = atoms_lod(tmp_path / "away.lod", [[0, 0, 0]])
    scene = Scene()
    scene.add(path)
    view, projection = camera_at(20), perspective(np.radians(30), 1.0, 0.5, 100)
    scene.render(view, projection, (64, 64))
    os.rename(path, tmp_path / "elsewhere.lod")
    assert scene.render(view, projection, (64, 64))["stats"]["points_drawn"] == 0
    os.rename(tmp_path / "elsewhere.lod", path)  # the same file again, same date and size
    assert scene.render(view, projection, (64, 64))["stats"]["points_drawn"] == 1


def test_two_objects_of_one_file_in_different_colours_keep_their_pages(spread_pages):
    scene = Scene()
    scene.add(spread_pages, colour_scheme="ELEMENT")
    scene.add(spread_pages, colour_scheme="CHAIN")
    view, projection = camera_at(600, x=50, y=50), perspective(np.radians(40), 1.0, 1, 5000)
    first = scene.render(view, projection, (120, 120))["stats"]
    assert first["pages_visible"] == 2 * 8 and first["pages_resident"] == 2 * 8
    again = scene.render(view, projection, (120, 120))["stats"]
    assert again["pages_uploaded"] == 0 and again["points_drawn"] == first["points_drawn"]


@pytest.mark.parametrize("blend", [0.0, 0.25, 0.5, 0.75])
def test_a_fractional_level_draws_children_moving_into_their_parent(tmp_path, blend):
    """Two atoms 1 Å apart form one level-1 cluster. At render level t the heir moves a
    fraction t towards the cluster centre and grows towards its radius; the other child
    moves as far and keeps its radius (at most the cluster's), so that a blend leaves no
    holes. The silhouette edges along x must be where that puts them."""
    from preprocess.pointcode import unpack_points

    path = atoms_lod(tmp_path / "pair.lod", [[-0.5, 0, 0], [0.5, 0, 0]])
    dataset = Dataset(path)
    position, radius, _, heir = unpack_points(dataset.points(0, 0))
    parent_position, parent_radius, _, _ = unpack_points(dataset.points(0, 1))
    centre = (1 - blend) * position[:, 0] + blend * parent_position[0, 0]
    size = np.where(heir, (1 - blend) * radius + blend * parent_radius[0],
                    (1 - blend) * radius + blend * np.minimum(radius, parent_radius[0]))
    left, right = (centre - size).min(), (centre + size).max()

    scene = Scene()
    scene.add(path, lod_mode="MANUAL", render_level=blend)
    pixels_per_angstrom = 200 / 8.0
    frame = scene.render(camera_at(20), orthographic(4.0, 1.0, 1, 100), (200, 200))
    row = np.flatnonzero(frame["colour"][100, :, 3] > 0)
    drawn_left = (row.min() - 100) / pixels_per_angstrom
    drawn_right = (row.max() + 1 - 100) / pixels_per_angstrom
    assert drawn_left == pytest.approx(left, abs=1.5 / pixels_per_angstrom)
    assert drawn_right == pytest.approx(right, abs=1.5 / pixels_per_angstrom)


def test_debug_overlay_draws_page_boxes_by_lru_age(spread_pages):
    scene = Scene()
    scene.add(spread_pages, lod_mode="MANUAL", debug_overlay="AGE")
    frame = scene.render(camera_at(600, x=50, y=50), perspective(np.radians(40), 1.0, 1, 5000),
                         (160, 160))
    colour = frame["colour"]
    # just-drawn pages are outlined in pure green
    green = (colour[..., 1] > 0.9) & (colour[..., 0] < 0.1) & (colour[..., 2] < 0.1)
    assert green.sum() > 100


def test_supersampling_antialiases_edges_and_keeps_the_disc_size(one_atom):
    scene = Scene()
    scene.add(one_atom)
    scene.scene.molod.supersampling = 3
    distance, fov, size = 20.0, np.radians(30), (200, 160)
    frame = scene.render(camera_at(distance), perspective(fov, size[0] / size[1], 0.5, 100), size)
    alpha = frame["colour"][..., 3]
    assert alpha.shape == (160, 200)  # the output size, not the sampled one
    edge = (alpha > 0.05) & (alpha < 0.95)
    assert edge.sum() > 20  # a soft rim of partly covered pixels
    expected = np.tan(np.arcsin(CARBON / distance)) / np.tan(fov / 2) * size[1] / 2
    assert abs(np.sqrt(alpha.sum() / np.pi) - expected) <= 0.5  # coverage-weighted area
    assert frame["depth"][80, 100] == pytest.approx(distance - CARBON, abs=0.01)


def test_render_command_line_writes_image_and_stats_and_fails_in_one_line(tmp_path, one_atom):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from conftest import ROOT as root

    run = lambda *args: subprocess.run(
        [sys.executable, "-m", "molod_addon", "render", *map(str, args)], cwd=root,
        capture_output=True, text=True)
    done = run(one_atom, "-o", tmp_path / "one.png", "--width", "64", "--height", "48",
               "--stats", tmp_path / "one.json")
    assert done.returncode == 0, done.stderr
    stats = json.loads((tmp_path / "one.json").read_text())
    for key in ("points_total", "points_drawn", "points_drawn_per_level", "pages_total",
                "pages_visible", "pages_resident", "pages_uploaded", "gpu_bytes", "frame_ms"):
        assert key in stats
    assert stats["points_drawn"] == 1 and stats["camera"]["size"] == [64, 48]
    assert (tmp_path / "one.png").read_bytes()[:4] == b"\x89PNG"
    again = run(one_atom, "-o", tmp_path / "two.png", "--camera-from", tmp_path / "one.json")
    assert again.returncode == 0, again.stderr
    import matplotlib.image

    first, second = (matplotlib.image.imread(tmp_path / name) for name in ("one.png", "two.png"))
    assert first.shape == (48, 64, 4) and first[..., :3].std() > 0.01  # the atom shows
    np.testing.assert_array_equal(second, first)  # the same view, pixel for pixel
    missing = run(tmp_path / "absent.lod", "-o", tmp_path / "x.png")
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
    assert "molod: error:" in missing.stderr and "absent.lod: no such file" in missing.stderr
    assert not (tmp_path / "x.png").exists()


def _sheet(path):
    """A 40 x 40 sheet of carbon atoms 1.5 Å apart in the plane z = 0 (no gaps)."""
    x, y = np.meshgrid(np.arange(40), np.arange(40))
    grid = np.stack([x.ravel(), y.ravel()], axis=1)
    return atoms_lod(path, np.concatenate([(grid - 19.5) * 1.5, np.zeros((len(grid), 1))],
                                          axis=1))


def _clump(path, z=-30.0):
    """A clump of 96 atoms at depth `z`, Å (30 Å behind the sheet's middle)."""
    return atoms_lod(path, np.random.default_rng(5).normal(scale=3.0, size=(96, 3)) + [0, 0, z])


def test_occlusion_culling_skips_a_clump_behind_another_objects_sheet_and_changes_no_pixel(
        tmp_path):
    scene = Scene()
    # the clump is added first: drawn first unless the frame orders every object by depth
    clump = scene.add(_clump(tmp_path / "clump.lod"), lod_mode="MANUAL")
    sheet = scene.add(_sheet(tmp_path / "sheet.lod"), lod_mode="MANUAL")
    view, projection = camera_at(500), perspective(np.radians(30), 1.0, 1, 1000)
    frames = {}
    for name, occlusion in (("culled", True), ("again", True), ("full", False)):
        clump.molod.occlusion_culling = sheet.molod.occlusion_culling = occlusion
        frames[name] = scene.render(view, projection, (128, 128))
    full = frames["full"]["stats"]
    assert full["points_drawn"] == 1696 and full["points_occluded"] == 0
    for name in ("culled", "again"):  # the second frame reuses the GPU pages and targets
        stats = frames[name]["stats"]
        assert stats["points_occluded"] == 96 and stats["points_drawn"] == 1600
        assert stats["points_selected"] == 1696 and stats["gpu_waits"] == 0
        hidden, drawn = stats["items"]
        assert hidden["points_drawn"] == 0 and hidden["points_occluded"] == 96
        assert drawn["points_drawn"] == 1600 and stats["occlusion_passes"] >= 2
        np.testing.assert_array_equal(frames[name]["colour"], frames["full"]["colour"])
        np.testing.assert_array_equal(frames[name]["depth"], frames["full"]["depth"])
    # seen from behind, the clump is in front and the sheet shows around it
    behind = np.diag([-1.0, 1.0, -1.0, 1.0]) @ camera_at(-530)
    seen = {}
    for occlusion in (True, False):
        clump.molod.occlusion_culling = sheet.molod.occlusion_culling = occlusion
        seen[occlusion] = scene.render(behind, projection, (128, 128))
    assert seen[True]["stats"]["points_drawn"] >= 1500
    np.testing.assert_array_equal(seen[True]["colour"], seen[False]["colour"])


def test_occlusion_culling_leaves_a_capsid_the_same_and_draws_its_front(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    centre = (dataset.box_min.min(0) + dataset.box_max.max(0)) / 2
    scene = Scene()
    holder = scene.add(lod_1f2n, lod_mode="MANUAL", render_level=0.0)
    view = camera_at(centre[2] + 700, centre[0], centre[1])
    projection = perspective(np.radians(30), 1.0, 100, 2000)
    culled = scene.render(view, projection, (320, 320))
    holder.molod.occlusion_culling = False
    full = scene.render(view, projection, (320, 320))
    stats = culled["stats"]
    assert full["stats"]["points_drawn"] == 283_800
    # a closed shell: its back half, and what lies under its surface, are hidden
    assert stats["points_drawn"] < 0.6 * 283_800 and stats["occlusion_passes"] > 2
    assert stats["points_drawn"] + stats["points_occluded"] == 283_800
    np.testing.assert_array_equal(culled["colour"][..., 3], full["colour"][..., 3])
    differ = np.abs(culled["colour"] - full["colour"]).max(axis=-1) > 1e-3
    assert differ.sum() <= 3  # equal depths of two atoms may resolve the other way
    np.testing.assert_allclose(culled["depth"], full["depth"], atol=1e-6)

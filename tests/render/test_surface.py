"""The Gaussian surface style, rendered by the MOLOD engine (real shaders on llvmpipe) and
checked against the analytic surface of one and two atoms, against the CPU reference of the
same density, and where its storage overflows."""

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod, camera_at, orthographic, perspective
from conftest import data_file

CARBON = 1.70  # Å


def _axis_extent(half_distance, radius, sharpness):
    """Where the surface of two unit Gaussians at x = ±a crosses the x axis, outwards:
    exp(-s(x-a)²/r²) + exp(-s(x+a)²/r²) = exp(-s), solved by bisection for x > a."""
    low, high = half_distance, half_distance + 3 * radius
    for _ in range(60):
        x = (low + high) / 2
        f = (np.exp(-sharpness * (x - half_distance) ** 2 / radius ** 2)
             + np.exp(-sharpness * (x + half_distance) ** 2 / radius ** 2) - np.exp(-sharpness))
        low, high = (x, high) if f > 0 else (low, x)
    return (low + high) / 2


@pytest.mark.parametrize("sharpness", [0.5, 2.5, 10.0])
def test_one_atom_surface_is_its_sphere(tmp_path, sharpness):
    lod = atoms_lod(tmp_path / "one.lod", [[0, 0, 0]])
    scene = Scene()
    scene.add(lod, style="SURFACE", sharpness=sharpness)
    distance, fov, size = 20.0, np.radians(30), (161, 161)
    frame = scene.render(camera_at(distance), perspective(fov, 1.0, 0.5, 100), size)
    covered = frame["colour"][..., 3] > 0
    expected = np.tan(np.arcsin(CARBON / distance)) / np.tan(fov / 2) * size[1] / 2
    assert abs(np.sqrt(covered.sum() / np.pi) - expected) <= 1.0
    assert frame["depth"][80, 80] == pytest.approx(distance - CARBON, abs=0.01)
    stats = frame["stats"]
    assert stats["surface_overflow"] == 0 and stats["surface_max_list"] == 1
    # one entry per pixel the sphere of influence covers: more than the sphere's own pixels
    assert stats["surface_entries"] > covered.sum()


def test_two_atoms_merge_into_the_analytic_surface(tmp_path):
    # two carbons 3 Å apart on the x axis, seen along -z without perspective
    sharpness, half = 2.5, 1.5
    lod = atoms_lod(tmp_path / "two.lod", [[-half, 0, 0], [half, 0, 0]])
    view, size = camera_at(50), (161, 161)
    projection = orthographic(4.0, 1.0, 1, 100)  # 8 Å over 161 px
    pixel = 8.0 / 161
    scene = Scene()
    holder = scene.add(lod, style="SURFACE", sharpness=sharpness)
    surface = scene.render(view, projection, size)
    holder.molod.style = "SPHERES"
    spheres = scene.render(view, projection, size)
    # at the midpoint the surface bulges to z = sqrt(r²(1 + ln 2 / s) - a²), the spheres to
    # sqrt(r² - a²)
    bulge = np.sqrt(CARBON ** 2 * (1 + np.log(2) / sharpness) - half ** 2)
    assert surface["depth"][80, 80] == pytest.approx(50 - bulge, abs=0.01)
    assert spheres["depth"][80, 80] == pytest.approx(50 - np.sqrt(CARBON ** 2 - half ** 2),
                                                     abs=0.01)
    # along the axis it reaches as far as the two Gaussians' iso-value does
    row = np.flatnonzero(surface["colour"][80, :, 3] > 0)
    extent = (row.max() - row.min() + 1) * pixel / 2
    assert extent == pytest.approx(_axis_extent(half, CARBON, sharpness), abs=pixel)
    # the surface encloses the spheres and nowhere lies behind them
    on_spheres = spheres["colour"][..., 3] > 0
    assert np.all(surface["colour"][..., 3][on_spheres] > 0)
    assert np.all(surface["depth"][on_spheres] <= spheres["depth"][on_spheres] + 1e-3)


def test_storage_grows_until_a_frame_fits_and_the_image_is_the_same(lod_1f2n, monkeypatch):
    from molod_addon.render.passes import surface

    view, projection, size = _capsid_view(lod_1f2n)
    scene = Scene()
    scene.add(lod_1f2n, scale=1.0, style="SURFACE")
    roomy = scene.render(view, projection, size)
    assert roomy["stats"]["surface_overflow"] == 0
    monkeypatch.setattr(surface, "INITIAL_CAPACITY", 64)
    from molod_addon.blender import scene as molod_scene

    molod_scene.release()  # a new renderer, starting at 64 entries
    grown = scene.render(view, projection, size)
    stats = grown["stats"]
    assert stats["surface_entries"] == roomy["stats"]["surface_entries"] > 64
    assert stats["surface_capacity"] >= stats["surface_entries"]
    assert stats["surface_overflow"] == 0
    assert np.array_equal(grown["colour"], roomy["colour"])
    assert np.array_equal(grown["depth"], roomy["depth"])


def test_a_budget_too_small_for_the_lists_leaves_entries_out_and_says_so(lod_1f2n):
    view, projection, size = _capsid_view(lod_1f2n)
    scene = Scene()
    # one level for both styles (Auto would draw the surface finer)
    holder = scene.add(lod_1f2n, scale=1.0, style="SURFACE", gpu_budget_mb=0.5,
                       lod_mode="MANUAL", render_level=0.0)
    tight = scene.render(view, projection, size)
    holder.molod.style = "SPHERES"
    spheres = scene.render(view, projection, size)
    stats = tight["stats"]
    limit = int(0.25 * 0.5e6 // 32)
    assert stats["surface_capacity"] == limit
    assert stats["surface_overflow"] == stats["surface_entries"] - limit > 0
    # what is drawn is still a surface over the spheres: every sphere pixel covered, nothing
    # behind the spheres, nothing but finite depths and colours in range
    on_spheres = spheres["colour"][..., 3] > 0
    covered = tight["colour"][..., 3] > 0
    assert np.all(covered[on_spheres])
    assert np.all(tight["depth"][on_spheres] <= spheres["depth"][on_spheres] + 1e-3)
    assert np.isfinite(tight["depth"][covered]).all()
    # (linear colour: the rim light adds up to 0.12 to a colour of 1, shaders/lib/shading.glsl)
    assert tight["colour"].min() >= 0 and tight["colour"].max() <= 1.12 + 1e-3


def _capsid_view(lod):
    """1f2n assembly 1 (Å as Blender units) filling a 160x120 view."""
    from molod_addon.core.dataset import Dataset

    low, high = Dataset(lod).atom_bounds()
    centre, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    view = camera_at(centre[2] + 2.2 * radius, x=centre[0], y=centre[1])
    return view, perspective(np.radians(40), 4 / 3, radius, 5 * radius), (160, 120)


def test_a_cluster_of_atoms_matches_the_exact_reference(tmp_path):
    from molod_addon.core.surface import camera_rays, trace_surface
    from preprocess.lodfile import LodFile
    from preprocess.pointcode import unpack_points

    rng = np.random.default_rng(7)
    position = rng.uniform(-7.5, 7.5, (300, 3))
    lod = atoms_lod(tmp_path / "cluster.lod", position,
                    elements=list(rng.choice(["C", "N", "O"], 300)))
    sharpness, size = 2.5, (64, 64)
    view, projection = camera_at(45), perspective(np.radians(40), 1.0, 5, 100)
    scene = Scene()
    scene.add(lod, style="SURFACE", sharpness=sharpness)
    frame = scene.render(view, projection, size)
    # the reference traces the points as the .lod holds them (radii as encoded)
    stored = LodFile(lod)
    centres, radii = zip(*(unpack_points(stored.points(page, 0))[:2]
                           for page in range(len(stored))))
    rays = camera_rays(view, projection, *size)
    exact = trace_surface(rays.origin, rays.direction, np.concatenate(centres),
                          np.concatenate(radii), sharpness)
    drawn = frame["colour"][..., 3] > 0
    union = (drawn | exact.hit).sum()
    iou = (drawn & exact.hit).sum() / union
    both = drawn & exact.hit
    error = np.abs(frame["depth"][both] - rays.depth(exact.t)[both])
    print(f"surface vs exact: IoU {iou:.4f}, depth error mean {error.mean():.4f} Å, "
          f"95th percentile {np.percentile(error, 95):.4f} Å, max {error.max():.4f} Å; "
          f"longest list {frame['stats']['surface_max_list']}")
    # measured: IoU 1.0000, mean 0.0003 Å, 95th percentile 0.0015 Å, max 0.023 Å
    assert iou > 0.995
    assert error.mean() < 0.002 and np.percentile(error, 95) < 0.005 and error.max() < 0.05


def test_the_command_line_renders_a_surface_and_refuses_a_sharpness_out_of_range(tmp_path):
    import json
    import subprocess
    import sys

    from conftest import ROOT

    lod = atoms_lod(tmp_path / "two.lod", [[-1.5, 0, 0], [1.5, 0, 0]])
    run = lambda *args: subprocess.run(
        [sys.executable, "-m", "molod_addon", "render", lod, *map(str, args)], cwd=ROOT,
        capture_output=True, text=True)
    done = run("-o", tmp_path / "two.png", "--width", "64", "--height", "48", "--style",
               "surface", "--sharpness", "4", "--stats", tmp_path / "two.json")
    assert done.returncode == 0, done.stderr
    stats = json.loads((tmp_path / "two.json").read_text())
    assert stats["surface_entries"] > 0 and stats["surface_overflow"] == 0
    assert stats["surface_max_list"] == 2 and (tmp_path / "two.png").is_file()
    for sharpness in ("0", "-1", "nan", "17"):
        refused = run("-o", tmp_path / "bad.png", "--style", "surface", "--sharpness", sharpness)
        assert refused.returncode == 2
        assert refused.stderr.strip().splitlines() == [
            "molod: error: python -m molod_addon: --sharpness must be within 0.5..16 "
            f"(got {float(sharpness):g})"]
        assert not (tmp_path / "bad.png").exists()


@pytest.mark.parametrize("stored", ["lod_1f2n", "lod_1f2n_flat"])
def test_hidden_blocks_push_nothing_so_culling_them_leaves_the_surface_the_same(stored, request):
    lod = request.getfixturevalue(stored)
    view, projection, size = _capsid_view(lod)
    scene = Scene()
    holder = scene.add(lod, scale=1.0, style="SURFACE", occlusion_culling=False)
    every = scene.render(view, projection, size)
    holder.molod.occlusion_culling = True
    culled = scene.render(view, projection, size)
    drawn, kept = every["stats"]["surface_points"], culled["stats"]["surface_points"]
    # without culling every point the spheres drew; with it, the far side of the capsid is
    # skipped
    assert drawn == every["stats"]["points_drawn"] and kept < 0.6 * drawn, kept / drawn
    # the entries culled were rejected by the depth test anyway
    assert culled["stats"]["surface_entries"] == every["stats"]["surface_entries"]
    assert np.array_equal(culled["depth"], every["depth"])
    assert np.array_equal(culled["colour"], every["colour"])

"""Bad arguments to ``python -m molod_addon render``: one line naming the argument and its
range, exit status 2, no traceback, and no image (not even a partial one) left behind; a GPU
budget too small for the pages in view draws them coarsely and says so."""

import json
import subprocess
import sys

import numpy as np
import pytest

from blender_scene import atoms_lod
from conftest import ROOT

PREFIX = "molod: error: python -m molod_addon: "


@pytest.fixture
def one_atom(tmp_path):
    return atoms_lod(tmp_path / "one.lod", [[0, 0, 0]])


def _run(*args):
    return subprocess.run([sys.executable, "-m", "molod_addon", "render", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True)


def _refused(done, folder, message):
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [message]
    assert sorted(p.name for p in folder.iterdir() if p.suffix == ".png") == []
    assert not any(".partial" in p.name for p in folder.iterdir())


@pytest.mark.parametrize("arguments, message", [
    (["--width", "0"], "--width times --supersampling must be within 4..16384 pixels "
                       "(got 0 × 1)"),
    (["--height", "0"], "--height times --supersampling must be within 4..16384 pixels "
                        "(got 0 × 1)"),
    (["--width", "-5"], "--width times --supersampling must be within 4..16384 pixels "
                        "(got -5 × 1)"),
    (["--width", "70000"], "--width times --supersampling must be within 4..16384 pixels "
                           "(got 70000 × 1)"),
    (["--width", "1", "--height", "1"], "--width times --supersampling must be within "
                                        "4..16384 pixels (got 1 × 1)"),
    (["--width", "8192", "--supersampling", "4"], "--width times --supersampling must be "
                                                  "within 4..16384 pixels (got 8192 × 4)"),
    (["--lod", "nan"], "--lod must be auto, distance, framerate or a level ≥ 0 (got 'nan')"),
    (["--lod", "inf"], "--lod must be auto, distance, framerate or a level ≥ 0 (got 'inf')"),
    (["--lod", "-1"], "--lod must be auto, distance, framerate or a level ≥ 0 (got '-1')"),
    (["--lod", "two"], "--lod must be auto, distance, framerate or a level ≥ 0 (got 'two')"),
    (["--gpu-budget-mb", "nan"], "--gpu-budget-mb must be within 0..1e+06 (got nan)"),
    (["--gpu-budget-mb", "2e6"], "--gpu-budget-mb must be within 0..1e+06 (got 2e+06)"),
    (["--gpu-budget-mb", "-1"], "--gpu-budget-mb must be within 0..1e+06 (got -1)"),
    (["--error-pixels", "0"], "--error-pixels must be within 0.05..64 (got 0)"),
    # the property's range: 0.01 drew at 0.05 and 1000 at 64, without a word
    (["--error-pixels", "0.01"], "--error-pixels must be within 0.05..64 (got 0.01)"),
    (["--error-pixels", "1000"], "--error-pixels must be within 0.05..64 (got 1000)"),
    (["--supersampling", "5"], "--supersampling must be within 1..4 (got 5)"),
    (["--lod", "framerate", "--target-fps", "0"], "--target-fps must be within 1..240 (got 0)"),
    (["--target-fps", "nan"], "--target-fps must be within 1..240 (got nan)"),
    (["--target-fps", "500"], "--target-fps must be within 1..240 (got 500)"),
    (["--distance-threshold", "inf"], "--distance-threshold must be within 0..1e+09 (got inf)"),
    (["--repeat", "0"], "--repeat must be at least 1 (got 0)"),
    (["--grid", "0"], "--grid must be within 1..16 (got 0)"),
    (["--grid", "17"], "--grid must be within 1..16 (got 17)"),
    (["--dof-focus", "500"], "--dof-focus and --dof-fstop go together"),
    (["--dof-fstop", "2"], "--dof-focus and --dof-fstop go together"),
    (["--dof-focus", "3", "--dof-fstop", "2"], "--dof-focus must lie beyond the lens' focal "
                                               "length, 5 Å (got 3)"),
    (["--dof-focus", "nan", "--dof-fstop", "2"], "--dof-focus must lie beyond the lens' focal "
                                                 "length, 5 Å (got nan)"),
    (["--dof-focus", "500", "--dof-fstop", "0"], "--dof-fstop must be within 0.1..10000 "
                                                 "(got 0)"),
    (["--dof-focus", "500", "--dof-fstop", "2", "--orthographic"],
     "--dof-focus needs a perspective camera (not --orthographic)"),
    (["--dof-max-coc", "100"], "--dof-max-coc must be within 1..64 (got 100)"),
    (["--ao-radius", "0"], "--ao-radius must be within 0.1..10000 (got 0)"),
    (["--ao-radius", "nan"], "--ao-radius must be within 0.1..10000 (got nan)"),
    (["--ao-radius", "8", "--ao-intensity", "5"], "--ao-intensity must be within 0..4 (got 5)"),
    (["--edge-depth-jump", "0"], "--edge-depth-jump must be within 0.01..10000 "
                                            "(got 0)"),
    (["--outline-width", "17"], "--outline-width must be within 0..16 (got 17)"),
    (["--halo-width", "-1"], "--halo-width must be within 0..16 (got -1)"),
    (["--halo-strength", "2"], "--halo-strength must be within 0..1 (got 2)"),
])
def test_an_argument_out_of_range_is_refused_in_one_line(tmp_path, one_atom, arguments,
                                                         message):
    _refused(_run(one_atom, "-o", tmp_path / "x.png", *arguments), tmp_path, PREFIX + message)


def test_a_render_says_what_it_wrote_in_one_line_without_blenders_noise(tmp_path, one_atom):
    done = _run(one_atom, "-o", tmp_path / "x.png", "--width", "64", "--height", "48")
    assert done.returncode == 0, done.stderr
    # no Mesa EGL_BAD_MATCH lines, no "Saved: '….partial.png'" from Blender
    [line] = done.stderr.splitlines()
    assert line.startswith(f"molod: wrote {tmp_path / 'x.png'} (1 of 1 points, 1 of 1 pages "
                           "visible, ") and line.endswith(" ms)")
    assert done.stdout == ""


def _framerate_levels(tmp_path, target_fps, *size):
    """The levels (points drawn per level) of the last of 20 frames in the frame-rate mode."""
    cloud = np.random.default_rng(0).normal(scale=20.0, size=(3000, 3))
    lod = atoms_lod(tmp_path / "cloud.lod", cloud)
    stats = tmp_path / "stats.json"
    done = _run(lod, "-o", tmp_path / "x.png", *size, "--lod", "framerate", "--target-fps",
                target_fps, "--repeat", "20", "--stats", stats)
    assert done.returncode == 0, done.stderr
    return json.loads(stats.read_text())["points_drawn_per_level"]


def test_the_framerate_mode_drops_a_level_over_the_frames_of_repeat(tmp_path):
    # 2048×2048 samples a frame take llvmpipe far longer than 1/240 s: after a window of
    # frames (≥ 5 and ≥ 1 s) below the target the mode draws level 1 (2 if a second drop
    # came 10 s later on a busy machine), never level 0
    levels = _framerate_levels(tmp_path, 240, "--width", "512", "--height", "512",
                               "--supersampling", "4")
    assert levels and "0" not in levels


def test_the_framerate_mode_keeps_level_0_when_frames_beat_the_target(tmp_path):
    levels = _framerate_levels(tmp_path, 1, "--width", "64", "--height", "48")
    assert list(levels) == ["0"]


def test_a_level_the_file_does_not_have_is_refused_after_opening_it(tmp_path, one_atom):
    done = _run(one_atom, "-o", tmp_path / "x.png", "--lod", "1e300")
    _refused(done, tmp_path, f"molod: error: --lod 1e300: {one_atom} has levels 0..7")


def test_an_output_folder_that_does_not_exist_is_refused(tmp_path, one_atom):
    done = _run(one_atom, "-o", tmp_path / "no" / "x.png")
    _refused(done, tmp_path, PREFIX + f"-o {tmp_path / 'no' / 'x.png'}: the folder "
                                      f"{tmp_path / 'no'} does not exist")


_IDENTITY = np.eye(4).tolist()


@pytest.mark.parametrize("camera, problem", [
    ({"view": np.zeros((4, 4)).tolist(), "projection": _IDENTITY, "size": [64, 48]},
     "'view' is singular"),
    ({"view": _IDENTITY, "projection": np.diag([1, 1, 0, 1]).tolist(), "size": [64, 48]},
     "'projection' is singular"),
    ({"view": np.eye(3).tolist(), "projection": _IDENTITY, "size": [64, 48]},
     "'view' must be a 4×4 matrix of numbers within ±1e+09"),
    ({"view": [["a"] * 4] * 4, "projection": _IDENTITY, "size": [64, 48]},
     "not a camera JSON (could not convert string to float: 'a')"),
    ({"view": (np.eye(4) * 1e300).tolist(), "projection": _IDENTITY, "size": [64, 48]},
     "'view' must be a 4×4 matrix of numbers within ±1e+09"),
    ({"view": _IDENTITY, "projection": _IDENTITY, "size": [100000, 100000]},
     "'size' times --supersampling must be within 4..16384 pixels (got 100000×100000 × 1)"),
    ({"view": _IDENTITY, "size": [64, 48]}, "not a camera JSON ('projection')"),
])
def test_a_camera_file_that_cannot_be_a_camera_is_refused(tmp_path, one_atom, camera, problem):
    path = tmp_path / "camera.json"
    path.write_text(json.dumps(camera))
    done = _run(one_atom, "-o", tmp_path / "x.png", "--camera-from", path)
    _refused(done, tmp_path, PREFIX + f"--camera-from {path}: {problem}")


def test_a_nan_camera_is_refused(tmp_path, one_atom):
    path = tmp_path / "camera.json"
    view = np.eye(4)
    view[0, 3] = np.nan
    path.write_text(json.dumps({"view": view.tolist(), "projection": _IDENTITY,
                                "size": [64, 48]}))
    done = _run(one_atom, "-o", tmp_path / "x.png", "--camera-from", path)
    _refused(done, tmp_path, PREFIX + f"--camera-from {path}: 'view' must be a 4×4 matrix of "
                                      "numbers within ±1e+09")


def test_a_budget_too_small_for_the_view_renders_coarsely_and_says_so(tmp_path, lod_1f2n_flat):
    done = _run(lod_1f2n_flat, "-o", tmp_path / "x.png", "--width", "64", "--height", "48",
                "--gpu-budget-mb", "1", "--stats", tmp_path / "x.json")
    assert done.returncode == 0, done.stderr
    stats = json.loads((tmp_path / "x.json").read_text())
    assert stats["pages_overflow"] > 0
    warning = [line for line in done.stderr.splitlines() if line.startswith("molod: warning")]
    assert warning == [f"molod: warning: the GPU budget of 1 MB held "
                       f"{stats['pages_visible'] - stats['pages_overflow']} of the "
                       f"{stats['pages_visible']} pages in view; the others were drawn as one "
                       "sphere per page (raise --gpu-budget-mb)"]
    assert (tmp_path / "x.png").read_bytes()[:4] == b"\x89PNG"
    assert not any(".partial" in p.name for p in tmp_path.iterdir())


def test_a_page_that_cannot_be_read_is_one_error_line_without_blenders_prefixes(tmp_path,
                                                                              one_atom):
    from preprocess.lodfile import LodFile

    corrupt = tmp_path / "corrupt.lod"
    data = bytearray(one_atom.read_bytes())
    sections = LodFile(one_atom).metadata["sections"]
    for name in (name for name in sections if name.startswith("points_")):
        data[sections[name]["offset"]] ^= 0xFF  # every level, the one the view draws too
    corrupt.write_bytes(bytes(data))
    done = _run(corrupt, "-o", tmp_path / "x.png", "--width", "64", "--height", "48")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("molod: error")]
    assert len(errors) == 1 and errors[0].startswith(f"molod: error: {corrupt}"), done.stderr
    assert not any(p.suffix == ".png" or ".partial" in p.name for p in tmp_path.iterdir())


def test_a_grid_draws_every_copy_and_counts_their_atoms(tmp_path):
    # two atoms 10 Å apart along x: the bounds are 13.4 × 3.4 × 3.4 Å
    lod = atoms_lod(tmp_path / "two.lod", [[0, 0, 0], [10, 0, 0]])
    stats = tmp_path / "grid.json"
    done = _run(lod, "-o", tmp_path / "grid.png", "--grid", "3", "--lod", "0", "--width", "96",
                "--height", "96", "--stats", stats, "--orthographic")
    assert done.returncode == 0, done.stderr
    frame = json.loads(stats.read_text())
    # (an atom that the nearer copies hide is culled: counted, not drawn)
    assert frame["points_total"] == frame["points_selected"] == 2 * 27
    assert frame["points_drawn"] + frame["points_occluded"] == 2 * 27
    assert len(frame["items"]) == 27
    assert frame["pages_uploaded"] == 1  # the copies share the file's one page
    assert frame["gpu_bytes"] == frame["items"][0]["gpu_bytes"] > 0  # counted once


def test_the_far_view_sees_the_whole_from_four_times_as_far(tmp_path, one_atom):
    distances = {}
    for view in ("full", "far"):
        stats = tmp_path / f"{view}.json"
        done = _run(one_atom, "-o", tmp_path / f"{view}.png", "--view", view, "--width", "64",
                    "--height", "48", "--stats", stats)
        assert done.returncode == 0, done.stderr
        camera = json.loads(stats.read_text())["camera"]
        # the atom is at the origin: the camera's distance is its view translation's length
        distances[view] = float(np.linalg.norm(np.array(camera["view"])[:3, 3]))
        assert json.loads(stats.read_text())["points_drawn"] == 1  # in view, not clipped
    assert distances["far"] == pytest.approx(4 * distances["full"], rel=1e-3)

"""Depth of field on real pixels (MOLOD engine, llvmpipe): a sheet of atoms in the focus
plane stays exactly as sharp as without it, one out of focus blurs by the thin lens' circle of
confusion (the same optics as Cycles, computed here from the lens and sensor), and a blurred
foreground spreads over a sharp background."""

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod, camera_at

LENS_MM, SENSOR_MM, SIZE = 50.0, 36.0, (128, 96)
SCALE = 0.01  # Blender units per Å, as the add-on places data sets
DISTANCE = 100.0  # camera to the sheet's atom centres, Å


def _projection(near=0.1, far=10.0):
    """The projection of a LENS_MM lens on a SENSOR_MM-wide sensor (horizontal fit)."""
    p00 = 2 * LENS_MM / SENSOR_MM
    aspect = SIZE[0] / SIZE[1]
    return np.array([[p00, 0, 0, 0], [0, p00 * aspect, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]])


def _sheet(x_max, y_half=30.0, z=0.0, spacing=1.0, x_min=-40.0):
    x, y = np.meshgrid(np.arange(x_min, x_max + 1e-6, spacing),
                       np.arange(-y_half, y_half + 1e-6, spacing))
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)


def _render(lod, focus=None, fstop=None, **settings):
    scene = Scene()
    scene.add(lod, scale=SCALE, **settings)
    camera = scene.scene.camera.data
    camera.lens, camera.sensor_width = LENS_MM, SENSOR_MM
    if focus is not None:
        camera.dof.use_dof = True
        camera.dof.focus_distance = focus * SCALE
        camera.dof.aperture_fstop = fstop
    scene.scene.molod.dof_max_coc = 32.0
    return scene.render(camera_at(DISTANCE * SCALE), _projection(), SIZE)


def _thin_lens_coc_pixels(depth, focus, fstop):
    """Diameter (pixels) of the circle of confusion, from the lens and sensor (Å in, m out)."""
    f = LENS_MM / 1000
    z, z_f = depth * SCALE, focus * SCALE
    on_sensor = (f / fstop) * f * abs(z - z_f) / (z * (z_f - f))
    return on_sensor / (SENSOR_MM / 1000) * SIZE[0]


def _edge_profile(frame):
    """Alpha across the sheet's right edge, averaged over the middle rows."""
    alpha = frame["colour"][..., 3]
    return alpha[SIZE[1] // 2 - 15:SIZE[1] // 2 + 15].mean(axis=0)


def _disc_blur(profile, diameter):
    """A vertical edge's profile blurred by a disc: the disc's chord lengths as the kernel."""
    half = diameter / 2
    x = np.arange(-np.ceil(half), np.ceil(half) + 1)
    kernel = np.sqrt(np.clip(half**2 - x**2, 0, None)) + 1e-12
    padded = np.pad(profile, len(x), mode="edge")
    return np.convolve(padded, kernel / kernel.sum(), mode="same")[len(x):-len(x)]


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    return atoms_lod(tmp_path_factory.mktemp("dof") / "sheet.lod", _sheet(0.0))


def test_a_sheet_in_the_focus_plane_stays_as_sharp_as_without_depth_of_field(sheet):
    sharp = _render(sheet)
    front = DISTANCE - 1.7  # the atoms' near side
    focused = _render(sheet, focus=front, fstop=0.5)
    assert _thin_lens_coc_pixels(DISTANCE, front, 0.5) < 0.5
    assert np.abs(focused["colour"] - sharp["colour"]).max() < 2e-3
    profile = _edge_profile(focused)
    assert ((profile > 0.02) & (profile < 0.98)).sum() <= 1  # the edge: one pixel wide


def test_a_sheet_out_of_focus_blurs_by_the_thin_lens_circle_of_confusion(sheet):
    focus, fstop = 2 * DISTANCE, 0.5
    expected = _thin_lens_coc_pixels(DISTANCE - 1.6, focus, fstop)
    assert 8 < expected < 20
    sharp, blurred = _render(sheet), _render(sheet, focus=focus, fstop=fstop)
    profile, reference = _edge_profile(blurred), _edge_profile(sharp)
    # the diameter whose disc blur of the sharp edge matches the blurred edge best
    diameters = np.arange(expected - 4, expected + 4, 0.25)
    misfit = [np.abs(_disc_blur(reference, d) - profile).sum() for d in diameters]
    fitted = diameters[int(np.argmin(misfit))]
    assert abs(fitted - expected) <= 1.0, (fitted, expected)
    assert min(misfit) < 0.5  # summed over the row: the shape is a disc's
    # what spreads out is what the sheet lost: the light is conserved
    assert abs(profile.sum() - reference.sum()) < 0.02 * reference.sum()


def test_a_blurred_foreground_spreads_over_a_sharp_background(tmp_path):
    background = _sheet(40.0, z=0.0, x_min=-40.0)
    strip = _sheet(2.0, y_half=30.0, z=50.0, x_min=-2.0)  # 50 Å nearer: out of focus
    lod = atoms_lod(tmp_path / "two.lod", np.concatenate([background, strip]),
                    elements=["C"] * len(background) + ["O"] * len(strip))
    focus = DISTANCE - 1.7
    sharp = _render(lod)
    blurred = _render(lod, focus=focus, fstop=1.0)
    coc = _thin_lens_coc_pixels(DISTANCE - 50 - 1.7, focus, 1.0)
    assert coc > 6
    # red minus green: the oxygen strip's colour, 0 on the grey carbon sheet
    rows = slice(SIZE[1] // 2 - 10, SIZE[1] // 2 + 10)
    red = lambda frame: (frame["colour"][rows, :, 0] - frame["colour"][rows, :, 1]).mean(axis=0)
    sharp_red, blurred_red = red(sharp), red(blurred)
    strip_columns = np.flatnonzero(sharp_red > 0.5 * sharp_red.max())
    left, right = strip_columns.min(), strip_columns.max()
    # just beside the strip the sharp background takes on the strip's red ...
    beside = np.r_[left - int(coc / 4):left, right + 1:right + 1 + int(coc / 4)]
    assert np.all(blurred_red[beside] > sharp_red[beside] + 0.02)
    # ... and far from it the background is untouched, sharp
    far = np.r_[:left - int(coc), right + int(coc) + 1:SIZE[0]]
    assert np.allclose(blurred["colour"][SIZE[1] // 2, far], sharp["colour"][SIZE[1] // 2, far],
                       atol=2e-3)


def test_the_command_line_blurs_by_the_camera_lens_and_keeps_the_z_pass_sharp(tmp_path):
    import subprocess
    import sys

    import matplotlib.image

    from conftest import ROOT

    lod = atoms_lod(tmp_path / "sheet.lod", _sheet(0.0))
    run = lambda name, *args: subprocess.run(
        [sys.executable, "-m", "molod_addon", "render", lod, "-o", tmp_path / f"{name}.png",
         "--width", "96", "--height", "72", "--transparent", "--depth-out",
         tmp_path / f"{name}.npy", *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    for done in (run("sharp"), run("blurred", "--dof-focus", "20", "--dof-fstop", "1")):
        assert done.returncode == 0, done.stderr
    sharp, blurred = (matplotlib.image.imread(tmp_path / f"{n}.png")[..., 3]
                      for n in ("sharp", "blurred"))
    partial = lambda alpha: int(((alpha > 0.05) & (alpha < 0.95)).sum())
    assert partial(blurred) > 5 * max(partial(sharp), 1)
    assert (blurred > 0.05).sum() > (sharp > 0.05).sum()  # the edges spread outwards
    np.testing.assert_array_equal(np.load(tmp_path / "blurred.npy"),
                                  np.load(tmp_path / "sharp.npy"))

"""The effects where they are pushed to their limits, through ``python -m molod_addon render``
on 1f2n assembly 1: a focus behind everything or just beyond the lens, the widest and the
narrowest aperture, an ambient-occlusion radius far larger than the molecule, an orthographic
camera and transparent film each give a sensible picture (the values refused outright are in
test_render_arguments.py)."""

import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

from conftest import ROOT

SIZE = ("--width", "128", "--height", "96")


def _render(lod, folder, name, *args, ao=False, edges=False):
    """The command line's render of `lod` with `args`, ambient occlusion and edges (on by
    default) only where asked for."""
    path = folder / f"{name}.png"
    switches = ([] if ao else ["--no-ao"]) + ([] if edges else ["--no-edges"])
    done = subprocess.run([sys.executable, "-m", "molod_addon", "render", lod, "-o", path,
                           *SIZE, "--transparent", *switches, *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    return matplotlib.image.imread(path)  # straight (not premultiplied) RGBA, 0..1


@pytest.fixture(scope="module")
def sharp(lod_1f2n, tmp_path_factory):
    return _render(lod_1f2n, tmp_path_factory.mktemp("limits"), "sharp")


def _partial(image):
    return int(((image[..., 3] > 0.02) & (image[..., 3] < 0.98)).sum())


def _brightness(image):
    """Mean premultiplied brightness over the covered pixels."""
    covered = image[..., 3] > 0.99
    return float((image[..., :3] * image[..., 3:]).sum(-1)[covered].mean())


@pytest.mark.parametrize("case, args", [
    ("focus behind everything", ["--dof-focus", "1e6", "--dof-fstop", "0.5"]),
    ("focus just beyond the lens", ["--dof-focus", "6", "--dof-fstop", "1"]),
    ("the widest aperture", ["--dof-focus", "500", "--dof-fstop", "0.1"]),
])
def test_a_lens_at_its_limits_blurs_by_at_most_the_largest_circle(lod_1f2n, tmp_path, sharp,
                                                                  case, args):
    blurred = _render(lod_1f2n, tmp_path, "blurred", *args, "--dof-max-coc", "8")
    assert np.isfinite(blurred).all()
    assert _partial(blurred) > 3 * max(_partial(sharp), 1), case
    # the blur reaches at most half the largest circle beyond the sharp silhouette
    from scipy.ndimage import distance_transform_edt

    outside = distance_transform_edt(sharp[..., 3] == 0)
    assert blurred[..., 3][outside > 4.5].max() == 0, case


def test_the_narrowest_aperture_is_as_sharp_as_no_depth_of_field(lod_1f2n, tmp_path, sharp):
    narrow = _render(lod_1f2n, tmp_path, "narrow", "--dof-focus", "500", "--dof-fstop", "1e4")
    assert np.abs(narrow - sharp).max() <= 2 / 255


def test_an_occlusion_radius_far_beyond_the_molecule_shades_without_going_black(
        lod_1f2n, tmp_path, sharp):
    shaded = _render(lod_1f2n, tmp_path, "huge", "--ao-radius", "1e4", ao=True)
    ratio = _brightness(shaded) / _brightness(sharp)
    # the sampled disc is limited to 128 px, which here spans the whole capsid: it shades as
    # that radius does (the capsid's large-scale hollows, lightly), never to black
    assert 0.5 < ratio < 0.99, ratio
    np.testing.assert_array_equal(shaded[..., 3], sharp[..., 3])


def test_occlusion_and_edges_work_in_an_orthographic_view(lod_1f2n, tmp_path):
    plain = _render(lod_1f2n, tmp_path, "ortho", "--orthographic")
    shaded = _render(lod_1f2n, tmp_path, "ortho-shaded", "--orthographic", "--ao-radius",
                     "20", ao=True, edges=True)
    assert _brightness(shaded) < 0.9 * _brightness(plain)
    np.testing.assert_array_equal(shaded[..., 3], plain[..., 3])


def test_every_effect_on_transparent_film_keeps_the_silhouette_and_the_empty_film(
        lod_1f2n, tmp_path, sharp):
    image = _render(lod_1f2n, tmp_path, "all", "--ao-radius", "10", "--dof-focus", "400",
                    "--dof-fstop", "0.5", ao=True, edges=True)
    assert np.isfinite(image).all() and 0 <= image.min() and image.max() <= 1
    assert image[0, 0, 3] == 0 and image[-1, -1, 3] == 0  # the corners stay empty
    assert _partial(image) > _partial(sharp)

"""Coarse levels look like their atoms where Auto draws them: against a converged picture
(level 0, every point, 4×4 samples per pixel), the frame Auto draws from coarse levels is as
close as the atoms drawn at one sample per pixel, on a real structure."""

import shutil
import sys
from pathlib import Path

import numpy as np

from molod_addon.core import palette, shading
from molod_addon.core.dataset import Dataset

from blender_scene import Scene, atoms_lod, camera_at, perspective
from conftest import ROOT

sys.path.insert(0, str(ROOT / "bench"))
from image_metrics import near_covered, ssim  # noqa: E402

SIZE = (160, 120)
FOV = np.radians(30)


def _frames(scene, holder, distance, near, far):
    """(converged reference, level 0 at 1 spp, Auto at 1 spp) from `distance` Å above the
    data set's centre, as (colour, stats) pairs."""
    view = camera_at(*distance)
    projection = perspective(FOV, SIZE[0] / SIZE[1], near, far)
    frames = {}
    for name, mode, samples, occlusion in (("reference", "MANUAL", 4, False),
                                           ("atoms", "MANUAL", 1, True),
                                           ("auto", "AUTO", 1, True)):
        holder.molod.lod_mode, holder.molod.render_level = mode, 0.0
        holder.molod.occlusion_culling = occlusion
        scene.scene.molod.supersampling = samples
        frame = scene.render(view, projection, SIZE)
        frames[name] = (frame["colour"], frame["stats"])
    return frames


def test_auto_draws_coarse_levels_as_close_to_the_converged_picture_as_the_atoms(lod_1f2n,
                                                                                 tmp_path):
    """1f2n assembly 1 at 160×120 from 1.5, 2 and 4 times its radius (0.38, 0.28 and 0.14 px
    per Å): Auto blends level 0 into level 1, draws level 1, then level 2; each of its
    pictures is within 0.01 SSIM (near the capsid) of the atoms' at one sample per pixel, for
    under 0.75 of their points (after occlusion culling) where it draws a whole coarse
    level."""
    # a copy of its own, so that the session's other tests find 1f2n as they left it
    lod = Path(shutil.copy(lod_1f2n, tmp_path / lod_1f2n.name))
    dataset = Dataset(lod)
    low, high = dataset.box_min.min(axis=0), dataset.box_max.max(axis=0)
    centre, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    scene = Scene()
    holder = scene.add(lod)
    coarsest = []
    for factor in (1.5, 2, 4):
        distance = factor * radius
        frames = _frames(scene, holder, (centre[2] + distance, centre[0], centre[1]),
                         distance - 1.2 * radius, distance + 1.2 * radius)
        reference = frames["reference"][0]
        score = {name: ssim(colour, reference, near_covered(colour[..., 3], reference[..., 3]))
                 for name, (colour, _) in frames.items() if name != "reference"}
        drawn = {int(level): count
                 for level, count in frames["auto"][1]["points_drawn_per_level"].items()}
        assert score["auto"] >= score["atoms"] - 0.01, (factor, drawn, score)
        coarsest.append(max(drawn))
        if min(drawn) >= 1:  # a whole coarse level: far fewer points
            assert frames["auto"][1]["points_drawn"] < 0.75 * frames["atoms"][1]["points_drawn"]
    assert coarsest == [1, 1, 2]


def test_the_shaders_light_is_the_cpus(tmp_path):
    """core/shading.py says what the impostor shader draws: the middle of one carbon atom
    25 px across, lit face on, has the colour ``shade`` gives its normal (0, 0, 1)."""
    scene = Scene()
    scene.add(atoms_lod(tmp_path / "one.lod", [[0, 0, 0]]))
    size = (200, 160)
    frame = scene.render(camera_at(20.0), perspective(np.radians(30), 1.25, 0.5, 100), size)
    word = palette.element_colours(["C"])[0]
    carbon = np.array([(word >> shift) & 0xFF for shift in (0, 8, 16)]) / 255.0
    expected = shading.shade(carbon, np.array([0.0, 0.0, 1.0]), atom_px=25.0)
    np.testing.assert_allclose(frame["colour"][80, 100, :3], expected, atol=2e-3)

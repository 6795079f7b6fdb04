"""Temporal stability of the LOD modes (issue 16), on real pixels (MOLOD engine, llvmpipe):
1f2n assembly 1 (283,800 atoms) along a dolly from the full view to a close view and an
orbit, each frame rendered at level 0 and in Auto and Distance. The image change of a pair
of consecutive frames is the mean absolute RGBA difference over the pixels; popping is the
LOD mode's change minus level 0's change for the same pair (what the camera motion itself
causes). Level switches must stay under the motion's own change.

The path is the issue's 120-frame dolly (600 → 250 Å from the centre, geometric) and
120-frame orbit (360° at 450 Å), sampled at 8× the frame rate in three short windows: at
256×144 the atoms are 1–3 px across, and one frame of the 120-frame path moves their
highlights so far (level 0's change 0.022–0.086, 1 − SSIM 0.12–0.55) that even a hard
switch from level 0 to level 2 stays under it (excess 0.012 against 0.030). At an eighth of
the step the dolly changes 0.005–0.014 a frame (the orbit 0.034), a hard switch from level 0
to 1 adds 3.9–4.4 times that on the dolly (0.31 on the orbit), and an unblended switch of the
pages reaching level 0 adds 0.53 of it.
"""

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from molod_addon.core.lod import LodSettings
from molod_addon.core.selection import select_pages

from blender_scene import Scene, look_at, perspective

SIZE = (256, 144)
PROJECTION = perspective(np.radians(40), SIZE[0] / SIZE[1], 10, 2000)
FULL, CLOSE, ORBIT_RADIUS, FRAMES = 600.0, 250.0, 450.0, 120  # Å, Å, Å, frames of the path
SUBSTEP = 1 / 8  # of a frame of the 120-frame path
UP = (0.0, 1.0, 0.0)  # the camera's up along the path
#: Windows of the path: (name, first frame of the 120, frames rendered). The dolly's far
#: window has Auto blending pages from level 2 to 1 and Distance's band over the sides; the
#: near one Auto's first pages reaching level 0; the orbit Auto's levels 1 and 2 turning.
WINDOWS = (("dolly far", 20, 10), ("dolly near", 97, 10), ("orbit", 0, 10))
#: Auto at 4 px, as a user chasing speed would set it: at the default 1 px and 256×144 Auto
#: keeps level 0 on what is seen of 1f2n (a few hidden back pages at level 1), so there is
#: nothing to pop.
MODES = {"level 0": dict(lod_mode="MANUAL", render_level=0.0),
         "auto": dict(lod_mode="AUTO", error_pixels=4.0),
         "distance": dict(lod_mode="DISTANCE", distance_threshold=500.0,
                          distance_tolerance=100.0)}
#: Popping of a pair may be at most this fraction of level 0's change of the pair. The
#: issue's bar is 1 (under the motion's own change); blended, Auto measures at most −0.35
#: and Distance at most 0.00 here (a coarse level changes less under motion than level 0).
#: A quarter is still far above that and catches what the issue's bar lets through: Auto
#: without its blends (0.53 where its first pages reach level 0) and a hard switch of the
#: whole orbit from level 0 to 1 (0.31).
EXCESS_FRACTION = 0.25


def _views(centre, name, first, count):
    t = first + SUBSTEP * np.arange(count)  # in frames of the 120-frame path
    if name.startswith("dolly"):
        distance = FULL * (CLOSE / FULL) ** (t / (FRAMES - 1))
        return [look_at(centre + [0, 0, d], centre, UP) for d in distance]
    angle = 2 * np.pi * t / FRAMES
    return [look_at(centre + ORBIT_RADIUS * np.array([np.sin(a), 0, np.cos(a)]), centre, UP)
            for a in angle]


def _change(frames):
    """Mean absolute RGBA difference of each pair of consecutive frames."""
    return np.array([np.abs(b["colour"].astype(np.float64) - a["colour"]).mean()
                     for a, b in zip(frames, frames[1:])])


@pytest.fixture(scope="module")
def paths(lod_1f2n):
    """Per window: its views, and per mode the frames (colour, stats) along it."""
    dataset = Dataset(lod_1f2n)
    centre = (dataset.box_min.min(0) + dataset.box_max.max(0)) / 2
    scene = Scene()
    holder = scene.add(lod_1f2n)
    result = {}
    for name, first, count in WINDOWS:
        views = _views(centre, name, first, count)
        frames = {}
        for mode, settings in MODES.items():
            for key, value in settings.items():
                setattr(holder.molod, key, value)
            frames[mode] = [{key: frame[key] for key in ("colour", "stats")}
                            for frame in (scene.render(v, PROJECTION, SIZE) for v in views)]
        result[name] = views, frames
    return result


@pytest.mark.parametrize("mode", ["auto", "distance"])
@pytest.mark.parametrize("window", [w[0] for w in WINDOWS])
def test_level_switches_change_a_frame_less_than_the_camera_motion(paths, window, mode):
    _, frames = paths[window]
    motion = _change(frames["level 0"])
    change = _change(frames[mode])
    excess = change - motion
    report = (f"{window}, {mode}: level 0 {np.round(motion, 4).tolist()}, "
              f"{mode} {np.round(change, 4).tolist()}, excess {np.round(excess, 4).tolist()}")
    print(report)
    assert (motion > 0).all(), report  # the camera moves every frame
    assert (excess < motion).all(), report  # the bar, pair by pair
    assert (excess <= EXCESS_FRACTION * motion).all(), report


def test_auto_blends_and_distance_coarsens_along_the_path(paths, lod_1f2n):
    """The stability above is not that of level 0 drawn throughout: Auto draws levels 0–2
    with pages mid-blend whose blends move with the camera, and Distance draws level 1."""
    dataset = Dataset(lod_1f2n)
    auto = LodSettings(mode="AUTO", error_pixels=MODES["auto"]["error_pixels"])
    levels_drawn = set()
    for window, (views, frames) in paths.items():
        for frame in frames["auto"]:
            levels_drawn |= {int(level) for level in frame["stats"]["points_drawn_per_level"]}
        blends = [select_pages(dataset, auto, view, PROJECTION, SIZE[1]) for view in views]
        fine = [s.fine for s in blends]
        blend = [s.blend for s in blends]
        assert all(((b > 0) & (b < 1)).any() for b in blend), window  # pages mid-blend
        moving = [np.setdiff1d(np.round(b, 6), np.round(a, 6)).size
                  for a, b in zip(blend, blend[1:])]
        assert all(moving), window  # and their blends follow the camera every frame
        assert any((f > 0).any() for f in fine), window
    assert {0, 1, 2} <= levels_drawn
    _, far = paths["dolly far"]
    for near, blended in zip(far["level 0"], far["distance"]):  # the band crosses the sides
        assert (np.abs(blended["colour"] - near["colour"]).max(axis=-1) > 0.02).mean() > 0.01

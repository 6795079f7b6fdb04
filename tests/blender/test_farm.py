"""Renders split across machines, in the bpy wheel (real Blender, background mode, real
renders through the MOLOD engine): a render farm (Flamenco, Deadline, a shell loop over
``blender -b -s S -e E -a``) renders an animation in frame ranges, each in a process of its
own. Every frame must come out as the one process that renders them all draws it: nothing
may carry over from the frames a process rendered before (Frame-rate mode's timer, the page
cache, Auto's blending). Realize makes geometry once, for a frame range, and the workers
render what the .blend holds: a frame outside that range says so."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod
from conftest import ROOT

#: A farm worker: a fresh Python with the bpy module renders frames START..END of a .blend
#: (what ``blender -b scene.blend -s START -e END -a`` does), writing PNGs and printing
#: each frame's statistics and the LOD mode each data set was drawn in.
WORKER = textwrap.dedent('''
    import json, sys
    import bpy
    import molod_addon
    from molod_addon.blender import engine

    blend, output, start, end = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    molod_addon.register()
    bpy.ops.wm.open_mainfile(filepath=blend)
    scene = bpy.context.scene
    scene.render.filepath = output
    scene.frame_start, scene.frame_end = start, end

    def said(scene, *args):
        print("FRAME " + json.dumps({"frame": scene.frame_current,
                                     "stats": engine.last_frame["stats"],
                                     "lod_modes": engine.last_frame.get("lod_modes")}))

    bpy.app.handlers.render_post.append(said)
    bpy.ops.render.render(animation=True)
    molod_addon.unregister()
''')

#: The animation, and how the farm splits it.
FRAMES = (1, 24)
CHUNKS = ((1, 6), (7, 12), (13, 18), (19, 24))


def _render(blend, folder, start, end):
    """Frames `start`..`end` of `blend` rendered by one worker into `folder`: stderr and
    {frame: what it printed}."""
    folder.mkdir(parents=True, exist_ok=True)
    done = subprocess.run([sys.executable, "-c", WORKER, str(blend), str(folder / "f_"),
                           str(start), str(end)], cwd=folder, capture_output=True, text=True,
                          timeout=600, env={"PATH": "/usr/bin:/bin", "HOME": str(folder),
                                            "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, f"render failed:\n{done.stdout}\n{done.stderr}"
    frames = [json.loads(line.removeprefix("FRAME ")) for line in done.stdout.splitlines()
              if line.startswith("FRAME ")]
    assert [f["frame"] for f in frames] == list(range(start, end + 1)), done.stdout
    return done.stderr, {f["frame"]: f for f in frames}


def _pixels(png):
    from PIL import Image

    with Image.open(png) as image:
        return np.asarray(image.convert("RGBA"))


def _save(path):
    import bpy

    path.parent.mkdir(parents=True, exist_ok=True)
    assert bpy.ops.wm.save_as_mainfile(filepath=str(path)) == {"FINISHED"}


def _camera_animation(scene, holders):
    """Frame `holders` with the scene camera, then key a flight from 4 times that distance
    (frame 1) to 0.6 times it (frame 24): the levels change, and pages blend on the way."""
    import bpy

    for obj in bpy.data.objects:
        obj.select_set(obj in holders)
    bpy.context.view_layer.objects.active = holders[0]
    assert bpy.ops.molod.camera_frame_selected() == {"FINISHED"}
    camera = scene.camera
    camera.data.clip_end *= 8  # (framing set it for the framed distance)
    framed = np.array(camera.location)
    centre = np.mean([np.array(h.matrix_world.translation) for h in holders], axis=0)
    for frame, factor in ((FRAMES[0], 4.0), (FRAMES[1], 0.6)):
        camera.location = (centre + factor * (framed - centre)).tolist()
        camera.keyframe_insert("location", frame=frame)
    scene.frame_start, scene.frame_end = FRAMES


@pytest.fixture(scope="module")
def farm(lod_1f2n, lod_1f2n_flat, tmp_path_factory):
    """1f2n (283,800 atoms) three times side by side: flattened (64 pages) in Auto with a
    GPU budget too small for every page in view (the page cache evicts), instanced in
    Frame-rate mode at a target llvmpipe cannot reach, and instanced as the Gaussian
    surface; a 24-frame camera flight towards them, rendered
    at 96×64 by one process and by four of 6 frames."""
    import bpy

    folder = tmp_path_factory.mktemp("farm")
    scene = Scene()
    render = scene.scene.render
    render.resolution_x, render.resolution_y, render.resolution_percentage = 96, 64, 100
    render.film_transparent = False
    holders = []
    for name, lod, x, settings in (
            ("auto", lod_1f2n_flat, -1.6, {"lod_mode": "AUTO", "gpu_budget_mb": 2.0}),
            ("framerate", lod_1f2n, 1.6, {"lod_mode": "FRAMERATE", "target_fps": 240.0}),
            ("surface", lod_1f2n, 4.8, {"style": "SURFACE"})):
        holder = scene.add(lod, scale=0.01, location=(x, 0, 0), **settings)
        holder.name = name
        holders.append(holder)
    camera = scene.scene.camera
    camera.location = (0.0, -10.0, 0.0)
    camera.rotation_euler = (np.pi / 2, 0.0, 0.0)
    _camera_animation(scene.scene, holders)
    blend = folder / "scene.blend"
    _save(blend)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    one = _render(blend, folder / "one", *FRAMES)
    split = [_render(blend, folder / f"part{start}", start, end) for start, end in CHUNKS]
    return folder, one, split


def _png(folder, frame):
    return folder / f"f_{frame:04d}.png"


def test_a_farm_of_four_processes_renders_the_frames_one_process_renders(farm):
    folder, (_, one), split = farm
    drawn = {frame: printed["stats"]["points_drawn_per_level"] for frame, printed in one.items()}
    # the flight changes the levels, and some frames blend between two
    assert drawn[1] != drawn[24] and len({json.dumps(d) for d in drawn.values()}) > 4
    assert any(len(levels) > 1 for levels in drawn.values())
    # the page cache of the Auto data set evicts: its budget holds fewer pages than are seen
    assert any(printed["stats"]["items"][0]["pages_overflow"] for printed in one.values())
    assert all(printed["stats"]["items"][2]["points_drawn"] for printed in one.values())
    different = []
    for (start, end), (_, frames) in zip(CHUNKS, split):
        for frame in range(start, end + 1):
            same_stats = (frames[frame]["stats"]["points_drawn_per_level"] == drawn[frame])
            same_pixels = np.array_equal(_pixels(_png(folder / "one", frame)),
                                         _pixels(_png(folder / f"part{start}", frame)))
            if not (same_stats and same_pixels):
                different.append(frame)
    assert not different, f"frames {different} differ between one process and four"


def test_a_render_says_once_that_frame_rate_mode_was_drawn_in_auto(farm):
    _, (stderr, one), split = farm
    line = ("molod: warning: framerate is in Frame-rate mode, which a render cannot reproduce (it "
            "adapts to the machine's speed): renders draw it in Auto mode (1 px)")
    for text, frames in [(stderr, one)] + split:
        assert text.splitlines().count(line) == 1, text
        assert all(printed["lod_modes"] == {"auto": "AUTO", "framerate": "AUTO",
                                            "surface": "AUTO"}
                   for printed in frames.values())


def test_a_worker_given_frames_realize_was_not_made_for_says_so_once(tmp_path, capfd):
    import bpy

    cloud = np.random.default_rng(0).normal(scale=30.0, size=(5000, 3))
    scene = Scene()
    holder = scene.add(atoms_lod(tmp_path / "cloud.lod", cloud, max_atoms_per_page=500),
                       scale=0.01)
    render = scene.scene.render
    render.resolution_x, render.resolution_y, render.resolution_percentage = 96, 64, 100
    _camera_animation(scene.scene, [holder])
    scene.scene.frame_end = 12  # realized for the first half of the flight
    assert bpy.ops.molod.realize(frames="RANGE") == {"FINISHED"}
    assert bpy.data.objects["cloud (realized)"]["molod_realized_frames"].to_list() == [1, 12]
    blend = tmp_path / "realized.blend"
    _save(blend)
    line = ("molod: warning: cloud (realized) holds what the camera needed at frames 1–12: "
            "other frames show the same points (Realize again over every frame rendered)")
    scene.scene.frame_set(12)
    capfd.readouterr()
    bpy.ops.render.render()
    assert line not in capfd.readouterr().err.splitlines()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    outside, _ = _render(blend, tmp_path / "outside", 11, 14)
    assert outside.splitlines().count(line) == 1, outside

"""
Benchmark of the viewport path on a GPU: frames per second of
:func:`molod_addon.blender.viewport.draw_scene` (what a 3D view draws on each redraw) for 1sva
assembly 1, 1M4X assembly 1 and the 64-copy lattice of 1M4X (4×4×4 Empties, 1.04·10⁹ atoms),
each in the spheres and the surface style, from the full view of ``python -m molod_addon
render --view full``.

Each scene is drawn ``--warm`` frames (uploads, shader compiles), then ``--frames`` frames of
the same view, each ended by a one-pixel readback so that the time is the GPU's as well as
the CPU's (a frame's own readbacks are ``gpu_waits``). Per scene: frames per second (frames
over their wall time), the median frame's wall time, plan_ms (CPU time from the camera to the
last draw submitted, less the CPU time inside the ``gpu`` calls: the frame rate's ceiling set
by the CPU) and gpu_waits, points drawn. The spheres also with occlusion culling off: its
depth bands and slices cost CPU time each (on llvmpipe one 1M4X's plan_ms is 7.2 ms with
them, 3.2 ms without, ``docs/benchmarks.md``), and only a GPU says what they save it.
Writes ``gpu.csv`` to ``--out`` with the renderer's GPU (``gpu.platform``) in each row.

Run with ``make bench-gpu`` on a machine with a GPU (1920×1080); ``--quick`` (160×90, a few
frames) checks the benchmark on llvmpipe, where the figures say nothing of a GPU.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import built_lod, write_csv  # noqa: E402

#: (scene name, structure file, lattice N).
SCENES = [("1sva", "1sva.cif.gz", 1), ("1M4X", "1M4X.cif", 1), ("1M4X 4x4x4", "1M4X.cif", 4)]
STYLES = ("SPHERES", "SURFACE")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--size", default="1920x1080", help="WIDTHxHEIGHT")
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--warm", type=int, default=3)
    parser.add_argument("--quick", action="store_true",
                        help="160x90, 2 warm and 3 timed frames: checks the benchmark runs")
    args = parser.parse_args()
    if args.quick:
        args.size, args.frames, args.warm = "160x90", 3, 2
    size = tuple(int(n) for n in args.size.split("x"))
    args.out.mkdir(parents=True, exist_ok=True)
    cache = ROOT / "build" / "bench" / "gpu"
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, source, grid in SCENES:
        lod = built_lod(cache, f"{source.split('.')[0]}-assembly1.lod", source, "1")
        camera = _full_view(lod, grid, size, cache)
        for style, occlusion in [(style, True) for style in STYLES] + [("SPHERES", False)]:
            row = dict(scene=name, style=style.lower(), occlusion=occlusion, width=size[0],
                       height=size[1],
                       **_frames(lod, grid, camera, size, style, occlusion, args))
            print(f"bench: {row}", file=sys.stderr)
            rows.append(row)
            write_csv(args.out / "gpu.csv", rows)  # (each row as it comes: a run cut short
                                                   # keeps what it measured)


def _full_view(lod, grid, size, cache):
    """The view and projection of ``render --view full`` of `lod` in a `grid`³ lattice."""
    with tempfile.TemporaryDirectory() as scratch:
        stats = Path(scratch) / "stats.json"
        subprocess.run([sys.executable, "-m", "molod_addon", "render", lod, "-o",
                        Path(scratch) / "frame.png", "--grid", str(grid), "--width",
                        str(size[0]), "--height", str(size[1]), "--view", "full",
                        "--stats", stats], check=True, capture_output=True)
        camera = json.loads(stats.read_text())["camera"]
    return np.array(camera["view"]), np.array(camera["projection"])


def _frames(lod, grid, camera, size, style, occlusion, args):
    """Draw the scene as the 3D view does, `args.warm` then `args.frames` times."""
    import bpy
    import gpu

    from blender_scene import Scene
    from molod_addon.blender import viewport
    from molod_addon.core.dataset import Dataset
    from molod_addon.core.placement import lattice_offsets
    from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE

    scene = Scene()
    low, high = Dataset(lod).atom_bounds()
    for offset in lattice_offsets(grid, low, high):
        scene.add(lod, scale=SCALE, location=tuple(np.asarray(offset) * SCALE), style=style,
                  occlusion_culling=occlusion)
    view, projection = camera
    scene.render(view, projection, (8, 8))  # starts the GPU in background mode
    offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
    walls, plans, waits = [], [], []
    try:
        with offscreen.bind():
            framebuffer = gpu.state.active_framebuffer_get()
            depsgraph = bpy.context.evaluated_depsgraph_get()
            for frame in range(args.warm + args.frames):
                framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
                started = time.perf_counter()
                stats = viewport.draw_scene(depsgraph, view, projection, size, framebuffer)
                framebuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")  # waits for the frame
                if frame >= args.warm:
                    walls.append(time.perf_counter() - started)
                    plans.append(stats.plan_ms)
                    waits.append(stats.gpu_waits)
    finally:
        offscreen.free()
    return dict(atoms=stats.points_total, gpu=gpu.platform.renderer_get(),
                fps=len(walls) / sum(walls), frame_ms=1000 * statistics.median(walls),
                plan_ms=statistics.median(plans), gpu_waits=max(waits),
                points_drawn=stats.points_drawn, draw_calls=stats.draw_calls,
                records=stats.records)


if __name__ == "__main__":
    main()

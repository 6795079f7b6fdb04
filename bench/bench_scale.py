"""
Benchmark of scale: instanced against flattened assemblies, and lattices of copies up to a
billion atoms.

1. Builds of 1sva assembly 1 (60 copies, 958,980 atoms) and 1M4X assembly 1 (1,680 copies,
   16,284,240 atoms), instanced (the default) and flattened (``--flatten``): wall time and
   peak memory of ``python -m preprocess build --jobs 2``, ``.lod`` size, and the time and
   memory of opening it as the renderer does (:class:`~molod_addon.core.dataset.Dataset`, in
   a fresh interpreter).
2. Renders of both files through ``python -m molod_addon render`` from the same camera (the
   flattened file's full and close views): frame time (the warm frame's), points
   drawn, GPU bytes, peak memory, and the instanced image against the flattened one (SSIM,
   silhouette IoU, mean depth difference in Å).
3. A lattice of N × N × N Empties of instanced 1M4X (``--grid N``, N = 1, 2, 4: up to
   1,042,191,360 atoms) at 480×270: frame time, points drawn, GPU bytes and peak memory in
   a full view of every copy, a view from inside the lattice and a close view of one
   capsid.
4. Culling in those three views of the 64-copy lattice (their cameras from part 3): the time
   of finding each Empty's pages in view through the hierarchy of page boxes
   (:class:`~molod_addon.core.frustum.BoxHierarchy`) against testing every page box, and the
   boxes each tests, summed over the 64 Empties (107,520 pages).

Writes ``scale_builds.csv``, ``scale_renders.csv``, ``scale_lattice.csv``,
``scale_culling.csv`` and ``scale.png`` to ``--out``; builds are cached in
``build/bench/scale``. Run with ``make bench-scale`` (``--parts`` runs some of the four).
Frame times on this shared machine (Mesa llvmpipe, 2 cores) are noisy: compare within one
run; points drawn and memory are the costs to read.
"""

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_preprocess import measure  # noqa: E402
from bench_scenes import DATA, read_csv, write_csv  # noqa: E402
from image_metrics import compare  # noqa: E402
from preprocess import __version__  # noqa: E402
from references import reference_camera  # noqa: E402

ASSEMBLIES = [("1sva", "1sva.cif.gz"), ("1M4X", "1M4X.cif")]
SIZE = (960, 540)
#: The lattices' images: at 960×540 a frame of 64 copies takes some 20 minutes on llvmpipe.
LATTICE_SIZE = (480, 270)
GRIDS = (1, 2, 4)
PARTS = ("builds", "renders", "lattice", "culling")

# Opening a .lod as the renderer does, in a fresh interpreter: seconds and resident MB.
OPEN_SNIPPET = """
import json, sys, time, psutil
sys.path.insert(0, %r)
from molod_addon.core.dataset import Dataset
start = time.perf_counter()
dataset = Dataset(sys.argv[1])
elapsed = time.perf_counter() - start
print(json.dumps({"open_s": elapsed, "rss_mb": psutil.Process().memory_info().rss / 1e6,
                  "pages": dataset.n_pages}))
""" % str(ROOT)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--parts", default=",".join(PARTS),
                        help=f"which to run, of {', '.join(PARTS)} (builds are reused)")
    parser.add_argument("--chart-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    parts = args.parts.split(",")
    if not args.chart_only:
        cache = ROOT / "build" / "bench" / "scale"
        cache.mkdir(parents=True, exist_ok=True)
        files = {}
        builds = []
        for name, source in ASSEMBLIES:
            for kind in ("instanced", "flattened"):
                path, row = _build(cache, name, source, kind)
                files[name, kind] = path
                builds.append(row)
        if "builds" in parts:
            write_csv(args.out / "scale_builds.csv", builds)
        if "renders" in parts:
            write_csv(args.out / "scale_renders.csv", [
                row for name, _ in ASSEMBLIES for row in _renders(
                    cache, name, files[name, "instanced"], files[name, "flattened"])])
        if "lattice" in parts:
            write_csv(args.out / "scale_lattice.csv",
                      _lattice(cache, files["1M4X", "instanced"]))
        if "culling" in parts:
            write_csv(args.out / "scale_culling.csv",
                      _culling(cache, files["1M4X", "instanced"]))
    chart(args.out)


def _build(cache, name, source, kind):
    """Build (or reuse, when built by this preprocess version) one file; its row."""
    path = cache / f"{name}-assembly1-{kind}.lod"
    log = path.with_suffix(".json")
    if path.is_file() and log.is_file() and json.loads(log.read_text())["version"] == __version__:
        row = json.loads(log.read_text())["row"]
    else:
        command = [sys.executable, "-m", "preprocess", "build", DATA / source, "--assembly",
                   "1", "-o", path, "--jobs", "2", *(["--flatten"] if kind == "flattened" else [])]
        done = measure(command)
        row = {"structure": name, "kind": kind, "build_s": done["wall_s"],
               "build_peak_mb": done["peak_pss_tree_mb"], "lod_mb": path.stat().st_size / 1e6}
        log.write_text(json.dumps({"version": __version__, "row": row}))
    opened = [json.loads(subprocess.run([sys.executable, "-c", OPEN_SNIPPET, str(path)],
                                        capture_output=True, text=True, check=True).stdout)
              for _ in range(3)]
    row = dict(row, open_s=statistics.median(o["open_s"] for o in opened),
               open_rss_mb=statistics.median(o["rss_mb"] for o in opened),
               pages=opened[0]["pages"])
    print(f"bench: {row}", file=sys.stderr)
    return path, row


def _render_row(path, stem, options):
    """Render `path` with `options` twice in one process: the warm frame's time (the cold
    one's too), the last frame's statistics and the peak memory."""
    command = [sys.executable, "-m", "molod_addon", "render", path, "-o", f"{stem}.png",
               "--stats", f"{stem}.json", "--depth-out", f"{stem}.npy", "--transparent",
               "--colour", "chain", "--repeat", "2", *options]
    done = measure(command)
    stats = json.loads(Path(f"{stem}.json").read_text())
    row = {"frame_ms": stats["frame_ms_all"][1],
           "cold_frame_ms": stats["frame_ms_all"][0], "points_total": stats["points_total"],
           "points_drawn": stats["points_drawn"], "pages_visible": stats["pages_visible"],
           "gpu_mb": stats["gpu_bytes"] / 1e6,
           "peak_mb": done["peak_rss_main_mb"]}
    return row, stats


def _renders(cache, name, instanced, flattened):
    """Both files from the flattened file's full and close cameras, at level 0 and Auto."""
    rows = []
    for view in ("full", "close"):
        camera = reference_camera(flattened, view, SIZE, cache)
        for lod in ("0", "auto"):
            pictures = {}
            for kind, path in (("flattened", flattened), ("instanced", instanced)):
                stem = cache / f"{name}-{view}-{lod}-{kind}"
                row, _ = _render_row(path, stem, ["--camera-from", camera, "--lod", lod])
                pictures[kind] = _picture(stem)
                rows.append({"structure": name, "view": view, "lod": lod, "kind": kind, **row})
            (image, depth), (reference, reference_depth) = (pictures["instanced"],
                                                            pictures["flattened"])
            scores = compare(image, reference, depth, reference_depth)
            rows[-1].update({f"{key}_vs_flattened": value for key, value in scores.items()})
            print(f"bench: {rows[-2]}\nbench: {rows[-1]}", file=sys.stderr)
    return rows


def _picture(stem):
    import matplotlib.image

    image = matplotlib.image.imread(f"{stem}.png")[::-1].astype(np.float64)
    return image, np.load(f"{stem}.npy")


def _lattice(cache, instanced):
    """Instanced 1M4X in lattices of 1, 8 and 64 copies: full, inside and close views."""
    rows = []
    low, high = (np.array(v) for v in json.loads(subprocess.run(
        [sys.executable, "-m", "preprocess", "info", instanced, "--json"], capture_output=True,
        text=True, check=True).stdout)["bounds"].values())
    for grid in GRIDS:
        views = {"full": ["--view", "full"], "close": ["--view", "close"]}
        if grid > 1:
            views["inside"] = ["--camera-from", _inside_camera(cache, grid, low, high)]
        for view, options in views.items():
            stem = cache / f"lattice-{grid}-{view}"
            row, stats = _render_row(instanced, stem, [
                "--grid", str(grid), "--width", str(LATTICE_SIZE[0]),
                "--height", str(LATTICE_SIZE[1]), *options])
            row = {"grid": grid, "copies": grid ** 3, "view": view, **row,
                   "points_drawn_per_level": json.dumps(stats["points_drawn_per_level"])}
            print(f"bench: {row}", file=sys.stderr)
            rows.append(row)
    return rows


def _culling(cache, instanced, grid=4, repeats=7):
    """Pages in view of each Empty of the `grid`³ lattice, through the hierarchy and box by
    box, from the cameras of :func:`_lattice`'s renders: median milliseconds over
    `repeats`, boxes tested and pages found, summed over the Empties."""
    import time

    from molod_addon.core.dataset import Dataset
    from molod_addon.core.frustum import boxes_visible
    from molod_addon.core.placement import lattice_offsets
    from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE

    dataset = Dataset(instanced)
    low, high = dataset.atom_bounds()
    models = []
    for offset in lattice_offsets(grid, low, high):
        model = np.diag([SCALE, SCALE, SCALE, 1.0])
        model[:3, 3] = offset * SCALE
        models.append(model)
    dataset.hierarchy  # built once when the data set is first drawn: not timed here
    rows = []
    for view in ("full", "inside", "close"):
        camera = json.loads((cache / f"lattice-{grid}-{view}.json").read_text())["camera"]
        clips = [np.array(camera["projection"]) @ np.array(camera["view"]) @ model
                 for model in models]
        for method in ("hierarchy", "every box"):
            times = []
            for _ in range(repeats):
                started = time.perf_counter()
                if method == "hierarchy":
                    found = [dataset.hierarchy.visible(clip) for clip in clips]
                else:
                    found = [np.flatnonzero(boxes_visible(dataset.box_min, dataset.box_max,
                                                          clip)) for clip in clips]
                times.append(time.perf_counter() - started)
            tested = (sum(_tested(dataset.hierarchy, clip) for clip in clips)
                      if method == "hierarchy" else dataset.n_pages * len(clips))
            rows.append({"view": view, "method": method, "empties": len(clips),
                         "pages": dataset.n_pages * len(clips),
                         "pages_in_view": sum(len(f) for f in found), "boxes_tested": tested,
                         "culling_ms": 1000 * statistics.median(times)})
            print(f"bench: {rows[-1]}", file=sys.stderr)
    return rows


def _tested(hierarchy, clip):
    hierarchy.visible(clip)
    return hierarchy.tested


def _inside_camera(cache, grid, low, high):
    """A camera between the lattice's copies, at the middle of its first octant's gap,
    looking along the lattice's diagonal (Blender units; a 60° view)."""
    from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE

    from blender_scene import look_at, perspective

    spacing = high - low
    eye = (low + spacing * (grid / 2)) * SCALE  # the lattice's centre, where 8 copies meet
    target = eye + spacing * SCALE
    view = look_at(eye, target, up=(0.0, 1.0, 0.0))
    far = float(np.linalg.norm(spacing) * grid * SCALE)
    path = cache / f"lattice-{grid}-inside-camera.json"
    path.write_text(json.dumps({"view": view.tolist(), "projection": perspective(
        np.radians(60), LATTICE_SIZE[0] / LATTICE_SIZE[1], 1e-3 * far, far).tolist(),
        "size": list(LATTICE_SIZE)}))
    return path


def chart(out):
    """Frame time and points drawn against atoms in the scene (the lattice), and the builds
    instanced against flattened."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lattice, builds = read_csv(out / "scale_lattice.csv"), read_csv(out / "scale_builds.csv")
    culling = read_csv(out / "scale_culling.csv")
    figure, (ax_time, ax_build, ax_cull) = plt.subplots(
        1, 3, figsize=(17, 4.5), gridspec_kw={"width_ratios": [1.2, 1.2, 0.8]})
    for view, marker in (("full", "o"), ("inside", "s"), ("close", "^")):
        rows = [r for r in lattice if r["view"] == view]
        atoms = [float(r["points_total"]) for r in rows]
        ax_time.loglog(atoms, [float(r["frame_ms"]) / 1000 for r in rows], marker=marker,
                       label=f"{view}: frame time (s)")
        ax_time.loglog(atoms, [float(r["points_drawn"]) / 1e7 for r in rows], marker=marker,
                       linestyle=":", label=f"{view}: points drawn / 10⁷")
    ax_time.set(xlabel="atoms in the scene", title="1M4X assembly 1, instanced, in lattices\n"
                "of 1, 8 and 64 copies (llvmpipe, 480×270)")
    ax_time.legend(fontsize=8)
    labels = [f"{r['structure']}\n{r['kind']}" for r in builds]
    x = np.arange(len(builds))
    for offset, key, name in ((-0.27, "build_s", "build (s)"),
                              (0, "build_peak_mb", "build peak (MB / 10)"),
                              (0.27, "lod_mb", ".lod (MB / 10)")):
        scale = 1 if key == "build_s" else 10
        ax_build.bar(x + offset, [float(r[key]) / scale for r in builds], 0.27, label=name)
    ax_build.set_yscale("log")
    ax_build.set_xticks(x, labels)
    ax_build.set(title="builds, --jobs 2")
    ax_build.legend(fontsize=8)
    views = ["full", "inside", "close"]
    x = np.arange(len(views))
    for offset, method in ((-0.2, "hierarchy"), (0.2, "every box")):
        rows = {r["view"]: r for r in culling if r["method"] == method}
        bars = ax_cull.bar(x + offset, [float(rows[v]["culling_ms"]) for v in views], 0.4,
                           label=method)
        ax_cull.bar_label(bars, [f"{int(rows[v]['boxes_tested']):,}" for v in views],
                          fontsize=7)
    ax_cull.set_xticks(x, views)
    ax_cull.set(ylabel="ms per frame (labels: boxes tested)",
                title="culling the 64-copy lattice\n(107,520 pages)")
    ax_cull.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(out / "scale.png", dpi=110)


if __name__ == "__main__":
    main()

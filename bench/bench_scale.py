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
3. A lattice of N × N × N Empties of instanced 1M4X (``--grid N``, N = 1, 2, 4, 8, 16: up to
   66,700,247,040 atoms) at 256×144 (``--lattice-size``; 1920×1080 is the issue's size, but
   its references take hours on llvmpipe): in the full view of every copy frame time,
   plan_ms, gpu_waits, points drawn and per pixel, draw calls, and SSIM against a converged
   reference (level 0, every point, 4×4 supersampled for N = 1 and 2×2 beyond, where it
   renders within ``--reference-timeout``); for the 64-copy lattice also a view from inside
   it and a close view of one capsid. ``scale_lattice_summary.csv``: the log-log slopes of
   frame time and plan_ms against atoms, and the 64-copy frame over one capsid's.
4. Culling in those three views of the 64-copy lattice (their cameras from part 3): the time
   of finding each Empty's pages in view through the hierarchy of page boxes
   (:class:`~molod_addon.core.frustum.BoxHierarchy`) against testing every page box, and the
   boxes each tests, summed over the 64 Empties (107,520 pages).

5. A crowd of 10 × 10 × 10 PetWorld virions (1.35·10¹⁰ atoms, one instanced file): its full
   view and a view from inside, as the lattices' rows.

6. Blocks of pages (``core/blocks.py``) of 4 to 32 pages against page by page, from the
   cameras of part 3 (one capsid, the 64-copy lattice's full view and the view from
   inside): records planned, points selected, and the CPU time of culling and choosing
   levels.

Writes ``scale_builds.csv``, ``scale_renders.csv``, ``scale_lattice.csv``,
``scale_lattice_summary.csv``, ``scale_culling.csv``, ``scale_crowd.csv``,
``scale_blocks.csv``, ``scale.png`` and ``scale_blocks.png`` to ``--out``; builds are cached
in ``build/bench/scale``. Run with ``make bench-scale`` (``--parts`` runs some of the six).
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
from image_metrics import compare, ssim  # noqa: E402
from preprocess import __version__  # noqa: E402
from references import reference_camera  # noqa: E402

ASSEMBLIES = [("1sva", "1sva.cif.gz"), ("1M4X", "1M4X.cif")]
SIZE = (960, 540)
#: The lattices' images: 1920×1080 is the issue's size, but its converged references (level 0,
#: supersampled) take hours on a 2-core llvmpipe machine, so the default is smaller.
LATTICE_SIZE = (256, 144)
GRIDS = (1, 2, 4, 8, 16)
#: The references' supersampling by N: the issue asks 4×4 for N ≤ 2, but that of N = 2 (8
#: copies, level 0) did not finish in 10 minutes on this shared machine, so 2×2 from N = 2.
REFERENCE_SUPERSAMPLING = {1: 4}
#: Longest a lattice's converged reference may render, s (beyond: no SSIM, and said so).
REFERENCE_TIMEOUT_S = 600
PARTS = ("builds", "renders", "lattice", "culling", "crowd", "blocks")
#: The blocks part's sizes of blocks (0: page by page).
BLOCK_SIZES = (0, 4, 8, 16, 32)
#: The crowd of part 5: PetWorld's virion, N × N × N of it.
VIRION, CROWD_GRID = "petworld-sarscov2.bcif", 10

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
    parser.add_argument("--grids", default=",".join(map(str, GRIDS)),
                        help="the lattices' N (N×N×N copies), comma-separated")
    parser.add_argument("--lattice-size", default="x".join(map(str, LATTICE_SIZE)),
                        help="the lattices' image size, WIDTHxHEIGHT (the issue asks 1920x1080)")
    parser.add_argument("--reference-timeout", type=float, default=REFERENCE_TIMEOUT_S,
                        help="longest a lattice's converged reference may render, s")
    parser.add_argument("--chart-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    parts = args.parts.split(",")
    if not args.chart_only:
        cache = ROOT / "build" / "bench" / "scale"
        cache.mkdir(parents=True, exist_ok=True)
        files = {}
        builds = []
        # the lattice and culling parts need only instanced 1M4X (the flattened one takes
        # half an hour to build)
        wanted = ({(name, kind) for name, _ in ASSEMBLIES for kind in ("instanced", "flattened")}
                  if {"builds", "renders"} & set(parts) else {("1M4X", "instanced")})
        for name, source in ASSEMBLIES:
            for kind in ("instanced", "flattened"):
                if (name, kind) not in wanted:
                    continue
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
            rows = _lattice(cache, files["1M4X", "instanced"],
                            [int(n) for n in args.grids.split(",")],
                            tuple(int(n) for n in args.lattice_size.split("x")),
                            args.reference_timeout)
            write_csv(args.out / "scale_lattice.csv", rows)
            write_csv(args.out / "scale_lattice_summary.csv", [_lattice_summary(rows)])
        if "culling" in parts:
            write_csv(args.out / "scale_culling.csv",
                      _culling(cache, files["1M4X", "instanced"]))
        if "crowd" in parts:
            virion, _ = _build(cache, "virion", VIRION, "instanced")
            write_csv(args.out / "scale_crowd.csv", _crowd(
                cache, virion, tuple(int(n) for n in args.lattice_size.split("x"))))
        if "blocks" in parts:
            write_csv(args.out / "scale_blocks.csv", _block_sizes(
                cache, files["1M4X", "instanced"]))
    chart(args.out)
    if (args.out / "scale_blocks.csv").is_file():
        _blocks_chart(args.out)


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


def _render_row(path, stem, options, repeat=2):
    """Render `path` with `options` `repeat` times in one process: the warm frames' median
    time (the cold one's too), their median plan_ms, the last frame's statistics and the
    peak memory."""
    command = [sys.executable, "-m", "molod_addon", "render", path, "-o", f"{stem}.png",
               "--stats", f"{stem}.json", "--depth-out", f"{stem}.npy", "--transparent",
               "--colour", "chain", "--repeat", str(repeat), *options]
    done = measure(command)
    stats = json.loads(Path(f"{stem}.json").read_text())
    row = {"frame_ms": statistics.median(stats["frame_ms_all"][1:]),
           "cold_frame_ms": stats["frame_ms_all"][0],
           "plan_ms": statistics.median(stats["plan_ms_all"][1:]),
           "gpu_waits": stats["gpu_waits"], "draw_calls": stats["draw_calls"],
           "points_total": stats["points_total"],
           "points_drawn": stats["points_drawn"], "pages_visible": stats["pages_visible"],
           "records": stats["records"], "occlusion_passes": stats["occlusion_passes"],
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


def _lattice(cache, instanced, grids=GRIDS, size=LATTICE_SIZE,
             reference_timeout=REFERENCE_TIMEOUT_S):
    """Instanced 1M4X in lattices of N³ copies (N in `grids`) at `size`: the full view of
    every copy (and, for the 64-copy lattice, a view from inside it and a close view of one
    capsid). Each row: frame time (the warm frame's), plan_ms, gpu_waits, points drawn and
    per pixel, draw calls, and the SSIM of the full view against a converged reference
    (:func:`_reference`)."""
    rows = []
    low, high = (np.array(v) for v in json.loads(subprocess.run(
        [sys.executable, "-m", "preprocess", "info", instanced, "--json"], capture_output=True,
        text=True, check=True).stdout)["bounds"].values())
    for grid in grids:
        views = {"full": ["--view", "full"]}
        if grid == 4:
            views["inside"] = ["--camera-from", _inside_camera(cache, grid, low, high, size)]
            views["close"] = ["--view", "close"]
        for view, options in views.items():
            stem = cache / f"lattice-{grid}-{view}"
            row, stats = _render_row(instanced, stem, [
                "--grid", str(grid), "--width", str(size[0]), "--height", str(size[1]),
                *options], repeat=3)
            row = {"grid": grid, "copies": grid ** 3, "view": view, "width": size[0],
                   "height": size[1], **row,
                   "points_per_pixel": row["points_drawn"] / (size[0] * size[1]),
                   "points_drawn_per_level": json.dumps(stats["points_drawn_per_level"])}
            if view == "full":
                row.update(_reference(instanced, grid, stem, reference_timeout))
            print(f"bench: {row}", file=sys.stderr)
            rows.append(row)
    return rows


def _crowd(cache, virion, size, grid=CROWD_GRID):
    """A crowd of `grid`³ virions (Empties of the one instanced file, as Blender's own
    instancing places them too) at `size`: the full view and a view from inside it, each
    row as a lattice's."""
    rows = []
    low, high = (np.array(v) for v in json.loads(subprocess.run(
        [sys.executable, "-m", "preprocess", "info", virion, "--json"], capture_output=True,
        text=True, check=True).stdout)["bounds"].values())
    views = {"full": ["--view", "full"],
             "inside": ["--camera-from",
                        _inside_camera(cache, grid, low, high, size, name="crowd")]}
    for view, options in views.items():
        stem = cache / f"crowd-{grid}-{view}"
        row, stats = _render_row(virion, stem, [
            "--grid", str(grid), "--width", str(size[0]), "--height", str(size[1]),
            *options], repeat=3)
        row = {"virions": grid ** 3, "view": view, "width": size[0], "height": size[1], **row,
               "points_per_pixel": row["points_drawn"] / (size[0] * size[1]),
               "points_drawn_per_level": json.dumps(stats["points_drawn_per_level"])}
        print(f"bench: {row}", file=sys.stderr)
        rows.append(row)
    return rows


def _lattice_summary(rows):
    """The log-log slope of the full view's frame time (and plan_ms) against atoms, and the
    64-copy lattice's frame against one capsid's (the issue's goal: at most 3×, at most 8
    points per pixel)."""
    full = {int(row["grid"]): row for row in rows if row["view"] == "full"}
    atoms = np.log([float(full[n]["points_total"]) for n in sorted(full)])
    summary = {"grids": " ".join(map(str, sorted(full)))}
    for key in ("frame_ms", "plan_ms"):
        values = np.log([max(float(full[n][key]), 1e-3) for n in sorted(full)])
        summary[f"{key}_slope"] = float(np.polyfit(atoms, values, 1)[0]) if len(full) > 1 else ""
    if 1 in full and 4 in full:
        summary["frame_64_over_1"] = float(full[4]["frame_ms"]) / float(full[1]["frame_ms"])
        summary["points_per_pixel_64"] = float(full[4]["points_per_pixel"])
    if 4 in full and 16 in full:
        summary["frame_4096_over_64"] = float(full[16]["frame_ms"]) / float(full[4]["frame_ms"])
    return summary


def _reference(instanced, grid, stem, timeout):
    """The SSIM of the frame written at `stem` against level 0, every point on the GPU,
    supersampled as :data:`REFERENCE_SUPERSAMPLING` says, from the same camera; empty where
    that reference takes longer than `timeout` seconds."""
    camera = Path(f"{stem}-camera.json")
    camera.write_text(json.dumps(json.loads(Path(f"{stem}.json").read_text())["camera"]))
    supersampling = REFERENCE_SUPERSAMPLING.get(grid, 2)
    reference = Path(f"{stem}-reference")
    command = [sys.executable, "-m", "molod_addon", "render", instanced, "-o",
               f"{reference}.png", "--stats", f"{reference}.json", "--transparent",
               "--colour", "chain", "--grid", str(grid), "--camera-from", str(camera),
               "--lod", "0", "--supersampling", str(supersampling), "--gpu-budget-mb", "2000"]
    row = {"reference": f"level 0, {supersampling}x{supersampling} supersampled"}
    made, made_stats = Path(f"{reference}.png"), Path(f"{reference}.json")
    if (made.is_file() and made_stats.is_file()
            and made.stat().st_mtime > Path(instanced).stat().st_mtime
            and json.loads(made_stats.read_text())["camera"] == json.loads(camera.read_text())):
        pass  # the same camera and file: the reference of an earlier run
    else:
        try:
            subprocess.run(command, capture_output=True, text=True, check=True,
                           timeout=timeout)
        except subprocess.TimeoutExpired:
            return dict(row, ssim="", reference=row["reference"]
                        + f": not rendered within {timeout:.0f} s")
    import matplotlib.image

    image, expected = (matplotlib.image.imread(f"{path}.png") for path in (stem, reference))
    return dict(row, ssim=ssim(image, expected))


def _culling(cache, instanced, grid=4, repeats=7):
    """Pages in view of each Empty of the `grid`³ lattice, through the hierarchy and box by
    box, from the cameras of :func:`_lattice`'s renders: median milliseconds over
    `repeats`, boxes tested and pages found, summed over the Empties."""
    import time

    from molod_addon.core.dataset import Dataset
    from molod_addon.core.frustum import boxes_visible

    dataset = Dataset(instanced)
    models = _lattice_models(dataset, grid)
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


def _block_sizes(cache, instanced, repeats=7):
    """The frame plan of instanced 1M4X's lattices by blocks of each size of
    :data:`BLOCK_SIZES` (0: page by page), from the cameras of :func:`_lattice`'s renders
    (one capsid's and the 64-copy lattice's full views, the view from inside): records,
    points selected, and the CPU time of culling and choosing levels (``select_copies``,
    median of `repeats`, thread time)."""
    import time

    from molod_addon.core.blocks import page_blocks
    from molod_addon.core.dataset import Dataset
    from molod_addon.core.frame import _placed_origins
    from molod_addon.core.lod import LodSettings
    from molod_addon.core.selection import select_copies

    dataset = Dataset(instanced)
    rows = []
    for grid, view in ((1, "full"), (4, "full"), (4, "inside")):
        camera = json.loads((cache / f"lattice-{grid}-{view}.json").read_text())["camera"]
        model_views = np.array(camera["view"]) @ _lattice_models(dataset, grid)
        projection = np.array(camera["projection"])
        for size in BLOCK_SIZES:
            blocks = page_blocks(dataset, _placed_origins(dataset), size) if size else None
            times = []
            for _ in range(repeats):
                started = time.thread_time()
                selection = select_copies(dataset, LodSettings(), model_views, projection,
                                          camera["size"][1], wholes=True, blocks=blocks)
                times.append(time.thread_time() - started)
            points = (dataset.counts[selection.pages, selection.fine]
                      * selection.pages_of(blocks)).sum()
            rows.append({"grid": grid, "view": view, "block_pages": size,
                         "records": len(selection) + int((selection.whole >= 0).sum()),
                         "block_records": int((selection.block >= 0).sum()),
                         "points_selected": int(points),
                         "select_ms": 1000 * statistics.median(times)})
            print(f"bench: {rows[-1]}", file=sys.stderr)
    return rows


def _blocks_chart(out):
    """Records (the CPU's work) against points selected (the GPU's) by size of block."""
    import csv

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(open(out / "scale_blocks.csv")))
    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for grid, view in sorted({(row["grid"], row["view"]) for row in rows}):
        mine = [row for row in rows if (row["grid"], row["view"]) == (grid, view)]
        records = [int(row["records"]) for row in mine]
        label = f"{int(grid) ** 3} × 1M4X, {view}"
        axes[0].plot([int(row["points_selected"]) / 1e6 for row in mine], records, "o-",
                     label=label)
        for row, count in zip(mine, records):
            axes[0].annotate(row["block_pages"] if int(row["block_pages"]) else "pages",
                             (int(row["points_selected"]) / 1e6, count), fontsize=7)
        axes[1].plot([int(row["block_pages"]) for row in mine],
                     [float(row["select_ms"]) for row in mine], "o-", label=label)
    axes[0].set(xlabel="points selected (millions)", ylabel="records", yscale="log",
                title="CPU's records against GPU's points, by block size")
    axes[1].set(xlabel="pages per block (0: page by page)", ylabel="select_copies, ms",
                yscale="log", title="culling and levels: CPU time (median)")
    for axis in axes:
        axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(out / "scale_blocks.png", dpi=110)


def _lattice_models(dataset, grid):
    """The model matrices (Å to Blender units) of the Empties of ``--grid`` `grid`, as
    ``python -m molod_addon render`` places them: (grid³, 4, 4)."""
    from molod_addon.core.placement import lattice_offsets
    from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE

    models = []
    for offset in lattice_offsets(grid, *dataset.atom_bounds()):
        model = np.diag([SCALE, SCALE, SCALE, 1.0])
        model[:3, 3] = offset * SCALE
        models.append(model)
    return np.array(models)


def _tested(hierarchy, clip):
    hierarchy.visible(clip)
    return hierarchy.tested


def _inside_camera(cache, grid, low, high, size, name="lattice"):
    """A camera between the lattice's copies, at the middle of its first octant's gap,
    looking along the lattice's diagonal (Blender units; a 60° view)."""
    from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE

    from blender_scene import look_at, perspective

    spacing = high - low
    eye = (low + spacing * (grid / 2)) * SCALE  # the lattice's centre, where 8 copies meet
    target = eye + spacing * SCALE
    view = look_at(eye, target, up=(0.0, 1.0, 0.0))
    far = float(np.linalg.norm(spacing) * grid * SCALE)
    path = cache / f"{name}-{grid}-inside-camera.json"
    path.write_text(json.dumps({"view": view.tolist(), "projection": perspective(
        np.radians(60), size[0] / size[1], 1e-3 * far, far).tolist(),
        "size": list(size)}))
    return path


def chart(out):
    """Frame time and points drawn against atoms in the scene (the lattice), the builds
    instanced against flattened, and culling: a panel for each of them whose CSV is in `out`
    (a run of some parts into an empty ``--out`` charts what it ran)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(draw, read_csv(out / name), ratio) for draw, name, ratio in (
        (_lattice_panel, "scale_lattice.csv", 1.2), (_builds_panel, "scale_builds.csv", 1.2),
        (_culling_panel, "scale_culling.csv", 0.8)) if (out / name).is_file()]
    if not panels:
        return
    figure, axes = plt.subplots(1, len(panels), squeeze=False,
                                figsize=(17 * sum(p[2] for p in panels) / 3.2, 4.5),
                                gridspec_kw={"width_ratios": [p[2] for p in panels]})
    for ax, (draw, rows, _) in zip(axes[0], panels):
        draw(ax, rows)
    figure.tight_layout()
    figure.savefig(out / "scale.png", dpi=110)


def _lattice_panel(ax, lattice):
    for view, marker in (("full", "o"), ("inside", "s"), ("close", "^")):
        rows = [r for r in lattice if r["view"] == view]
        atoms = [float(r["points_total"]) for r in rows]
        ax.loglog(atoms, [float(r["frame_ms"]) / 1000 for r in rows], marker=marker,
                  label=f"{view}: frame time (s)")
        ax.loglog(atoms, [float(r["points_drawn"]) / 1e7 for r in rows], marker=marker,
                  linestyle=":", label=f"{view}: points drawn / 10⁷")
        if view == "full" and rows and "plan_ms" in rows[0]:
            ax.loglog(atoms, [float(r["plan_ms"]) / 1000 for r in rows], marker=marker,
                      linestyle="--", label="full: plan_ms (s)")
    size = f"{lattice[0].get('width', 480)}×{lattice[0].get('height', 270)}" if lattice else ""
    copies = ", ".join(sorted({r["copies"] for r in lattice}, key=int))
    ax.set(xlabel="atoms in the scene", title="1M4X assembly 1, instanced, in lattices\n"
           f"of {copies} copies (llvmpipe, {size})")
    ax.legend(fontsize=8)


def _builds_panel(ax, builds):
    labels = [f"{r['structure']}\n{r['kind']}" for r in builds]
    x = np.arange(len(builds))
    for offset, key, name in ((-0.27, "build_s", "build (s)"),
                              (0, "build_peak_mb", "build peak (MB / 10)"),
                              (0.27, "lod_mb", ".lod (MB / 10)")):
        scale = 1 if key == "build_s" else 10
        ax.bar(x + offset, [float(r[key]) / scale for r in builds], 0.27, label=name)
    ax.set_yscale("log")
    ax.set_xticks(x, labels)
    ax.set(title="builds, --jobs 2")
    ax.legend(fontsize=8)


def _culling_panel(ax, culling):
    views = ["full", "inside", "close"]
    x = np.arange(len(views))
    for offset, method in ((-0.2, "hierarchy"), (0.2, "every box")):
        rows = {r["view"]: r for r in culling if r["method"] == method}
        bars = ax.bar(x + offset, [float(rows[v]["culling_ms"]) for v in views], 0.4,
                      label=method)
        ax.bar_label(bars, [f"{int(rows[v]['boxes_tested']):,}" for v in views], fontsize=7)
    ax.set_xticks(x, views)
    ax.set(ylabel="ms per frame (labels: boxes tested)",
           title="culling the 64-copy lattice\n(107,520 pages)")
    ax.legend(fontsize=8)

if __name__ == "__main__":
    main()

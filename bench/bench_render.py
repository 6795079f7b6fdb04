"""
Benchmark of rendering: speed against accuracy for every LOD mode.

For 1sva assembly 1 (958,980 atoms) and 1M4X assembly 1 (16,284,240 atoms), in a full view and
a close view at 1920×1080, renders level 0 with every point drawn (the reference: frustum
culling only), level 0 with occlusion culling, each fixed level, DISTANCE, AUTO (the default)
and AUTO without occlusion culling through ``python -m molod_addon render`` (the MOLOD engine in
the bpy wheel, Mesa llvmpipe) from the reference's exact camera, and measures each image
against the reference: SSIM and PSNR of colour, silhouette IoU and mean depth error in Å. In
the close view, level 0 without any culling checks that culling changes nothing. Frame times
are the median of three warm frames (a static camera: nothing uploaded after the first), so
they compare drawing, not uploading; the first, cold frame is reported too. Colour by chain.
Writes ``render.csv`` and ``render.png`` to ``--out``. Run with ``make bench-render``.
"""

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT / "bench"))

from image_metrics import compare  # noqa: E402

DATA_SETS = [("1sva", "1sva.cif.gz", "1"), ("1M4X", "1M4X.cif", "1")]
FIXED_LEVELS = ["1", "2", "3", "4", "5", "6", "7"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench",
                        help="where the .lod files are built (and reused)")
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--only", help="one data set (1sva or 1M4X)")
    parser.add_argument("--chart-only", action="store_true",
                        help="redraw render.png from the render.csv in --out")
    args = parser.parse_args()
    if args.chart_only:
        chart(read_rows(args.out / "render.csv"), args.out / "render.png")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for name, file, assembly in DATA_SETS:
            if args.only and name != args.only:
                continue
            lod = ensure_lod(args.cache, name, file, assembly)
            for view in ("full", "close"):
                rows += bench_view(lod, name, view, scratch, args.width, args.height)
                write_csv(args.out / "render.csv", rows)
    chart(rows, args.out / "render.png")
    print(f"bench: results in {args.out}", file=sys.stderr)


def ensure_lod(cache, name, file, assembly):
    path = cache / f"{name}-assembly{assembly}.lod"
    if not path.exists():
        if not (DATA / file).is_file():
            sys.exit(f"bench: {DATA / file} is missing")
        run([sys.executable, "-m", "preprocess", "build", DATA / file, "--assembly", assembly,
             "-o", path, "--jobs", "2"])
    return path


def bench_view(lod, name, view, scratch, width, height):
    reference = render(lod, scratch / f"{name}-{view}-0", ["--lod", "0", "--no-occlusion",
                                                         "--view", view,
                                                         "--width", str(width),
                                                         "--height", str(height)])
    camera = ["--camera-from", str(reference["stats_path"])]
    variants = [("level 0 occlusion", ["--lod", "0"])]
    variants += [(f"level {level}", ["--lod", level]) for level in FIXED_LEVELS]
    variants += [("distance", ["--lod", "distance"]), ("auto 1 px", ["--lod", "auto"]),
                 ("auto 2 px", ["--lod", "auto", "--error-pixels", "2"]),
                 ("auto 1 px no occlusion", ["--lod", "auto", "--no-occlusion"])]
    if view == "close":
        variants.append(("level 0 unculled", ["--lod", "0", "--no-cull", "--no-occlusion"]))
    rows = [row_of(name, view, "level 0", reference, reference)]
    for label, options in variants:
        stem = scratch / f"{name}-{view}-{label.replace(' ', '_')}"
        result = render(lod, stem, options + camera)
        rows.append(row_of(name, view, label, result, reference))
        print(f"bench: {rows[-1]}", file=sys.stderr)
    return rows


def render(lod, stem, options):
    """One render (four frames: one cold, three warm); returns its image, depth and stats."""
    image, stats, depth = (stem.with_suffix(".png"), stem.with_suffix(".json"),
                           stem.with_suffix(".npy"))
    run([sys.executable, "-m", "molod_addon", "render", lod, "-o", image, "--stats", stats,
         "--depth-out", depth, "--transparent", "--colour", "chain", "--repeat", "4", *options])
    return {"image": read_png(image), "depth": np.load(depth),
            "stats": json.loads(stats.read_text()), "stats_path": stats}


def read_png(path):
    import matplotlib.image

    return matplotlib.image.imread(path)[::-1]  # row 0 at the bottom, as the depth


def row_of(name, view, label, result, reference):
    stats = result["stats"]
    metrics = compare(result["image"], reference["image"], result["depth"], reference["depth"])
    return {
        "data_set": name, "view": view, "variant": label,
        "points_drawn": stats["points_drawn"],
        "points_fraction": stats["points_drawn"] / reference["stats"]["points_drawn"],
        "points_occluded": stats["points_occluded"], "occlusion_passes": stats["occlusion_passes"],
        "pages_visible": stats["pages_visible"], "pages_total": stats["pages_total"],
        "frame_ms_warm": warm_ms(stats), "frame_ms_cold": stats["frame_ms_all"][0],
        "frame_time_ratio": warm_ms(stats) / warm_ms(reference["stats"]),
        **metrics,
    }


def warm_ms(stats):
    """Median frame time of the frames after the first, ms."""
    return float(np.median(stats["frame_ms_all"][1:]))


def run(command):
    done = subprocess.run([str(c) for c in command], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, command))} failed:\n{done.stderr[-2000:]}")


def write_csv(path, rows):
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def chart(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(14, 5.5))
    markers = {"full": "o", "close": "s"}
    for name in sorted({r["data_set"] for r in rows}):
        for view in ("full", "close"):
            mine = [r for r in rows if r["data_set"] == name and r["view"] == view]
            if not mine:
                continue
            for axis, key in zip(axes, ("frame_time_ratio", "points_fraction")):
                line, = axis.plot([r[key] for r in mine], [r["ssim"] for r in mine],
                                  markers[view], label=f"{name} {view}", alpha=0.75)
                auto = [r for r in mine if r["variant"] == "auto 1 px"]
                axis.plot([r[key] for r in auto], [r["ssim"] for r in auto], "*", ms=16,
                          color=line.get_color(), markeredgecolor="black")
    for axis, limit in zip(axes, (0.4, 0.3)):
        axis.axhline(0.97, color="grey", ls="--", lw=0.8)
        axis.axvline(limit, color="grey", ls="--", lw=0.8)
        axis.text(limit, 0.972, f" 1M4X full-view bars: SSIM ≥ 0.97, ≤ {limit}", fontsize=7,
                  color="grey", va="bottom")
    axes[0].set(xscale="log", xlabel="frame time / level-0 frame time (median warm, llvmpipe)",
                ylabel="SSIM against level 0 (every point drawn)",
                title="speed against accuracy (star: Auto, the default)")
    axes[1].set(xscale="log", xlabel="points drawn / level-0 points drawn",
                ylabel="SSIM against level 0 (every point drawn)",
                title="points drawn against accuracy (star: Auto, the default)")
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8, loc="lower right")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def read_rows(path):
    """The rows of a render.csv, numbers as floats."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    text = ("data_set", "view", "variant")
    return [{k: (v if k in text else float(v)) for k, v in row.items()} for row in rows]


if __name__ == "__main__":
    main()

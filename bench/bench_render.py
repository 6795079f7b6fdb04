"""
Benchmark of rendering: speed against accuracy for every LOD mode, scored against converged
references.

For 1sva assembly 1 (958,980 atoms), 1M4X assembly 1 (16,284,240 atoms) and the demo (the
embedded synthetic capsid), in a full view and a close view at 1920×1080, renders through
``python -m molod_addon render`` (the MOLOD engine in the bpy wheel, Mesa llvmpipe), from one
camera per view: level 0 with every point drawn (frustum culling only), level 0 with
occlusion culling, fixed levels 1, 2, 3 and 7, DISTANCE, AUTO at pixel budgets of 0.5 to 8 px
(1 px is the default) and FRAMERATE at 1 sample per pixel, and the first two, levels 1 and 2,
DISTANCE and AUTO at 2 and 4 px at 2×2 supersampling. Every image is scored against the
converged reference of its view (``references.py``: level 0, every point, 8×8 samples per
pixel in 1sva's full view, 4×4 elsewhere: the ``reference_samples`` column) by SSIM and PSNR of colour, silhouette IoU and mean depth error in Å, and, in the
``*_vs_level0`` columns, against level 0 at 1 sample per pixel (the aliased picture earlier
runs scored against). In the close view, level 0 without any culling checks that culling
changes nothing.

Frame times are those of the warm frame after the cold one (a static camera: nothing is
uploaded after the first), so they compare drawing, not uploading; the cold one is reported
too. On a shared machine they are noisy: compare ratios within one run.
FRAMERATE adapts over frames (a level down once a second of frames, and at least 5, is below
its target; then a 10 s hold), so it is rendered for 8 frames (at 1 spp only) and timed by
its last three; its levels are those of the last frame. Colour by chain.

Writes ``render.csv`` (one row a variant), ``render_convergence.csv`` (the reference's
convergence: 1, 2, 4 (and 8) samples per pixel edge against the finest) and ``render.png`` to
``--out``; references are cached under ``build/bench/references``. Run with
``make bench-render``; ``--chart-only`` redraws the chart from the CSVs.
"""

import argparse
import csv
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import write_csv  # noqa: E402
from image_metrics import compare  # noqa: E402
from references import SAMPLES, converged_reference, reference_camera, render_reused  # noqa: E402

#: name, source file (None: ``preprocess demo``), assembly, and the convergence series per
#: view. An 8×8 reference is a 15360×8640 framebuffer: 1sva's full view took 22 min and 8.5 GB
#: on the shared 2-core machine, where 4×4 already scores SSIM 0.996 against it; the others,
#: 1M4X's full view of 16 M points above all, stop at 4×4.
DATA_SETS = [
    ("1sva", "1sva.cif.gz", "1", {"full": SAMPLES, "close": (1, 2, 4)}),
    ("1M4X", "1M4X.cif", "1", {"full": (1, 2, 4), "close": (1, 2, 4)}),
    ("demo", None, None, {"full": (1, 2, 4), "close": (1, 2, 4)}),
]
#: Fixed levels at 1 spp (4–6 lie between 3 and 7 in every earlier run) and at 2×2.
FIXED_LEVELS, FIXED_LEVELS_2X2 = ["1", "2", "3", "7"], ["1", "2"]
#: AUTO's pixel budgets (px) at 1 spp and at 2×2; 1 is the add-on's default.
AUTO_BUDGETS, AUTO_BUDGETS_2X2 = [0.5, 1, 2, 4, 8], [2, 4]
AUTO_DEFAULT = 1
#: frames of each render: one cold, one warm (a shared machine under load draws 1sva's full
#: view in 35 s instead of 1.6 s); FRAMERATE needs more to adapt (see above)
REPEAT, FRAMERATE_REPEAT = 2, 8
METRICS = ("ssim", "psnr", "silhouette_iou", "depth_error_A")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench",
                        help="where the .lod files are built (and reused); references go "
                             "to its references/")
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--only", help="one data set (1sva, 1M4X or demo); its rows replace "
                                       "those in the CSVs, the others are kept")
    parser.add_argument("--views", default="full,close", help="comma-separated: full, close")
    parser.add_argument("--quick", action="store_true",
                        help="the main variants only (level 0, levels 1-3, Distance, Auto at "
                             "1-8 px; at 2×2 level 0, level 1 and Auto 2 px): each render is "
                             "minutes on a busy 2-core machine")
    parser.add_argument("--variants", help="comma-separated labels to render (as in the CSV; "
                                           "'x2:' before a label for its 2×2 render), "
                                           "e.g. 'level 0,auto 2 px,x2:level 0'")
    parser.add_argument("--scratch", type=Path,
                        help="keep the renders here and reuse those made with the same "
                             "arguments (to resume a run); default: a temporary folder")
    parser.add_argument("--chart-only", action="store_true",
                        help="redraw render.png from the CSVs in --out")
    args = parser.parse_args()
    main_csv, convergence_csv = args.out / "render.csv", args.out / "render_convergence.csv"
    if args.chart_only:
        chart(read_rows(main_csv), read_rows(convergence_csv), args.out / "render.png")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    views = args.views.split(",")
    # rows of what this run does not render are kept, so that --only adds to a full table
    rows = [r for r in _kept(main_csv) if not _redone(r, args.only, views)]
    convergence = [r for r in _kept(convergence_csv) if not _redone(r, args.only, views)]
    with tempfile.TemporaryDirectory() as temporary:
        scratch = args.scratch or Path(temporary)
        scratch.mkdir(parents=True, exist_ok=True)
        for name, file, assembly, series in DATA_SETS:
            if args.only and name != args.only:
                continue
            lod = ensure_lod(args.cache, name, file, assembly)
            for view in views:
                new, steps = bench_view(lod, name, view, scratch, (args.width, args.height),
                                        series[view], args.cache / "references", args.quick,
                                        args.variants)
                rows += new
                convergence += steps
                write_csv(main_csv, rows)
                write_csv(convergence_csv, convergence)
    chart(rows, convergence, args.out / "render.png")
    print(f"bench: results in {args.out}", file=sys.stderr)


def _kept(path):
    return read_rows(path) if path.is_file() else []


def _redone(row, only, views):
    return (only is None or row["data_set"] == only) and row["view"] in views


def ensure_lod(cache, name, file, assembly):
    """The .lod of a data set in `cache`, built once (never rebuilt when present)."""
    if file is None:
        path = cache / f"{name}.lod"
        if not path.exists():
            run_command([sys.executable, "-m", "preprocess", "demo", "-o", path, "--jobs", "2"])
        return path
    path = cache / f"{name}-assembly{assembly}.lod"
    if not path.exists():
        if not (DATA / file).is_file():
            sys.exit(f"bench: {DATA / file} is missing")
        run_command([sys.executable, "-m", "preprocess", "build", DATA / file, "--assembly",
                     assembly, "-o", path, "--jobs", "2"])
    return path


def variants(supersampling, quick=False, chosen=None):
    """(label, mode, error pixels or None, command-line options) of the variants rendered at
    `supersampling` samples per pixel edge (level 0 with every point at 1 is the baseline).
    At 2×2 the fewer that show what supersampling buys: each render costs a Blender start
    (~15 s on the shared 2-core machine) besides its frames."""
    levels, budgets = ((FIXED_LEVELS, AUTO_BUDGETS) if supersampling == 1 else
                       (FIXED_LEVELS_2X2, AUTO_BUDGETS_2X2))
    found = [("level 0", "level 0", None, ["--lod", "0", "--no-occlusion"]),
             ("level 0 occlusion", "level 0", None, ["--lod", "0"])]
    found += [(f"level {level}", "fixed", None, ["--lod", level]) for level in levels]
    found.append(("distance", "distance", None, ["--lod", "distance"]))
    found += [(f"auto {budget:g} px", "auto", budget,
               ["--lod", "auto", "--error-pixels", f"{budget:g}"]) for budget in budgets]
    if supersampling == 1:
        found.append(("framerate", "framerate", None, ["--lod", "framerate"]))
    if quick:
        keep = ({"level 0", "level 0 occlusion", "level 1", "level 2", "level 3", "distance",
                 "auto 1 px", "auto 2 px", "auto 4 px", "auto 8 px"} if supersampling == 1 else
                {"level 0", "level 1", "auto 2 px"})
        found = [variant for variant in found if variant[0] in keep]
    if chosen:
        prefix = "" if supersampling == 1 else "x2:"
        # level 0 at 1 and 2 spp are the baseline and the reference's first steps
        keep = {"level 0"} | {c[len(prefix):] for c in chosen.split(",")
                              if c.startswith(prefix) and (prefix or not c.startswith("x2:"))}
        found = [variant for variant in found if variant[0] in keep]
    return found


def bench_view(lod, name, view, scratch, size, samples, cache, quick=False, chosen=None):
    """The rows of one view: every variant at 1 and 2 samples per pixel edge, and the
    convergence rows of its reference."""
    camera_path = reference_camera(lod, view, size, scratch)
    camera = ["--camera-from", str(camera_path)]
    renders = {}
    for supersampling in (1, 2):
        for label, mode, budget, options in variants(supersampling, quick, chosen):
            repeat = FRAMERATE_REPEAT if mode == "framerate" else REPEAT
            stem = scratch / f"{name}-{view}-{label.replace(' ', '_')}-ss{supersampling}"
            image, depth, stats = render_reused(lod, stem, options + camera + [
                "--repeat", str(repeat), "--supersampling", str(supersampling)])
            # float32: some 30 images of a view wait here for the reference (1.3 GB at 1080p)
            renders[label, supersampling] = (mode, budget, image.astype(np.float32),
                                             depth.astype(np.float32), stats)
            print(f"bench: {name} {view} {label} ×{supersampling}: {warm_ms(stats):.0f} ms, "
                  f"{stats['points_drawn']:,} points", file=sys.stderr)
    if view == "close" and not quick:
        image, depth, stats = render_reused(lod, scratch / f"{name}-{view}-unculled", [
            "--lod", "0", "--no-cull", "--no-occlusion", "--repeat", str(REPEAT), *camera])
        renders["level 0 unculled", 1] = ("level 0", None, image.astype(np.float32),
                                          depth.astype(np.float32), stats)
    # level 0 at 1 and 2 spp are the reference's first two steps: not rendered twice
    given = {ss: renders["level 0", ss][2:4] for ss in (1, 2)}
    reference = converged_reference(lod, camera_path, scratch, "chain", cache, samples, given)
    steps = [{"data_set": name, "view": view, "samples": row["samples"],
              "samples_per_pixel": row["samples"] ** 2, "reference_samples": samples[-1],
              **{key: row[key] for key in METRICS}} for row in reference.convergence]
    _, _, base_image, base_depth, base_stats = renders["level 0", 1]
    rows = []
    for (label, supersampling), (mode, budget, image, depth, stats) in renders.items():
        truth = compare(image, reference.image, depth, reference.depth)
        aliased = compare(image, base_image, depth, base_depth)
        rows.append({
            "data_set": name, "view": view, "variant": label, "mode": mode,
            "error_pixels": "" if budget is None else budget,
            "supersampling": supersampling, "reference_samples": samples[-1],
            "levels_drawn": levels_drawn(stats),
            "points_drawn": stats["points_drawn"],
            "points_fraction": stats["points_drawn"] / base_stats["points_drawn"],
            "points_occluded": stats["points_occluded"],
            "occlusion_passes": stats["occlusion_passes"],
            "pages_visible": stats["pages_visible"], "pages_total": stats["pages_total"],
            "frame_ms_warm": warm_ms(stats), "frame_ms_cold": stats["frame_ms_all"][0],
            "frame_time_ratio": warm_ms(stats) / warm_ms(base_stats),
            **truth, **{f"{key}_vs_level0": aliased[key] for key in METRICS},
        })
        print(f"bench: {name} {view} {label} ×{supersampling}: SSIM {truth['ssim']:.3f} "
              f"(vs level 0 {aliased['ssim']:.3f}), time ×{rows[-1]['frame_time_ratio']:.2f}",
              file=sys.stderr)
    return rows, steps


def levels_drawn(stats):
    """'level:points' of the last frame, e.g. '0:602696 1:1210'."""
    return " ".join(f"{level}:{count}" for level, count in
                    sorted(stats["points_drawn_per_level"].items(), key=lambda i: float(i[0])))


def warm_ms(stats):
    """Median frame time of the frames after the first, at most the last three, ms."""
    return float(np.median(stats["frame_ms_all"][1:][-3:]))


def run_command(command):
    import subprocess

    done = subprocess.run([str(c) for c in command], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, command))} failed:\n{done.stderr[-2000:]}")


def chart(rows, convergence, path):
    """Three panels per view (rows: full, close): SSIM against the converged reference vs the
    frame-time ratio and vs the points-drawn fraction (1 spp filled, 2 spp hollow; AUTO's
    budgets joined as a curve, the 1 px default starred), and the reference's convergence."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    views = [v for v in ("full", "close") if any(r["view"] == v for r in rows)]
    figure, axes = plt.subplots(len(views), 3, figsize=(19, 5.5 * len(views)), squeeze=False)
    names = sorted({r["data_set"] for r in rows})
    colours = dict(zip(names, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    for axes_row, view in zip(axes, views):
        for name in names:
            mine = [r for r in rows if r["data_set"] == name and r["view"] == view
                    and r["variant"] != "level 0 unculled"]
            if not mine:
                continue
            colour = colours[name]
            for axis, key in zip(axes_row, ("frame_time_ratio", "points_fraction")):
                for ss, fill, line in ((1, colour, "-"), (2, "none", "--")):
                    at = [r for r in mine if r["supersampling"] == ss]
                    other = [r for r in at if r["mode"] != "auto"]
                    axis.plot([r[key] for r in other], [r["ssim"] for r in other], "o",
                              color=colour, mfc=fill, alpha=0.7,
                              label=f"{name} {ss}×{ss} spp" if axis is axes_row[0] else None)
                    auto = sorted((r for r in at if r["mode"] == "auto"),
                                  key=lambda r: r["error_pixels"])
                    axis.plot([r[key] for r in auto], [r["ssim"] for r in auto], line + "^",
                              color=colour, mfc=fill, lw=1.2)
                    for r in auto:
                        axis.annotate(f"{r['error_pixels']:g}", (r[key], r["ssim"]),
                                      fontsize=6, color=colour, xytext=(3, 3),
                                      textcoords="offset points")
                    default = [r for r in auto if r["error_pixels"] == AUTO_DEFAULT]
                    axis.plot([r[key] for r in default], [r["ssim"] for r in default], "*",
                              ms=14, color=colour, mfc=fill, markeredgecolor="black")
            steps = sorted((r for r in convergence
                            if r["data_set"] == name and r["view"] == view),
                           key=lambda r: r["samples"])
            axes_row[2].plot([r["samples"] for r in steps], [r["ssim"] for r in steps], "o-",
                             color=colour,
                             label=f"{name} (reference {steps[-1]['samples']:g}×"
                                   f"{steps[-1]['samples']:g})" if steps else name)
        for axis, xlabel in zip(axes_row, (
                "frame time / level-0 (every point, 1 spp) frame time (warm frame, llvmpipe)",
                "points drawn / level-0 (every point) points drawn")):
            axis.set(xscale="log", xlabel=xlabel,
                     ylabel="SSIM against the converged reference",
                     title=f"{view} view: accuracy against " +
                           ("time" if axis is axes_row[0] else "points drawn"))
        axes_row[2].set(xscale="log", xlabel="samples per pixel edge (level 0, every point)",
                        ylabel="SSIM against the finest",
                        title=f"{view} view: convergence of the reference")
        axes_row[2].set_xticks([1, 2, 4, 8], ["1", "2", "4", "8"])
        axes_row[2].minorticks_off()
        for axis in axes_row:
            axis.grid(alpha=0.3)
        for axis in (axes_row[0], axes_row[2]):
            axis.legend(fontsize=8, loc="lower right")
    figure.suptitle("circles: level 0, fixed levels, Distance, Frame rate; triangles joined: "
                    "Auto by pixel budget (labels, px; star: 1 px, the default); "
                    "filled: 1 sample per pixel, hollow: 2×2 supersampling", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def read_rows(path):
    """The rows of a CSV written here, numbers as floats ('' stays '')."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    text = ("data_set", "view", "variant", "mode", "levels_drawn")
    return [{k: (v if k in text or v == "" else float(v)) for k, v in row.items()}
            for row in rows]


if __name__ == "__main__":
    main()

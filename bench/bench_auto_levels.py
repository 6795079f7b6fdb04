"""
Benchmark of the coarse levels where Auto uses them: each fixed level, Auto and Distance
against the converged reference, seen from ever farther, and which recorded error predicts the
picture.

For 1sva assembly 1, 4V5A assembly 1 and 1M4X assembly 1 (element colours) the command line's
full view is moved back along its axis by each factor of ``--distances`` (1 is the full view,
4 the ``--view far``). At each distance:

* the converged reference: level 0, every point, ``--supersampling 4`` (:mod:`references`),
  rendered by the code at ``--reference-root`` from the file in ``--reference-lods`` (default:
  this checkout, ``--lods``), so that two checkouts can be scored against one truth;
* levels 0-4 at one sample per pixel, Auto and Distance, rendered by the code at ``--root``
  from the ``.lod`` files in ``--lods``: SSIM against the reference, the median frame time of
  ``--repeat`` frames after the first, the points drawn and the levels Auto drew;
* for each level, its recorded errors projected to pixels at the data set's centre: the
  largest deviation of a sphere from its atoms (``error_max``, the Hausdorff bound) and the
  mean displacement of its atoms from their sphere's centre (``displacement``; files built
  before molod preprocess 0.5 have none).

From these, per structure and level, the distance at which the level's SSIM comes within
0.01 of level 0's, and each metric's projected size there: a metric that predicts the picture
gives one size on every structure and level (the spread of those sizes is in the summary).

Writes ``levels_auto[-TAG].csv`` (one row per structure, distance and variant),
``levels_metric[-TAG].csv`` (one row per structure and level: the threshold and each metric
there) and ``levels_auto[-TAG].png`` (SSIM against distance, and the speed-accuracy chart of
the full and far views). The size is 480×270 (a 1080p picture's pixels at 4× the distance):
on this 2-core llvmpipe machine a 1080p set takes hours.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "build" / "bench"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))

import references  # noqa: E402
from bench_scenes import read_csv, write_csv  # noqa: E402
from image_metrics import near_covered, ssim  # noqa: E402
from preprocess.build import build_lod  # noqa: E402
from preprocess.lodfile import LodFile  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
#: The structures, each built (assembly 1) into ``build/bench/NAME-assembly1.lod`` if missing.
SOURCES = {"1sva": DATA / "1sva.cif.gz", "4v5a": DATA / "4v5a.cif.gz", "1M4X": DATA / "1M4X.cif"}
STRUCTURES = tuple(SOURCES)
SIZE = (480, 270)
DISTANCES = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
LEVELS = (0, 1, 2, 3, 4)
VARIANTS = (*(str(level) for level in LEVELS), "auto", "distance")
#: How close to level 0's SSIM a level must come to count as "as close as level 0".
SSIM_TOLERANCE = 0.01
#: The SSIM the thresholds are found by: over the pixels near the molecule
#: (:func:`image_metrics.near_covered`), since far off the empty film makes any two pictures
#: alike.
THRESHOLD_SSIM = "ssim_molecule"
#: Å per Blender unit (the data set is an Empty at scale 0.01).
ANGSTROM_PER_UNIT = 100.0


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--structures", nargs="+", default=list(STRUCTURES))
    parser.add_argument("--distances", nargs="+", type=float, default=list(DISTANCES))
    parser.add_argument("--root", type=Path, default=ROOT, help="checkout that renders")
    parser.add_argument("--reference-root", type=Path, default=None,
                        help="checkout that renders the references (default --root)")
    parser.add_argument("--lods", type=Path, default=BENCH, help="folder of the .lod files")
    parser.add_argument("--reference-lods", type=Path, default=None,
                        help="folder of the .lod files the references and the camera are "
                             "rendered from (default --lods; level 0 is the atoms in any)")
    parser.add_argument("--tag", default="", help="suffix of the files written")
    parser.add_argument("--analyse", nargs="+", metavar="TAG",
                        help="render nothing: the thresholds, summary and chart of the "
                             "levels_auto-TAG.csv files in --out together, written as --tag's")
    parser.add_argument("--size", type=int, nargs=2, default=list(SIZE), metavar=("W", "H"))
    parser.add_argument("--repeat", type=int, default=3, help="frames per render (the "
                        "first uploads; the median of the others is the frame time)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    suffix = f"-{args.tag}" if args.tag else ""
    if args.analyse:
        rows = [_numbers(row) for tag in args.analyse
                for row in read_csv(args.out / f"levels_auto-{tag}.csv")]
        names = list(dict.fromkeys(row["structure"] for row in rows))
        metric_rows = [r for name in names
                       for r in thresholds(name, [row for row in rows if row["structure"] == name])]
        write_csv(args.out / f"levels_metric{suffix}.csv", metric_rows)
        summary(metric_rows, rows, args.out / f"levels_metric{suffix}.json")
        chart(rows, args.out / f"levels_auto{suffix}.png")
        return
    rows, metric_rows = [], []
    for name in args.structures:
        lod = args.lods / f"{name}-assembly1.lod"
        if not lod.is_file() and args.lods == BENCH:
            build_lod(SOURCES[name], lod, assembly="1", jobs=2)
        if not lod.is_file():
            sys.exit(f"bench: {lod} is missing (python -m preprocess build ... --assembly 1)")
        reference_lod = (args.reference_lods or args.lods) / lod.name
        mine = structure_rows(name, lod, reference_lod, args)
        rows += mine
        metric_rows += thresholds(name, mine)
    write_csv(args.out / f"levels_auto{suffix}.csv", rows)
    write_csv(args.out / f"levels_metric{suffix}.csv", metric_rows)
    summary(metric_rows, rows, args.out / f"levels_metric{suffix}.json")
    chart(rows, args.out / f"levels_auto{suffix}.png")


def _numbers(row):
    """A row read back from CSV with its numbers as numbers (empty cells left out)."""
    out = {}
    for key, value in row.items():
        if value == "" or key in ("structure", "variant", "levels_drawn"):
            if value != "":
                out[key] = value
            continue
        try:
            out[key] = float(value)
        except ValueError:
            out[key] = value
    return out


def structure_rows(name, lod, reference_lod, args):
    """The rows of one structure: every distance and variant."""
    sized = name if tuple(args.size) == SIZE else f"{name}-{args.size[0]}x{args.size[1]}"
    scratch = BENCH / "auto-levels" / (args.tag or "current") / sized
    scratch.mkdir(parents=True, exist_ok=True)
    references.ROOT = args.reference_root or args.root
    full = json.loads(references.reference_camera(reference_lod, "full", args.size,
                                                  scratch).read_text())
    errors = level_errors(lod)
    rows = []
    for distance in args.distances:
        camera = moved_back(full, distance)
        camera_path = scratch / f"camera-{distance:g}.json"
        if not camera_path.is_file() or json.loads(camera_path.read_text()) != camera:
            camera_path.write_text(json.dumps(camera))
        references.ROOT = args.reference_root or args.root
        reference = references.converged_reference(
            reference_lod, camera_path, scratch, colour="element", samples=(1, 4),
            cache=BENCH / "auto-levels" / "references")
        references.ROOT = args.root
        pixels_per_angstrom = 0.5 * args.size[1] * camera["projection"][1][1] / (
            -camera["view"][2][3] * ANGSTROM_PER_UNIT)
        for variant in VARIANTS:
            image, _, stats = references.render_reused(
                lod, scratch / f"d{distance:g}-{variant}",
                ["--lod", variant, "--camera-from", camera_path, "--repeat", str(args.repeat)],
                colour="element")
            times = stats.get("frame_ms_all", [stats["frame_ms"]])
            row = {"structure": name, "distance": distance,
                   "pixels_per_angstrom": pixels_per_angstrom, "variant": variant,
                   "ssim": ssim(image, reference.image),
                   "ssim_molecule": ssim(image, reference.image, near_covered(
                       image[..., 3], reference.image[..., 3])),
                   "frame_ms": float(np.median(times[1:] or times)),
                   "points_drawn": stats["points_drawn"],
                   "levels_drawn": json.dumps(stats["points_drawn_per_level"])}
            if variant.isdigit():
                level = int(variant)
                row["error_max_px"] = errors["error_max"][level] * pixels_per_angstrom
                if errors["displacement"] is not None:
                    row["displacement_px"] = errors["displacement"][level] * pixels_per_angstrom
            rows.append(row)
            print(f"bench: {row}", file=sys.stderr)
    return rows


def moved_back(camera, factor):
    """`camera` (the command line's full view: the data set's centre on its axis) moved back
    along its axis to `factor` times its distance, its clip range moved with it."""
    view = np.array(camera["view"], np.float64)
    projection = np.array(camera["projection"], np.float64)
    distance = -view[2, 3]
    near = projection[2, 3] / (projection[2, 2] - 1)
    far = projection[2, 3] / (projection[2, 2] + 1)
    shift = (factor - 1) * distance
    near, far = max(near + shift, 1e-3 * (distance + shift)), far + shift
    view[2, 3] -= shift
    projection[2, 2] = (far + near) / (near - far)
    projection[2, 3] = 2 * far * near / (near - far)
    return dict(camera, view=view.tolist(), projection=projection.tolist())


def level_errors(lod):
    """Per level, the atom-weighted mean over pages of ``error_max`` and of the mean
    displacement (None where the file has none), Å."""
    with LodFile(lod) as file:
        weight = file.pages["count"][:, 0].astype(np.float64)
        mean = lambda values: (weight @ np.asarray(values, np.float64)) / weight.sum()  # noqa
        return {"error_max": mean(file.pages["error_max"]),
                "displacement": None if file.displacement is None else mean(file.displacement)}


def thresholds(name, rows):
    """Per level above 0: the pixels per Å at which its SSIM comes within
    :data:`SSIM_TOLERANCE` of level 0's (log-interpolated between distances; None where it
    never does, or does from the nearest), and each metric's projected size there."""
    out = []
    for level in LEVELS[1:]:
        mine = sorted((r for r in rows if r["variant"] == str(level)),
                      key=lambda r: -r["pixels_per_angstrom"])
        atoms = {r["distance"]: r[THRESHOLD_SSIM] for r in rows if r["variant"] == "0"}
        gap = np.array([atoms[r["distance"]] - r[THRESHOLD_SSIM] for r in mine])
        scale = np.array([r["pixels_per_angstrom"] for r in mine])
        row = {"structure": name, "level": level, "ssim_gap_nearest": float(gap[0]),
               "ssim_gap_farthest": float(gap[-1])}
        within = np.nonzero(gap <= SSIM_TOLERANCE)[0]
        if len(within) and within[0] > 0:
            i = within[0]
            t = (gap[i - 1] - SSIM_TOLERANCE) / (gap[i - 1] - gap[i])
            at = float(np.exp(np.log(scale[i - 1]) + t * (np.log(scale[i]) - np.log(scale[i - 1]))))
            row["threshold_pixels_per_angstrom"] = at
            for key in ("error_max_px", "displacement_px"):
                if key in mine[0]:
                    row[key.replace("_px", "_at_threshold_px")] = (
                        mine[0][key] / scale[0] * at)
        out.append(row)
    return out


def summary(metric_rows, rows, path):
    """Per metric: its projected size where a level becomes as close as level 0, and the
    spread of those sizes (largest over smallest) over the structures and levels that reach
    it, per level over the structures, and the rank correlation (Spearman) of the projected
    metric with the SSIM a level loses against level 0, over every structure, distance and
    level above 0. Printed and written to `path` (JSON)."""
    from scipy.stats import spearmanr

    out = {}
    for metric in ("error_max", "displacement"):
        key = f"{metric}_at_threshold_px"
        values = [r[key] for r in metric_rows if key in r]
        if not values:
            continue
        levels = sorted({int(r["level"]) for r in metric_rows if key in r})
        by_level = {level: [r[key] for r in metric_rows if key in r and r["level"] == level]
                    for level in levels}
        scored = [r for r in rows if f"{metric}_px" in r and r["variant"] != "0"]
        atoms = {(r["structure"], r["distance"]): r[THRESHOLD_SSIM]
                 for r in rows if r["variant"] == "0"}
        loss = [atoms[(r["structure"], r["distance"])] - r[THRESHOLD_SSIM] for r in scored]
        out[metric] = {
            "at_threshold_px": values,
            "spread": max(values) / min(values),
            "spread_per_level": {level: max(v) / min(v) for level, v in by_level.items()},
            "spearman_with_ssim_loss": float(spearmanr([r[f"{metric}_px"] for r in scored],
                                                       loss)[0]),
        }
        print(f"bench: {metric}: {out[metric]}", file=sys.stderr)
    path.write_text(json.dumps(out, indent=1))


def chart(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["structure"] for r in rows))
    figure, axes = plt.subplots(2, len(names), figsize=(4.8 * len(names), 8.4), squeeze=False)
    for column, name in enumerate(names):
        mine = [r for r in rows if r["structure"] == name]
        top, bottom = axes[0, column], axes[1, column]
        for variant in VARIANTS:
            series = [r for r in mine if r["variant"] == variant]
            style = "o-" if variant.isdigit() else "s--"
            top.plot([r["distance"] for r in series], [r[THRESHOLD_SSIM] for r in series], style,
                     label=f"level {variant}" if variant.isdigit() else variant)
        top.set(xscale="log", xlabel="distance (× full view)",
                ylabel="SSIM vs converged, near the molecule",
                title=f"{name}, element colours")
        distances = sorted({r["distance"] for r in mine})
        top.set_xticks(distances, [f"{d:g}" for d in distances])
        top.minorticks_off()
        top.grid(alpha=0.3)
        top.legend(fontsize=7)
        for distance, marker in ((1.0, "o"), (4.0, "^")):
            series = [r for r in mine if r["distance"] == distance]
            bottom.scatter([r["frame_ms"] for r in series], [r["ssim"] for r in series],
                           marker=marker, label=f"{distance:g}× full view")
            for r in series:
                bottom.annotate(r["variant"], (r["frame_ms"], r["ssim"]), fontsize=7)
        bottom.set(xscale="log", xlabel="frame (ms, llvmpipe)", ylabel="SSIM vs converged",
                   title=f"{name}: speed and accuracy")
        bottom.grid(alpha=0.3)
        bottom.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    print(f"bench: wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()

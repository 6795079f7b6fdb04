"""
Benchmark of preprocessing: build time and peak memory, the cost of opening a ``.lod``, and a
table of the clustering methods (build time, points per level, geometric error).

Writes CSV files and PNG charts to ``--out``. Run with ``make bench-preprocess``. The machine
is shared and noisy: each figure is the median of ``--repeats`` runs made in this one run.
"""

import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT))

from preprocess.levels import METHODS, page_levels  # noqa: E402
from preprocess.lodfile import LodFile  # noqa: E402
from preprocess.pointcode import unpack_points  # noqa: E402
from preprocess.structure import read_structure  # noqa: E402

DATA_SETS = [("1sva", "1sva.cif.gz", "1"), ("1M4X", "1M4X.cif", "1")]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--repeats", type=int, default=3, help="runs per 1sva figure")
    parser.add_argument("--skip-large", action="store_true", help="leave out 1M4X (16M atoms)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in ("1sva.cif.gz", "1M4X.cif"):
        if not (DATA / name).is_file():
            sys.exit(f"bench: {DATA / name} is missing")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        speed = bench_builds(scratch, args.repeats, args.skip_large)
        write_csv(args.out / "preprocess_speed.csv", speed)
        methods = bench_methods(scratch)
        write_csv(args.out / "preprocess_methods.csv", methods)
        blocks = bench_blocks()
        write_csv(args.out / "preprocess_blocks.csv", blocks)
    chart(methods, args.out / "preprocess_methods.png")
    print(f"bench: results in {args.out}")


def bench_builds(scratch, repeats, skip_large):
    """Wall time and peak memory of ``python -m preprocess build --jobs 2``, and the cost of
    opening the result in a fresh process."""
    rows = []
    for name, file, assembly in DATA_SETS:
        if skip_large and name == "1M4X":
            continue
        output = scratch / f"{name}.lod"
        runs = [measure([sys.executable, "-m", "preprocess", "build", DATA / file,
                         "--assembly", assembly, "-o", output, "--jobs", "2"])
                for _ in range(repeats if name == "1sva" else 1)]
        opens = [measure([sys.executable, "-c", OPEN_SNIPPET, output]) for _ in range(5)]
        opened = [json.loads(o["stdout"]) for o in opens]
        row = {
            "data_set": name, "atoms": LodFile(output).metadata["atoms"], "runs": len(runs),
            "build_s_median": statistics.median(r["wall_s"] for r in runs),
            "build_peak_rss_main_mb": max(r["peak_rss_main_mb"] for r in runs),
            "build_peak_pss_tree_mb": max(r["peak_pss_tree_mb"] for r in runs),
            "lod_mb": output.stat().st_size / 1e6,
            "open_s_median": statistics.median(o["open_s"] for o in opened),
            "open_rss_mb_median": statistics.median(o["rss_mb"] for o in opened),
        }
        print(f"bench: {row}", file=sys.stderr)
        rows.append(row)
    return rows


# Opening a .lod in a fresh interpreter: time of LodFile() and the resident memory after it
# and after reading one page's level 0.
OPEN_SNIPPET = """
import json, sys, time, psutil
sys.path.insert(0, %r)
from preprocess.lodfile import LodFile
start = time.perf_counter()
lod = LodFile(sys.argv[1])
lod.points(len(lod) // 2, 0)
elapsed = time.perf_counter() - start
print(json.dumps({"open_s": elapsed, "rss_mb": psutil.Process().memory_info().rss / 1e6}))
""" % str(ROOT)


def measure(command):
    """Run `command`, polling the memory of its process tree; wall time in s, memory in MB."""
    started = time.perf_counter()
    process = psutil.Popen([str(c) for c in command], cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    peak_main = peak_tree = 0
    while process.poll() is None:
        try:
            tree = [process] + process.children(recursive=True)
            peak_main = max(peak_main, process.memory_info().rss)
            peak_tree = max(peak_tree, sum(p.memory_full_info().pss for p in tree))
        except psutil.Error:
            pass
        time.sleep(0.1)
    wall = time.perf_counter() - started
    stdout = process.stdout.read()
    if process.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, command))} failed")
    return {"wall_s": wall, "peak_rss_main_mb": peak_main / 1e6,
            "peak_pss_tree_mb": peak_tree / 1e6, "stdout": stdout}


def bench_methods(scratch):
    """Each linkage on 1sva assembly 1: build time, points per level, the Hausdorff bound
    recorded in the file, and the volume IoU of each level's spheres against the atoms on
    three pages (smallest, median and largest)."""
    rows = []
    for method in METHODS:
        output = scratch / f"1sva-{method}.lod"
        run = measure([sys.executable, "-m", "preprocess", "build", DATA / "1sva.cif.gz",
                       "--assembly", "1", "-o", output, "--jobs", "2", "--method", method])
        lod = LodFile(output)
        sizes = lod.pages["count"][:, 0]
        chosen = np.argsort(sizes)[[0, len(sizes) // 2, -1]]
        for level in lod.metadata["levels"]:
            iou = [volume_iou(lod, int(page), level["level"]) for page in chosen]
            rows.append({
                "method": method, "build_s": run["wall_s"], "level": level["level"],
                "cutoff_A": level["cutoff"], "points": level["points"],
                "points_fraction": level["points"] / lod.metadata["atoms"],
                "hausdorff_bound_max_A": level["error_max"],
                "displacement_mean_A": level["error_mean"],
                "volume_iou_mean": float(np.mean(iou)),
            })
        print(f"bench: {method}: {run['wall_s']:.1f} s", file=sys.stderr)
    return rows


def bench_blocks():
    """Clustering the finest level in 4096-atom blocks versus over the whole page: time and
    level-1 points on the three largest pages of 1sva (centroid linkage)."""
    from preprocess.octree import build_pages

    atoms = read_structure(DATA / "1sva.cif.gz", "1")
    order, starts, _ = build_pages(atoms.position)
    largest = np.argsort(np.diff(starts))[-3:]
    rows = []
    for page in largest:
        index = order[starts[page]:starts[page + 1]]
        for block_atoms in (4096, 32768):
            times = []
            for _ in range(3):
                started = time.perf_counter()
                levels = page_levels(atoms.position[index], atoms.radius[index],
                                     "centroid", block_atoms=block_atoms)
                times.append(time.perf_counter() - started)
            rows.append({
                "page_atoms": len(index), "block_atoms": block_atoms,
                "seconds_median": statistics.median(times),
                **{f"level{l}_points": len(levels[l].position) for l in (1, 2, 3)},
                **{f"level{l}_error_mean_A": levels[l].error_mean for l in (1, 2, 3)},
            })
    return rows


def volume_iou(lod, page, level, max_voxels=4_000_000):
    """Intersection over union of the volume of a page's level and of its atoms, rasterised
    on a grid over the page box (voxel 0.75 Å, coarser where the box is large)."""
    low, high = lod.pages["box_min"][page].astype(float), lod.pages["box_max"][page].astype(float)
    voxel = max(0.75, float(np.prod(high - low) / max_voxels) ** (1 / 3))
    shape = np.ceil((high - low) / voxel).astype(int) + 1
    atoms = rasterise(*unpack_points(lod.points(page, 0))[:2], low, voxel, shape)
    spheres = rasterise(*unpack_points(lod.points(page, level))[:2], low, voxel, shape)
    return (atoms & spheres).sum() / max((atoms | spheres).sum(), 1)


def rasterise(centre, radius, low, voxel, shape):
    grid = np.zeros(shape, bool)
    axes = [low[k] + voxel * np.arange(shape[k]) for k in range(3)]
    for c, r in zip(centre.astype(float), radius.astype(float)):
        lo = np.maximum(np.floor((c - r - low) / voxel).astype(int), 0)
        hi = np.minimum(np.ceil((c + r - low) / voxel).astype(int) + 1, shape)
        x, y, z = (axes[k][lo[k]:hi[k]] - c[k] for k in range(3))
        inside = x[:, None, None] ** 2 + y[None, :, None] ** 2 + z[None, None, :] ** 2 <= r * r
        grid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] |= inside
    return grid


def write_csv(path, rows):
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"bench: wrote {path}", file=sys.stderr)


def chart(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (ax_points, ax_error, ax_iou) = plt.subplots(1, 3, figsize=(15, 4.5))
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        levels = [r["level"] for r in mine]
        label = f"{method} ({mine[0]['build_s']:.1f} s)"
        ax_points.semilogy(levels, [r["points"] for r in mine], "o-", label=label)
        ax_error.plot([r["points_fraction"] for r in mine[1:]],
                      [r["displacement_mean_A"] for r in mine[1:]], "o-", label=method)
        ax_iou.plot([r["points_fraction"] for r in mine[1:]],
                    [r["volume_iou_mean"] for r in mine[1:]], "o-", label=method)
    ax_points.set(xlabel="level", ylabel="points", title="1sva assembly 1: points per level")
    ax_error.set(xscale="log", xlabel="points / atoms", ylabel="mean displacement (Å)",
                 title="error against size (levels 1–7)")
    ax_iou.set(xscale="log", xlabel="points / atoms", ylabel="volume IoU vs atoms",
               title="volume coverage against size (3 pages)")
    for axis in (ax_points, ax_error, ax_iou):
        axis.grid(alpha=0.3)
        axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    print(f"bench: wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()

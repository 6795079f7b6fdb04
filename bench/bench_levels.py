"""
Benchmark of the coarse levels' geometry: each radius rule (``--radius-rule``) against the
atoms, and the effect of clustering level 1 in 4096-atom blocks.

For 1sva assembly 1 (958,980 atoms) one ``.lod`` per rule is built into ``build/bench/``
(``1sva-assembly1-radius-RULE.lod``). Per rule and level 1-4:

* the volume IoU of the level's spheres against the atoms on three pages (the smallest, the
  median and the largest; rasterised at 0.75 Å as in ``make bench-preprocess``);
* the full view at 1920×1080 (chain colours, 1 sample per pixel, occlusion culling on)
  against the converged reference of :mod:`references` (level 0, every point, 8×8 samples):
  SSIM, PSNR, silhouette IoU, depth error, and the points drawn.

The block part takes 1sva's largest and median page and compares level 1 clustered in blocks
(as built) with the whole page clustered at once: points, their error, the level-1 points
within the cut (2 Å) of another block's atoms, the pairs of level-1 centres in different
blocks closer than the cut (merges the blocks prevented), and the same counts for 40,000
coincident atoms.

Writes ``levels_radius.csv``, ``levels_blocks.csv`` and ``levels_radius.png`` to ``--out``.
Run with ``make bench-levels``; the first run renders the reference (a few minutes, cached in
``build/bench/references``).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
BENCH = ROOT / "build" / "bench"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))

from bench_preprocess import volume_iou  # noqa: E402
from bench_scenes import write_csv  # noqa: E402
from image_metrics import compare  # noqa: E402
from preprocess.build import build_lod  # noqa: E402
from preprocess.levels import CUTOFFS, FINEST_BLOCK_ATOMS, RADIUS_RULES, page_levels  # noqa: E402
from preprocess.lodfile import LodFile  # noqa: E402
from preprocess.octree import build_pages  # noqa: E402
from preprocess.structure import read_structure  # noqa: E402
from references import converged_reference, reference_camera, render_reused  # noqa: E402

LEVELS = (1, 2, 3, 4)
SIZE = (1920, 1080)
#: The code a build depends on: a .lod older than any of these is rebuilt.
SOURCES = [ROOT / "preprocess" / name for name in ("levels.py", "build.py", "pointcode.py")]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--rules", nargs="+", default=list(RADIUS_RULES), choices=RADIUS_RULES)
    parser.add_argument("--no-render", action="store_true",
                        help="volume IoU only (no reference, no renders)")
    parser.add_argument("--parts", nargs="+", choices=("radius", "blocks"),
                        default=["radius", "blocks"])
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    source = DATA / "1sva.cif.gz"
    if not source.is_file():
        sys.exit(f"bench: {source} is missing")
    scratch = BENCH / "levels"
    scratch.mkdir(parents=True, exist_ok=True)

    if "blocks" in args.parts:
        write_csv(args.out / "levels_blocks.csv", bench_blocks(source))
    if "radius" not in args.parts:
        return
    lods = {rule: built(source, rule) for rule in args.rules}
    reference = None if args.no_render else full_view_reference(source, scratch)
    rows = []
    if reference is not None:
        rows.append(rendered_row("atoms", 0, BENCH / "1sva-assembly1.lod", reference, scratch,
                                 volume=1.0))
    for rule, lod in lods.items():
        file = LodFile(lod)
        sizes = file.pages["count"][:, 0]
        chosen = np.argsort(sizes, kind="stable")[[0, len(sizes) // 2, -1]]
        for level in LEVELS:
            iou = float(np.mean([volume_iou(file, int(page), level) for page in chosen]))
            meta = file.metadata["levels"][level]
            row = {"rule": rule, "level": level, "points": meta["points"],
                   "hausdorff_bound_max_A": meta["error_max"],
                   "displacement_mean_A": meta["error_mean"]}
            if reference is None:
                rows.append({**row, "volume_iou": iou})
            else:
                rows.append({**row, **rendered_row(rule, level, lod, reference, scratch, iou)})
            print(f"bench: {rule} level {level}: {rows[-1]}", file=sys.stderr)
    write_csv(args.out / "levels_radius.csv", rows)
    chart(rows, args.out / "levels_radius.png")
    print(f"bench: results in {args.out}")


def built(source, rule):
    """The .lod of 1sva assembly 1 with radius rule `rule`, built when missing or older than
    the preprocessing code (never the shared ``1sva-assembly1.lod``)."""
    lod = BENCH / f"1sva-assembly1-radius-{rule}.lod"
    newest = max(path.stat().st_mtime for path in SOURCES)
    if not lod.is_file() or lod.stat().st_mtime < newest:
        started = time.perf_counter()
        build_lod(source, lod, assembly="1", jobs=2, radius_rule=rule)
        print(f"bench: built {lod.name} in {time.perf_counter() - started:.1f} s",
              file=sys.stderr)
    return lod


def full_view_reference(source, scratch):
    """The converged reference of 1sva's full view at :data:`SIZE` (chain colours), rendered
    from the shared ``1sva-assembly1.lod`` (level 0 is the atoms whatever the rule)."""
    lod = BENCH / "1sva-assembly1.lod"
    if not lod.is_file():
        build_lod(source, lod, assembly="1", jobs=2)
    camera = scratch / f"{lod.stem}-full-{SIZE[0]}x{SIZE[1]}-camera-only.json"
    if not camera.is_file():
        camera = reference_camera(lod, "full", SIZE, scratch)
    return converged_reference(lod, camera, scratch, colour="chain",
                               cache=BENCH / "references")


def rendered_row(rule, level, lod, reference, scratch, volume):
    """Level `level` of `lod` at 1 spp from the reference's camera, scored against it."""
    stem = scratch / f"radius-{rule}-level{level}"
    image, depth, stats = render_reused(
        lod, stem, ["--lod", str(level), "--camera-from", reference.camera_path])
    scores = compare(image, reference.image, depth, reference.depth)
    return {"rule": rule, "level": level, "volume_iou": volume, "ssim": scores["ssim"],
            "psnr_db": scores["psnr"], "silhouette_iou": scores["silhouette_iou"],
            "depth_error_A": scores["depth_error_A"], "points_drawn": stats["points_drawn"],
            "frame_ms": stats["frame_ms"]}


def bench_blocks(source):
    """Level 1 in blocks of :data:`FINEST_BLOCK_ATOMS` against the whole page at once, on
    1sva's largest and median page and on 40,000 coincident atoms."""
    from scipy.spatial import cKDTree

    atoms = read_structure(source, "1")
    order, starts, _ = build_pages(atoms.position)
    sizes = np.diff(starts)
    rows = []
    for name, page in (("1sva largest page", int(np.argmax(sizes))),
                       ("1sva median page", int(np.argsort(sizes)[len(sizes) // 2]))):
        index = order[starts[page]:starts[page + 1]]
        position = atoms.position[index].astype(np.float64)
        radius = atoms.radius[index].astype(np.float64)
        timed = {}
        for block_atoms in (FINEST_BLOCK_ATOMS, len(index)):
            started = time.perf_counter()
            levels = page_levels(position, radius, radius_rule="eq3.2", block_atoms=block_atoms)
            timed[block_atoms] = (levels, time.perf_counter() - started)
        (blocked, blocked_s), (whole, whole_s) = timed[FINEST_BLOCK_ATOMS], timed[len(index)]
        # the block of each atom, and of each level-1 point (that of its representative atom)
        block_order, block_starts, _ = build_pages(position, FINEST_BLOCK_ATOMS)
        block = np.empty(len(index), np.int64)
        block[block_order] = np.repeat(np.arange(len(block_starts) - 1), np.diff(block_starts))
        centre = blocked[1].position
        point_block = block[blocked[1].atom]
        # level-1 points within the cut of an atom of another block: where a merge was barred
        near = cKDTree(position).query_ball_point(centre, CUTOFFS[0])
        across = np.array([np.any(block[n] != b) for n, b in zip(near, point_block)])
        pairs = cKDTree(centre).query_pairs(CUTOFFS[0], output_type="ndarray")
        barred = int((point_block[pairs[:, 0]] != point_block[pairs[:, 1]]).sum())
        rows.append({
            "case": name, "atoms": len(index), "blocks": len(block_starts) - 1,
            "level1_points_blocked": len(centre), "level1_points_whole": len(whole[1].position),
            "level1_excess": len(centre) / len(whole[1].position) - 1,
            "level2_points_blocked": len(blocked[2].position),
            "level2_points_whole": len(whole[2].position),
            "level1_error_mean_blocked_A": blocked[1].error_mean,
            "level1_error_mean_whole_A": whole[1].error_mean,
            "level1_near_other_block": float(across.mean()),
            "level1_pairs_across_within_cut": barred,
            "level1_pairs_across_fraction": barred / len(centre),
            "seconds_blocked": blocked_s, "seconds_whole": whole_s,
        })
    # 40,000 coincident atoms: the octree splits them into pages, the blocks split each page
    same = np.zeros((40_000, 3))
    order, starts, _ = build_pages(same)
    counts = {}
    for block_atoms in (FINEST_BLOCK_ATOMS, 1 << 15):
        counts[block_atoms] = [
            [len(level.position) for level in page_levels(same[order[a:b]], np.full(b - a, 1.5),
                                                          block_atoms=block_atoms)]
            for a, b in zip(starts[:-1], starts[1:])]
    blocked, whole = (np.sum(counts[k], axis=0) for k in (FINEST_BLOCK_ATOMS, 1 << 15))
    rows.append({
        "case": "40,000 coincident atoms", "atoms": 40_000, "blocks": len(starts) - 1,
        "level1_points_blocked": int(blocked[1]), "level1_points_whole": int(whole[1]),
        "level1_excess": blocked[1] / whole[1] - 1,
        "level2_points_blocked": int(blocked[2]), "level2_points_whole": int(whole[2]),
    })
    return rows


def chart(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [("volume_iou", "volume IoU vs atoms (3 pages)"),
               ("silhouette_iou", "silhouette IoU vs converged"),
               ("ssim", "SSIM vs converged (1 spp)"), ("points_drawn", "points drawn")]
    metrics = [m for m in metrics if any(m[0] in r for r in rows)]
    figure, axes = plt.subplots(1, len(metrics), figsize=(4.5 * len(metrics), 4.2))
    rules = list(dict.fromkeys(r["rule"] for r in rows if r["rule"] != "atoms"))
    atoms = [r for r in rows if r["rule"] == "atoms"]
    for axis, (key, title) in zip(np.atleast_1d(axes), metrics):
        for rule in rules:
            mine = [r for r in rows if r["rule"] == rule]
            axis.plot([r["level"] for r in mine], [r[key] for r in mine], "o-", label=rule)
        if atoms and key in ("ssim", "silhouette_iou"):
            axis.axhline(atoms[0][key], color="k", ls=":", label="level 0, 1 spp")
        axis.set(xlabel="level", title=f"1sva full view: {title}", xticks=LEVELS)
        if key == "points_drawn":
            axis.set_yscale("log")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    print(f"bench: wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()

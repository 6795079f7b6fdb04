"""
Benchmark of stability where methods fail (issue 16): popping along camera paths, where each
clustering method fails, and where the Distance and Frame-rate LOD modes fail.

* ``temporal``: 1sva and 1M4X (assembly 1 each, the ``.lod`` files of ``make bench-render``
  in ``build/bench``) along the issue's 120-frame dolly from the full view to the close view
  and a 120-frame orbit (360° at the full view's distance), rendered in one Blender session
  per data set (``tests/blender_scene.py``'s Scene: pages stay resident between frames, as
  in a user's viewport) at level 0, in Auto (1 px, the default, and on 1sva 4 px) and in
  Distance (the CLI's band: the full view's distance ± a quarter of the radius), element
  colours. Frames and sizes: :data:`TEMPORAL`.
  The change of a frame pair is the mean absolute RGBA difference (0..1 per channel);
  popping is a mode's change minus level 0's over the same pair (what the camera motion
  itself causes). A frame whose Auto selection is level 0 on every page (worked out on the
  CPU, as the engine does) is level 0's image and is not rendered again; the first frame of
  each path is rendered anyway and checked to be equal.
* ``methods``: ``preprocess.levels.page_levels`` with every linkage on real pages (1sva
  assembly 1 and 1f2n assembly 1, level 0 of their ``.lod`` files): per level the points,
  mean and largest displacement, the largest cluster's extent against the cut height
  (single linkage's chaining), and the merges of the raw dendrograms that lie below one of
  their children (centroid/median inversions) and how many of them a cut sees.
* ``modes``: Distance with thresholds and tolerances outside the data (1sva full view:
  points drawn, levels, SSIM against levels 0 and 1), and the Frame-rate mode's level under
  noisy frame times (an injected log-normal timer, no rendering): level against time,
  switches, time to the first switch and levels beyond the one the rate needs, against the
  same controller with its noise guard off.

Writes ``stability_*.csv`` and ``stability_*.png`` to ``--out``. Run with
``make bench-stability`` (about 1½ hours on the shared 2-core machine at a load of 8-10,
llvmpipe; most of it 1sva's and 1M4X's level-0 frames).
"""

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))

from bench_scenes import write_csv  # noqa: E402
from image_metrics import psnr, ssim  # noqa: E402

#: The CLI's view direction (from the data set towards the camera) and Blender's default lens
#: (50 mm on a 36 mm sensor, fitted to the width): the full view is that of ``--view full``.
VIEW_DIRECTION = np.array([0.45, -0.75, 0.48])
HORIZONTAL_FOV = 2 * np.arctan(18 / 50)  # rad
UP = (0.0, 0.0, 1.0)
PATH_FRAMES = 120
#: Data set -> (image size in px, {path: (first, last, count) frames of the 120 rendered,
#: evenly spread}, modes). On this shared 2-core machine (llvmpipe, load average 8-10 while
#: this ran) a 1sva frame took ~17 s at 960×540 and a 1M4X level-0 frame ~45 s even at
#: 480×270 (0.6-2.3 M points drawn: the time goes into points, not pixels). So 1sva's dolly
#: takes every 3rd frame and its orbit every 4th, and 1M4X's dolly 6 frames: a pair spans
#: 3.05, 4.1 or 23.8 frames of the camera's motion.
TEMPORAL = {"1sva": ((960, 540), {"dolly": (0, 119, 40), "orbit": (0, 119, 30)},
                     ("level 0", "auto 1 px", "auto 4 px", "distance")),
            "1M4X": ((480, 270), {"dolly": (0, 119, 6)}, ("level 0", "auto 1 px", "distance"))}
MODES = {"level 0": dict(lod_mode="MANUAL", basic_level=0, render_level=0.0),
         "auto 1 px": dict(lod_mode="AUTO", basic_level=0, error_pixels=1.0),
         "auto 4 px": dict(lod_mode="AUTO", basic_level=0, error_pixels=4.0),
         "distance": dict(lod_mode="DISTANCE", basic_level=0)}  # + the CLI's band (below)
#: Pages of real structures for the clustering methods: .lod, pages taken (by size quantile).
METHOD_PAGES = (("1sva", "1sva-assembly1.lod", (0.0, 0.5, 1.0)),
                ("1f2n", "1f2n-assembly1.lod", (0.5, 1.0)))
#: Frame-rate mode: log-normal σ of the frame times (0.1 ≈ 10 % scatter, 0.5: a factor
#: 0.45–2.2 between the 5th and 95th percentile) and level-0 rates as multiples of the target.
#: (Each 40 s run is ~1,500-5,000 frames; the controller takes ~1-3 ms a frame here.)
NOISE = (0.0, 0.1, 0.3, 0.5)
RATES = (0.8, 0.95, 1.05, 1.2)
TARGET_FPS = 30.0
FRAMERATE_SECONDS = 40.0
SEEDS = 3


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--lods", type=Path, default=ROOT / "build" / "bench",
                        help="where the .lod files are built (and reused; make bench-render's)")
    parser.add_argument("--parts", default="methods,modes,temporal",
                        help="comma-separated: methods, modes (= framerate, distance), temporal")
    parser.add_argument("--only", help="temporal: one data set (1sva or 1M4X)")
    parser.add_argument("--paths", help="temporal: comma-separated paths (dolly, orbit)")
    parser.add_argument("--limit", type=int, help="temporal: at most this many frames a path "
                        "(a quick check)")
    parser.add_argument("--chart-only", action="store_true",
                        help="redraw the charts from the CSV files in --out")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    parts = args.parts.split(",")
    if not args.chart_only:
        from bench_render import ensure_lod

        args.lods.mkdir(parents=True, exist_ok=True)
        for name, file in (("1sva", "1sva.cif.gz"), ("1f2n", "1f2n.cif"), ("1M4X", "1M4X.cif")):
            ensure_lod(args.lods, name, file, "1")  # built once, shared with bench-render
        if "methods" in parts:
            write_csv(args.out / "stability_methods.csv", bench_methods(args.lods))
        if "modes" in parts or "framerate" in parts:
            write_csv(args.out / "stability_framerate.csv", bench_framerate())
        if "modes" in parts or "distance" in parts:
            write_csv(args.out / "stability_distance.csv", bench_distance(args.lods))
        if "temporal" in parts:
            bench_temporal(args.lods, args.out, args.only, args.limit,
                           args.paths.split(",") if args.paths else None)
    chart_all(args.out)
    print(f"bench: results in {args.out}", file=sys.stderr)


# --- temporal ---------------------------------------------------------------------------------

def camera_paths(dataset, size):
    """
    The dolly (full view to close view) and the orbit of a data set, as the CLI frames them.

    Returns
    -------
    dict
        Path name -> (views, projections): lists of ``PATH_FRAMES`` world-to-view and
        view-to-clip matrices (float64, (4, 4)), in Å.
    """
    from blender_scene import look_at, perspective

    centre, radius = bounding_sphere(dataset)
    direction = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    aspect = size[0] / size[1]
    fov_y = 2 * np.arctan(np.tan(HORIZONTAL_FOV / 2) / aspect)
    full = radius / np.sin(HORIZONTAL_FOV / 2) * 1.02  # --view full's distance
    page_centre = (dataset.box_min + dataset.box_max) / 2
    front = int(np.argmax((page_centre - centre) @ direction))
    close = 0.3 * float(np.linalg.norm(dataset.box_max[front] - dataset.box_min[front]))
    t = np.arange(PATH_FRAMES) / (PATH_FRAMES - 1)
    # the distance to the target shrinks geometrically (a constant relative speed, as a
    # user's dolly), the target moves from the centre to the front page in step with it
    distance = full * (close / full) ** t
    progress = (full - distance) / (full - close)
    targets = centre + progress[:, None] * (page_centre[front] - centre)
    dolly = [look_at(target + d * direction, target, UP) for target, d in zip(targets, distance)]
    angle = 2 * np.pi * np.arange(PATH_FRAMES) / PATH_FRAMES
    cos, sin = np.cos(angle), np.sin(angle)
    # about the up axis through the centre, from the full view
    turned = np.stack([cos * direction[0] - sin * direction[1],
                       sin * direction[0] + cos * direction[1],
                       np.full_like(angle, direction[2])], 1)
    orbit = [look_at(centre + full * d, centre, UP) for d in turned]

    def projections(views):
        # near and far planes around the whole data set, so that the dolly's close frames
        # draw all that lies behind the close view, as a viewport's 3D view does
        result = []
        for view in views:
            eye = -view[:3, :3].T @ view[:3, 3]
            reach = float(np.linalg.norm(eye - centre))
            result.append(perspective(fov_y, aspect, max(reach - 1.05 * radius, 1.0),
                                      reach + 1.05 * radius))
        return result

    return {"dolly": (dolly, projections(dolly)), "orbit": (orbit, projections(orbit))}


def bounding_sphere(dataset):
    """Centre (Å, (3,)) and radius (Å) of the data set's bounds, as the CLI takes them."""
    low = np.array(dataset.metadata["bounds"]["min"], np.float64)
    high = np.array(dataset.metadata["bounds"]["max"], np.float64)
    return (low + high) / 2, float(np.linalg.norm(high - low) / 2)


def bench_temporal(lods, out, only, limit=None, paths=None):
    """Render every path in every mode; writes stability_temporal.csv (per frame pair) and
    stability_temporal_summary.csv, data set by data set."""
    from blender_scene import Scene

    from molod_addon.core.dataset import Dataset

    pairs = read_rows(out / "stability_temporal.csv")  # other data sets' rows are kept
    summary = read_rows(out / "stability_temporal_summary.csv")
    scene = None
    for name, (size, counts, modes) in TEMPORAL.items():
        if only and name != only:
            continue
        lod = lods / f"{name}-assembly1.lod"
        dataset = Dataset(lod)
        if scene is None:
            scene = Scene()
        holder = scene.add(lod)
        centre, radius = bounding_sphere(dataset)
        full = radius / np.sin(HORIZONTAL_FOV / 2) * 1.02
        band = dict(distance_threshold=full, distance_tolerance=radius / 4)  # the CLI's
        for path, (views, projections) in camera_paths(dataset, size).items():
            if path not in counts or (paths and path not in paths):
                continue
            first, last, count = counts[path]
            frames = np.unique(np.round(np.linspace(first, last, count))
                               .astype(int)).tolist()[:limit]
            step = (last - first) / (count - 1)  # mean frames of motion a pair
            # the rows of what is rendered again go, those of other paths stay
            pairs = [r for r in pairs if (r["data_set"], r["path"]) != (name, path)]
            summary = [r for r in summary if (r["data_set"], r["path"]) != (name, path)]
            reference = None
            for mode in modes:
                settings = MODES[mode]
                settings = dict(settings, **(band if mode == "distance" else {}))
                for key, value in settings.items():
                    setattr(holder.molod, key, value)
                started = time.perf_counter()
                result = render_path(scene, dataset, holder, mode, views, projections, frames,
                                     size, reference)
                if mode == "level 0":
                    reference = result
                rows = pair_rows(name, path, mode, size, step, frames, result, reference)
                pairs += rows
                summary.append(summarise(rows, result, reference, name, path, mode, size, step))
                print(f"bench: {name} {path} {mode}: {time.perf_counter() - started:.0f} s, "
                      f"{summary[-1]}", file=sys.stderr)
                write_csv(out / "stability_temporal.csv", pairs)
                write_csv(out / "stability_temporal_summary.csv", summary)
        scene.scene.collection.objects.unlink(holder)  # the next data set alone


def render_path(scene, dataset, holder, mode, views, projections, frames, size, reference):
    """
    One mode along one path.

    Returns
    -------
    dict
        ``change``: (len(frames) - 1,) mean absolute RGBA difference of consecutive frames;
        ``ssim``: (len(frames),) SSIM against level 0's frame (None for level 0);
        ``points``, ``levels``: points drawn and {level: points} per frame; ``images``:
        level 0's frames (float16, for the SSIM of the other modes); ``reused``: frames
        taken from level 0 because the selection was level 0 everywhere.
    """
    from molod_addon.core.selection import select_pages

    from molod_addon.core.lod import LodSettings

    result = {"change": [], "ssim": [], "points": [], "levels": [], "images": [], "reused": 0}
    previous = None
    for index, frame in enumerate(frames):
        view, projection = views[frame], projections[frame]
        same = False
        if mode.startswith("auto") and reference is not None:
            selection = select_pages(dataset, LodSettings(mode="AUTO",
                                                          error_pixels=holder.molod.error_pixels),
                                     view, projection, size[1])
            same = not (selection.fine.any() or selection.blend.any())
        if same and index > 0:
            # the engine would draw exactly level 0's selection: level 0's image
            colour = reference["images"][index].astype(np.float32)
            stats = {"points_drawn": reference["points"][index],
                     "points_drawn_per_level": reference["levels"][index]}
            result["reused"] += 1
        else:
            rendered = scene.render(view, projection, size)
            colour, stats = rendered["colour"], rendered["stats"]
            if not np.isfinite(colour).all():
                raise RuntimeError(f"{mode}: frame {frame} has non-finite pixels")
            if same:  # the first frame: check that a level-0 selection is level 0's image
                assert np.abs(colour - reference["images"][0]).max() < 1e-3, mode
        colour = np.asarray(colour, np.float32)
        if previous is not None:
            result["change"].append(float(np.abs(colour.astype(np.float64) - previous).mean()))
        previous = colour
        result["points"].append(int(stats["points_drawn"]))
        result["levels"].append({str(k): int(v) for k, v in
                                 stats["points_drawn_per_level"].items() if v})
        if reference is None:
            result["images"].append(colour.astype(np.float16))
        else:
            result["ssim"].append(ssim(colour, reference["images"][index].astype(np.float32)))
    return result


def pair_rows(name, path, mode, size, step, frames, result, reference):
    """One row per frame pair: the mode's change, level 0's, the excess and its fraction."""
    rows = []
    for k, change in enumerate(result["change"]):
        motion = reference["change"][k]
        rows.append({
            "data_set": name, "path": path, "mode": mode, "width": size[0], "height": size[1],
            "frame_step": round(step, 2), "frame": frames[k + 1], "change": change,
            "level0_change": motion, "excess": change - motion,
            "excess_fraction": (change - motion) / motion if motion > 0 else 0.0,
            "ssim_vs_level0": result["ssim"][k + 1] if result["ssim"] else 1.0,
            "points_drawn": result["points"][k + 1],
            "levels": ";".join(f"{k}:{v}" for k, v in sorted(result["levels"][k + 1].items())),
        })
    return rows


def summarise(rows, result, reference, name, path, mode, size, step):
    fraction = np.array([r["excess_fraction"] for r in rows])
    excess = np.array([r["excess"] for r in rows])
    levels = sorted({int(k) for frame in result["levels"] for k in frame})
    return {
        "data_set": name, "path": path, "mode": mode, "width": size[0], "height": size[1],
        "frames": len(rows) + 1, "frame_step": round(step, 2),
        "level0_change_median": float(np.median(reference["change"])),
        "change_median": float(np.median([r["change"] for r in rows])),
        "excess_max": float(excess.max()),
        "excess_fraction_median": float(np.median(fraction)),
        "excess_fraction_max": float(fraction.max()),
        "pairs_over_motion": int((fraction >= 1).sum()),
        "pairs_positive": int((excess > 1e-6).sum()),
        "ssim_min": float(min(result["ssim"])) if result["ssim"] else 1.0,
        "points_fraction_mean": float(np.mean(np.array(result["points"])
                                              / np.array(reference["points"]))),
        "levels_drawn": " ".join(map(str, levels)),
        "frames_reused": result["reused"],
    }


# --- clustering methods ---------------------------------------------------------------------

def bench_methods(lods):
    """Each linkage on real pages: per page and level, the points, displacement, largest
    cluster extent, and the raw dendrograms' inversions (see :func:`inversions`)."""
    from preprocess import levels as levels_module
    from preprocess.levels import CUTOFFS, FINEST_BLOCK_ATOMS, METHODS, page_levels
    from preprocess.lodfile import LodFile

    # the radius rule sets the displacement's |R - r_i| term (not the clusters)
    rule = getattr(levels_module, "DEFAULT_RADIUS_RULE", "eq3.2")
    from preprocess.pointcode import unpack_points

    rows = []
    for name, file, quantiles in METHOD_PAGES:
        lod = LodFile(lods / file)
        sizes = lod.pages["count"][:, 0]
        order = np.argsort(sizes, kind="stable")
        chosen = sorted({int(order[round(q * (len(order) - 1))]) for q in quantiles})
        for page in chosen:
            position, radius = (np.asarray(a, np.float64)
                                for a in unpack_points(lod.points(page, 0))[:2])
            for method in METHODS:
                started = time.perf_counter()
                levels = page_levels(position, radius, method)
                seconds = time.perf_counter() - started
                extent = cluster_extents(levels, position)
                counts = inversions(position, method, CUTOFFS, FINEST_BLOCK_ATOMS, levels)
                for level, points in enumerate(levels):
                    rows.append({
                        "data_set": name, "page": page, "page_atoms": len(position),
                        "method": method, "radius_rule": rule, "seconds": seconds,
                        "level": level,
                        "cutoff_A": 0.0 if level == 0 else (CUTOFFS[level - 1]
                                                            if level <= len(CUTOFFS) else -1.0),
                        "points": len(points.position),
                        "points_fraction": len(points.position) / len(position),
                        "error_mean_A": points.error_mean, "error_max_A": points.error_max,
                        "largest_extent_A": extent[level][0],
                        "largest_cluster_atoms": extent[level][1],
                        **counts[level],
                    })
                print(f"bench: {name} page {page} ({len(position)} atoms) {method}: "
                      f"{seconds:.1f} s, level 1 {len(levels[1].position)} points, "
                      f"{levels[1].error_mean:.1f} Å", file=sys.stderr)
    return rows


def cluster_extents(levels, position):
    """
    Per level, the largest distance of an atom from its cluster's centre (Å) and the size
    of that largest-extent cluster (atoms): a cut at h Å that merges clusters whose centres
    lie within h gives extents of a few h; chaining gives a cluster far wider than its cut.

    Returns
    -------
    list of (float, int), one per level
    """
    cluster = np.arange(len(position))  # each atom's point in the current level
    result = []
    for level, points in enumerate(levels):
        if level > 0:
            cluster = levels[level - 1].parent[cluster]
        distance = np.linalg.norm(position - points.position[cluster], axis=1)
        widest = np.zeros(len(points.position))
        np.maximum.at(widest, cluster, distance)
        largest = int(np.argmax(widest))
        result.append((float(widest[largest]), int(np.sum(cluster == largest))))
    return result


def inversions(position, method, cutoffs, block_atoms, levels):
    """
    Inversions of the raw dendrograms that :func:`preprocess.levels.page_levels` cuts (the
    atoms of each finest block, then the level-1 centres), before ``_monotone_heights``
    raises every merge to its subtree's largest height.

    Returns
    -------
    list of dict, one per level
        ``inversions``: merges of the dendrogram behind this level (level 1: the blocks',
        coarser: the centres') whose height lies below one of their children's;
        ``inversion_depth_max_A``: the largest such drop (Å); ``merges_raised_across_cut``:
        merges below this level's cut that the monotone heights lift above it, i.e. the
        merges the level does not make because of an inversion.
    """
    import fastcluster

    from preprocess.levels import _monotone_heights
    from preprocess.octree import build_pages

    def dendrogram(points):
        n = len(points)
        if n < 2:
            empty = np.zeros(0)
            return empty, empty, empty
        linkage = fastcluster.linkage_vector(points, method=method)
        left, right = linkage[:, 0].astype(np.int64), linkage[:, 1].astype(np.int64)
        height = linkage[:, 2]
        child = np.full(n - 1, -np.inf)
        for side in (left, right):
            inner = side >= n
            child[inner] = np.maximum(child[inner], height[side[inner] - n])
        return height, child, _monotone_heights(left, right, height, n)

    order, starts, _ = build_pages(position.astype(np.float32), block_atoms)
    blocks = [dendrogram(position[order[a:b]]) for a, b in zip(starts[:-1], starts[1:])]
    finest = tuple(np.concatenate(parts) for parts in zip(*blocks))
    coarse = dendrogram(levels[1].position)
    result = [{"inversions": 0, "inversion_depth_max_A": 0.0, "merges_raised_across_cut": 0}]
    for level in range(1, len(levels)):
        height, child, monotone = finest if level == 1 else coarse
        inverted = height < child
        cut = cutoffs[level - 1] if level <= len(cutoffs) else np.inf
        result.append({
            "inversions": int(inverted.sum()),
            "inversion_depth_max_A": float((child - height)[inverted].max()) if inverted.any()
            else 0.0,
            "merges_raised_across_cut": int(((height <= cut) & (monotone > cut)).sum()),
        })
    return result


# --- LOD modes --------------------------------------------------------------------------------

def bench_distance(lods):
    """Distance on 1sva's full view (960×540) with thresholds and tolerances inside and
    outside the data: what it draws and how far that is from levels 0 and 1."""
    from blender_scene import Scene

    from molod_addon.core.dataset import Dataset
    from molod_addon.core.lod import LodSettings
    from molod_addon.core.selection import select_pages

    size = TEMPORAL["1sva"][0]
    lod = lods / "1sva-assembly1.lod"
    dataset = Dataset(lod)
    views, projections = camera_paths(dataset, size)["dolly"]
    view, projection = views[0], projections[0]
    centre, radius = bounding_sphere(dataset)
    full = radius / np.sin(HORIZONTAL_FOV / 2) * 1.02
    eye = -view[:3, :3].T @ view[:3, 3]
    near = float(np.linalg.norm(eye - centre)) - radius  # the bounding sphere's front, Å
    variants = [
        ("level 0", dict(lod_mode="MANUAL", render_level=0.0)),
        ("level 1", dict(lod_mode="MANUAL", render_level=1.0)),
        ("CLI band (view distance ± r/4)", dict(distance_threshold=full,
                                                 distance_tolerance=radius / 4)),
        ("threshold 0 / tolerance 0", dict(distance_threshold=0.0, distance_tolerance=0.0)),
        ("threshold 10 Å / tolerance 5 Å", dict(distance_threshold=10.0, distance_tolerance=5.0)),
        ("threshold 1e6 Å / tolerance 100 Å", dict(distance_threshold=1e6,
                                                   distance_tolerance=100.0)),
        ("threshold 1e9 Å / tolerance 1e9 Å", dict(distance_threshold=1e9,
                                                   distance_tolerance=1e9)),
        ("view distance / tolerance 1e6 Å", dict(distance_threshold=full,
                                                 distance_tolerance=1e6)),
        ("view distance / tolerance 0", dict(distance_threshold=full, distance_tolerance=0.0)),
    ]
    scene = Scene()
    holder = scene.add(lod)
    images, rows = {}, []
    for label, settings in variants:
        settings = dict({"lod_mode": "DISTANCE", "basic_level": 0}, **settings)
        for key, value in settings.items():
            setattr(holder.molod, key, value)
        frame = scene.render(view, projection, size)
        colour = np.asarray(frame["colour"], np.float32)
        images[label] = colour
        lod_settings = LodSettings(mode=settings["lod_mode"],
                                   render_level=settings.get("render_level", 0.0),
                                   distance_threshold=settings.get("distance_threshold", 500.0),
                                   distance_tolerance=settings.get("distance_tolerance", 100.0))
        selection = select_pages(dataset, lod_settings, view, projection, size[1])
        stats = frame["stats"]
        rows.append({
            "variant": label, "threshold_A": settings.get("distance_threshold", ""),
            "tolerance_A": settings.get("distance_tolerance", ""),
            "data_near_A": near, "data_far_A": near + 2 * radius,
            "pages_visible": len(selection.pages),
            "pages_fine_level0": int((selection.fine == 0).sum()),
            "pages_fine_level1": int((selection.fine == 1).sum()),
            "points_drawn": int(stats["points_drawn"]),
            "points_per_level": ";".join(f"{k}:{v}" for k, v in
                                         sorted(stats["points_drawn_per_level"].items()) if v),
            "finite": bool(np.isfinite(colour).all()),
            "coverage": float((colour[..., 3] > 0.5).mean()),
            "ssim_vs_level0": ssim(colour, images["level 0"]),
            "psnr_vs_level0": psnr(colour, images["level 0"]),
            "ssim_vs_level1": ssim(colour, images["level 1"]) if "level 1" in images else "",
        })
        print(f"bench: distance {rows[-1]}", file=sys.stderr)
    return rows


def bench_framerate():
    """The Frame-rate mode under noisy frame times (no rendering): for each noise and each
    level-0 rate (a multiple of the target; each level doubles it), ``SEEDS`` runs of
    ``FRAMERATE_SECONDS`` with the mode as it is and with its noise guard off
    (FRAME_CONFIDENCE = 0: the median of the last window alone decides)."""
    from molod_addon.core import lod

    rows = []
    guard = lod.FRAME_CONFIDENCE
    for controller in ("molod", "no noise guard"):
        lod.FRAME_CONFIDENCE = guard if controller == "molod" else 0.0
        try:
            for sigma in NOISE:
                for rate in RATES:
                    needed = max(0, int(np.ceil(np.log2(1 / rate) - 1e-9)))
                    for seed in range(SEEDS):
                        levels, times = noisy_run(rate * TARGET_FPS, sigma, seed)
                        levels, times = np.array(levels), np.array(times)
                        switches = np.flatnonzero(np.diff(levels) != 0)
                        rows.append({
                            "controller": controller, "noise_sigma": sigma,
                            "rate_over_target": rate, "needed_level": needed, "seed": seed,
                            "frames": len(levels), "final_level": int(levels[-1]),
                            "switches": len(switches),
                            "first_switch_s": float(times[switches[0] + 1])
                            if len(switches) else "",
                            "levels_beyond_needed": int(levels[-1]) - needed,
                            "seconds_below_needed": float(
                                np.diff(times, prepend=0.0)[levels < needed].sum()),
                        })
        finally:
            lod.FRAME_CONFIDENCE = guard
    return rows


def noisy_run(fps_level0, sigma, seed, seconds=FRAMERATE_SECONDS, top_level=7):
    """
    Frames whose times scatter log-normally (σ = `sigma`) about 1 / (fps_level0 · 2^level),
    fed to a :class:`~molod_addon.core.lod.FrameRateLevel` for `seconds`, as the engine
    feeds it (each frame's own duration, the clock advancing by it).

    Returns
    -------
    levels, times : list of int, list of float
        The level after each frame and the time (s) each frame ended.
    """
    from molod_addon.core.lod import FrameRateLevel

    rng = np.random.default_rng(seed)
    controller, now = FrameRateLevel(basic_level=0, top_level=top_level), 0.0
    levels, times = [], []
    while now < seconds:
        mean = 1 / (fps_level0 * 2.0 ** controller.level)
        duration = float(rng.lognormal(np.log(mean), sigma)) if sigma else mean
        now += duration
        levels.append(controller.update(duration, now, TARGET_FPS))
        times.append(now)
    return levels, times


# --- output -----------------------------------------------------------------------------------

def read_rows(path):
    """The rows of a CSV written here, numbers as floats (empty list if there is none)."""
    if not path.is_file():
        return []
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))

    def value(key, text):
        if key in TEXT_COLUMNS:
            return text
        for kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        return text

    return [{k: value(k, v) for k, v in row.items()} for row in rows]


#: Columns that stay text when read back (a level list "0" is no number).
TEXT_COLUMNS = {"data_set", "path", "mode", "levels", "levels_drawn", "variant",
                "points_per_level", "controller", "radius_rule"}


def chart_all(out):
    import matplotlib

    matplotlib.use("Agg")
    pairs = read_rows(out / "stability_temporal.csv")
    if pairs:
        chart_temporal(pairs, out / "stability_temporal.png")
    methods = read_rows(out / "stability_methods.csv")
    if methods:
        chart_methods(methods, out / "stability_methods.png")
    framerate = read_rows(out / "stability_framerate.csv")
    distance = read_rows(out / "stability_distance.csv")
    if framerate or distance:
        chart_modes(framerate, distance, out / "stability_modes.png")


def chart_temporal(rows, path):
    import matplotlib.pyplot as plt

    keys = [(d, p) for d in TEMPORAL for p in ("dolly", "orbit")
            if any(r["data_set"] == d and r["path"] == p for r in rows)]
    figure, axes = plt.subplots(3, len(keys), figsize=(4.6 * len(keys), 10), squeeze=False)
    colours = {"level 0": "black", "auto 1 px": "tab:blue", "auto 4 px": "tab:green",
               "distance": "tab:orange"}
    for column, (name, camera) in enumerate(keys):
        mine = [r for r in rows if r["data_set"] == name and r["path"] == camera]
        for mode, colour in colours.items():
            ours = [r for r in mine if r["mode"] == mode]
            if not ours:
                continue
            frame = [r["frame"] for r in ours]
            axes[0, column].plot(frame, [r["change"] for r in ours], color=colour, lw=1,
                                 label=mode)
            if mode != "level 0":
                axes[1, column].plot(frame, [r["excess_fraction"] for r in ours],
                                     color=colour, lw=1, label=mode)
                # where along the path coarse levels are drawn, and what they cost in accuracy
                axes[2, column].plot(frame, [r["ssim_vs_level0"] for r in ours],
                                     color=colour, lw=1, label=mode)
        first = mine[0]
        axes[0, column].set(title=f"{name} {camera} ({int(first['width'])}×"
                                  f"{int(first['height'])}, a pair = "
                                  f"{first['frame_step']:.3g} frames)", ylabel="change per pair (mean |ΔRGBA|)")
        axes[1, column].axhline(1, color="red", ls="--", lw=0.8)
        axes[1, column].axhline(0, color="grey", lw=0.6)
        axes[1, column].set(ylabel="popping / level 0's change")
        axes[2, column].set(xlabel="frame of the 120-frame path",
                            ylabel="SSIM against level 0's frame")
        for axis in axes[:, column]:
            axis.grid(alpha=0.3)
            axis.legend(fontsize=7)
    figure.suptitle("Popping along the paths: a mode's change less level 0's\n(red: the "
                    "camera motion's own change)", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def chart_methods(rows, path):
    import matplotlib.pyplot as plt

    from preprocess.levels import METHODS

    figure, axes = plt.subplots(1, 4, figsize=(19, 4.5))
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        levels = sorted({int(r["level"]) for r in mine})
        atoms = {(r["data_set"], r["page"]): r["page_atoms"] for r in mine}
        total = sum(atoms.values())

        def weighted(key, level):
            ours = [r for r in mine if r["level"] == level]
            return sum(r[key] * r["page_atoms"] for r in ours) / total

        points = [sum(r["points"] for r in mine if r["level"] == l) / total for l in levels]
        axes[0].semilogy(levels, points, "o-", label=method)
        line, = axes[1].semilogy(levels[1:], [weighted("error_mean_A", l) for l in levels[1:]],
                                 "o-", label=f"{method} mean")
        axes[1].semilogy(levels[1:], [max(r["error_max_A"] for r in mine if r["level"] == l)
                                      for l in levels[1:]], "^:", color=line.get_color(),
                         label=f"{method} max")
        cut = [l for l in levels if 1 <= l <= 6]
        axes[2].plot(cut, [max(r["largest_extent_A"] / r["cutoff_A"] for r in mine
                               if r["level"] == l) for l in cut], "o-", label=method)
        # the raw inversions of the atoms' (level 1) and the centres' dendrogram (coarser
        # levels: one dendrogram, the same count at every level), and the merges a cut loses
        raw = [sum(r["inversions"] for r in mine if r["level"] == l) for l in (1, 2)]
        axes[3].bar(np.array(cut) + 0.2 * (METHODS.index(method) - 1.5),
                    [sum(r["merges_raised_across_cut"] for r in mine if r["level"] == l)
                     for l in cut], width=0.2,
                    label=f"{method} ({raw[0]:,.0f} + {raw[1]:,.0f} inversions)")
    axes[0].set(xlabel="level", ylabel="points / atoms", title="coarsening (points per level)")
    axes[1].set(xlabel="level", ylabel="displacement (Å)",
                title="mean (o) and largest (^) displacement")
    axes[2].set(xlabel="level (cut 2^level Å)", ylabel="largest cluster extent / cut height",
                title="chaining: widest cluster against its cut")
    axes[3].set(xlabel="level", ylabel="merges under the cut lifted above it",
                title="centroid/median inversions: merges a cut loses")
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    pages = sorted({(r["data_set"], int(r["page"]), int(r["page_atoms"])) for r in rows})
    figure.suptitle("Clustering methods on real pages: "
                    + ", ".join(f"{d} page {p} ({a:,} atoms)" for d, p, a in pages), fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def chart_modes(framerate, distance, path):
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(17, 4.8))
    # level against time for one rate that needs level 1 and one that needs none
    for sigma, style in zip(NOISE, ("-", "--", "-.", ":")):
        for rate, colour in ((0.8, "tab:blue"), (1.05, "tab:red")):
            levels, times = noisy_run(rate * TARGET_FPS, sigma, seed=0)
            axes[0].step(times, np.array(levels) + 0.03 * NOISE.index(sigma), where="post",
                         ls=style, color=colour, lw=1.2,
                         label=f"{rate:g}× target, σ {sigma:g}")
    axes[0].set(xlabel="time (s)", ylabel="level", title="Frame rate mode: level against time "
                "(seed 0)", ylim=(-0.2, 1.6))
    if framerate:
        for controller, marker in (("molod", "o-"), ("no noise guard", "x--")):
            for rate in (0.8, 1.05, 1.2):
                mine = [r for r in framerate if r["controller"] == controller
                        and r["rate_over_target"] == rate]
                beyond = [np.mean([r["levels_beyond_needed"] for r in mine
                                   if r["noise_sigma"] == s]) for s in NOISE]
                axes[1].plot(NOISE, beyond, marker, label=f"{controller}, {rate:g}× target")
    axes[1].set(xlabel="noise σ of log frame time", ylabel="levels beyond the needed one "
                f"(mean of {SEEDS} runs)", title=f"over-coarsening within {FRAMERATE_SECONDS:g} s")
    if distance:
        labels = [r["variant"] for r in distance]
        y = np.arange(len(labels))
        axes[2].barh(y - 0.2, [r["ssim_vs_level0"] for r in distance], 0.4, label="SSIM vs level 0")
        axes[2].barh(y + 0.2, [r["ssim_vs_level1"] if r["ssim_vs_level1"] != "" else 0
                               for r in distance], 0.4, label="SSIM vs level 1")
        axes[2].set_yticks(y, labels, fontsize=7)
        axes[2].invert_yaxis()
        axes[2].set(xlim=(0.6, 1.0), xlabel="SSIM", title="Distance: thresholds outside the data "
                    "(1sva full view)")
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.legend(fontsize=6)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


if __name__ == "__main__":
    main()

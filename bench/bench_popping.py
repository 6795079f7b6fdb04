"""
Benchmark of popping when copies turn whole (issue 26 item 2): how much the picture jumps
when a copy of a data set switches from per-page drawing to being drawn as a whole
(``core/wholes.py``: level 0 above the page, its pages' coarsest spheres; level 1, a few
spheres; level 2, one sphere), and between whole levels, as the camera flies away.

Three flights (:data:`FLIGHTS`) away from instanced assemblies 1 (built as ``make
bench-scale`` builds them, cached in ``build/bench/popping``): one copy of 1M4X, a 2 × 2 × 2
lattice of it (Empties of the one file, as ``--grid 2`` places them), and one copy of 1f2n.
Each starts at :data:`START` times the full view's distance (the CLI's view direction and
lens) and moves back :data:`GROWTH` times farther a frame for :data:`FRAMES` frames, in one
Blender session per flight and mode (``tests/blender_scene.py``'s Scene with a user's
defaults: ambient occlusion, edges, chain colours; pages stay resident between frames, as
in a viewport), at :data:`SIZE`:

* **Auto** (1 px, the default), which draws far copies whole;
* **the reference**, a fixed level (:data:`REFERENCE_LEVEL`, ``--reference-level``), drawn
  page by page in every frame (Manual mode never draws a copy whole). Level 0 is too slow
  here: one frame of the lattice at level 0 took 161 s on this 2-core llvmpipe machine.

The change of a frame pair is the mean absolute RGB difference (0..1 per channel) over the
pixels covered (alpha > 0) in either frame, and 1 − SSIM over the pixels near them
(:func:`image_metrics.near_covered`). Each frame's kind of drawing per copy comes from
:func:`molod_addon.core.selection.select_copies` (``wholes=True``, as the engine plans it)
for the same camera and copies: a pair where a copy's kind changes (per page → whole level
k, whole k → k + 1) is a switch. Popping is measured two ways:

* **against motion**: the reference's change is what the motion alone causes at one level;
  Auto's change less the reference's is popping (at ×1.07 a frame the motion changes most
  covered pixels of these small pictures, so this measure is coarse);
* **the levels' change alone** (``still_*``): each Auto frame after the first is rendered
  again at the same camera with a budget (:func:`held_budgets`) under which every copy is
  drawn as it was in the frame before; the two images differ by what the change of levels
  and kinds did, without any motion. A switch's figure is set against the pairs where only
  pages' levels moved (``page_blends``).

At the first frame where every copy is whole at level 0 the bench also draws the copies
page by page at the coarsest level (Manual) and counts the pixels that differ
(:func:`whole_against_pages`).

Writes ``popping.csv`` (one row per frame pair), ``popping_summary.csv`` (per flight) and
``popping.png`` to ``--out``. Run with ``make bench-popping`` (about 7 minutes on the shared
2-core machine, llvmpipe).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import read_csv, write_csv  # noqa: E402
from image_metrics import near_covered, ssim  # noqa: E402

#: Image size, px: small, as llvmpipe on 2 shared cores is slow.
SIZE = (320, 180)
#: Frames of each flight, the distance's growth a frame, and the first frame's distance in
#: full-view distances: from copies drawn page by page at levels 0-3 to one sphere each.
FRAMES, GROWTH, START = 56, 1.07, 1.5
#: Flight name -> (structure in ``shared/data``, its assembly 1 built instanced; copies along
#: each axis). 1f2n's copies turn whole at level 1 straight from pages at levels 4-5.
FLIGHTS = {"1M4X": ("1M4X.cif", 1), "1M4X 2x2x2": ("1M4X.cif", 2), "1f2n": ("1f2n.cif", 1)}
#: The reference's fixed level (Manual): 0.5 s a frame of one 1M4X here, 3.6 s of its 2×2×2
#: lattice, whose frame at level 0 took 161 s.
REFERENCE_LEVEL = 3
#: The CLI's view direction (from the data set towards the camera) and lens (50 mm on a
#: 36 mm sensor, fitted to the width).
VIEW_DIRECTION = np.array([0.45, -0.75, 0.48])
HORIZONTAL_FOV = 2 * np.arctan(18 / 50)  # rad
UP = (0.0, 0.0, 1.0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--frames", type=int, default=FRAMES)
    parser.add_argument("--reference-level", type=int, default=REFERENCE_LEVEL)
    parser.add_argument("--flights", default=",".join(FLIGHTS),
                        help=f"comma-separated, of {', '.join(FLIGHTS)}")
    parser.add_argument("--chart-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.chart_only:
        pairs, summary = [], []
        for name in args.flights.split(","):
            source, grid = FLIGHTS[name]
            lod = _lod(ROOT / "build" / "bench" / "popping", source)
            rows = flight(lod, name, grid, args.frames, args.reference_level)
            pairs += rows
            summary.append(summarise(rows, name))
            print(f"bench: {summary[-1]}", file=sys.stderr)
            write_csv(args.out / "popping.csv", pairs)
            write_csv(args.out / "popping_summary.csv", summary)
    chart(args.out)
    print(f"bench: results in {args.out}", file=sys.stderr)


def _lod(cache, source):
    """Assembly 1 of `source` (a file in ``shared/data``), instanced, built as bench_scale
    builds it (and reused)."""
    from bench_scale import _build

    cache.mkdir(parents=True, exist_ok=True)
    path, _ = _build(cache, source.split(".")[0], source, "instanced")
    return path.resolve()


def cameras(low, high, grid, size, frames):
    """
    The flight away from a `grid`³ lattice of a data set with bounds `low` .. `high` (Å).

    Returns
    -------
    views, projections : list of ndarray, shape=(4, 4)
        World (Å) to view and view to clip, one each a frame; near and far planes around
        the whole lattice.
    distances : ndarray, shape=(frames,)
        The camera's distance from the lattice's centre, Å.
    """
    from blender_scene import look_at, perspective

    centre = (low + high) / 2 + (high - low) * (grid - 1) / 2
    radius = float(np.linalg.norm(high - low) / 2 * grid)
    aspect = size[0] / size[1]
    fov_y = 2 * np.arctan(np.tan(HORIZONTAL_FOV / 2) / aspect)
    full = radius / np.sin(HORIZONTAL_FOV / 2) * 1.02  # --view full's distance
    direction = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    distances = START * full * GROWTH ** np.arange(frames)
    views = [look_at(centre + d * direction, centre, UP) for d in distances]
    projections = [perspective(fov_y, aspect, max(d - 1.05 * radius, 1.0), d + 1.05 * radius)
                   for d in distances]
    return views, projections, distances


def drawing_kinds(dataset, models, views, projections, height, error_pixels=1.0):
    """The kind of drawing of each copy in each frame, as Auto (`error_pixels`) plans it: -1
    page by page, k ≥ 0 whole at level k above the page (int64, (frames, copies)); and the
    levels its pages are drawn at (a sorted list of ints a frame)."""
    from molod_addon.core.lod import LodSettings
    from molod_addon.core.selection import select_copies

    kinds, levels = [], []
    for view, projection in zip(views, projections):
        selection = select_copies(dataset, LodSettings(mode="AUTO", error_pixels=error_pixels),
                                  view @ models, projection,
                                  height, wholes=True)
        kinds.append(selection.whole)
        drawn = np.concatenate([selection.fine, (selection.fine + 1)[selection.blend > 0]])
        levels.append(sorted(set(drawn.tolist())))
    return np.array(kinds), levels


def held_budgets(dataset, models, views, projections, height, kinds):
    """
    Per frame after the first, an Auto budget (px) that draws each copy at the frame's
    camera as the frame before drew it: ``1 / GROWTH`` (the pixels a level's error covers
    shrink by about that a frame), or a little less where the copies' nearest points come
    closer than that (the first of ``GROWTH ** -1.0 .. -1.5`` whose kinds match; the last
    tried if none does, which the rows say).

    Returns
    -------
    budgets : list of float
    matches : list of bool
    """
    budgets, matches = [], []
    for index in range(1, len(views)):
        for power in np.linspace(1.0, 1.5, 11):
            budget = GROWTH ** -power
            kind, _ = drawing_kinds(dataset, models, views[index:index + 1],
                                    projections[index:index + 1], height, budget)
            if (kind[0] == kinds[index - 1]).all():
                break
        budgets.append(float(budget))
        matches.append(bool((kind[0] == kinds[index - 1]).all()))
    return budgets, matches


def _render(lod, grid, low, high, settings, views, projections, size, held=None):
    """
    Every frame of one mode in one Blender session.

    Parameters
    ----------
    held : list of float, optional
        Auto: also render each frame after the first with this budget (px, a frame each:
        :func:`held_budgets`) before it: the same camera with the levels of the frame
        before, so that the two differ by the change of levels alone, without the motion.

    Returns
    -------
    images, stats : list
        RGBA images (float32, (h, w, 4)) and their statistics, a frame each.
    held : list
        The frames with the earlier levels (None for the first frame, or unless `held`).
    """
    from blender_scene import Scene

    from molod_addon.blender.scene import place_lattice

    scene = Scene(plain=False)  # a user's defaults: AO, edges, chain colours
    holder = scene.add(lod, **settings)
    empties = [holder, *place_lattice(holder, grid, low, high)]
    images, stats, earlier = [], [], []

    def render(view, projection, error_pixels=None):
        if error_pixels is not None:
            for empty in empties:
                empty.molod.error_pixels = error_pixels
        frame = scene.render(view, projection, size)
        colour = np.asarray(frame["colour"], np.float32)
        if not np.isfinite(colour).all():
            raise RuntimeError(f"{lod}: a frame with non-finite pixels ({settings})")
        return colour, frame["stats"]

    for index, (view, projection) in enumerate(zip(views, projections)):
        if held and index > 0:
            earlier.append(render(view, projection, held[index - 1])[0])
            colour, frame_stats = render(view, projection, 1.0)
        else:
            earlier.append(None)
            colour, frame_stats = render(view, projection)
        images.append(colour)
        stats.append(frame_stats)
    return images, stats, earlier


def changes(images, befores=None):
    """Per consecutive pair of `images` (or each image against its counterpart in
    `befores`): mean absolute RGB difference over the pixels covered in either, and 1 − SSIM
    over the pixels near them."""
    result = []
    for before, after in (zip(images, images[1:]) if befores is None else zip(befores, images)):
        covered = (before[..., 3] > 0) | (after[..., 3] > 0)
        near = near_covered(before[..., 3], after[..., 3])
        difference = np.abs(after[..., :3].astype(np.float64) - before[..., :3]).mean(axis=2)
        result.append((float(difference[covered].mean()) if covered.any() else 0.0,
                       1.0 - ssim(before, after, near) if near.any() else 0.0))
    return result


def _kind_name(kind):
    return "page" if kind < 0 else f"whole {kind}"


def flight(lod, name, grid, frames, reference_level, size=SIZE):
    """One flight in Auto and at the reference level: a row per frame pair."""
    from molod_addon.core.dataset import Dataset
    from molod_addon.core.placement import lattice_offsets

    dataset = Dataset(lod)
    low, high = (np.array(dataset.metadata["bounds"][key], np.float64) for key in ("min", "max"))
    views, projections, distances = cameras(low, high, grid, size, frames)
    offsets = lattice_offsets(grid, low, high)
    models = np.repeat(np.eye(4)[None], len(offsets), axis=0)
    models[:, :3, 3] = offsets  # the Scene's Empties: scale 1 (Å), the lattice's places
    kinds, levels = drawing_kinds(dataset, models, views, projections, size[1])
    budgets, matches = held_budgets(dataset, models, views, projections, size[1], kinds)
    modes = {"auto": dict(lod_mode="AUTO"),
             "reference": dict(lod_mode="MANUAL", render_level=float(reference_level))}
    rendered = {}
    for mode, settings in modes.items():
        started = time.perf_counter()
        rendered[mode] = _render(lod, grid, low, high, settings, views, projections, size,
                                 held=budgets if mode == "auto" else None)
        print(f"bench: {name} {mode}: {frames} frames in {time.perf_counter() - started:.0f} s",
              file=sys.stderr)
    auto, reference = (changes(rendered[mode][0]) for mode in ("auto", "reference"))
    # the same camera, the levels of the frame before: the change of levels alone
    still = changes(rendered["auto"][0][1:], rendered["auto"][2][1:])
    rows = []
    for k in range(frames - 1):
        switched = np.flatnonzero(kinds[k] != kinds[k + 1])
        moves = sorted({f"{_kind_name(kinds[k][c])}>{_kind_name(kinds[k + 1][c])}"
                        for c in switched})
        stats = rendered["auto"][1][k + 1]
        rows.append({
            "flight": name, "copies": grid ** 3, "width": size[0], "height": size[1],
            "reference_level": reference_level, "frame": k + 1,
            "distance_A": float(distances[k + 1]),
            "auto_change": auto[k][0], "reference_change": reference[k][0],
            "excess_change": auto[k][0] - reference[k][0],
            "auto_1_minus_ssim": auto[k][1], "reference_1_minus_ssim": reference[k][1],
            "excess_1_minus_ssim": auto[k][1] - reference[k][1],
            "still_change": still[k][0], "still_1_minus_ssim": still[k][1],
            "still_budget_px": budgets[k], "still_kinds_as_before": matches[k],
            "still_covered_before_px": int((rendered["auto"][2][k + 1][..., 3] > 0).sum()),
            "still_covered_px": int((rendered["auto"][0][k + 1][..., 3] > 0).sum()),
            "switch": len(switched) > 0, "copies_switched": len(switched),
            "switches": " ".join(moves),
            "kinds": " ".join(sorted({_kind_name(kind) for kind in kinds[k + 1]})),
            "page_levels": " ".join(map(str, levels[k + 1])),
            "auto_points_drawn": int(stats["points_drawn"]),
            "auto_draw_calls": int(stats["draw_calls"]),
            "auto_covered": float((rendered["auto"][0][k + 1][..., 3] > 0).mean()),
            "reference_covered": float((rendered["reference"][0][k + 1][..., 3] > 0).mean()),
            "reference_points_drawn": int(rendered["reference"][1][k + 1]["points_drawn"]),
            "auto_points_drawn_per_level": json.dumps(stats["points_drawn_per_level"]),
        })
    rows[0].update(whole_against_pages(lod, grid, low, high, views, projections, size, kinds,
                                       rendered["auto"][0], dataset.n_levels - 1))
    return rows


def whole_against_pages(lod, grid, low, high, views, projections, size, kinds, images, top):
    """At the first frame where every copy is drawn whole at level 0 (its pages' coarsest
    spheres, one record), the pixels that differ from the same copies drawn page by page at
    the coarsest level (Manual `top`, never whole): 0 where whole 0 changes nothing but the
    cost, as :mod:`molod_addon.core.wholes` says."""
    frames = np.flatnonzero((kinds == 0).all(axis=1))
    if not len(frames):
        return {}
    frame = int(frames[0])
    pages, _, _ = _render(lod, grid, low, high, dict(lod_mode="MANUAL", render_level=float(top)),
                          views[frame:frame + 1], projections[frame:frame + 1], size)
    difference = np.abs(images[frame] - pages[0]).max(axis=2)
    return {"whole0_check_frame": frame, "whole0_pixels_differing": int((difference > 0).sum()),
            "whole0_largest_difference": float(difference.max())}


def summarise(rows, name):
    """Per flight and measure: the medians at switch pairs and elsewhere (Auto's excess over
    the reference; the levels' change alone, also over the pairs where only pages' levels
    moved), the largest single-frame jump of Auto and where it is, and the silhouette's
    pixels before and after each switch."""
    switch = np.array([row["switch"] for row in rows])
    summary = {"flight": name, "copies": rows[0]["copies"], "pairs": len(rows),
               "switch_pairs": int(switch.sum()),
               "switches": "; ".join(f"{row['frame']}: {row['switches']}" for row in rows
                                     if row["switch"])}
    for metric in ("change", "1_minus_ssim"):
        auto = np.array([row[f"auto_{metric}"] for row in rows])
        reference = np.array([row[f"reference_{metric}"] for row in rows])
        excess = auto - reference
        summary[f"reference_{metric}_median"] = float(np.median(reference))
        summary[f"auto_{metric}_median"] = float(np.median(auto))
        summary[f"excess_{metric}_median_elsewhere"] = (float(np.median(excess[~switch]))
                                                        if (~switch).any() else "")
        summary[f"excess_{metric}_median_at_switches"] = (float(np.median(excess[switch]))
                                                          if switch.any() else "")
        summary[f"excess_{metric}_max_at_switches"] = (float(excess[switch].max())
                                                       if switch.any() else "")
        largest = int(np.argmax(auto))
        summary[f"auto_{metric}_max"] = float(auto[largest])
        summary[f"auto_{metric}_max_frame"] = rows[largest]["frame"]
        summary[f"auto_{metric}_max_is_switch"] = bool(switch[largest])
        summary[f"auto_{metric}_max_over_reference"] = (
            float(auto[largest] / reference[largest]) if reference[largest] > 0 else "")
        still = np.array([row[f"still_{metric}"] for row in rows])
        summary[f"still_{metric}_median_elsewhere"] = (float(np.median(still[~switch]))
                                                       if (~switch).any() else "")
        summary[f"still_{metric}_median_at_switches"] = (float(np.median(still[switch]))
                                                         if switch.any() else "")
        blends = ~switch & (still > 0)  # pairs whose pages' levels moved, no copy switched
        summary[f"still_{metric}_median_page_blends"] = (float(np.median(still[blends]))
                                                         if blends.any() else "")
        summary[f"still_{metric}_max_page_blends"] = (float(still[blends].max())
                                                      if blends.any() else "")
        largest = int(np.argmax(still))
        summary[f"still_{metric}_max"] = float(still[largest])
        summary[f"still_{metric}_max_frame"] = rows[largest]["frame"]
        summary[f"still_{metric}_max_switches"] = rows[largest]["switches"]
    summary["still_kinds_as_before"] = int(sum(row["still_kinds_as_before"] for row in rows))
    summary["silhouette_growth_at_switches"] = "; ".join(
        f"{row['frame']}: {row['still_covered_before_px']}>{row['still_covered_px']} px"
        for row in rows if row["switch"])
    for key in ("whole0_check_frame", "whole0_pixels_differing", "whole0_largest_difference"):
        summary[key] = rows[0].get(key, "")
    return summary


def chart(out):
    """Frame-to-frame change against frame, Auto and the reference, switches marked: a row
    per flight, mean colour difference left and 1 − SSIM right."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_csv(out / "popping.csv")
    flights = list(dict.fromkeys(row["flight"] for row in rows))
    figure, axes = plt.subplots(len(flights), 3, figsize=(19, 3.8 * len(flights)),
                                squeeze=False)
    for (left, right, alone), name in zip(axes, flights):
        mine = [row for row in rows if row["flight"] == name]
        frame = [int(row["frame"]) for row in mine]
        for axis, metric, label in ((left, "change", "mean |ΔRGB| over covered pixels"),
                                    (right, "1_minus_ssim", "1 − SSIM near covered pixels")):
            axis.plot(frame, [float(row[f"auto_{metric}"]) for row in mine], "o-", ms=3,
                      label="Auto 1 px")
            axis.plot(frame, [float(row[f"reference_{metric}"]) for row in mine], "s--", ms=3,
                      label=f"level {mine[0]['reference_level']} (motion alone)")
            top = max(float(row[f"auto_{metric}"]) for row in mine)
            for row in mine:
                if row["switch"] == "True":
                    axis.axvline(int(row["frame"]), color="tab:red", alpha=0.35, lw=1)
                    axis.text(int(row["frame"]), top, row["switches"].replace(" ", "\n"),
                              fontsize=6, rotation=90, va="top", ha="right", color="tab:red")
            copies = f"{mine[0]['copies']} cop{'y' if mine[0]['copies'] == '1' else 'ies'}"
            axis.set(xlabel=f"frame (distance × {GROWTH:g} a frame)", ylabel=label,
                     title=f"{name}, {copies}, {mine[0]['width']}×{mine[0]['height']}: "
                     "change from the frame before")
            axis.legend(fontsize=8, loc="upper left")
        frame = [int(row["frame"]) for row in mine]
        alone.semilogy(frame, [max(float(row["still_change"]), 1e-6) for row in mine], "o-",
                       ms=3, label="mean |ΔRGB| over covered pixels")
        alone.semilogy(frame, [max(float(row["still_1_minus_ssim"]), 1e-6) for row in mine],
                       "s--", ms=3, label="1 − SSIM near covered pixels")
        for row in mine:
            if row["switch"] == "True":
                alone.axvline(int(row["frame"]), color="tab:red", alpha=0.35, lw=1)
        alone.set(xlabel="frame", ylabel="change (log; none drawn at 10⁻⁶)",
                  title="the levels' change alone: Auto at the frame's camera,\n"
                  f"its budget 1 px against ~1/{GROWTH:g} px (the frame before's kinds)")
        alone.legend(fontsize=8, loc="lower right")
    figure.tight_layout()
    figure.savefig(out / "popping.png", dpi=100)


if __name__ == "__main__":
    main()

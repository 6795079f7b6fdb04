"""
Benchmark of the Gaussian surface style: accuracy against the exact surface, and cost against
the spheres, in one run of the MOLOD engine (bpy wheel, Mesa llvmpipe).

Accuracy: the GPU surface of a 300-atom cluster and of 1f2n's deposited model (4,730 atoms),
96×96 pixels, against the CPU ray-caster of :mod:`molod_addon.core.surface` tracing the same
density with a cut-off of N = 10⁴ (each point's neglected tail below 10⁻⁴ of the iso-value:
the exact surface; the method's error) and with the GPU's own cut-off (the model it draws;
the implementation's error, columns ``model_*``), for sharpness s in {0.5, 1, 2, 4, 10} at the
GPU's N = 32, and for N in {8, 16, 32, 64, 128} at s = 2.5: silhouette IoU and the depth error
(mean, 95th percentile, max, Å) where both hit.

Cost: 1f2n assembly 1 (283,800 atoms) in a full and a close view at 480×270, spheres against
the surface at each s: the median of two warm frames, the list entries and the longest list.

Levels: the full views of 1f2n assembly 1, 1sva assembly 1 (958,980 atoms) and 1M4X
assembly 1 (16,284,240 atoms) at the default sharpness drawn at each level, by Auto and by
Distance, against the level-0 surface:
silhouette IoU, depth error (Å) and frame time.

Against the SES (CPU, no GPU): the solvent-excluded surface (probe 1.4 Å, :mod:`volumes`) of
1f2n's and 1cd3's deposited models on a 0.4 Å grid against their Gaussian surface on the same
grid, seen along the six axis directions: depth error (signed: > 0 where the Gaussian surface
lies behind the SES) and silhouette IoU, for sharpness from 0.5 to 10; the smallest mean error
gives the default sharpness.

Coarse kernels (CPU): the surface of each level of 1f2n's model clustered as one page, against
the level-0 surface (pockets and cavities included, 0.5 Å grid), for the kernel molod draws (a
cluster is one Gaussian of its sphere's radius, weight 1) and for three alternatives: weight by
the atoms' volume (Σ r³ / R³, the kernel's integral equal to its atoms'), moment matching (the
width of the atoms' spread, weight by volume), and sharpness grown with the radius (s R / r_max).
Distances both ways: where the coarse surface lies from the level-0 one, and how far the level-0
surface (its pockets) lies inside the coarse one, against the level's recorded error.

Realize (CPU): the mesh of 1sva assembly 1's whole surface at 1 and 2 Å spacing, time and peak
memory of the process (Molecular Nodes' surface style: 244 s and 6.8 GB for 1M atoms on the
same machine).

Writes ``surface_accuracy.csv``, ``surface_cost.csv``, ``surface_levels.csv``,
``surface_ses.csv``, ``surface_kernels.csv``, ``surface_realize.csv``, ``surface.png`` and
``surface_models.png`` to ``--out``. Run with ``make bench-surface``; ``--only PART ...`` runs
some parts and charts what is there.
"""

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import (DATA, built_lod, framing, lod_points, read_csv,  # noqa: E402
                          write_csv)
from blender_scene import Scene, atoms_lod, camera_at, perspective  # noqa: E402

from molod_addon.core.surface import DEFAULT_SHARPNESS, SURFACE_ERROR_SCALE  # noqa: E402

SHARPNESS = [0.5, 1.0, 1.5, 2.0, 4.0, 10.0]
INFLUENCE = [8, 16, 32, 64, 128]
EXACT_N = 1e4
SES_SHARPNESS = [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 6.0, 10.0]
PARTS = ("accuracy", "cost", "levels", "ses", "kernels", "realize")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench")
    parser.add_argument("--chart-only", action="store_true")
    parser.add_argument("--only", choices=PARTS, nargs="+", help="run only these parts")
    parser.add_argument("--realize-child", nargs=2, metavar=("LOD", "SPACING"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.realize_child:
        print(json.dumps(_realize_child(Path(args.realize_child[0]),
                                        float(args.realize_child[1]))))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    parts = args.only or ([] if args.chart_only else PARTS)
    if "accuracy" in parts:
        accuracy = []
        for name, lod in (("cluster", _cluster(args.cache)), ("1f2n", _model(args.cache))):
            for s in SHARPNESS:
                accuracy.append(measure_accuracy(name, lod, s, 32))
            for n in INFLUENCE:
                accuracy.append(measure_accuracy(name, lod, 2.5, n))
        write_csv(args.out / "surface_accuracy.csv", accuracy)
    if "cost" in parts:
        write_csv(args.out / "surface_cost.csv", measure_cost(_assembly(args.cache)))
    if "levels" in parts:
        write_csv(args.out / "surface_levels.csv",
               measure_levels("1f2n", _assembly(args.cache))
               + measure_levels("1sva", built_lod(args.cache, "1sva-assembly1.lod",
                                                "1sva.cif.gz", "1"))
               + measure_levels("1M4X", built_lod(args.cache, "1M4X-assembly1.lod",
                                                "1M4X.cif", "1")))
    if "ses" in parts:
        write_csv(args.out / "surface_ses.csv",
               [row for source in ("1f2n.pdb", "1cd3.pdb") for row in measure_ses(source)])
    if "kernels" in parts:
        write_csv(args.out / "surface_kernels.csv", measure_kernels("1f2n.pdb"))
    if "realize" in parts:
        lod = built_lod(args.cache, "1sva-assembly1.lod", "1sva.cif.gz", "1")
        write_csv(args.out / "surface_realize.csv", [measure_realize(lod, h) for h in (2.0, 1.0)])
    chart(read_csv(args.out / "surface_accuracy.csv"), read_csv(args.out / "surface_cost.csv"),
          args.out / "surface.png")
    chart_models(read_csv(args.out / "surface_ses.csv"), read_csv(args.out / "surface_kernels.csv"),
                 read_csv(args.out / "surface_levels.csv"), args.out / "surface_models.png")


def measure_accuracy(name, lod, sharpness, influence_n):
    """One GPU surface against the exact one."""
    from molod_addon.blender import scene as molod_scene
    from molod_addon.core import surface
    from molod_addon.core.surface import camera_rays, trace_surface

    centres, radii = lod_points(lod)
    view, projection = framing(centres, radii)
    size = (96, 96)
    surface.INFLUENCE_N = influence_n
    try:
        molod_scene.release()
        scene = Scene()
        scene.add(lod, style="SURFACE", sharpness=sharpness)
        frame = scene.render(view, projection, size)
    finally:
        surface.INFLUENCE_N = 32
    rays = camera_rays(view, projection, *size)
    drawn = frame["colour"][..., 3] > 0
    row = {"structure": name, "atoms": len(centres), "sharpness": sharpness,
           "influence_n": influence_n}
    # against the exact surface, and against the model the GPU draws (the same cut-off N):
    # the first is the method's error, the second the implementation's
    for label, n in (("", EXACT_N), ("model_", influence_n)):
        exact = trace_surface(rays.origin, rays.direction, centres, radii, sharpness, n=n)
        both = drawn & exact.hit
        error = np.abs(frame["depth"][both] - rays.depth(exact.t)[both])
        row.update({
            f"{label}silhouette_iou": round(float(both.sum() / (drawn | exact.hit).sum()), 5),
            f"{label}depth_error_mean": round(float(error.mean()), 5),
            f"{label}depth_error_p95": round(float(np.percentile(error, 95)), 5),
            f"{label}depth_error_max": round(float(error.max()), 5)})
    row.update(entries=frame["stats"]["surface_entries"],
               max_list=frame["stats"]["surface_max_list"])
    print(row, flush=True)
    return row


def measure_cost(lod):
    """Spheres against the surface at each sharpness, full and close view."""
    size = (480, 270)
    rows = []
    for view_name, (view, projection) in _assembly_views(lod).items():
        for style, sharpness in [("SPHERES", 2.5)] + [("SURFACE", s) for s in SHARPNESS]:
            frame, warm_ms = _warm_frame(lod, view, projection, size, style=style,
                                         sharpness=sharpness)
            stats = frame["stats"]
            row = {"view": view_name, "style": style.lower(), "sharpness": sharpness,
                   "frame_ms_warm": warm_ms,
                   "points_drawn": stats["points_drawn"],
                   "entries": stats["surface_entries"], "max_list": stats["surface_max_list"],
                   "overflow": stats["surface_overflow"],
                   "pixels": int((frame["colour"][..., 3] > 0).sum())}
            print(row, flush=True)
            rows.append(row)
    return rows


def measure_levels(name, lod):
    """The surface of each level, of Auto and of Distance against the level-0 surface, full
    view."""
    view, projection = _assembly_views(lod)["full"]
    size = (480, 270)
    rows, reference = [], None
    for label, settings in [("level 0", {"lod_mode": "MANUAL", "render_level": 0.0}),
                            *[(f"level {n}", {"lod_mode": "MANUAL", "render_level": float(n),
                                              "basic_level": n}) for n in (1, 2, 3, 4)],
                            ("auto 1 px", {"lod_mode": "AUTO"}),
                            ("auto 4 px", {"lod_mode": "AUTO", "error_pixels": 4.0}),
                            ("distance", {"lod_mode": "DISTANCE"})]:
        frame, warm_ms = _warm_frame(lod, view, projection, size, style="SURFACE",
                                     sharpness=DEFAULT_SHARPNESS, **settings)
        drawn = frame["colour"][..., 3] > 0
        if reference is None:
            reference = frame
        on_reference = reference["colour"][..., 3] > 0
        both = drawn & on_reference
        error = np.abs(frame["depth"][both] - reference["depth"][both])
        row = {"structure": name, "variant": label,
               "points_drawn": frame["stats"]["points_drawn"],
               "frame_ms_warm": warm_ms,
               "silhouette_iou": round(float(both.sum() / (drawn | on_reference).sum()), 5),
               "depth_error_mean": round(float(error.mean()), 4),
               "depth_error_p95": round(float(np.percentile(error, 95)), 4),
               "entries": frame["stats"]["surface_entries"]}
        print(row, flush=True)
        rows.append(row)
    return rows


def measure_ses(source):
    """The Gaussian surface of a deposited model against its SES, for each sharpness."""
    from volumes import Lattice, axis_depths, gaussian_volume, ses_volume

    from preprocess.structure import read_structure

    atoms = read_structure(DATA / source)
    centres, radii = atoms.position.astype(np.float64), atoms.radius.astype(np.float64)
    # room for the widest sphere of influence (s = 0.5) and the probe
    lattice = Lattice.around(centres, 2.2 * radii.max() + 3.0, 0.4)
    reference = axis_depths(ses_volume(lattice, centres, radii, probe=1.4), lattice.spacing)
    rows = []
    for sharpness in SES_SHARPNESS:
        views = axis_depths(gaussian_volume(lattice, centres, radii, sharpness),
                            lattice.spacing)
        error, iou = [], []
        for (depth, hit), (ses_depth, ses_hit) in zip(views, reference):
            both = hit & ses_hit
            error.append(depth[both] - ses_depth[both])
            iou.append(both.sum() / (hit | ses_hit).sum())
        error = np.concatenate(error)
        row = {"structure": source.split(".")[0], "atoms": len(centres),
               "sharpness": sharpness, "grid_a": lattice.spacing,
               "depth_error_signed": round(float(error.mean()), 4),
               "depth_error_mean": round(float(np.abs(error).mean()), 4),
               "depth_error_p95": round(float(np.percentile(np.abs(error), 95)), 4),
               "silhouette_iou": round(float(np.mean(iou)), 5)}
        print(row, flush=True)
        rows.append(row)
    return rows


def measure_kernels(source, spacing=0.5):
    """Each level's surface against the level-0 surface, for four ways of making a cluster's
    kernel."""
    from scipy import ndimage

    from molod_addon.core.surface_mesh import Grid, field_grid, surface_nets
    from preprocess.levels import page_levels
    from preprocess.structure import read_structure

    atoms = read_structure(DATA / source)
    centres, radii = atoms.position.astype(np.float64), atoms.radius.astype(np.float64)
    levels = page_levels(centres, radii)

    def signed_distance(c, r, s):
        """Signed distance (Å, > 0 outside) to the outer surface (cavities inside filled:
        no camera outside sees them) on a padded grid, and that surface's vertices."""
        grid = field_grid(c, r, s, spacing)
        pad = 40
        inside = ndimage.binary_fill_holes(np.pad(grid.field, pad) >= 1)
        distance = (ndimage.distance_transform_edt(~inside)
                    - ndimage.distance_transform_edt(inside)) * spacing
        origin = grid.origin - pad * spacing
        vertices = surface_nets(Grid(inside.astype(np.float32), origin, spacing), 0.5).vertices
        return Grid(distance.astype(np.float32), origin, spacing), vertices

    def at(grid, points):
        node = np.rint((points - grid.origin) / grid.spacing).astype(int)
        return grid.field[tuple(np.clip(node, 0, np.array(grid.field.shape) - 1).T)]

    rows = []
    for sharpness in sorted({1.0, DEFAULT_SHARPNESS, 4.0}):
        fine, fine_vertices = signed_distance(centres, radii, sharpness)
        for level in range(1, 5):
            cluster = None  # each atom's point in this level
            for below in levels[:level]:
                cluster = below.parent if cluster is None else below.parent[cluster]
            if sharpness == DEFAULT_SHARPNESS:
                kernels = _kernels(levels[level], cluster, centres, radii, sharpness)
            else:
                kernels = {"unit": (levels[level].position, levels[level].radius, sharpness)}
            for variant, (c, r, s) in kernels.items():
                coarse, coarse_vertices = signed_distance(c, r, s)
                outward = at(fine, coarse_vertices)  # the coarse surface from the fine one
                inward = np.abs(at(coarse, fine_vertices))  # the fine surface (pockets) from it
                error = float(levels[level].error_max)
                row = {"kernel": variant, "sharpness": sharpness, "level": level,
                       "points": len(c), "error_max": round(error, 3),
                       "coarse_signed_mean": round(float(outward.mean()), 3),
                       "coarse_mean": round(float(np.abs(outward).mean()), 3),
                       "coarse_max": round(float(np.abs(outward).max()), 3),
                       "level0_p95": round(float(np.percentile(inward, 95)), 3),
                       "level0_max": round(float(inward.max()), 3),
                       "level0_p95_per_error": round(float(np.percentile(inward, 95)) / error,
                                                     3)}
                print(row, flush=True)
                rows.append(row)
    return rows


def _kernels(level, cluster, centres, radii, sharpness):
    """(centres, radii, sharpness per point) of each way of making the level's kernels; a
    weight w is folded into the kernel as s' = s + ln w, r' = r sqrt(1 + ln w / s), which is
    the same Gaussian while s + ln w > 0 (a way that needs a smaller weight is left out)."""
    n = len(level.radius)
    count = np.bincount(cluster, minlength=n)
    volume = np.bincount(cluster, radii**3, minlength=n)
    spread = np.bincount(cluster, ((centres - level.position[cluster]) ** 2).sum(1), n) / count
    mean_radius = np.bincount(cluster, radii, minlength=n) / count

    def weighted(width, weight):
        if np.any(sharpness + np.log(weight) <= 0):
            return None  # a weight below e^(−s): no Gaussian of this family
        return (level.position, width * np.sqrt(1 + np.log(weight) / sharpness),
                sharpness + np.log(weight))

    moment_width = np.sqrt(mean_radius**2 + 2 * sharpness / 3 * spread)
    kernels = {"unit": (level.position, level.radius, np.full(n, sharpness)),
            "volume weight": weighted(level.radius, volume / level.radius**3),
            "moment matched": weighted(moment_width, volume / moment_width**3),
            "sharper with size": (level.position, level.radius,
                                  sharpness * np.maximum(1, level.radius / radii.max()))}
    return {name: kernel for name, kernel in kernels.items() if kernel is not None}


def measure_realize(lod, spacing):
    """Realize's mesh of every atom of a data set, in a process of its own (peak memory)."""
    child = subprocess.run([sys.executable, __file__, "--realize-child", str(lod), str(spacing)],
                           check=True, capture_output=True, text=True)
    row = json.loads(child.stdout.strip().splitlines()[-1])
    print(row, flush=True)
    return row


def _realize_child(lod, spacing):
    from molod_addon.core.surface_mesh import (field_grid, grid_spacing, surface_nets,
                                               vertex_colours)

    centres, radii = lod_points(lod)
    colours = np.ones((len(centres), 4), np.float32)
    started = time.perf_counter()
    spacing = grid_spacing(centres, radii, DEFAULT_SHARPNESS, spacing)
    grid = field_grid(centres, radii, DEFAULT_SHARPNESS, spacing)
    sampled = time.perf_counter()
    mesh = surface_nets(grid)
    vertex_colours(mesh.vertices, centres, radii, DEFAULT_SHARPNESS, colours)
    done = time.perf_counter()
    return {"structure": lod.stem, "atoms": len(centres), "spacing_a": round(spacing, 3),
            "grid_nodes": int(grid.field.size), "faces": len(mesh.quads),
            "seconds": round(done - started, 1), "seconds_field": round(sampled - started, 1),
            "peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "molecular_nodes_seconds": 244, "molecular_nodes_peak_mb": 6800}


def _warm_frame(lod, view, projection, size, **settings):
    """The last of three renders of `lod` with `settings`, and the median time (ms) of the
    two warm ones (nothing uploaded after the first)."""
    scene = Scene()
    scene.add(lod, **settings)
    frames = [scene.render(view, projection, size) for _ in range(3)]
    return frames[-1], round(float(np.median([f["stats"]["frame_ms"] for f in frames[1:]])), 1)


def chart(accuracy, cost, path):
    figure, (left, middle, right) = _three_panels()
    for name in sorted({row["structure"] for row in accuracy}):
        rows = [r for r in accuracy if r["structure"] == name and int(r["influence_n"]) == 32
                and float(r["sharpness"]) in SHARPNESS]
        s = [float(r["sharpness"]) for r in rows]
        left.plot(s, [float(r["depth_error_mean"]) for r in rows], "o-", label=f"{name} mean")
        left.plot(s, [float(r["depth_error_p95"]) for r in rows], "s--", label=f"{name} p95")
        left.plot(s, [float(r["model_depth_error_p95"]) for r in rows], "x:",
                  label=f"{name} p95 to its N = 32 model")
        rows = [r for r in accuracy if r["structure"] == name and float(r["sharpness"]) == 2.5]
        rows.sort(key=lambda r: int(r["influence_n"]))
        middle.plot([int(r["influence_n"]) for r in rows],
                    [float(r["depth_error_p95"]) for r in rows], "o-", label=name)
    left.set(xscale="log", yscale="log", xlabel="sharpness s",
             ylabel="depth error to the exact surface (Å)", title="accuracy (N = 32)")
    middle.set(xscale="log", yscale="log", xlabel="influence cut-off N",
               ylabel="95th percentile depth error (Å)", title="accuracy at s = 2.5")
    for view in ("full", "close"):
        rows = [r for r in cost if r["view"] == view]
        spheres = [float(r["frame_ms_warm"]) for r in rows if r["style"] == "spheres"][0]
        surface = [r for r in rows if r["style"] == "surface"]
        right.plot([float(r["sharpness"]) for r in surface],
                   [float(r["frame_ms_warm"]) / spheres for r in surface], "o-",
                   label=f"1f2n assembly, {view} view")
    right.axhline(1.0, color="grey", lw=0.8)
    right.set(xscale="log", yscale="log", xlabel="sharpness s",
              ylabel="surface frame time / spheres frame time",
              title="cost (480×270, llvmpipe)")
    _save(figure, path, legend_size=8)


def chart_models(ses, kernels, levels, path):
    """Against the SES by sharpness; coarse kernels by level; LOD frame time against error."""
    figure, (left, middle, right) = _three_panels()
    for name in sorted({row["structure"] for row in ses}):
        rows = [r for r in ses if r["structure"] == name]
        s = [float(r["sharpness"]) for r in rows]
        line, = left.plot(s, [float(r["depth_error_mean"]) for r in rows], "o-",
                          label=f"{name} mean |error|")
        left.plot(s, [float(r["depth_error_signed"]) for r in rows], "x--",
                  color=line.get_color(), label=f"{name} signed (> 0: behind the SES)")
    left.axvline(DEFAULT_SHARPNESS, color="grey", lw=0.8)
    left.axhline(0.0, color="grey", lw=0.5)
    left.set(xscale="log", xlabel="sharpness s", ylabel="depth error to the SES (Å)",
             title=f"against the SES, probe 1.4 Å (default s = {DEFAULT_SHARPNESS:g})")
    at_default = [r for r in kernels if float(r["sharpness"]) == DEFAULT_SHARPNESS]
    for kernel in dict.fromkeys(r["kernel"] for r in at_default):
        rows = [r for r in at_default if r["kernel"] == kernel]
        line, = middle.plot([int(r["level"]) for r in rows],
                            [float(r["coarse_mean"]) for r in rows], "o-",
                            label=f"{kernel}: coarse surface, mean")
        middle.plot([int(r["level"]) for r in rows], [float(r["level0_p95"]) for r in rows],
                    "s--", color=line.get_color(), label=f"{kernel}: level-0 pockets, p95")
    rows = [r for r in at_default if r["kernel"] == "unit"]
    middle.plot([int(r["level"]) for r in rows],
                [SURFACE_ERROR_SCALE * float(r["error_max"]) for r in rows], "k:",
                label=f"{SURFACE_ERROR_SCALE:g} × recorded error (Auto's)")
    middle.set(yscale="log", xlabel="level", ylabel="distance between surfaces (Å)",
               title="coarse kernels against level 0 (1f2n model)")
    for name in dict.fromkeys(r["structure"] for r in levels):
        rows = [r for r in levels if r["structure"] == name]
        # each structure's frame times relative to its level 0
        base = float(rows[0]["frame_ms_warm"])
        right.plot([float(r["depth_error_mean"]) for r in rows],
                   [float(r["frame_ms_warm"]) / base for r in rows], "o",
                   label=f"{name} assembly 1 (level 0: {base / 1000:.1f} s)")
        for r in rows:
            right.annotate(r["variant"], (float(r["depth_error_mean"]),
                                          float(r["frame_ms_warm"]) / base), fontsize=6)
    right.set(xlabel="mean depth error to the level-0 surface (Å)",
              ylabel="warm frame / level 0's (480×270, llvmpipe)",
              title="surface LOD: cost and error")
    _save(figure, path, legend_size=7)


def _three_panels():
    """A figure of three charts side by side (matplotlib without a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(1, 3, figsize=(15, 4.2))


def _save(figure, path, legend_size):
    """Legends and grids on every chart, then the PNG."""
    for axis in figure.axes:
        axis.legend(fontsize=legend_size)
        axis.grid(alpha=0.3, which="both")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def _assembly_views(lod):
    """A full view and a close view (40 Å above the top) of a data set, looking down -z."""
    from molod_addon.core.dataset import Dataset

    dataset = Dataset(lod)
    low, high = dataset.box_min.min(axis=0), dataset.box_max.max(axis=0)
    centre, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    return {"full": (camera_at(centre[2] + 2.2 * radius, centre[0], centre[1]),
                     perspective(np.radians(40), 16 / 9, 0.5 * radius, 5 * radius)),
            "close": (camera_at(high[2] + 40, centre[0], centre[1]),
                      perspective(np.radians(40), 16 / 9, 5, 4 * radius))}


def _cluster(cache):
    path = cache / "surface-cluster.lod"
    if not path.is_file():
        rng = np.random.default_rng(7)
        position = rng.uniform(-7.5, 7.5, (300, 3))
        atoms_lod(path, position, elements=list(rng.choice(["C", "N", "O"], 300)))
    return path


def _model(cache):
    return built_lod(cache, "1f2n-model1.lod", "1f2n.pdb", None)


def _assembly(cache):
    return built_lod(cache, "1f2n-assembly1.lod", "1f2n.cif", "1")


if __name__ == "__main__":
    main()

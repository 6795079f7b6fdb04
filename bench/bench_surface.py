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

Levels: the same full view at s = 2.5 drawn at each level and by Auto, against the level-0
surface: silhouette IoU, depth error (Å) and frame time.

Writes ``surface_accuracy.csv``, ``surface_cost.csv``, ``surface_levels.csv`` and
``surface.png`` to ``--out``. Run with ``make bench-surface``.
"""

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from blender_scene import Scene, atoms_lod, camera_at, perspective  # noqa: E402

SHARPNESS = [0.5, 1.0, 2.0, 4.0, 10.0]
INFLUENCE = [8, 16, 32, 64, 128]
EXACT_N = 1e4


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench")
    parser.add_argument("--chart-only", action="store_true")
    args = parser.parse_args()
    if args.chart_only:
        chart(_read(args.out / "surface_accuracy.csv"), _read(args.out / "surface_cost.csv"),
              args.out / "surface.png")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    accuracy = []
    for name, lod in (("cluster", _cluster(args.cache)), ("1f2n", _model(args.cache))):
        for s in SHARPNESS:
            accuracy.append(measure_accuracy(name, lod, s, 32))
        for n in INFLUENCE:
            accuracy.append(measure_accuracy(name, lod, 2.5, n))
    _write(args.out / "surface_accuracy.csv", accuracy)
    cost = measure_cost(_assembly(args.cache))
    _write(args.out / "surface_cost.csv", cost)
    _write(args.out / "surface_levels.csv", measure_levels(_assembly(args.cache)))
    chart(accuracy, cost, args.out / "surface.png")


def measure_accuracy(name, lod, sharpness, influence_n):
    """One GPU surface against the exact one."""
    from molod_addon.blender import scene as molod_scene
    from molod_addon.core import surface
    from molod_addon.core.surface import camera_rays, trace_surface

    centres, radii = _points(lod)
    view, projection = _framing(centres, radii)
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


def measure_levels(lod):
    """The surface of each level (and of Auto) against the level-0 surface, full view."""
    view, projection = _assembly_views(lod)["full"]
    size = (480, 270)
    rows, reference = [], None
    for label, settings in [("level 0", {"lod_mode": "MANUAL", "render_level": 0.0}),
                            *[(f"level {n}", {"lod_mode": "MANUAL", "render_level": float(n),
                                              "basic_level": n}) for n in (1, 2, 3, 4)],
                            ("auto 1 px", {"lod_mode": "AUTO"}),
                            ("auto 4 px", {"lod_mode": "AUTO", "error_pixels": 4.0})]:
        frame, warm_ms = _warm_frame(lod, view, projection, size, style="SURFACE",
                                     sharpness=2.5, **settings)
        drawn = frame["colour"][..., 3] > 0
        if reference is None:
            reference = frame
        on_reference = reference["colour"][..., 3] > 0
        both = drawn & on_reference
        error = np.abs(frame["depth"][both] - reference["depth"][both])
        row = {"variant": label, "points_drawn": frame["stats"]["points_drawn"],
               "frame_ms_warm": warm_ms,
               "silhouette_iou": round(float(both.sum() / (drawn | on_reference).sum()), 5),
               "depth_error_mean": round(float(error.mean()), 4),
               "depth_error_p95": round(float(np.percentile(error, 95)), 4),
               "entries": frame["stats"]["surface_entries"]}
        print(row, flush=True)
        rows.append(row)
    return rows


def _warm_frame(lod, view, projection, size, **settings):
    """The last of three renders of `lod` with `settings`, and the median time (ms) of the
    two warm ones (nothing uploaded after the first)."""
    scene = Scene()
    scene.add(lod, **settings)
    frames = [scene.render(view, projection, size) for _ in range(3)]
    return frames[-1], round(float(np.median([f["stats"]["frame_ms"] for f in frames[1:]])), 1)


def chart(accuracy, cost, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, middle, right) = plt.subplots(1, 3, figsize=(15, 4.2))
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
    for axis in (left, middle, right):
        axis.legend(fontsize=8)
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
    return _built(cache, "1f2n-model1.lod", "1f2n.pdb", None)


def _assembly(cache):
    return _built(cache, "1f2n-assembly1.lod", "1f2n.cif", "1")


def _built(cache, name, source, assembly):
    from preprocess.build import build_lod

    path = cache / name
    if not path.is_file():
        build_lod(DATA / source, path, assembly=assembly, jobs=2)
    return path


def _points(lod):
    """Centres and radii (Å) of every atom as the .lod holds them."""
    from preprocess.lodfile import LodFile
    from preprocess.pointcode import unpack_points

    stored = LodFile(lod)
    unpacked = [unpack_points(stored.points(page, 0))[:2] for page in range(len(stored))]
    return (np.concatenate([c for c, _ in unpacked]).astype(np.float64),
            np.concatenate([r for _, r in unpacked]).astype(np.float64))


def _framing(centres, radii):
    """A camera on +z that frames the points, and its projection."""
    low, high = (centres - radii[:, None]).min(axis=0), (centres + radii[:, None]).max(axis=0)
    middle, extent = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    distance = extent / np.sin(np.radians(20)) * 1.05
    return (camera_at(middle[2] + distance, middle[0], middle[1]),
            perspective(np.radians(40), 1.0, distance - 2 * extent, distance + 2 * extent))


def _write(path, rows):
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _read(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


if __name__ == "__main__":
    main()

"""
Benchmark of the screen-space effects (depth of field, ambient occlusion, edges) in one run of
the MOLOD engine (bpy wheel, Mesa llvmpipe): accuracy against exact references, and cost
against the plain frame.

Depth of field: the gather of ``shaders/dof.frag.glsl`` against the exact thin-lens image, the
mean of pinhole renders from points spread evenly over the aperture disc (radius f / 2N, the
aperture Cycles uses), each with its projection sheared so that the focus plane stays where it
is (an accumulation buffer, 64 samples; 32 against 64 shows its convergence). 1f2n assembly 1
and 1sva assembly 1 at 640×360, level 0; focus on the near side and on the centre, with the
f-stop that gives a largest circle of confusion of 8 and of 24 px over the structure: SSIM and
PSNR of the gather, and of the sharp frame, against the reference.

Ambient occlusion: the screen-space obscurance of 1f2n's deposited model (4,730 atoms,
256×256; a full view, and a close one whose atoms run off the screen) against an obscurance
computed over the same atoms in object space (numpy): from each pixel's surface point, 128
cosine-weighted rays about its atom's normal, shaded by the share blocked by an atom within the
radius. Pearson correlation and mean absolute error of the two terms, overall and in the bands
where screen-space methods fail (the silhouette, the screen's edge).

Levels: 1sva assembly 1's full view drawn at levels 0 to 3, with and without ambient
occlusion: how much the AO term changes from level 0 against how much the plain picture does.

Cost: 1sva assembly 1's full view at 960×540: the frame time with each effect against the
plain frame (median of 3 warm frames), for AO radii of 2 to 50 Å, outline and halo widths of
1 to 16 px and largest circles of confusion of 4 to 64 px.

Writes ``effects_dof.csv``, ``effects_ao.csv``, ``effects_levels.csv``, ``effects_cost.csv``,
``effects.png`` (charts), ``effects_dof.png`` and ``effects_ao.png`` (pictures) to ``--out``.
Run with ``make bench-effects``; ``--only PART ...`` runs some parts and charts what is there.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import (built_lod, framed_camera, lod_points, read_csv,  # noqa: E402
                          write_csv)
from blender_scene import Scene  # noqa: E402
from image_metrics import psnr, ssim  # noqa: E402

from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE  # noqa: E402

PARTS = ("dof", "ao", "levels", "cost")
DOF_SIZE = (640, 360)
DOF_SAMPLES = 64
LENS_MM = 50.0
AO_SIZE = (256, 256)
AO_RAYS = 128
COST_SIZE = (960, 540)
BACKGROUND = np.array([0.05, 0.05, 0.05])  # the engine's film without a world


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench")
    parser.add_argument("--only", choices=PARTS, nargs="+", help="run only these parts")
    parser.add_argument("--chart-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    parts = [] if args.chart_only else (args.only or PARTS)
    structures = {
        "1f2n": lambda: built_lod(args.cache, "1f2n-assembly1.lod", "1f2n.cif", "1"),
        "1sva": lambda: built_lod(args.cache, "1sva-assembly1.lod", "1sva.cif.gz", "1"),
    }
    if "dof" in parts:
        rows, pictures = [], {}
        for name in ("1f2n", "1sva"):
            found, shown = measure_dof(name, structures[name]())
            rows += found
            pictures[name] = shown
        write_csv(args.out / "effects_dof.csv", rows)
        picture_dof(pictures, args.out / "effects_dof.png")
    if "ao" in parts:
        model = built_lod(args.cache, "1f2n-model1.lod", "1f2n.pdb", None)
        rows, pictures = measure_ao(model)
        write_csv(args.out / "effects_ao.csv", rows)
        picture_ao(pictures, args.out / "effects_ao.png")
    if "levels" in parts:
        write_csv(args.out / "effects_levels.csv", measure_levels(structures["1sva"]()))
    if "cost" in parts:
        write_csv(args.out / "effects_cost.csv", measure_cost(structures["1sva"]()))
    chart(args.out)
    print(f"bench: results in {args.out}", file=sys.stderr)


# --- rendering ------------------------------------------------------------------------------

def _scene(lod, level=None, **effects):
    """A scene of `lod` at the import scale, at one level (None: Auto), with scene settings
    `effects`."""
    scene = Scene()
    settings = {} if level is None else {"lod_mode": "MANUAL", "render_level": float(level)}
    scene.add(lod, scale=SCALE, colour_scheme="CHAIN", **settings)
    scene.scene.render.film_transparent = True
    for name, value in effects.items():
        setattr(scene.scene.molod, name, value)
    return scene


def _focus(scene, focus, fstop):
    """Turn on the scene camera's depth of field (lens LENS_MM), focused at view depth
    `focus` (Blender units) at `fstop`; returns the camera data."""
    camera = scene.scene.camera.data
    camera.lens = LENS_MM
    camera.dof.use_dof, camera.dof.focus_distance = True, focus
    camera.dof.aperture_fstop = fstop
    return camera


def _display(colour):
    """A premultiplied linear RGBA frame over the film's grey, sRGB-encoded, 0..1 (h, w, 3)."""
    rgb = colour[..., :3] + BACKGROUND * (1 - colour[..., 3:4])
    rgb = np.clip(rgb, 0, 1)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)


# --- depth of field -------------------------------------------------------------------------

def aperture_points(n):
    """`n` points spread evenly over the unit disc (a Vogel spiral), shape (n, 2)."""
    i = np.arange(n) + 0.5
    radius, angle = np.sqrt(i / n), i * np.pi * (3 - 5**0.5)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)


def lens_sample(view, projection, offset, focus):
    """The pinhole camera at `offset` (x, y in the camera's frame, world units) on the lens,
    with its projection sheared so that the plane at view depth `focus` projects as before."""
    moved = np.eye(4)
    moved[:2, 3] = -np.asarray(offset)
    shear = np.eye(4)
    shear[:2, 2] = -np.asarray(offset) / focus
    return moved @ view, projection @ shear


def fstop_for(coc_pixels, focus, depths, projection, width):
    """The f-stop whose largest circle of confusion over view depths `depths` is `coc_pixels`
    (the thin lens of :mod:`molod_addon.core.dof`, lens LENS_MM)."""
    f = LENS_MM / 1000
    largest = max(abs(z - focus) / z for z in depths)
    return f * projection[0, 0] * width / 2 * largest / ((focus - f) * coc_pixels)


def measure_dof(name, lod):
    view, projection, (near, far) = framed_camera(lod, DOF_SIZE)
    sharp_scene = _scene(lod, level=0)
    sharp = sharp_scene.render(view, projection, DOF_SIZE)
    rows, shown = [], {}
    for focus_label, focus in (("near side", near + 0.1 * (far - near)),
                               ("centre", (near + far) / 2)):
        for coc in (8.0, 24.0):
            fstop = fstop_for(coc, focus, (near, far), projection, DOF_SIZE[0])
            scene = _scene(lod, level=0, dof_max_coc=32.0)
            camera = _focus(scene, focus, fstop)
            gathered = scene.render(view, projection, DOF_SIZE)
            camera.dof.use_dof = False
            aperture_radius = LENS_MM / 1000 / (2 * fstop)
            total, half = None, None
            for i, point in enumerate(aperture_points(DOF_SAMPLES)):
                frame = scene.render(*lens_sample(view, projection, aperture_radius * point,
                                                  focus), DOF_SIZE)
                total = frame["colour"].astype(np.float64) + (0 if total is None else total)
                if i + 1 == DOF_SAMPLES // 2:
                    half = total / (i + 1)
            reference = _display(total / DOF_SAMPLES)
            row = {"structure": name, "focus": focus_label,
                   "focus_A": round(focus / SCALE, 1), "fstop": round(fstop, 4),
                   "largest_coc_px": coc, "samples": DOF_SAMPLES}
            for label, image in (("gather", _display(gathered["colour"])),
                                 ("sharp", _display(sharp["colour"])),
                                 (f"reference_{DOF_SAMPLES // 2}", _display(half))):
                row[f"{label}_ssim"] = round(ssim(image, reference), 4)
                row[f"{label}_psnr"] = round(psnr(image, reference), 2)
            row["gather_ms"] = round(gathered["stats"]["frame_ms"], 1)
            rows.append(row)
            print(f"bench: dof {row}", file=sys.stderr)
            if focus_label == "near side" and coc == 24.0:
                shown = {"sharp": _display(sharp["colour"]),
                         "gather": _display(gathered["colour"]), "reference": reference}
    return rows, shown


# --- ambient occlusion ----------------------------------------------------------------------

def _cosine_directions(n, rng):
    """`n` directions over the +z hemisphere with density ∝ cos θ, shape (n, 3)."""
    u = (np.arange(n) + rng.random(n)) / n
    angle = rng.permutation(n) * np.pi * (3 - 5**0.5)
    ring = np.sqrt(u)
    return np.stack([ring * np.cos(angle), ring * np.sin(angle), np.sqrt(1 - u)], axis=1)


def _frame_about(normal):
    """Rotations (k, 3, 3) whose third column is `normal` (k, 3)."""
    helper = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    tangent = np.cross(helper, normal)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    return np.stack([tangent, np.cross(normal, tangent), normal], axis=2)


def object_space_obscurance(points, centres, radii, radius, rays=AO_RAYS, seed=1):
    """
    The share of cosine-weighted rays from surface `points` (k, 3) that no atom blocks within
    `radius` (one unit throughout), rays about each point's own atom's normal.

    Returns
    -------
    ndarray, shape=(k,)
        1: open, 0: every ray blocked.
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(centres)
    # the atom a point lies on: the one whose sphere it is nearest to
    _, nearest = tree.query(points, k=8)
    gap = np.abs(np.linalg.norm(points[:, None] - centres[nearest], axis=2) - radii[nearest])
    own = nearest[np.arange(len(points)), gap.argmin(axis=1)]
    normal = points - centres[own]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    directions = _cosine_directions(rays, np.random.default_rng(seed))
    open_share = np.empty(len(points))
    reach = radius + radii.max()
    for start in range(0, len(points), 32):
        chunk = slice(start, start + 32)
        origin = points[chunk] + 1e-3 * normal[chunk]
        near = np.unique(np.concatenate(tree.query_ball_point(origin, reach)).astype(int))
        c, r = centres[near], radii[near]
        d = np.einsum("kij,nj->kni", _frame_about(normal[chunk]), directions)  # (k, n, 3)
        offset = origin[:, None, :] - c[None]  # (k, m, 3)
        b = np.einsum("kni,kmi->knm", d, offset)
        clearance = (offset**2).sum(axis=2) - r**2  # (k, m)
        disc = b**2 - clearance[:, None, :]
        t = -b - np.sqrt(np.maximum(disc, 0))
        blocked = ((disc >= 0) & (t > 0) & (t < radius) & (clearance[:, None, :] > 0)).any(2)
        open_share[chunk] = 1 - blocked.mean(axis=1)
    return open_share


def _view_points(depth_distance, view, projection, size):
    """World points of pixels at view distance `depth_distance` (h, w; Blender's Z pass)."""
    height, width = depth_distance.shape
    y, x = np.mgrid[:height, :width] + 0.5
    ndc = np.stack([x / width * 2 - 1, y / height * 2 - 1], axis=-1)
    # a view-space ray through each pixel, scaled to its view depth
    inverse = np.linalg.inv(projection)
    far = np.concatenate([ndc, np.ones_like(ndc)], axis=-1) @ inverse.T
    direction = far[..., :3] / far[..., 3:]
    view_point = direction * (depth_distance / -direction[..., 2])[..., None]
    world = np.concatenate([view_point, np.ones(view_point.shape[:2] + (1,))], axis=-1)
    return (world @ np.linalg.inv(view).T)[..., :3]


def measure_ao(lod):
    from scipy.ndimage import distance_transform_edt

    centres, radii = lod_points(lod)
    centres, radii = centres * SCALE, radii * SCALE
    rows, pictures = [], {}
    for view_label, closer in (("full", 1.0), ("close", 2.2)):
        view, projection, _ = framed_camera(lod, AO_SIZE, closer)
        plain = _scene(lod).render(view, projection, AO_SIZE)
        covered = plain["colour"][..., 3] > 0.999
        points = _view_points(plain["depth"], view, projection, AO_SIZE)[covered]
        row, column = np.indices(covered.shape)
        border = np.minimum.reduce([row, column, covered.shape[0] - 1 - row,
                                    covered.shape[1] - 1 - column])  # pixels to the edge
        silhouette = distance_transform_edt(covered) <= 3
        for radius_a in (5.0, 10.0):
            shaded = _scene(lod, ambient_occlusion=True, ao_radius=radius_a).render(
                view, projection, AO_SIZE)
            screen = (shaded["colour"][..., :3].sum(-1)
                      / np.maximum(plain["colour"][..., :3].sum(-1), 1e-9))
            reference = np.ones(AO_SIZE[::-1])
            reference[covered] = object_space_obscurance(points, centres, radii,
                                                         radius_a * SCALE)
            radius_px = radius_a * SCALE * projection[1, 1] * AO_SIZE[1] / 2 / float(
                np.median(plain["depth"][covered]))
            regions = {"all": covered, "silhouette band": covered & silhouette,
                       "screen edge band": covered & (border < radius_px) & ~silhouette,
                       "interior": covered & (border >= radius_px) & ~silhouette}
            for region, mask in regions.items():
                if mask.sum() < 50:
                    continue
                a, b = screen[mask], reference[mask]
                rows.append({"view": view_label, "radius_A": radius_a, "region": region,
                             "pixels": int(mask.sum()),
                             "correlation": round(float(np.corrcoef(a, b)[0, 1]), 3),
                             "mean_abs_error": round(float(np.abs(a - b).mean()), 3),
                             "screen_mean": round(float(a.mean()), 3),
                             "reference_mean": round(float(b.mean()), 3)})
                print(f"bench: ao {rows[-1]}", file=sys.stderr)
            if radius_a == 10.0:
                pictures[view_label] = (np.where(covered, screen, np.nan),
                                        np.where(covered, reference, np.nan))
    return rows, pictures


# --- levels ---------------------------------------------------------------------------------

def measure_levels(lod):
    """Each level's picture, plain and with AO (10 Å), and its AO term, against level 0's:
    whether the shading changes more between levels than the geometry does."""
    view, projection, _ = framed_camera(lod, DOF_SIZE)
    frames = {}
    for level in range(4):
        plain = _scene(lod, level=level).render(view, projection, DOF_SIZE)
        shaded = _scene(lod, level=level, ambient_occlusion=True, ao_radius=10.0).render(
            view, projection, DOF_SIZE)
        term = (shaded["colour"][..., :3].sum(-1)
                / np.maximum(plain["colour"][..., :3].sum(-1), 1e-9))
        frames[level] = (_display(plain["colour"]), _display(shaded["colour"]), term,
                         plain["colour"][..., 3] > 0.999)
    rows = []
    base_plain, base_shaded, base_term, base_covered = frames[0]
    for level, (plain, shaded, term, covered) in frames.items():
        both = covered & base_covered
        change = lambda a, b: round(float(np.abs(a - b).mean(axis=-1)[both].mean()), 4)
        rows.append({"level": level,
                     "plain_ssim": round(ssim(plain, base_plain), 4),
                     "shaded_ssim": round(ssim(shaded, base_shaded), 4),
                     "plain_mean_abs_change": change(plain, base_plain),
                     "shaded_mean_abs_change": change(shaded, base_shaded),
                     "ao_mean_abs_change": round(float(np.abs(term - base_term)[both].mean()),
                                                 4),
                     "ao_mean": round(float(term[covered].mean()), 4)})
        print(f"bench: levels {rows[-1]}", file=sys.stderr)
    return rows


# --- cost -----------------------------------------------------------------------------------

def _median_ms(scene, view, projection, frames=3):
    scene.render(view, projection, COST_SIZE)  # uploads, compiles
    return float(np.median([scene.render(view, projection, COST_SIZE)["stats"]["frame_ms"]
                            for _ in range(frames)]))


def measure_cost(lod):
    view, projection, (near, far) = framed_camera(lod, COST_SIZE)
    focus = near
    variants = [("plain", None, {})]
    variants += [("ambient occlusion", r, dict(ambient_occlusion=True, ao_radius=r))
                 for r in (2.0, 5.0, 10.0, 20.0, 50.0)]
    variants += [("edges", w, dict(edges=True, outline_width=w, halo_width=w))
                 for w in (1.0, 2.0, 4.0, 8.0, 16.0)]
    variants += [("depth of field", c, dict(dof_max_coc=c)) for c in (4.0, 8.0, 16.0, 32.0,
                                                                       64.0)]
    rows = []
    plain_ms = None
    for effect, parameter, settings in variants:
        scene = _scene(lod, **settings)
        if effect == "depth of field":
            # every circle beyond the largest drawn: the gather reads its whole disc
            _focus(scene, focus, fstop_for(2 * parameter, focus, (near, far), projection,
                                           COST_SIZE[0]))
        ms = _median_ms(scene, view, projection)
        plain_ms = ms if plain_ms is None else plain_ms
        rows.append({"effect": effect, "parameter": parameter, "frame_ms": round(ms, 1),
                     "added_ms": round(ms - plain_ms, 1),
                     "relative": round(ms / plain_ms, 3)})
        print(f"bench: cost {rows[-1]}", file=sys.stderr)
    return rows


# --- charts ---------------------------------------------------------------------------------

def chart(out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 4, figsize=(20, 4.8))
    if (out / "effects_cost.csv").is_file():
        cost = read_csv(out / "effects_cost.csv")
        plain = next(float(r["frame_ms"]) for r in cost if r["effect"] == "plain")
        for effect, unit in (("ambient occlusion", "radius Å"), ("edges", "width px"),
                             ("depth of field", "largest CoC px")):
            rows = [r for r in cost if r["effect"] == effect]
            axes[0].plot([float(r["parameter"]) for r in rows],
                         [float(r["relative"]) for r in rows], "o-", label=f"{effect} ({unit})")
        axes[0].set_xscale("log")
        axes[0].set_yscale("log")
        axes[0].set_xlabel("parameter")
        axes[0].set_ylabel("frame time / plain frame (llvmpipe)")
        axes[0].set_title(f"cost, 1sva 960×540 (plain frame {plain:.0f} ms)")
        axes[0].legend(fontsize=8)
    if (out / "effects_dof.csv").is_file():
        dof = read_csv(out / "effects_dof.csv")
        labels = [f"{r['structure']} {r['focus']}, {float(r['largest_coc_px']):g} px"
                  for r in dof]
        y = np.arange(len(dof))
        for shift, key, label in ((-0.27, "sharp_ssim", "no depth of field"),
                                  (0.0, "gather_ssim", "gather (molod)"),
                                  (0.27, f"reference_{DOF_SAMPLES // 2}_ssim",
                                   f"reference at {DOF_SAMPLES // 2} samples")):
            axes[1].barh(y + shift, [float(r[key]) for r in dof], 0.27, label=label)
        axes[1].set_yticks(y, labels, fontsize=7)
        axes[1].set_xlim(0.85, 1.0)
        axes[1].set_xlabel(f"SSIM against the {DOF_SAMPLES}-sample thin lens")
        axes[1].set_title("depth of field against the accumulation reference")
        axes[1].legend(fontsize=7, loc="lower left")
    if (out / "effects_ao.csv").is_file():
        ao = [r for r in read_csv(out / "effects_ao.csv") if float(r["radius_A"]) == 10.0]
        y = np.arange(len(ao))
        axes[2].barh(y, [float(r["correlation"]) for r in ao])
        axes[2].set_yticks(y, [f"{r['view']} view: {r['region']}" for r in ao], fontsize=7)
        axes[2].set_xlim(0, 1)
        axes[2].set_xlabel("correlation with object-space AO")
        axes[2].set_title("ambient occlusion (10 Å), 1f2n model")
    if (out / "effects_levels.csv").is_file():
        levels = read_csv(out / "effects_levels.csv")
        x = [int(r["level"]) for r in levels]
        for key, label in (("plain_mean_abs_change", "picture without AO"),
                           ("shaded_mean_abs_change", "picture with AO"),
                           ("ao_mean_abs_change", "AO term")):
            axes[3].plot(x, [float(r[key]) for r in levels], "o-", label=label)
        axes[3].set_xticks(x)
        axes[3].set_xlabel("level drawn")
        axes[3].set_ylabel("mean |change| from level 0")
        axes[3].set_title("levels: 1sva full view, AO 10 Å")
        axes[3].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(out / "effects.png", dpi=100)
    plt.close(figure)


def picture_dof(pictures, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(pictures), 3, figsize=(15, 3 * len(pictures)))
    for row, (name, shown) in zip(np.atleast_2d(axes), pictures.items()):
        for axis, key in zip(row, ("sharp", "gather", "reference")):
            axis.imshow(shown[key][::-1])
            axis.set_title(f"{name}: {key}" + (f" ({DOF_SAMPLES} lens samples)"
                                               if key == "reference" else ""))
            axis.axis("off")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def picture_ao(pictures, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(pictures), 3, figsize=(12, 4 * len(pictures)))
    for row, (name, (screen, reference)) in zip(np.atleast_2d(axes), pictures.items()):
        for axis, image, title, cmap, limits in (
                (row[0], screen, "screen space (molod)", "gray", (0, 1)),
                (row[1], reference, "object space (128 rays)", "gray", (0, 1)),
                (row[2], screen - reference, "screen − object", "RdBu", (-0.5, 0.5))):
            shown = axis.imshow(image[::-1], cmap=cmap, vmin=limits[0], vmax=limits[1])
            axis.set_title(f"{name} view: {title}")
            axis.axis("off")
        figure.colorbar(shown, ax=row[2], fraction=0.046)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


if __name__ == "__main__":
    main()

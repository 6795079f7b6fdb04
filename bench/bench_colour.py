"""
Benchmark of the colour of coarse levels: how far, in colour, 1sva assembly 1 (958,980 atoms)
at levels 1 to 4 lies from level 0 when a coarse point takes its atoms' mean colour or the
colour most of them have (the majority rule): by element (a full and a close view), by chain
and by residue (the full view).

Each level is rendered with the MOLOD engine (bpy wheel, Mesa llvmpipe) at 960×540 from the
same camera: the full view frames the capsid, the close one is three times nearer. Compared
with level 0:

* ``delta_e_block``: the mean CIE76 ΔE (CIELAB, D65) between the images' colours averaged over
  blocks of 16×16 pixels (in linear light, over the pixels both cover), i.e. the colour one
  sees where the spheres are too small to tell apart, the geometry's own change averaged out;
  ``delta_e_4px`` the same over 4×4 blocks, ``delta_e_pixel`` pixel by pixel;
* ``delta_e_mean``: ΔE between the mean colours of the two whole images;
* ``chroma``: the CIELAB chroma of the image's mean colour (0: grey; the pink of averaged red,
  blue and grey atoms raises it);
* SSIM and PSNR (:mod:`image_metrics`), which see geometry as much as colour.

Writes ``colour.csv`` and ``colour.png`` (ΔE per level and the pictures) to ``--out``. Run with
``make bench-colour`` (about 6 minutes here); ``--chart-only`` redraws the chart from the CSV.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import built_lod, framed_camera, read_csv, write_csv  # noqa: E402
from blender_scene import Scene  # noqa: E402
from image_metrics import psnr, ssim  # noqa: E402

from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE  # noqa: E402

SIZE = (960, 540)
LEVELS = (0, 1, 2, 3, 4)
RULES = ("MEAN", "MAJORITY")
#: (scheme, view): the view's camera is this many times nearer than the full view's
CASES = (("ELEMENT", "full", 1.0), ("ELEMENT", "close", 3.0), ("CHAIN", "full", 1.0),
         ("RESIDUE", "full", 1.0))
BLOCK = 16
BACKGROUND = np.array([0.05, 0.05, 0.05])  # what the pictures are shown over


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench")
    parser.add_argument("--chart-only", action="store_true",
                        help="redraw the ΔE chart from colour.csv (no pictures)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    if args.chart_only:
        chart(read_csv(args.out / "colour.csv"), {}, args.out / "colour.png")
        return
    # a build with residue names (the other benchmarks' 1sva may predate them)
    lod = built_lod(args.cache, "1sva-assembly1-residues.lod", "1sva.cif.gz", "1")
    rows, pictures = measure(lod)
    write_csv(args.out / "colour.csv", rows)
    chart(rows, pictures, args.out / "colour.png")
    print(f"bench: results in {args.out}", file=sys.stderr)


def measure(lod):
    """One row per case, level and rule; and the pictures of element colours, full view."""
    rows, pictures = [], {}
    for scheme, view_name, closer in CASES:
        view, projection, _ = framed_camera(lod, SIZE, closer)
        reference = None
        for level in LEVELS:
            for rule in RULES:
                if level == 0 and rule == "MEAN":
                    continue  # level 0 is the atoms: both rules draw the same
                frame = render(lod, scheme, level, rule, view, projection)
                if reference is None:
                    reference = frame
                row = {"scheme": scheme, "view": view_name, "level": level,
                       "rule": "ATOMS" if level == 0 else rule,
                       "points_drawn": frame["stats"]["points_drawn"],
                       **colour_metrics(frame["colour"], reference["colour"])}
                rows.append(row)
                print(f"bench: {row}", file=sys.stderr)
                if (scheme, view_name) == ("ELEMENT", "full"):  # the square in the middle
                    side = (SIZE[0] - SIZE[1]) // 2
                    pictures[(level, row["rule"])] = display(frame["colour"][:, side:-side])
    return rows, pictures


def render(lod, scheme, level, rule, view, projection):
    scene = Scene()
    scene.add(lod, scale=SCALE, colour_scheme=scheme, coarse_colour=rule,
              lod_mode="MANUAL", basic_level=level, render_level=float(level))
    scene.scene.render.film_transparent = True
    return scene.render(view, projection, SIZE)


def display(colour):
    """A premultiplied linear RGBA frame over the background, sRGB-encoded (h, w, 3)."""
    rgb = np.clip(colour[..., :3] + BACKGROUND * (1 - colour[..., 3:4]), 0, 1)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)


def lab(linear_rgb):
    """CIELAB (D65) of linear sRGB colours (..., 3) in 0..1."""
    xyz = linear_rgb @ np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722],
                                 [0.0193, 0.1192, 0.9505]]).T
    xyz = xyz / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def block_colours(colour, block):
    """Mean straight colour (linear) and coverage of each `block`×`block` block of a
    premultiplied frame."""
    h, w = (colour.shape[0] // block) * block, (colour.shape[1] // block) * block
    blocks = colour[:h, :w].reshape(h // block, block, w // block, block, 4).sum(axis=(1, 3))
    coverage = blocks[..., 3] / block**2
    return blocks[..., :3] / np.maximum(blocks[..., 3:], 1e-9), coverage


def delta_e(colour, reference, block):
    """Mean ΔE of the blocks that both frames cover more than half of."""
    mine, mine_cover = block_colours(colour, block)
    theirs, their_cover = block_colours(reference, block)
    both = (mine_cover > 0.5) & (their_cover > 0.5)
    return float(np.linalg.norm(lab(mine[both]) - lab(theirs[both]), axis=-1).mean())


def colour_metrics(colour, reference):
    """ΔE of blocks and of the whole image's mean colour, chroma, SSIM, PSNR."""
    mean = colour[..., :3].sum(axis=(0, 1)) / colour[..., 3].sum()
    mean_reference = reference[..., :3].sum(axis=(0, 1)) / reference[..., 3].sum()
    mean_lab = lab(mean)
    clipped = np.clip(mean, 0, 1)
    srgb = np.where(clipped <= 0.0031308, 12.92 * clipped, 1.055 * clipped ** (1 / 2.4) - 0.055)
    return {"delta_e_block": delta_e(colour, reference, BLOCK),
            "delta_e_4px": delta_e(colour, reference, 4),
            "delta_e_pixel": delta_e(colour, reference, 1),
            "delta_e_mean": float(np.linalg.norm(mean_lab - lab(mean_reference))),
            "chroma": float(np.hypot(mean_lab[1], mean_lab[2])),
            "mean_colour": "#" + "".join(f"{int(round(c * 255)):02x}" for c in srgb),
            "ssim": ssim(display(colour), display(reference)),
            "psnr": psnr(display(colour), display(reference))}


def chart(rows, pictures, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels_shown = (0, 2, 3, 4) if pictures else ()
    figure = plt.figure(figsize=(5 + 2.7 * len(levels_shown), 5.0))
    grid = figure.add_gridspec(2, 2 + len(levels_shown))
    axis = figure.add_subplot(grid[:, :2])
    styles = {("ELEMENT", "full"): "-", ("ELEMENT", "close"): "--", ("CHAIN", "full"): ":",
              ("RESIDUE", "full"): "-."}
    for (scheme, view), style in styles.items():
        for rule, colour in (("MEAN", "tab:pink"), ("MAJORITY", "tab:grey")):
            mine = [r for r in rows if (r["scheme"], r["view"], r["rule"]) == (scheme, view, rule)]
            axis.plot([int(r["level"]) for r in mine], [float(r["delta_e_block"]) for r in mine],
                      style, marker="o", color=colour,
                      label=f"{scheme.lower()}, {rule.lower()}, {view} view")
    axis.set(xlabel="level", ylabel=f"mean ΔE (CIE76) of {BLOCK}×{BLOCK} px blocks vs level 0",
             title="1sva assembly 1 (pictures: by element)", xticks=LEVELS[1:])
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    for row, rule in enumerate(RULES):
        for column, level in enumerate(levels_shown):
            key = (0, "ATOMS") if level == 0 else (level, rule)
            if key not in pictures:
                continue
            picture = figure.add_subplot(grid[row, 2 + column])
            picture.imshow(pictures[key][::-1])
            picture.set_title("level 0 (atoms)" if level == 0 else
                              f"level {level}, {rule.lower()}", fontsize=9)
            picture.axis("off")
    figure.tight_layout()
    figure.savefig(path, dpi=100)


if __name__ == "__main__":
    main()

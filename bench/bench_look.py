"""
Benchmark of the first picture's look and cost: what ambient occlusion, edges and the
colour scheme cost and what they show, on 1sva assembly 1 (958,980 atoms) and 1M4X assembly 1
(16,284,240 atoms), both instanced, and the 64-copy lattice of 1M4X (``--grid 4``, about 10⁹
atoms), through the command line as a user renders (bpy wheel, Mesa llvmpipe, 2 cores).

Variants: the old defaults (by element, no effects), by element with AO, by element with
edges, by chain without effects, and the new defaults (by chain, AO, edges, copies shaded by
their cell); and the edges as they were (no jump in pixels, widths not thinned below 1080
rows: ``--edge-jump-pixels 0`` and widths scaled up by 1080 / height) against the edges now.

Per variant and size (640×360 and 960×540; 1sva also 1920×1080): the frame time (median of
the warm frames of ``--repeat 3``; the lattice one frame, as it takes minutes), and what the
picture shows: the share of the molecule's pixels the edges darken by over 10 % (against the
same render with ``--no-edges``, the depth cue off in both), the RMS contrast of luminance over the molecule (std / mean)
and the mean CIELAB chroma (how far it is from one grey or one mauve).

Writes ``look.csv``, ``look.png`` (charts) and ``look_pictures.png`` (before and after) to
``--out``, and the README's figure to ``docs/images/first-picture.png``. Run with
``make bench-look``.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "bench")]

from bench_scenes import built_lod, read_csv, write_csv  # noqa: E402

SIZES = ((640, 360), (960, 540))
OLD = ["--colour", "element", "--no-ao", "--no-edges"]
VARIANTS = {
    "old defaults (element, no effects)": OLD,
    "element + AO": ["--colour", "element", "--no-edges"],
    "element + edges": ["--colour", "element", "--no-ao"],
    "chain, no effects": ["--no-ao", "--no-edges"],
    "new defaults (chain, AO, edges)": [],
}


def old_edges(height):
    """The edges as they were: no jump in pixels, the default widths at every height."""
    scale = 1080 / height
    return ["--edge-jump-pixels", "0", "--outline-width", f"{min(2.0 * scale, 16):g}",
            "--halo-width", f"{min(4.0 * scale, 16):g}"]


def render(lod, out, size, arguments, repeat=3, grid=1):
    """One command-line render: (image sRGB 0..1 (h, w, 4), warm median frame ms)."""
    from PIL import Image

    stats = out.with_suffix(".json")
    command = [sys.executable, "-m", "molod_addon", "render", str(lod), "-o", str(out),
               "--width", str(size[0]), "--height", str(size[1]), "--transparent",
               "--repeat", str(repeat), "--grid", str(grid), "--stats", str(stats), *arguments]
    subprocess.run(command, check=True, capture_output=True, cwd=ROOT)
    frames = json.loads(stats.read_text())["frame_ms_all"]
    warm = frames[1:] or frames
    return np.asarray(Image.open(out).convert("RGBA"), np.float64) / 255, float(np.median(warm))


def _linear(srgb):
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def lab(srgb):
    """CIELAB (D65) of sRGB colours 0..1, (..., 3)."""
    rgb = _linear(srgb)
    matrix = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722],
                       [0.0193, 0.1192, 0.9505]])
    xyz = rgb @ matrix.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def looks(image, plain=None):
    """What a picture shows over its molecule (alpha > 0.5): RMS contrast, mean chroma and,
    against `plain` (the same without edges), the share darkened by over 10 %."""
    molecule = image[..., 3] > 0.5
    luminance = _linear(image[..., :3]) @ np.array([0.2126, 0.7152, 0.0722])
    values = luminance[molecule]
    colour = lab(image[..., :3][molecule])
    row = {"rms_contrast": round(float(values.std() / max(values.mean(), 1e-9)), 3),
           "chroma": round(float(np.hypot(colour[:, 1], colour[:, 2]).mean()), 1)}
    if plain is not None:
        before = (_linear(plain[..., :3]) @ np.array([0.2126, 0.7152, 0.0722]))[molecule]
        row["edge_darkened_share"] = round(float(np.mean(values < 0.9 * before)), 3)
    return row


def measure(name, lod, cache, sizes, grid=1, repeat=3, variants=VARIANTS):
    rows, pictures = [], {}
    for size in sizes:
        tag = f"{name}-{size[0]}x{size[1]}"
        images = {}
        for variant, arguments in variants.items():
            image, ms = render(lod, cache / f"{tag}-{len(images)}.png", size, arguments, repeat,
                               grid)
            images[variant] = image
            rows.append({"structure": name, "width": size[0], "height": size[1],
                         "variant": variant, "frame_ms": round(ms, 1), **looks(image)})
            print(f"bench: look {rows[-1]}", file=sys.stderr)
        pictures[size] = images
        if "new defaults (chain, AO, edges)" in images and grid == 1:
            # the edges alone: the depth cue, drawn by the same pass, off in all three
            new, _ = render(lod, cache / f"{tag}-edges.png", size, ["--depth-cue", "0"], 1,
                            grid)
            plain, _ = render(lod, cache / f"{tag}-noedges.png", size, ["--no-edges"], 1, grid)
            old, ms = render(lod, cache / f"{tag}-oldedges.png", size,
                             old_edges(size[1]) + ["--depth-cue", "0"], repeat, grid)
            for variant, image in (("edges now", new), ("edges as they were", old)):
                rows.append({"structure": name, "width": size[0], "height": size[1],
                             "variant": variant,
                             "frame_ms": round(ms, 1) if image is old else "",
                             **looks(image, plain)})
                print(f"bench: look {rows[-1]}", file=sys.stderr)
            images["edges as they were"], images["edges now"] = old, new
    return rows, pictures


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "build" / "bench")
    parser.add_argument("--no-lattice", action="store_true", help="leave out the lattice")
    parser.add_argument("--chart-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    renders = args.cache / "look"
    renders.mkdir(parents=True, exist_ok=True)
    if not args.chart_only:
        sva = built_lod(args.cache, "1sva-assembly1.lod", "1sva.cif.gz", "1")
        m4x = built_lod(args.cache, "1M4X-assembly1.lod", "1M4X.cif", "1")
        rows, pictures = measure("1sva", sva, renders, SIZES + ((1920, 1080),))
        more, pictures_m4x = measure("1M4X", m4x, renders, SIZES)
        rows += more
        lattice = {}
        if not args.no_lattice:
            two = {k: VARIANTS[k] for k in ("old defaults (element, no effects)",
                                            "new defaults (chain, AO, edges)")}
            more, lattice = measure("1M4X lattice 4×4×4", m4x, renders, SIZES[:1], grid=4,
                                    repeat=1, variants=two)
            rows += more
        write_csv(args.out / "look.csv", rows)
        picture(pictures, pictures_m4x, lattice, args.out / "look_pictures.png",
                ROOT / "docs" / "images" / "first-picture.png")
    chart(args.out)
    print(f"bench: results in {args.out}", file=sys.stderr)


def _quantized(image, path):
    from PIL import Image

    rgb = Image.fromarray(np.uint8(np.clip(image, 0, 1) * 255 + 0.5))
    rgb.quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        path, optimize=True)


def _over_grey(image):
    return image[..., :3] * image[..., 3:] + 0.2 * (1 - image[..., 3:])


def picture(pictures, pictures_m4x, lattice, path, figure_path):
    """Before (old defaults) above after (new defaults): 1sva, 1M4X and the lattice at
    640×360; the README's figure is the same without the lattice when it was left out."""
    before, after = "old defaults (element, no effects)", "new defaults (chain, AO, edges)"
    columns = [pictures[(640, 360)], pictures_m4x[(640, 360)]]
    if lattice:
        columns.append(lattice[(640, 360)])
    # the middle 440 of each frame's 640 columns: the structures, little empty film
    grid = np.concatenate([np.concatenate([_over_grey(c[k])[:, 100:540] for c in columns],
                                          axis=1) for k in (before, after)], axis=0)
    _quantized(grid, path)
    _quantized(grid, figure_path)
    edges = np.concatenate([_over_grey(pictures[(640, 360)][k]) for k in
                            ("edges as they were", "edges now")], axis=1)
    _quantized(edges, path.with_name("look_edges.png"))


def chart(out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_csv(out / "look.csv")
    figure, axes = plt.subplots(1, 3, figsize=(20, 5.5))
    groups = list(dict.fromkeys(f"{r['structure']}\n{r['width']}×{r['height']}" for r in rows))
    width = 0.8 / len(VARIANTS)
    for k, variant in enumerate(VARIANTS):
        found = {f"{r['structure']}\n{r['width']}×{r['height']}": r for r in rows
                 if r["variant"] == variant}
        x = [g for g, group in enumerate(groups) if group in found]
        for axis, key in ((axes[0], "frame_ms"), (axes[2], "rms_contrast")):
            axis.bar(np.array(x) + (k - len(VARIANTS) / 2 + 0.5) * width,
                     [float(found[groups[g]][key]) for g in x], width, label=variant)
    for axis, label, title in ((axes[0], "frame time, ms (llvmpipe, 2 shared cores)",
                                "cost of each default"),
                               (axes[2], "RMS contrast of luminance over the molecule",
                                "what the picture shows")):
        axis.set_xticks(range(len(groups)), groups, fontsize=8)
        axis.set_ylabel(label)
        axis.set_title(title)
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=7)
    share = [r for r in rows if r.get("edge_darkened_share")]
    labels = [f"{r['structure']} {r['width']}×{r['height']} {r['variant']}" for r in share]
    axes[1].barh(range(len(share)), [float(r["edge_darkened_share"]) for r in share],
                 color=["tab:green" if r["variant"] == "edges now" else "tab:red"
                        for r in share])
    axes[1].set_yticks(range(len(share)), labels, fontsize=8)
    axes[1].set_xlabel("share of molecule pixels the edges darken by > 10 %")
    axes[1].set_title("edges on small renders")
    figure.tight_layout()
    figure.savefig(out / "look.png", dpi=100)


if __name__ == "__main__":
    main()

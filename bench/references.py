"""
Converged reference images: level 0, every point drawn, supersampled until more samples no
longer change the picture.

A 1920×1080 full view of 1M4X puts 1.76 Å in a pixel, so its atoms are 2 px across and one
sample per pixel is itself aliased: a variant scored against it is scored against a picture
that is not the truth either. The reference here is rendered through
``python -m molod_addon render`` (the MOLOD engine in the bpy wheel) at 1, 2 and 4 samples
per pixel edge, and at 8 (4 at twice the size, averaged 2×2 in numpy: the same box filter
over 8×8 samples, past the command line's limit of 4). The finest is the reference; the
convergence table gives each sample count's SSIM and PSNR against it, and the step from 4 to
8 shows how far the reference itself is from the limit. References are cached as ``.npz``
beside the ``.lod`` files, keyed by the ``.lod``'s name, size and mtime, the camera and the
colour scheme.
"""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from image_metrics import compare

__all__ = ["SAMPLES", "REFERENCE_SAMPLES", "Reference", "render", "render_reused",
           "reference_camera", "converged_reference"]

ROOT = Path(__file__).resolve().parents[1]
#: Samples per pixel edge of the convergence series; the last is the reference.
SAMPLES = (1, 2, 4, 8)
REFERENCE_SAMPLES = SAMPLES[-1]


class Reference:
    """A converged reference: `image` (h, w, 4; RGBA in 0..1, row 0 at the bottom), `depth`
    (h, w; Å, inf where empty), `camera` (the camera JSON every variant is rendered from),
    `camera_path` (that JSON on disk, for ``--camera-from``) and `convergence` (one dict per
    sample count: samples, ssim, psnr, silhouette_iou, depth_error_A against the reference)."""

    def __init__(self, image, depth, camera, camera_path, convergence):
        self.image, self.depth = image, depth
        self.camera, self.camera_path = camera, camera_path
        self.convergence = convergence


def render(lod, stem, options, colour="chain"):
    """One render of `lod` through the command line; returns (image, depth, stats): the
    RGBA image (h, w, 4; 0..1, row 0 at the bottom), the Z pass (h, w; Å) and the stats
    JSON. `stem` names the files written (``.png``, ``.json``, ``.npy``)."""
    image, depth, stats, _ = _files(stem)
    command = [sys.executable, "-m", "molod_addon", "render", lod, "-o", image, "--stats",
               stats, "--depth-out", depth, "--transparent", "--colour", colour, *options]
    done = subprocess.run([str(c) for c in command], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, command))} failed:\n{done.stderr[-2000:]}")
    return _read(stem)


def render_reused(lod, stem, options, colour="chain"):
    """:func:`render`, or what a render of the same `lod` (its name, size and mtime) with
    the same `options` and `colour` left at `stem` (an ``.args`` file beside the others
    says which; a ``--camera-from`` JSON counts by its content, not its path): a rerun of a
    bench renders only what changed."""
    status = Path(lod).stat()
    key = json.dumps([Path(lod).name, status.st_size, status.st_mtime_ns, colour,
                      [Path(o).read_text() if str(o).endswith(".json") else str(o)
                       for o in options]])
    done = _files(stem)[3]
    if done.is_file() and done.read_text() == key:
        return _read(stem)
    result = render(lod, stem, options, colour)
    done.write_text(key)
    return result


def _files(stem):
    """The image, depth, stats and arguments files of the render at `stem`: suffixes
    appended, not Path.with_suffix, so that a stem such as "radius-eq3.2-level1" keeps its
    name."""
    stem = Path(stem)
    return tuple(stem.with_name(stem.name + suffix)
                 for suffix in (".png", ".npy", ".json", ".args"))


def _read(stem):
    """(image, depth, stats) of the render at `stem`, as :func:`render` returns them."""
    import matplotlib.image

    image, depth, stats, _ = _files(stem)
    return (matplotlib.image.imread(image)[::-1].astype(np.float64), np.load(depth),
            json.loads(stats.read_text()))


def reference_camera(lod, view, size, scratch):
    """The camera JSON path of the command line's `view` ("full" or "close") of `lod` at
    `size` ((width, height) px), written under `scratch`; rendered once at level 0, and
    reused while `scratch` holds it and it is newer than `lod`."""
    stem = Path(scratch) / f"{Path(lod).stem}-{view}-{size[0]}x{size[1]}-camera"
    path = stem.with_name(stem.name + "-only.json")
    if path.is_file() and path.stat().st_mtime_ns > Path(lod).stat().st_mtime_ns:
        return path
    _, _, stats = render(lod, stem, ["--lod", "0", "--view", view, "--width", str(size[0]),
                                     "--height", str(size[1])])
    path.write_text(json.dumps(stats["camera"]))
    return path


def converged_reference(lod, camera_path, scratch, colour="chain", cache=None,
                        samples=SAMPLES, rendered=None):
    """The converged reference of `lod` seen by the camera JSON at `camera_path`
    (:class:`Reference`); rendered under `scratch`, or read from `cache` (a folder) when
    rendered before with the same inputs. `samples` is the convergence series (samples per
    pixel edge, ascending); its last is the reference: fewer than :data:`SAMPLES` where the
    finest is too slow or too big (an 8-sample 1080p frame is a 15360×8640 framebuffer).
    `rendered` maps sample counts to (image, depth) the caller has already rendered the same
    way (level 0, ``--no-occlusion``, that ``--supersampling``, this camera), which are not
    rendered again."""
    lod, camera_path = Path(lod), Path(camera_path)
    camera = json.loads(camera_path.read_text())
    camera = camera.get("camera", camera)
    samples = tuple(samples)
    cached = _cache_path(lod, camera, colour, cache, samples) if cache is not None else None
    if cached is not None and cached.is_file():
        with np.load(cached) as stored:
            return Reference(stored["image"], stored["depth"], camera, camera_path,
                             json.loads(str(stored["convergence"])))
    # the finest first, then each coarser one compared and dropped: one finest image and
    # one other in memory at a time (a 1M4X 1080p image is 33 MB, its 8-sample render 2 GB)
    rendered = rendered or {}

    def at(count):
        if count in rendered:
            return rendered[count]
        return _render_at(lod, camera, count, Path(scratch), colour)

    image, depth = at(samples[-1])
    convergence = []
    for count in samples:
        other = (image, depth) if count == samples[-1] else at(count)
        convergence.append({"samples": count, **compare(other[0], image, other[1], depth)})
    if cached is not None:
        cached.parent.mkdir(parents=True, exist_ok=True)
        partial = cached.with_suffix(".partial.npz")
        np.savez_compressed(partial, image=image.astype(np.float32),
                            depth=depth.astype(np.float32),
                            convergence=json.dumps(convergence))
        partial.replace(cached)
    return Reference(image, depth, camera, camera_path, convergence)


def _render_at(lod, camera, samples, scratch, colour):
    """Level 0, every point, `samples` per pixel edge: (image, depth) at the camera's size.
    Beyond the command line's 4, renders `samples` / 4 times larger at 4 and averages the
    blocks (the depth takes the nearest, as the renderer's own supersampling does)."""
    scale, per_edge = (1, samples) if samples <= 4 else (samples // 4, 4)
    if scale * per_edge != samples:
        raise ValueError(f"{samples} samples per pixel edge is neither ≤ 4 nor 4 × an integer")
    scaled = dict(camera, size=[side * scale for side in camera["size"]])
    camera_file = scratch / f"{lod.stem}-camera-x{scale}.json"
    camera_file.write_text(json.dumps(scaled))
    image, depth, _ = render(lod, scratch / f"{lod.stem}-reference-s{samples}",
                             ["--lod", "0", "--no-occlusion", "--supersampling", str(per_edge),
                              "--camera-from", camera_file], colour)
    if scale == 1:
        return image, depth
    height, width = camera["size"][1], camera["size"][0]
    blocks = (height, scale, width, scale)
    return (image.reshape(*blocks, 4).mean(axis=(1, 3)),
            depth.reshape(*blocks).min(axis=(1, 3)))


def _cache_path(lod, camera, colour, cache, samples=SAMPLES):
    status = lod.stat()
    key = json.dumps([lod.name, status.st_size, status.st_mtime_ns, camera, colour,
                      list(samples)], sort_keys=True)
    return Path(cache) / f"{lod.stem}-{hashlib.sha1(key.encode()).hexdigest()[:12]}.npz"

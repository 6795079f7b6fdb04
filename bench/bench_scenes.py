"""
What the rendering benchmarks share: the real structures built once into a cache of ``.lod``
files, the atoms a ``.lod`` holds, a camera that frames them, and CSV in and out.
"""

import csv
from pathlib import Path

import numpy as np

from blender_scene import camera_at, perspective

__all__ = ["DATA", "built_lod", "lod_points", "framing", "framed_camera", "write_csv",
           "read_csv"]

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def built_lod(cache, name, source, assembly):
    """`cache`/`name`, built from ``shared/data``/`source` (its `assembly`, or the deposited
    model for None) unless it is there already."""
    from preprocess.build import build_lod

    path = cache / name
    if not path.is_file():
        build_lod(DATA / source, path, assembly=assembly, jobs=2)
    return path


def lod_points(lod):
    """Centres and radii (Å) of every atom as the .lod holds them (level 0), where its
    copies place them in an instanced file."""
    from molod_addon.core.dataset import Dataset
    from preprocess.pointcode import unpack_points

    dataset = Dataset(lod)
    unpacked = [unpack_points(dataset.points(page, 0))[:2] for page in range(dataset.n_pages)]
    return (np.concatenate([dataset.placed(page, c) for page, (c, _) in enumerate(unpacked)])
            .astype(np.float64), np.concatenate([r for _, r in unpacked]).astype(np.float64))


def framing(centres, radii, aspect=1.0):
    """A camera on +z that frames the points in a 40° vertical field of view, and its
    projection for images of `aspect` (width / height)."""
    low, high = (centres - radii[:, None]).min(axis=0), (centres + radii[:, None]).max(axis=0)
    middle, extent = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    distance = extent / np.sin(np.radians(20)) * 1.05
    return (camera_at(middle[2] + distance, middle[0], middle[1]),
            perspective(np.radians(40), aspect, distance - 2 * extent, distance + 2 * extent))


def framed_camera(lod, size, closer=1.0):
    """View and projection (Blender units) framing `lod`'s atoms from +z (:func:`framing`),
    moved `closer` times nearer to their middle, with a clip range around the atoms, and the
    nearest and farthest view depth of an atom centre (Blender units)."""
    from molod_addon.core.units import BLENDER_UNITS_PER_ANGSTROM as SCALE

    centres, radii = lod_points(lod)
    centres, radii = centres * SCALE, radii * SCALE
    aspect = size[0] / size[1]
    view, _ = framing(centres, radii, aspect)
    view = view.copy()
    middle_depth = -(view[2, 3] + (centres[:, 2].min() + centres[:, 2].max()) / 2)
    view[2, 3] += middle_depth * (1 - 1 / closer)  # along the view axis
    depth = -(centres @ view[:3, :3].T + view[:3, 3])[:, 2]
    near, far = float(depth.min()), float(depth.max())
    clip_near = max(near - 2 * radii.max(), 0.01 * far)
    return view, perspective(np.radians(40), aspect, clip_near, 2 * far), (near, far)


def write_csv(path, rows):
    """`rows` (dicts) as a CSV at `path`, the columns those of any row in order of first
    appearance (a row without one leaves it empty); nothing for no rows."""
    if not rows:
        return
    fields = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))

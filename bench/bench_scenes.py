"""
What the rendering benchmarks share: the real structures built once into a cache of ``.lod``
files, the atoms a ``.lod`` holds, a camera that frames them, and CSV in and out.
"""

import csv
from pathlib import Path

import numpy as np

from blender_scene import camera_at, perspective

__all__ = ["DATA", "built_lod", "lod_points", "framing", "write_csv", "read_csv"]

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
    """Centres and radii (Å) of every atom as the .lod holds them (level 0)."""
    from preprocess.lodfile import LodFile
    from preprocess.pointcode import unpack_points

    stored = LodFile(lod)
    unpacked = [unpack_points(stored.points(page, 0))[:2] for page in range(len(stored))]
    return (np.concatenate([c for c, _ in unpacked]).astype(np.float64),
            np.concatenate([r for _, r in unpacked]).astype(np.float64))


def framing(centres, radii, aspect=1.0):
    """A camera on +z that frames the points in a 40° vertical field of view, and its
    projection for images of `aspect` (width / height)."""
    low, high = (centres - radii[:, None]).min(axis=0), (centres + radii[:, None]).max(axis=0)
    middle, extent = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    distance = extent / np.sin(np.radians(20)) * 1.05
    return (camera_at(middle[2] + distance, middle[0], middle[1]),
            perspective(np.radians(40), aspect, distance - 2 * extent, distance + 2 * extent))


def write_csv(path, rows):
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))

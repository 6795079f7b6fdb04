"""
Surfaces as volumes on a grid, for the benchmarks: the solvent-excluded surface (SES) of
atoms, the Gaussian surface of :mod:`molod_addon.core.surface_mesh` on the same grid, and the
depth images of a volume seen along the grid's axes.

The SES (Richards 1977) is the boundary of what a probe sphere of radius p rolling over the
atoms cannot reach. On a grid: a node is a possible probe centre when it lies at least
``rᵢ + p`` from every atom centre; a node is outside the SES when it lies within p of a
possible probe centre (scipy's exact Euclidean distance transform gives that distance).
"""

import numpy as np
from scipy import ndimage

from molod_addon.core.surface_mesh import sample_field

__all__ = ["Lattice", "gaussian_volume", "ses_volume", "axis_depths"]


class Lattice:
    """Nodes ``origin + index · spacing`` of a grid of `shape`, Å."""

    def __init__(self, origin, spacing, shape):
        self.origin = np.asarray(origin, np.float64)
        self.spacing = float(spacing)
        self.shape = tuple(int(k) for k in shape)

    @classmethod
    def around(cls, centres, margin, spacing):
        """A lattice holding `centres` (Å) with `margin` (Å) to spare on every side."""
        low = np.asarray(centres).min(axis=0) - margin
        high = np.asarray(centres).max(axis=0) + margin
        return cls(low, spacing, np.ceil((high - low) / spacing) + 1)


def gaussian_volume(lattice, centres, radii, sharpness):
    """The Gaussian field F − 1 (surface at 0, inside > 0) on `lattice`, float32."""
    return sample_field(lattice.origin, lattice.spacing, lattice.shape, centres, radii,
                        sharpness) - 1.0


def ses_volume(lattice, centres, radii, probe=1.4):
    """
    The SES as a signed quantity on `lattice`: ``(distance to the nearest possible probe
    centre) − p``, float32 of `lattice.shape`; the SES is where it is 0, inside where > 0.
    Linear between nodes, so the surface can be placed between them.
    """
    centres = np.asarray(centres, np.float64)
    radii = np.asarray(radii, np.float64)
    h = lattice.spacing
    # clearance: min over atoms of (distance to the centre − radius), within r + p + h
    clearance = np.full(int(np.prod(lattice.shape)), np.inf)
    strides = np.array([lattice.shape[1] * lattice.shape[2], lattice.shape[2], 1])
    k = int(np.ceil((radii.max() + probe) / h)) + 1
    axis = np.arange(-k, k + 1)
    offsets = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    rows = max(1, 2**22 // len(offsets))
    for start in range(0, len(centres), rows):
        c, r = centres[start:start + rows], radii[start:start + rows]
        node = np.rint((c - lattice.origin) / h).astype(np.int64)[:, None, :] + offsets[None]
        distance = np.linalg.norm(lattice.origin + node * h - c[:, None, :], axis=-1)
        np.minimum.at(clearance, node @ strides, distance - r[:, None])
    accessible = (clearance >= probe).reshape(lattice.shape)
    to_probe = ndimage.distance_transform_edt(~accessible) * h
    return (to_probe - probe).astype(np.float32)


def axis_depths(volume, spacing, iso=0.0):
    """
    Depth images of the volume ``volume > iso`` seen along each axis from both sides: for
    each of the six views, the distance (Å) from the lattice's face to the first crossing,
    interpolated linearly between nodes, and whether the ray hits at all.

    Returns
    -------
    list of (depth, hit)
        depth : float64 (a, b), Å; hit : bool (a, b).
    """
    views = []
    for axis in range(3):
        for flip in (False, True):
            v = np.moveaxis(volume, axis, -1)
            if flip:
                v = v[..., ::-1]
            inside = v > iso
            hit = inside.any(axis=-1)
            first = np.argmax(inside, axis=-1)
            before = np.maximum(first - 1, 0)
            f_in = np.take_along_axis(v, first[..., None], -1)[..., 0]
            f_out = np.take_along_axis(v, before[..., None], -1)[..., 0]
            t = np.where(first > 0, (iso - f_out) / np.where(f_in != f_out, f_in - f_out, 1), 0)
            views.append(((before + t) * spacing, hit))
    return views

"""
Geometry of instanced ``.lod`` files: where an instance puts its prototype's boxes.

An instance places prototype coordinates x at ``R @ x + t`` (its ``transform``, ``[R | t]``,
3 × 4, Å). Boxes stay axis-aligned: a transformed box is enclosed in the axis-aligned box of
its eight corners, which is exact for the box and conservative for what it holds. Pure numpy.
"""

import numpy as np

__all__ = ["transformed_boxes", "placed_bounds", "as_matrices", "round_outward",
           "rotation_deviation"]

# Largest (3 instances) × points product formed at once by placed_bounds (float64, ~100 MB).
_BOUNDS_CHUNK = 12_000_000
#: Rotations whose elements fall in the same bins of this width count as one in
#: :func:`placed_bounds` (files give operators to 10⁻⁶, so products of them differ by more).
ROTATION_BIN = 1e-6


def transformed_boxes(low, high, transform):
    """
    The axis-aligned boxes around boxes moved by transforms.

    Parameters
    ----------
    low, high : ndarray, shape=(n, 3), Å
        Corners of the boxes.
    transform : ndarray, shape=(n, 3, 4) or (3, 4)
        ``[R | t]`` of each box (or one for all).

    Returns
    -------
    low, high : ndarray, dtype=float32, shape=(n, 3), Å
        Rounded outwards to float32, so that a box never shrinks.
    """
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    transform = np.asarray(transform, np.float64)
    rotation, translation = transform[..., :3], transform[..., 3]
    centre = np.einsum("...ij,...j->...i", rotation, (low + high) / 2) + translation
    half = np.einsum("...ij,...j->...i", np.abs(rotation), (high - low) / 2)
    return round_outward(centre - half, -np.inf), round_outward(centre + half, np.inf)


def placed_bounds(prototype_spheres, instances):
    """
    The bounds of every instance's spheres: what a flattened build's bounds are.

    Copies that share a rotation share the extent around their translation, so the spheres
    are turned once per distinct rotation: an assembly of 216,000 products of 60 rotations
    turns them 60 times. Rotations that agree to :data:`ROTATION_BIN` in every element count
    as one, and the bounds grow by what that can move a sphere (less than 10⁻³ Å for a
    prototype within 300 Å of the origin), so they never shrink.

    Parameters
    ----------
    prototype_spheres : sequence of (ndarray, ndarray)
        Each prototype's sphere centres (Å, (m, 3)) and radii (Å, (m,)).
    instances : ndarray of :data:`.lodfile.INSTANCE_DTYPE`, shape=(k,)

    Returns
    -------
    low, high : ndarray, dtype=float64, shape=(3,), Å
    """
    low, high = np.full(3, np.inf), np.full(3, -np.inf)
    for p, (centre, radius) in enumerate(prototype_spheres):
        transform = instances["transform"][instances["prototype"] == p]
        centre, radius = np.asarray(centre, np.float64), np.asarray(radius, np.float64)
        rotations = np.floor(transform[:, :, :3].reshape(-1, 9) / ROTATION_BIN)
        _, first, inverse = np.unique(rotations, axis=0, return_index=True,
                                      return_inverse=True)
        turned_low, turned_high = _turned_extent(transform[first, :, :3], centre, radius)
        # a rotation within the bin of another moves a point by at most bin × Σ|x_j|
        slack = ROTATION_BIN * float(np.abs(centre).sum(axis=1).max())
        turned_low, turned_high = turned_low - slack, turned_high + slack
        inverse = inverse.ravel()
        low = np.minimum(low, (turned_low[inverse] + transform[:, :, 3]).min(axis=0))
        high = np.maximum(high, (turned_high[inverse] + transform[:, :, 3]).max(axis=0))
    return low, high


def _turned_extent(rotation, centre, radius):
    """Lowest and highest corner ((r, 3) each) of spheres turned by each of `rotation`
    ((r, 3, 3)), in chunks of :data:`_BOUNDS_CHUNK` products."""
    low, high = [], []
    step = max(1, _BOUNDS_CHUNK // (3 * len(centre)))
    for first in range(0, len(rotation), step):
        along = rotation[first:first + step].reshape(-1, 3) @ centre.T  # one axis a row
        low.append((along - radius).min(axis=1).reshape(-1, 3))
        high.append((along + radius).max(axis=1).reshape(-1, 3))
    return np.concatenate(low), np.concatenate(high)


def rotation_deviation(rotation):
    """How far each matrix (k, 3, 3) is from a rotation or reflection: the largest entry of
    |R Rᵀ − I|, float64 (k,); NaN where R is not finite."""
    rotation = np.asarray(rotation, np.float64).reshape(-1, 3, 3)
    return np.abs(np.einsum("kij,klj->kil", rotation, rotation) - np.eye(3)).max(axis=(1, 2))


def as_matrices(transform):
    """``[R | t]`` transforms ((..., 3, 4)) as 4 × 4 matrices ((..., 4, 4), float64)."""
    transform = np.asarray(transform, np.float64)
    matrices = np.zeros((*transform.shape[:-2], 4, 4))
    matrices[..., :3, :] = transform
    matrices[..., 3, 3] = 1.0
    return matrices


def round_outward(value, direction):
    """`value` as float32, rounded towards `direction` (-inf or inf) so that a box never
    shrinks."""
    rounded = value.astype(np.float32)
    inside = rounded > value if direction < 0 else rounded < value
    return np.where(inside, np.nextafter(rounded, np.float32(direction)), rounded)

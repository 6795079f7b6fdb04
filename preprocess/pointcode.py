"""
The 16-byte point of a ``.lod`` file and of the GPU textures (thesis 3.2.3, Fig. 3.9).

A point is four little-endian 32-bit words: x, y, z as float32 (Å) and one word of bits::

    bits  0-15  radius code (16 bits)
    bits 16-30  parent id: index of the point's parent in the next coarser level of its page
    bit  31     heir flag: this point is the one its parent's other children migrate into

The renderer keeps the words in an RGBA32F texture and reads the fourth with
``floatBitsToUint``. Radii are coded on a logarithmic scale between :data:`RADIUS_MIN` and
:data:`RADIUS_MAX`: the relative step is constant, so atoms (0.5–4 Å) and whole-page spheres
(hundreds of Å) share one code with an error below 0.005 Å up to 60 Å.
"""

import warnings

import numpy as np

__all__ = [
    "POINT_DTYPE", "RADIUS_MIN", "RADIUS_MAX", "MAX_PARENT_ID",
    "encode_radius", "decode_radius", "pack_points", "unpack_points",
]

#: One point as stored: shape (4,) of little-endian uint32 words (xyz are float32 bits).
POINT_DTYPE = np.dtype("<u4")
RADIUS_MIN = 0.5     # Å
RADIUS_MAX = 4096.0  # Å
MAX_PARENT_ID = (1 << 15) - 1

_CODE_MAX = (1 << 16) - 1
_LOG_MIN = np.log(RADIUS_MIN)
_LOG_SPAN = np.log(RADIUS_MAX) - np.log(RADIUS_MIN)


def encode_radius(radius):
    """
    Radius code of each radius; radii outside [RADIUS_MIN, RADIUS_MAX] are clamped with a
    warning, never wrapped.

    Parameters
    ----------
    radius : ndarray, dtype=float, shape=(n,), Å

    Returns
    -------
    ndarray, dtype=uint32, shape=(n,), values 0..65535
    """
    radius = np.asarray(radius, dtype=np.float64)
    outside = (radius < RADIUS_MIN) | (radius > RADIUS_MAX) | ~np.isfinite(radius)
    if outside.any():
        warnings.warn(
            f"{int(outside.sum())} radii outside {RADIUS_MIN}–{RADIUS_MAX:g} Å were clamped "
            f"(smallest {np.nanmin(radius):.3g} Å, largest {np.nanmax(radius):.3g} Å)"
        )
        radius = np.clip(np.nan_to_num(radius, nan=RADIUS_MIN), RADIUS_MIN, RADIUS_MAX)
    code = np.rint((np.log(radius) - _LOG_MIN) / _LOG_SPAN * _CODE_MAX)
    return code.astype(np.uint32)


def decode_radius(code):
    """Radius in Å (float32) of each radius code; the inverse of :func:`encode_radius`."""
    code = np.asarray(code, dtype=np.float64)
    return np.exp(_LOG_MIN + code / _CODE_MAX * _LOG_SPAN).astype(np.float32)


def pack_points(position, radius, parent, heir):
    """
    Pack points into 16-byte records.

    Parameters
    ----------
    position : ndarray, dtype=float, shape=(n, 3), Å
    radius : ndarray, dtype=float, shape=(n,), Å
    parent : ndarray, dtype=int, shape=(n,), values 0..32767
    heir : ndarray, dtype=bool, shape=(n,)

    Returns
    -------
    ndarray, dtype=uint32 (little-endian), shape=(n, 4)
    """
    parent = np.asarray(parent)
    if len(parent) and (parent.min() < 0 or parent.max() > MAX_PARENT_ID):
        raise ValueError(f"parent ids must lie in 0..{MAX_PARENT_ID}")
    points = np.empty((len(parent), 4), POINT_DTYPE)
    points[:, :3] = np.ascontiguousarray(position, dtype="<f4").view(POINT_DTYPE)
    points[:, 3] = (
        encode_radius(radius)
        | (parent.astype(np.uint32) << 16)
        | (np.asarray(heir, dtype=np.uint32) << 31)
    )
    return points


def unpack_points(points):
    """
    Split packed points into their fields.

    Returns
    -------
    position : ndarray, dtype=float32, shape=(n, 3), Å
    radius : ndarray, dtype=float32, shape=(n,), Å
    parent : ndarray, dtype=uint32, shape=(n,)
    heir : ndarray, dtype=bool, shape=(n,)
    """
    points = np.asarray(points, dtype=POINT_DTYPE)
    bits = points[:, 3]
    position = np.ascontiguousarray(points[:, :3]).view("<f4")
    return position, decode_radius(bits & 0xFFFF), (bits >> 16) & MAX_PARENT_ID, (bits >> 31) == 1

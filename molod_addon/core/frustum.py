"""
View geometry of page boxes: frustum culling and how many pixels an ångström covers.

All functions take 4×4 matrices as numpy arrays (row-major, column vectors: ``clip = P @ V @
M @ p``) and work on all pages at once. No ``bpy``, no ``gpu``.
"""

import numpy as np

__all__ = ["frustum_planes", "boxes_visible", "box_corners", "box_view_depth", "pixels_per_unit"]


def frustum_planes(clip_matrix):
    """
    The six planes of the view frustum in the space `clip_matrix` maps from (Gribb & Hartmann:
    each plane is a sum or difference of rows of the matrix).

    Returns
    -------
    ndarray, dtype=float64, shape=(6, 4)
        ``(a, b, c, d)`` per plane; a point p is inside when ``a x + b y + c z + d >= 0`` for
        all six.
    """
    m = np.asarray(clip_matrix, dtype=np.float64)
    return np.array([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2],
                     m[3] - m[2]])


def boxes_visible(box_min, box_max, clip_matrix):
    """
    Whether each axis-aligned box is at least partly inside the frustum (conservative: a box
    near a frustum corner may be kept though it is outside).

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
        Boxes in the space `clip_matrix` maps from.

    Returns
    -------
    ndarray, dtype=bool, shape=(n,)
    """
    planes = frustum_planes(clip_matrix)
    normal, offset = planes[:, :3], planes[:, 3]
    # the corner of each box furthest along each plane's normal ("p-vertex")
    furthest = np.where(normal[None] >= 0, box_max[:, None, :], box_min[:, None, :])
    distance = np.einsum("npk,pk->np", furthest, normal) + offset
    return np.all(distance >= 0, axis=1)


def box_corners(box_min, box_max):
    """The eight corners of each box; shape (n, 8, 3)."""
    choose = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], bool)
    return np.where(choose[None], box_max[:, None, :], box_min[:, None, :])


def box_view_depth(box_min, box_max, model_view):
    """
    Nearest and furthest view depth (distance along the viewing direction, in view units) of
    each box; negative where a box reaches behind the camera.

    Returns
    -------
    near, far : ndarray, dtype=float64, shape=(n,)
    """
    corners = box_corners(np.asarray(box_min, np.float64), np.asarray(box_max, np.float64))
    mv = np.asarray(model_view, dtype=np.float64)
    depth = -(corners @ mv[2, :3] + mv[2, 3])
    return depth.min(axis=1), depth.max(axis=1)


def pixels_per_unit(projection, height, depth):
    """
    Screen pixels covered by one view-space unit at view depth `depth` (perspective) or
    anywhere (orthographic).

    Parameters
    ----------
    projection : ndarray, shape=(4, 4)
    height : int
        Viewport height in pixels.
    depth : ndarray
        View depths (positive in front of the camera).
    """
    p = np.asarray(projection, dtype=np.float64)
    scale = p[1, 1] * height / 2
    if p[3, 3] == 1.0:  # orthographic
        return np.full(np.shape(depth), scale)
    return scale / np.asarray(depth, dtype=np.float64)

"""
Framing data sets with a camera, and how far a view is from a data set.

:func:`frame_points` finds where a camera of a given direction and projection must stand (and,
orthographic, how large its frame must be) for points, such as the corners of data sets' boxes,
to fill its frame: the projected points touch two opposite edges of the frame and lie inside
the other two, centred between them. The projection carries the frame's shape (field of view,
sensor fit, render aspect, lens shift), as Blender's ``Object.calc_matrix_camera`` gives it.
:func:`view_distances` measures a view's distance to a data set as Distance mode does.

Pure numpy: no ``bpy``. Lengths are world units (Blender's) unless they are said to be Å.
"""

from dataclasses import dataclass

import numpy as np

from .frustum import box_corners, box_view_depth

__all__ = ["Framing", "frame_points", "box_points", "view_distances", "CLIP_MARGIN",
           "CLIP_RATIO"]

#: The clip end lies at ``far * (1 + CLIP_MARGIN)`` of the framed points' depths: room for
#: spheres of coarse levels, which reach past the atoms' box.
CLIP_MARGIN = 0.5
#: The clip start lies at ``clip end / CLIP_RATIO`` (Blender's default range, 0.1 to 1000 m,
#: has this ratio), not just before the nearest point: a camera animated from the framed
#: place into the data set keeps every point in its range (a tight start clipped them all).
CLIP_RATIO = 1e4


@dataclass(frozen=True)
class Framing:
    """
    Attributes
    ----------
    location : ndarray, dtype=float64, shape=(3,)
        Where the camera stands, world.
    scale : float
        Orthographic: the factor on the camera's frame size (``ortho_scale``); 1 for a
        perspective camera, whose frame is its field of view.
    clip_start, clip_end : float
        A clip range holding every point, world units from the camera along its direction,
        from here and from wherever the camera moves towards them (:data:`CLIP_RATIO`).
    near, far : float
        The points' nearest and furthest depth from the camera.
    """

    location: np.ndarray
    scale: float
    clip_start: float
    clip_end: float
    near: float
    far: float


def box_points(box_min, box_max, model_matrix):
    """
    The world corners of boxes.

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
        Boxes in object space (a data set's: Å).
    model_matrix : ndarray, shape=(4, 4)
        Object to world.

    Returns
    -------
    ndarray, dtype=float64, shape=(8 n, 3)
    """
    corners = box_corners(np.asarray(box_min, np.float64),
                          np.asarray(box_max, np.float64)).reshape(-1, 3)
    model = np.asarray(model_matrix, np.float64)
    return corners @ model[:3, :3].T + model[:3, 3]


def frame_points(points, rotation, projection):
    """
    Where a camera looking along `rotation` must stand for `points` to fill its frame.

    Parameters
    ----------
    points : ndarray, shape=(n, 3)
        World points, such as :func:`box_points`.
    rotation : ndarray, shape=(3, 3)
        Camera to world rotation: its columns are the camera's right, up and backward axes
        (the camera looks down its -z), orthonormal.
    projection : ndarray, shape=(4, 4)
        The camera's projection (view to clip, OpenGL conventions), perspective or
        orthographic. Perspective: only its frame's slopes count (not its clip planes).
        Orthographic: its frame at the current size, which :attr:`Framing.scale` multiplies.

    Returns
    -------
    Framing

    Raises
    ------
    ValueError
        No points, or a projection without a frame (a zero row).
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(points):
        raise ValueError("no points to frame")
    p = np.asarray(projection, np.float64)
    if p[0, 0] == 0 or p[1, 1] == 0:
        raise ValueError("the projection has no frame")
    local = points @ np.asarray(rotation, np.float64)  # camera axes, world origin
    extent = float(np.ptp(local, axis=0).max()) or 1.0
    if p[3, 3] != 0:  # orthographic: clip x = p00 x + p03 over the frame [-1, 1]
        lateral = np.empty(2)
        scale = 0.0
        for axis in (0, 1):
            low, high = (-1 - p[axis, 3]) / p[axis, axis], (1 - p[axis, 3]) / p[axis, axis]
            q = local[:, axis]
            scale = max(scale, (q.max() - q.min()) / (high - low))
        scale = scale or 1.0
        for axis in (0, 1):
            low, high = (-1 - p[axis, 3]) / p[axis, axis], (1 - p[axis, 3]) / p[axis, axis]
            q = local[:, axis]
            lateral[axis] = (q.max() + q.min()) / 2 - scale * (low + high) / 2
        # in front of the points by their depth (what an orthographic camera sees does not
        # depend on its distance)
        depth_range = float(np.ptp(local[:, 2]))
        back = local[:, 2].max() + max(depth_range, 0.1 * extent)
    else:  # perspective: clip x / w = p00 x / d - p02 at depth d, over [-1, 1]
        scale = 1.0
        backs, slopes = [], []
        for axis in (0, 1):
            low, high = (p[axis, 2] - 1) / p[axis, axis], (p[axis, 2] + 1) / p[axis, axis]
            q, z = local[:, axis], local[:, 2]
            # x - X <= high (Z - z) and x - X >= low (Z - z) for every point
            right = (q + high * z).max()  # X + high Z >= right
            left = (-q - low * z).max()   # -X - low Z >= left
            backs.append((right + left) / (high - low))
            slopes.append((low, high, right, left))
        back = max(backs)
        if back - local[:, 2].max() <= 1e-9 * extent:
            # the nearest point at the camera: a frame wider than the points seen from their
            # nearest corner, or points on a line along the view; step back
            back = local[:, 2].max() + extent
        lateral = np.empty(2)
        for axis, (low, high, right, left) in enumerate(slopes):
            # X within [right - high Z, -left - low Z] keeps every point in the frame (one
            # X where this axis binds); between, the one where the points come as near to
            # both edges
            lateral[axis] = _centred(local[:, axis], back - local[:, 2], low, high,
                                     right - high * back, -left - low * back)
    camera = np.array([lateral[0], lateral[1], back])
    depth = camera[2] - local[:, 2]
    near, far = float(depth.min()), float(depth.max())
    location = np.asarray(rotation, np.float64) @ camera
    clip_end = far * (1 + CLIP_MARGIN)
    return Framing(location=location, scale=float(scale),
                   clip_start=min(near / (1 + CLIP_MARGIN), clip_end / CLIP_RATIO),
                   clip_end=clip_end, near=near, far=far)


def _centred(q, depth, low, high, least, most):
    """The camera offset X in [least, most] at which the slopes (q - X) / depth of the
    points reach as far below `high` as above `low`: bisection of a decreasing function,
    non-negative at `least` and non-positive at `most`."""
    for _ in range(200):
        middle = (least + most) / 2
        slope = (q - middle) / depth
        if slope.max() - high > low - slope.min():
            least = middle
        else:
            most = middle
        if most - least <= 1e-12 * (abs(least) + abs(most) + 1):
            break
    return (least + most) / 2


def view_distances(box_min, box_max, model_view):
    """
    How far a view is from a data set, as Distance mode measures it: depths along the view
    direction, in Å of the data set.

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n_pages, 3)
        The data set's page boxes (of its atoms, level 0), Å.
    model_view : ndarray, shape=(4, 4)
        Data set (Å) to view.

    Returns
    -------
    centre : float
        Depth of the centre of the data set's box (negative behind the view).
    nearest : float
        Depth of the nearest point of the nearest page, at least 0 (0 when the view is
        within a page's depth): what Distance mode compares with its threshold.
    """
    model_view = np.asarray(model_view, np.float64)
    box_min, box_max = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    scale = abs(np.linalg.det(model_view[:3, :3])) ** (1 / 3)  # view units per Å
    centre = (box_min.min(axis=0) + box_max.max(axis=0)) / 2
    centre_depth = -(model_view[2, :3] @ centre + model_view[2, 3])
    near, _ = box_view_depth(box_min, box_max, model_view)
    return float(centre_depth / scale), float(max(near.min(), 0.0) / scale)

"""
View geometry of page boxes: frustum culling and how many pixels an ångström covers.

All functions take 4×4 matrices as numpy arrays (row-major, column vectors: ``clip = P @ V @
M @ p``) and work on all pages at once. No ``bpy``, no ``gpu``.
"""

import numpy as np

__all__ = ["frustum_planes", "boxes_visible", "BoxHierarchy", "box_corners", "box_view_depth",
           "pixels_per_unit", "with_near_plane", "FAN_OUT"]

#: Children per node of a :class:`BoxHierarchy`.
FAN_OUT = 64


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


class BoxHierarchy:
    """
    Boxes in a tree for frustum culling whose cost grows with what is visible rather than
    with the number of boxes: the boxes in Morton order of their centres, and over them
    levels of nodes, each the box around :data:`FAN_OUT` consecutive nodes (or boxes) of the
    level below, up to at most FAN_OUT nodes at the top. A view tests the top nodes, then the
    children of those it sees, down to the boxes.

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
        The boxes (a data set's pages, Å).

    Attributes
    ----------
    tested : int
        Boxes and nodes the last :meth:`visible` call tested.
    """

    def __init__(self, box_min, box_max):
        box_min = np.asarray(box_min, np.float64).reshape(-1, 3)
        box_max = np.asarray(box_max, np.float64).reshape(-1, 3)
        self.order = np.argsort(_morton_codes((box_min + box_max) / 2), kind="stable")
        # levels[0]: the boxes in order; levels[k]: nodes over FAN_OUT of levels[k - 1]
        self.levels = [(box_min[self.order], box_max[self.order])]
        while len(self.levels[-1][0]) > FAN_OUT:
            low, high = self.levels[-1]
            starts = np.arange(0, len(low), FAN_OUT)
            self.levels.append((np.minimum.reduceat(low, starts),
                                np.maximum.reduceat(high, starts)))
        self.tested = 0

    def visible(self, clip_matrix):
        """The indices of the boxes :func:`boxes_visible` keeps, ascending: int64, (k,)."""
        top = len(self.levels) - 1
        nodes = np.arange(len(self.levels[top][0]))
        self.tested = 0
        for depth in range(top, -1, -1):
            low, high = self.levels[depth]
            if depth < top:  # the children of the nodes seen at the level above
                nodes = (nodes[:, None] * FAN_OUT + np.arange(FAN_OUT)).ravel()
                nodes = nodes[nodes < len(low)]
            self.tested += len(nodes)
            nodes = nodes[boxes_visible(low[nodes], high[nodes], clip_matrix)]
        return np.sort(self.order[nodes])


def _morton_codes(points):
    """Morton (Z-order) codes of points (n, 3) on a 2^10 grid over their bounds: uint64, (n,)."""
    if not len(points):
        return np.zeros(0, np.uint64)
    low, high = points.min(axis=0), points.max(axis=0)
    cells = ((points - low) / np.maximum(high - low, 1e-30) * 1023).astype(np.uint64)
    code = np.zeros(len(points), np.uint64)
    one = np.uint64(1)
    for bit in range(10):
        for axis in range(3):
            code |= ((cells[:, axis] >> np.uint64(bit)) & one) << np.uint64(3 * bit + axis)
    return code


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


def with_near_plane(projection, near):
    """
    A perspective `projection` with its near plane moved out to `near`, its far plane and
    everything else kept, and how to turn window depths under it back into `projection`'s.

    A float32 window depth resolves view depth z to about 6·10⁻⁸ z² / n for a near plane at
    n: with Blender's clip start of 10 Å, nothing nearer than 6000 Å to another thing is told
    apart at 10⁶ Å, and atoms in front of one another show in the order they were drawn. The
    renderer draws with the near plane just before the nearest depth it draws (see
    :func:`~.frame.nearest_depth`), where the same 32 bits resolve about 6·10⁻⁸ z²/z_near.

    Parameters
    ----------
    projection : ndarray, shape=(4, 4)
        OpenGL view to clip (off-centre and infinitely far ones too).
    near : float
        View units; used only where it lies beyond the projection's own near plane and
        before its far plane.

    Returns
    -------
    moved : ndarray, dtype=float64, shape=(4, 4)
        `projection` itself where nothing moves (orthographic, or `near` not between the
        planes).
    depth_map : (float, float)
        (a, b) with window depth a·d + b under `projection` for window depth d under `moved`:
        view depth is 1 / (a linear function of window depth) under either.
    """
    p = np.asarray(projection, dtype=np.float64)
    if p[3, 3] != 0.0 or p[3, 2] != -1.0:
        return p, (1.0, 0.0)
    A, B = p[2, 2], p[2, 3]  # ndc z = -A + B / depth, depth = -z_view
    own_near = B / (A - 1)
    own_far = B / (A + 1) if A != -1.0 else np.inf
    if not (np.isfinite(near) and own_near < near < own_far):
        return p, (1.0, 0.0)
    moved = p.copy()
    if np.isfinite(own_far):
        moved[2, 2] = (own_far + near) / (near - own_far)
        moved[2, 3] = 2 * own_far * near / (near - own_far)
    else:
        moved[2, 2], moved[2, 3] = -1.0, -2 * near
    scale = B / moved[2, 3]
    return moved, (float(scale), float((scale * (moved[2, 2] - 1) - A + 1) / 2))

"""
View geometry of page boxes: frustum culling and how many pixels an ångström covers.

All functions take 4×4 matrices as numpy arrays (row-major, column vectors: ``clip = P @ V @
M @ p``) and work on all pages at once. No ``bpy``, no ``gpu``.
"""

import numpy as np

__all__ = ["frustum_planes", "boxes_visible", "box_in_frustums", "boxes_in_frustums",
           "BoxHierarchy", "box_corners",
           "box_view_depth", "pixels_per_unit", "with_near_plane", "inverse", "FAN_OUT"]

#: Children per node of a :class:`BoxHierarchy`.
FAN_OUT = 64


def frustum_planes(clip_matrix):
    """
    The six planes of the view frustum in the space `clip_matrix` maps from (Gribb & Hartmann:
    each plane is a sum or difference of rows of the matrix).

    Parameters
    ----------
    clip_matrix : ndarray, shape=(4, 4) or (m, 4, 4)

    Returns
    -------
    ndarray, dtype=float64, shape=(6, 4) or (m, 6, 4)
        ``(a, b, c, d)`` per plane; a point p is inside when ``a x + b y + c z + d >= 0`` for
        all six.
    """
    m = np.asarray(clip_matrix, dtype=np.float64)
    rows = [m[..., 3, :] + m[..., 0, :], m[..., 3, :] - m[..., 0, :],
            m[..., 3, :] + m[..., 1, :], m[..., 3, :] - m[..., 1, :],
            m[..., 3, :] + m[..., 2, :], m[..., 3, :] - m[..., 2, :]]
    return np.stack(rows, axis=-2)


def boxes_visible(box_min, box_max, clip_matrix):
    """
    Whether each axis-aligned box is at least partly inside the frustum (conservative: a box
    near a frustum corner may be kept though it is outside).

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
        Boxes in the space `clip_matrix` maps from.
    clip_matrix : ndarray, shape=(4, 4), or (n, 4, 4): each box's own

    Returns
    -------
    ndarray, dtype=bool, shape=(n,)
    """
    planes = frustum_planes(clip_matrix)
    low, high = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    normal, offset = planes[..., :3], planes[..., 3]
    # the distance of the corner furthest along each plane's normal (the "p-vertex"): the
    # centre's plus the half size projected on the normal's absolute value
    subscripts = "npk,nk->np" if planes.ndim == 3 else "pk,nk->np"
    distance = (np.einsum(subscripts, normal, (low + high) / 2)
                + np.einsum(subscripts, np.abs(normal), (high - low) / 2) + offset)
    return np.all(distance >= 0, axis=1)


def box_in_frustums(box_min, box_max, clip_matrices):
    """
    Where one axis-aligned box lies against the frusta of several clip matrices: the test of
    a copy's box before its pages (a box wholly inside holds only pages inside).

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(3,)
        The box, in the space each clip matrix maps from.
    clip_matrices : ndarray, shape=(m, 4, 4)

    Returns
    -------
    outside, inside : ndarray, dtype=bool, shape=(m,)
        Wholly outside one plane (:func:`boxes_visible` culls it), and wholly inside all six.
    """
    planes = frustum_planes(np.asarray(clip_matrices, np.float64).reshape(-1, 4, 4))
    low, high = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    centre = planes[..., :3] @ ((low + high) / 2) + planes[..., 3]
    reach = np.abs(planes[..., :3]) @ ((high - low) / 2)
    return np.any(centre + reach < 0, axis=1), np.all(centre - reach >= 0, axis=1)


def boxes_in_frustums(box_min, box_max, clip_matrices):
    """
    Where each of several boxes lies against the frusta of several clip matrices (the test
    of a copy's blocks of pages, :mod:`.blocks`).

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
    clip_matrices : ndarray, shape=(m, 4, 4)

    Returns
    -------
    outside, inside : ndarray, dtype=bool, shape=(m, n)
        As :func:`box_in_frustums`, for each box under each matrix.
    """
    planes = frustum_planes(np.asarray(clip_matrices, np.float64).reshape(-1, 4, 4))
    low, high = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    centre = planes[..., :3] @ ((low + high) / 2).T + planes[..., 3:]  # (m, 6, n)
    reach = np.abs(planes[..., :3]) @ ((high - low) / 2).T
    return np.any(centre + reach < 0, axis=1), np.all(centre - reach >= 0, axis=1)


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

    def visible_in(self, clip_matrices):
        """
        The boxes :func:`boxes_visible` keeps under each of several clip matrices at once
        (the copies of a data set that the frustum cuts), descending the tree for all of
        them together; a node wholly inside a frustum keeps its boxes without testing them.

        Parameters
        ----------
        clip_matrices : ndarray, shape=(m, 4, 4)

        Returns
        -------
        which, boxes : ndarray, dtype=int64, shape=(k,)
            The matrix and the box of each box kept, by matrix, boxes ascending.
        inside : ndarray, dtype=bool, shape=(k,)
            The box lies wholly inside its frustum.
        """
        planes = frustum_planes(np.asarray(clip_matrices, np.float64).reshape(-1, 4, 4))
        n_boxes, top = len(self.order), len(self.levels) - 1
        n_top = len(self.levels[top][0])
        which = np.repeat(np.arange(len(planes)), n_top)
        nodes = np.tile(np.arange(n_top), len(planes))
        kept = []  # (which, first box, end) of the runs of ordered boxes kept
        self.tested = 0
        for depth in range(top, -1, -1):
            low, high = self.levels[depth]
            if depth < top:  # the children of the nodes cut at the level above
                children = (nodes[:, None] * FAN_OUT + np.arange(FAN_OUT)).ravel()
                which = np.repeat(which, FAN_OUT)[children < len(low)]
                nodes = children[children < len(low)]
            self.tested += len(nodes)
            centre, reach = _plane_distances(planes, which, nodes, low, high)
            outside = np.any(centre + reach < 0, axis=1)
            inside = np.all(centre - reach >= 0, axis=1)
            span = FAN_OUT ** depth  # ordered boxes under one node of this depth
            whole = inside if depth else ~outside
            first = nodes[whole] * span
            kept.append((which[whole], first, np.minimum(first + span, n_boxes),
                         inside[whole]))
            which, nodes = which[~outside & ~inside], nodes[~outside & ~inside]
        which, first, end, inside = (np.concatenate(parts) for parts in zip(*kept))
        sizes = end - first
        ordered = np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        ordered += np.repeat(first, sizes)
        key = np.repeat(which, sizes) * n_boxes + self.order[ordered]
        order = np.argsort(key)
        key = key[order]
        return key // n_boxes, key % n_boxes, np.repeat(inside, sizes)[order]


def _plane_distances(planes, which, nodes, low, high):
    """The distance of the centre of box ``nodes[k]`` from each plane of frustum
    ``which[k]``, and its half size projected on each plane's normal's absolute value:
    (k, 6) each. Through one product of every box with every frustum's planes where that is
    cheaper than a product per pair (few frusta)."""
    planes = np.asarray(planes, np.float64)
    if len(planes) * len(low) <= 4 * len(nodes):  # dense: every box under every frustum
        normal = planes[:, :, :3].reshape(-1, 3).T  # (3, 6 m)
        centre = ((low + high) / 2) @ normal + planes[:, :, 3].ravel()
        reach = ((high - low) / 2) @ np.abs(normal)
        index = nodes * len(planes) + which  # the row of (box, frustum) in (n, m, 6)
        return (np.take(centre.reshape(-1, 6), index, axis=0),
                np.take(reach.reshape(-1, 6), index, axis=0))
    normal, offset = planes[which, :, :3], planes[which, :, 3]
    centre = np.einsum("kpj,kj->kp", normal, (low[nodes] + high[nodes]) / 2) + offset
    reach = np.einsum("kpj,kj->kp", np.abs(normal), (high[nodes] - low[nodes]) / 2)
    return centre, reach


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

    Parameters
    ----------
    box_min, box_max : ndarray, shape=(n, 3)
    model_view : ndarray, shape=(4, 4), or (m, 4, 4) for the depths of every box under each
        (shape (m, n): the copies of a data set's pages)

    Returns
    -------
    near, far : ndarray, dtype=float64, shape=(n,) or (m, n)
    """
    low, high = np.asarray(box_min, np.float64), np.asarray(box_max, np.float64)
    mv = np.asarray(model_view, dtype=np.float64)
    rows = mv.reshape(-1, 4, 4)[:, 2]  # the view depth is -(row . (p, 1))
    # a box's extreme corners along the row: its centre less and plus its half size
    # projected on the row's absolute value
    centre = -(((low + high) / 2) @ rows[:, :3].T + rows[:, 3])
    reach = ((high - low) / 2) @ np.abs(rows[:, :3]).T
    near, far = centre - reach, centre + reach
    return (near.T, far.T) if mv.ndim == 3 else (near[:, 0], far[:, 0])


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


def inverse(matrix):
    """
    The inverse of a 4×4 matrix (a projection, a view), by Gauss–Jordan elimination with
    partial pivoting in numpy's element-wise operations.

    Not ``np.linalg.inv`` on the frame's path: that goes through LAPACK, whose OpenBLAS
    worker threads wait for a core while a driver's threads draw (Mesa's llvmpipe
    rasterises on every core): a call took 0.6–1.4 ms of a frame's CPU time on a busy
    machine, 0.1 ms on a quiet one, and 9 µs in a loop (``docs/benchmarks.md``); this takes
    80 µs.

    Parameters
    ----------
    matrix : ndarray, shape=(4, 4)

    Returns
    -------
    ndarray, dtype=float64, shape=(4, 4)

    Raises
    ------
    ValueError
        Where `matrix` is singular.
    """
    work = np.hstack([np.asarray(matrix, np.float64), np.eye(4)])
    for column in range(4):
        pivot = column + int(np.abs(work[column:, column]).argmax())
        if work[pivot, column] == 0.0:
            raise ValueError("the matrix is singular")
        work[[column, pivot]] = work[[pivot, column]]
        work[column] /= work[column, column]
        factors = work[:, column].copy()
        factors[column] = 0.0
        work -= np.multiply.outer(factors, work[column])
    return work[:, 4:]

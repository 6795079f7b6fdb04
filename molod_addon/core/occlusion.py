"""
Occlusion culling of blocks of points, the second level of culling after the frustum test of
page boxes (a two-level scheme like that of Grottel et al. 2010, thesis chapter 2).

A block is a run of :data:`BLOCK_POINTS` consecutive points of one page at one level. Within
a page the atoms keep their chain order, so a block is a compact piece of chain. The renderer
draws a frame's blocks in depth bands, the front layer of every screen tile first; after each
band the GPU reduces the depth drawn so far to a coarse maximum-depth image, and a block of a
later band is skipped when the nearest point of its bounding box lies behind the farthest
depth drawn over its whole screen rectangle. Everything that decides is drawn
geometry of the same frame, so a skipped block would have failed the depth test in every
pixel it covers: the image does not change.

Pure numpy: no ``bpy``, no ``gpu``.
"""

import numpy as np

__all__ = ["BLOCK_POINTS", "DEPTH_TEXEL", "MAX_BANDS", "block_boxes", "box_windows",
           "outside_screen", "beyond_far_plane", "depth_layers", "DepthPyramid"]

# Chosen on 1M4X's full view at 1920x1080 (bench_render.py's camera), where they draw 29 % of
# the points at 0.38 of the unculled frame time on llvmpipe; blocks of 32 drew 37 %, 32-pixel
# tiles 31 %, 32 bands as many points at more time.

#: Points per block.
BLOCK_POINTS = 16
#: Pixels per side of the coarse depth image the GPU reduces each band's depth to.
DEPTH_TEXEL = 4
#: Most depth bands (and depth reductions) per data set and frame.
MAX_BANDS = 16
#: Pixels per side of the screen tiles whose front layer is drawn first.
TILE = 4
#: Texels per side of the pyramid region a block is tested against.
GATHER = 4
# a block counts as hidden only this far (in window depth) behind what is drawn, against
# float32 rounding of the depth written by the impostor shader
_DEPTH_MARGIN = 1e-6


def block_boxes(position, radius, parent_position, parent_radius):
    """
    Bounding boxes of the blocks of one page at one level.

    Parameters
    ----------
    position : ndarray, shape=(n, 3), Å
    radius : ndarray, shape=(n,), Å
        The points of the level.
    parent_position : ndarray, shape=(n, 3), Å
    parent_radius : ndarray, shape=(n,), Å
        Each point's parent in the next coarser level.

    Returns
    -------
    tight : ndarray, dtype=float32, shape=(k, 2, 3)
        Lowest and highest corner (Å) of each block's spheres, k = ceil(n / BLOCK_POINTS):
        what an unblended level draws.
    hull : ndarray, dtype=float32, shape=(k, 2, 3)
        The same around every blend of each point towards its parent (a blended sphere lies
        between the point's sphere and its parent's position, no larger than the larger of
        the two radii).
    """
    position = np.asarray(position, np.float32)
    radius = np.asarray(radius, np.float32)[:, None]
    parent_position = np.asarray(parent_position, np.float32)
    reach = np.maximum(radius, np.asarray(parent_radius, np.float32)[:, None])
    low, high = position - radius, position + radius
    starts = np.arange(0, len(position), BLOCK_POINTS)
    tight = np.stack([np.minimum.reduceat(low, starts), np.maximum.reduceat(high, starts)], 1)
    hull = np.stack([np.minimum.reduceat(np.minimum(low, parent_position - reach), starts),
                     np.maximum.reduceat(np.maximum(high, parent_position + reach), starts)], 1)
    return tight, hull


def box_windows(boxes, model_view, projection, width, height, which=None):
    """
    Screen rectangles and depths of boxes.

    Each box is first enclosed in a box aligned with the view, whose projection is bounded
    by its corners' (cheap, and a little larger than the box's own).

    Parameters
    ----------
    boxes : ndarray, shape=(k, 2, 3)
        Lowest and highest corners in object space.
    model_view, projection : ndarray, shape=(4, 4)
        Object to view (the camera looks down -z), view to clip (OpenGL conventions,
        perspective or orthographic). With `which`, `model_view` holds several, shape
        (m, 4, 4).
    width, height : int
        Pixels.
    which : ndarray, dtype=int, shape=(k,), optional
        The model-view of each box, an index into `model_view`.

    Returns
    -------
    rectangle : ndarray, dtype=float64, shape=(k, 4)
        x0, y0, x1, y1 in pixels (row 0 at the bottom) bounding the projected box.
    near_depth : ndarray, dtype=float64, shape=(k,)
        Window depth (0..1) of the box's nearest point.
    near_distance, far_distance : ndarray, shape=(k,)
        Distance of its nearest and farthest point from the camera plane, view units.
    testable : ndarray, dtype=bool, shape=(k,)
        False where the box reaches the near plane (or behind the camera): such a block is
        always drawn, and its rectangle and depth are 0.
    """
    boxes = np.asarray(boxes, np.float64)
    model_view = np.asarray(model_view, np.float64)
    if which is not None:  # each box's own
        model_view = model_view[np.asarray(which, np.int64)]
    rotation, translation = model_view[..., :3, :3], model_view[..., :3, 3]
    centre = np.einsum("...ij,...j->...i", rotation, (boxes[:, 0] + boxes[:, 1]) / 2)
    centre += translation
    half = np.einsum("...ij,...j->...i", np.abs(rotation), (boxes[:, 1] - boxes[:, 0]) / 2)
    low, high = centre - half, centre + half
    p = np.asarray(projection, np.float64)
    front = high[:, 2]  # the nearest view-space z
    clip_w = p[3, 2] * front + p[3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_z = (p[2, 2] * front + p[2, 3]) / clip_w
    testable = (clip_w > 0) & (ndc_z > -1)
    if p[3, 3] == 0:  # perspective: x / distance is extreme at the corners
        near = np.where(testable, -front, 1.0)
        far = np.where(testable, -low[:, 2], 1.0)
        ndc = []
        for axis in (0, 1):
            ratios = np.stack([low[:, axis] / near, low[:, axis] / far,
                               high[:, axis] / near, high[:, axis] / far])
            ndc += [ratios.min(0) * p[axis, axis] - p[axis, 2],
                    ratios.max(0) * p[axis, axis] - p[axis, 2]]
    else:
        ndc = [p[0, 0] * low[:, 0] + p[0, 3], p[0, 0] * high[:, 0] + p[0, 3],
               p[1, 1] * low[:, 1] + p[1, 3], p[1, 1] * high[:, 1] + p[1, 3]]
    x0, x1, y0, y1 = ndc
    rectangle = np.stack([(x0 + 1) / 2 * width, (y0 + 1) / 2 * height,
                          (x1 + 1) / 2 * width, (y1 + 1) / 2 * height], axis=1)
    rectangle[~testable] = 0.0
    near_depth = np.where(testable, ndc_z * 0.5 + 0.5, 0.0)
    return rectangle, near_depth, -high[:, 2], -low[:, 2], testable


def outside_screen(rectangle, testable, width, height):
    """Boxes whose rectangles lie wholly off the screen; shape (k,), bool."""
    return testable & ((rectangle[:, 2] < 0) | (rectangle[:, 3] < 0)
                       | (rectangle[:, 0] >= width) | (rectangle[:, 1] >= height))


def beyond_far_plane(near_distance, testable, projection):
    """
    Boxes whose nearest point lies beyond the far clipping plane, so that the GPU would
    clip everything they hold; shape (k,), bool.

    Parameters
    ----------
    near_distance : ndarray, shape=(k,)
        Distance of each box's nearest point from the camera plane (:func:`box_windows`),
        view units.
    testable : ndarray, dtype=bool, shape=(k,)
    projection : ndarray, shape=(4, 4)
        View to clip (OpenGL conventions; an infinitely far plane clips nothing).
    """
    p = np.asarray(projection, np.float64)
    # where clip z reaches clip w: perspective -z = P23 / (P22 + 1), orthographic
    # -z = (P23 - 1) / P22
    if p[3, 3] != 0:
        far = (p[2, 3] - 1) / p[2, 2]
    elif p[2, 2] + 1 == 0:  # an infinitely far plane
        return np.zeros(np.shape(near_distance), bool)
    else:
        far = p[2, 3] / (p[2, 2] + 1)
    return testable & (np.asarray(near_distance) > far)


def depth_layers(near_distance, rectangle, band_width, width, height, tile=TILE):
    """
    The order in which blocks are drawn: the depth band of each block measured from the
    nearest block centred in the same screen tile, so that the first band is the front layer
    all over the screen and a later one lies behind it.

    Parameters
    ----------
    near_distance : ndarray, shape=(k,)
        Distance of each block's nearest point from the camera plane.
    rectangle : ndarray, shape=(k, 4)
        Screen rectangles in pixels; a block belongs to the tile of its centre.
    band_width : float
        Depth of a band, in the units of `near_distance`.
    width, height : int
        Pixels of the screen.
    tile : int
        Pixels per tile side.

    Returns
    -------
    ndarray, dtype=int64, shape=(k,)
        0 for the nearest band, at most ``MAX_BANDS - 1``.
    """
    near_distance = np.asarray(near_distance, np.float64)
    if len(near_distance) == 0:
        return np.zeros(0, np.int64)
    columns, rows = -(-width // tile), -(-height // tile)
    centre = (rectangle[:, :2] + rectangle[:, 2:]) / 2
    x = np.clip(centre[:, 0] // tile, 0, columns - 1).astype(np.int64)
    y = np.clip(centre[:, 1] // tile, 0, rows - 1).astype(np.int64)
    cell = y * columns + x
    front = np.full(rows * columns, np.inf)
    np.minimum.at(front, cell, near_distance)
    behind = near_distance - front[cell]
    return np.minimum(behind // max(float(band_width), 1e-12), MAX_BANDS - 1).astype(np.int64)


def _cells(rectangle, size, columns, rows):
    """Cells (x0, y0, x1, y1; int64, shape (4, k)) of `size` pixels under each rectangle,
    clamped to the grid."""
    cells = np.floor(np.asarray(rectangle, np.float64).T / size)
    limits = np.array([columns, rows, columns, rows])[:, None] - 1
    return np.clip(cells, 0, limits).astype(np.int64)


def _corner_cells(cells, n_levels, gather):
    """For each pyramid level: the rectangles whose cells span at most `gather` cells each way
    there (and not at a finer level), and the (row, column) index arrays covering them."""
    x0, y0, x1, y1 = cells
    span = np.maximum(x1 - x0, y1 - y0)
    level = np.ceil(np.log2(np.maximum(span / (gather - 1), 1))).astype(np.int64)
    level = np.minimum(level, n_levels - 1)
    for number in np.unique(level):
        chosen = np.flatnonzero(level == number)
        ax, bx = x0[chosen] >> number, x1[chosen] >> number
        ay, by = y0[chosen] >> number, y1[chosen] >> number
        corners = [(np.minimum(ay + i, by), np.minimum(ax + j, bx))
                   for i in range(gather) for j in range(gather)]
        yield number, chosen, corners


def _max_2x2(depth):
    """The farthest depth of each 2 x 2 texels; an odd edge counts as empty (1)."""
    h, w = depth.shape
    padded = np.ones((h + h % 2, w + w % 2), depth.dtype)
    padded[:h, :w] = depth
    return padded.reshape(padded.shape[0] // 2, 2, padded.shape[1] // 2, 2).max(axis=(1, 3))


class DepthPyramid:
    """
    Maximum-depth pyramid of a coarse depth image.

    Parameters
    ----------
    depth : ndarray, shape=(h, w)
        Window depth (1 where nothing is drawn), each texel the farthest depth of the
        :data:`DEPTH_TEXEL` × :data:`DEPTH_TEXEL` pixels it covers; row 0 at the bottom.
    texel : int
        Pixels per texel side.
    """

    def __init__(self, depth, texel=DEPTH_TEXEL):
        self.texel = texel
        self.levels = [np.asarray(depth, np.float32)]
        while max(self.levels[-1].shape) > 1:
            self.levels.append(_max_2x2(self.levels[-1]))

    def hidden(self, rectangle, near_depth, testable):
        """
        Which boxes lie behind everything drawn over their screen rectangles.

        Parameters
        ----------
        rectangle, near_depth, testable
            As returned by :func:`box_windows`.

        Returns
        -------
        ndarray, dtype=bool, shape=(k,)
        """
        height, width = self.levels[0].shape
        cells = _cells(rectangle, self.texel, width, height)
        farthest = np.ones(len(near_depth), np.float32)
        for level, chosen, corners in _corner_cells(cells, len(self.levels), GATHER):
            grid = self.levels[level]
            farthest[chosen] = np.max([grid[y, x] for y, x in corners], axis=0)
        return testable & (near_depth > farthest.astype(np.float64) + _DEPTH_MARGIN)

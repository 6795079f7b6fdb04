"""
Occlusion culling, decided on the GPU against the depth drawn earlier in the same frame: the
order of the frame's pages (depth bands), and the test the shaders run, modelled here.

A frame draws the visible pages of every copy of every data set in one sequence of depth
bands, nearest first (:func:`depth_layers`): the front layer of every screen tile, then what
lies a page deeper, and so on. After each band the GPU reduces the depth drawn so far to a
maximum-depth pyramid (:class:`DepthPyramid`), and the next band is tested against
it without reading anything back: first each page's box (in a small pass that writes a flag
per page, ``shaders/page_test.*.glsl``), then, in the impostor vertex stage, each point's own
sphere (``shaders/lib/occlusion.glsl``). A page or point whose nearest depth lies behind the
farthest depth drawn over its whole screen rectangle would fail the depth test in every pixel
it covers, so it is skipped: the image does not change. A point whose rectangle lies wholly
off the screen, or whose nearest depth lies beyond the far plane, is skipped too.

Within a band, each page is drawn in :data:`SLICES` slices, front to back, with the pyramid
reduced again between them, so that the front of a page hides its own back: each page's
points are held sorted along each axis (:func:`axis_orders`), and the vertex stage takes the
order along the axis nearest its copy's viewing direction, front part first.

The hierarchy of culling is then: copies against the frustum (on the CPU, each copy's box
before its pages), pages against the frustum (CPU), pages against the pyramid (GPU), points
against the pyramid (GPU). Nothing depends on an earlier frame.

Pure numpy: no ``bpy``, no ``gpu``.
"""

import numpy as np

__all__ = ["DEPTH_TEXEL", "PYRAMID_FACTOR", "PYRAMID_LEVELS", "MAX_BANDS", "SLICES", "TILE",
           "POINT_SPAN", "PAGE_SPAN", "DEPTH_MARGIN", "depth_layers", "tile_size",
           "axis_orders", "box_windows", "DepthPyramid"]

#: Pixels per side of the finest level of the pyramid: each texel the farthest depth of
#: DEPTH_TEXEL × DEPTH_TEXEL pixels (1: the depth itself, so that a point of a pixel or two
#: is tested against the pixels it covers).
DEPTH_TEXEL = 1
#: Texels of a level per side of one texel of the next coarser.
PYRAMID_FACTOR = 8
#: Levels of the pyramid (1, 8 and 64 pixels a texel).
PYRAMID_LEVELS = 3
#: Most depth bands per frame.
MAX_BANDS = 8
#: Slices of each page within its band, drawn front to back (a pyramid reduction each).
SLICES = 2
#: Pixels per side of the screen tiles whose front layer is drawn first, at least.
TILE = 4
#: Most texels per side a point's rectangle is tested over, at the finest level where it
#: covers no more.
POINT_SPAN = 2
#: The same for a page's rectangle (larger: drawn untested).
PAGE_SPAN = 8
#: A box counts as hidden only this far (in window depth) behind what is drawn, against the
#: float32 rounding of the depth the impostor shader writes.
DEPTH_MARGIN = 1e-6


def depth_layers(near_distance, centre_px, width, height, tile=TILE):
    """
    The order in which pages are drawn: the depth band of each page, the depths of the pages
    centred in the same screen tile divided into :data:`MAX_BANDS` bands from the nearest to
    the farthest, so that the first band is the front layer all over the screen and a later
    one lies behind it.

    Parameters
    ----------
    near_distance : ndarray, shape=(k,)
        Distance of each page's nearest point from the camera plane, view units.
    centre_px : ndarray, shape=(k, 2)
        Where each page's centre lies on the screen, pixels (row 0 at the bottom); a page
        belongs to the tile of its centre (clamped to the screen).
    width, height : int
        Pixels of the screen.
    tile : int
        Pixels per tile side (:func:`tile_size`).

    Returns
    -------
    ndarray, dtype=uint8, shape=(k,)
        0 for the nearest band, at most ``MAX_BANDS - 1``.
    """
    near_distance = np.asarray(near_distance, np.float64)
    if len(near_distance) == 0:
        return np.zeros(0, np.uint8)
    columns, rows = -(-width // tile), -(-height // tile)
    centre_px = np.asarray(centre_px, np.float64)
    x = np.clip(centre_px[:, 0] * (1 / tile), 0, columns - 1).astype(np.int64)
    y = np.clip(centre_px[:, 1] * (1 / tile), 0, rows - 1).astype(np.int64)
    cell = y * columns + x
    front = np.full(rows * columns, np.inf)
    np.minimum.at(front, cell, near_distance)
    back = np.full(rows * columns, -np.inf)
    np.maximum.at(back, cell, near_distance)
    # MAX_BANDS bands of each tile's depths (one band where they are all the same)
    inverse = MAX_BANDS / np.maximum(back - front, 1e-300)
    behind = (near_distance - front.take(cell)) * inverse.take(cell)
    return np.minimum(behind, MAX_BANDS - 1).astype(np.uint8)


def tile_size(depth_extent, near_distance, projection, height, samples=4096):
    """
    Pixels per side of the tiles of :func:`depth_layers`: about two pages across on the
    screen (the median page, its depth extent taken for its size), so that a page and the
    pages behind it that it may hide share a tile; at least :data:`TILE`.

    Parameters
    ----------
    depth_extent, near_distance : ndarray, shape=(k,)
        Depth extent and nearest depth of each page, view units.
    projection : ndarray, shape=(4, 4)
    height : int
        Pixels of the screen.
    """
    depth_extent = np.asarray(depth_extent, np.float64)
    if len(depth_extent) == 0:
        return TILE
    step = max(1, len(depth_extent) // samples)
    size = depth_extent[::step] * projection[1, 1] * height / 2
    if projection[3, 3] == 0:  # perspective: smaller with the distance
        size = size / np.maximum(np.asarray(near_distance, np.float64)[::step],
                                 1e-6 * depth_extent[::step] + 1e-30)
    return max(TILE, int(2 * np.median(size)))


def axis_orders(position):
    """
    The points of a page sorted along each axis: what the vertex stage slices a page by,
    front part first (``shaders/impostor.vert.glsl``).

    Parameters
    ----------
    position : ndarray, shape=(k, 3)
        Å, the page's prototype coordinates.

    Returns
    -------
    ndarray, dtype=uint32, shape=(ceil(3 k / 2),)
        The indices of the points in ascending x, then in ascending y, then in ascending z,
        two to a word (16 bits each, the first in the low half: a page holds at most 32768
        points).
    """
    position = np.asarray(position, np.float32).reshape(-1, 3)
    order = np.concatenate([np.argsort(position[:, axis], kind="stable")
                            for axis in range(3)]).astype(np.uint32)
    if len(order) % 2:
        order = np.append(order, np.uint32(0))
    return order[0::2] | (order[1::2] << np.uint32(16))


def box_windows(boxes, model_view, projection, width, height, which=None):
    """
    Screen rectangles and depths of boxes: what the page test of ``shaders/page_test``
    computes for each page's box (the reference of the tests).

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
        False where the box reaches the near plane (or behind the camera): such a box is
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


def _max_blocks(depth, factor):
    """The farthest depth of each `factor` × `factor` texels (an edge block takes what it
    covers)."""
    h, w = depth.shape
    rows, columns = -(-h // factor), -(-w // factor)
    padded = np.zeros((rows * factor, columns * factor), depth.dtype)
    padded[:h, :w] = depth
    return padded.reshape(rows, factor, columns, factor).max(axis=(1, 3))


class DepthPyramid:
    """
    The maximum-depth pyramid the GPU builds after each band (``shaders/depth_reduce``), and
    the test it runs against it (``shaders/lib/occlusion.glsl``), in numpy: the model the
    shaders follow and the tests check.

    Parameters
    ----------
    depth : ndarray, shape=(height, width)
        Window depth of the pixels drawn so far (1 where nothing is), row 0 at the bottom.

    Attributes
    ----------
    levels : list of ndarray
        :data:`PYRAMID_LEVELS` levels, finest first: each texel of the first the farthest
        depth of DEPTH_TEXEL² pixels, of the next the farthest of PYRAMID_FACTOR² texels of
        the one before.
    """

    def __init__(self, depth):
        self.levels = [_max_blocks(np.asarray(depth, np.float32), DEPTH_TEXEL)]
        while len(self.levels) < PYRAMID_LEVELS:
            self.levels.append(_max_blocks(self.levels[-1], PYRAMID_FACTOR))

    def hidden(self, rectangle, near_depth, testable, span=PAGE_SPAN):
        """
        Which rectangles lie behind everything drawn over them.

        A rectangle is tested over the finest level where it covers fewer than `span`
        texels each way; one larger than that at the coarsest level is never hidden.

        Parameters
        ----------
        rectangle : ndarray, shape=(k, 4)
            x0, y0, x1, y1 in pixels.
        near_depth : ndarray, shape=(k,)
            Window depth of the nearest point of what each rectangle holds.
        testable : ndarray, dtype=bool, shape=(k,)
        span : int
            :data:`PAGE_SPAN` for a page, :data:`POINT_SPAN` for a point.

        Returns
        -------
        ndarray, dtype=bool, shape=(k,)
        """
        rectangle = np.asarray(rectangle, np.float64).reshape(-1, 4)
        finest = self.levels[0]
        cells = np.floor(rectangle / DEPTH_TEXEL).astype(np.int64)
        cells[:, 0::2] = np.clip(cells[:, 0::2], 0, finest.shape[1] - 1)
        cells[:, 1::2] = np.clip(cells[:, 1::2], 0, finest.shape[0] - 1)
        farthest = np.ones(len(rectangle), np.float32)
        for k, box in enumerate(cells):
            for level in self.levels:
                x0, y0, x1, y1 = box
                if max(x1 - x0, y1 - y0) < span:
                    farthest[k] = level[y0:y1 + 1, x0:x1 + 1].max()
                    break
                box = box // PYRAMID_FACTOR
        return (np.asarray(testable, bool)
                & (np.asarray(near_depth, np.float64) > farthest.astype(np.float64)
                   + DEPTH_MARGIN))

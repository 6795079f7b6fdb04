"""
Which pages of a data set a view needs, and at which level: frustum culling of page boxes
followed by the LOD choice of :mod:`.lod`. The renderer draws this selection; "Realize"
turns the same selection into Blender geometry. No ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass

import numpy as np

from .frustum import boxes_visible, box_view_depth, pixels_per_unit
from .lod import page_levels

__all__ = ["PageSelection", "select_pages"]


@dataclass(frozen=True)
class PageSelection:
    """
    Attributes
    ----------
    pages : ndarray, dtype=int64, shape=(n,)
        Visible pages, nearest first.
    fine : ndarray, dtype=int64, shape=(n,)
        The finer of the two levels each page is drawn with.
    blend : ndarray, dtype=float64, shape=(n,)
        How far each page has blended from `fine` towards ``fine + 1`` (0 at the last level).
    scale : float
        View units per Å of the model-view matrix.
    """

    pages: np.ndarray
    fine: np.ndarray
    blend: np.ndarray
    scale: float


def select_pages(dataset, lod, model_view, projection, output_height, cull=True,
                 framerate_level=0, error_scale=1.0):
    """
    Parameters
    ----------
    dataset : Dataset
        Anything with the page boxes (and their hierarchy), level boxes, errors and level
        count of a :class:`~.dataset.Dataset`.
    lod : LodSettings
    model_view, projection : ndarray, shape=(4, 4)
        Object (Å) to view, view to clip.
    output_height : int
        Height in pixels of the image the LOD is chosen for.
    cull : bool
        Skip pages whose boxes lie outside the view frustum.
    framerate_level : int
        FRAMERATE mode: the level of :class:`~.lod.FrameRateLevel`.
    error_scale : float
        AUTO counts each level's recorded error this many times.

    Returns
    -------
    PageSelection
    """
    model_view = np.asarray(model_view, dtype=np.float64)
    projection = np.asarray(projection, dtype=np.float64)
    clip = projection @ model_view
    scale = abs(np.linalg.det(model_view[:3, :3])) ** (1 / 3)

    # first the box of every level (cheap and conservative), through the boxes' hierarchy,
    # then that of the levels drawn
    if cull:
        pages = dataset.hierarchy.visible(clip)
    else:
        pages = np.arange(dataset.n_pages)
    near, _ = box_view_depth(dataset.level_box_min[pages, 0],
                             dataset.level_box_max[pages, 0], model_view)
    near = np.maximum(near, 0.0)
    order = np.argsort(near, kind="stable")
    pages, near = pages[order], near[order]
    pixels = pixels_per_unit(projection, output_height, np.maximum(near, 1e-6)) * scale
    level = page_levels(lod, dataset.n_levels, near / scale, pixels,
                        dataset.error[pages] * error_scale, framerate_level)
    top = dataset.n_levels - 1
    fine = np.minimum(np.floor(level).astype(np.int64), top)
    blend = np.where(fine < top, level - fine, 0.0)
    if cull:
        coarse = np.minimum(fine + 1, top)
        low = np.minimum(dataset.level_box_min[pages, fine],
                         dataset.level_box_min[pages, coarse])
        high = np.maximum(dataset.level_box_max[pages, fine],
                          dataset.level_box_max[pages, coarse])
        keep = boxes_visible(low, high, clip)
        pages, fine, blend = pages[keep], fine[keep], blend[keep]
    return PageSelection(pages=pages.astype(np.int64), fine=fine, blend=blend, scale=scale)

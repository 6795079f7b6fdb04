"""
The debug overlay: each visible page's box as lines, coloured by how long ago its slot was
last drawn (AGE: green now, red a minute of frames ago) or by the level it is drawn at
(LEVEL: blue finest, red coarsest). Drawn into the frame's targets with depth, so the boxes
hide behind nearer spheres.
"""

import numpy as np

from ...core.frustum import box_corners
from .. import shaders
from ..gpu_clock import CLOCK

__all__ = ["OverlayPass"]

# the 12 edges of a box, as pairs of corners of frustum.box_corners
_EDGES = np.array([(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
                   (0, 4), (1, 5), (2, 6), (3, 7)])


class OverlayPass:
    reads = ("depth",)
    writes = ("colour", "normal", "depth")

    def run(self, frame):
        import gpu

        shown = [drawn for drawn in frame.groups if drawn.plan.item.overlay != "NONE"]
        if not shown:
            return
        with frame.targets.gbuffer.bind():
            gpu.state.viewport_set(0, 0, frame.width, frame.height)
            gpu.state.depth_test_set("LESS")
            gpu.state.depth_mask_set(True)
            for drawn in shown:
                _draw_boxes(drawn, frame.projection)
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)


def _draw_boxes(drawn, projection):
    import mathutils
    from gpu_extras.batch import batch_for_shader

    plan = drawn.plan
    dataset, cache = plan.item.dataset, plan.residency.cache
    pages = plan.selection.pages
    if not len(pages):  # every copy drawn whole (or none seen): no page boxes to draw
        return
    if plan.item.overlay == "AGE":
        age = cache.age()[plan.keys].astype(np.float64)
        t = np.clip(np.where(age < 0, 1.0, age / 60.0), 0.0, 1.0)  # 0 = just drawn
        colour = np.stack([t, 1 - t, np.zeros_like(t), np.ones_like(t)], 1)
    else:
        drawn_level = plan.drawn_levels().astype(np.float64)
        colour = _level_colours(drawn_level / max(dataset.n_levels - 1, 1))
    corners = box_corners(dataset.box_min[pages].astype(np.float64),
                          dataset.box_max[pages].astype(np.float64))
    # in view space, each by its copy's model-view (in float64: the lines are 1 px wide)
    model_view = plan.model_views[plan.selection.copy]
    corners = np.einsum("nij,nkj->nki", model_view[:, :3, :3], corners)
    corners += model_view[:, None, :3, 3]
    position = corners[:, _EDGES.ravel()].reshape(-1, 3).astype(np.float32)
    colours = np.repeat(colour, len(_EDGES) * 2, axis=0).astype(np.float32)
    program = shaders.program(shaders.BOX)
    with CLOCK.call():  # (the vertices' upload)
        batch = batch_for_shader(program, "LINES", {"aPosition": position, "aColor": colours})
    program.bind()
    program.uniform_float("uModelViewProjection", mathutils.Matrix(projection.tolist()))
    with CLOCK.call():
        batch.draw(program)


def _level_colours(t):
    """Blue (level 0) to red (coarsest), RGBA, shape (n, 4)."""
    return np.stack([t, 0.3 * np.ones_like(t), 1 - t, np.ones_like(t)], 1)

"""
What a render pass gets: the frame's items (their plans, resident pages and statistics), the
view, the targets, and the GPU objects every frame reuses.
"""

from dataclasses import dataclass

import numpy as np

from .gpu_clock import CLOCK

__all__ = ["DrawnItem", "FrameContext", "FrameResources"]


@dataclass
class DrawnItem:
    """
    Attributes
    ----------
    plan : ItemPlan
    pages : ResidentPages
    stats : FrameStats
        The item's own; passes add what they draw.
    """

    plan: object
    pages: object
    stats: object


@dataclass
class FrameContext:
    """
    Attributes
    ----------
    items : list of DrawnItem
    projection : ndarray, shape=(4, 4)
        View to clip, as the frame's depth target holds it: the caller's, its near plane
        moved out to just before the nearest depth drawn (:func:`~..core.frustum.with_near_plane`).
    width, height : int
        Size of the targets in pixels (the output size times the supersampling).
    targets : TargetSet
    resources : FrameResources
    stats : FrameStats
        The frame's own statistics (those of no single item, such as the surface's lists);
        the renderer adds the items' to them after the passes.
    output : GPUFrameBuffer or None
        The caller's frame buffer, where the frame is composited (None: it is read back).
    output_is_overlay, output_has_depth : bool
        See :meth:`~.renderer.Renderer.draw`.
    supersampling : int
        Target pixels per output pixel along each axis.
    depth_of_field : DepthOfField or None
        The thin lens the frame is seen through (:mod:`..core.dof`); None: a pinhole.
    ambient_occlusion : AmbientOcclusion or None
    edges : Edges or None
        The screen-space shading of :mod:`..core.effects`; None: none.
    depth_map : (float, float)
        (a, b): window depth a·d + b under the caller's projection for window depth d of
        the depth target.
    """

    items: list
    projection: np.ndarray
    width: int
    height: int
    targets: object
    resources: object
    stats: object
    output: object = None
    output_is_overlay: bool = False
    output_has_depth: bool = True
    supersampling: int = 1
    depth_of_field: object = None
    ambient_occlusion: object = None
    edges: object = None
    depth_map: tuple = (1.0, 0.0)


class FrameResources:
    """GPU objects made once and reused by every frame: the corner quad of instanced
    impostors, the full-screen triangle of screen passes, and uniform buffers by name."""

    def __init__(self):
        self._quad = None
        self._triangle = None
        self._uniform_buffers = {}

    @property
    def corner_quad(self):
        if self._quad is None:
            self._quad = _vertex_batch("TRI_STRIP", "aCorner",
                                       [(-1, -1), (1, -1), (-1, 1), (1, 1)])
        return self._quad

    @property
    def fullscreen_triangle(self):
        if self._triangle is None:
            self._triangle = _vertex_batch("TRIS", "aPosition", [(-1, -1), (3, -1), (-1, 3)])
        return self._triangle

    def uniform_buffer(self, name, data):
        """Uniform buffer `name` holding `data` (float32): made once, refilled after."""
        import gpu

        with CLOCK.call():  # an upload
            if name not in self._uniform_buffers:
                self._uniform_buffers[name] = gpu.types.GPUUniformBuf(data)
            else:
                self._uniform_buffers[name].update(data)
        return self._uniform_buffers[name]


def _vertex_batch(kind, attribute, positions):
    """A batch of 2D float vertices in one attribute, for programs that compute the rest."""
    import gpu

    fmt = gpu.types.GPUVertFormat()
    fmt.attr_add(id=attribute, comp_type="F32", len=2, fetch_mode="FLOAT")
    vbo = gpu.types.GPUVertBuf(fmt, len(positions))
    vbo.attr_fill(attribute, positions)
    return gpu.types.GPUBatch(type=kind, buf=vbo)

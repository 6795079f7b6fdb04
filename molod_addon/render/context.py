"""
What a render pass gets: the frame's groups of copies (their plans, resident pages and
statistics), the frame's draws of points and their tables on the GPU, the view, the targets,
and the GPU objects every frame reuses.
"""

from dataclasses import dataclass, field

import numpy as np

from .gpu_clock import CLOCK

__all__ = ["DrawnGroup", "FrameContext", "FrameResources", "SPRITE_BATCH"]

#: Most points of the batch point sprites are drawn from (8 bytes each): a draw of more is
#: split.
SPRITE_BATCH = 1 << 22


@dataclass
class DrawnGroup:
    """
    A group of copies drawn (:func:`~..core.frame.copy_groups`).

    Attributes
    ----------
    plan : CopiesPlan
    pages : ResidentPages
    stats : list of FrameStats
        Each copy's own.
    """

    plan: object
    pages: object
    stats: list


@dataclass
class FrameContext:
    """
    Attributes
    ----------
    groups : list of DrawnGroup
        In the order of :attr:`draws`' plans.
    draws : FrameDraws
        Every draw of points of the frame, in order (:func:`~..core.frame.frame_draws`).
    tables : FrameTables
        Its records, copies and counters on the GPU (:mod:`.tables`).
    projection : ndarray, shape=(4, 4)
        View to clip, as the frame's depth target holds it: the caller's, its near plane
        moved out to just before the nearest depth drawn (:func:`~..core.frustum.with_near_plane`).
    inverse_projection : ndarray, shape=(4, 4)
        Clip to view, of :attr:`projection` (:func:`~..core.frustum.inverse`).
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
    frame_data : ndarray, dtype=float32
        The ``FrameData`` uniform block of the frame (:data:`.uniforms.FRAME_DATA`: its
        projection, the inverse and the viewport), packed once.
    frame_buffers : dict
        Frame buffers made this frame, by the id of the texture they draw into (a frame
        buffer is made anew each frame: one kept from an earlier render drew nothing in the
        bpy 5.0 wheel, whose render engine draws each render in a new GPU context).
    pyramid : tuple or None
        The occlusion pyramid's levels, finest first, each (target, frame buffer, (width,
        height)): made by the frame's first depth reduction (:mod:`.passes.points`).
    """

    groups: list
    draws: object
    tables: object
    projection: np.ndarray
    inverse_projection: np.ndarray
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
    frame_data: np.ndarray = None
    frame_buffers: dict = field(default_factory=dict)
    pyramid: tuple = None


class FrameResources:
    """GPU objects made once and reused by every frame: the corner quad of instanced
    impostors, the points of impostors drawn as sprites, the full-screen triangle of screen
    passes, the point of instanced points (the page test's), and uniform buffers by name."""

    def __init__(self):
        self._quad = None
        self._triangle = None
        self._point = None
        self._sprites = None  # (points, batch)
        self._uniform_buffers = {}

    @property
    def corner_quad(self):
        if self._quad is None:
            self._quad = _vertex_batch("TRI_STRIP", "aCorner",
                                       [(-1, -1), (1, -1), (-1, 1), (1, 1)])
        return self._quad

    def sprite_points(self, count):
        """A batch of at least `count` points (at most :data:`SPRITE_BATCH`; made larger as
        asked) that the vertex stage places itself: what point sprites are drawn from, one
        vertex a point."""
        if self._sprites is None or self._sprites[0] < count:
            size = min(max(1 << 16, 1 << (int(count) - 1).bit_length()), SPRITE_BATCH)
            self._sprites = (size, _vertex_batch("POINTS", "aCorner",
                                                 np.zeros((size, 2), np.float32)))
        return self._sprites[1]

    @property
    def fullscreen_triangle(self):
        if self._triangle is None:
            self._triangle = _vertex_batch("TRIS", "aPosition", [(-1, -1), (3, -1), (-1, 3)])
        return self._triangle

    @property
    def single_point(self):
        if self._point is None:
            self._point = _vertex_batch("POINTS", "aPosition", [(0, 0)])
        return self._point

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

"""
The impostor pass: every item's points as ray-traced spheres into colour, normal and depth.

Pages without a slot are drawn from the overview (one sphere each). With occlusion culling
the blocks of the resident pages are drawn front to back in depth bands: after each band the
depth drawn so far is reduced on the GPU to a coarse maximum-depth image, and blocks of later
bands hidden behind it are skipped (:mod:`...core.occlusion`; the image does not change).
"""

import numpy as np

from ...core.frame import origin_in_view
from ...core.occlusion import (BLOCK_POINTS, DEPTH_TEXEL, MAX_BANDS, DepthPyramid,
                               beyond_far_plane, box_windows, depth_layers, outside_screen)
from .. import shaders
from ..pages import word_texture
from ..uniforms import FRAME_DATA

__all__ = ["ImpostorPass", "PageDraw", "block_list", "reduce_depth", "block_boxes_of"]


class ImpostorPass:
    reads = ()
    writes = ("colour", "normal", "depth")

    def __init__(self):
        self._no_blocks = None  # what tBlocks is bound to while no block list is used
        self._band_blocks = None

    def run(self, frame):
        import gpu

        with frame.targets.gbuffer.bind():
            self._begin(frame)
            for drawn in frame.items:
                self._draw_item(frame, drawn)
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)

    @staticmethod
    def _begin(frame):
        """The pass's GPU state (again after a depth reduction bound its own)."""
        import gpu

        gpu.state.viewport_set(0, 0, frame.width, frame.height)
        gpu.state.depth_test_set("LESS")
        gpu.state.depth_mask_set(True)
        gpu.state.blend_set("NONE")
        shaders.program(shaders.IMPOSTOR).bind()

    def _draw_item(self, frame, drawn):
        plan = drawn.plan
        if self._no_blocks is None:
            self._no_blocks = block_list(np.zeros(1, np.uint32))
        draw = PageDraw(shaders.program(shaders.IMPOSTOR), frame, drawn, self._no_blocks)
        if len(plan.overflow):
            draw.overview(drawn.pages.overview, plan.overflow, plan.item.dataset.n_levels - 1,
                          plan.page_model_views(plan.overflow))
            drawn.stats.count_level(plan.item.dataset.n_levels - 1, len(plan.overflow))
        pages = drawn.pages.drawn_pages(plan)
        if plan.item.occlusion:
            self._draw_front_to_back(frame, pages, draw, drawn.stats)
        else:
            for page_blend, gpu_page, model_view in pages:
                draw.whole(page_blend, gpu_page, model_view)
                drawn.stats.count_level(gpu_page.level, gpu_page.count)

    def _draw_front_to_back(self, frame, pages, draw, stats):
        """Draw the blocks of `pages` ((blend, GpuPage, model-view) triples) in depth bands,
        nearest first; a block hidden behind the depth drawn by earlier bands is skipped."""
        if not pages:
            return
        width, height = frame.width, frame.height
        boxes, owner, block, points = block_boxes_of(pages, draw.lod)
        rectangle, near_depth, near, far, testable = box_windows(
            boxes, np.array([model_view for _, _, model_view in pages]), frame.projection,
            width, height, which=owner)
        off = (outside_screen(rectangle, testable, width, height)
               | beyond_far_plane(near, testable, frame.projection))
        stats.points_occluded += int(points[off].sum())
        kept = np.flatnonzero(~off)
        # a band about one block deep: what hides a block mostly lies a block nearer
        band = depth_layers(near[kept], rectangle[kept], np.median(far - near), width, height)
        order = np.lexsort((owner[kept], band))
        kept, band = kept[order], band[order]
        bounds = np.flatnonzero(np.diff(band, prepend=-1, append=MAX_BANDS))
        pyramid = None
        for start, stop in zip(bounds[:-1], bounds[1:]):
            chosen = kept[start:stop]  # one band, by page
            if pyramid is not None:
                hidden = pyramid.hidden(rectangle[chosen], near_depth[chosen], testable[chosen])
                stats.points_occluded += int(points[chosen[hidden]].sum())
                chosen = chosen[~hidden]
            if len(chosen) == 0:
                continue
            # kept until the next band's: the texture must outlive the draws that read it
            self._band_blocks, runs = draw.listed_blocks(pages, owner, block, chosen)
            for page, first, end in runs:
                stats.count_level(pages[page][1].level, int(points[chosen[first:end]].sum()))
            stats.occlusion_passes += 1
            if stop < len(kept):
                pyramid = reduce_depth(frame)
                self._begin(frame)


class PageDraw:
    """
    The draw calls of one item's points with a bound program of the impostor vertex stage
    (the impostor pass's, or the surface lists'): sets the item's frame data, scale and
    blending mode, then draws pages whole, by blocks or from the overview.

    Parameters
    ----------
    program : GPUShader
        Bound.
    frame : FrameContext
    drawn : DrawnItem
    no_blocks : GPUTexture
        What the block list is bound to while whole pages are drawn.
    """

    def __init__(self, program, frame, drawn, no_blocks):
        plan, lod = drawn.plan, drawn.plan.item.lod
        self.program, self.resources, self.lod = program, frame.resources, lod
        self.model_view = plan.model_view
        self.frame_data = FRAME_DATA.pack(
            model_view=plan.model_view, projection=frame.projection,
            inverse_projection=np.linalg.inv(frame.projection),
            viewport=(0, 0, frame.width, frame.height),
            distance_band=_distance_band(lod))
        self._ubo = self.resources.uniform_buffer("frame", self.frame_data)
        program.uniform_block("frame", self._ubo)
        program.uniform_float("uScale", plan.selection.scale)
        program.uniform_int("uBlendByDistance", int(lod.mode == "DISTANCE"))
        program.uniform_int("uUseBlocks", 0)
        program.uniform_sampler("tBlocks", no_blocks)

    def overview(self, overview, pages, top, model_views):
        """The overview's sphere of each of `pages` (their coarsest level), each placed by
        its model-view (float64, (len(pages), 4, 4))."""
        self.program.uniform_float("uBlend", 0.0)
        # the coarsest level has no parents: it stands in for its own
        _bind_textures(self.program, overview.width, overview.points, overview.points,
                       overview.colours, overview.colours)
        self._level_offset(top)
        for page, model_view in zip(pages, model_views):
            self._place(model_view)
            self._origin(overview.origins[page])
            self.resources.corner_quad.draw_instanced(self.program, instance_start=int(page),
                                                      instance_count=1)

    def whole(self, page_blend, gpu_page, model_view):
        """Every point of the page, placed by `model_view` (prototype coordinates to view)."""
        self._bind(page_blend, gpu_page, model_view)
        self.resources.corner_quad.draw_instanced(self.program, instance_start=0,
                                                  instance_count=gpu_page.count)

    def use_blocks(self, block_list):
        """Draw the blocks listed in `block_list` (a texture of block ids) from now on, or
        whole pages again (None)."""
        if block_list is not None:
            self.program.uniform_sampler("tBlocks", block_list)
        self.program.uniform_int("uUseBlocks", int(block_list is not None))

    def listed_blocks(self, pages, owner, block, chosen):
        """
        Draw blocks `chosen` (indices into `owner` and `block` of :func:`block_boxes_of`,
        grouped by page) of `pages`, then whole pages again.

        Returns
        -------
        GPUTexture
            The block list the draws read: keep it until the next one.
        list of (int, int, int)
            Per page drawn, its index in `pages` and the range of `chosen` drawn with it.
        """
        listed = block_list(block[chosen].astype(np.uint32))
        self.use_blocks(listed)
        starts = np.flatnonzero(np.diff(owner[chosen], prepend=-1, append=-1))
        runs = [(int(owner[chosen[first]]), int(first), int(end))
                for first, end in zip(starts[:-1], starts[1:])]
        for page, first, end in runs:
            self.blocks(*pages[page], first, end - first)
        self.use_blocks(None)
        return listed, runs

    def blocks(self, page_blend, gpu_page, model_view, offset, n_blocks):
        """The page's blocks listed in the bound block list from `offset` on."""
        self._bind(page_blend, gpu_page, model_view)
        self.program.uniform_int("uBlockOffset", offset)
        self.program.uniform_int("uCount", gpu_page.count)
        self.resources.corner_quad.draw_instanced(self.program, instance_start=0,
                                                  instance_count=n_blocks * BLOCK_POINTS)

    def _bind(self, page_blend, gpu_page, model_view):
        self.program.uniform_float("uBlend", page_blend)
        _bind_textures(self.program, gpu_page.width, gpu_page.points, gpu_page.parents,
                       gpu_page.colours, gpu_page.parent_colours)
        self._level_offset(gpu_page.level)
        self._place(model_view)
        self._origin(gpu_page.origin)

    def _place(self, model_view):
        """Draw from now on with `model_view` (an instance's; the frame data holds the last
        one set)."""
        if model_view is not self.model_view and not np.array_equal(model_view,
                                                                    self.model_view):
            self.model_view = model_view
            FRAME_DATA.set(self.frame_data, "model_view", model_view)
            self._ubo.update(self.frame_data)

    def _origin(self, origin):
        """The bound page's origin, and its view-space position worked out in float64: the
        shader draws the points relative to it (:func:`~...core.frame.page_origins`)."""
        self.program.uniform_float("uOrigin", tuple(map(float, origin)))
        self.program.uniform_float("uOriginView",
                                   tuple(map(float, origin_in_view(self.model_view, origin))))

    def _level_offset(self, level):
        """DISTANCE mode: how many levels above the basic level the bound page holds."""
        if self.lod.mode == "DISTANCE":
            FRAME_DATA.set(self.frame_data, "level_offset", level - self.lod.basic_level)
            self._ubo.update(self.frame_data)


def block_boxes_of(pages, lod):
    """
    The blocks of `pages` ((blend, GpuPage, model-view) triples), page after page.

    Returns
    -------
    boxes : ndarray, shape=(k, 2, 3)
        Each block's box (Å, its page's prototype coordinates): around every blend towards
        the parents where the page blends.
    owner, block, points : ndarray, dtype=int, shape=(k,)
        The index in `pages` of the block's page, the block's index in it, and its points.
    """
    boxes = np.concatenate([
        gpu_page.blocks if page_blend == 0 and lod.mode != "DISTANCE"
        else gpu_page.blended_blocks for page_blend, gpu_page, _ in pages])
    owner = np.repeat(np.arange(len(pages)), [len(p.blocks) for _, p, _ in pages])
    block = np.concatenate([np.arange(len(p.blocks)) for _, p, _ in pages])
    points = np.minimum(BLOCK_POINTS, np.array([p.count for _, p, _ in pages])[owner]
                        - block * BLOCK_POINTS)
    return boxes, owner, block, points


def _distance_band(lod):
    """DISTANCE mode's band: where blending starts and how wide it is, Å."""
    tolerance = max(lod.distance_tolerance, 1e-6)
    return (lod.distance_threshold - tolerance, 2 * tolerance)


def _bind_textures(program, width, points, parents, colours, parent_colours):
    program.uniform_int("uTexWidth", width)
    program.uniform_sampler("tPoints", points)
    program.uniform_sampler("tParents", parents)
    program.uniform_sampler("tColors", colours)
    program.uniform_sampler("tParentColors", parent_colours)


def block_list(blocks):
    """A texture of block ids (uint32 bits in R32F)."""
    return word_texture(blocks, shaders.BLOCK_TEXTURE_WIDTH)


def reduce_depth(frame):
    """The farthest depth drawn so far over every DEPTH_TEXEL² pixels, reduced on the GPU and
    read back, as a :class:`~...core.occlusion.DepthPyramid`. Leaves its own GPU state."""
    import gpu

    size = (-(-frame.width // DEPTH_TEXEL), -(-frame.height // DEPTH_TEXEL))
    reduced_texture = frame.targets.texture("reduced", size, "R32F")
    # a new frame buffer each time: one kept from an earlier render read back only zeros
    # (bpy 5.0 wheel, whose render engine draws each render in a new GPU context)
    reduced = gpu.types.GPUFrameBuffer(color_slots=(reduced_texture,))
    program = shaders.program(shaders.DEPTH_REDUCE)
    depth = gpu.types.Buffer("FLOAT", size[0] * size[1])
    gpu.state.depth_test_set("NONE")
    gpu.state.depth_mask_set(False)
    with reduced.bind():
        gpu.state.viewport_set(0, 0, *size)
        program.bind()
        program.uniform_sampler("tDepth", frame.targets["depth"])
        frame.resources.fullscreen_triangle.draw(program)
        reduced.read_color(0, 0, size[0], size[1], 1, 0, "FLOAT", data=depth)
    return DepthPyramid(np.frombuffer(depth, np.float32).reshape(size[1], size[0]))

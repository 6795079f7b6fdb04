"""
The impostor pass: the points of every item whose style draws spheres
(:attr:`~...core.styles.Style.draws_spheres`: the SPHERES style's look, and what the surface
needs beneath it) as ray-traced spheres into colour, normal and depth.

Pages without a slot are drawn from the overview (one sphere each). With occlusion culling
the blocks of the resident pages are drawn front to back in depth bands: after each band the
depth drawn so far is reduced on the GPU to a coarse maximum-depth image, and blocks of later
bands hidden behind it are skipped (:mod:`...core.occlusion`; the image does not change).
"""

import numpy as np

from ...core.frame import draw_records
from ...core.occlusion import (BLOCK_POINTS, DEPTH_TEXEL, MAX_BANDS, DepthPyramid,
                               beyond_far_plane, box_windows, depth_layers, outside_screen)
from ...core.styles import STYLES
from .. import shaders
from ..pages import float_texture
from ..uniforms import FRAME_DATA

__all__ = ["ImpostorPass", "PageDraw", "block_list", "reduce_depth", "block_boxes_of",
           "MAX_INSTANCES"]

#: Most points one draw call draws (gpu_InstanceIndex is a 32-bit int).
MAX_INSTANCES = 1 << 30


class ImpostorPass:
    style = "SPHERES"
    reads = ()
    writes = ("colour", "normal", "depth")

    def __init__(self):
        self._no_blocks = None  # what tBlocks is bound to while no block list is used
        self._draws = []  # this frame's PageDraws: their textures outlive the draws

    def run(self, frame):
        import gpu

        self._draws = []
        with frame.targets.gbuffer.bind():
            self._begin(frame)
            for drawn in frame.items:
                if STYLES[drawn.plan.item.style].draws_spheres:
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
            self._no_blocks = block_list(np.zeros((1, 2), np.uint32))
        draw = PageDraw(shaders.program(shaders.IMPOSTOR), frame, drawn, self._no_blocks)
        self._draws.append(draw)  # its textures must outlive the pass's draws
        top = plan.item.dataset.n_levels - 1
        if len(plan.overflow):
            draw.overview(drawn.pages.overview, plan.overflow, top,
                          plan.page_model_views(plan.overflow))
            drawn.stats.count_level(top, len(plan.overflow))
        pages = drawn.pages.drawn_pages(plan)
        if plan.item.occlusion:
            self._draw_front_to_back(frame, pages, draw, drawn.stats)
        else:
            draw.whole(pages)
            for gpu_page, n in zip(pages.pages, np.diff(pages.starts).tolist()):
                drawn.stats.count_level(gpu_page.level, gpu_page.count * n)
        drawn.stats.draw_calls += draw.calls

    def _draw_front_to_back(self, frame, pages, draw, stats):
        """Draw the blocks of `pages` (:class:`~..pages.SlotDraws`) in depth bands, nearest
        first; a block hidden behind the depth drawn by earlier bands is skipped."""
        if not len(pages):
            return
        width, height = frame.width, frame.height
        boxes, owner, block, points = block_boxes_of(pages, draw.lod)
        rectangle, near_depth, near, far, testable = box_windows(
            boxes, pages.model_views, frame.projection, width, height, which=owner)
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
            for group, first, end in draw.listed_blocks(pages, owner, block, chosen):
                stats.count_level(pages.pages[group].level, int(points[chosen[first:end]].sum()))
            stats.occlusion_passes += 1
            if stop < len(kept):
                pyramid = reduce_depth(frame)
                self._begin(frame)


class PageDraw:
    """
    The draw calls of one item's points with a bound program of the impostor vertex stage
    (the impostor pass's, or the surface lists'): sets the item's frame data, scale and
    blending mode, then draws pages whole, by blocks or from the overview. Each draw is
    instanced over the records (:func:`~...core.frame.draw_records`) of every page it
    places: all copies of a stored page at one level are one draw. The textures it makes are
    kept until it is dropped, which must not happen before its draws are done.

    Parameters
    ----------
    program : GPUShader
        Bound.
    frame : FrameContext
    drawn : DrawnItem
    no_blocks : GPUTexture
        What the block list is bound to while whole pages are drawn.

    Attributes
    ----------
    calls : int
        Draws issued.
    """

    def __init__(self, program, frame, drawn, no_blocks):
        plan, lod = drawn.plan, drawn.plan.item.lod
        self.program, self.resources, self.lod = program, frame.resources, lod
        self.frame_data = FRAME_DATA.pack(
            projection=frame.projection,
            inverse_projection=np.linalg.inv(frame.projection),
            viewport=(0, 0, frame.width, frame.height),
            distance_band=_distance_band(lod))
        self._ubo = self.resources.uniform_buffer("frame", self.frame_data)
        program.uniform_block("frame", self._ubo)
        program.uniform_float("uScale", plan.selection.scale)
        program.uniform_float("uTint", tuple(float(c) for c in plan.item.tint))
        program.uniform_int("uBlendByDistance", int(lod.mode == "DISTANCE"))
        program.uniform_int("uUseBlocks", 0)
        program.uniform_sampler("tBlocks", no_blocks)
        self.calls = 0
        self._textures = []
        self._records_of = self._records_texture = None

    def overview(self, overview, pages, top, model_views):
        """The overview's sphere of each of `pages` (their coarsest level), each placed by
        its model-view (float64, (len(pages), 4, 4)), in one draw."""
        pages = np.asarray(pages, np.int64)
        self.program.uniform_sampler("tRecords", self._records(
            draw_records(model_views, overview.origins[pages], 0.0, pages)))
        # the coarsest level has no parents: it stands in for its own
        _bind_textures(self.program, overview.width, overview.points, overview.points,
                       overview.colours, overview.colours)
        self._level_offset(top)
        self._draw_records(0, len(pages), 1)

    def whole(self, pages):
        """Every point of `pages` (:class:`~..pages.SlotDraws`), one draw per group."""
        self._bind_records(pages)
        for group, gpu_page in enumerate(pages.pages):
            self._bind(gpu_page)
            start, stop = pages.starts[group:group + 2].tolist()
            self._draw_records(start, stop - start, gpu_page.count)

    def listed_blocks(self, pages, owner, block, chosen):
        """
        Draw blocks `chosen` (indices into `owner` and `block` of :func:`block_boxes_of`,
        in the order of their pages) of `pages` (:class:`~..pages.SlotDraws`), one draw per
        group, then whole pages again.

        Returns
        -------
        list of (int, int, int)
            Per draw, its group and the range of `chosen` it drew.
        """
        self._bind_records(pages)
        listed = block_list(np.stack([block[chosen], owner[chosen]], axis=1).astype(np.uint32))
        self._textures.append(listed)
        self.program.uniform_sampler("tBlocks", listed)
        self.program.uniform_int("uUseBlocks", 1)
        group = pages.group[owner[chosen]]
        starts = np.flatnonzero(np.diff(group, prepend=-1, append=-1))
        runs = [(int(group[first]), int(first), int(end))
                for first, end in zip(starts[:-1], starts[1:])]
        for run_group, first, end in runs:
            gpu_page = pages.pages[run_group]
            self._bind(gpu_page)
            self.program.uniform_int("uBlockOffset", first)
            self.program.uniform_int("uCount", gpu_page.count)
            self.resources.corner_quad.draw_instanced(
                self.program, instance_start=0, instance_count=(end - first) * BLOCK_POINTS)
            self.calls += 1
        self.program.uniform_int("uUseBlocks", 0)
        return runs

    def _bind_records(self, pages):
        """Bind the records of `pages` (a :class:`~..pages.SlotDraws`), made once."""
        if self._records_of is not pages:
            self._records_of, self._records_texture = pages, self._records(pages.records())
        self.program.uniform_sampler("tRecords", self._records_texture)

    def _records(self, records):
        """The texture of `records` ((n, RECORD_TEXELS, 4) float32), kept while this lives."""
        texture = float_texture(records.reshape(-1, 4), shaders.RECORD_TEXTURE_WIDTH,
                                "RGBA32F")
        self._textures.append(texture)
        return texture

    def _draw_records(self, first, n, count):
        """Draw `count` points of each of the `n` bound records from `first` on, in draws of
        at most MAX_INSTANCES points."""
        per_draw = max(1, MAX_INSTANCES // max(count, 1))
        self.program.uniform_int("uCount", count)
        for start in range(first, first + n, per_draw):
            self.program.uniform_int("uRecordOffset", start)
            self.resources.corner_quad.draw_instanced(
                self.program, instance_start=0,
                instance_count=min(per_draw, first + n - start) * count)
            self.calls += 1

    def _bind(self, gpu_page):
        _bind_textures(self.program, gpu_page.width, gpu_page.points, gpu_page.parents,
                       gpu_page.colours, gpu_page.parent_colours)
        self._level_offset(gpu_page.level)

    def _level_offset(self, level):
        """DISTANCE mode: how many levels above the basic level the bound page holds."""
        if self.lod.mode == "DISTANCE":
            FRAME_DATA.set(self.frame_data, "level_offset", level - self.lod.basic_level)
            self._ubo.update(self.frame_data)


def block_boxes_of(pages, lod):
    """
    The blocks of `pages` (:class:`~..pages.SlotDraws`), page after page.

    Returns
    -------
    boxes : ndarray, shape=(k, 2, 3)
        Each block's box (Å, its page's prototype coordinates): around every blend towards
        the parents where the page blends.
    owner, block, points : ndarray, dtype=int, shape=(k,)
        The index in `pages` of the block's page, the block's index in it, and its points.
    """
    boxes, owner, block, points = [], [], [], []
    for group, gpu_page in enumerate(pages.pages):
        start, stop = pages.starts[group:group + 2].tolist()
        n_blocks = len(gpu_page.blocks)
        plain = (pages.blends[start:stop] == 0) & (lod.mode != "DISTANCE")
        boxes.append(np.where(plain[:, None, None, None], gpu_page.blocks[None],
                              gpu_page.blended_blocks[None]).reshape(-1, 2, 3))
        owner.append(np.repeat(np.arange(start, stop), n_blocks))
        indices = np.arange(n_blocks)
        block.append(np.tile(indices, stop - start))
        points.append(np.tile(np.minimum(BLOCK_POINTS, gpu_page.count - indices * BLOCK_POINTS),
                              stop - start))
    if not boxes:
        return (np.zeros((0, 2, 3), np.float32), *(np.zeros(0, np.int64) for _ in range(3)))
    return tuple(np.concatenate(parts) for parts in (boxes, owner, block, points))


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


def block_list(entries):
    """A texture of block list entries ((n, 2) uint32: block id and record, their bits in
    RG32F)."""
    data = np.ascontiguousarray(entries, dtype=np.uint32).view(np.float32)
    return float_texture(data.reshape(-1, 2), shaders.BLOCK_TEXTURE_WIDTH, "RG32F")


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

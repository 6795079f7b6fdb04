"""
The renderer: draws opened data sets for a view, a projection, a viewport size and a target.

It knows nothing of who calls it (the MOLOD render engine, the viewport draw handler, a
script). Per frame and data set it culls page boxes, chooses levels (:mod:`.lod`), plans the
GPU page slots (:mod:`.page_cache`), uploads what changed and draws the impostor pass into its
own framebuffer (colour, normal, depth), front to back in depth bands that skip blocks of
points hidden behind what is already drawn (:mod:`.occlusion`); the result is then read back
or composited into the caller's framebuffer with depth. Needs a GPU context (``gpu``).
"""

import time
from dataclasses import dataclass

import numpy as np

from . import shaders
from ._preprocess import unpack_points
from .dataset import DatasetError
from .frustum import box_corners
from .lod import FrameRateLevel, LodSettings
from .occlusion import (BLOCK_POINTS, DEPTH_TEXEL, MAX_BANDS, DepthPyramid, block_boxes,
                        box_windows, depth_layers, outside_screen)
from .page_cache import PageCache
from .selection import select_pages

__all__ = ["DrawItem", "Renderer", "BYTES_PER_POINT"]

#: GPU bytes per point: 16 for the packed point and 4 for its colour.
BYTES_PER_POINT = 20
_TEXTURE_WIDTH = 4096
# frame buffer sizes kept at once (one per 3D view, typically)
_KEPT_TARGET_SIZES = 4


@dataclass(frozen=True)
class DrawItem:
    """
    One data set to draw.

    Attributes
    ----------
    dataset : Dataset
    model_matrix : ndarray, shape=(4, 4)
        Object space (Å) to world space.
    lod : LodSettings
    colour_scheme : {"element", "chain"}
    gpu_budget_mb : float
        GPU memory for this data set's page slots, MB.
    overlay : {"NONE", "AGE", "LEVEL"}
        Debug overlay of page boxes: by LRU age (green recent, red old) or by level drawn.
    cull : bool
        Skip pages whose boxes lie outside the view frustum.
    occlusion : bool
        Skip blocks of points hidden behind points drawn nearer (:mod:`.occlusion`); the
        image stays the same.
    name : str
        What the caller calls it (the Blender object's name), for its statistics.
    """

    dataset: object
    model_matrix: np.ndarray
    lod: LodSettings = LodSettings()
    colour_scheme: str = "element"
    gpu_budget_mb: float = 2048.0
    overlay: str = "NONE"
    cull: bool = True
    occlusion: bool = True
    name: str = ""


class _GpuPage:
    """The textures of one page at one level: its points and colours and those of the next
    coarser level (the parents); and the bounding boxes of its blocks (Å, object space)."""

    def __init__(self, dataset, page, level, colour_scheme):
        parent_level = min(level + 1, dataset.n_levels - 1)
        self.level = level
        self.count = int(dataset.counts[page, level])
        # both levels are addressed with one texture width, that of the finer level
        self.width = max(1, min(self.count, _TEXTURE_WIDTH))
        points = dataset.points(page, level)
        parents = dataset.points(page, parent_level)
        self.points = _rgba_texture(points, self.width)
        self.parents = _rgba_texture(parents, self.width)
        self.colours = _r_texture(dataset.colours(page, level, colour_scheme), self.width)
        self.parent_colours = _r_texture(
            dataset.colours(page, parent_level, colour_scheme), self.width)
        self.nbytes = BYTES_PER_POINT * (len(points) + len(parents))
        position, radius, parent, _ = unpack_points(points)
        parent_position, parent_radius, _, _ = unpack_points(parents)
        self.blocks, self.blended_blocks = block_boxes(
            position, radius, parent_position[parent], parent_radius[parent])


class _Overview:
    """The coarsest level (one sphere per page) of every page, always resident: what pages
    without a slot are drawn with."""

    def __init__(self, dataset, colour_scheme):
        top = dataset.n_levels - 1
        points = np.concatenate([dataset.points(p, top) for p in range(dataset.n_pages)])
        colours = np.concatenate([dataset.colours(p, top, colour_scheme)
                                  for p in range(dataset.n_pages)])
        self.width = max(1, min(len(points), _TEXTURE_WIDTH))
        self.points = _rgba_texture(points, self.width)
        self.colours = _r_texture(colours, self.width)
        self.nbytes = BYTES_PER_POINT * len(points)


class _PageDraw:
    """The draw calls of one data set's pages with the impostor program, whose frame data,
    scale and blending mode are already set."""

    def __init__(self, program, quad, ubo, frame_data, lod):
        self.program, self.quad, self.ubo, self.frame_data, self.lod = (
            program, quad, ubo, frame_data, lod)

    def whole(self, page_blend, gpu_page):
        """Every point of the page."""
        self._bind(page_blend, gpu_page)
        self.quad.draw_instanced(self.program, instance_start=0, instance_count=gpu_page.count)

    def blocks(self, page_blend, gpu_page, offset, n_blocks):
        """The page's blocks listed in the bound block list from `offset` on."""
        self._bind(page_blend, gpu_page)
        self.program.uniform_int("uBlockOffset", offset)
        self.program.uniform_int("uCount", gpu_page.count)
        self.quad.draw_instanced(self.program, instance_start=0,
                                 instance_count=n_blocks * BLOCK_POINTS)

    def _bind(self, page_blend, gpu_page):
        self.program.uniform_float("uBlend", page_blend)
        _bind_textures(self.program, gpu_page.width, gpu_page.points, gpu_page.parents,
                       gpu_page.colours, gpu_page.parent_colours)
        if self.lod.mode == "DISTANCE":
            _set_level_offset(self.ubo, self.frame_data, gpu_page.level - self.lod.basic_level)


class _DatasetState:
    """GPU state of one data set: slots, their textures, the LRU cache."""

    def __init__(self, dataset, lod, colour_scheme, gpu_budget_mb):
        basic = min(lod.basic_level, dataset.n_levels - 1)
        coarser = min(basic + 1, dataset.n_levels - 1)
        self.slot_bytes = BYTES_PER_POINT * int(
            dataset.counts[:, basic].max() + dataset.counts[:, coarser].max())
        self.overview = _Overview(dataset, colour_scheme)
        budget = gpu_budget_mb * 1e6 - self.overview.nbytes
        n_slots = int(max(budget, 0) // self.slot_bytes)
        self.cache = PageCache(dataset.n_pages, min(n_slots, dataset.n_pages))
        self.slots = {}
        self.framerate = FrameRateLevel(basic, dataset.n_levels - 1)
        self.frame = 0  # the renderer's last draw that used this state

    @property
    def nbytes(self):
        return self.overview.nbytes + sum(page.nbytes for page in self.slots.values())


class Renderer:
    """
    Draws :class:`DrawItem` lists. Keep one per GPU context; it holds the GPU pages between
    frames, so a static camera uploads nothing.
    """

    def __init__(self):
        self._states = {}
        self._targets = None
        self._targets_by_size = {}
        self._frame = 0  # draws so far
        self._quad = None
        self._fullscreen = None
        self._no_blocks = None
        self._band_blocks = None
        self._frame_buffer = None
        self._ubo = None
        self._previous_start = None
        self._supersampling = 1

    def draw(self, items, view, projection, size, target=None, supersampling=1,
             target_is_overlay=False, target_has_depth=True):
        """
        Draw one frame.

        Parameters
        ----------
        items : list of DrawItem
        view, projection : ndarray, shape=(4, 4)
            World to view, view to clip.
        size : (int, int)
            Viewport width and height in pixels.
        target : GPUFrameBuffer, optional
            Where to composite the frame (with depth); when omitted, read it with
            :meth:`read_frame`.
        supersampling : int
            Draw at this many times the size in each direction; :meth:`read_frame` averages
            the samples (antialiasing). LOD choices are made for the output pixels.
        target_is_overlay : bool
            `target` is a Blender 3D view's framebuffer where add-ons draw: Blender shows its
            colour through a 2.2 power (measured in Blender 4.3, ``tests/gui``), so the
            composite writes the sRGB-encoded colour raised to 2.2 and the screen shows the
            colour a render shows.
        target_has_depth : bool
            `target`'s depth holds the scene, and the molecules depth-test against it; False
            where Blender gives none (Material Preview without overlays): they are drawn
            over the scene.

        Returns
        -------
        dict
            Statistics of the frame (see ``python -m molod_addon render --stats``), summed
            over the items, and under ``"items"`` those of each item in order.
        """
        import gpu

        caller_viewport = gpu.state.viewport_get()
        started = time.perf_counter()
        frame_seconds = None if self._previous_start is None else started - self._previous_start
        self._previous_start = started
        self._frame += 1
        view = np.asarray(view, dtype=np.float64)
        projection = np.asarray(projection, dtype=np.float64)
        self._supersampling = int(supersampling)
        output_height = int(size[1])
        width, height = int(size[0]) * self._supersampling, output_height * self._supersampling
        framebuffer = self._ensure_targets(width, height)
        stats = _empty_stats()
        program = shaders.program(shaders.IMPOSTOR)
        with framebuffer.bind():
            gpu.state.viewport_set(0, 0, width, height)
            framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            gpu.state.depth_test_set("LESS")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("NONE")
            for item in items:
                if not item.dataset.available():
                    self.forget(item.dataset)  # its file is gone: free its GPU pages
                    gone = _empty_stats()
                    gone["errors"].append(
                        f"{item.dataset.path}: the .lod file is gone; it is no longer drawn")
                    _add_stats(stats, gone)
                    continue
                item_stats = _empty_stats()
                try:
                    self._draw_item(item, view, projection, width, height, output_height,
                                    program, item_stats, frame_seconds)
                except DatasetError as error:
                    item_stats["errors"].append(str(error))
                _add_stats(stats, item_stats)
            # one pixel read waits for the GPU, so frame_ms is the real cost
            framebuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)
        gpu.state.viewport_set(*caller_viewport)
        if target is not None:
            self._composite(target, target_is_overlay, target_has_depth)
        stats["frame_ms"] = 1000 * (time.perf_counter() - started)
        return stats

    def read_frame(self):
        """
        The last frame.

        Returns
        -------
        colour : ndarray, dtype=float32, shape=(height, width, 4)
            Linear RGBA premultiplied by alpha, row 0 at the bottom; alpha 0 where nothing was
            drawn, fractional on antialiased edges.
        depth : ndarray, dtype=float32, shape=(height, width)
            Window depth 0..1 of the nearest sample (1 where nothing was drawn).
        """
        import gpu

        width, height = self._targets["size"]
        colour = gpu.types.Buffer("FLOAT", width * height * 4)
        depth = gpu.types.Buffer("FLOAT", width * height)
        with self._frame_buffer.bind():
            self._frame_buffer.read_color(0, 0, width, height, 4, 0, "FLOAT", data=colour)
            self._frame_buffer.read_depth(0, 0, width, height, data=depth)
        colour = np.frombuffer(colour, np.float32).reshape(height, width, 4)
        depth = np.frombuffer(depth, np.float32).reshape(height, width)
        s = self._supersampling
        if s == 1:
            return colour.copy(), depth.copy()
        blocks = (height // s, s, width // s, s)
        return (colour.reshape(*blocks, 4).mean(axis=(1, 3)),
                depth.reshape(*blocks).min(axis=(1, 3)))

    def forget(self, dataset):
        """Drop the GPU pages of every data set opened from `dataset`'s file."""
        for key in [k for k in self._states if k[0].path == dataset.path]:
            del self._states[key]

    # --- one data set ---

    def _draw_item(self, item, view, projection, width, height, output_height, program, stats,
                   frame_seconds):
        dataset, lod = item.dataset, item.lod
        state = self._state(item)
        model_view = view @ np.asarray(item.model_matrix, dtype=np.float64)
        if lod.mode == "FRAMERATE" and frame_seconds is not None:
            state.framerate.update(frame_seconds, time.perf_counter(), lod.target_fps)
        selection = select_pages(dataset, lod, model_view, projection, output_height,
                                 item.cull, state.framerate.level)
        visible, fine, blend, scale = (selection.pages, selection.fine, selection.blend,
                                       selection.scale)
        top = dataset.n_levels - 1

        plan = state.cache.plan(visible, fine)
        retired = []
        for page, slot, page_level in plan.uploads:
            try:
                state.slots[slot] = _GpuPage(dataset, page, page_level, item.colour_scheme)
            except RuntimeError:  # Blender could not allocate the textures: GPU memory is out
                state.cache.retire(slot)
                state.slots.pop(slot, None)
                retired.append(page)
        drawn, overflow = plan.drawn, plan.overflow
        if retired:
            drawn = drawn[state.cache.page_slot[drawn] >= 0]
            overflow = np.concatenate([overflow, np.asarray(retired, np.int64)])
            stats["errors"].append(
                f"{dataset.path}: the GPU ran out of memory below the budget of "
                f"{item.gpu_budget_mb:g} MB; {state.cache.usable} page slots remain and the "
                "other pages are drawn coarsely (lower the GPU budget)")

        program.bind()
        frame_data = _frame_data_array(model_view, projection, width, height, lod)
        ubo = self._uniform_buffer(frame_data)
        program.uniform_block("frame", ubo)
        program.uniform_float("uScale", scale)
        program.uniform_int("uBlendByDistance", int(lod.mode == "DISTANCE"))
        program.uniform_int("uUseBlocks", 0)
        if self._no_blocks is None:  # what tBlocks is bound to while no block list is used
            self._no_blocks = self._block_list(np.zeros(1, np.uint32))
        program.uniform_sampler("tBlocks", self._no_blocks)
        quad = self._corner_quad()
        per_level = np.zeros(dataset.n_levels, np.int64)
        if len(overflow):
            overview = state.overview
            program.uniform_float("uBlend", 0.0)
            # the coarsest level has no parents: it stands in for its own
            _bind_textures(program, overview.width, overview.points, overview.points,
                           overview.colours, overview.colours)
            if lod.mode == "DISTANCE":
                _set_level_offset(ubo, frame_data, top - lod.basic_level)
            for page in overflow:
                quad.draw_instanced(program, instance_start=int(page), instance_count=1)
            per_level[top] += len(overflow)
        blend_of = dict(zip(visible.tolist(), blend.tolist()))
        pages = [(float(blend_of[page]), state.slots[state.cache.page_slot[page]])
                 for page in drawn]
        draw = _PageDraw(program, quad, ubo, frame_data, lod)
        if item.occlusion:
            self._draw_front_to_back(pages, draw, model_view, projection, width, height,
                                     per_level, stats)
        else:
            for page_blend, gpu_page in pages:
                draw.whole(page_blend, gpu_page)
                per_level[gpu_page.level] += gpu_page.count
        if item.overlay != "NONE":
            self._draw_boxes(dataset, state, visible, plan, projection @ model_view, item.overlay)

        stats["points_total"] += dataset.points_total
        stats["points_drawn"] += int(per_level.sum())
        for number, count in enumerate(per_level):
            if count:
                key = str(number)
                stats["points_drawn_per_level"][key] = (
                    stats["points_drawn_per_level"].get(key, 0) + int(count))
        stats["pages_total"] += dataset.n_pages
        stats["pages_visible"] += len(visible)
        stats["pages_resident"] += state.cache.resident
        stats["pages_uploaded"] += len(plan.uploads) - len(retired)
        stats["pages_overflow"] += len(overflow)
        stats["points_selected"] += int(per_level.sum()) + stats["points_occluded"]
        stats["gpu_bytes"] += state.nbytes
        stats["slots"] += state.cache.n_slots

    def _draw_front_to_back(self, pages, draw, model_view, projection, width, height,
                            per_level, stats):
        """Draw the blocks of `pages` ((blend, _GpuPage) pairs) in depth bands, nearest first;
        a block hidden behind the depth drawn by earlier bands is skipped (:mod:`.occlusion`)."""
        if not pages:
            return
        boxes = np.concatenate([
            gpu_page.blocks if page_blend == 0 and draw.lod.mode != "DISTANCE"
            else gpu_page.blended_blocks for page_blend, gpu_page in pages])
        owner = np.repeat(np.arange(len(pages)), [len(p.blocks) for _, p in pages])
        block = np.concatenate([np.arange(len(p.blocks)) for _, p in pages])
        points = np.minimum(BLOCK_POINTS, np.array([p.count for _, p in pages])[owner]
                            - block * BLOCK_POINTS)
        rectangle, near_depth, near, far, testable = box_windows(boxes, model_view, projection,
                                                                 width, height)
        off = outside_screen(rectangle, testable, width, height)
        stats["points_occluded"] += int(points[off].sum())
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
                stats["points_occluded"] += int(points[chosen[hidden]].sum())
                chosen = chosen[~hidden]
            if len(chosen) == 0:
                continue
            program = draw.program
            # kept until the next band's: the texture must outlive the draws that read it
            self._band_blocks = self._block_list(block[chosen].astype(np.uint32))
            program.uniform_sampler("tBlocks", self._band_blocks)
            program.uniform_int("uUseBlocks", 1)
            runs = np.flatnonzero(np.diff(owner[chosen], prepend=-1, append=-1))
            for first, end in zip(runs[:-1], runs[1:]):  # the blocks of one page
                page_blend, gpu_page = pages[owner[chosen[first]]]
                draw.blocks(page_blend, gpu_page, int(first), int(end - first))
                per_level[gpu_page.level] += int(points[chosen[first:end]].sum())
            program.uniform_int("uUseBlocks", 0)
            stats["occlusion_passes"] += 1
            if stop < len(kept):
                pyramid = self._depth_pyramid(width, height)

    @staticmethod
    def _block_list(blocks):
        """A texture of block ids (uint32 bits in R32F)."""
        return _float_texture(blocks.view(np.float32).reshape(-1, 1),
                              shaders.BLOCK_TEXTURE_WIDTH, "R32F")

    def _depth_pyramid(self, width, height):
        """The farthest depth drawn so far over every DEPTH_TEXEL² pixels, reduced on the GPU
        and read back, as a :class:`~.occlusion.DepthPyramid`."""
        import gpu

        targets = self._targets
        size = (-(-width // DEPTH_TEXEL), -(-height // DEPTH_TEXEL))
        if "reduced" not in targets:
            targets["reduced"] = gpu.types.GPUTexture(size, format="R32F")
        # a new frame buffer each time: one kept from an earlier render read back only zeros
        # (bpy 5.0 wheel, whose render engine draws each render in a new GPU context)
        reduced = gpu.types.GPUFrameBuffer(color_slots=(targets["reduced"],))
        program = shaders.program(shaders.DEPTH_REDUCE)
        depth = gpu.types.Buffer("FLOAT", size[0] * size[1])
        gpu.state.depth_test_set("NONE")
        gpu.state.depth_mask_set(False)
        with reduced.bind():
            gpu.state.viewport_set(0, 0, *size)
            program.bind()
            program.uniform_sampler("tDepth", targets["depth"])
            self._fullscreen_triangle().draw(program)
            reduced.read_color(0, 0, size[0], size[1], 1, 0, "FLOAT", data=depth)
        gpu.state.viewport_set(0, 0, width, height)
        gpu.state.depth_test_set("LESS")
        gpu.state.depth_mask_set(True)
        shaders.program(shaders.IMPOSTOR).bind()
        return DepthPyramid(np.frombuffer(depth, np.float32).reshape(size[1], size[0]))

    def _state(self, item):
        """The GPU state of an item's data set and slot parameters, shared by every item
        with the same ones (duplicated objects share their pages)."""
        key = (item.dataset, min(item.lod.basic_level, item.dataset.n_levels - 1),
               item.colour_scheme, float(item.gpu_budget_mb))
        if key not in self._states:
            # a new basic level, scheme or budget rebuilds the slots; the file's other states
            # go unless another item drew with them this frame
            for other in [k for k in self._states if k[0].path == item.dataset.path]:
                if self._states[other].frame != self._frame:
                    del self._states[other]
            self._states[key] = _DatasetState(item.dataset, item.lod, item.colour_scheme,
                                              item.gpu_budget_mb)
        self._states[key].frame = self._frame
        return self._states[key]

    # --- GPU resources ---

    def _ensure_targets(self, width, height):
        """The frame buffer of this size; a few sizes are kept, so that 3D views of different
        sizes drawing in turn do not reallocate their targets every frame."""
        import gpu

        targets = self._targets_by_size.pop((width, height), None)
        if targets is None:
            colour = gpu.types.GPUTexture((width, height), format="RGBA16F")
            normal = gpu.types.GPUTexture((width, height), format="RGBA16F")
            depth = gpu.types.GPUTexture((width, height), format="DEPTH_COMPONENT32F")
            targets = {"size": (width, height), "colour": colour, "normal": normal,
                       "depth": depth, "frame_buffer": gpu.types.GPUFrameBuffer(
                           depth_slot=depth, color_slots=(colour, normal))}
        self._targets_by_size[(width, height)] = targets  # most recent last
        while len(self._targets_by_size) > _KEPT_TARGET_SIZES:
            del self._targets_by_size[next(iter(self._targets_by_size))]
        self._targets = targets
        self._frame_buffer = targets["frame_buffer"]
        return self._frame_buffer

    def _corner_quad(self):
        if self._quad is None:
            self._quad = _vertex_batch("TRI_STRIP", "aCorner", [(-1, -1), (1, -1), (-1, 1), (1, 1)])
        return self._quad

    def _fullscreen_triangle(self):
        if self._fullscreen is None:
            self._fullscreen = _vertex_batch("TRIS", "aPosition", [(-1, -1), (3, -1), (-1, 3)])
        return self._fullscreen

    def _uniform_buffer(self, data):
        """The FrameData uniform buffer, created once and refilled per data set."""
        import gpu

        if self._ubo is None:
            self._ubo = gpu.types.GPUUniformBuf(data)
        else:
            self._ubo.update(data)
        return self._ubo

    def _composite(self, target, target_is_overlay, target_has_depth):
        import gpu

        program = shaders.program(shaders.COMPOSITE)
        with target.bind():
            gpu.state.depth_test_set("LESS_EQUAL" if target_has_depth else "ALWAYS")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("ALPHA_PREMULT")
            program.bind()
            program.uniform_int("uOverlayTarget", int(target_is_overlay))
            program.uniform_sampler("tColor", self._targets["colour"])
            program.uniform_sampler("tDepth", self._targets["depth"])
            self._fullscreen_triangle().draw(program)
            gpu.state.blend_set("NONE")
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)

    def _draw_boxes(self, dataset, state, visible, plan, clip, overlay):
        from gpu_extras.batch import batch_for_shader

        program = shaders.program(shaders.BOX)
        pages = np.asarray(visible)
        if overlay == "AGE":
            age = state.cache.age()[pages].astype(np.float64)
            t = np.clip(np.where(age < 0, 1.0, age / 60.0), 0.0, 1.0)  # 0 = just drawn
            colour = np.stack([t, 1 - t, np.zeros_like(t), np.ones_like(t)], 1)
        else:
            drawn_level = np.full(len(pages), dataset.n_levels - 1, np.float64)
            resident = state.cache.page_slot[pages] >= 0
            drawn_level[resident] = state.cache.page_level[pages[resident]]
            colour = _level_colours(drawn_level / max(dataset.n_levels - 1, 1))
        corners = box_corners(dataset.box_min[pages].astype(np.float64),
                              dataset.box_max[pages].astype(np.float64))
        edges = np.array([(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
                          (0, 4), (1, 5), (2, 6), (3, 7)])
        position = corners[:, edges.ravel()].reshape(-1, 3).astype(np.float32)
        colours = np.repeat(colour, len(edges) * 2, axis=0).astype(np.float32)
        batch = batch_for_shader(program, "LINES", {"aPosition": position, "aColor": colours})
        program.bind()
        program.uniform_float("uModelViewProjection", _matrix_for_uniform(clip))
        batch.draw(program)


def _empty_stats():
    return {"points_total": 0, "points_drawn": 0, "points_drawn_per_level": {},
            "points_selected": 0, "points_occluded": 0, "occlusion_passes": 0,
            "pages_total": 0, "pages_visible": 0, "pages_resident": 0, "pages_uploaded": 0,
            "pages_overflow": 0, "gpu_bytes": 0, "slots": 0, "frame_ms": 0.0, "errors": [],
            "items": []}


def _add_stats(total, item):
    """Add one item's statistics to the frame's."""
    for key, value in item.items():
        if key == "points_drawn_per_level":
            for level, count in value.items():
                total[key][level] = total[key].get(level, 0) + count
        elif key == "errors":
            total[key].extend(value)
        elif key not in ("items", "frame_ms"):
            total[key] += value
    total["items"].append({k: v for k, v in item.items() if k != "items"})


def _frame_data_array(model_view, projection, width, height, lod):
    """The FrameData uniform buffer (std140; matrices column-major); see frame_data.glsl."""
    tolerance = max(lod.distance_tolerance, 1e-6)
    return np.concatenate([
        model_view.T.ravel(), projection.T.ravel(), np.linalg.inv(projection).T.ravel(),
        [0, 0, width, height],
        [lod.distance_threshold - tolerance, 2 * tolerance, 0, 0],
    ]).astype(np.float32)


# index of distance_band.z (the level offset) in the FrameData array
_LEVEL_OFFSET = 3 * 16 + 4 + 2


def _set_level_offset(ubo, frame_data, offset):
    """DISTANCE mode: how many levels above the basic level the bound page holds."""
    frame_data[_LEVEL_OFFSET] = offset
    ubo.update(frame_data)


def _bind_textures(program, width, points, parents, colours, parent_colours):
    program.uniform_int("uTexWidth", width)
    program.uniform_sampler("tPoints", points)
    program.uniform_sampler("tParents", parents)
    program.uniform_sampler("tColors", colours)
    program.uniform_sampler("tParentColors", parent_colours)


def _matrix_for_uniform(matrix):
    import mathutils

    return mathutils.Matrix(np.asarray(matrix, dtype=np.float64).tolist())


def _level_colours(t):
    """Blue (level 0) to red (coarsest), RGBA, shape (n, 4)."""
    return np.stack([t, 0.3 * np.ones_like(t), 1 - t, np.ones_like(t)], 1)


def _vertex_batch(kind, attribute, positions):
    """A batch of 2D float vertices in one attribute, for programs that compute the rest."""
    import gpu

    fmt = gpu.types.GPUVertFormat()
    fmt.attr_add(id=attribute, comp_type="F32", len=2, fetch_mode="FLOAT")
    vbo = gpu.types.GPUVertBuf(fmt, len(positions))
    vbo.attr_fill(attribute, positions)
    return gpu.types.GPUBatch(type=kind, buf=vbo)


def _rgba_texture(points, width):
    """An RGBA32F texture `width` texels wide holding packed points bit for bit."""
    data = np.ascontiguousarray(points, dtype=np.uint32).view(np.float32)
    return _float_texture(data.reshape(-1, 4), width, "RGBA32F")


def _r_texture(words, width):
    """An R32F texture `width` texels wide holding uint32 words bit for bit."""
    data = np.ascontiguousarray(words, dtype=np.uint32).view(np.float32)
    return _float_texture(data.reshape(-1, 1), width, "R32F")


def _float_texture(texels, width, format):
    import gpu

    rows = max(1, -(-len(texels) // width))
    padded = np.zeros((rows * width, texels.shape[1]), np.float32)
    padded[: len(texels)] = texels
    buffer = gpu.types.Buffer("FLOAT", padded.size, padded.ravel())
    return gpu.types.GPUTexture((width, rows), format=format, data=buffer)

"""
The Gaussian surface pass (Bruckner 2019, thesis 4.3): the second render style, for items
whose style is SURFACE. It runs after the impostor pass, whose spheres it needs twice: their
depth culls what cannot be seen, and where no surface is found their pixels stay.

1. Lists: every point of a surface item is drawn again as its sphere of influence
   (:func:`~...core.surface.influence_radius`, N = ``INFLUENCE_N`` read each frame) without
   depth writes, the strip's nearest
   depth tested early against the spheres; each fragment pushes an entry on its pixel's
   linked list (head and counter images with atomics, entries in two images used as arrays).
   With occlusion culling, blocks of points whose spheres of influence lie behind the spheres
   over all of their screen rectangle (tested against the spheres' depth reduced to a
   maximum-depth pyramid) are not drawn at all: they would push nothing.
2. Surface: one full-screen pass sorts each pixel's entries, marches the density through
   their spheres of influence and writes colour, normal and depth of the first crossing into
   the frame's targets, so composite, Z pass and depth test work as for spheres.

Capacity never fails silently: the counter counts every entry, stored or not. A frame whose
entries do not fit is built again with storage grown to fit, up to a quarter of the surface
items' GPU budget; past that, the entries that did not fit are left out (the surface then
lies between the spheres and the full surface) and ``surface_overflow`` says how many.
"""

import numpy as np

from ...core import surface as model
from ...core.occlusion import beyond_far_plane, box_windows, outside_screen
from ...core.styles import STYLES
from .. import shaders
from ..gpu_clock import CLOCK
from ..uniforms import FRAME_DATA
from .impostor import PageDraw, block_boxes_of, block_list, reduce_depth

__all__ = ["SurfacePass", "ENTRY_BYTES", "INITIAL_CAPACITY", "influence_boxes"]

#: GPU bytes per list entry (one RGBA32UI and one RGBA32F texel).
ENTRY_BYTES = 32
#: Entries the storage starts with.
INITIAL_CAPACITY = 1 << 20
#: Share of the surface items' GPU budget the lists may use.
BUDGET_SHARE = 0.25
#: March step, in kernel radii over sqrt(sharpness) of the finest kernel of a pixel's list.
STEP = 0.25


class SurfacePass:
    style = "SURFACE"
    reads = ("depth",)
    writes = ("colour", "normal", "depth")

    def __init__(self):
        self._capacity = 0
        self._nodes = None  # (links, centres) images of the capacity
        self._counter = None
        self._no_blocks = None
        self._draws = []  # this frame's PageDraws: their textures outlive the draws

    def run(self, frame):
        items = [drawn for drawn in frame.items if drawn.plan.item.style == self.style]
        if not items:
            return
        limit = capacity_limit([drawn.plan.item.gpu_budget_mb for drawn in items])
        capacity = min(max(self._capacity, INITIAL_CAPACITY), limit)
        spheres = reduce_depth(frame)  # what hides a sphere of influence: the spheres drawn
        self._draws = []
        while True:
            entries = self._build_lists(frame, items, capacity, spheres)
            if entries <= capacity or capacity >= limit:
                break
            capacity = min(_power_of_two_above(entries), limit)  # again, with room for all
        stats = frame.stats
        stats.surface_entries = entries
        stats.surface_capacity = capacity
        stats.surface_overflow = max(entries - capacity, 0)
        with CLOCK.readback():
            stats.surface_max_list = int(np.asarray(
                frame.targets["surface_counts"].read()).max())
        self._trace(frame)

    def _build_lists(self, frame, items, capacity, spheres):
        """Clear the lists and push every surface item's entries; the entries counted
        (stored or not). `spheres` is the spheres' depth as a DepthPyramid."""
        import gpu

        links, centres = self._storage(capacity)
        heads = frame.targets.texture("surface_heads", (frame.width, frame.height), "R32UI")
        counts = frame.targets.texture("surface_counts", (frame.width, frame.height), "R32UI")
        with CLOCK.call():
            for image in (heads, counts, self._counter):
                image.clear(format="UINT", value=(0,))
        # something must be written, or Blender turns on rasterizer discard and the
        # fragments never run: a scratch target beside the spheres' depth
        scratch = frame.targets.texture("surface_scratch", (frame.width, frame.height), "R8")
        framebuffer = gpu.types.GPUFrameBuffer(depth_slot=frame.targets["depth"],
                                               color_slots=(scratch,))
        program = shaders.program(shaders.SURFACE_LISTS)
        if self._no_blocks is None:
            self._no_blocks = block_list(np.zeros((1, 2), np.uint32))
        with framebuffer.bind():
            gpu.state.viewport_set(0, 0, frame.width, frame.height)
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(False)
            gpu.state.blend_set("NONE")
            program.bind()
            for name, image in (("heads", heads), ("counter", self._counter),
                                ("counts", counts), ("nodeLinks", links),
                                ("nodeCentres", centres)):
                program.image(name, image)
            program.uniform_int("uCapacity", capacity)
            frame.stats.surface_points = 0
            for drawn in items:
                self._push_item(program, frame, drawn, spheres)
            gpu.state.depth_test_set("NONE")
        with CLOCK.call():
            gpu.compute.dispatch(shaders.program(shaders.BARRIER), 1, 1, 1)
        with CLOCK.readback():
            return int(np.asarray(self._counter.read()).ravel()[0])

    def _push_item(self, program, frame, drawn, spheres):
        plan, sharpness = drawn.plan, drawn.plan.item.sharpness
        draw = PageDraw(program, frame, drawn, self._no_blocks)
        self._draws.append(draw)  # its textures must outlive the lists' draws
        # a point's influence sphere in its radii, as the frame's nearest depth counts it
        scale = STYLES[self.style].reach_in_radii(plan.item)
        program.uniform_float("uInfluenceScale", scale)
        program.uniform_float("uSharpness", float(sharpness))
        if len(plan.overflow):
            draw.overview(drawn.pages.overview, plan.overflow, plan.item.dataset.n_levels - 1,
                          plan.page_model_views(plan.overflow))
            frame.stats.surface_points += len(plan.overflow)
        pages = drawn.pages.drawn_pages(plan)
        if not plan.item.occlusion:
            draw.whole(pages)
            frame.stats.surface_points += sum(
                gpu_page.count * n for gpu_page, n in zip(pages.pages, np.diff(pages.starts)))
            return
        if not len(pages):
            return
        # blocks whose spheres of influence lie behind the spheres everywhere they cover
        # would push nothing (the early depth test rejects each of their fragments): skip them
        boxes, owner, block, points = block_boxes_of(pages, draw.lod)
        rectangle, near_depth, near, _, testable = box_windows(
            influence_boxes(boxes, scale), pages.model_views,
            frame.projection, frame.width, frame.height, which=owner)
        kept = np.flatnonzero(~outside_screen(rectangle, testable, frame.width, frame.height)
                              & ~beyond_far_plane(near, testable, frame.projection)
                              & ~spheres.hidden(rectangle, near_depth, testable))
        if not len(kept):
            return
        draw.listed_blocks(pages, owner, block, kept)
        frame.stats.surface_points += int(points[kept].sum())

    def _trace(self, frame):
        """The surface of every pixel's list into the frame's targets."""
        import gpu

        links, centres = self._nodes
        program = shaders.program(shaders.SURFACE)
        frame_data = FRAME_DATA.pack(projection=frame.projection,
                                     inverse_projection=np.linalg.inv(frame.projection),
                                     viewport=(0, 0, frame.width, frame.height))
        with frame.targets.gbuffer.bind():
            gpu.state.viewport_set(0, 0, frame.width, frame.height)
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("NONE")
            program.bind()
            program.uniform_block("frame", frame.resources.uniform_buffer("frame", frame_data))
            program.image("heads", frame.targets["surface_heads"])
            program.image("nodeLinks", links)
            program.image("nodeCentres", centres)
            program.uniform_float("uInfluenceN", float(model.INFLUENCE_N))
            program.uniform_float("uStep", STEP)
            with CLOCK.call():
                frame.resources.fullscreen_triangle.draw(program)
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)

    def _storage(self, capacity):
        """The entry images for `capacity` entries (index 0 means "none"), made anew when
        the capacity changes."""
        import gpu

        if self._counter is None:
            self._counter = gpu.types.GPUTexture((1, 1), format="R32UI")
        if capacity != self._capacity or self._nodes is None:
            size = (shaders.SURFACE_NODE_WIDTH,
                    -(-(capacity + 1) // shaders.SURFACE_NODE_WIDTH))
            self._nodes = (gpu.types.GPUTexture(size, format="RGBA32UI"),
                           gpu.types.GPUTexture(size, format="RGBA32F"))
            self._capacity = capacity
        return self._nodes


def influence_boxes(boxes, scale):
    """
    Boxes (Å, (k, 2, 3)) of blocks of spheres grown to hold their spheres of influence
    (`scale` times their radii). A sphere inside a box has a radius of at most half the box's
    smallest side, so growing by ``(scale - 1)`` times that half never leaves one out.
    """
    margin = (scale - 1) * (boxes[:, 1] - boxes[:, 0]).min(axis=1) / 2
    return np.stack([boxes[:, 0] - margin[:, None], boxes[:, 1] + margin[:, None]], axis=1)


def capacity_limit(gpu_budgets_mb):
    """Most entries the lists may hold: :data:`BUDGET_SHARE` of the surface items' GPU
    budgets (MB), at least one entry."""
    return max(int(BUDGET_SHARE * sum(gpu_budgets_mb) * 1e6 // ENTRY_BYTES), 1)


def _power_of_two_above(n):
    return 1 << int(n).bit_length()

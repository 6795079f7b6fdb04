"""
The Gaussian surface pass (Bruckner 2019, thesis 4.3): the second render style, for items
whose style is SURFACE. It runs after the impostor pass, whose spheres it needs twice: their
depth culls what cannot be seen, and where no surface is found their pixels stay.

1. Lists: every point of a surface item is drawn again as its sphere of influence
   (:func:`~...core.surface.influence_radius`, N = ``INFLUENCE_N`` read each frame) without
   depth writes, the strip's nearest
   depth tested early against the spheres; each fragment pushes an entry on its pixel's
   linked list (head and counter images with atomics, entries in two images used as arrays).
   With occlusion culling, points whose spheres of influence lie behind the spheres over all
   of their screen rectangle (tested in the vertex stage against the spheres' depth reduced
   on the GPU to a maximum-depth pyramid) are not drawn at all: they would push nothing.
2. Surface: one full-screen pass sorts each pixel's entries, marches the density through
   their spheres of influence and writes colour, normal and depth of the first crossing into
   the frame's targets, so composite, Z pass and depth test work as for spheres.

Capacity never fails silently: the counter counts every entry, stored or not. A frame whose
entries do not fit is built again with storage grown to fit, up to a quarter of the surface
items' GPU budget; past that, the entries that did not fit are left out (the surface then
lies between the spheres and the full surface) and ``surface_overflow`` says how many.

That count is the one read of a frame that waits for the GPU before its last draw (a
``gpu_wait``): the trace must not start on lists that overflowed, and without indirect
draws or storage the GPU could grow, only the CPU can build them again. The longest list
comes back in the same read (the counter image's second texel).
"""

import numpy as np

from ...core import surface as model
from ...core.styles import STYLES
from .. import shaders
from ..gpu_clock import CLOCK
from .points import Bindings, RunDraws, reduce_depth

__all__ = ["SurfacePass", "ENTRY_BYTES", "INITIAL_CAPACITY"]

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

    def run(self, frame):
        groups = [group for group in frame.groups if group.plan.item.style == self.style]
        runs = [run for run in frame.draws.runs
                if frame.groups[run.plan].plan.item.style == self.style]
        if not groups:
            return
        limit = capacity_limit([group.plan.item.gpu_budget_mb for group in groups])
        capacity = min(max(self._capacity, INITIAL_CAPACITY), limit)
        # what hides a sphere of influence: the spheres drawn (on the GPU, not read back)
        spheres = reduce_depth(frame, Bindings())
        while True:
            entries, longest = self._build_lists(frame, runs, capacity, spheres)
            if entries <= capacity or capacity >= limit:
                break
            capacity = min(_power_of_two_above(entries), limit)  # again, with room for all
        stats = frame.stats
        stats.surface_entries = entries
        stats.surface_capacity = capacity
        stats.surface_overflow = max(entries - capacity, 0)
        stats.surface_max_list = longest
        lists = np.zeros(len(frame.draws.copies), bool)
        for index, group in enumerate(frame.groups):
            if group.plan.item.style == self.style:
                base = frame.draws.copy_base[index]
                lists[base:base + len(group.stats)] = True
        frame.tables.lists = lists
        self._trace(frame)

    def _build_lists(self, frame, runs, capacity, spheres):
        """Clear the lists and push the entries of every run of a surface item; the entries
        counted (stored or not) and the longest list. `spheres` is the pyramid of the
        spheres' depth (:func:`~.points.reduce_depth`)."""
        import gpu

        links, centres = self._storage(capacity)
        heads = frame.targets.texture("surface_heads", (frame.width, frame.height), "R32UI")
        counts = frame.targets.texture("surface_counts", (frame.width, frame.height), "R32UI")
        with CLOCK.call():
            for image in (heads, counts, self._counter, frame.tables.surface_culled):
                image.clear(format="UINT", value=(0,))
        # something must be written, or Blender turns on rasterizer discard and the
        # fragments never run: a scratch target beside the spheres' depth
        scratch = frame.targets.texture("surface_scratch", (frame.width, frame.height), "R8")
        framebuffer = gpu.types.GPUFrameBuffer(depth_slot=frame.targets["depth"],
                                               color_slots=(scratch,))
        program = shaders.program(shaders.SURFACE_LISTS)
        with framebuffer.bind():
            gpu.state.viewport_set(0, 0, frame.width, frame.height)
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(False)
            gpu.state.blend_set("NONE")
            gpu.state.program_point_size_set(True)  # (for the sprites)
            program.bind()
            for name, image in (("heads", heads), ("counter", self._counter),
                                ("counts", counts), ("nodeLinks", links),
                                ("nodeCentres", centres)):
                program.image(name, image)
            program.uniform_int("uCapacity", capacity)
            draws = RunDraws(program, frame, frame.tables.surface_culled)
            draws.bind_pyramid(spheres)
            for run in runs:
                item = frame.groups[run.plan].plan.item
                # a point's influence sphere in its radii, as the frame's nearest depth
                # counts it; points whose spheres of influence lie behind the spheres over
                # all they cover would push nothing (the early depth test rejects each of
                # their fragments): with occlusion culling they are skipped
                reach = STYLES[self.style].reach_in_radii(item)
                program.uniform_float("uInfluenceScale", reach)
                program.uniform_float("uSharpness", float(item.sharpness))
                draws.set_tests(cull=item.occlusion, points=item.occlusion)
                draws.draw(run, reach=reach)
            gpu.state.depth_test_set("NONE")
            gpu.state.program_point_size_set(False)
        with CLOCK.call():
            gpu.compute.dispatch(shaders.program(shaders.BARRIER), 1, 1, 1)
        with CLOCK.readback():
            entries, longest = np.asarray(self._counter.read()).ravel()[:2]
        return int(entries), int(longest)

    def _trace(self, frame):
        """The surface of every pixel's list into the frame's targets."""
        import gpu

        links, centres = self._nodes
        program = shaders.program(shaders.SURFACE)
        frame_data = frame.frame_data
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

        if self._counter is None:  # the entries pushed, and the longest list
            self._counter = gpu.types.GPUTexture((2, 1), format="R32UI")
        if capacity != self._capacity or self._nodes is None:
            size = (shaders.SURFACE_NODE_WIDTH,
                    -(-(capacity + 1) // shaders.SURFACE_NODE_WIDTH))
            self._nodes = (gpu.types.GPUTexture(size, format="RGBA32UI"),
                           gpu.types.GPUTexture(size, format="RGBA32F"))
            self._capacity = capacity
        return self._nodes


def capacity_limit(gpu_budgets_mb):
    """Most entries the lists may hold: :data:`BUDGET_SHARE` of the surface items' GPU
    budgets (MB), at least one entry."""
    return max(int(BUDGET_SHARE * sum(gpu_budgets_mb) * 1e6 // ENTRY_BYTES), 1)


def _power_of_two_above(n):
    return 1 << int(n).bit_length()

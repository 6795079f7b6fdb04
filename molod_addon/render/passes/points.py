"""
What the passes that draw points share (the impostor pass and the surface's lists): drawing
the runs of a frame's :class:`~...core.frame.FrameDraws` with a program of the impostor
vertex stage, the maximum-depth pyramid of the depth drawn so far, and the page test of
occlusion culling (:mod:`...core.occlusion`). The pyramid and the page test stay on the GPU:
nothing here reads back.
"""

from ...core.blocks import BLOCK_PAGES
from ...core.frame import OVERVIEW, WHOLE
from ...core.occlusion import DEPTH_TEXEL, PYRAMID_FACTOR, PYRAMID_LEVELS
from .. import shaders
from ..gpu_clock import CLOCK
from ..uniforms import FRAME_DATA

__all__ = ["RunDraws", "reduce_depth", "test_pages", "MAX_INSTANCES"]

#: Most points one draw call draws (gpu_InstanceIndex is a 32-bit int).
MAX_INSTANCES = 1 << 30


class RunDraws:
    """
    The draws of runs with a bound program of the impostor vertex stage (the impostor
    pass's, or the surface lists'): sets the frame's tables and data, then per run the
    textures of its slot (or of the overview) and its group's tables, and draws every point
    of its records in one instanced draw. Textures, images and uniform buffers are bound to
    units that other programs rebind: :meth:`begin` binds them again. An integer uniform
    keeps its value in its program (it is the program's state, not a unit's): it is set only
    when it changes.

    Parameters
    ----------
    program : GPUShader
        Bound.
    frame : FrameContext
    culled : GPUTexture
        The counters the points culled are counted in (:class:`~..tables.FrameTables`).

    Attributes
    ----------
    calls : int
        Draws issued.
    """

    def __init__(self, program, frame, culled):
        self.program, self.frame, self._culled = program, frame, culled
        self.frame_data = frame.frame_data.copy()  # (its DISTANCE members change per run)
        self.calls = 0
        self._pyramid = None
        self.program, self._ints = None, {}
        self.begin(program)

    def _int(self, name, value):
        """Set the integer uniform `name` of the bound program where it changes."""
        if self._ints.get(name) != value:
            self.program.uniform_int(name, value)
            self._ints[name] = value

    def begin(self, program):
        """Bind the frame's tables, data and pyramid to `program` (bound) again."""
        if program is not self.program:
            self._ints = {}
        self.program = program
        frame, tables = self.frame, self.frame.tables
        self._ubo = frame.resources.uniform_buffer("frame", self.frame_data)
        program.uniform_block("frame", self._ubo)
        program.uniform_sampler("tRecords", tables.records)
        program.uniform_sampler("tCopies", tables.copies)
        program.uniform_sampler("tFlags", tables.flags)
        for level, texture in enumerate(self._pyramid or (tables.records,) * PYRAMID_LEVELS):
            program.uniform_sampler(f"tPyramid{level}", texture)  # (unread without it)
        program.image("counters", self._culled)
        self._int("uLevels", frame.draws.levels)
        self._int("uCounterOffset", 0)
        self.set_tests(cull=False)
        self._group = None

    def bind_pyramid(self, pyramid):
        """The pyramid the points are tested against (:func:`reduce_depth`)."""
        self._pyramid = pyramid
        for level, texture in enumerate(pyramid):
            self.program.uniform_sampler(f"tPyramid{level}", texture)

    def set_tests(self, cull, pages=False, points=False):
        """Cull points off the screen and beyond the far plane (`cull`), those of pages the
        page test hid (`pages`), and those behind the pyramid (`points`)."""
        self._int("uCull", int(cull))
        self._int("uTestPages", int(pages))
        self._int("uTestPoints", int(points))

    def draw(self, run, slice=0, slices=1):
        """The points of slice `slice` of `slices` of each page of `run`'s records (a
        :class:`~...core.frame.Run`): with one slice, every point."""
        group = self.frame.groups[run.plan]
        if group is not self._group:
            self._bind_group(group)
        if run.slot == OVERVIEW:
            overview = group.pages.overview
            # the coarsest level has no parents: it stands in for its own
            self._int("uTexWidth", overview.width)
            _bind_textures(self.program, overview.points, overview.points, overview.colours,
                           overview.colours)
            points, ordered, parents = 1, False, 1
        else:
            gpu_page = (group.pages.wholes[WHOLE - run.slot] if run.slot <= WHOLE
                        else group.pages.slots[run.slot])
            self._int("uTexWidth", gpu_page.width)
            _bind_textures(self.program, gpu_page.points, gpu_page.parents, gpu_page.colours,
                           gpu_page.parent_colours)
            self.program.uniform_sampler("tOrder", gpu_page.order)
            points, ordered, parents = gpu_page.count, True, gpu_page.parent_count
        count = -(-points // slices)  # points of a slice
        if count * slice >= points:
            return  # (a page of one point has one slice)
        self._int("uPoints", points)
        self._int("uParentPoints", parents)
        self._int("uSlice", slice)
        self._int("uOrdered", int(ordered))
        self._int("uOverview", int(run.slot == OVERVIEW))
        self._int("uLevel", run.level)
        self._int("uBlockPages", run.block_pages)
        lod = group.plan.item.lod
        if lod.mode == "DISTANCE":  # how many levels above the basic level the run holds
            FRAME_DATA.set(self.frame_data, "level_offset", run.level - lod.basic_level)
            with CLOCK.call():
                self._ubo.update(self.frame_data)
        per_record = count * max(run.block_pages, 1)  # points of a record's slice
        per_draw = max(1, MAX_INSTANCES // max(per_record, 1))
        self._int("uCount", count)
        for start in range(run.first, run.first + run.n, per_draw):
            self._int("uRecordOffset", start)
            with CLOCK.call():
                self.frame.resources.corner_quad.draw_instanced(
                    self.program, instance_start=0,
                    instance_count=min(per_draw, run.first + run.n - start) * per_record)
            self.calls += 1

    def _bind_group(self, group):
        self._group = group
        lod = group.plan.item.lod
        self.program.uniform_sampler("tInstances", group.pages.instances)
        self.program.uniform_sampler("tStored", group.pages.stored)
        self.program.uniform_sampler("tBlocks", group.pages.block_table(group.plan.blocks))
        self._int("uBlendByDistance", int(lod.mode == "DISTANCE"))
        if lod.mode == "DISTANCE":
            FRAME_DATA.set(self.frame_data, "distance_band", _distance_band(lod))


def reduce_depth(frame):
    """
    The farthest depth drawn so far, reduced on the GPU to the levels of the pyramid that
    occlusion culling tests against (:class:`~...core.occlusion.DepthPyramid`): the finest
    over every DEPTH_TEXEL² pixels, each next over every PYRAMID_FACTOR² texels of the one
    before. Nothing is read back. Leaves its own GPU state.

    Returns
    -------
    tuple of GPUTexture
        The levels, finest first: R32F frame targets.
    """
    import gpu

    program = shaders.program(shaders.DEPTH_REDUCE)
    gpu.state.depth_test_set("NONE")
    gpu.state.depth_mask_set(False)
    gpu.state.blend_set("NONE")
    source, size, factor, levels = frame.targets["depth"], (frame.width, frame.height), \
        DEPTH_TEXEL, []
    for level in range(PYRAMID_LEVELS):
        size = (-(-size[0] // factor), -(-size[1] // factor))
        target = frame.targets.texture(f"pyramid_{level}", size, "R32F")
        with _frame_buffer(frame, target).bind():
            gpu.state.viewport_set(0, 0, *size)
            program.bind()
            program.uniform_sampler("tDepth", source)
            program.uniform_int("uFactor", factor)
            with CLOCK.call():
                frame.resources.fullscreen_triangle.draw(program)
        levels.append(target)
        source, factor = target, PYRAMID_FACTOR
    return tuple(levels)


def test_pages(frame, pyramid, runs):
    """
    The page test of the records of `runs` (those of one band) against the pyramid of the
    bands before it: each record's flag (:attr:`~..tables.FrameTables.flags`), one for each
    page of a block's, says whether its page's box may show. One draw of points per group's
    runs (whose records follow each other). Leaves its own GPU state.
    """
    import gpu

    tables = frame.tables
    flags = tables.flags
    program = shaders.program(shaders.PAGE_TEST)
    gpu.state.depth_test_set("NONE")
    gpu.state.depth_mask_set(False)
    gpu.state.blend_set("NONE")
    gpu.state.program_point_size_set(True)
    with _frame_buffer(frame, flags).bind():
        gpu.state.viewport_set(0, 0, flags.width, flags.height)
        program.bind()
        program.uniform_block("frame", frame.resources.uniform_buffer("frame",
                                                                      frame.frame_data))
        program.uniform_sampler("tRecords", tables.records)
        program.uniform_sampler("tCopies", tables.copies)
        for level, texture in enumerate(pyramid):
            program.uniform_sampler(f"tPyramid{level}", texture)
        program.uniform_int("uFlagsSize", (flags.width, flags.height))
        for plan in sorted({run.plan for run in runs}):
            mine = [run for run in runs if run.plan == plan]
            group = frame.groups[plan]
            program.uniform_sampler("tInstances", group.pages.instances)
            program.uniform_sampler("tStored", group.pages.stored)
            program.uniform_sampler("tBlocks", group.pages.block_table(group.plan.blocks))
            # a point per page of a block's record (the plan's records may be blocks')
            pages = BLOCK_PAGES if group.plan.blocks is not None else 1
            program.uniform_int("uBlockPages", pages if pages > 1 else 0)
            first = mine[0].first
            program.uniform_int("uRecordOffset", first)
            with CLOCK.call():
                frame.resources.single_point.draw_instanced(
                    program, instance_start=0,
                    instance_count=(mine[-1].first + mine[-1].n - first) * pages)
    gpu.state.program_point_size_set(False)


def _frame_buffer(frame, texture):
    """A frame buffer drawing into `texture` (one per frame and texture: one kept from an
    earlier render drew nothing, bpy 5.0 wheel, whose render engine draws each render in a
    new GPU context)."""
    import gpu

    buffers = frame.frame_buffers
    key = id(texture)
    if key not in buffers:
        buffers[key] = (texture, gpu.types.GPUFrameBuffer(color_slots=(texture,)))
    return buffers[key][1]


def _distance_band(lod):
    """DISTANCE mode's band: where blending starts and how wide it is, Å."""
    tolerance = max(lod.distance_tolerance, 1e-6)
    return (lod.distance_threshold - tolerance, 2 * tolerance)


def _bind_textures(program, points, parents, colours, parent_colours):
    program.uniform_sampler("tPoints", points)
    program.uniform_sampler("tParents", parents)
    program.uniform_sampler("tColors", colours)
    program.uniform_sampler("tParentColors", parent_colours)

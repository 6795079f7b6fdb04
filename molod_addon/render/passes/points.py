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
from ...core.sprites import sprite_limit
from .. import shaders
from ..context import SPRITE_BATCH
from ..gpu_clock import CLOCK
from ..uniforms import FRAME_DATA

__all__ = ["Bindings", "RunDraws", "reduce_depth", "test_pages", "MAX_INSTANCES"]

#: Most points one draw call draws (gpu_InstanceIndex is a 32-bit int).
MAX_INSTANCES = 1 << 30


class Bindings:
    """
    What the GPU context holds bound during one pass that draws points: the texture of each
    sampler, the uniform buffer of each block and the texture of each image, so that each is
    bound only where it changes. A binding is the context's state, not a program's, and the
    programs of the pass (the impostor or surface lists' vertex stage, the page test, the
    depth reduction) give each name one slot and each slot one name (``shaders``: the
    table samplers' slots are shared and the reduction's is its own; a test checks this),
    so that what one program bound is there for the next.

    A pass makes its own: the passes before it bind what they need, unseen by it.
    """

    __slots__ = ("_bound",)

    def __init__(self):
        self._bound = {}

    def sampler(self, program, name, texture):
        if self._bound.get(name) is not texture:
            program.uniform_sampler(name, texture)
            self._bound[name] = texture

    def block(self, program, name, buffer):
        if self._bound.get(("block", name)) is not buffer:
            program.uniform_block(name, buffer)
            self._bound[("block", name)] = buffer

    def image(self, program, name, texture):
        if self._bound.get(("image", name)) is not texture:
            program.image(name, texture)
            self._bound[("image", name)] = texture


class RunDraws:
    """
    The draws of runs with a bound program of the impostor vertex stage (the impostor
    pass's, or the surface lists'): sets the frame's tables and data, then per run the
    textures of its slot (or of the overview) and its group's tables, and draws every point
    of its records in one draw: of point sprites where its points allow them
    (:mod:`...core.sprites`), else of an instanced quad each. Textures, images and the
    uniform buffer are bound through :attr:`bindings`, only where they change, and so are
    the page test's and the depth reduction's in the same pass. An integer uniform keeps its
    value in its program (it is the program's state, not the context's): it is set only when
    it changes.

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
    sprite_calls : int
        Those of point sprites.
    bindings : Bindings
        What the pass holds bound.
    ubo : GPUUniformBuf
        The frame's uniform block as the runs read it (the page test reads it too).
    """

    def __init__(self, program, frame, culled):
        self.frame, self._culled = frame, culled
        self.frame_data = frame.frame_data.copy()  # (its DISTANCE members change per run)
        self.ubo = frame.resources.uniform_buffer("frame", self.frame_data)
        self.bindings = Bindings()
        self.calls = 0
        self.sprite_calls = 0
        self._sprite_limit = sprite_limit(frame.projection, frame.width, frame.height)
        self._pyramid = None
        self.program, self._ints = None, {}
        self.begin(program)

    def _int(self, name, value):
        """Set the integer uniform `name` of the bound program where it changes."""
        if self._ints.get(name) != value:
            self.program.uniform_int(name, value)
            self._ints[name] = value

    def begin(self, program):
        """Bind the frame's tables, data and pyramid to `program` (bound), where another
        program of the pass bound something else."""
        if program is not self.program:
            self._ints = {}
        self.program = program
        frame, tables, bind = self.frame, self.frame.tables, self.bindings
        bind.block(program, "frame", self.ubo)
        bind.sampler(program, "tRecords", tables.records)
        bind.sampler(program, "tCopies", tables.copies)
        bind.sampler(program, "tFlags", tables.flags)
        for level, texture in enumerate(self._pyramid or (tables.records,) * PYRAMID_LEVELS):
            bind.sampler(program, f"tPyramid{level}", texture)  # (unread without it)
        bind.image(program, "counters", self._culled)
        self._int("uLevels", frame.draws.levels)
        self._int("uCounterOffset", 0)
        self.set_tests(cull=False)

    def bind_pyramid(self, pyramid):
        """The pyramid the points are tested against (:func:`reduce_depth`)."""
        self._pyramid = pyramid
        for level, texture in enumerate(pyramid):
            self.bindings.sampler(self.program, f"tPyramid{level}", texture)

    def set_tests(self, cull, pages=False, points=False):
        """Cull points off the screen and beyond the far plane (`cull`), those of pages the
        page test hid (`pages`), and those behind the pyramid (`points`)."""
        self._int("uCull", int(cull))
        self._int("uTestPages", int(pages))
        self._int("uTestPoints", int(points))

    def draw(self, run, slice=0, slices=1, reach=1.0):
        """The points of slice `slice` of `slices` of each page of `run`'s records (a
        :class:`~...core.frame.Run`): with one slice, every point; each drawn `reach` times
        its radius (the surface's spheres of influence)."""
        group = self.frame.groups[run.plan]
        self._bind_group(group)
        bind, program = self.bindings, self.program
        if run.slot == OVERVIEW:
            overview = group.pages.overview
            # the coarsest level has no parents: it stands in for its own
            self._int("uTexWidth", overview.width)
            _bind_textures(bind, program, overview.points, overview.points, overview.colours,
                           overview.colours)
            points, ordered, parents, largest = 1, False, 1, overview.largest_radius
        else:
            gpu_page = (group.pages.wholes[WHOLE - run.slot] if run.slot <= WHOLE
                        else group.pages.slots[run.slot])
            self._int("uTexWidth", gpu_page.width)
            _bind_textures(bind, program, gpu_page.points, gpu_page.parents,
                           gpu_page.colours, gpu_page.parent_colours)
            bind.sampler(program, "tOrder", gpu_page.order)
            points, ordered, parents = gpu_page.count, True, gpu_page.parent_count
            largest = gpu_page.largest_radius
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
                self.ubo.update(self.frame_data)
        sprites = largest * reach * run.sprite_scale <= self._sprite_limit
        self._int("uSprites", int(sprites))
        per_record = count * max(run.block_pages, 1)  # points of a record's slice
        per_draw = max(1, (SPRITE_BATCH if sprites else MAX_INSTANCES) // max(per_record, 1))
        self._int("uCount", count)
        for start in range(run.first, run.first + run.n, per_draw):
            self._int("uRecordOffset", start)
            drawn = min(per_draw, run.first + run.n - start) * per_record
            with CLOCK.call():
                if sprites:
                    self.frame.resources.sprite_points(drawn).draw_range(
                        self.program, elem_start=0, elem_count=drawn)
                else:
                    self.frame.resources.corner_quad.draw_instanced(
                        self.program, instance_start=0, instance_count=drawn)
            self.calls += 1
            self.sprite_calls += int(sprites)

    def _bind_group(self, group):
        lod = group.plan.item.lod
        _bind_tables(self.bindings, self.program, group)  # (the page test binds its own)
        self._int("uBlendByDistance", int(lod.mode == "DISTANCE"))
        if lod.mode == "DISTANCE":
            FRAME_DATA.set(self.frame_data, "distance_band", _distance_band(lod))


def reduce_depth(frame, bindings):
    """
    The farthest depth drawn so far, reduced on the GPU to the levels of the pyramid that
    occlusion culling tests against (:class:`~...core.occlusion.DepthPyramid`): the finest
    over every DEPTH_TEXEL² pixels, each next over every PYRAMID_FACTOR² texels of the one
    before. Nothing is read back. Leaves its own GPU state; binds through `bindings` (a
    :class:`Bindings`).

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
    program.bind()
    source = frame.targets["depth"]
    levels = _pyramid_levels(frame)
    for (target, frame_buffer, size), factor in zip(
            levels, (DEPTH_TEXEL,) + (PYRAMID_FACTOR,) * (PYRAMID_LEVELS - 1)):
        with frame_buffer.bind():
            gpu.state.viewport_set(0, 0, *size)
            bindings.sampler(program, "tDepth", source)
            program.uniform_int("uFactor", factor)
            with CLOCK.call():
                frame.resources.fullscreen_triangle.draw(program)
        source = target
    return tuple(target for target, _, _ in levels)


def _pyramid_levels(frame):
    """The pyramid's targets, each with its frame buffer and size (made on the frame's first
    reduction)."""
    if frame.pyramid is None:
        size, factor, levels = (frame.width, frame.height), DEPTH_TEXEL, []
        for level in range(PYRAMID_LEVELS):
            size = (-(-size[0] // factor), -(-size[1] // factor))
            target = frame.targets.texture(f"pyramid_{level}", size, "R32F")
            levels.append((target, _frame_buffer(frame, target), size))
            factor = PYRAMID_FACTOR
        frame.pyramid = tuple(levels)
    return frame.pyramid


def test_pages(frame, pyramid, runs, draws):
    """
    The page test of the records of `runs` (those of one band) against the pyramid of the
    bands before it: each record's flag (:attr:`~..tables.FrameTables.flags`), one for each
    page of a block's, says whether its page's box may show. One draw of points per group's
    runs (whose records follow each other). Leaves its own GPU state; binds through the
    :class:`RunDraws` `draws` of the pass, and reads its uniform block.
    """
    import gpu

    tables, bind = frame.tables, draws.bindings
    flags = tables.flags
    program = shaders.program(shaders.PAGE_TEST)
    gpu.state.depth_test_set("NONE")
    gpu.state.depth_mask_set(False)
    gpu.state.blend_set("NONE")
    gpu.state.program_point_size_set(True)
    with _frame_buffer(frame, flags).bind():
        gpu.state.viewport_set(0, 0, flags.width, flags.height)
        program.bind()
        bind.block(program, "frame", draws.ubo)
        bind.sampler(program, "tRecords", tables.records)
        bind.sampler(program, "tCopies", tables.copies)
        for level, texture in enumerate(pyramid):
            bind.sampler(program, f"tPyramid{level}", texture)
        program.uniform_int("uFlagsSize", (flags.width, flags.height))
        for plan in sorted({run.plan for run in runs}):
            mine = [run for run in runs if run.plan == plan]
            group = frame.groups[plan]
            _bind_tables(bind, program, group)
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


def _bind_textures(bindings, program, points, parents, colours, parent_colours):
    bindings.sampler(program, "tPoints", points)
    bindings.sampler(program, "tParents", parents)
    bindings.sampler(program, "tColors", colours)
    bindings.sampler(program, "tParentColors", parent_colours)


def _bind_tables(bindings, program, group):
    """A group's tables: its data set's instances, stored pages and blocks."""
    bindings.sampler(program, "tInstances", group.pages.instances)
    bindings.sampler(program, "tStored", group.pages.stored)
    bindings.sampler(program, "tBlocks", group.pages.block_table(group.plan.blocks))

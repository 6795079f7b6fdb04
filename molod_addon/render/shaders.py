"""
The GPU programs: each declared once as a :class:`ProgramSpec` (the single source of truth of
its interface), built from the GLSL files in ``shaders/`` through ``GPUShaderCreateInfo``, and
compiled once per session. Compiled programs are kept for the life of the session: freeing a
bound shader makes Blender reuse its program for the next one.

A stage is a list of files, concatenated: helpers shared by several programs live in
``shaders/lib/`` and are listed before the stage's own file. Uniform blocks are declared in
:mod:`.uniforms`, which writes their GLSL structs.
"""

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..core._preprocess import RADIUS_MAX, RADIUS_MIN
from ..core.effects import AO_SAMPLES
from ..core.blocks import BLOCK_PAGES, BLOCK_TEXELS
from ..core.frame import COPY_TEXELS, INSTANCE_TEXELS, RECORD_TEXELS, STORED_TEXELS
from ..core.occlusion import (DEPTH_MARGIN, DEPTH_TEXEL, PAGE_SPAN, POINT_SPAN,
                              PYRAMID_FACTOR, PYRAMID_LEVELS)
from ..core.shading import shading_defines
from .pages import TABLE_WIDTH
from .tables import COUNTER_LANES
from .uniforms import FRAME_DATA

__all__ = ["ProgramSpec", "IMPOSTOR", "SURFACE_LISTS", "SURFACE", "BARRIER", "BOX",
           "COMPOSITE", "DEPTH_REDUCE", "PAGE_TEST", "DEPTH_OF_FIELD", "COPY",
           "AMBIENT_OCCLUSION", "AO_BLUR", "EDGES", "program", "release", "SHADER_DIR",
           "SURFACE_NODE_WIDTH", "SURFACE_MAX_LIST", "AO_BLUR_RADIUS"]

SHADER_DIR = Path(__file__).resolve().parents[2] / "shaders"


@dataclass(frozen=True)
class ProgramSpec:
    name: str
    vertex: tuple = ()               # GLSL files in shaders/, concatenated
    fragment: tuple = ()
    compute: tuple = ()              # a compute program instead of vertex + fragment
    vertex_in: tuple = ()            # (slot, type, name)
    interface: tuple = ()            # (qualifier, type, name), qualifier "flat" or "smooth"
    samplers: tuple = ()             # (slot, type, name)
    uniform_buffers: tuple = ()      # (slot, UniformBlock, name)
    push_constants: tuple = ()       # (type, name)
    fragment_out: tuple = ()         # (slot, type, name)
    images: tuple = ()               # (slot, format, type, name, qualifiers)
    defines: dict = field(default_factory=dict)
    writes_depth: bool = False


_GBUFFER_OUT = ((0, "VEC4", "outColor"), (1, "VEC4", "outNormal"))
#: The vertex stage and interface of a program drawn as one full-screen triangle
#: (:attr:`~.context.FrameResources.fullscreen_triangle`).
_FULLSCREEN = dict(vertex=("fullscreen.vert.glsl",), vertex_in=((0, "VEC2", "aPosition"),),
                   interface=(("smooth", "VEC2", "vUv"),))
#: What the programs that read a frame's tables (lib/records.glsl) and test occlusion
#: (lib/occlusion.glsl) are told of their layout and of the test, from the constants of
#: core/frame.py, core/occlusion.py and the tables.
_TABLE_DEFINES = {
    "TABLE_WIDTH": str(TABLE_WIDTH), "RECORD_TEXELS": str(RECORD_TEXELS),
    "COPY_TEXELS": str(COPY_TEXELS), "INSTANCE_TEXELS": str(INSTANCE_TEXELS),
    "STORED_TEXELS": str(STORED_TEXELS), "BLOCK_TEXELS": str(BLOCK_TEXELS),
    "FLAG_PAGES": str(BLOCK_PAGES),
    "DEPTH_TEXEL": str(DEPTH_TEXEL),
    "PYRAMID_FACTOR": str(PYRAMID_FACTOR), "POINT_SPAN": str(POINT_SPAN),
    "PAGE_SPAN": str(PAGE_SPAN), "DEPTH_MARGIN": f"{DEPTH_MARGIN:.9g}",
    "COUNTER_LANES": str(COUNTER_LANES)}
#: The tables of a frame (:class:`~.tables.FrameTables`) and of a group's data set
#: (:class:`~.pages.ResidentPages`: instances, stored pages, blocks), and the pyramid, as the
#: vertex stages sample them.
_TABLE_SAMPLERS = ((4, "FLOAT_2D", "tRecords"), (5, "FLOAT_2D", "tCopies"),
                   (6, "FLOAT_2D", "tInstances"), (7, "FLOAT_2D", "tStored")) + tuple(
    (8 + level, "FLOAT_2D", f"tPyramid{level}") for level in range(PYRAMID_LEVELS)) + (
    (13, "FLOAT_2D", "tBlocks"),)
#: The counters of the points culled (:attr:`~.tables.FrameTables.culled`).
_COUNTERS = ("R32UI", "UINT_2D_ATOMIC", "counters", ("READ", "WRITE"))

IMPOSTOR = ProgramSpec(
    name="impostor",
    vertex=("lib/points.glsl", "lib/records.glsl", "lib/occlusion.glsl", "impostor.vert.glsl"),
    fragment=("lib/shading.glsl", "impostor.frag.glsl"),
    vertex_in=((0, "VEC2", "aCorner"),),
    interface=(("flat", "VEC3", "vCentre"), ("flat", "FLOAT", "vRadius"),
               ("flat", "VEC4", "vColor"), ("flat", "FLOAT", "vAtomRadius")),
    samplers=((0, "FLOAT_2D", "tPoints"), (1, "FLOAT_2D", "tParents"),
              (2, "FLOAT_2D", "tColors"), (3, "FLOAT_2D", "tParentColors"))
    + _TABLE_SAMPLERS + ((11, "FLOAT_2D", "tFlags"), (12, "FLOAT_2D", "tOrder")),
    uniform_buffers=((0, FRAME_DATA, "frame"),),
    push_constants=(("INT", "uTexWidth"), ("INT", "uBlendByDistance"), ("INT", "uCount"),
                    ("INT", "uPoints"), ("INT", "uSlice"), ("INT", "uOrdered"),
                    ("INT", "uRecordOffset"), ("INT", "uCull"), ("INT", "uTestPages"),
                    ("INT", "uTestPoints"), ("INT", "uLevel"), ("INT", "uLevels"),
                    ("INT", "uCounterOffset"), ("INT", "uBlockPages"), ("INT", "uOverview"),
                    ("INT", "uParentPoints"), ("INT", "uSprites")),
    images=((0,) + _COUNTERS,),
    fragment_out=_GBUFFER_OUT,
    # the radius code of preprocess.pointcode, so that the shader decodes what was encoded
    defines={"RADIUS_LOG_MIN": f"{math.log(RADIUS_MIN):.9g}",
             "RADIUS_LOG_STEP": f"{(math.log(RADIUS_MAX) - math.log(RADIUS_MIN)) / 65535:.9g}",
             **_TABLE_DEFINES, **shading_defines()},
    writes_depth=True,
)

PAGE_TEST = ProgramSpec(
    name="page_test",
    vertex=("lib/records.glsl", "lib/occlusion.glsl", "page_test.vert.glsl"),
    fragment=("page_test.frag.glsl",),
    vertex_in=((0, "VEC2", "aPosition"),),
    interface=(("flat", "FLOAT", "vFlag"),),
    samplers=_TABLE_SAMPLERS,
    uniform_buffers=((0, FRAME_DATA, "frame"),),
    push_constants=(("INT", "uRecordOffset"), ("IVEC2", "uFlagsSize"), ("INT", "uBlockPages")),
    fragment_out=((0, "VEC4", "outFlag"),),
    defines=_TABLE_DEFINES,
)

#: Entries per row of the surface's node images (their texel at index i is
#: (i % SURFACE_NODE_WIDTH, i // SURFACE_NODE_WIDTH)).
SURFACE_NODE_WIDTH = 4096
#: Entries of one pixel's list the surface pass traces (the nearest ones are kept).
SURFACE_MAX_LIST = 32

SURFACE_LISTS = replace(
    IMPOSTOR, name="surface_lists",
    fragment=("lib/shading.glsl", "surface_lists.frag.glsl"),
    interface=IMPOSTOR.interface + (("flat", "FLOAT", "vKernelRadius"),),
    push_constants=IMPOSTOR.push_constants + (("FLOAT", "uInfluenceScale"),
                                              ("FLOAT", "uSharpness"), ("INT", "uCapacity")),
    fragment_out=((0, "VEC4", "outScratch"),),
    images=((0, "R32UI", "UINT_2D_ATOMIC", "heads", ("READ", "WRITE")),
            (1, "R32UI", "UINT_2D_ATOMIC", "counter", ("READ", "WRITE")),
            (2, "R32UI", "UINT_2D_ATOMIC", "counts", ("READ", "WRITE")),
            (3, "RGBA32UI", "UINT_2D", "nodeLinks", ("WRITE",)),
            (4, "RGBA32F", "FLOAT_2D", "nodeCentres", ("WRITE",)), (5,) + _COUNTERS),
    defines=dict(IMPOSTOR.defines, SURFACE_LISTS="1", NODE_WIDTH=str(SURFACE_NODE_WIDTH)),
    writes_depth=False,
)

SURFACE = ProgramSpec(
    name="surface",
    fragment=("lib/shading.glsl", "surface.frag.glsl"),
    **_FULLSCREEN,
    uniform_buffers=((0, FRAME_DATA, "frame"),),
    push_constants=(("FLOAT", "uInfluenceN"), ("FLOAT", "uStep")),
    fragment_out=_GBUFFER_OUT,
    images=((0, "R32UI", "UINT_2D_ATOMIC", "heads", ("READ", "WRITE")),
            (1, "RGBA32UI", "UINT_2D", "nodeLinks", ("READ",)),
            (2, "RGBA32F", "FLOAT_2D", "nodeCentres", ("READ",))),
    defines={"NODE_WIDTH": str(SURFACE_NODE_WIDTH), "MAX_LIST": str(SURFACE_MAX_LIST),
             **shading_defines()},
    writes_depth=True,
)

#: Does nothing: dispatching it is how Blender issues a memory barrier between a pass that
#: writes images and the next one that reads them.
BARRIER = ProgramSpec(name="barrier", compute=("barrier.comp.glsl",))

BOX = ProgramSpec(
    name="box",
    vertex=("box.vert.glsl",),
    fragment=("box.frag.glsl",),
    vertex_in=((0, "VEC3", "aPosition"), (1, "VEC4", "aColor")),
    interface=(("smooth", "VEC4", "vColor"),),
    push_constants=(("MAT4", "uModelViewProjection"),),
    fragment_out=_GBUFFER_OUT,
)

COMPOSITE = ProgramSpec(
    name="composite",
    fragment=("lib/colour.glsl", "composite.frag.glsl"),
    **_FULLSCREEN,
    samplers=((0, "FLOAT_2D", "tColor"), (1, "FLOAT_2D", "tDepth")),
    push_constants=(("INT", "uOverlayTarget"), ("INT", "uSupersampling"), ("VEC2", "uDepthMap")),
    fragment_out=((0, "VEC4", "outColor"),),
    writes_depth=True,
)

DEPTH_REDUCE = ProgramSpec(
    name="depth_reduce",
    fragment=("depth_reduce.frag.glsl",),
    **_FULLSCREEN,
    # a slot of its own: the point passes' textures stay bound across a reduction
    # (passes.points.Bindings)
    samplers=((14, "FLOAT_2D", "tDepth"),),
    push_constants=(("INT", "uFactor"),),
    fragment_out=((0, "VEC4", "outDepth"),),
)

DEPTH_OF_FIELD = ProgramSpec(
    name="depth_of_field",
    fragment=("dof.frag.glsl",),
    **_FULLSCREEN,
    samplers=((0, "FLOAT_2D", "tColor"), (1, "FLOAT_2D", "tDepth")),
    push_constants=(("VEC2", "uDepthParams"), ("FLOAT", "uFocus"), ("FLOAT", "uCocScale"),
                    ("FLOAT", "uMaxCoc"), ("FLOAT", "uDepthTolerance")),
    fragment_out=((0, "VEC4", "outColor"),),
)

COPY = ProgramSpec(
    name="copy",
    fragment=("copy.frag.glsl",),
    **_FULLSCREEN,
    samplers=((0, "FLOAT_2D", "tColor"),),
    fragment_out=((0, "VEC4", "outColor"),),
)

#: Pixels each side of the obscurance's blur, in target pixels (the noise of its sampling
#: spiral is per target pixel).
AO_BLUR_RADIUS = 4

AMBIENT_OCCLUSION = ProgramSpec(
    name="ambient_occlusion",
    fragment=("lib/view.glsl", "ao.frag.glsl"),
    **_FULLSCREEN,
    samplers=((0, "FLOAT_2D", "tDepth"), (1, "FLOAT_2D", "tNormal")),
    push_constants=(("MAT4", "uInverseProjection"), ("FLOAT", "uRadius"),
                    ("FLOAT", "uIntensity"), ("FLOAT", "uPixelsPerUnit"),
                    ("FLOAT", "uMaxRadiusPixels"), ("INT", "uPerspective")),
    fragment_out=((0, "VEC4", "outAo"),),
    defines={"SAMPLES": str(AO_SAMPLES)},
)

AO_BLUR = ProgramSpec(
    name="ao_blur",
    fragment=("lib/view.glsl", "ao_blur.frag.glsl"),
    **_FULLSCREEN,
    samplers=((0, "FLOAT_2D", "tDepth"), (1, "FLOAT_2D", "tAo")),
    push_constants=(("MAT4", "uInverseProjection"), ("IVEC2", "uDirection"),
                    ("FLOAT", "uDepthTolerance")),
    fragment_out=((0, "VEC4", "outColor"),),
    defines={"BLUR_RADIUS": str(AO_BLUR_RADIUS)},
)

EDGES = ProgramSpec(
    name="edges",
    fragment=("lib/view.glsl", "edges.frag.glsl"),
    **_FULLSCREEN,
    samplers=((0, "FLOAT_2D", "tDepth"),),
    push_constants=(("MAT4", "uInverseProjection"), ("FLOAT", "uPixelsPerUnit"),
                    ("INT", "uPerspective"), ("FLOAT", "uDepthJump"), ("FLOAT", "uJumpPixels"),
                    ("FLOAT", "uOutlineWidth"), ("FLOAT", "uOutlineStrength"),
                    ("FLOAT", "uHaloWidth"), ("FLOAT", "uHaloStrength"),
                    ("FLOAT", "uDepthCue"), ("VEC2", "uCueDepths")),
    fragment_out=((0, "VEC4", "outColor"),),
)

_COMPILED = {}


def program(spec):
    """The compiled shader of `spec`, compiled on first use and kept for the session."""
    if spec.name not in _COMPILED:
        _COMPILED[spec.name] = _compile(spec)
    return _COMPILED[spec.name]


def release():
    """Free the compiled programs (when the extension is unregistered or a script ends);
    unbinding first keeps Blender from reusing a freed program."""
    if _COMPILED:
        import gpu

        gpu.shader.unbind()
        _COMPILED.clear()


def _source(names):
    return "\n".join((SHADER_DIR / name).read_text() for name in names)


def _compile(spec):
    import gpu

    info = gpu.types.GPUShaderCreateInfo()
    if spec.interface:
        interface = gpu.types.GPUStageInterfaceInfo(f"{spec.name}_interface")
        for qualifier, kind, name in spec.interface:
            getattr(interface, qualifier)(kind, name)
        info.vertex_out(interface)
    for slot, kind, name in spec.vertex_in:
        info.vertex_in(slot, kind, name)
    for slot, kind, name in spec.samplers:
        info.sampler(slot, kind, name)
    if spec.uniform_buffers:
        info.typedef_source("\n".join(block.glsl() for _, block, _ in spec.uniform_buffers))
    for slot, block, name in spec.uniform_buffers:
        info.uniform_buf(slot, block.struct, name)
    for kind, name in spec.push_constants:
        info.push_constant(kind, name)
    for slot, kind, name in spec.fragment_out:
        info.fragment_out(slot, kind, name)
    for slot, format, kind, name, qualifiers in spec.images:
        info.image(slot, format, kind, name, qualifiers=set(qualifiers))
    for name, value in spec.defines.items():
        info.define(name, value)
    if spec.writes_depth and hasattr(info, "depth_write"):  # Blender 4.2 has no depth_write
        info.depth_write("ANY")
    if spec.compute:
        info.local_group_size(1, 1, 1)
        info.compute_source(_source(spec.compute))
    else:
        info.vertex_source(_source(spec.vertex))
        info.fragment_source(_source(spec.fragment))
    try:
        return gpu.shader.create_from_info(info)
    except Exception as error:
        raise RuntimeError(
            f"molod: shader '{spec.name}' did not compile (the GLSL log is on stderr): {error}"
        ) from None

"""
The edges pass: outlines at depth jumps, halos behind silhouettes and the depth cue
(:class:`~...core.effects.Edges`, ``shaders/edges.frag.glsl``), multiplied into the colour.
Runs when the frame asks for them.
"""

from ...core.effects import drawn_depth_range
from .. import shaders
from .screen import draw_over, set_view_uniforms

__all__ = ["EdgesPass"]


class EdgesPass:
    reads = ("depth",)
    writes = ("colour",)

    def run(self, frame):
        edges = frame.edges
        if edges is None or not (edges.outline_width * edges.outline_strength
                                 or edges.halo_width * edges.halo_strength or edges.depth_cue):
            return
        depths = drawn_depth_range(group.plan for group in frame.groups) or (0.0, 1.0)
        s = frame.supersampling
        outline_width, halo_width = edges.widths_at(frame.height // s)
        program = shaders.program(shaders.EDGES)
        program.bind()
        program.uniform_sampler("tDepth", frame.targets["depth"])
        set_view_uniforms(program, frame)
        program.uniform_float("uDepthJump", float(edges.depth_jump))
        program.uniform_float("uJumpPixels", float(edges.jump_pixels * s))
        program.uniform_float("uOutlineWidth", float(outline_width * s))
        program.uniform_float("uOutlineStrength", float(edges.outline_strength))
        program.uniform_float("uHaloWidth", float(halo_width * s))
        program.uniform_float("uHaloStrength", float(edges.halo_strength))
        program.uniform_float("uDepthCue", float(edges.depth_cue))
        program.uniform_float("uCueDepths", (float(depths[0]), float(max(depths[1],
                                                                         depths[0] + 1e-9))))
        draw_over(frame, frame.targets["colour"], program, "MULTIPLY")

"""
The edges pass: outlines at depth jumps and halos behind silhouettes
(:class:`~...core.effects.Edges`, ``shaders/edges.frag.glsl``), multiplied into the colour.
Runs when the frame asks for them.
"""

from .. import shaders
from .screen import draw_over, set_view_uniforms

__all__ = ["EdgesPass"]


class EdgesPass:
    reads = ("depth",)
    writes = ("colour",)

    def run(self, frame):
        edges = frame.edges
        if edges is None or not (edges.outline_width * edges.outline_strength
                                 or edges.halo_width * edges.halo_strength):
            return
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
        draw_over(frame, frame.targets["colour"], program, "MULTIPLY")

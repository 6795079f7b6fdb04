"""
The depth-of-field pass: blurs the frame's colour by each pixel's circle of confusion
(:mod:`...core.dof`, the thin lens Cycles uses), gathering what the neighbours scatter in two
layers so that the near and the far field stay apart (``shaders/dof.frag.glsl``). Runs when the
frame asks for depth of field and the projection is a perspective one; the depth target stays
sharp (the Z pass is the scene's depth).
"""

from .. import shaders
from .screen import draw_over

__all__ = ["DepthOfFieldPass"]

#: A sample counts as in front of a pixel when it is nearer by this fraction of the pixel's
#: depth: neighbours on one sloping surface are the same layer.
DEPTH_TOLERANCE = 1e-3


class DepthOfFieldPass:
    reads = ("colour", "depth")
    writes = ("colour",)

    def run(self, frame):
        dof = frame.depth_of_field
        if dof is None or frame.projection[3][3] != 0.0:
            return
        blurred = frame.targets.texture("dof_colour", (frame.width, frame.height), "RGBA16F")
        program = shaders.program(shaders.DEPTH_OF_FIELD)
        program.bind()
        program.uniform_sampler("tColor", frame.targets["colour"])
        program.uniform_sampler("tDepth", frame.targets["depth"])
        program.uniform_float("uDepthParams", (float(frame.projection[2][2]),
                                               float(frame.projection[2][3])))
        program.uniform_float("uFocus", float(dof.focus_distance))
        program.uniform_float("uCocScale", float(dof.coc_scale(frame.projection, frame.width)))
        program.uniform_float("uMaxCoc", float(dof.max_coc * frame.supersampling))
        program.uniform_float("uDepthTolerance", DEPTH_TOLERANCE)
        draw_over(frame, blurred, program)
        program = shaders.program(shaders.COPY)
        program.bind()
        program.uniform_sampler("tColor", blurred)
        draw_over(frame, frame.targets["colour"], program)

"""
The ambient-occlusion pass: the obscurance of :class:`~...core.effects.AmbientOcclusion` from
the depth and normal targets (``shaders/ao.frag.glsl``), blurred along x and then y without
crossing depth edges (``shaders/ao_blur.frag.glsl``), the second blur multiplying the colour by
it. Runs when the frame asks for it; depth and normals stay as drawn.
"""

from ...core.effects import AO_MAX_RADIUS_PIXELS
from .. import shaders
from .screen import draw_over, set_view_uniforms

__all__ = ["AmbientOcclusionPass"]

#: The blur mixes samples whose view depths differ by less than this share of the radius.
BLUR_DEPTH_TOLERANCE = 0.25


class AmbientOcclusionPass:
    reads = ("depth", "normal")
    writes = ("colour",)

    def run(self, frame):
        occlusion = frame.ambient_occlusion
        if occlusion is None or occlusion.intensity == 0:
            return
        size = (frame.width, frame.height)
        raw = frame.targets.texture("ao", size, "R16F")
        across = frame.targets.texture("ao_blurred_x", size, "R16F")

        program = shaders.program(shaders.AMBIENT_OCCLUSION)
        program.bind()
        program.uniform_sampler("tDepth", frame.targets["depth"])
        program.uniform_sampler("tNormal", frame.targets["normal"])
        set_view_uniforms(program, frame)
        program.uniform_float("uRadius", float(occlusion.radius))
        program.uniform_float("uIntensity", float(occlusion.intensity))
        program.uniform_float("uMaxRadiusPixels", AO_MAX_RADIUS_PIXELS * frame.supersampling)
        draw_over(frame, raw, program)

        program = shaders.program(shaders.AO_BLUR)
        program.bind()
        program.uniform_sampler("tDepth", frame.targets["depth"])
        set_view_uniforms(program, frame, pixel_scale=False)
        program.uniform_float("uDepthTolerance", BLUR_DEPTH_TOLERANCE * float(occlusion.radius))
        for source, direction, into, blend in ((raw, (1, 0), across, "NONE"),
                                               (across, (0, 1), frame.targets["colour"],
                                                "MULTIPLY")):
            program.uniform_sampler("tAo", source)
            program.uniform_int("uDirection", direction)
            draw_over(frame, into, program, blend)

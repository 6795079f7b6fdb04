"""
What the screen-space passes share: drawing a bound program once over a whole target, and the
clip-to-view matrix their ``view_point`` (``shaders/lib/view.glsl``) unprojects depth with.
"""

import numpy as np

from ..gpu_clock import CLOCK

__all__ = ["draw_over", "set_view_uniforms"]


def draw_over(frame, texture, program, blend="NONE"):
    """
    Draw `program` (bound, its inputs set) as one triangle over the whole of `texture`, a
    target of the frame's size, blending by `blend` (a ``gpu.state.blend_set`` mode: "NONE"
    replaces, "MULTIPLY" multiplies what is there by the output).
    """
    import gpu

    gpu.state.depth_test_set("NONE")
    # a new frame buffer each time, as for the depth reduction (see impostor.py)
    with gpu.types.GPUFrameBuffer(color_slots=(texture,)).bind():
        gpu.state.viewport_set(0, 0, frame.width, frame.height)
        gpu.state.blend_set(blend)
        with CLOCK.call():
            frame.resources.fullscreen_triangle.draw(program)
        gpu.state.blend_set("NONE")


def set_view_uniforms(program, frame, pixel_scale=True):
    """Set what a program needs to place pixels in view space: ``uInverseProjection`` (clip to
    view, for ``view_point``), and with `pixel_scale` ``uPixelsPerUnit`` (target pixels per
    world unit at view depth 1 in a perspective view, everywhere in an orthographic one) and
    ``uPerspective``."""
    projection = np.asarray(frame.projection, np.float64)
    program.uniform_float("uInverseProjection", frame.inverse_projection.T.ravel().tolist())
    if pixel_scale:
        program.uniform_float("uPixelsPerUnit", float(projection[1, 1]) * frame.height / 2)
        program.uniform_int("uPerspective", int(projection[3, 3] == 0.0))

"""
The composite pass: the frame's colour into the caller's frame buffer with its depth, so that
the molecules depth-test against what the caller drew (the scene, in a 3D view), a
supersampled frame averaged down to the output's pixels. Runs only
when the caller gave a frame buffer; otherwise the frame is read back
(:meth:`~..renderer.Renderer.read_frame`).
"""

from .. import shaders
from ..gpu_clock import CLOCK

__all__ = ["CompositePass"]


class CompositePass:
    reads = ("colour", "depth")
    writes = ("output",)

    def run(self, frame):
        import gpu

        if frame.output is None:
            return
        program = shaders.program(shaders.COMPOSITE)
        s = frame.supersampling
        with frame.output.bind():  # (binding sets the viewport to the output's size)
            gpu.state.depth_test_set("LESS_EQUAL" if frame.output_has_depth else "ALWAYS")
            gpu.state.depth_mask_set(True)
            gpu.state.blend_set("ALPHA_PREMULT")
            program.bind()
            program.uniform_int("uOverlayTarget", int(frame.output_is_overlay))
            program.uniform_int("uSupersampling", int(s))
            # the depth target's window depth to the caller's (the target's near plane is its
            # own: see FrameContext.projection)
            program.uniform_float("uDepthMap", tuple(map(float, frame.depth_map)))
            program.uniform_sampler("tColor", frame.targets["colour"])
            program.uniform_sampler("tDepth", frame.targets["depth"])
            with CLOCK.call():
                frame.resources.fullscreen_triangle.draw(program)
            gpu.state.blend_set("NONE")
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)

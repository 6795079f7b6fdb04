"""
The impostor pass: the points of every plan whose style draws spheres
(:attr:`~...core.styles.Style.draws_spheres`: the SPHERES style's look, and what the surface
needs beneath it) as ray-traced spheres into colour, normal and depth.

The frame's runs (:class:`~...core.frame.FrameDraws`: every copy of a stored page held at one
level, across the copies of a data set, is one instanced draw) are drawn in their order: the
items that do not cull by occlusion first, then one sequence of depth bands, nearest first,
over every copy of every item that does, each band's pages in SLICES slices, front part
first. Before each band after the first, the GPU reduces the depth drawn so far to a
maximum-depth pyramid and tests each page of the band against it (the page test); before
each slice after the first, it reduces the depth again; and the vertex stage skips the
points of a page found hidden and each point behind the pyramid (:mod:`...core.occlusion`;
the image does not change). Nothing is read back: the points culled are counted on the GPU
and read once the frame is drawn.
"""

from itertools import groupby

from ...core.occlusion import SLICES
from ...core.styles import STYLES
from .. import shaders
from .points import RunDraws, reduce_depth, test_pages

__all__ = ["ImpostorPass"]


class ImpostorPass:
    style = "SPHERES"
    reads = ()
    writes = ("colour", "normal", "depth")

    def run(self, frame):
        import gpu

        runs = [run for run in frame.draws.runs
                if STYLES[frame.groups[run.plan].plan.item.style].draws_spheres]
        stats = frame.stats
        with frame.targets.gbuffer.bind():
            program = self._begin(frame)
            draws = RunDraws(program, frame, frame.tables.culled)
            drawn = False  # whether anything was drawn before a band
            for band, in_band in groupby(runs, key=lambda run: run.band):
                in_band = list(in_band)
                occluding = band >= 0
                tested = occluding and drawn  # against the earlier bands' depth
                for slice in range(SLICES if occluding else 1):
                    if occluding and drawn:
                        pyramid = reduce_depth(frame, draws.bindings)
                        if slice == 0:
                            test_pages(frame, pyramid, in_band, draws)
                        draws.begin(self._begin(frame))
                        draws.bind_pyramid(pyramid)
                    draws.set_tests(cull=occluding, pages=tested, points=occluding and drawn)
                    for run in in_band:
                        draws.draw(run, slice, SLICES if occluding else 1)
                    drawn = True
                    stats.occlusion_passes += int(occluding)
            stats.draw_calls += draws.calls
            stats.sprite_draw_calls += draws.sprite_calls
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)
            gpu.state.program_point_size_set(False)

    @staticmethod
    def _begin(frame):
        """The pass's GPU state (again after a depth reduction bound its own); its program,
        bound."""
        import gpu

        gpu.state.viewport_set(0, 0, frame.width, frame.height)
        gpu.state.depth_test_set("LESS")
        gpu.state.depth_mask_set(True)
        gpu.state.blend_set("NONE")
        gpu.state.program_point_size_set(True)  # (for the sprites)
        program = shaders.program(shaders.IMPOSTOR)
        program.bind()
        return program

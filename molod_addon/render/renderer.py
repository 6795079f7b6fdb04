"""
The renderer: draws data sets for a view, a projection, a viewport size and a target.

It knows nothing of who calls it (the MOLOD render engine, the viewport draw handler, a
script). Per frame it plans each group of copies at once without the GPU
(:mod:`..core.frame`: culling, levels, slots, then the order of every draw of the frame),
uploads what the plans ask for (:mod:`.pages`) and the frame's tables (:mod:`.tables`), then
runs the passes of :mod:`.passes` in order over the frame's targets (:mod:`.targets`); the
result is read back or composited into the caller's frame buffer with depth. Once the last
draw is submitted it reads the counters of the points culled: the frame's one wait for the
GPU (another only for the surface's lists). Needs a GPU context (``gpu``).
"""

import time

import numpy as np

from ..core.errors import LodFormatError
from ..core.frame import FrameStats, copy_groups, frame_draws, nearest_depth, plan_copies
from ..core.frustum import inverse, with_near_plane
from ..core.styles import STYLES
from .context import DrawnGroup, FrameContext, FrameResources
from .gpu_clock import CLOCK
from .pages import PageStore
from .passes import PASSES
from .tables import FrameTables
from .targets import Targets
from .uniforms import FRAME_DATA

__all__ = ["Renderer", "NEAR_FRACTION"]

#: The depth target's near plane lies at this fraction of the nearest depth drawn
#: (:func:`~..core.frustum.with_near_plane`). The rays the shaders trace start there, so
#: nearer 1 is also finer: a camera 10⁶ Å from 1f2n draws 11 of 1,483 pixels > 0.02 off the
#: exact image at 0.95, 178 at 0.5 (float32 rounding along a ray 5·10⁵ Å long).
NEAR_FRACTION = 0.95


class Renderer:
    """
    Draws :class:`~..core.frame.DrawItem` lists. Keep one per GPU context; it holds the GPU
    pages between frames, so a static camera uploads nothing.
    """

    def __init__(self):
        self._store = PageStore()
        self._targets = Targets()
        self._resources = FrameResources()
        self._passes = [kind() for kind in PASSES]
        self._previous_seconds = None  # the last frame's own time (the FRAMERATE mode's)
        self._supersampling = 1
        self._depth_map = (1.0, 0.0)  # the last frame's depth target to the caller's depth

    def draw(self, items, view, projection, size, target=None, supersampling=1,
             target_is_overlay=False, target_has_depth=True, depth_of_field=None,
             ambient_occlusion=None, edges=None):
        """
        Draw one frame.

        Parameters
        ----------
        items : list of DrawItem
        view, projection : ndarray, shape=(4, 4)
            World to view, view to clip.
        size : (int, int)
            Viewport width and height in pixels.
        target : GPUFrameBuffer, optional
            Where to composite the frame (with depth); when omitted, read it with
            :meth:`read_frame`.
        supersampling : int
            Draw at this many times the size in each direction; :meth:`read_frame` averages
            the samples (antialiasing). LOD choices are made for the output pixels.
        target_is_overlay : bool
            `target` is a Blender 3D view's framebuffer where add-ons draw: Blender shows its
            colour through a 2.2 power (measured in Blender 4.3, ``tests/gui``), so the
            composite writes the sRGB-encoded colour raised to 2.2 and the screen shows the
            colour a render shows.
        target_has_depth : bool
            `target`'s depth holds the scene, and the molecules depth-test against it; False
            where Blender gives none (Material Preview without overlays): they are drawn
            over the scene.
        depth_of_field : DepthOfField, optional
            Blur by a thin lens (:mod:`..core.dof`); perspective projections only (an
            orthographic one is drawn sharp).
        ambient_occlusion : AmbientOcclusion, optional
        edges : Edges, optional
            Screen-space shading (:mod:`..core.effects`), drawn before the lens blurs.

        Returns
        -------
        FrameStats
            Summed over the items, and those of each item in order under ``items``.
        """
        import gpu

        caller_viewport = gpu.state.viewport_get()
        started = time.perf_counter()
        started_cpu = time.thread_time()
        CLOCK.reset()
        # the frame-rate mode judges the frames' own time: a 3D view draws only when
        # something changed, and the idle time between two redraws is no slow frame
        frame_seconds = self._previous_seconds
        self._store.next_frame()
        view = np.asarray(view, dtype=np.float64)
        projection = np.asarray(projection, dtype=np.float64)
        self._supersampling = int(supersampling)
        output_height = int(size[1])
        width, height = int(size[0]) * self._supersampling, output_height * self._supersampling
        item_stats = [FrameStats() for _ in items]
        drawn = [prepared for prepared in (
            self._prepare([items[i] for i in group], [item_stats[i] for i in group], view,
                          projection, output_height, frame_seconds, started)
            for group in copy_groups(items)) if prepared is not None]
        targets = self._targets.ensure(width, height)
        with targets.gbuffer.bind(), CLOCK.call():
            targets.gbuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        stats = FrameStats()
        # the depth target resolves depth as finely as float32 can where things are drawn:
        # its near plane just before the nearest depth drawn, not at the camera's clip start
        near = min((nearest_depth(prepared.plan) for prepared in drawn), default=np.inf)
        depth_projection, self._depth_map = with_near_plane(projection, NEAR_FRACTION * near)
        draws = frame_draws([prepared.plan for prepared in drawn], depth_projection, width,
                            height)
        tables = FrameTables(draws, targets)
        inverse_projection = inverse(depth_projection)
        frame = FrameContext(drawn, draws, tables, depth_projection, inverse_projection, width,
                             height, targets, self._resources, stats, target,
                             target_is_overlay, target_has_depth, self._supersampling,
                             depth_of_field, ambient_occlusion, edges, self._depth_map,
                             FRAME_DATA.pack(projection=depth_projection,
                                             inverse_projection=inverse_projection,
                                             viewport=(0, 0, width, height)))
        for render_pass in self._passes:
            render_pass.run(frame)
        # the last draw is submitted: what the CPU spent so far, less the gpu calls, is molod's
        stats.plan_ms = 1000 * (time.thread_time() - started_cpu - CLOCK.seconds)
        stats.gpu_waits = CLOCK.waits
        # reading the counters waits for the GPU, so frame_ms is the real cost
        self._count_points(drawn, draws, tables, stats)
        gpu.state.viewport_set(*caller_viewport)
        stats.add_all(item_stats)
        # items of one file share their pages (duplicates, a lattice): count those once
        shared = {id(prepared.pages): prepared.pages for prepared in drawn}.values()
        stats.gpu_bytes = sum(pages.nbytes for pages in shared)
        stats.slots = sum(pages.residency.cache.n_slots for pages in shared)
        stats.pages_resident = sum(pages.residency.cache.resident for pages in shared)
        self._previous_seconds = time.perf_counter() - started
        stats.frame_ms = 1000 * self._previous_seconds
        return stats

    def read_frame(self):
        """
        The last frame.

        Returns
        -------
        colour : ndarray, dtype=float32, shape=(height, width, 4)
            Linear RGBA premultiplied by alpha, row 0 at the bottom; alpha 0 where nothing was
            drawn, fractional on antialiased edges.
        depth : ndarray, dtype=float64, shape=(height, width)
            Window depth 0..1 of the nearest sample under the `projection` given to
            :meth:`draw` (1 where nothing was drawn). Float64, because under a projection
            whose near plane lies far before the scene float32 would lose what the depth
            target resolved (its own near plane lies just before what was drawn): through
            a clip start of 10 Å, float32 tells depths at 10⁶ Å only 6000 Å apart.
        """
        import gpu

        targets = self._targets.current
        width, height = targets.size
        colour = gpu.types.Buffer("FLOAT", width * height * 4)
        depth = gpu.types.Buffer("FLOAT", width * height)
        with targets.gbuffer.bind():
            targets.gbuffer.read_color(0, 0, width, height, 4, 0, "FLOAT", data=colour)
            targets.gbuffer.read_depth(0, 0, width, height, data=depth)
        colour = np.frombuffer(colour, np.float32).reshape(height, width, 4)
        depth = np.frombuffer(depth, np.float32).reshape(height, width).astype(np.float64)
        scale, offset = self._depth_map
        if (scale, offset) != (1.0, 0.0):  # under the caller's projection
            depth = np.where(depth < 1.0, np.minimum(scale * depth + offset, 1.0), 1.0)
        s = self._supersampling
        if s == 1:
            return colour.copy(), depth
        blocks = (height // s, s, width // s, s)
        return (colour.reshape(*blocks, 4).mean(axis=(1, 3)),
                depth.reshape(*blocks).min(axis=(1, 3)))

    def forget(self, dataset):
        """Drop the GPU pages of every data set opened from `dataset`'s file."""
        self._store.forget(dataset)

    def framerate_state(self, item):
        """The :class:`~..core.lod.FrameRateState` of `item`'s frame-rate level (shared by
        the items of its residency), or None when it has not been drawn."""
        pages = self._store.resident(item)
        return None if pages is None else pages.residency.framerate.state()

    def _prepare(self, items, item_stats, view, projection, output_height, frame_seconds,
                 now):
        """Plan a group of copies and upload what the plan needs; None (and an error in the
        first copy's statistics) when their file is gone or cannot be read."""
        try:
            return self._plan_and_upload(items, item_stats, view, projection, output_height,
                                         frame_seconds, now)
        except LodFormatError as error:
            item_stats[0].errors.append(str(error))
            return None

    def _plan_and_upload(self, items, item_stats, view, projection, output_height,
                         frame_seconds, now):
        dataset = items[0].dataset
        if not dataset.available():
            self.forget(dataset)  # its file is gone: free its GPU pages
            item_stats[0].errors.append(
                f"{dataset.path}: the .lod file is gone; it is no longer drawn")
            return None
        pages = self._store.pages_for(items[0])
        plan = plan_copies(items, pages.residency, view, projection, output_height,
                           frame_seconds, now, self._store.frame)
        uploads = plan.uploads_by_copy()
        uploaded, error = pages.upload(plan)
        if error:
            item_stats[0].errors.append(error)
        cache, copy = pages.residency.cache, plan.selection.copy
        visible = plan.pages_visible()
        overflow = np.bincount(copy[~plan.slotted], weights=plan.entry_pages()[~plan.slotted],
                               minlength=len(items)).astype(np.int64)
        # what the copies share goes to the first that draws, and so do failed uploads
        drawing = int(copy[0]) if len(copy) else 0
        uploads[drawing] = max(uploads[drawing] - (len(plan.cache.uploads) - uploaded), 0)
        shared = dict(points_total=dataset.points_total, pages_total=dataset.n_pages,
                      pages_resident=cache.resident, gpu_bytes=pages.nbytes,
                      slots=cache.n_slots)
        for stats, seen, up, over, records in zip(item_stats, visible.tolist(),
                                                  uploads.tolist(), overflow.tolist(),
                                                  plan.records().tolist()):
            stats.__dict__.update(shared, pages_visible=seen, pages_uploaded=up,
                                  pages_overflow=over, records=records)
        item_stats[drawing].pages_recoloured = pages.recoloured
        return DrawnGroup(plan, pages, item_stats)

    def _count_points(self, drawn, draws, tables, stats):
        """The points each copy drew and culled at each level (the GPU's counters: a read
        that waits for the frame to be drawn), and those the surface's lists drew."""
        if not len(draws.runs):  # one pixel read waits for the GPU
            with self._targets.current.gbuffer.bind():
                self._targets.current.gbuffer.read_color(0, 0, 1, 1, 4, 0, "FLOAT")
            return
        culled = tables.read_culled()
        for index, prepared in enumerate(drawn):
            if not STYLES[prepared.plan.item.style].draws_spheres:
                continue
            copies = slice(draws.copy_base[index], draws.copy_base[index] + len(prepared.stats))
            selected, lost = draws.selected[copies], culled[copies]
            drawn_points = (selected - lost).tolist()
            for item, levels, shown, hidden, every in zip(
                    prepared.stats, drawn_points, (selected > 0).tolist(),
                    lost.sum(axis=1).tolist(), selected.sum(axis=1).tolist()):
                for level, points in enumerate(levels):
                    if shown[level]:
                        item.count_level(level, points)
                item.points_occluded, item.points_selected = hidden, every
        if tables.lists is not None:  # the copies the surface's lists drew
            lost = tables.read_culled("surface")
            stats.surface_points = int(draws.selected[tables.lists].sum()
                                       - lost[tables.lists].sum())


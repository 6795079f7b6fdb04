"""The MOLOD engine's Rendered shading in a 3D view (its ``view_draw``) and the frame-rate
mode's state, in the bpy wheel (background mode: no window draws, so ``view_draw`` is called
with the 3D view's real space and stand-ins for its region, into an offscreen buffer)."""

from types import SimpleNamespace

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod, camera_at, perspective


def _view3d_space():
    """The SpaceView3D of the window's screen (its shading enum knows the engine)."""
    import bpy

    screen = bpy.context.window_manager.windows[0].screen
    return next(area.spaces.active for area in screen.areas if area.type == "VIEW_3D")


def _sheet(tmp_path, spacing=1.5):
    """Carbon atoms on a square grid in the plane z = 0, `spacing` Å apart."""
    x, y = np.meshgrid(np.arange(-12.0, 12.1, spacing), np.arange(-12.0, 12.1, spacing))
    return atoms_lod(tmp_path / "sheet.lod",
                     np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1))


def _view_draw(space, view, projection, size, perspective_kind="CAMERA"):
    """What MolodRenderEngine.view_draw leaves in the 3D view's (cleared) render buffer."""
    import bpy
    import gpu

    from molod_addon.blender.engine import MolodRenderEngine

    context = SimpleNamespace(
        space_data=space, region=SimpleNamespace(width=size[0], height=size[1]),
        region_data=SimpleNamespace(view_matrix=np.asarray(view).tolist(),
                                    window_matrix=np.asarray(projection).tolist(),
                                    view_perspective=perspective_kind),
        area=SimpleNamespace(regions=[]))
    offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
    with offscreen.bind():
        framebuffer = gpu.state.active_framebuffer_get()
        framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)  # as Blender does
        MolodRenderEngine.view_draw(None, context, bpy.context.evaluated_depsgraph_get())
        pixels = np.array(framebuffer.read_color(0, 0, *size, 4, 0, "FLOAT").to_list(),
                          np.float32).reshape(size[1], size[0], 4)
    offscreen.free()
    return pixels


def test_rendered_shading_is_offered_with_the_molod_engine():
    """Blender offers Rendered only to engines with view_update and view_draw (without, the
    enum refuses it and a saved Rendered view reads as Material Preview); Material Preview is
    EEVEE's, as with Cycles."""
    import bpy

    from molod_addon.blender.engine import MolodRenderEngine

    Scene()
    space = _view3d_space()
    items = [item.identifier for item in
             space.shading.bl_rna.properties["type"].enum_items]
    assert "RENDERED" in items
    space.shading.type = "RENDERED"
    assert space.shading.type == "RENDERED"
    assert MolodRenderEngine.bl_use_eevee_viewport
    space.shading.type = "SOLID"
    assert bpy.context.scene.render.engine == "MOLOD"


@pytest.mark.parametrize("transparent", [False, True])
def test_the_rendered_view_shows_the_frame_f12_renders(tmp_path, transparent):
    """Through the camera: the render settings (supersampling, edges), over the world colour
    unless the film is transparent, pixel for pixel what F12 writes."""
    import bpy

    scene = Scene()
    scene.add(_sheet(tmp_path, spacing=4.0), scale=0.01)  # separate discs
    settings = scene.scene.molod
    settings.supersampling, settings.edges = 3, True
    scene.scene.world = bpy.data.worlds.new("world")
    scene.scene.world.color = (0.2, 0.05, 0.02)
    size, view = (64, 48), camera_at(0.35)
    projection = perspective(np.radians(40), size[0] / size[1], 0.1, 10.0)
    alpha = scene.render(view, projection, size)["colour"][..., 3]  # also starts the GPU
    scene.scene.render.film_transparent = transparent
    f12 = scene.render(view, projection, size)["colour"]

    space = _view3d_space()
    space.shading.type = "RENDERED"
    shown = _view_draw(space, view, projection, size)
    empty = alpha == 0
    assert (alpha > 0.999).sum() > 300 and empty.sum() > 300  # molecule and empty film
    assert ((alpha > 0.05) & (alpha < 0.95)).sum() > 20  # supersampled edges
    assert np.abs(shown - f12).max() < 4e-3
    if transparent:
        assert np.all(shown[empty] == 0)
    else:
        assert np.abs(shown[empty] - [0.2, 0.05, 0.02, 1.0]).max() < 1e-3
    # Solid and Material Preview: view_draw draws nothing (the draw handler composites)
    space.shading.type = "SOLID"
    assert np.all(_view_draw(space, view, projection, size) == 0)


def test_the_rendered_view_draws_the_views_own_depth_of_field_outside_the_camera(tmp_path):
    """Not through the camera, the scene's viewport depth of field applies, with the view's
    lens, as in Solid mode."""
    scene = Scene()
    scene.add(_sheet(tmp_path), scale=0.01)
    scene.scene.render.film_transparent = True
    size, view = (64, 64), camera_at(1.0)
    projection = perspective(2 * np.arctan(18 / 50.0), 1.0, 0.1, 10.0)
    scene.render(view, projection, size)
    space = _view3d_space()
    space.shading.type = "RENDERED"
    space.lens = 50.0
    sharp = _view_draw(space, view, projection, size, "PERSP")
    settings = scene.scene.molod
    settings.viewport_dof, settings.viewport_dof_fstop = True, 0.5
    settings.viewport_dof_focus, settings.viewport_dof_distance = "DISTANCE", 200.0
    blurred = _view_draw(space, view, projection, size, "PERSP")
    space.shading.type = "SOLID"
    partial = lambda pixels: int(((pixels[..., 3] > 0.02) & (pixels[..., 3] < 0.98)).sum())
    assert partial(blurred) > 3 * max(partial(sharp), 1)


def test_the_frame_rate_state_is_kept_per_data_set_and_a_timer_redraws_while_it_measures(
        tmp_path):
    import bpy
    import gpu

    from molod_addon.blender import viewport

    scene = Scene()
    holder = scene.add(atoms_lod(tmp_path / "one.lod", [[0, 0, 0]]), lod_mode="FRAMERATE",
                       target_fps=1000.0)
    size, view = (32, 32), camera_at(10.0)
    projection = perspective(np.radians(30), 1.0, 0.5, 100)
    scene.render(view, projection, size)

    def draw():
        offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
        with offscreen.bind():
            viewport.draw_scene(bpy.context.evaluated_depsgraph_get(), view, projection, size,
                                gpu.state.active_framebuffer_get())
        offscreen.free()

    if bpy.app.timers.is_registered(viewport._framerate_redraw):
        bpy.app.timers.unregister(viewport._framerate_redraw)
    try:
        for _ in range(3):
            draw()
        state = viewport.framerate_state("one")
        assert state is not None and state.phase == "MEASURING" and state.frames >= 2
        assert state.lines(0.0)[0] == "Measuring level 0"
        assert bpy.app.timers.is_registered(viewport._framerate_redraw)
        holder.molod.lod_mode = "AUTO"  # another mode: its state goes
        draw()
        assert viewport.framerate_state("one") is None
    finally:
        if bpy.app.timers.is_registered(viewport._framerate_redraw):
            bpy.app.timers.unregister(viewport._framerate_redraw)


class _Labels:
    """A stand-in for a panel's layout that records the text of its labels."""

    def __init__(self, texts):
        self.texts = texts
        self.use_property_split, self.active = False, True

    def row(self, align=False):
        return self

    column = row

    def label(self, text="", icon="NONE"):
        self.texts.append(text)

    def prop(self, *args, **kwargs):
        pass

    operator = prop


def test_frame_rate_mode_stops_at_its_floor_and_the_sidebar_says_the_target_is_out_of_reach(
        tmp_path):
    """Where frames can never reach the target, the mode drops no coarser than the floor the
    user set (without it, its first drop comes as soon as a window is measured) and the Level
    of detail panel says the target is out of reach there."""
    import time

    import bpy
    import gpu

    from molod_addon.blender import ui, viewport

    cloud = np.random.default_rng(0).normal(scale=20.0, size=(20000, 3))
    scene = Scene()
    holder = scene.add(atoms_lod(tmp_path / "cloud.lod", cloud), lod_mode="FRAMERATE",
                       target_fps=240.0, framerate_floor=0)  # llvmpipe: far below 240
    size, view = (256, 256), camera_at(150.0)
    projection = perspective(np.radians(40), 1.0, 1.0, 1000)
    scene.render(view, projection, size)
    if bpy.app.timers.is_registered(viewport._framerate_redraw):
        bpy.app.timers.unregister(viewport._framerate_redraw)
    try:
        started = time.perf_counter()
        while time.perf_counter() - started < 3.0:  # two windows of the mode, and more
            offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
            with offscreen.bind():
                viewport.draw_scene(bpy.context.evaluated_depsgraph_get(), view, projection,
                                    size, gpu.state.active_framebuffer_get())
            offscreen.free()
        state = viewport.framerate_state("cloud")
        assert state.phase == "FLOOR" and state.level == 0 and state.fps < 240
        assert list(viewport.last_stats["cloud"]["points_drawn_per_level"]) == ["0"]
        texts = []
        context = SimpleNamespace(active_object=holder, region_data=None)
        ui.MOLOD_PT_level_of_detail.draw(SimpleNamespace(layout=_Labels(texts)), context)
        assert "Out of reach at floor level 0" in texts
    finally:
        if bpy.app.timers.is_registered(viewport._framerate_redraw):
            bpy.app.timers.unregister(viewport._framerate_redraw)

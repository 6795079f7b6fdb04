"""The Blender layer a user meets, in the bpy wheel (real Blender, background mode):
registration, import and open operators, data set objects, persistence, the viewport's
depth composite, and Realize."""

import os
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod, camera_at, perspective
from conftest import data_file


def _handler_count(function_name):
    import bpy

    return sum(getattr(f, "__name__", "") == function_name
               for handlers in (bpy.app.handlers.load_pre, bpy.app.handlers.load_post,
                                bpy.app.handlers.save_pre, bpy.app.handlers.save_post)
               for f in handlers)


def test_register_twice_unregister_and_register_again_leaves_one_of_everything():
    import bpy

    import molod_addon
    from molod_addon.blender import ui, viewport

    molod_addon.register()
    molod_addon.register()
    menu = bpy.types.TOPBAR_MT_file_import.draw._draw_funcs
    assert menu.count(ui.menu_import) == 1
    assert [_handler_count(n) for n in ("_load_pre", "_load_post", "_save_pre",
                                        "_save_post")] == [1, 1, 1, 1]
    assert viewport._handle is not None and hasattr(bpy.ops.molod, "import_structure")
    molod_addon.unregister()
    molod_addon.unregister()
    assert ui.menu_import not in bpy.types.TOPBAR_MT_file_import.draw._draw_funcs
    assert [_handler_count(n) for n in ("_load_pre", "_load_post", "_save_pre",
                                        "_save_post")] == [0, 0, 0, 0]
    assert viewport._handle is None
    assert not hasattr(bpy.types.Object, "molod")
    assert "MOLOD" not in _render_engines()
    molod_addon.register()
    assert menu.count(ui.menu_import) == 1 and viewport._handle is not None
    assert "MOLOD" in _render_engines()


def _render_engines():
    """The render engines a scene can be set to."""
    import bpy

    render = bpy.context.scene.render
    before, engines = render.engine, set()
    for engine in ("MOLOD", "CYCLES"):
        try:
            render.engine = engine
            engines.add(engine)
        except TypeError:  # not a registered engine
            pass
    render.engine = before
    return engines


@pytest.fixture
def saved_scene(tmp_path):
    """A scene saved as tmp/scene.blend, so imports can cache beside it."""
    import bpy

    scene = Scene()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    return scene


def test_the_sidebar_opens_with_colour_and_effects_first_and_open():
    import bpy

    import molod_addon

    molod_addon.register()
    try:  # the registered panels, as Blender orders a parent's subpanels (bl_order)
        subpanels = sorted((panel for name in dir(bpy.types)
                            if name.startswith("MOLOD_PT")
                            for panel in [getattr(bpy.types, name)]
                            if getattr(panel, "bl_parent_id", "") == "MOLOD_PT_data_sets"),
                           key=lambda panel: panel.bl_order)
        assert [(panel.bl_label, "DEFAULT_CLOSED" in getattr(panel, "bl_options", ()))
                for panel in subpanels] == [("Colour", False), ("Effects", False),
                                            ("Level of detail", False), ("Last frame", False)]
    finally:
        molod_addon.unregister()


def test_import_builds_once_then_reuses_and_adds_a_centred_empty(saved_scene, tmp_path):
    import bpy

    result = bpy.ops.molod.import_structure(
        filepath=str(data_file("1f2n.cif")), assembly="1", cache_location="BLEND")
    assert result == {"FINISHED"}
    holder = bpy.data.objects["1f2n assembly 1"]
    cached = list((tmp_path / "molod_cache").iterdir())
    assert len(cached) == 1 and cached[0].suffix == ".lod"  # and no temporary folder
    assert holder.molod.lod_path == "//molod_cache/" + cached[0].name
    assert holder.type == "EMPTY" and holder.empty_display_type == "CUBE"
    assert tuple(holder.scale) == pytest.approx((0.01,) * 3)
    from molod_addon.blender.scene import open_dataset

    dataset = open_dataset(cached[0])
    low, high = dataset.atom_bounds()
    assert (high - low).max() == pytest.approx(300, abs=15)  # 1f2n: a 300 Å capsid
    assert holder.empty_display_size == pytest.approx((high - low).max() / 2, rel=1e-5)
    assert np.array(holder.molod.origin_offset) == pytest.approx(-(low + high) / 2, abs=1e-3)

    built = cached[0].stat().st_mtime_ns
    again = bpy.ops.molod.import_structure(
        filepath=str(data_file("1f2n.cif")), assembly="1", cache_location="BLEND")
    assert again == {"FINISHED"} and cached[0].stat().st_mtime_ns == built
    assert len(bpy.data.objects) == 3  # camera + two data sets from one file


def test_import_of_a_broken_file_reports_it_in_one_line_and_leaves_no_file(saved_scene,
                                                                             tmp_path):
    import bpy

    broken = tmp_path / "broken.pdb"
    broken.write_text("HEADER    NOT A STRUCTURE\nEND\n")
    with pytest.raises(RuntimeError) as raised:
        bpy.ops.molod.import_structure(filepath=str(broken), cache_location="BLEND")
    message = str(raised.value)
    assert str(broken) in message and "Traceback" not in message
    assert list((tmp_path / "molod_cache").iterdir()) == []
    assert [o.name for o in bpy.data.objects] == ["camera"]


def test_import_without_a_saved_blend_cannot_cache_beside_it():
    import bpy

    Scene()
    with pytest.raises(RuntimeError, match="the .blend is not saved"):
        bpy.ops.molod.import_structure(filepath=str(data_file("1cd3.cif")),
                                       cache_location="BLEND")


def test_open_lod_of_a_missing_or_corrupt_file_reports_it(tmp_path):
    import bpy

    Scene()
    corrupt = tmp_path / "corrupt.lod"
    corrupt.write_bytes(b"MOLODLOD" + b"\0" * 40)
    for path in (tmp_path / "missing.lod", corrupt):
        with pytest.raises(RuntimeError, match=str(path)):
            bpy.ops.molod.open_lod(filepath=str(path))
    assert [o.name for o in bpy.data.objects] == ["camera"]


def _frame_of(scene, holder, size=(160, 120)):
    """Render the scene camera looking at `holder` from 3 display sizes away."""
    distance = 3 * holder.empty_display_size * holder.scale[0]
    view = camera_at(distance, *holder.location[:2]) @ _translation(0, 0, -holder.location[2])
    return scene.render(view, perspective(np.radians(40), size[0] / size[1], 0.01, 100), size)


def _translation(x, y, z):
    matrix = np.eye(4)
    matrix[:3, 3] = x, y, z
    return matrix


def test_saved_data_sets_come_back_relative_to_the_blend_and_warn_when_missing(
        lod_1f2n, tmp_path, capfd):
    import bpy

    scene = Scene()
    moved = tmp_path / "data" / "1f2n.lod"
    moved.parent.mkdir()
    shutil.copy(lod_1f2n, moved)
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))  # outside the .blend's folder
    elsewhere = bpy.context.active_object
    bpy.ops.molod.open_lod(filepath=str(moved))  # unsaved .blend: an absolute path
    holder = bpy.context.active_object
    holder.location = (1.0, 0.0, 0.0)
    holder.molod.colour_scheme = "CHAIN"
    assert holder.molod.lod_path == str(moved)
    blend = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert holder.molod.lod_path == "//data/1f2n.lod"
    assert elsewhere.molod.lod_path == str(lod_1f2n)  # the .blend can move without losing it

    name = holder.name
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    holder = bpy.data.objects[name]
    assert holder.molod.colour_scheme == "CHAIN" and tuple(holder.location) == (1.0, 0, 0)
    frame = _frame_of(scene, holder)
    assert frame["stats"]["points_drawn"] > 0 and (frame["colour"][..., 3] > 0).any()

    os.remove(moved)
    capfd.readouterr()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert f"{moved}: the .lod file of '{name}' is missing" in capfd.readouterr().err


def test_hidden_duplicated_and_deleted_data_sets_render_as_users_expect(lod_1f2n):
    import bpy

    scene = Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    holder = bpy.context.active_object
    one = _frame_of(scene, holder)["stats"]
    assert one["points_total"] == 283_800 and one["points_drawn"] > 0

    twin = holder.copy()  # what Duplicate does to an Empty
    scene.scene.collection.objects.link(twin)
    assert _frame_of(scene, holder)["stats"]["points_total"] == 2 * 283_800
    bpy.data.objects.remove(twin)
    assert _frame_of(scene, holder)["stats"]["points_total"] == 283_800
    holder.hide_render = True
    assert _frame_of(scene, holder)["stats"]["points_total"] == 0


def test_viewport_composite_depth_tests_against_what_the_view_has_drawn(tmp_path):
    """The 3D view's path: draw_scene() into a framebuffer that already holds the scene's
    colour and depth. Where the scene is nearer, it stays; elsewhere the molecule shows."""
    import bpy
    import gpu

    from molod_addon.blender import viewport

    scene = Scene()
    scene.add(atoms_lod(tmp_path / "one.lod", [[0, 0, 0]]))
    size, distance = (96, 96), 10.0
    view = camera_at(distance)
    projection = perspective(np.radians(30), 1.0, 0.5, 100)
    own = scene.render(view, projection, size)  # also starts the GPU in background mode
    atom_depth = own["depth"]  # view distance, 1e10 where empty
    covered = atom_depth < 1e9

    # a wall half a radius in front of the atom's centre: its cap is nearer, its rim is not
    wall = distance - 1.70 / 2
    ndc = (projection[2, 2] * -wall + projection[2, 3]) / wall
    offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
    with offscreen.bind():
        framebuffer = gpu.state.active_framebuffer_get()
        framebuffer.clear(color=(0.0, 0.0, 1.0, 1.0), depth=ndc * 0.5 + 0.5)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        stats = viewport.draw_scene(depsgraph, view, projection, size, framebuffer)
        pixels = np.array(framebuffer.read_color(0, 0, *size, 4, 0, "FLOAT").to_list(),
                          np.float32).reshape(size[1], size[0], 4)
    offscreen.free()
    assert stats.points_drawn == 1 and viewport.last_stats["one"]["points_drawn"] == 1
    in_front = covered & (atom_depth < wall - 0.02)
    behind = ~covered | (atom_depth > wall + 0.02)
    blue = np.all(np.isclose(pixels, [0, 0, 1, 1], atol=1e-3), axis=-1)
    assert in_front.sum() > 50 and (covered & behind).sum() > 50
    assert not blue[in_front].any() and blue[behind].all()
    # Blender shows this framebuffer through a 2.2 power: sRGB(colour) ** 2.2 is written
    centre = own["colour"][48, 48, :3]
    encoded = np.where(centre <= 0.0031308, centre * 12.92, 1.055 * centre ** (1 / 2.4) - 0.055)
    assert pixels[48, 48, :3] == pytest.approx(encoded ** 2.2, abs=2e-3)


def _viewport_pixels(view, projection, size, **draw_options):
    """What draw_scene() leaves in a transparent, empty 3D view framebuffer."""
    import bpy
    import gpu

    from molod_addon.blender import viewport

    offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
    with offscreen.bind():
        framebuffer = gpu.state.active_framebuffer_get()
        framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        viewport.draw_scene(bpy.context.evaluated_depsgraph_get(), view, projection, size,
                            framebuffer, **draw_options)
        pixels = np.array(framebuffer.read_color(0, 0, *size, 4, 0, "FLOAT").to_list(),
                          np.float32).reshape(size[1], size[0], 4)
    offscreen.free()
    return pixels


def test_the_viewport_blurs_by_its_own_setting_or_the_cameras_and_shows_the_blurred_rim(
        tmp_path):
    x, y = np.meshgrid(np.arange(-20.0, 20.1), np.arange(-20.0, 20.1))
    sheet = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    scene = Scene()
    scene.add(atoms_lod(tmp_path / "sheet.lod", sheet), scale=0.01)
    size, view = (96, 96), camera_at(1.0)  # 100 Å above the sheet
    lens = 50.0  # mm; the projection of that lens on a 36 mm sensor
    projection = perspective(2 * np.arctan(18 / lens), 1.0, 0.1, 10.0)
    scene.render(view, projection, size)  # starts the GPU in background mode
    settings = scene.scene.molod
    settings.viewport_dof, settings.viewport_dof_fstop = True, 0.5
    settings.dof_max_coc = 32.0

    sharp = _viewport_pixels(view, projection, size)  # through the camera: its lens, no DOF
    settings.viewport_dof_focus, settings.viewport_dof_distance = "DISTANCE", 200.0
    blurred = _viewport_pixels(view, projection, size, view_lens_mm=lens)
    scene.scene.cursor.location = (0.0, 0.0, 0.017)  # on the atoms' near side
    settings.viewport_dof_focus = "CURSOR"
    focused = _viewport_pixels(view, projection, size, view_lens_mm=lens)

    inside, outside = sharp[..., 3] > 0.99, sharp[..., 3] == 0
    assert inside.sum() > 1000 and outside.sum() > 1000
    # out of focus, the sheet's blurred rim spreads over the empty view around it
    rim = outside & (blurred[..., 3] > 0.05)
    assert rim.sum() > 0.1 * outside.sum()
    # focused on the 3D cursor at the sheet, it stays as sharp as without depth of field
    assert np.abs(focused - sharp).max() < 2e-3


def test_effects_settings_are_kept_in_the_blend(tmp_path):
    import bpy

    scene = Scene()
    settings = scene.scene.molod
    values = dict(ambient_occlusion=True, ao_radius=12.5, ao_intensity=2.0, edges=True,
                  edge_depth_jump=3.0, outline_width=4.0, outline_strength=0.5,
                  halo_width=6.0, halo_strength=0.25, viewport_dof=True,
                  viewport_dof_focus="DISTANCE", viewport_dof_distance=250.0,
                  viewport_dof_fstop=4.0, dof_max_coc=24.0)
    for name, value in values.items():
        setattr(settings, name, value)
    blend = tmp_path / "effects.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    kept = bpy.context.scene.molod
    assert {name: getattr(kept, name) for name in values} == pytest.approx(values)


def test_the_viewport_draws_the_surface_style_and_keeps_its_lists_statistics(tmp_path):
    import bpy
    import gpu

    from molod_addon.blender import viewport

    scene = Scene()
    holder = scene.add(atoms_lod(tmp_path / "two.lod", [[-1.5, 0, 0], [1.5, 0, 0]]),
                       style="SURFACE")
    size, view = (96, 96), camera_at(12.0)
    projection = perspective(np.radians(40), 1.0, 0.5, 100)
    scene.render(view, projection, size)  # starts the GPU in background mode
    drawn = {}
    for style in ("SPHERES", "SURFACE"):
        holder.molod.style = style
        offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
        with offscreen.bind():
            framebuffer = gpu.state.active_framebuffer_get()
            framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            viewport.draw_scene(bpy.context.evaluated_depsgraph_get(), view, projection, size,
                                framebuffer)
            pixels = np.array(framebuffer.read_color(0, 0, *size, 4, 0, "FLOAT").to_list(),
                              np.float32).reshape(size[1], size[0], 4)
        offscreen.free()
        drawn[style] = pixels[..., 3] > 0
        shown = dict(viewport.last_stats["two"])
        if style == "SPHERES":
            assert shown["surface_entries"] == 0
    # the sidebar's numbers: the surface's lists, one entry per pixel and point at most
    assert 0 < shown["surface_entries"] <= 2 * size[0] * size[1]
    assert shown["surface_max_list"] == 2 and shown["surface_overflow"] == 0
    # the surface fills the waist between the two atoms that the spheres leave open
    assert drawn["SURFACE"].sum() > drawn["SPHERES"].sum()
    assert np.all(drawn["SURFACE"][drawn["SPHERES"]])


def _level_2_scene(lod):
    """A new scene with `lod` opened and drawn at level 2 (Manual): the scene and its Empty."""
    import bpy

    scene = Scene()
    bpy.ops.molod.open_lod(filepath=str(lod))
    holder = bpy.context.active_object
    holder.molod.lod_mode, holder.molod.basic_level, holder.molod.render_level = \
        "MANUAL", 2, 2.0
    return scene, holder


def _render_size(scene, width, height):
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100


def test_realize_turns_the_cameras_selection_into_points_with_radius_and_colour(
        lod_1f2n_flat, tmp_path):
    import bpy

    scene, holder = _level_2_scene(lod_1f2n_flat)
    scene.scene.camera.location = (0, 0, 6)
    _render_size(scene.scene, 320, 240)
    drawn = _rendered_by_camera(scene)
    assert 0 < drawn["points_drawn"] < 283_800
    assert bpy.ops.molod.realize() == {"FINISHED"}
    points = bpy.data.objects["1f2n-assembly1-flat (realized)"]
    mesh = points.data
    # the render skips hidden blocks; Realize keeps them (other views, reflections, shadows)
    assert set(drawn["points_drawn_per_level"]) == {"2"}
    assert len(mesh.vertices) == drawn["points_selected"] >= drawn["points_drawn"]
    radius = np.zeros(len(mesh.vertices), np.float32)
    mesh.attributes["radius"].data.foreach_get("value", radius)
    assert radius.min() > 1.0 and radius.max() < 40.0  # level-2 clusters, Å
    colour = np.zeros(4 * len(mesh.vertices), np.float32)
    mesh.attributes["colour"].data.foreach_get("color", colour)
    assert np.all(colour.reshape(-1, 4)[:, 3] == 1.0) and colour.reshape(-1, 4)[:, :3].std() > 0
    assert points.modifiers["molod points"].node_group.name == "molod points"
    # the points sit where the data set is: centred on its origin, in its object space
    position = np.zeros(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", position)
    centre = position.reshape(-1, 3).mean(axis=0)
    assert np.abs(centre).max() < 0.3 * holder.empty_display_size
    assert np.allclose(np.array(points.matrix_world), np.array(holder.matrix_world))

    # Cycles draws the realized points where MOLOD draws the spheres
    from molod_addon.blender import engine

    ours = engine.last_frame["colour"][..., 3] > 0.5
    cycles = _cycles_alpha(scene, tmp_path / "cycles.png") > 0.5
    iou = (ours & cycles).sum() / (ours | cycles).sum()
    assert ours.sum() > 2000 and iou > 0.9


def test_realize_of_an_instanced_file_places_one_prototype_at_every_copy(lod_1f2n, tmp_path):
    import bpy

    from molod_addon.core.dataset import Dataset

    scene, holder = _level_2_scene(lod_1f2n)
    holder.molod.basic_level, holder.molod.render_level = 0, 0.0  # every atom
    holder.molod.colour_scheme = "ELEMENT"  # its copies look alike (by chain: 4 classes)
    scene.scene.camera.location = (0, 0, 12)  # the whole capsid in view
    _render_size(scene.scene, 160, 120)
    drawn = _rendered_by_camera(scene)
    assert drawn["points_selected"] == 283_800
    assert bpy.ops.molod.realize() == {"FINISHED"}
    root = bpy.data.objects["1f2n-assembly1 (realized)"]
    assert root.type == "EMPTY" and root["molod_realized_for"] == "frames 1–250"
    assert np.allclose(np.array(root.matrix_world), np.array(holder.matrix_world))
    # one stored page at one level in one colour: one prototype, one object placing it
    (copies,) = root.children
    (prototype,) = copies.children
    assert prototype.hide_render and prototype.hide_viewport
    assert copies.modifiers["molod instances"].node_group.name == "molod instances"

    # what Cycles gets: an instance of the prototype's points at each copy, all sharing them
    depsgraph = bpy.context.evaluated_depsgraph_get()
    instances = [(np.array(i.matrix_world), i.object.data) for i in depsgraph.object_instances
                 if i.is_instance and i.parent.original == copies
                 and isinstance(i.object.data, bpy.types.PointCloud)]
    dataset = Dataset(lod_1f2n)
    assert len(instances) == dataset.n_instances == 60
    assert len({data.as_pointer() for _, data in instances}) == 1
    assert sum(len(data.points) for _, data in instances) == 283_800  # as flattened
    # the memory point: Blender's meshes hold the prototype's atoms and one vertex a copy
    held = sum(len(o.data.vertices) for o in (copies, prototype))
    assert held == 4_730 + 60 < 283_800 / 10
    # the spheres of every instance, in the file's coordinates, fill the atoms' box (1 Å)
    to_file = np.linalg.inv(np.array(holder.matrix_world))
    low, high = np.full(3, np.inf), np.full(3, -np.inf)
    for matrix, data in instances:
        position = np.zeros(3 * len(data.points), np.float32)
        data.attributes["position"].data.foreach_get("vector", position)
        radius = np.zeros(len(data.points), np.float32)
        data.attributes["radius"].data.foreach_get("value", radius)
        local = to_file @ matrix  # prototype (Å) to the data set's object space (Å)
        centre = position.reshape(-1, 3) @ local[:3, :3].T + local[:3, 3]
        centre -= np.array(holder.molod.origin_offset)
        low = np.minimum(low, (centre - radius[:, None]).min(axis=0))
        high = np.maximum(high, (centre + radius[:, None]).max(axis=0))
    atoms_low, atoms_high = dataset.atom_bounds()
    assert np.abs(low - atoms_low).max() < 1.0 and np.abs(high - atoms_high).max() < 1.0

    # Cycles draws the instances where MOLOD draws the spheres (the prototype itself unseen)
    from molod_addon.blender import engine

    ours = engine.last_frame["colour"][..., 3] > 0.5
    cycles = _cycles_alpha(scene, tmp_path / "cycles.png") > 0.5
    iou = (ours & cycles).sum() / (ours | cycles).sum()
    assert ours.sum() > 2000 and iou > 0.9


def test_realize_for_the_frame_range_holds_what_every_frame_of_a_moving_camera_needs(
        lod_1f2n_flat):
    import bpy

    scene, holder = _level_2_scene(lod_1f2n_flat)
    settings = scene.scene
    _render_size(settings, 160, 120)
    camera = settings.camera
    camera.data.clip_end = 0.9  # Blender units: the capsid's near side only
    # a close camera panning across the capsid over three frames: each sees a different part
    for frame, x in ((1, -1.2), (2, 0.0), (3, 1.2)):
        camera.location = (x, 0, 1.9)
        camera.keyframe_insert("location", frame=frame)
    settings.frame_start, settings.frame_end = 1, 3
    settings.frame_set(2)

    def realized(frames):
        assert bpy.ops.molod.realize(frames=frames) == {"FINISHED"}
        points = bpy.context.scene.objects[f"{holder.name} (realized)"]
        position = np.zeros(3 * len(points.data.vertices), np.float32)
        points.data.vertices.foreach_get("co", position)
        said = points["molod_realized_for"]
        bpy.data.objects.remove(points)
        return {tuple(p) for p in position.reshape(-1, 3).round(3)}, said

    each = []
    for frame in (1, 2, 3):
        settings.frame_set(frame)
        each.append(realized("CURRENT"))
    settings.frame_set(2)
    whole, said = realized("RANGE")
    assert said == "frames 1–3" and [s for _, s in each] == ["frame 1", "frame 2", "frame 3"]
    assert settings.frame_current == 2  # left where it was
    frames = [points for points, _ in each]
    assert all(points <= whole for points in frames)  # complete at every frame
    # the middle frame's points lack much of what the first and last frames show (the holes
    # a still's Realize leaves in an animation)
    assert len(frames[0] - frames[1]) > 500 and len(frames[2] - frames[1]) > 500
    assert whole == frames[0] | frames[1] | frames[2]  # and nothing more than they need


def test_realize_of_a_surface_makes_a_mesh_of_the_surface_molod_draws(lod_1f2n, tmp_path):
    import bpy

    from molod_addon.blender import engine

    scene, holder = _level_2_scene(lod_1f2n)
    holder.molod.style, holder.molod.mesh_spacing = "SURFACE", 1.5
    scene.scene.camera.location = (0, 0, 6)
    _render_size(scene.scene, 320, 240)
    drawn = _rendered_by_camera(scene)
    assert bpy.ops.molod.realize() == {"FINISHED"}
    mesh = bpy.data.objects["1f2n-assembly1 (realized)"].data
    # a closed quad mesh (no edge on one face only), smooth, coloured by the points
    assert len(mesh.polygons) > 10_000 and {p.loop_total for p in mesh.polygons} == {4}
    assert all(p.use_smooth for p in mesh.polygons[:100])
    edge_of_loop = np.zeros(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("edge_index", edge_of_loop)
    faces_per_edge = np.bincount(edge_of_loop, minlength=len(mesh.edges))
    assert np.all(faces_per_edge % 2 == 0)
    colour = np.zeros(4 * len(mesh.vertices), np.float32)
    mesh.attributes["colour"].data.foreach_get("color", colour)
    assert colour.reshape(-1, 4)[:, :3].std() > 0
    assert mesh.materials[0].name == "molod colour"
    assert drawn["points_selected"] > 1000
    # Cycles shows the mesh where MOLOD draws the surface
    ours = engine.last_frame["colour"][..., 3] > 0.5
    cycles = _cycles_alpha(scene, tmp_path / "cycles.png") > 0.5
    iou = (ours & cycles).sum() / (ours | cycles).sum()
    assert ours.sum() > 2000 and iou > 0.95


def _cycles_alpha(scene, path):
    """Alpha of a quick Cycles render of the scene camera, row 0 at the bottom."""
    import bpy

    render = scene.scene.render
    render.engine = "CYCLES"
    scene.scene.cycles.samples = 4
    scene.scene.cycles.device = "CPU"
    render.film_transparent = True
    render.image_settings.file_format = "PNG"
    render.image_settings.color_mode = "RGBA"
    render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(str(path))
    pixels = np.zeros(image.size[0] * image.size[1] * 4, np.float32)
    image.pixels.foreach_get(pixels)
    return pixels.reshape(image.size[1], image.size[0], 4)[..., 3]


def _rendered_by_camera(scene):
    import bpy

    from molod_addon.blender import engine

    engine.last_frame.clear()
    bpy.ops.render.render()
    return engine.last_frame["stats"]


def test_the_import_dialog_lists_assemblies_with_their_sizes_without_waiting_for_them():
    import bpy

    from molod_addon.blender import operators
    from molod_addon.blender.operators import _listing, _search_assemblies

    Scene()  # the extension registered
    dialog = SimpleNamespace(filepath=str(data_file("1f2n.cif")))
    assert _search_assemblies(dialog, None, "") == []  # read in a child process: not yet
    assert bpy.app.timers.is_registered(operators._redraw_when_listed)
    assert _listing(dialog.filepath).wait(60) == "done"
    offered = _search_assemblies(dialog, None, "")
    assert offered[0] == ("1", "1: complete icosahedral assembly, 60 copies, 180 chains, "
                               "283,800 atoms") and len(offered) == 6
    assert [entry[0] for entry in _search_assemblies(dialog, None, "4")] == ["4"]
    assert _search_assemblies(SimpleNamespace(filepath="/no/such.cif"), None, "") == []
    # the file browser's confirm button, and the menu entry that names the format
    assert bpy.ops.molod.import_structure.get_rna_type().name == "Import"


def test_a_second_data_set_is_placed_beside_the_first_not_inside_it(lod_1f2n):
    import bpy

    from molod_addon.blender.scene import dataset_box
    from molod_addon.core.placement import world_box

    Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    first = bpy.context.active_object
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    second = bpy.context.active_object
    one, two = world_box(*dataset_box(first)), world_box(*dataset_box(second))
    assert tuple(first.location) == tuple(bpy.context.scene.cursor.location)
    gap = two[0, 0] - one[1, 0]
    width = one[1, 0] - one[0, 0]
    assert 0 < gap < 0.25 * width  # beside it, not far off
    assert np.allclose(second.location[1:], first.location[1:])


def test_place_lattice_puts_copies_side_by_side_that_share_the_file(lod_1f2n):
    import bpy

    from molod_addon.blender.scene import open_dataset

    Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    first = bpy.context.active_object
    first.rotation_euler = (0.0, 0.0, np.pi / 2)  # the lattice follows the object's axes
    first.molod.colour_scheme = "CHAIN"
    assert bpy.ops.molod.place_lattice(count=2) == {"FINISHED"}
    copies = [obj for obj in bpy.data.objects if obj.molod.lod_path == first.molod.lod_path]
    assert len(copies) == 8
    assert sorted(obj.name for obj in copies if obj is not first) == sorted(
        f"{first.name} [{x},{y},{z}]" for x in (0, 1) for y in (0, 1) for z in (0, 1))[1:]
    assert all(obj.molod.colour_scheme == "CHAIN" for obj in copies)  # the settings go along
    bounds = open_dataset(first.molod.lod_path).metadata["bounds"]
    size = (np.array(bounds["max"]) - np.array(bounds["min"])) * first.scale[0]  # the atoms'
    # turned by 90° about z, the object's x axis is the world's y: its copy [1,0,0] lies
    # beside it along y, spaced by the atoms' bounds
    beside = bpy.data.objects[f"{first.name} [1,0,0]"]
    assert np.allclose(beside.location - first.location, [0.0, size[0], 0.0], atol=1e-6)
    corner = bpy.data.objects[f"{first.name} [1,1,1]"]
    assert np.allclose(corner.location - first.location, [-size[1], size[0], size[2]],
                       atol=1e-6)
    assert all(np.allclose(obj.rotation_euler, first.rotation_euler) for obj in copies)


def test_a_pdb_id_without_online_access_is_refused_with_the_reason():
    import bpy

    Scene()
    assert not bpy.app.online_access  # background mode without --online-mode
    with pytest.raises(RuntimeError, match="1F2N: fetching from the PDB needs online access"):
        bpy.ops.molod.import_structure(pdb_id="1F2N")


@pytest.fixture
def online_access():
    """Blender's online access on (Preferences > System), as a user allows it; off again
    after the test."""
    import bpy

    system = bpy.context.preferences.system
    system.use_online_access = True
    assert bpy.app.online_access
    yield
    system.use_online_access = False


def test_a_pdb_id_is_fetched_as_the_imports_first_stage_or_refused_in_one_line(
        saved_scene, tmp_path, online_access, monkeypatch):
    import functools
    import http.server
    import socket
    import threading

    import bpy

    from molod_addon.blender import operators

    def objects():
        return sorted(o.name for o in bpy.data.objects)

    with pytest.raises(RuntimeError, match=r"1A is not a PDB ID \(4 characters"):
        bpy.ops.molod.import_structure(pdb_id="1A", cache_location="BLEND")
    with socket.socket() as probe:  # a local port nothing listens on: the PDB unreachable
        probe.bind(("127.0.0.1", 0))
        closed = probe.getsockname()[1]
    monkeypatch.setattr(operators, "_PDB_URL", f"http://127.0.0.1:{closed}/")
    with pytest.raises(RuntimeError) as raised:
        bpy.ops.molod.import_structure(pdb_id="1f2n", cache_location="BLEND")
    assert str(raised.value).strip() == (
        "Error: cannot reach the PDB to fetch 1F2N: 127.0.0.1 refused the connection")
    assert objects() == ["camera"] and list((tmp_path / "molod_cache" / "pdb").iterdir()) == []
    # a local PDB serving the real file of ../shared/data (404 for anything else)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler,
                                directory=str(data_file("1f2n.bcif").parent))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        monkeypatch.setattr(operators, "_PDB_URL", f"http://127.0.0.1:{server.server_port}/")
        with pytest.raises(RuntimeError, match="^Error: no PDB entry 9ZZZ$"):
            bpy.ops.molod.import_structure(pdb_id="9zzz", cache_location="BLEND")
        assert bpy.ops.molod.import_structure(pdb_id="1f2n", cache_location="BLEND") == \
            {"FINISHED"}
    finally:
        server.shutdown()
        server.server_close()
    assert objects() == ["1F2N", "camera"]
    fetched = tmp_path / "molod_cache" / "pdb" / "1f2n.bcif"
    assert fetched.read_bytes() == data_file("1f2n.bcif").read_bytes()
    assert [p.name for p in fetched.parent.iterdir()] == ["1f2n.bcif"]  # no partial file
    # fetched once: the next import reads the cache, with the server gone
    assert bpy.ops.molod.import_structure(pdb_id="1F2N", cache_location="BLEND") == {"FINISHED"}


def _box_in_camera(scene, holder):
    """The data set's box corners in the scene camera's frame: pixels (x, y) and depth."""
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    from molod_addon.blender.scene import dataset_box
    from molod_addon.core.framing import box_points

    box_min, box_max, model = dataset_box(holder)
    seen = np.array([world_to_camera_view(scene, scene.camera, Vector(p))
                     for p in box_points(box_min.min(0)[None], box_max.max(0)[None], model)])
    size = np.array([scene.render.resolution_x, scene.render.resolution_y])
    return seen[:, :2] * size, seen[:, 2], size


@pytest.mark.parametrize("camera_type, fit, size, shift", [
    ("PERSP", "AUTO", (1920, 1080), (0, 0)),
    ("PERSP", "VERTICAL", (600, 1000), (0.1, -0.05)),
    ("ORTHO", "HORIZONTAL", (800, 600), (0, 0.1)),
    ("ORTHO", "AUTO", (500, 900), (0, 0)),
], ids=["perspective", "portrait-shifted", "orthographic", "orthographic-portrait"])
def test_frame_with_camera_fills_the_cameras_frame_with_the_selected_data_sets(
        tmp_path, camera_type, fit, size, shift):
    import bpy

    scene = Scene().scene
    rng = np.random.default_rng(7)
    lod = atoms_lod(tmp_path / "slab.lod", rng.uniform([0, 0, 0], [80, 40, 20], (300, 3)))
    with pytest.raises(RuntimeError, match="Select a data set"):
        bpy.ops.molod.camera_frame_selected()
    bpy.ops.molod.open_lod(filepath=str(lod))
    holder = bpy.context.active_object
    holder.rotation_euler = (0.3, -0.2, 0.9)
    camera = scene.camera
    camera.rotation_euler = (1.1, 0.1, 0.8)
    camera.data.type, camera.data.sensor_fit = camera_type, fit
    camera.data.shift_x, camera.data.shift_y = shift
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    bpy.context.view_layer.update()
    rotation = np.array(camera.matrix_world.to_3x3())
    assert bpy.ops.molod.camera_frame_selected() == {"FINISHED"}
    bpy.context.view_layer.update()
    pixels, depth, size = _box_in_camera(scene, holder)
    low, high = pixels.min(axis=0), pixels.max(axis=0)
    assert np.all(low > -1) and np.all(high < size + 1), (low, high)
    assert ((np.abs(low) < 1) & (np.abs(high - size) < 1)).any(), (low, high)  # fills it
    assert np.allclose(np.array(camera.matrix_world.to_3x3()), rotation)  # same direction
    assert camera.data.clip_start < depth.min() and depth.max() < camera.data.clip_end


def test_frame_with_camera_adds_a_camera_to_a_scene_without_one(tmp_path):
    import bpy

    scene = Scene().scene
    bpy.data.objects.remove(scene.camera)
    bpy.ops.molod.open_lod(filepath=str(atoms_lod(tmp_path / "one.lod", [[0, 0, 0], [9, 3, 1]])))
    assert bpy.ops.molod.camera_frame_selected() == {"FINISHED"}
    assert scene.camera is not None and scene.camera.type == "CAMERA"
    pixels, _, size = _box_in_camera(scene, bpy.context.active_object)
    assert np.all(pixels.min(axis=0) > -1) and np.all(pixels.max(axis=0) < size + 1)


def test_distance_mode_shows_how_far_the_view_is_in_angstrom(tmp_path):
    import bpy
    from mathutils import Matrix

    from molod_addon.blender import ui

    Scene()
    bpy.ops.molod.open_lod(filepath=str(atoms_lod(tmp_path / "two.lod", [[0, 0, 0], [0, 0, 40]])))
    holder = bpy.context.active_object  # at the origin, its centre there, 1 unit = 100 Å
    labels = []
    column = SimpleNamespace(label=lambda text, icon="NONE": labels.append(text))
    layout = SimpleNamespace(column=lambda align=False: column)
    view = Matrix.Translation((0, 0, -5))  # 5 units (500 Å) above the origin, looking down
    ui._draw_view_distance(layout, SimpleNamespace(region_data=SimpleNamespace(
        view_matrix=view), active_object=holder))
    # the box of the two carbon atoms (radius 1.7 Å) reaches 21.7 Å above the centre
    assert labels == ["View is 500 Å from the centre", "and 478 Å from the nearest page"]

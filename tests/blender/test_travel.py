"""A .blend that travels, in the bpy wheel (real Blender, background mode, real renders
through the MOLOD engine): collecting the data sets' .lod files beside the .blend, what a
data set whose .lod is missing says (F12, the viewport, a background render in a process of
its own), Rebuild from the structure file a data set keeps, and a .blend rendered in another
folder under another user's HOME."""

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod, camera_at, perspective
from conftest import ROOT, data_file

#: A background render in a fresh Python with the bpy module, as a render farm's worker
#: runs one: molod registered, the .blend opened, the scene camera rendered to PNG(s).
RENDER_SCRIPT = textwrap.dedent('''
    import json, sys
    import bpy
    import molod_addon
    from molod_addon.blender import engine

    blend, output, frames = sys.argv[1], sys.argv[2], int(sys.argv[3])
    molod_addon.register()
    bpy.ops.wm.open_mainfile(filepath=blend)
    scene = bpy.context.scene
    scene.render.filepath = output
    if frames == 1:
        bpy.ops.render.render(write_still=True)
    else:
        scene.frame_start, scene.frame_end = 1, frames
        bpy.ops.render.render(animation=True)
    print("STATS " + json.dumps(engine.last_frame["stats"]))
    molod_addon.unregister()
''')


def _render_elsewhere(blend, output, home, frames=1):
    """Render `blend` in a fresh process whose HOME is `home` and whose environment names
    no Blender folder (no user configuration, no molod user cache): stderr and the frame's
    statistics."""
    env = {"PATH": "/usr/bin:/bin", "HOME": str(home), "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", RENDER_SCRIPT, str(blend), str(output),
                           str(frames)], cwd=home, env=env, capture_output=True, text=True,
                          timeout=600)
    stats = [line for line in done.stdout.splitlines() if line.startswith("STATS ")]
    assert done.returncode == 0 and stats, f"render failed:\n{done.stdout}\n{done.stderr}"
    return done.stderr, json.loads(stats[-1].removeprefix("STATS "))


def _pixels(png):
    from PIL import Image

    with Image.open(png) as image:
        return np.asarray(image.convert("RGBA"))


def _lod(path, position):
    """A .lod of atoms at `position` (Å) at `path`, its folder made."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return atoms_lod(path, position)


def _molod_lines(text):
    return [line for line in text.splitlines() if line.startswith("molod: ")]


def _save(path):
    import bpy

    path.parent.mkdir(parents=True, exist_ok=True)
    assert bpy.ops.wm.save_as_mainfile(filepath=str(path)) == {"FINISHED"}


def _library_with_a_data_set(folder):
    """A .blend in `folder` holding a data set "shelved" whose .lod lies beside it (so
    stored as //shelved.lod, relative to that library)."""
    import bpy

    scene = Scene()
    holder = scene.add(_lod(folder / "shelved.lod", [[0, 0, 0], [3, 0, 0]]))
    holder.name = "shelved"
    _save(folder / "library.blend")
    assert holder.molod.lod_path == "//shelved.lod"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return folder / "library.blend"


def test_collect_copies_each_lod_once_beside_the_blend_with_relative_paths_and_counts(
        lod_1f2n, tmp_path, capfd):
    import bpy

    library = _library_with_a_data_set(tmp_path / "shelf")
    scene = Scene()
    project = tmp_path / "project"
    _save(project / "scene.blend")
    # 1f2n twice (one file), two different files both named one.lod, one inside the
    # project already, one missing, and one data set linked from the library
    cache = tmp_path / "user-cache"
    cache.mkdir()
    shutil.copy(lod_1f2n, cache / "1f2n-assembly1.lod")
    capsid = scene.add(cache / "1f2n-assembly1.lod", scale=0.01)
    twin = capsid.copy()
    scene.scene.collection.objects.link(twin)
    first = scene.add(_lod(tmp_path / "a" / "one.lod", [[0, 0, 0]]), location=(5, 0, 0))
    second = scene.add(_lod(tmp_path / "b" / "one.lod", [[0, 0, 0], [2, 0, 0]]),
                       location=(-5, 0, 0))
    near = scene.add(_lod(project / "data" / "near.lod", [[1, 1, 1]]))
    gone = scene.add(tmp_path / "nowhere" / "gone.lod")
    with bpy.data.libraries.load(str(library), link=True) as (available, linked):
        linked.objects = ["shelved"]
    shelved = linked.objects[0]
    scene.scene.collection.objects.link(shelved)
    assert shelved.library is not None and shelved.molod.lod_path == "//shelved.lod"

    capfd.readouterr()
    assert bpy.ops.molod.collect_lod_files() == {"FINISHED"}
    said = capfd.readouterr().out
    collected = project / "molod_cache"
    assert sorted(p.name for p in collected.iterdir()) == [
        "1f2n-assembly1.lod", "one-2.lod", "one.lod"]  # each file once, no partial file
    assert (collected / "1f2n-assembly1.lod").read_bytes() == lod_1f2n.read_bytes()
    assert capsid.molod.lod_path == twin.molod.lod_path == "//molod_cache/1f2n-assembly1.lod"
    pointed = {first.molod.lod_path, second.molod.lod_path}
    assert pointed == {"//molod_cache/one.lod", "//molod_cache/one-2.lod"}
    for holder, original in ((first, tmp_path / "a" / "one.lod"),
                             (second, tmp_path / "b" / "one.lod")):
        assert (open(bpy.path.abspath(holder.molod.lod_path), "rb").read()
                == original.read_bytes())
    assert near.molod.lod_path == "//data/near.lod"  # stays where it is, now relative
    assert gone.molod.lod_path == str(tmp_path / "nowhere" / "gone.lod")
    assert shelved.molod.lod_path == "//shelved.lod"  # its library's, left to it
    assert not (collected / "shelved.lod").exists()
    [line] = [line for line in said.splitlines() if "molod:" in line]
    assert re.fullmatch(
        r"Warning: molod: copied 3 \.lod files \(\d+\.\d MB in \d+\.\d s\) into "
        r"//molod_cache/ for 5 data sets; 1 file already beside the \.blend; 1 missing, left "
        rf"as it is: {re.escape(str(tmp_path / 'nowhere' / 'gone.lod'))} \('gone'\); "
        r"1 linked data set left to its library's \.blend", line), line

    # again: everything is beside the .blend now, nothing is copied
    stamps = {p.name: p.stat().st_mtime_ns for p in collected.iterdir()}
    bpy.ops.molod.collect_lod_files()
    assert ("molod: 4 files already beside the .blend for 5 data sets; 1 missing"
            in capfd.readouterr().out)
    assert {p.name: p.stat().st_mtime_ns for p in collected.iterdir()} == stamps

    # saved and opened again, the collected data sets draw from the copies
    names = capsid.name, first.name
    _save(project / "scene.blend")
    bpy.ops.wm.open_mainfile(filepath=str(project / "scene.blend"))
    for name in names:
        assert bpy.data.objects[name].molod.lod_path.startswith("//molod_cache/")
    view, projection = camera_at(800), perspective(np.radians(40), 1.0, 1, 5000)
    frame = scene.render(view, projection, (64, 64))
    assert frame["stats"]["points_total"] == 2 * 283_800 + 1 + 2 + 1 + 2


def test_collect_needs_a_saved_blend():
    import bpy

    Scene()
    with pytest.raises(RuntimeError, match="Save the .blend first"):
        bpy.ops.molod.collect_lod_files()


def test_open_lod_keeps_what_the_file_was_built_from(lod_1f2n, lod_1f2n_flat, tmp_path):
    import bpy

    Scene()
    kept = {}
    for lod in (lod_1f2n, lod_1f2n_flat, _lod(tmp_path / "script.lod", [[0, 0, 0]])):
        bpy.ops.molod.open_lod(filepath=str(lod))
        source = bpy.context.active_object.molod.source
        kept[lod.name] = (source.path, source.sha256, source.parameters(), source.kept)
    from molod_addon.core.import_job import BuildParameters
    from preprocess.lodparts import file_sha256

    structure = str(data_file("1f2n.cif").resolve())
    sha256 = file_sha256(data_file("1f2n.cif"))
    assert kept["1f2n-assembly1.lod"] == (structure, sha256, BuildParameters("1"), True)
    assert kept["1f2n-assembly1-flat.lod"] == (
        structure, sha256, BuildParameters("1", instanced=False), True)
    assert kept["script.lod"][3] is False  # built from atoms, not a structure file


@pytest.fixture
def imported(tmp_path):
    """1f2n's deposited model imported beside a saved .blend from a copy of 1f2n.cif in
    the project's folder, with a one-atom data set beside it: (scene, the imported data
    set, its .lod's bytes, the structure file)."""
    import bpy

    scene = Scene()
    _save(tmp_path / "project" / "scene.blend")
    structure = tmp_path / "project" / "structures" / "1f2n.cif"
    structure.parent.mkdir()
    shutil.copy(data_file("1f2n.cif"), structure)
    assert bpy.ops.molod.import_structure(filepath=str(structure),
                                          max_atoms_per_page=1024) == {"FINISHED"}
    holder = bpy.data.objects["1f2n"]
    holder.location = (0, 0, 0)
    scene.add(_lod(tmp_path / "project" / "one.lod", [[0, 0, 0]]), location=(4, 0, 0))
    _save(tmp_path / "project" / "scene.blend")
    with open(bpy.path.abspath(holder.molod.lod_path), "rb") as lod:
        return scene, holder, lod.read(), structure


def _view():
    return camera_at(600, x=2), perspective(np.radians(40), 1.0, 1, 5000)


def test_an_import_into_a_saved_blend_caches_beside_it_and_keeps_its_source(imported):
    scene, holder, built, structure = imported
    source = holder.molod.source
    assert holder.molod.lod_path.startswith("//molod_cache/1f2n-")  # the default, saved
    assert source.path == "//structures/1f2n.cif"  # beside the .blend: relative
    assert source.assembly == "" and source.max_atoms_per_page == 1024
    assert (source.method, source.altloc, source.model) == ("centroid", "first", 1)
    from preprocess.lodparts import file_sha256

    assert source.sha256 == file_sha256(structure)


def test_a_missing_lod_is_said_once_in_f12_and_the_viewport_and_the_rest_is_drawn(
        imported, capfd):
    import bpy
    import gpu

    from molod_addon.blender import viewport

    scene, holder, built, structure = imported
    view, projection = _view()
    assert scene.render(view, projection, (64, 64))["stats"]["points_total"] == 4730 + 1
    lod = bpy.path.abspath(holder.molod.lod_path)
    os.remove(lod)
    line = (f"{lod}: the .lod file of '1f2n' is missing; Rebuild in the molod sidebar makes "
            f"it again from {structure}")
    capfd.readouterr()
    for _ in range(2):  # F12 twice: no error, the rest drawn, the line said once
        frame = scene.render(view, projection, (64, 64))
        assert frame["stats"]["points_total"] == 1 and frame["stats"]["points_drawn"] == 1
    assert _molod_lines(capfd.readouterr().err) == [f"molod: warning: {line}"]

    size = (64, 64)
    for _ in range(2):  # two redraws of a 3D view
        offscreen = gpu.types.GPUOffScreen(*size, format="RGBA16F")
        with offscreen.bind():
            framebuffer = gpu.state.active_framebuffer_get()
            framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            stats = viewport.draw_scene(bpy.context.evaluated_depsgraph_get(), view,
                                        projection, size, framebuffer)
        offscreen.free()
        assert stats.points_drawn == 1 and viewport.last_errors == [line]
    assert _molod_lines(capfd.readouterr().out) == [f"molod: {line}"]


def test_rebuild_makes_the_file_again_byte_for_byte_and_it_draws_again(imported):
    import bpy

    scene, holder, built, structure = imported
    lod = bpy.path.abspath(holder.molod.lod_path)
    os.remove(lod)
    bpy.context.view_layer.objects.active = holder
    assert bpy.ops.molod.rebuild_lod() == {"FINISHED"}
    assert open(lod, "rb").read() == built
    assert sorted(os.listdir(os.path.dirname(lod))) == [os.path.basename(lod)]  # no leftovers
    assert holder.molod.lod_path.startswith("//molod_cache/")  # the same place
    frame = scene.render(*_view(), (64, 64))
    assert frame["stats"]["points_total"] == 4730 + 1 and frame["stats"]["points_drawn"] > 1


def test_rebuild_refuses_a_changed_or_missing_structure_file_in_one_line(imported):
    import bpy

    scene, holder, built, structure = imported
    lod = bpy.path.abspath(holder.molod.lod_path)
    os.remove(lod)
    bpy.context.view_layer.objects.active = holder
    from preprocess.lodparts import file_sha256

    kept = holder.molod.source.sha256
    with open(structure, "a") as changed:
        changed.write("# edited since\n")
    with pytest.raises(RuntimeError) as refused:
        bpy.ops.molod.rebuild_lod()
    assert str(refused.value) == (
        f"Error: cannot rebuild {lod}: {structure} is not the file the data set was built "
        f"from: its SHA-256 is {file_sha256(structure)[:16]}…, the data set's "
        f"{kept[:16]}…; nothing built\n")
    os.remove(structure)
    with pytest.raises(RuntimeError) as refused:
        bpy.ops.molod.rebuild_lod()
    assert str(refused.value) == (
        f"Error: cannot rebuild {lod}: its structure file {structure} is missing; point the "
        "data set's Structure file at a copy\n")
    assert os.listdir(os.path.dirname(lod)) == []  # nothing written
    # pointed at a copy of the same bytes, it rebuilds
    holder.molod.source.path = str(data_file("1f2n.cif"))
    assert bpy.ops.molod.rebuild_lod() == {"FINISHED"} and os.path.isfile(lod)


def test_a_background_render_of_a_missing_lod_writes_the_rest_and_says_it_once(imported,
                                                                                tmp_path):
    import bpy

    from molod_addon.blender.scene import CAMERA_OVERRIDE

    scene, holder, built, structure = imported
    view, projection = _view()
    scene.scene[CAMERA_OVERRIDE] = json.dumps({"view": view.tolist(),
                                               "projection": projection.tolist()})
    scene.scene.render.resolution_x = scene.scene.render.resolution_y = 48
    scene.scene.render.resolution_percentage = 100
    _save(tmp_path / "project" / "scene.blend")
    lod = bpy.path.abspath(holder.molod.lod_path)
    os.remove(lod)
    home = tmp_path / "farm-home"
    home.mkdir()
    stderr, stats = _render_elsewhere(tmp_path / "project" / "scene.blend",
                                      tmp_path / "frames" / "frame_", home, frames=3)
    assert _molod_lines(stderr) == [
        f"molod: warning: {lod}: the .lod file of '1f2n' is missing; Rebuild in the molod "
        f"sidebar makes it again from {structure}"]
    assert "Traceback" not in stderr
    assert sorted(os.listdir(tmp_path / "frames")) == [f"frame_000{n}.png" for n in (1, 2, 3)]
    assert stats["points_total"] == 1 and stats["points_drawn"] == 1


def test_a_collected_blend_renders_the_same_frame_in_another_folder_under_another_home(
        lod_1f2n, tmp_path):
    import bpy

    alice = tmp_path / "alice"
    cache = alice / ".config" / "molod-cache"  # the user cache: outside the project
    cache.mkdir(parents=True)
    shutil.copy(lod_1f2n, cache / "1f2n-assembly1.lod")
    scene = Scene()
    project = alice / "project"
    _save(project / "scene.blend")
    bpy.ops.molod.open_lod(filepath=str(cache / "1f2n-assembly1.lod"))
    assert bpy.ops.molod.camera_frame_selected() == {"FINISHED"}
    render = scene.scene.render
    render.resolution_x, render.resolution_y, render.resolution_percentage = 160, 120, 100
    render.film_transparent = False
    scene.scene.molod.ambient_occlusion = True
    _save(project / "scene.blend")
    stderr, original = _render_elsewhere(project / "scene.blend", tmp_path / "original.png",
                                         alice)
    assert not _molod_lines(stderr) and original["points_drawn"] > 10_000

    assert bpy.ops.molod.collect_lod_files() == {"FINISHED"}
    _save(project / "scene.blend")
    elsewhere = tmp_path / "bob" / "renders" / "project"
    shutil.copytree(project, elsewhere)
    shutil.rmtree(alice)  # neither alice's cache nor her project is there for bob
    bob = tmp_path / "bob-home"
    bob.mkdir()
    stderr, travelled = _render_elsewhere(elsewhere / "scene.blend", tmp_path / "bob.png", bob)
    assert not _molod_lines(stderr), stderr
    drawn = ("points_drawn", "points_drawn_per_level", "pages_visible", "pages_total")
    assert {key: travelled[key] for key in drawn} == {key: original[key] for key in drawn}
    before, after = _pixels(tmp_path / "original.png"), _pixels(tmp_path / "bob.png")
    assert before.shape == (120, 160, 4)
    background = before[0, 0]
    assert (before != background).any(axis=-1).mean() > 0.2  # the capsid fills the frame
    assert np.array_equal(before, after)


@pytest.fixture
def local_pdb(monkeypatch):
    """A fresh scene with Blender's online access on (as a user allows it), and the PDB a
    local server of ../shared/data's files (404 for anything else)."""
    import functools
    import http.server
    import threading

    import bpy

    from molod_addon.blender import operators

    handler = functools.partial(http.server.SimpleHTTPRequestHandler,
                                directory=str(data_file("1f2n.bcif").parent))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    monkeypatch.setattr(operators, "_PDB_URL", f"http://127.0.0.1:{server.server_port}/")
    Scene()  # (before online access: factory settings turn it off)
    system = bpy.context.preferences.system
    system.use_online_access = True
    yield server
    system.use_online_access = False
    server.shutdown()
    server.server_close()


def test_rebuild_of_a_pdb_entry_whose_download_is_gone_fetches_it_again(tmp_path, local_pdb):
    import bpy

    _save(tmp_path / "project" / "scene.blend")
    assert bpy.ops.molod.import_structure(pdb_id="1f2n") == {"FINISHED"}
    holder = bpy.data.objects["1F2N"]
    assert holder.molod.source.pdb_id == "1F2N"
    assert holder.molod.source.path == "//molod_cache/pdb/1f2n.bcif"
    lod = bpy.path.abspath(holder.molod.lod_path)
    with open(lod, "rb") as built:
        first = built.read()
    os.remove(lod)
    os.remove(tmp_path / "project" / "molod_cache" / "pdb" / "1f2n.bcif")
    bpy.context.view_layer.objects.active = holder
    assert bpy.ops.molod.rebuild_lod() == {"FINISHED"}
    assert (tmp_path / "project" / "molod_cache" / "pdb" / "1f2n.bcif").read_bytes() == \
        data_file("1f2n.bcif").read_bytes()
    with open(lod, "rb") as rebuilt:
        assert rebuilt.read() == first


def test_rebuild_of_a_file_in_another_users_place_goes_to_this_users_cache(
        lod_1f2n, tmp_path, monkeypatch):
    import bpy

    config = tmp_path / "bob-config"  # this user's Blender configuration folder
    monkeypatch.setenv("BLENDER_USER_CONFIG", str(config))
    scene = Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    holder = bpy.context.active_object
    # as a .blend from another machine names it: a folder that cannot be made here
    (tmp_path / "alice").write_text("a file, where the other machine had a folder")
    holder.molod.lod_path = str(tmp_path / "alice" / "cache" / "1f2n-assembly1.lod")
    assert bpy.ops.molod.rebuild_lod() == {"FINISHED"}
    rebuilt = config / "molod" / "cache" / "1f2n-assembly1.lod"
    assert holder.molod.lod_path == str(rebuilt)
    assert rebuilt.read_bytes() == lod_1f2n.read_bytes()
    frame = scene.render(camera_at(800), perspective(np.radians(40), 1.0, 1, 5000), (64, 64))
    assert frame["stats"]["points_total"] == 283_800

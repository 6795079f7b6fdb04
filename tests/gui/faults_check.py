"""
Bad input, faults and persistence in a real Blender window: the second script that
``tests/gui/run.py`` runs through ``../shared/tools/blender-gui-rig.sh``, in a Blender of its
own (a crash here cannot hide the viewport checks of ``viewport_check.py``).

It installs molod from the zip and imports 1f2n assembly 1 as ``viewport_check.py`` does (whose
helpers it imports: run.py stages that file beside the inputs), turns the Timeline into an Info
editor (operator reports are read from there: select all, copy, the clipboard), then, each step
checking that Blender keeps the user's scene and saying what happened with numbers:

1. imports of a broken mmCIF and of a PDB without atoms (modal; they fail later): no object,
   nothing new in the cache, an error report naming the file;
2. an import of 1sva assembly 1 cancelled with a real Esc key press (xdotool) over the 3D view
   while its workers cluster: the operator ends, no object, no .lod or build folder, no build
   process left, the warning "import cancelled; nothing written";
3. a GPU budget of 0.001 MB: every page drawn at the coarsest level, the molecule still seen;
4. the .lod deleted while open: drawn no more, one line (not one per redraw) naming the data
   set and the structure file Rebuild reads, drawn again when the file is back; deleted
   again, F12 renders the frame and warns in its report, and Rebuild (modal, in the window)
   makes the file again byte for byte;
5. undo and redo over an Open .lod, and over a fresh import, which Blender must not offer
   for Adjust Last Operation (its redo crashed Blender);
6. F3 (Reload Scripts): no orphan draw handler (one molod draw per frame), one molod
   application handler each, the settings kept, the molecule drawn;
7. F12 with the MOLOD engine in the GUI session, and the viewport afterwards;
8. save, close (File > New) and reopen: the data set is back with its settings and drawn;
9. File > Open (without its UI) while an import runs: the build stops, nothing is written.

Every check lands in ``/out/result.json``; screenshots in ``/out``. Inputs (``$MOLOD_SRC``,
default ``/src``): ``config.json`` (``zip``, ``structure``, ``assembly``, ``cancel_structure``,
``cancel_assembly``), the files it names and ``viewport_check.py``.
"""

import os
import shutil
import subprocess
import sys
import time
import traceback
from pathlib import Path

import bpy
import numpy as np

SRC = Path(os.environ.get("MOLOD_SRC", "/src"))
sys.path.insert(0, str(SRC))
import viewport_check as base  # noqa: E402  (staged beside the inputs by run.py)
from viewport_check import (OBJECT_NAME, OUT, PACKAGE, RESULT, V0, Failed, Frames,  # noqa: E402
                            check, note, override, redraw, save, screenshot, set_view, view3d,
                            window)

CANCEL_STRUCTURE = SRC / base.CONFIG["cancel_structure"]
CANCEL_ASSEMBLY = base.CONFIG.get("cancel_assembly", "1")
LOG = OUT / "blender.log"
SCENE_BLEND = OUT / "scene.blend"
USER_OBJECTS = ("Cube", "Camera", "Light")
# what molod's import says when it is cancelled (operators.py)
CANCELLED = "import cancelled; nothing written"
# what a data set whose .lod is missing says (blender/external_data.py), after its name
MISSING = "is missing; Rebuild in the molod sidebar makes it again from"
BROKEN_FILES = {
    # an mmCIF whose atom_site loop is garbage
    "broken.cif": "data_BROKEN\n#\nloop_\n_atom_site.group_PDB\n_atom_site.id\n"
                  "_atom_site.type_symbol\n_atom_site.Cartn_x\nATOM 1 C\nATOM 2\n#\n",
    # a PDB file without ATOM or HETATM records
    "no-atoms.pdb": "HEADER    NO ATOMS\nREMARK   1 THIS FILE HAS NO ATOM RECORDS\nEND\n",
}
SETTINGS = ("origin_offset", "lod_mode", "basic_level", "render_level", "error_pixels",
            "distance_threshold", "distance_tolerance", "target_fps", "gpu_budget_mb",
            "colour_scheme", "coarse_colour", "frustum_culling", "occlusion_culling",
            "debug_overlay")


def module(name):
    """One of the extension's modules, as sys.modules has it now."""
    return sys.modules.get(f"{PACKAGE}.molod_addon.{name}")


# --- what molod draws: every Renderer.draw call ---------------------------------------------

class Draws:
    """Each call of a molod Renderer's draw (any Renderer class, old or new after a reload):
    n (running number), frame (Frames.count when it ran), cls, names and points drawn per data
    set, errors."""

    calls = []
    total = 0
    wrapped = {}  # Renderer class -> its own draw


def watch_renderer():
    """Wrap the draw method of the renderer module's Renderer class (once per class)."""
    cls = module("render.renderer").Renderer
    if cls in Draws.wrapped:
        return cls
    original = cls.draw

    def draw(self, items, *args, **kwargs):
        stats = original(self, items, *args, **kwargs)
        Draws.calls.append({
            "n": Draws.total, "frame": Frames.count, "cls": id(cls), "renderer": id(self),
            "names": [item.name for item in items],
            "points": {item.name: s.points_drawn for item, s in zip(items, stats.items)},
            "uploaded": {item.name: s.pages_uploaded for item, s in zip(items, stats.items)},
            "errors": list(stats.errors)})
        Draws.total += 1
        del Draws.calls[:-500]
        return stats

    cls.draw = draw
    Draws.wrapped[cls] = original
    return cls


def draws_since(mark):
    return [call for call in Draws.calls if call["n"] >= mark]


def last_points(mark, name):
    """Points the last molod draw since `mark` drew of data set `name` (None: not drawn)."""
    calls = draws_since(mark)
    return calls[-1]["points"].get(name) if calls else None


def stats_now(name):
    """The viewport's statistics of `name` after the last frame (a copy), or None."""
    stats = module("blender.viewport").last_stats.get(name)
    return dict(stats) if stats is not None else None


def _level_text(stats):
    return ",".join(f"L{k}:{v:,}" for k, v in sorted(stats["points_drawn_per_level"].items()))


# --- reports: the Info editor ----------------------------------------------------------------

def setup_info():
    """The Timeline at the bottom of the Layout workspace becomes an Info editor."""
    areas = [a for a in window().screen.areas if a.type != "VIEW_3D"]
    timeline = next((a for a in areas if a.type == "DOPESHEET_EDITOR"), None)
    area = timeline or min(areas, key=lambda a: a.y)
    area.type = "INFO"
    RESULT["info_area"] = {"x": area.x, "y": area.y, "width": area.width,
                           "height": area.height}


def _info_override():
    area = next(a for a in window().screen.areas if a.type == "INFO")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(window=window(), area=area, region=region)


def clear_reports():
    try:
        with _info_override():
            bpy.ops.info.select_all(action="SELECT")
            bpy.ops.info.report_delete()
    except RuntimeError as error:  # nothing to delete: the poll may refuse
        if "poll" not in str(error):
            raise


def read_reports():
    """The reports the Info editor lists (every report since the last clear_reports())."""
    wm = bpy.context.window_manager
    wm.clipboard = ""
    try:
        with _info_override():
            bpy.ops.info.select_all(action="SELECT")
            bpy.ops.info.report_copy()
    except RuntimeError as error:
        if "poll" not in str(error):
            raise
    return [line for line in wm.clipboard.splitlines() if line.strip()]


def log_lines(containing):
    """Lines of Blender's stdout and stderr (blender.log) so far that contain `containing`."""
    sys.stdout.flush()
    sys.stderr.flush()
    text = LOG.read_text(errors="replace") if LOG.is_file() else ""
    return [line for line in text.splitlines() if containing in line]


# --- state of the session --------------------------------------------------------------------

def cache_dir():
    return Path(module("blender.operators").user_cache_dir())


def cache_entries():
    """The .lod files and .molod-build-* folders in the extension's user cache."""
    return sorted(p.name for p in cache_dir().iterdir()
                  if p.suffix == ".lod" or p.name.startswith(".molod-build-"))


def scene_lost(*extra):
    """Names of the user's objects (and `extra`) missing from the scene."""
    return [name for name in USER_OBJECTS + (OBJECT_NAME,) + extra
            if name not in bpy.data.objects]


def import_running():
    """molod imports still running, and molod operators still modal in the window."""
    running = list(module("blender.operators")._RUNNING)
    modal = [op.bl_idname for op in getattr(window(), "modal_operators", ())
             if "import_structure" in op.bl_idname.lower()]
    return running, modal


def processes():
    done = subprocess.run(["ps", "-eo", "pid=,ppid=,sid=,args="], capture_output=True,
                          text=True, timeout=30)
    rows = []
    for line in done.stdout.splitlines():
        parts = line.split(None, 3)
        if len(parts) == 4 and parts[0].isdigit():
            rows.append({"pid": int(parts[0]), "ppid": int(parts[1]), "sid": int(parts[2]),
                         "args": parts[3]})
    return rows


def build_processes(session=None):
    """This Blender's `preprocess build` processes and their workers: those of the build's
    own session, and builds descending from this Blender. Builds that others run on the
    machine are not ours to count."""
    rows = processes()
    parent = {row["pid"]: row["ppid"] for row in rows}

    def ours(pid):
        while pid > 1:
            if pid == os.getpid():
                return True
            pid = parent.get(pid, 0)
        return False

    return [p for p in rows
            if (session is not None and p["sid"] == session)
            or ("preprocess" in p["args"] and " build " in p["args"] and ours(p["pid"]))]


def molod_app_handlers():
    """bpy.app.handlers list name -> how many molod functions it holds (non-zero only)."""
    counts = {}
    for attribute in dir(bpy.app.handlers):
        handlers = getattr(bpy.app.handlers, attribute)
        if isinstance(handlers, list):
            n = sum("molod" in getattr(f, "__module__", "") for f in handlers)
            if n:
                counts[attribute] = n
    return counts


def import_menu_entries():
    """molod's draw functions in File > Import."""
    functions = bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    return sum("molod" in getattr(f, "__module__", "") for f in functions)


def settings_of(name):
    obj = bpy.data.objects[name]
    values = {}
    for key in SETTINGS:
        value = getattr(obj.molod, key)
        if key == "origin_offset":
            value = [round(v, 4) for v in value]
        elif isinstance(value, float):
            value = round(value, 5)
        values[key] = value
    values["location"] = [round(v, 5) for v in obj.location]
    values["scale"] = [round(v, 6) for v in obj.scale]
    values["empty_display"] = [obj.empty_display_type, round(obj.empty_display_size, 3)]
    return values


def lod_file(name):
    return Path(bpy.path.abspath(bpy.data.objects[name].molod.lod_path)).resolve()


# --- the X display ---------------------------------------------------------------------------

def view_centre_on_screen():
    """The 3D view's centre in X screen coordinates (the window fills the screen)."""
    _, region, _ = view3d()
    win = window()
    return (win.x + region.x + region.width // 2,
            win.height - (region.y + region.height // 2) - win.y)


def press(key, at=None):
    """A real key press from the X server (xdotool), the pointer at `at` first."""
    command = ["xdotool"]
    if at is not None:
        command += ["mousemove", str(at[0]), str(at[1]), "sleep", "0.2"]
    command += ["key", key]
    done = subprocess.run(command, capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise Failed(f"{' '.join(command)} exited {done.returncode}: {done.stderr.strip()}")


def status_bar(full):
    """The status bar's pixels (below every area of the screen) from Frames.full, the left
    half (where the status text and the key hints go)."""
    bottom = min(a.y for a in window().screen.areas)
    return full[:bottom, :full.shape[1] // 2, :3].copy()


def fraction_differing(a, b, levels=12):
    if a.shape != b.shape:
        return 1.0
    return float((np.abs(a.astype(np.int32) - b).max(-1) > levels).mean())


# --- the steps ---------------------------------------------------------------------------------

def broken_imports():
    folder = OUT / "inputs"
    folder.mkdir(exist_ok=True)
    for name, text in BROKEN_FILES.items():
        path = folder / name
        path.write_text(text)
        cache_before = cache_entries()
        objects_before = set(bpy.data.objects.keys())
        clear_reports()
        started = time.time()
        raised = None
        try:
            with override():
                returned = bpy.ops.molod.import_structure(filepath=str(path),
                                                          cache_location="USER")
        except RuntimeError as error:  # a report of an error before the build started
            returned, raised = {"RAISED"}, str(error)
        while any(import_running()):
            if time.time() - started > 60:
                raise Failed(f"the import of {name} still runs after 60 s")
            yield 0.1
        ended_s = time.time() - started
        yield from redraw()
        reports = read_reports()
        naming = [line for line in reports if str(path) in line]
        logged = log_lines(str(path))
        added = sorted(set(bpy.data.objects.keys()) - objects_before)
        new_cache = sorted(set(cache_entries()) - set(cache_before))
        lost = scene_lost()
        shot = f"broken-import-{path.suffix[1:]}"
        yield from screenshot(shot)
        check(f"broken file ({name}): the import fails, says so naming the file, adds nothing",
              (returned == {"RUNNING_MODAL"} or raised) and naming and not added
              and not new_cache and not lost,
              f"operator returned {sorted(returned)}{f' ({raised})' if raised else ''}, ended "
              f"after {ended_s:.1f} s; Info editor reports naming the file: {naming or reports}; "
              f"blender.log lines naming it: {logged[-3:]}; objects added: {added}; new in the "
              f"cache: {new_cache}; user objects missing: {lost}; screenshot {shot}.png")
    press("Escape", view_centre_on_screen())  # closes the error popup, if one is open
    yield 0.5


def cancelled_import():
    operators = module("blender.operators")
    source = CANCEL_STRUCTURE
    cache_before = cache_entries()
    objects_before = set(bpy.data.objects.keys())
    at = view_centre_on_screen()
    press("Escape", at)  # the pointer over the 3D view; closes any popup left open
    yield 0.5
    clear_reports()
    yield from redraw()
    yield from screenshot("cancel-before")
    bar_before = status_bar(Frames.full)
    started = time.time()
    with override():
        # flattened, so that the build runs long enough to be cancelled (instanced: seconds)
        returned = bpy.ops.molod.import_structure(filepath=str(source), assembly=CANCEL_ASSEMBLY,
                                                  cache_location="USER", instanced=False)
    jobs = list(operators._RUNNING)
    if returned != {"RUNNING_MODAL"} or len(jobs) != 1:
        check("Esc cancels a running import", False,
              f"the import of {source.name} returned {sorted(returned)}; running: {len(jobs)}")
        return
    job = jobs[0]
    while job.stage != "clustering pages" or job.fraction < 0.15:
        if job.state != "running":  # (the operator polls the job on its timer)
            check("Esc cancels a running import", False,
                  f"the build of {source.name} ended '{job.state}' before it could be "
                  f"cancelled: {job.error}")
            return
        if time.time() - started > 120:
            raise Failed(f"the build of {source.name} did not reach clustering in 120 s")
        yield 0.1
    running_s = time.time() - started
    # F3 while the import runs: Blender refuses (its modal operator would lose its class)
    handle = module("blender.viewport")._handle
    refused = None
    try:
        with override():
            reloaded = bpy.ops.script.reload()
    except RuntimeError as error:
        reloaded, refused = {"RAISED"}, str(error).strip()
    yield 1.0
    f3_ok = (refused is not None and job.state == "running"
             and module("blender.viewport")._handle is handle and list(operators._RUNNING) == [job])
    check("F3 while an import runs is refused with a message; the import goes on",
          f3_ok, f"script.reload: {sorted(reloaded)}: {refused}; 1 s later the build is "
          f"'{job.state}' ({job.stage} {100 * job.fraction:.0f} %), molod's draw handler "
          f"{'unchanged' if module('blender.viewport')._handle is handle else 'replaced'}")
    if not f3_ok and job.state != "running":
        return
    children = build_processes(job.pid)
    workdirs = [n for n in cache_entries() if n.startswith(".molod-build-")]
    yield from screenshot("cancel-during")
    bar_during = status_bar(Frames.full)
    stage = f"{job.stage} {100 * job.fraction:.0f} %"
    pressed = time.time()
    press("Escape", at)
    while any(import_running()):
        if time.time() - pressed > 30:
            raise Failed(f"the import still runs 30 s after Esc (job {job.state})")
        yield 0.05
    ended_s = time.time() - pressed
    left = build_processes(job.pid)
    while left and time.time() - pressed < 10:
        yield 0.2
        left = build_processes(job.pid)
    gone_s = time.time() - pressed
    yield from redraw()
    reports = read_reports()
    warned = [line for line in reports if CANCELLED in line and str(source) in line]
    logged = log_lines(CANCELLED)
    added = sorted(set(bpy.data.objects.keys()) - objects_before)
    new_cache = sorted(set(cache_entries()) - set(cache_before))
    lost = scene_lost()
    # the status bar shows the import's progress, then its own content again (once the
    # report's banner has gone)
    during_vs_before = fraction_differing(bar_during, bar_before)
    after_vs_before = 1.0
    waited = time.time()
    shots = 0
    while time.time() - waited < 15:
        yield from screenshot("cancel-after")
        shots += 1
        after_vs_before = fraction_differing(status_bar(Frames.full), bar_before)
        if after_vs_before < 0.002:
            break
        yield 1.0
    restored_s = time.time() - pressed
    check("Esc over the 3D view cancels a running import at once",
          job.state == "cancelled" and not any(import_running()) and ended_s < 5,
          f"{source.name} assembly {CANCEL_ASSEMBLY} built for {running_s:.1f} s ({stage}, "
          f"{len(children)} build processes in its session, work folder {workdirs}); Esc "
          f"pressed with xdotool at {at}: the operator ended {ended_s:.2f} s later, job "
          f"'{job.state}', running imports {len(operators._RUNNING)}, modal molod operators "
          f"{import_running()[1]}")
    check("a cancelled import leaves no object, no .lod, no build folder, no process",
          len(children) >= 1 and not left and not added and not new_cache and not lost,
          f"build processes left {gone_s:.1f} s after Esc: {[p['args'][:60] for p in left]} "
          f"(of {len(children)} before); objects added: {added}; new in the cache: "
          f"{new_cache}; user objects missing: {lost}")
    check(f"a cancelled import says '{CANCELLED}' naming the file",
          bool(warned),
          f"Info editor reports: {reports}; blender.log: {logged[-2:]}")
    check("the status bar shows the import's progress and is cleared when it ends",
          during_vs_before > 0.002 and after_vs_before < 0.002,
          f"status bar (left half) differing from before the import: {during_vs_before:.2%} "
          f"while it ran (cancel-during.png), {after_vs_before:.2%} {restored_s:.1f} s after "
          f"Esc ({shots} screenshots, cancel-after.png)")


def tiny_budget():
    name = OBJECT_NAME
    obj = bpy.data.objects[name]
    obj.hide_set(False)
    set_view(**V0)
    saved = obj.molod.gpu_budget_mb
    n_levels = module("blender.scene").open_dataset(obj.molod.lod_path).n_levels
    top = str(n_levels - 1)
    yield from redraw()
    normal = stats_now(name)
    obj.hide_set(True)
    yield from redraw()
    yield from screenshot("budget-hidden")
    hidden = Frames.shot[..., :3].copy()
    obj.hide_set(False)
    obj.molod.gpu_budget_mb = 0.001
    mark = Draws.total
    raised = None
    try:
        yield from redraw(capture={"molod"})
        yield from redraw()  # and an unchanged redraw
    except Failed as error:
        raised = str(error)
    tiny = stats_now(name) or {}
    errors = list(module("blender.viewport").last_errors)
    yield from screenshot("budget-tiny")
    seen = int((np.abs(Frames.shot[..., :3] - hidden).max(-1) > 12).sum())
    colour = Frames.captured.get("molod_colour")
    covered = int((colour[..., 3] > 0).sum()) if colour is not None else 0
    check("a GPU budget of 0.001 MB draws every page at the coarsest level, without error",
          raised is None and tiny.get("pages_visible", 0) > 0
          and tiny.get("pages_overflow") == tiny.get("pages_visible")
          and set(tiny.get("points_drawn_per_level", {})) == {top}
          and tiny.get("points_selected") == tiny.get("pages_visible")
          and tiny.get("slots") == 0 and not errors and len(draws_since(mark)) >= 2,
          f"{raised or ''}budget 0.001 MB: {tiny.get('points_selected')} points selected, "
          f"drawn {tiny.get('points_drawn')} (the rest hidden behind them) "
          f"({_level_text(tiny) if tiny else '-'}; level {top} is the coarsest), pages visible "
          f"{tiny.get('pages_visible')}, over the budget {tiny.get('pages_overflow')}, slots "
          f"{tiny.get('slots')}, GPU {tiny.get('gpu_bytes', 0) / 1e3:.1f} kB, uploaded "
          f"{tiny.get('pages_uploaded')}; errors {errors}; with 2048 MB: "
          f"{normal['points_drawn']:,} points ({_level_text(normal)})")
    check("with the tiny budget the molecule is still seen in the screenshot",
          seen > 2000 and covered > 2000,
          f"{seen} pixels differ from the view without it (budget-tiny.png vs "
          f"budget-hidden.png); molod's frame covers {covered} pixels")
    # the sidebar says so
    _, _, space = view3d()
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    yield from sidebar_screenshot("budget-sidebar")
    obj.molod.gpu_budget_mb = saved
    yield from redraw()
    back = stats_now(name)
    check("the budget set back draws as before",
          back["points_drawn"] == normal["points_drawn"] and back["pages_overflow"] == 0,
          f"{saved:g} MB again: drawn {back['points_drawn']:,} ({_level_text(back)}), over "
          f"the budget {back['pages_overflow']}, uploaded {back['pages_uploaded']}")


def sidebar_screenshot(shot):
    """The window with the sidebar's molod tab open, for a person to look at."""
    area, _, space = view3d()
    space.show_region_ui = True
    yield from redraw()
    for other in area.regions:
        if other.type == "UI":
            try:
                other.active_panel_category = "molod"
            except Exception as error:
                note(f"cannot switch the sidebar to the molod tab: {error}")
            other.tag_redraw()
    yield from redraw(frames=2)
    yield 0.3
    yield from screenshot(shot)
    space.show_region_ui = False
    yield from redraw()


def lod_gone():
    name = OBJECT_NAME
    lod = lod_file(name)
    away = lod.with_name(lod.name + ".away")
    set_view(**V0)
    yield from redraw()
    before = stats_now(name)
    printed_before = len([line for line in log_lines(MISSING) if line.startswith("molod: ")])
    os.replace(lod, away)  # deleted, as far as its path goes
    drawn, messages = [], []
    for _ in range(3):
        mark = Draws.total
        yield from redraw()
        drawn.append(bool(draws_since(mark)) and last_points(mark, name) is None)
        messages.append([m for m in module("blender.viewport").last_errors if MISSING in m])
    said = (f"{lod}: the .lod file of '{name}' is missing; Rebuild in the molod sidebar "
            f"makes it again from {base.STRUCTURE}")
    missing_lines = log_lines(MISSING)
    printed = [line for line in missing_lines if line.startswith("molod: ")]
    warned = [line for line in missing_lines if "Warning" in line]
    obj = bpy.data.objects[name]
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    yield from sidebar_screenshot("lod-gone-sidebar")
    check("a .lod deleted while open: Blender goes on, the data set is not drawn",
          before["points_drawn"] > 0 and all(drawn) and not scene_lost(),
          f"{lod.name} renamed away; left out of 3 redraws: {drawn} (drawn before "
          f"{before['points_drawn']:,}); user objects missing: {scene_lost()}")
    check("a .lod deleted while open says so once, naming the data set and its structure file",
          all(m == [said] for m in messages) and len(printed) - printed_before == 1
          and not warned,
          f"viewport.last_errors: {messages[0]}; molod lines in blender.log: "
          f"{len(printed) - printed_before} ({printed[-1:]}); Python warnings: {len(warned)}; "
          "sidebar (the line, its structure file and Rebuild): lod-gone-sidebar.png")
    # put back as it was (a move keeps its mtime): molod may not notice
    os.replace(away, lod)
    yield from redraw()
    yield from redraw()
    moved_back = stats_now(name)["points_drawn"]
    moved_errors = [m for m in module("blender.viewport").last_errors if MISSING in m]
    RESULT["lod_moved_back"] = {"points_drawn": moved_back, "errors": moved_errors}
    check("a .lod moved back in place (same mtime and size) is drawn again",
          moved_back > 0 and not moved_errors,
          f"points {moved_back}, last_errors {moved_errors}")
    # restored by a copy (a new mtime)
    os.replace(lod, away)
    yield from redraw()
    shutil.copyfile(away, lod)
    os.remove(away)
    yield from redraw()
    yield from redraw()
    restored = stats_now(name)
    errors = list(module("blender.viewport").last_errors)
    check("the .lod copied back (a new mtime) is drawn again",
          restored["points_drawn"] > 0 and not errors,
          f"after the copy: drawn {restored['points_drawn']:,} ({_level_text(restored)}), "
          f"uploaded {restored['pages_uploaded']}, errors {errors}; moved back with its old "
          f"mtime first: drawn {moved_back:,}")
    yield from missing_f12_and_rebuild(name, lod, said)


def missing_f12_and_rebuild(name, lod, said):
    """The .lod deleted: F12 renders without it and warns (an error would drop the frame);
    Rebuild in the sidebar makes it again in the window (modal, as an import), byte for
    byte, and it is drawn again."""
    built = lod.read_bytes()
    lod.unlink()
    render = bpy.context.scene.render
    saved = (render.engine, render.resolution_x, render.resolution_y,
             render.resolution_percentage)
    render.engine = "MOLOD"
    render.resolution_x, render.resolution_y, render.resolution_percentage = 320, 180, 100
    view = bpy.context.preferences.view
    display = view.render_display_type
    view.render_display_type = "NONE"  # F12 as a job, but no render window over the test's
    engine = module("blender.engine")
    engine.last_frame.clear()
    clear_reports()
    raised = None
    try:
        with override():  # F12: invoked, so it renders as a job and reports to the window
            returned = bpy.ops.render.render("INVOKE_DEFAULT")
    except RuntimeError as error:
        returned, raised = {"RAISED"}, str(error)
    started = time.time()
    reports = []
    # the job ends, then its operator at the window's next event (a user's mouse moves;
    # here a window timer's), which hands its reports to the window
    ticks = bpy.context.window_manager.event_timer_add(0.1, window=window())
    try:
        while not reports and time.time() - started < 120:
            yield 0.2
            if not bpy.app.is_job_running("RENDER"):
                yield from redraw()
                reports = [line for line in read_reports() if MISSING in line]
    finally:
        bpy.context.window_manager.event_timer_remove(ticks)
    view.render_display_type = display
    (render.engine, render.resolution_x, render.resolution_y,
     render.resolution_percentage) = saved
    check("F12 with a data set's .lod missing renders the frame and says so in one report",
          "RAISED" not in returned and engine.last_frame and reports == [said],
          f"render.render('INVOKE_DEFAULT') returned {sorted(returned)}"
          f"{f' ({raised})' if raised else ''}; frame rendered: {bool(engine.last_frame)}; "
          f"Info reports naming it: {reports}")
    obj = bpy.data.objects[name]
    bpy.context.view_layer.objects.active = obj
    operators = module("blender.operators")
    started = time.time()
    with override():
        returned = bpy.ops.molod.rebuild_lod()
    while list(operators._RUNNING):
        if time.time() - started > 300:
            raise Failed("Rebuild still runs after 300 s")
        yield 0.25
    rebuilt_s = time.time() - started
    mark = Draws.total
    yield from redraw()
    yield from redraw()
    points = last_points(mark, name)
    same = lod.is_file() and lod.read_bytes() == built
    check("Rebuild makes the missing .lod again in the window, byte for byte, and it is drawn",
          returned == {"RUNNING_MODAL"} and same and points,
          f"rebuild_lod returned {sorted(returned)}, ended after {rebuilt_s:.1f} s; the file "
          f"{'is the same bytes as' if same else 'differs from'} the first build; "
          f"{points} points drawn after")


def look_at(name):
    """V0's view of data set `name`, wherever it was placed."""
    set_view(**dict(V0, location=tuple(bpy.data.objects[name].location)))


def undo_redo():
    lod = lod_file(OBJECT_NAME)
    set_view(**V0)
    before = set(bpy.data.objects.keys())
    with override():
        bpy.ops.ed.undo_push(message="molod gui: before Open .lod")
        returned = bpy.ops.molod.open_lod("EXEC_DEFAULT", True, filepath=str(lod))
    added = sorted(set(bpy.data.objects.keys()) - before)
    if returned != {"FINISHED"} or len(added) != 1:
        check("undo and redo over Open .lod", False,
              f"Open .lod returned {sorted(returned)}, added {added}")
        return
    name = added[0]
    mark = Draws.total
    yield from redraw()
    opened = last_points(mark, name)
    with override():
        undone = bpy.ops.ed.undo()
    after_undo = name in bpy.data.objects
    lost = scene_lost()
    mark = Draws.total
    yield from redraw()
    yield from redraw()
    undo_calls = draws_since(mark)
    undo_drawn = [call["names"] for call in undo_calls]
    first_points = last_points(mark, OBJECT_NAME)
    with override():
        redone = bpy.ops.ed.redo()
    after_redo = name in bpy.data.objects
    same_file = after_redo and lod_file(name) == lod
    if after_redo:  # placed beside the first data set, out of V0's view
        look_at(name)
    mark = Draws.total
    yield from redraw()
    redo_points = last_points(mark, name)
    check("undo removes a data set added by Open .lod; nothing of it is drawn",
          undone == {"FINISHED"} and not after_undo and not lost and undo_calls
          and all(name not in names for names in undo_drawn) and first_points,
          f"Open .lod added '{name}' ({opened:,} points drawn); ed.undo returned "
          f"{sorted(undone)}: object there: {after_undo}; user objects missing: {lost}; data "
          f"sets drawn in the next {len(undo_calls)} frames {undo_drawn} "
          f"('{OBJECT_NAME}': {first_points} points)")
    check("redo brings it back and it is drawn again",
          redone == {"FINISHED"} and after_redo and same_file and redo_points,
          f"ed.redo returned {sorted(redone)}: object there: {after_redo} (its .lod "
          f"{'the same' if same_file else 'another'}), {redo_points} points drawn")
    if after_redo:
        # two data sets of one .lod with different colour schemes: does an unchanged view
        # upload nothing? (a note, not a check)
        bpy.data.objects[name].molod.colour_scheme = "ELEMENT"  # the other: by chain
        mark = Draws.total
        for _ in range(3):
            yield from redraw()
        uploads = [call["uploaded"] for call in draws_since(mark)[-2:]]
        RESULT["one_lod_two_colour_schemes_uploads"] = uploads
        check("two data sets of one .lod in different colours upload nothing in an "
              "unchanged view",
              not any(n for frame in uploads for n in frame.values()),
              f"'{OBJECT_NAME}' by chain, '{name}' by element: pages uploaded in the last two "
              f"frames {uploads}")
        bpy.data.objects.remove(bpy.data.objects[name])
    yield from redraw()


def import_not_redone():
    """A fresh import (1f2n at 16384 atoms per page, as a user would set it in Adjust Last
    Operation): Blender must not offer it for redo, whose execute() after an undo cannot go
    modal and crashed Blender; the data set it adds is one undo step."""
    operators = module("blender.operators")
    with override():  # the step undo goes back to (earlier steps changed data without one)
        bpy.ops.ed.undo_push(message="molod gui: before the import at 16384 atoms per page")
    before = set(bpy.data.objects.keys())
    started = time.time()
    with override():
        returned = bpy.ops.molod.import_structure(
            filepath=str(base.STRUCTURE), assembly=base.ASSEMBLY, max_atoms_per_page=16384,
            cache_location="USER")
    while list(operators._RUNNING) or import_running()[1]:
        if time.time() - started > 300:
            raise Failed("the import at 16384 atoms per page still runs after 300 s")
        yield 0.25
    built_s = time.time() - started
    added = sorted(set(bpy.data.objects.keys()) - before)
    # Blender lists operators with UNDO too, but redoes (Adjust Last Operation, ed.undo_redo)
    # only the last one that is REGISTER and UNDO
    registered = [(op.bl_idname, sorted(op.bl_options))
                  for op in bpy.context.window_manager.operators]
    redoable = [name for name, options in registered if {"REGISTER", "UNDO"} <= set(options)]
    imports = [(name, options) for name, options in registered
               if "import_structure" in name.lower()]
    check("a finished import is not offered for redo (Adjust Last Operation crashed Blender)",
          returned == {"RUNNING_MODAL"} and len(added) == 1 and imports
          and not any("import_structure" in name.lower() for name in redoable),
          f"import returned {sorted(returned)}, built in {built_s:.1f} s, added {added}; the "
          f"import as Blender lists it: {imports[-1:]}; what Blender would redo: "
          f"{redoable[-1:] or 'nothing'}")
    if len(added) != 1:
        return
    name = added[0]
    with override():
        undone = bpy.ops.ed.undo()
    after_undo = sorted(set(bpy.data.objects.keys()) ^ before)
    lost = scene_lost()
    yield from redraw()
    with override():
        redone = bpy.ops.ed.redo()
    if name in bpy.data.objects:  # placed beside the first data set, out of V0's view
        look_at(name)
    mark = Draws.total
    yield from redraw(frames=3)
    check("the import is one undo step: undo removes its data set, redo brings it back drawn",
          undone == redone == {"FINISHED"} and not after_undo and not lost
          and name in bpy.data.objects and last_points(mark, name),
          f"ed.undo: {sorted(undone)}, objects differing from before the import "
          f"{after_undo}, user objects missing {lost}; ed.redo: {sorted(redone)}, '{name}' there: "
          f"{name in bpy.data.objects}, {last_points(mark, name)} points drawn")
    if name in bpy.data.objects:
        bpy.data.objects.remove(bpy.data.objects[name])
    yield from redraw()


def reload_scripts():
    name = OBJECT_NAME
    set_view(**V0)
    yield from redraw()
    old_viewport, old_renderer = module("blender.viewport"), module("render.renderer")
    old_stats = old_viewport.last_stats
    settings = settings_of(name)
    handlers_before = molod_app_handlers()
    menu_before = import_menu_entries()
    mark = Draws.total
    frames_before = Frames.count
    yield from redraw(frames=3)
    per_frame_before = _calls_per_frame(mark, frames_before)
    # the counter sees an orphan: a second handler drawing molod, for one redraw
    extra = bpy.types.SpaceView3D.draw_handler_add(old_viewport._draw, (), "WINDOW",
                                                   "POST_VIEW")
    mark = Draws.total
    frames_extra = Frames.count
    try:
        yield from redraw(frames=2)
    finally:
        bpy.types.SpaceView3D.draw_handler_remove(extra, "WINDOW")
    per_frame_extra = _calls_per_frame(mark, frames_extra)
    old_handle = old_viewport._handle
    # (kept alive: its id stays unique)
    old_draw_renderer = module("blender.scene")._RENDERERS.get("viewport")
    old_stats.clear()
    mark_reload = Draws.total
    started = time.time()
    with override():
        returned = bpy.ops.script.reload()
    # Blender 4.3's script.reload runs bpy.utils.load_scripts(reload_scripts=True) from a
    # timer: wait for molod's new draw handler
    while True:
        new_viewport = module("blender.viewport")
        reregistered = (new_viewport is not None and new_viewport._handle is not None
                        and new_viewport._handle is not old_handle)
        if reregistered or time.time() - started > 30:
            break
        yield 0.05
    reload_s = time.time() - started
    new_module = new_viewport is not old_viewport
    watch_renderer()  # a new Renderer class, if the module is new
    # our frame counter runs after molod's handler again (molod registered anew after it)
    bpy.types.SpaceView3D.draw_handler_remove(Handles.post, "WINDOW")
    Handles.post = bpy.types.SpaceView3D.draw_handler_add(base._post_view, (), "WINDOW",
                                                          "POST_VIEW")
    mark = Draws.total
    frames_after = Frames.count
    yield from redraw(frames=3)
    per_frame = _calls_per_frame(mark, frames_after)
    first = [call for call in draws_since(mark_reload)
             if call["renderer"] != id(old_draw_renderer)][:1]
    uploaded_first = first[0]["uploaded"].get(name) if first else None
    del old_draw_renderer
    drawn = stats_now(name)
    handlers = molod_app_handlers()
    menu = import_menu_entries()
    kept = settings_of(name) == settings
    expected = {"load_pre": 1, "load_post": 1, "save_pre": 1, "save_post": 1, "render_pre": 1}
    if new_module:
        orphan_text = (f"the viewport module is a new object; the old one's last_stats "
                       f"holds {sorted(old_stats)} (an orphan handler would fill it), the new "
                       f"one's {sorted(new_viewport.last_stats)}")
        orphan_ok = not old_stats and name in new_viewport.last_stats
    else:
        orphan_text = ("F3 keeps the extension's submodules (Blender 4.3 reloads the "
                       "package's __init__ only: molod_addon.* are the same objects); "
                       f"its last_stats refilled with {sorted(new_viewport.last_stats)}")
        orphan_ok = name in new_viewport.last_stats
    check("F3 Reload Scripts leaves no orphan handler: one molod draw per frame, one of each "
          "application handler, one menu entry",
          returned == {"FINISHED"} and reregistered and per_frame and set(per_frame) == {1}
          and set(per_frame_before) == {1} and per_frame_extra and max(per_frame_extra) == 2
          and handlers == expected and menu == 1 and orphan_ok,
          f"script.reload returned {sorted(returned)}, scripts reloaded after {reload_s:.2f} "
          f"s; molod unregistered and registered again (a new draw handler): {reregistered}; "
          "molod "
          f"draws per frame before {per_frame_before} (with a deliberate second handler "
          f"{per_frame_extra}), after {per_frame}; molod application handlers "
          f"before {handlers_before}, after {handlers}; molod entries in File > Import "
          f"before {menu_before}, after {menu}; {orphan_text}; Renderer class "
          f"{'new' if module('render.renderer') is not old_renderer else 'the same'}")
    check("after F3 the data set keeps its settings and is drawn",
          kept and drawn is not None and drawn["points_drawn"] > 0 and not scene_lost()
          and uploaded_first,
          f"settings kept: {kept}; drawn {drawn and drawn['points_drawn']:,} points "
          f"({_level_text(drawn) if drawn else '-'}); the new renderer's first frame uploaded "
          f"{uploaded_first} pages; user objects missing: {scene_lost()}")


def _calls_per_frame(mark, first_frame):
    """molod draws per 3D view frame since `mark`, for the frames counted from `first_frame`
    (the last one may be cut short: left out)."""
    counts = {}
    for call in draws_since(mark):
        counts[call["frame"]] = counts.get(call["frame"], 0) + 1
    frames = sorted(f for f in counts if first_frame <= f < Frames.count)
    return [counts[f] for f in frames]


def render_f12():
    scene = bpy.context.scene
    engine_before = scene.render.engine
    render = scene.render
    saved = (render.resolution_x, render.resolution_y, render.resolution_percentage,
             render.film_transparent, render.filepath)
    render.engine = "MOLOD"
    render.resolution_x, render.resolution_y, render.resolution_percentage = 640, 360, 100
    render.film_transparent = True
    render.image_settings.file_format = "PNG"
    render.image_settings.color_mode = "RGBA"
    render.filepath = str(OUT / "render-f12")
    for old in OUT.glob("render-f12*.png"):
        old.unlink()
    engine = module("blender.engine")
    started = time.time()
    raised = None
    try:
        with override():
            returned = bpy.ops.render.render(write_still=True)
    except RuntimeError as error:
        returned, raised = {"RAISED"}, str(error)
    render_s = time.time() - started
    written = sorted(OUT.glob("render-f12*.png"))
    coverage, size = 0.0, None
    if written:
        image = bpy.data.images.load(str(written[-1]), check_existing=False)
        size = tuple(image.size)
        pixels = np.empty(size[0] * size[1] * image.channels, np.float32)
        image.pixels.foreach_get(pixels)
        alpha = pixels.reshape(-1, image.channels)[:, -1]
        coverage = float((alpha > 0).mean())
        bpy.data.images.remove(image)
    stats = dict(engine.last_frame.get("stats") or {})
    render.engine = engine_before
    (render.resolution_x, render.resolution_y, render.resolution_percentage,
     render.film_transparent, render.filepath) = saved
    check("F12 with the MOLOD engine in the GUI session writes the molecule",
          returned == {"FINISHED"} and written and 0.02 < coverage < 0.98
          and stats.get("points_drawn", 0) > 0,
          f"render.render(write_still=True) returned {sorted(returned)}"
          f"{f' ({raised})' if raised else ''} in {render_s:.1f} s; wrote "
          f"{[p.name for p in written]} {size}; alpha > 0 on {coverage:.1%} of it; "
          f"{stats.get('points_drawn', 0):,} points drawn, errors {stats.get('errors')}")
    set_view(**V0)
    yield from redraw()
    yield from redraw()
    after = stats_now(OBJECT_NAME)
    check("the viewport draws after an F12 render",
          after["points_drawn"] > 0 and after["pages_uploaded"] == 0,
          f"drawn {after['points_drawn']:,} ({_level_text(after)}), uploaded "
          f"{after['pages_uploaded']}, {after['frame_ms']:.0f} ms")


def save_reopen():
    name = OBJECT_NAME
    obj = bpy.data.objects[name]
    obj.molod.colour_scheme = "ELEMENT"  # not the default (by chain): saved and read back
    obj.molod.error_pixels = 2.5
    obj.molod.gpu_budget_mb = 512.0
    obj.location = (0.25, 0.0, 0.0)
    del obj  # no ID references across file loads
    lod = lod_file(name)
    settings = settings_of(name)
    handlers_before = molod_app_handlers()
    started = time.time()
    with override():
        saved = bpy.ops.wm.save_as_mainfile(filepath=str(SCENE_BLEND))
    stored = bpy.data.objects[name].molod.lod_path
    # close: File > New > General
    with override():
        closed = bpy.ops.wm.read_homefile(app_template="")
    yield 0.5
    enabled = PACKAGE in bpy.context.preferences.addons
    after_new = [n for n in bpy.data.objects.keys()]
    mark = Draws.total
    yield from redraw()
    new_drawn = [call["names"] for call in draws_since(mark)]
    missing_before = len(log_lines("the .lod file of"))
    with override():
        opened = bpy.ops.wm.open_mainfile(filepath=str(SCENE_BLEND))
    yield 0.5
    reopened_s = time.time() - started
    back = name in bpy.data.objects
    base.prepare_scene()  # (the saved file's view; the cube goes to x = 1 as before)
    set_view(**V0)
    mark = Draws.total
    yield from redraw()
    yield from redraw()
    points = last_points(mark, name)
    restored = settings_of(name) if back else {}
    changed = {k: (settings[k], restored.get(k)) for k in settings if restored.get(k) !=
               settings[k]}
    same_file = back and lod_file(name) == lod
    missing = log_lines("the .lod file of")[missing_before:]
    handlers = molod_app_handlers()
    relative = stored.startswith("//")
    under = SCENE_BLEND.parent.resolve() in lod.parents
    yield from screenshot("reopened")
    check("save and File > New: the saved data set is gone from the new file, molod stays on",
          saved == {"FINISHED"} and closed == {"FINISHED"} and enabled
          and name not in after_new and all(not names for names in new_drawn),
          f"save_as_mainfile {sorted(saved)} to {SCENE_BLEND}; read_homefile {sorted(closed)}: "
          f"objects {after_new}, molod enabled {enabled}, data sets drawn {new_drawn}")
    check("reopening the saved file brings the data set back with its settings, drawn",
          opened == {"FINISHED"} and back and not changed and same_file and points
          and not missing and handlers == handlers_before,
          f"open_mainfile {sorted(opened)} after {reopened_s:.1f} s: object back {back}, "
          f"settings changed {changed or 'none'} (of {sorted(settings)}), lod_path stored "
          f"{'relative' if relative else 'absolute'}: '{stored}' (the .lod is "
          f"{'under' if under else 'not under'} the .blend's folder) -> the same file "
          f"{same_file}; {points} points drawn; missing-file warnings {missing}; molod "
          f"application handlers {handlers}; screenshot reopened.png")
    check("a .lod outside the .blend's folder (the user cache) is stored absolute",
          under or not relative, f"stored '{stored}'")


# --- the run -----------------------------------------------------------------------------------

class Handles:
    pre = None
    post = None


def file_open_during_import():
    """File > Open (without its UI, so this window's workspace stays) while an import runs:
    Blender cancels the modal operator, molod's load_pre handler stops the build."""
    operators = module("blender.operators")
    cache_before = cache_entries()
    name = f"{CANCEL_STRUCTURE.name.split('.')[0]} assembly {CANCEL_ASSEMBLY}"
    yield from redraw()
    yield from screenshot("open-before-import")
    bar_before = status_bar(Frames.full)
    with override():
        # flattened, so that the build still runs when the file is opened
        returned = bpy.ops.molod.import_structure(filepath=str(CANCEL_STRUCTURE),
                                                  assembly=CANCEL_ASSEMBLY,
                                                  cache_location="USER", instanced=False)
    jobs = list(operators._RUNNING)
    if returned != {"RUNNING_MODAL"} or len(jobs) != 1:
        check("File > Open while an import runs cancels it", False,
              f"the import returned {sorted(returned)}; running: {len(jobs)}")
        return
    job = jobs[0]
    started = time.time()
    while job.stage != "clustering pages" and job.state == "running":
        if time.time() - started > 120:
            raise Failed(f"the build of {CANCEL_STRUCTURE.name} did not reach clustering")
        yield 0.1
    yield 0.5
    children = build_processes(job.pid)
    stage = f"{job.state}, {job.stage} {100 * job.fraction:.0f} %"
    yield from screenshot("open-during-import")
    bar_during = status_bar(Frames.full)
    clear_reports()
    loaded = time.time()
    with override():
        opened = bpy.ops.wm.open_mainfile(filepath=str(SCENE_BLEND), load_ui=False)
    yield 0.5
    left = build_processes(job.pid)
    while left and time.time() - loaded < 10:
        yield 0.2
        left = build_processes(job.pid)
    running, modal = import_running()
    new_cache = sorted(set(cache_entries()) - set(cache_before))
    if not any(a.type == "INFO" for a in window().screen.areas):
        setup_info()
    yield from redraw()
    reports = read_reports()
    said = [line for line in reports if "cancel" in line.lower()]
    lost = scene_lost()
    check("File > Open while an import runs: the build stops, nothing is written, Blender goes on",
          opened == {"FINISHED"} and job.state == "cancelled" and children and not left
          and not running and not modal and not new_cache and name not in bpy.data.objects
          and not lost,
          f"open_mainfile {SCENE_BLEND.name} (load_ui=False) {sorted(opened)} while the build "
          f"was {stage} with {len(children)} processes; then the job is '{job.state}', "
          f"processes left {len(left)}, running imports {len(running)}, modal molod operators "
          f"{modal}, new in the cache {new_cache}, '{name}' in the scene: "
          f"{name in bpy.data.objects}; objects of {SCENE_BLEND.name} missing: {lost}; "
          f"reports since: {reports}")
    # Blender shows no report of an operator it ends itself: molod prints one to the console
    printed = log_lines("import cancelled (Blender ended it)")
    check("File > Open during an import says the import was cancelled",
          bool(said or printed), f"Info editor: {said}; console: {printed}")
    # the status bar: the import's text should go with the operator
    waited = time.time()
    as_during = as_before = 1.0
    while time.time() - waited < 10:  # (no report banner here to wait for)
        yield from screenshot("open-after-import")
        bar = status_bar(Frames.full)
        as_during, as_before = fraction_differing(bar, bar_during), fraction_differing(bar,
                                                                                        bar_before)
        if as_before < 0.002:
            break
        yield 1.0
    RESULT["status_bar_after_open_during_import"] = {"differs_from_during": as_during,
                                                     "differs_from_before": as_before}
    check("after File > Open cancelled the import, the status bar is as before it",
          as_before < 0.002,
          f"{time.time() - waited:.0f} s later {as_before:.2%} of its left half differs from "
          f"before ({as_during:.2%} from the import's status text): open-during-import.png, "
          "open-after-import.png")


STEPS = (broken_imports, cancelled_import, tiny_budget, lod_gone, undo_redo, import_not_redone,
         reload_scripts, render_f12, save_reopen, file_open_during_import)


def main():
    base.prepare_scene()
    Handles.pre = bpy.types.SpaceView3D.draw_handler_add(base._pre_view, (), "WINDOW",
                                                         "POST_VIEW")
    yield 0.5
    base.install()
    Handles.post = bpy.types.SpaceView3D.draw_handler_add(base._post_view, (), "WINDOW",
                                                          "POST_VIEW")
    base.prepare_scene()
    setup_info()
    watch_renderer()
    yield from redraw()
    yield from base.import_structure()
    for other in bpy.data.objects:
        other.select_set(False)
    set_view(**V0)
    yield from redraw()
    for step in STEPS:
        started = time.time()
        print(f"molod-gui: step {step.__name__}", flush=True)
        try:
            yield from step()
        except Failed as error:
            check(f"{step.__name__} ran to the end", False, str(error))
        except Exception:
            check(f"{step.__name__} ran to the end", False, traceback.format_exc())
        RESULT["timings"][f"{step.__name__}_s"] = round(time.time() - started, 1)
        save()


if __name__ == "__main__":
    base.start(main, persistent=True)  # the run opens files

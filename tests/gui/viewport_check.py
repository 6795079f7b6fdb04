"""
Runs inside a real Blender window (``blender --factory-startup --python viewport_check.py``,
started by ``tests/gui/run.py`` through ``../shared/tools/blender-gui-rig.sh``).

It installs molod from the extension zip, imports 1f2n assembly 1 through the modal import
operator, orbits the 3D view and checks the renderer's statistics of every redraw, then takes
screenshots of the window and checks from their pixels that the molecule is depth-composited
with the default cube and which colour space the 3D view's framebuffer is in where POST_VIEW
handlers draw, the MOLOD engine's Rendered shading against Solid, and the frame-rate mode's
self-redraws. Every check lands in ``/out/result.json`` (written after each check, so a run
killed by the rig's timeout still says how far it got); the script then quits Blender.

Inputs (in ``$MOLOD_SRC``, default ``/src``): ``config.json`` with ``zip`` and ``structure``
(file names beside it) and ``assembly``.

Nothing here imports pytest: the rig's Blender has only its own Python and numpy.
"""

import importlib
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import bpy
import gpu
import numpy as np
from mathutils import Euler, Matrix, Vector

SRC = Path(os.environ.get("MOLOD_SRC", "/src"))
OUT = Path("/out")
CONFIG = json.loads((SRC / "config.json").read_text())
ZIP = SRC / CONFIG["zip"]
STRUCTURE = SRC / CONFIG["structure"]
ASSEMBLY = CONFIG.get("assembly", "1")
OBJECT_NAME = f"{STRUCTURE.name.split('.')[0]} assembly {ASSEMBLY}"
REPO = "user_default"
PACKAGE = f"bl_ext.{REPO}.molod"

# Reference patches drawn by this script into the 3D view's framebuffer in POST_VIEW, as
# molod's composite does: a shader writing these values verbatim (the screenshot shows what
# the display made of them, i.e. the target's transfer curve), then two drawn with Blender's
# builtin UNIFORM_COLOR shader (which takes sRGB colours), for comparison.
PATCH_VALUES = [0.002, 0.01, 0.05, 0.2, 0.5, 0.8]
BUILTIN_PATCHES = [0.2, 0.5]
PATCHES = [(v, v, v) for v in PATCH_VALUES + BUILTIN_PATCHES]
PATCH_SIZE = 24  # pixels, a row of them in the region's top-left corner
# pixels of the region's top-left corner excluded from the scene analysis (the patches)
PATCH_BOX = (len(PATCHES) * (PATCH_SIZE + 8) + 16, PATCH_SIZE + 24)

RESULT = {"blender": bpy.app.version_string, "zip": str(ZIP), "checks": [], "stats": [],
          "colour": {}, "composite": {}, "timings": {}, "screenshots": {}, "notes": []}
T0 = time.time()


class Failed(Exception):
    """A check that the rest of the run depends on failed."""


def save():
    RESULT["timings"]["total_s"] = round(time.time() - T0, 1)
    RESULT["ok"] = bool(RESULT["checks"]) and all(c["ok"] for c in RESULT["checks"])
    (OUT / "result.json").write_text(json.dumps(RESULT, indent=1, default=_plain))


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def check(name, ok, detail="", fatal=False):
    ok = bool(ok)
    RESULT["checks"].append({"name": name, "ok": ok, "detail": detail})
    print(f"molod-gui: {'PASS' if ok else 'FAIL'} {name}: {detail}", flush=True)
    save()
    if fatal and not ok:
        raise Failed(name)
    return ok


def note(text):
    RESULT["notes"].append(text)
    print(f"molod-gui: note: {text}", flush=True)


# --- the window, the 3D view --------------------------------------------------------------

def window():
    return bpy.context.window_manager.windows[0]


def view3d():
    area = next(a for a in window().screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return area, region, area.spaces.active


def override():
    area, region, _ = view3d()
    return bpy.context.temp_override(window=window(), area=area, region=region)


# --- draw handlers: frame counter, captures, reference patches ----------------------------

class Frames:
    count = 0
    stats = {}  # object name -> stats of the last frame
    first = {}  # object name -> stats of its first frame
    history = []  # {"count", "stats"} of every frame
    patches = True  # draw the reference patches
    capture = None  # set of what to capture in the next frame: {"depth", "molod"}
    captured = {}
    scene_depth = None  # depth before molod's handler ran, when capture asks for it


def _read_depth(width, height):
    buffer = gpu.types.Buffer("FLOAT", width * height)
    gpu.state.active_framebuffer_get().read_depth(0, 0, width, height, data=buffer)
    return np.frombuffer(buffer, np.float32).reshape(height, width).copy()


def _pre_view():
    """Registered before molod: reads the scene's depth before molod composites into it."""
    if Frames.capture and "depth" in Frames.capture:
        region = bpy.context.region
        Frames.scene_depth = _read_depth(region.width, region.height)


def _post_view():
    """Registered after molod: counts frames, keeps their statistics, captures, draws the
    reference patches."""
    region = bpy.context.region
    viewport = sys.modules.get(f"{PACKAGE}.molod_addon.blender.viewport")
    scene = sys.modules.get(f"{PACKAGE}.molod_addon.blender.scene")
    if Frames.capture:
        captured = {"size": (region.width, region.height)}
        if "depth" in Frames.capture:
            captured["scene_depth"] = Frames.scene_depth
            captured["final_depth"] = _read_depth(region.width, region.height)
        renderer = scene._RENDERERS.get("viewport") if scene is not None else None
        if "molod" in Frames.capture and renderer is not None:
            colour, depth = renderer.read_frame()
            captured["molod_colour"], captured["molod_depth"] = colour, depth
        Frames.captured = captured
        Frames.capture = None
    if Frames.patches:
        _draw_patches(region)
    if viewport is not None:
        Frames.stats = {name: dict(s) for name, s in viewport.last_stats.items()}
        for name, stats in Frames.stats.items():
            Frames.first.setdefault(name, dict(stats, frame=Frames.count))
    Frames.history.append({"count": Frames.count, "stats": Frames.stats})
    del Frames.history[:-200]
    Frames.count += 1


_PATCH_SHADERS = {}


def _patch_shaders():
    if not _PATCH_SHADERS:
        info = gpu.types.GPUShaderCreateInfo()
        info.push_constant("VEC4", "uColour")
        info.vertex_in(0, "VEC2", "pos")
        info.fragment_out(0, "VEC4", "fragColour")
        info.vertex_source("void main() { gl_Position = vec4(pos, 0.0, 1.0); }")
        info.fragment_source("void main() { fragColour = uColour; }")
        _PATCH_SHADERS["verbatim"] = (gpu.shader.create_from_info(info), "uColour")
        _PATCH_SHADERS["builtin"] = (gpu.shader.from_builtin("UNIFORM_COLOR"), "color")
    return _PATCH_SHADERS


def _draw_patches(region):
    from gpu_extras.batch import batch_for_shader

    shaders = _patch_shaders()
    w, h = region.width, region.height
    gpu.state.depth_test_set("NONE")
    gpu.state.blend_set("NONE")
    with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
        gpu.matrix.load_identity()
        gpu.matrix.load_projection_matrix(Matrix.Identity(4))
        for i, colour in enumerate(PATCHES):
            shader, uniform = shaders["verbatim" if i < len(PATCH_VALUES) else "builtin"]
            x0 = 8 + i * (PATCH_SIZE + 8)
            y0 = h - 8 - PATCH_SIZE
            corners = [(x0, y0), (x0 + PATCH_SIZE, y0), (x0 + PATCH_SIZE, y0 + PATCH_SIZE),
                       (x0, y0 + PATCH_SIZE)]
            ndc = [(2 * x / w - 1, 2 * y / h - 1) for x, y in corners]
            batch = batch_for_shader(shader, "TRIS", {"pos": ndc},
                                     indices=[(0, 1, 2), (0, 2, 3)])
            shader.bind()
            shader.uniform_float(uniform, (*colour, 1.0))
            batch.draw(shader)


def patch_pixels(shot, region):
    """Mean screenshot value (0-255) inside each reference patch."""
    h = region.height
    values = []
    for i in range(len(PATCHES)):
        x0 = 8 + i * (PATCH_SIZE + 8)
        y0 = h - 8 - PATCH_SIZE
        block = shot[y0 + 4:y0 + PATCH_SIZE - 4, x0 + 4:x0 + PATCH_SIZE - 4, :3]
        values.append(block.reshape(-1, 3).mean(0).round(2).tolist())
    return values


def redraw(capture=None, frames=1, timeout=120):
    """Generator: tag the 3D view for redraw and wait until it has drawn `frames` times;
    returns the frames drawn meanwhile (Frames.history entries), first first."""
    area, _, _ = view3d()
    Frames.capture = set(capture) if capture else None
    start = Frames.count
    target = Frames.count + frames
    started = time.time()
    area.tag_redraw()
    while Frames.count < target:
        if time.time() - started > timeout:
            raise Failed(f"the 3D view did not redraw within {timeout} s")
        area.tag_redraw()
        yield 0.05
    # let the window finish drawing and swap before anything reads it
    yield 0.3
    return [frame for frame in Frames.history if frame["count"] >= start]


def screenshot(name):
    """Generator: a screenshot of the X screen (what the display shows) into OUT/name.png;
    the 3D view region's pixels are left in Frames.shot (int16, (h, w, 4), row 0 at the
    bottom, as the region's framebuffer), the whole screen's in Frames.full.

    ImageMagick's ``import`` reads the X server; ``bpy.ops.screen.screenshot`` reads the
    window's front buffer, which is black with Mesa llvmpipe under Xvfb."""
    import subprocess

    path = OUT / f"{name}.png"
    command = ["import", "-window", "root", "-depth", "8", f"PNG24:{path}"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60)
    if done.returncode != 0 or not path.is_file():
        raise Failed(f"screenshot {name}: {' '.join(command)} exited {done.returncode}: "
                     f"{done.stderr.strip()}")
    yield 0.05
    image = bpy.data.images.load(str(path), check_existing=False)
    width, height = image.size
    channels = image.channels
    pixels = np.empty(width * height * channels, np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    full = np.rint(pixels.reshape(height, width, channels) * 255).astype(np.int16)
    if channels == 3:
        full = np.concatenate([full, np.full((height, width, 1), 255, np.int16)], 2)
    win = window()
    if (width, height) != (win.width, win.height):
        note(f"screenshot {name}: screen {width}x{height}, window {win.width}x{win.height}")
    _, region, _ = view3d()
    Frames.full = full
    Frames.shot = full[region.y:region.y + region.height, region.x:region.x + region.width]
    if Frames.shot.max() == 0:
        raise Failed(f"screenshot {name} is black")
    RESULT["screenshots"][name] = str(path)
    save()


# --- colour ---------------------------------------------------------------------------------

def srgb_encode(linear):
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, linear * 12.92,
                    1.055 * np.power(linear, 1 / 2.4) - 0.055)


def srgb_decode(srgb):
    srgb = np.asarray(srgb, np.float64)
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


# --- the scene --------------------------------------------------------------------------

V0 = {"location": (0.5, 0.0, 0.0), "distance": 6.0, "rotation": (math.radians(80), 0.0,
                                                                  math.radians(12))}


def set_view(location, distance, rotation):
    _, _, space = view3d()
    r3d = space.region_3d
    r3d.view_perspective = "PERSP"
    r3d.view_location = Vector(location)
    r3d.view_distance = distance
    r3d.view_rotation = Euler(rotation).to_quaternion()


def prepare_scene():
    scene = bpy.context.scene
    cube = bpy.data.objects["Cube"]
    cube.location = (1.0, 0.0, 0.0)
    for obj in bpy.data.objects:
        obj.select_set(False)
    scene.render.dither_intensity = 0.0  # exact pixel comparisons
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    _, _, space = view3d()
    space.shading.type = "SOLID"
    space.overlay.show_overlays = False
    space.show_gizmo = False
    for attribute in ("show_region_toolbar", "show_region_header", "show_region_tool_header",
                      "show_region_ui", "show_region_hud", "show_region_asset_shelf"):
        if hasattr(space, attribute):
            setattr(space, attribute, False)
    set_view(**V0)


# --- the run ------------------------------------------------------------------------------

def install():
    import addon_utils

    target = Path(bpy.utils.user_resource("EXTENSIONS")) / REPO / "molod"
    RESULT["install_dir"] = str(target)
    started = time.time()
    messages = ""
    try:
        with bpy.context.temp_override(window=window()):
            returned = bpy.ops.extensions.package_install_files(
                filepath=str(ZIP), repo=REPO, enable_on_install=True)
    except Exception as error:  # Blender raises its reports of errors as RuntimeError
        returned, messages = {"EXCEPTION"}, str(error)
    RESULT["timings"]["install_s"] = round(time.time() - started, 1)
    enabled = PACKAGE in bpy.context.preferences.addons
    loaded = addon_utils.check(PACKAGE)
    check("extension installs from the zip and is enabled",
          returned == {"FINISHED"} and enabled and hasattr(bpy.types, "MOLOD_OT_import_structure"),
          f"operator returned {sorted(returned)}; enabled: {enabled}; "
          f"addon_utils.check: {loaded}; installed in {target} "
          f"({'exists' if target.is_dir() else 'missing'}); "
          f"Blender said: {messages or '(nothing; see blender.log)'}", fatal=True)
    sitepackages = [p for p in sys.path if "extensions" in p and "site-packages" in p]
    spec = importlib.util.find_spec("biotite")
    spec_fc = importlib.util.find_spec("fastcluster")
    origin = [getattr(s, "origin", None) for s in (spec, spec_fc)]
    check("bundled wheels (biotite, fastcluster) come from the extension's site-packages",
          all(o and "/extensions/" in o for o in origin),
          f"biotite: {origin[0]}; fastcluster: {origin[1]}; extension paths: {sitepackages}")


def import_structure():
    operators = importlib.import_module(f"{PACKAGE}.molod_addon.blender.operators")
    cache = Path(operators.user_cache_dir())
    RESULT["cache_dir"] = str(cache)
    for old in cache.glob("*.lod"):  # a clean build, not a reused one
        old.unlink()
    started = time.time()
    with override():
        # flattened: the checks below follow the page cache page by page (an instanced
        # import draws its 60 copies from one stored page; tests/render covers it)
        returned = bpy.ops.molod.import_structure(
            filepath=str(STRUCTURE), assembly=ASSEMBLY, cache_location="USER", instanced=False)
    call_s = time.time() - started
    jobs = list(operators._RUNNING)
    check("import operator goes modal (build in a child process)",
          returned == {"RUNNING_MODAL"} and call_s < 5 and len(jobs) == 1,
          f"returned {sorted(returned)} after {call_s:.2f} s; running imports: "
          + ", ".join(f"{job.source.name} -> {job.output.name}" for job in jobs))
    ticks = 0
    ended = None
    while OBJECT_NAME not in bpy.data.objects:
        if time.time() - started > 300:
            raise Failed(f"no object '{OBJECT_NAME}' 300 s after the import started")
        if jobs and jobs[0].state != "running":
            ended = ended or time.time()
            if time.time() - ended > 5:  # the modal operator should have added it by now
                raise Failed(f"the import ended '{jobs[0].state}' without adding "
                             f"'{OBJECT_NAME}': {jobs[0].error}")
        ticks += 1
        yield 0.25
    build_s = time.time() - started
    RESULT["timings"]["import_s"] = round(build_s, 1)
    obj = bpy.data.objects[OBJECT_NAME]
    lods = sorted(cache.glob("*.lod"))
    check("import finishes and adds the data set object",
          obj.type == "EMPTY" and obj.molod.lod_path and lods
          and Path(bpy.path.abspath(obj.molod.lod_path)).resolve() == lods[0].resolve()
          and all(abs(s - 0.01) < 1e-9 for s in obj.scale) and obj.location.length < 1e-9,
          f"'{obj.name}' after {build_s:.1f} s ({ticks} timer ticks while it ran, so the UI "
          f"was live); scale {tuple(round(s, 4) for s in obj.scale)}; lod {obj.molod.lod_path}; "
          f"cache holds {[p.name for p in lods]}", fatal=True)
    check("the UI stayed responsive during the import",
          ticks >= min(8, 2 * build_s), f"{ticks} timer ticks of 0.25 s in {build_s:.1f} s")
    return obj


def stats_of(label, obj, frames):
    """The statistics of `obj` in the first of `frames` (the frames a redraw() returned), that
    is the first frame drawn after the change before it."""
    drawn = [f["stats"][obj.name] for f in frames if obj.name in f["stats"]]
    if not drawn:
        raise Failed(f"{label}: no statistics for '{obj.name}' after a redraw")
    _, _, space = view3d()
    r3d = space.region_3d
    stats = dict(drawn[0], label=label, frames_seen=len(drawn),
                 view_distance=round(r3d.view_distance, 3),
                 view_rotation=[round(v, 4) for v in r3d.view_rotation])
    RESULT["stats"].append(stats)
    save()
    return stats


# inside the capsid near its shell, looking outwards: a few pages in view
CLOSE = {"location": (0.0, -1.6, 0.0), "distance": 0.5,
         "rotation": (math.radians(90), 0, math.radians(180))}


def orbit(obj):
    """Redraws after each change of view or settings; checks the statistics of each frame."""
    initial = Frames.first.get(obj.name)
    if initial is None:
        yield from redraw()
        initial = Frames.first.get(obj.name)
    RESULT["stats"].append(dict(initial, label="first frame after the import"))
    check("the first frame after the import draws the molecule and uploads its pages",
          initial["points_drawn"] > 0 and initial["pages_visible"] > 0
          and initial["pages_uploaded"] == initial["pages_resident"] > 0
          and initial["points_total"] > 250_000, _brief(initial))
    problems = []

    def expect(label, condition, stats):
        if not condition:
            problems.append(f"{label}: {_brief(stats)}")

    def unchanged(label, before):
        """A redraw of the same view uploads nothing and draws the same."""
        again = stats_of(f"{label}, again", obj, (yield from redraw()))
        expect(f"{label}, redrawn unchanged", again["pages_uploaded"] == 0
               and again["points_drawn"] == before["points_drawn"]
               and again["pages_visible"] == before["pages_visible"], again)
        return again

    # a fresh page cache (a new GPU budget rebuilds the slots; a new colour scheme would only
    # recolour the resident pages), close to the capsid, by chain (the default)
    set_view(**CLOSE)
    obj.molod.colour_scheme = "CHAIN"
    obj.molod.gpu_budget_mb = 2000.0
    close = stats_of("close view, new colour scheme", obj, (yield from redraw()))
    check("a close view culls pages and uploads exactly the visible ones",
          0 < close["pages_visible"] < close["pages_total"]
          and close["pages_uploaded"] == close["pages_visible"] == close["pages_resident"],
          _brief(close))
    previous = yield from unchanged("close view", close)

    # the whole molecule: only the pages that were not resident yet are uploaded
    set_view(**V0)
    wide = stats_of("whole molecule", obj, (yield from redraw()))
    new_pages = wide["pages_resident"] - previous["pages_resident"]
    same_levels = set(wide["points_drawn_per_level"]) == set(previous["points_drawn_per_level"])
    check("zooming out uploads only the pages that become visible",
          wide["pages_visible"] == wide["pages_total"] and new_pages > 0
          and (wide["pages_uploaded"] == new_pages if same_levels
               else new_pages <= wide["pages_uploaded"] <= wide["pages_visible"]),
          f"{_brief(wide)}; {new_pages} pages newly resident"
          + ("" if same_levels else " (levels changed too)"))
    previous = yield from unchanged("whole molecule", wide)

    # orbit: every page is resident at its level, nothing to upload
    views = [(V0["location"], 6.0, (math.radians(80), 0, math.radians(12 + 60 * k)))
             for k in range(1, 5)]
    views.append(((0.0, 0.0, 0.0), 3.0, (math.radians(35), 0, math.radians(200))))
    # far away: coarser levels meet the 1-pixel error bound
    views.append((V0["location"], 40.0, (math.radians(110), 0, math.radians(300))))
    orbit_frames = []
    for k, (location, distance, rotation) in enumerate(views):
        set_view(location, distance, rotation)
        now = stats_of(f"orbit {k + 1}", obj, (yield from redraw()))
        orbit_frames.append(now)
        label = f"orbit {k + 1} (distance {distance})"
        expect(label, now["points_drawn"] > 0 and now["pages_visible"] > 0, now)
        expect(f"{label}: uploads <= visible pages",
               now["pages_uploaded"] <= now["pages_visible"], now)
        expect(f"{label}: resident pages never fall within the GPU budget",
               now["pages_resident"] >= previous["pages_resident"], now)
        if (now["pages_resident"] == previous["pages_resident"]
                and set(now["points_drawn_per_level"])
                == set(previous["points_drawn_per_level"]) == {"0"}):
            expect(f"{label}: every page resident at level 0, yet uploads",
                   now["pages_uploaded"] == 0, now)
        previous = yield from unchanged(label, now)
    check("orbiting: uploads only for new pages or levels; unchanged redraws upload 0",
          not problems, "; ".join(problems) or " | ".join(
              f"{s['label']}: {_brief(s)}" for s in orbit_frames))
    drawn = {s["points_drawn"] for s in orbit_frames}
    check("orbiting changes what is drawn (the level of detail follows the distance)",
          len(drawn) > 1, f"distinct points_drawn: {sorted(drawn)}")

    # a manual level refills every visible slot once; back to Auto refills them again
    set_view(**V0)
    yield from redraw()
    obj.molod.lod_mode = "MANUAL"
    obj.molod.render_level = 2.0
    manual = stats_of("manual level 2", obj, (yield from redraw()))
    manual_again = stats_of("manual level 2, again", obj, (yield from redraw()))
    obj.molod.lod_mode = "AUTO"
    auto = stats_of("auto again", obj, (yield from redraw()))
    auto_again = stats_of("auto again, again", obj, (yield from redraw()))
    check("a new render level refills the visible slots once",
          manual["pages_uploaded"] == manual["pages_visible"]
          and set(manual["points_drawn_per_level"]) == {"2"}
          and manual["points_drawn"] < auto["points_drawn"]
          and manual_again["pages_uploaded"] == 0
          and auto["pages_uploaded"] == auto["pages_visible"]
          and auto_again["pages_uploaded"] == 0,
          f"manual 2: {_brief(manual)} | again: uploaded {manual_again['pages_uploaded']} | "
          f"auto: {_brief(auto)} | again: uploaded {auto_again['pages_uploaded']}")


def _brief(s):
    levels = ",".join(f"L{k}:{v}" for k, v in sorted(s["points_drawn_per_level"].items()))
    return (f"drawn {s['points_drawn']:,}/{s['points_total']:,} ({levels}), pages visible "
            f"{s['pages_visible']}/{s['pages_total']}, resident {s['pages_resident']}, "
            f"uploaded {s['pages_uploaded']}, {s['gpu_bytes'] / 1e6:.1f} MB, "
            f"{s['frame_ms']:.0f} ms")


def composite(obj):
    """Screenshots of the same view with both, only the molecule, only the cube, neither."""
    cube = bpy.data.objects["Cube"]
    set_view(**V0)
    shots = {}
    captures = {}
    # the palette's own colours on screen: without the effects that shade them (on by
    # default; effects() checks those)
    settings = bpy.context.scene.molod
    effects = settings.ambient_occlusion, settings.edges
    settings.ambient_occlusion = settings.edges = False
    for name, show_molecule, show_cube in (("viewport", True, True),
                                           ("molecule-only", True, False),
                                           ("cube-only", False, True),
                                           ("empty", False, False)):
        obj.hide_set(not show_molecule)
        cube.hide_set(not show_cube)
        yield from redraw(capture={"depth", "molod"} if show_molecule else {"depth"})
        captures[name] = Frames.captured
        yield from screenshot(name)
        shots[name] = Frames.shot.copy()
    # the experiment: the same molecule-only frame with molod's composite writing linear
    # colour (Renderer.draw(target_is_overlay=False)) instead of the overlay encoding
    renderer = sys.modules[f"{PACKAGE}.molod_addon.render.renderer"].Renderer
    original = renderer.draw

    def linear_draw(self, *args, **kwargs):
        kwargs["target_is_overlay"] = False
        return original(self, *args, **kwargs)

    obj.hide_set(False)
    cube.hide_set(True)
    renderer.draw = linear_draw
    try:
        yield from redraw(capture={"molod"})
        linear_captured = Frames.captured
        yield from screenshot("experiment-linear-write")
        linear_shot = Frames.shot.copy()
    finally:
        renderer.draw = original
        settings.ambient_occlusion, settings.edges = effects
    obj.hide_set(False)
    cube.hide_set(False)
    _, region, _ = view3d()
    analyse_composite(shots, captures, region)
    analyse_colour(shots, captures, region, (linear_shot, linear_captured))
    return shots


def _analysis_mask(shape):
    h, w = shape
    mask = np.ones((h, w), bool)
    mask[h - PATCH_BOX[1]:, :PATCH_BOX[0]] = False  # the reference patches
    return mask


def analyse_composite(shots, captures, region):
    both, mol, cube, empty = (shots[k][..., :3] for k in ("viewport", "molecule-only",
                                                          "cube-only", "empty"))
    keep = _analysis_mask(both.shape[:2])

    def differs(a, b, levels=6):
        return np.abs(a - b).max(-1) > levels

    def same(a, b, levels=3):
        return np.abs(a - b).max(-1) <= levels

    mol_px = differs(mol, empty) & keep
    cube_px = differs(cube, empty) & keep
    overlap = mol_px & cube_px & differs(mol, cube, 12)
    shows_mol = overlap & same(both, mol) & ~same(both, cube)
    shows_cube = overlap & same(both, cube) & ~same(both, mol)
    n = int(overlap.sum())
    info = {"molecule_pixels": int(mol_px.sum()), "cube_pixels": int(cube_px.sum()),
            "overlap_pixels": n, "overlap_shows_molecule": int(shows_mol.sum()),
            "overlap_shows_cube": int(shows_cube.sum())}
    outside = keep & ~(mol_px | cube_px)
    info["unchanged_background"] = float(same(both, empty)[outside].mean())
    check("screenshot: the molecule's colours are in the 3D view",
          info["molecule_pixels"] > 20_000, f"{info['molecule_pixels']} pixels differ from the "
          "empty view in the molecule-only screenshot")
    fraction_mol = shows_mol.sum() / max(n, 1)
    fraction_cube = shows_cube.sum() / max(n, 1)
    check("screenshot: depth composited with the cube (each in front somewhere)",
          n > 5000 and fraction_mol > 0.1 and fraction_cube > 0.1
          and fraction_mol + fraction_cube > 0.97,
          f"of {n} pixels where both are seen, {fraction_mol:.1%} show the molecule and "
          f"{fraction_cube:.1%} the cube ({1 - fraction_mol - fraction_cube:.1%} neither)")

    # the depth order the GPU saw: the scene's depth before molod drew, molod's own depth,
    # and the depth after molod composited
    got = captures["viewport"]
    scene_depth, final_depth = got.get("scene_depth"), got.get("final_depth")
    molod_depth = got.get("molod_depth")
    if scene_depth is None or final_depth is None or molod_depth is None:
        check("depth buffers readable in the draw handler", False, f"captured {sorted(got)}")
        RESULT["composite"] = info
        return
    both_depth = (scene_depth < 1) & (molod_depth < 1) & keep
    expected = np.minimum(scene_depth, molod_depth)
    error = np.abs(final_depth - expected)[keep]
    info["depth_max_error"] = float(error.max())
    mol_front = both_depth & (molod_depth < scene_depth - 1e-6)
    cube_front = both_depth & (scene_depth < molod_depth - 1e-6)
    info["depth_molecule_front"] = int(mol_front.sum())
    info["depth_cube_front"] = int(cube_front.sum())
    check("depth: the 3D view's depth after molod is the nearer of the scene's and molod's",
          info["depth_max_error"] < 1e-4 and mol_front.sum() > 1000 and cube_front.sum() > 1000,
          f"max |final - min(scene, molod)| = {info['depth_max_error']:.2e}; molecule nearer "
          f"at {int(mol_front.sum())} px, cube nearer at {int(cube_front.sum())} px")
    # the screenshot shows whichever is nearer
    discriminating = differs(mol, cube, 12)
    a = mol_front & discriminating
    b = cube_front & discriminating
    agree_mol = float(same(both, mol)[a].mean()) if a.any() else 0.0
    agree_cube = float(same(both, cube)[b].mean()) if b.any() else 0.0
    info["nearer_molecule_shows_molecule"] = agree_mol
    info["nearer_cube_shows_cube"] = agree_cube
    check("screenshot shows whichever is nearer",
          a.sum() > 1000 and b.sum() > 1000 and agree_mol > 0.97 and agree_cube > 0.97,
          f"where the molecule is nearer ({int(a.sum())} px) {agree_mol:.1%} show it; where "
          f"the cube is nearer ({int(b.sum())} px) {agree_cube:.1%} show the cube")
    RESULT["composite"] = info
    save()


# transfer curves a framebuffer value v (0-1) may pass through on its way to the screen
TRANSFERS = {
    "display-referred (shown as written)": lambda v: np.clip(v, 0, 1),
    "linear: sRGB-encoded (piecewise) for the display": srgb_encode,
    "linear: gamma-2.2-encoded for the display": lambda v: np.clip(v, 0, 1) ** (1 / 2.2),
}


def transfer_fits(measured, written):
    """Largest difference (levels) between the measured patches and each transfer curve."""
    measured = np.asarray(measured, np.float64)
    written = np.asarray(written, np.float64)
    return {name: float(np.abs(measured - 255 * curve(written)).max())
            for name, curve in TRANSFERS.items()}


def chain_pixels(linear, keep, shown):
    """Per chain colour of the palette: the screenshot at the pixel whose linear colour (as
    molod drew it) is nearest the colour itself, i.e. fully lit and without rim."""
    palette = importlib.import_module(f"{PACKAGE}.molod_addon.core.palette")
    packed = palette._CHAIN_PACKED
    stored = np.stack([(packed >> s) & 0xFF for s in (0, 8, 16)], 1) / 255.0  # linear bytes
    nominal = np.asarray(palette._CHAIN_RGB, np.float64)
    pixels, shown = linear[keep], shown[keep]
    chains = []
    for k, q in enumerate(stored):
        distance = np.abs(pixels - q).max(1)
        best = int(np.argmin(distance))
        if distance[best] > 0.004:  # this colour is not on screen fully lit
            continue
        chains.append({"chain_colour": k, "palette_srgb": nominal[k].tolist(),
                       "stored_linear_in_srgb": np.rint(255 * srgb_encode(q)).tolist(),
                       "screenshot": shown[best].tolist(),
                       "linear_distance": round(float(distance[best]), 5),
                       "max_levels_off": float(np.abs(shown[best] - nominal[k]).max())})
    return chains


def _chains_text(chains):
    return "; ".join(f"{c['palette_srgb']} -> {c['screenshot']}" for c in chains)


def analyse_colour(shots, captures, region, linear_write=None):
    """What the screenshots say about colour. `linear_write`: (shot, captured) of a frame where
    molod's composite wrote linear colour instead (an experiment, not molod's behaviour)."""
    got = captures["molecule-only"]
    shot = shots["molecule-only"][..., :3].astype(np.float64)
    colour = got.get("molod_colour")
    if colour is None:
        check("colour: molod's frame readable in the draw handler", False,
              f"captured {sorted(got)}")
        return
    keep = _analysis_mask(shot.shape[:2]) & (colour[..., 3] > 0.999)
    linear = colour[..., :3].astype(np.float64)
    result = {"pixels": int(keep.sum())}

    # 1. the target's transfer curve, from values written verbatim in POST_VIEW
    measured = patch_pixels(shots["molecule-only"], region)
    verbatim = [m[0] for m in measured[:len(PATCH_VALUES)]]
    fits = transfer_fits(verbatim, PATCH_VALUES)
    best = min(fits, key=fits.get)
    result["post_view_target"] = best if fits[best] <= 2.5 else "no known curve fits"
    result["transfer_fits_max_levels"] = fits
    result["patches_verbatim"] = [
        {"written": v, "screenshot": m, **{name: round(255 * float(curve(v)), 1)
                                          for name, curve in TRANSFERS.items()}}
        for v, m in zip(PATCH_VALUES, measured)]
    result["patches_builtin_uniform_color"] = [
        {"srgb_colour": v, "screenshot": m}
        for v, m in zip(BUILTIN_PATCHES, measured[len(PATCH_VALUES):])]
    check("colour: the POST_VIEW target's transfer curve is measured",
          fits[best] <= 2.5,
          f"values written verbatim {PATCH_VALUES} show as {verbatim}: "
          f"{result['post_view_target']} (max error per curve: "
          + ", ".join(f"{name}: {error:.1f}" for name, error in fits.items()) + ")")

    # 2. molod's pixels, against each curve applied to what molod writes (sRGB-encoded
    #    linear colour, as viewport.py asks the renderer for)
    written = srgb_encode(linear)
    result["molod_pixels_vs_curves"] = {}
    for name, curve in TRANSFERS.items():
        difference = np.abs(shot - np.rint(255 * curve(written)))[keep]
        result["molod_pixels_vs_curves"][name] = {
            "mean_levels": round(float(difference.mean()), 2),
            "max_levels": float(difference.max()),
            "within_2_levels": round(float((difference.max(-1) <= 2).mean()), 4)}
    fitting = min(result["molod_pixels_vs_curves"],
                  key=lambda n: result["molod_pixels_vs_curves"][n]["mean_levels"])
    result["molod_pixels_best_fit"] = fitting

    # 3. the palette on screen
    chains = chain_pixels(linear, keep, shot)
    result["chains"] = chains

    # 4. the experiment: molod writing linear colour
    if linear_write is not None:
        shot2, captured2 = linear_write
        shot2 = shot2[..., :3].astype(np.float64)
        colour2 = captured2.get("molod_colour")
        if colour2 is not None:
            keep2 = _analysis_mask(shot2.shape[:2]) & (colour2[..., 3] > 0.999)
            linear2 = colour2[..., :3].astype(np.float64)
            experiment = {"chains": chain_pixels(linear2, keep2, shot2), "vs_curves": {}}
            for name, curve in TRANSFERS.items():
                difference = np.abs(shot2 - np.rint(255 * curve(linear2)))[keep2]
                experiment["vs_curves"][name] = round(float(difference.mean()), 2)
            result["if_molod_wrote_linear"] = experiment
            note("experiment, molod's composite writing linear colour (uOverlayTarget 0): palette "
                 f"-> screenshot {_chains_text(experiment['chains'])}; mean levels off per "
                 f"curve {experiment['vs_curves']}")
    RESULT["colour"] = result
    save()

    curves = result["molod_pixels_vs_curves"]
    note(f"colour: {result['pixels']} molecule pixels against each curve applied to "
         "sRGB-encoded linear colour (what the screen shows when it is right), "
         "mean/max levels off: " + "; ".join(f"{n}: {v['mean_levels']}/{v['max_levels']:.0f}"
                                              for n, v in curves.items()))
    check("colour: the molecule shows the palette's sRGB colours (Standard view transform)",
          len(chains) >= 2 and all(c["max_levels_off"] <= 4 for c in chains),
          f"palette -> screenshot where fully lit: {_chains_text(chains)}")


# overlay options that would draw over the molecule; off while overlays themselves stay on
_QUIET_OVERLAYS = ("show_floor", "show_axis_x", "show_axis_y", "show_axis_z", "show_cursor",
                   "show_text", "show_stats", "show_extras", "show_outline_selected",
                   "show_object_origins", "show_relationship_lines", "show_annotation")


def _quiet(overlay):
    """Turn the :data:`_QUIET_OVERLAYS` off; returns what they were, for
    :func:`_set_overlays`."""
    saved = {name: getattr(overlay, name) for name in _QUIET_OVERLAYS if hasattr(overlay, name)}
    _set_overlays(overlay, dict.fromkeys(saved, False))
    return saved


def _set_overlays(overlay, values):
    for name, value in values.items():
        setattr(overlay, name, value)


def shading_modes(obj):
    """The molecule in solid mode under two view transforms and in Material Preview (EEVEE)
    with and without overlays: does the view transform change molod's pixels, and does
    Material Preview composite it?"""
    scene = bpy.context.scene
    cube = bpy.data.objects["Cube"]
    _, region, space = view3d()
    overlay = space.overlay
    saved = _quiet(overlay)
    cube.hide_set(True)  # molecule pixels only
    rows = {}
    base = None
    modes = (("solid, Standard", "SOLID", "Standard", False),
             ("solid, AgX", "SOLID", "AgX", False),
             ("material preview, AgX, overlays on", "MATERIAL", "AgX", True),
             ("material preview, Standard, overlays on", "MATERIAL", "Standard", True),
             ("material preview, AgX, overlays off", "MATERIAL", "AgX", False))
    for label, shading, transform, overlays in modes:
        scene.view_settings.view_transform = transform
        space.shading.type = shading
        overlay.show_overlays = overlays
        try:
            yield from redraw(timeout=120)
            if shading == "MATERIAL":
                yield 4.0  # EEVEE compiles shaders and accumulates samples: let it settle
            yield from redraw(capture={"molod", "depth"}, timeout=120)
        except Failed as error:
            rows[label] = {"skipped": str(error)}
            continue
        captured = Frames.captured
        name = "mode-" + label.replace(", ", "-").replace(" ", "-").lower()
        yield from screenshot(name)
        shot = Frames.shot[..., :3].astype(np.int32)
        molod_colour = captured.get("molod_colour")
        mask = _analysis_mask(shot.shape[:2])
        if molod_colour is not None:
            mask &= molod_colour[..., 3] > 0.999
        if base is None:
            base = (shot, mask)
        both = mask & base[1]
        difference = np.abs(shot - base[0]).max(-1)[both]
        scene_depth = captured.get("scene_depth")
        rows[label] = {
            "screenshot": str(OUT / f"{name}.png"),
            "verbatim_patches": [p[0] for p in
                                 patch_pixels(Frames.shot, region)[:len(PATCH_VALUES)]],
            "molecule_mean_levels_vs_solid_standard": round(float(difference.mean()), 3),
            "molecule_pixels_as_in_solid_standard": round(float((difference <= 3).mean()), 4),
            "post_view_depth_min_max": None if scene_depth is None else
            [float(scene_depth.min()), float(scene_depth.max())]}
    cube.hide_set(False)
    _set_overlays(overlay, saved)
    overlay.show_overlays = False
    scene.view_settings.view_transform = "Standard"
    space.shading.type = "SOLID"
    RESULT["shading_modes"] = rows
    save()

    def row_text(label):
        row = rows.get(label, {})
        if "skipped" in row:
            return f"{label}: skipped ({row['skipped']})"
        return (f"{label}: {row.get('molecule_pixels_as_in_solid_standard', 0):.1%} of the "
                f"molecule's pixels as in solid/Standard (mean "
                f"{row.get('molecule_mean_levels_vs_solid_standard')} levels), POST_VIEW depth "
                f"{row.get('post_view_depth_min_max')}, patches {row.get('verbatim_patches')}")

    agx = rows.get("solid, AgX", {})
    check("colour: molod's pixels do not depend on the view transform (solid, AgX = Standard)",
          agx.get("molecule_pixels_as_in_solid_standard", 0) > 0.99, row_text("solid, AgX"))
    material = [rows.get(label, {}) for label in ("material preview, AgX, overlays on",
                                                  "material preview, Standard, overlays on")]
    check("Material Preview (EEVEE) with overlays: the molecule is drawn as in solid mode",
          all(row.get("molecule_pixels_as_in_solid_standard", 0) > 0.95 for row in material),
          " | ".join(row_text(label) for label in ("material preview, AgX, overlays on",
                                                   "material preview, Standard, overlays on")))
    # Blender 4.3 gives POST_VIEW handlers no depth there (all 0): molod draws over the scene
    off = rows.get("material preview, AgX, overlays off", {})
    check("Material Preview without overlays: the molecule is drawn (over the scene)",
          off.get("molecule_pixels_as_in_solid_standard", 0) > 0.95,
          f"POST_VIEW depth (min, max) {off.get('post_view_depth_min_max')}; "
          f"{row_text('material preview, AgX, overlays off')}")


def projections(obj):
    """Orthographic and camera views: the molecule is drawn and composited with the cube by
    depth as in the perspective view."""
    cube = bpy.data.objects["Cube"]
    obj.hide_set(False)
    cube.hide_set(False)
    for label, perspective in (("orthographic view", "ORTHO"), ("camera view", "CAMERA")):
        set_view(**V0)
        _, _, space = view3d()
        space.region_3d.view_perspective = perspective
        frames = yield from redraw(capture={"depth", "molod"}, frames=2)
        got = Frames.captured
        stats = frames[-1]["stats"].get(obj.name, {}) if frames else {}
        window_matrix = np.array(space.region_3d.window_matrix)
        scene_depth, final_depth = got.get("scene_depth"), got.get("final_depth")
        molod_depth = got.get("molod_depth")
        if scene_depth is None or final_depth is None or molod_depth is None:
            check(f"{label}: depth buffers readable", False, f"captured {sorted(got)}")
            continue
        both = (scene_depth < 1) & (molod_depth < 1)
        error = float(np.abs(final_depth - np.minimum(scene_depth, molod_depth)).max())
        mol_front = int((both & (molod_depth < scene_depth - 1e-6)).sum())
        cube_front = int((both & (scene_depth < molod_depth - 1e-6)).sum())
        orthographic = window_matrix[3, 3] == 1.0
        check(f"{label}: the molecule is drawn and depth-composited with the cube",
              stats.get("points_drawn", 0) > 0 and error < 1e-4 and mol_front > 500
              and cube_front > 500 and orthographic == (perspective == "ORTHO"),
              f"projection {'orthographic' if orthographic else 'perspective'}; "
              f"{stats.get('points_drawn', 0):,} points drawn; max |final - min(scene, molod)| "
              f"= {error:.2e}; molecule nearer at {mol_front} px, cube nearer at "
              f"{cube_front} px")
        yield from screenshot(f"projection-{perspective.lower()}")
    _, _, space = view3d()
    space.region_3d.view_perspective = "PERSP"
    set_view(**V0)
    yield from redraw()


def surface_style(obj):
    """The Gaussian surface style in the 3D view: drawn over the spheres (nearer or equal
    wherever they are, and wider), depth-composited with the cube as they are."""
    cube = bpy.data.objects["Cube"]
    obj.hide_set(False)
    cube.hide_set(False)
    set_view(**V0)
    # one level for both styles: Auto draws the surface finer than the spheres
    mode, level = obj.molod.lod_mode, obj.molod.render_level
    obj.molod.lod_mode, obj.molod.render_level = "MANUAL", 0.0
    try:
        yield from redraw(capture={"depth", "molod"}, frames=2)
        spheres = Frames.captured
        obj.molod.style = "SURFACE"
        yield from redraw(capture={"depth", "molod"}, frames=2)
        surface = Frames.captured
        yield from screenshot("surface")
    finally:
        obj.molod.style = "SPHERES"
        obj.molod.lod_mode, obj.molod.render_level = mode, level
    sphere_depth, surface_depth = spheres.get("molod_depth"), surface.get("molod_depth")
    scene_depth, final_depth = surface.get("scene_depth"), surface.get("final_depth")
    if any(d is None for d in (sphere_depth, surface_depth, scene_depth, final_depth)):
        check("surface style: depth buffers readable", False, f"captured {sorted(surface)}")
        return
    on_spheres = sphere_depth < 1
    covered = surface_depth < 1
    over = bool(np.all(covered[on_spheres]))
    behind = int((surface_depth[on_spheres] > sphere_depth[on_spheres] + 1e-6).sum())
    nearer = int((surface_depth[on_spheres] < sphere_depth[on_spheres] - 1e-6).sum())
    both = (scene_depth < 1) & covered
    error = float(np.abs(final_depth - np.minimum(scene_depth, surface_depth)).max())
    mol_front = int((both & (surface_depth < scene_depth - 1e-6)).sum())
    cube_front = int((both & (scene_depth < surface_depth - 1e-6)).sum())
    RESULT["surface"] = {"sphere_pixels": int(on_spheres.sum()),
                         "surface_pixels": int(covered.sum()), "nearer": nearer,
                         "behind": behind, "depth_max_error": error,
                         "surface_front": mol_front, "cube_front": cube_front}
    check("surface style: the Gaussian surface covers the spheres, nearer, never behind",
          over and behind == 0 and nearer > 0.1 * on_spheres.sum()
          and covered.sum() > on_spheres.sum(),
          f"spheres cover {int(on_spheres.sum())} px, the surface {int(covered.sum())}; "
          f"nearer than the spheres at {nearer} px, behind at {behind} (surface.png)")
    check("surface style: depth-composited with the cube",
          error < 1e-4 and mol_front > 1000 and cube_front > 1000,
          f"max |final - min(scene, molod)| = {error:.2e}; surface nearer at {mol_front} px, "
          f"cube nearer at {cube_front} px")
    yield from redraw()


def effects(obj):
    """Ambient occlusion, edges and depth of field in the 3D view (a view that does not look
    through the camera: the scene's viewport depth of field), each from the renderer's frame
    and in a screenshot; the settings are turned off again after."""
    cube = bpy.data.objects["Cube"]
    obj.hide_set(False)
    cube.hide_set(True)
    set_view(**V0)
    _, _, space = view3d()
    settings = bpy.context.scene.molod
    note(f"effects: the view's perspective is {space.region_3d.view_perspective}")
    # the plain frame: ambient occlusion and edges are on by default
    settings.ambient_occlusion = settings.edges = False
    yield from redraw(capture={"molod"}, frames=2)
    plain = Frames.captured.get("molod_colour")
    if plain is None:
        check("effects: the renderer's frame is readable", False, "nothing captured")
        return
    covered = plain[..., 3] > 0.999
    brightness = lambda colour: colour[..., :3].sum(axis=-1)
    shown = {}
    try:
        for name, changes in (("ao", {"ambient_occlusion": True, "ao_radius": 10.0}),
                              ("edges", {"edges": True}),
                              ("dof", {"viewport_dof": True, "viewport_dof_focus": "DISTANCE",
                                       "viewport_dof_distance": 150.0,
                                       "viewport_dof_fstop": 0.2})):
            for key, value in changes.items():
                setattr(settings, key, value)
            yield from redraw(capture={"molod"}, frames=2)
            shown[name] = Frames.captured.get("molod_colour")
            yield from screenshot(f"effects-{name}")
            for key in changes:
                settings.property_unset(key)
            settings.ambient_occlusion = settings.edges = False
    finally:
        for key in ("ambient_occlusion", "edges", "viewport_dof"):
            settings.property_unset(key)
        cube.hide_set(False)
    if any(frame is None for frame in shown.values()):
        check("effects: the renderer's frame is readable", False, f"{sorted(shown)}")
        return
    ratio = brightness(shown["ao"])[covered] / np.maximum(brightness(plain)[covered], 1e-6)
    check("effects: ambient occlusion darkens the molecule and keeps its alpha",
          ratio.mean() < 0.95 and np.abs(shown["ao"][..., 3] - plain[..., 3]).max() < 1e-3,
          f"mean brightness {ratio.mean():.3f} of the plain frame's (effects-ao.png)")
    outlined = brightness(shown["edges"]) < 0.5 * brightness(plain)
    check("effects: edges outline the molecule",
          (outlined & covered).sum() > 0.02 * covered.sum(),
          f"{int((outlined & covered).sum())} of {int(covered.sum())} px darkened by half "
          "(effects-edges.png)")
    partial = lambda colour: int(((colour[..., 3] > 0.02) & (colour[..., 3] < 0.98)).sum())
    check("effects: depth of field blurs the view by the scene's viewport setting",
          partial(shown["dof"]) > 3 * max(partial(plain), 1),
          f"{partial(shown['dof'])} px of partial alpha against {partial(plain)} sharp "
          "(effects-dof.png)")
    yield from redraw()


RENDERED_WORLD = (0.2, 0.05, 0.02)  # linear: a world colour no theme or molecule has


def _near(mask, radius=2):
    """Pixels within `radius` (a square) of `mask`."""
    grown = mask.copy()
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            grown |= np.roll(np.roll(mask, dy, 0), dx, 1)
    return grown


def rendered_shading(obj):
    """Rendered shading with the MOLOD engine: offered (not fallen back to Material Preview),
    the molecule drawn once (by the engine's view_draw, not also by the draw handler) where
    and as it is drawn in Solid mode, the world colour over the empty view, and with a
    transparent film Blender's own background there instead."""
    scene = bpy.context.scene
    cube = bpy.data.objects["Cube"]
    _, region, space = view3d()
    overlay = space.overlay
    saved = _quiet(overlay)
    engine, world_colour = scene.render.engine, tuple(scene.world.color)
    film = scene.render.film_transparent
    obj.hide_set(False)
    cube.hide_set(True)  # Blender draws no mesh in an engine's Rendered view anyway
    set_view(**V0)
    space.shading.type = "SOLID"
    overlay.show_overlays = False
    scene.view_settings.view_transform = "Standard"
    renderer = sys.modules[f"{PACKAGE}.molod_addon.render.renderer"].Renderer
    original = renderer.draw
    calls = []

    def counted_draw(self, *args, **kwargs):
        calls.append({"frame": Frames.count, "overlay": kwargs.get("target_is_overlay")})
        return original(self, *args, **kwargs)

    renderer.draw = counted_draw
    shots = {}
    try:
        yield from redraw(capture={"molod"}, frames=2)
        solid = Frames.captured.get("molod_colour")
        yield from screenshot("rendered-solid")
        shots["solid"] = Frames.shot[..., :3].astype(np.int32)
        scene.world.color = RENDERED_WORLD
        scene.render.engine = "MOLOD"
        scene.render.film_transparent = False
        space.shading.type = "RENDERED"
        offered = space.shading.type
        del calls[:]
        frames = yield from redraw(capture={"molod"}, frames=2)
        rendered_calls = [c for c in calls if c["frame"] == frames[-1]["count"]]
        yield from screenshot("rendered")
        shots["rendered"] = Frames.shot[..., :3].astype(np.int32)
        stats = frames[-1]["stats"].get(obj.name, {}) if frames else {}
        scene.render.film_transparent = True
        yield from redraw(frames=2)
        yield from screenshot("rendered-transparent")
        shots["transparent"] = Frames.shot[..., :3].astype(np.int32)
    finally:
        renderer.draw = original
        scene.render.film_transparent = film
        scene.render.engine = engine
        scene.world.color = world_colour
        space.shading.type = "SOLID"
        cube.hide_set(False)
        _set_overlays(overlay, saved)
    yield from redraw()
    check("Rendered shading is offered with the MOLOD engine",
          offered == "RENDERED", f"space.shading.type reads {offered!r} after setting RENDERED")
    check("Rendered: the molecule is drawn once a frame, by the engine (not also the handler)",
          len(rendered_calls) == 1 and rendered_calls[0]["overlay"] is False
          and stats.get("points_drawn", 0) > 0,
          f"renderer draws in the last Rendered frame: {rendered_calls}; "
          f"{stats.get('points_drawn', 0):,} points drawn")
    if solid is None:
        check("Rendered: the Solid frame is readable", False, "nothing captured")
        return
    keep = _analysis_mask(solid.shape[:2])
    molecule = keep & (solid[..., 3] > 0.999)
    empty = keep & ~_near(solid[..., 3] > 0, 2)
    world = np.rint(255 * srgb_encode(np.array(RENDERED_WORLD)))
    off_world = lambda shot: np.abs(shot - world).max(-1)
    as_solid = np.abs(shots["rendered"] - shots["solid"]).max(-1)
    RESULT["rendered"] = {
        "molecule_pixels": int(molecule.sum()), "empty_pixels": int(empty.sum()),
        "world_expected": world.tolist(),
        "empty_mean": shots["rendered"][empty].mean(0).round(2).tolist(),
        "empty_mean_transparent": shots["transparent"][empty].mean(0).round(2).tolist(),
        "molecule_mean_levels_vs_solid": round(float(as_solid[molecule].mean()), 3)}
    save()
    world_fill = float((off_world(shots["rendered"])[empty] <= 3).mean())
    check("Rendered: the world colour fills the empty view (film not transparent)",
          empty.sum() > 20_000 and world_fill > 0.99,
          f"{world_fill:.1%} of {int(empty.sum())} empty pixels within 3 levels of the world "
          f"colour {world.tolist()} (mean {RESULT['rendered']['empty_mean']}; rendered.png)")
    shown = float((off_world(shots["rendered"])[molecule] > 12).mean())
    same = float((as_solid[molecule] <= 4).mean())
    check("Rendered: the molecule's pixels are where and as they are in Solid mode",
          molecule.sum() > 20_000 and shown > 0.97 and same > 0.95,
          f"of {int(molecule.sum())} molecule pixels in Solid, {shown:.1%} differ from the world "
          f"colour and {same:.1%} are within 4 levels of Solid's (mean "
          f"{RESULT['rendered']['molecule_mean_levels_vs_solid']} levels)")
    transparent_world = float((off_world(shots["transparent"])[empty] <= 3).mean())
    transparent_same = float((np.abs(shots["transparent"] - shots["solid"]).max(-1)[molecule]
                              <= 4).mean())
    check("Rendered with a transparent film: no world colour behind the molecule",
          transparent_world < 0.05 and transparent_same > 0.95,
          f"{transparent_world:.1%} of the empty pixels show the world colour (mean "
          f"{RESULT['rendered']['empty_mean_transparent']}); {transparent_same:.1%} of the "
          "molecule's pixels as in Solid (rendered-transparent.png)")


def frame_rate_feedback(obj):
    """The frame-rate mode acts on frames the 3D view draws by itself (a timer redraws while
    the mode measures or is about to go coarser), says what it does, and the redraws stop
    once it has settled. Nothing here tags a redraw while it watches."""
    viewport = sys.modules[f"{PACKAGE}.molod_addon.blender.viewport"]
    obj.hide_set(False)
    far = (V0["location"], 40.0, V0["rotation"])  # cheap frames, at level 1 in Auto
    set_view(*far)
    yield from redraw()
    # an unchanged view with nothing adapting: Blender's own redraws after a change (the
    # Workbench accumulates its antialiasing samples over several), then the baseline
    counted = Frames.count
    yield 5.0
    tail = Frames.count - counted
    counted = Frames.count
    yield 3.0
    baseline = Frames.count - counted
    note(f"frame-rate mode: after one redraw of an unchanged view Blender drew {tail} more "
         f"frames in 5 s, then {baseline} in 3 s")
    set_view(**V0)
    yield from redraw()
    mode, target, floor = obj.molod.lod_mode, obj.molod.target_fps, obj.molod.framerate_floor
    lines = []

    def watch(until, timeout):
        """Generator: note each new line of the mode's state until `until(state)` or
        `timeout` s; returns the state then."""
        started = time.time()
        state = None
        while time.time() - started < timeout:
            state = viewport.framerate_state(obj.name)
            if state is not None:
                line = f"{state.describe(time.perf_counter())} [frame {Frames.count}]"
                if not lines or lines[-1].split(" [")[0] != line.split(" [")[0]:
                    lines.append(line)
                if until(state):
                    break
            yield 0.1
        return state

    try:
        obj.molod.target_fps = 240.0  # more than llvmpipe draws: coarser at once
        obj.molod.lod_mode = "FRAMERATE"  # (its update redraws once)
        first, started = Frames.count, time.time()
        state = yield from watch(lambda s: s.level >= 1, 45)
        acted_frames, acted_s = Frames.count - first, time.time() - started
        check("frame-rate mode: the view redraws by itself and the mode acts within seconds",
              state is not None and state.level >= 1 and acted_frames >= 5,
              f"level {getattr(state, 'level', None)} after {acted_frames} frames drawn in "
              f"{acted_s:.1f} s with no redraw asked for; the sidebar's lines: "
              + " | ".join(lines))
        # a target met by far (a far view is cheaper): it settles, the redraws stop; its
        # floor where it is, so that it settles too where a loaded machine misses the target
        # (then at the floor, out of reach)
        obj.molod.framerate_floor = state.level
        obj.molod.target_fps = 1.0
        set_view(*far)
        state = yield from watch(lambda s: not s.adapting, 30)
        settled_at, settled_lines = Frames.count, len(lines)
        yield from watch(lambda s: False, 5.0)  # Blender's own redraws after the last one
        timer_after = bpy.app.timers.is_registered(viewport._framerate_redraw)
        counted = Frames.count
        yield from watch(lambda s: False, 3.0)
        idle = Frames.count - counted
        check("frame-rate mode: once settled the timer stops redrawing",
              state is not None and not state.adapting and not timer_after
              and idle <= baseline + 1,
              f"state {getattr(state, 'phase', None)} at frame {settled_at}: "
              f"{state.describe(time.perf_counter()) if state else None}; timer registered "
              f"5 s later: {timer_after}; {idle} frames drawn in the 3 s after that (an "
              f"unchanged view in Auto mode drew {baseline} in 3 s); lines since: "
              + " | ".join(lines[settled_lines - 1:]))
    finally:
        obj.molod.lod_mode, obj.molod.target_fps, obj.molod.framerate_floor = (
            mode, target, floor)
    RESULT["frame_rate_lines"] = lines
    save()
    yield from redraw()


def human_screenshot(obj):
    """The window as a user sees it: overlays, the sidebar's molod tab, an oblique view."""
    _, region, space = view3d()
    space.overlay.show_overlays = True
    space.show_gizmo = True
    space.show_region_ui = True
    space.show_region_header = True
    space.show_region_tool_header = True
    space.show_region_toolbar = True
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    Frames.patches = False
    yield from redraw()
    area, _, _ = view3d()
    for other in area.regions:
        if other.type == "UI":
            try:
                other.active_panel_category = "molod"
            except Exception as error:
                note(f"cannot switch the sidebar to the molod tab: {error}")
    set_view((0.5, 0, 0), 6.5, (math.radians(65), 0, math.radians(35)))
    yield from redraw(frames=2)
    yield 0.5
    yield from screenshot("window")
    sidebar_labels_fit(obj)


# --- labels: each fits the place it is drawn in, measured with Blender's font -------------

#: What a label in the 3D view's sidebar loses to the region's edges (Blender 4.3 at 1x: the
#: category tabs, the panel's and the layout's margins, the label's padding); an icon takes
#: ICON_PX more. A label wider than what is left is cut off with "…".
SIDEBAR_MARGIN_PX, ICON_PX = 70, 20
#: The file browser's settings region: its margins, and the share of a row a property
#: split's label gets (UI_ITEM_PROP_SEP_DIVIDE) less its padding; a checkbox's box and a
#: number field's value take FIELD_PX beside their name. Calibrated on Blender 4.3's cuts:
#: in the 249 px region, "Atoms per page" (84 px) in the label column was cut off.
DIALOG_MARGIN_PX, SPLIT_SHARE, LABEL_PAD_PX, FIELD_PX = 24, 0.4, 12, 48


def text_px(text):
    """The width of `text` in pixels as Blender's UI font draws it in this window."""
    import blf
    preferences = bpy.context.preferences
    blf.size(0, preferences.ui_styles[0].widget.points * preferences.system.ui_scale)
    return blf.dimensions(0, text)[0]


def cut_off(texts, width):
    """Of (text, icon) pairs, those wider than `width` pixels less the margins, with their
    widths."""
    scale = bpy.context.preferences.system.ui_scale
    room = width - SIDEBAR_MARGIN_PX * scale
    return [(text, round(text_px(text))) for text, icon in texts
            if text_px(text) + (ICON_PX * scale if icon != "NONE" else 0) > room]


def import_dialog_fits():
    """Generator: File > Import's file browser opened as a user opens it; each of molod's
    settings' names fits the place its sidebar gives it (then the browser is cancelled)."""
    operator = bpy.types.MOLOD_OT_import_structure
    with override():
        returned = bpy.ops.molod.import_structure("INVOKE_DEFAULT")
    browser = None
    for _ in range(40):
        yield 0.25
        browser = next(((w, a) for w in bpy.context.window_manager.windows
                        for a in w.screen.areas if a.type == "FILE_BROWSER"), None)
        if browser is not None:
            break
    if browser is None:
        check("the import's file browser opens", False,
              f"import_structure('INVOKE_DEFAULT') returned {sorted(returned)}; no file browser")
        return
    browser_window, area = browser
    for _ in range(40):  # its regions are laid out at its first redraw
        width = next(r for r in area.regions if r.type == "TOOL_PROPS").width
        if width > 1:
            break
        yield 0.25
    regions = {r.type: (r.width, r.height) for r in area.regions}
    scale = bpy.context.preferences.system.ui_scale
    room = width - DIALOG_MARGIN_PX * scale
    measured, cut = [], []
    for name, place in operator.DIALOG:
        label = bpy.ops.molod.import_structure.get_rna_type().properties[name].name
        need = text_px(label) + (0 if place == "SPLIT" else FIELD_PX * scale)
        have = room * SPLIT_SHARE - LABEL_PAD_PX * scale if place == "SPLIT" else room
        measured.append(f"{label} {need:.0f}/{have:.0f}")
        if need > have:
            cut.append(label)
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=browser_window, area=area, region=region):
        bpy.ops.file.cancel()
    yield 0.5
    check("the import dialog's settings each show their whole name",
          not cut, f"settings region {width} px (the browser's regions: {regions}); "
          f"needed/available px: {', '.join(measured)}; cut off: {cut}")


def sidebar_labels_fit(obj):
    """The molod tab's lines about `obj` (what it is, where its file is, its last frame)
    each fit the default sidebar."""
    ui = importlib.import_module(f"{PACKAGE}.molod_addon.blender.ui")
    scene = importlib.import_module(f"{PACKAGE}.molod_addon.blender.scene")
    viewport = importlib.import_module(f"{PACKAGE}.molod_addon.blender.viewport")
    area, _, _ = view3d()
    width = next(r for r in area.regions if r.type == "UI").width
    path = bpy.path.abspath(obj.molod.lod_path)
    colour_panel = importlib.import_module(f"{PACKAGE}.molod_addon.blender.colour_panel")
    dataset = scene.open_dataset(path)
    lines = [(line, "NONE") for line in dataset.summary()]
    lines += [(ui.lod_place(path), "FILEBROWSER")]
    lines += colour_panel.colour_lines(obj.molod, dataset)
    lines += ui.statistics_lines(viewport.last_stats[obj.name], obj.molod.style)
    cut = cut_off(lines, width)
    check(f"the sidebar's lines about {obj.name} fit its default width, uncut",
          not cut, f"sidebar {width} px; {len(lines)} lines; cut off (text, px): {cut}; "
          f"lines: {[text for text, _ in lines]}")


def main():
    prepare_scene()
    bpy.types.SpaceView3D.draw_handler_add(_pre_view, (), "WINDOW", "POST_VIEW")
    yield 0.5
    install()
    bpy.types.SpaceView3D.draw_handler_add(_post_view, (), "WINDOW", "POST_VIEW")
    prepare_scene()
    yield from import_dialog_fits()
    obj = yield from import_structure()
    for other in bpy.data.objects:
        other.select_set(False)
    started = time.time()
    yield from orbit(obj)
    RESULT["timings"]["orbit_s"] = round(time.time() - started, 1)
    started = time.time()
    yield from composite(obj)
    RESULT["timings"]["composite_s"] = round(time.time() - started, 1)
    yield from projections(obj)
    started = time.time()
    yield from surface_style(obj)
    RESULT["timings"]["surface_s"] = round(time.time() - started, 1)
    started = time.time()
    yield from effects(obj)
    RESULT["timings"]["effects_s"] = round(time.time() - started, 1)
    started = time.time()
    yield from shading_modes(obj)
    RESULT["timings"]["shading_modes_s"] = round(time.time() - started, 1)
    started = time.time()
    yield from rendered_shading(obj)
    RESULT["timings"]["rendered_s"] = round(time.time() - started, 1)
    started = time.time()
    yield from frame_rate_feedback(obj)
    RESULT["timings"]["frame_rate_s"] = round(time.time() - started, 1)
    yield from human_screenshot(obj)


def drive(main, persistent=False):
    """Run the generator `main` step by step from a Blender timer (each step yields the
    seconds to wait), record how it ended, and quit Blender. `persistent`: the timer
    survives loading a .blend (for runs that open files)."""
    generator = main()

    def tick():
        try:
            return max(0.01, float(next(generator) or 0.01))
        except StopIteration:
            pass
        except Failed as error:
            RESULT["fatal"] = str(error)
            print(f"molod-gui: stopped: {error}", flush=True)
        except Exception:
            RESULT["fatal"] = traceback.format_exc()
            check("script ran to the end", False, RESULT["fatal"])
        RESULT["finished"] = True  # (run.py: a crash leaves this out)
        save()
        bpy.app.timers.register(_quit, first_interval=0.5, persistent=persistent)
        return None

    bpy.app.timers.register(tick, first_interval=1.0, persistent=persistent)

def _quit():
    print(f"molod-gui: done, ok={RESULT.get('ok')}", flush=True)
    bpy.context.preferences.view.use_save_prompt = False  # no "save changes?" dialog
    with bpy.context.temp_override(window=window()):
        bpy.ops.wm.quit_blender()


def start(main, persistent=False):
    """Before the first step: no splash, an empty result; then :func:`drive`."""
    OUT.mkdir(parents=True, exist_ok=True)
    # the first-start "Quick Setup" splash would cover the 3D view (Blender opens it after
    # --python scripts have run, unless the preference says no)
    bpy.context.preferences.view.show_splash = False
    save()
    drive(main, persistent)


# tests/gui/faults_check.py imports this module for its helpers (Blender runs the --python
# script as __main__)
if __name__ == "__main__":
    start(main)

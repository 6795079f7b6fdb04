"""
``python -m molod_addon render FILE.lod -o OUT.png``: render a ``.lod`` with the MOLOD engine
in the ``bpy`` module, as ``blender -b`` would, and write the image and what the frame did.

The data set is an Empty at scale 0.01 (1 Blender unit = 100 Å); the camera frames it whole
(``--view full``), sees it whole from :data:`FAR_VIEW_DISTANCE` times as far (``--view far``:
where its atoms are smaller than a pixel and coarse levels are drawn) or one region of its
near side (``--view close``), or is given exactly by
``--camera-from`` (a JSON with ``view``, ``projection`` and ``size``, such as the ``camera``
of an earlier ``--stats`` file).
"""

import argparse
import contextlib
import json
import math
import os
import re
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from .core.placement import MAX_GRID
from .core.settings import FSTOP_RANGE, SETTINGS
from .core.units import BLENDER_UNITS_PER_ANGSTROM as WORLD_SCALE
_VIEW_DIRECTION = np.array([0.45, -0.75, 0.48])  # from the data set towards the camera
#: ``--view far``: the full view's camera this many times as far from the data set's centre.
FAR_VIEW_DISTANCE = 4.0


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"molod: error: {self.prog}: {message}", file=sys.stderr)
        sys.exit(2)


def main(argv=None):
    args = parse_arguments(argv)
    with _without_noise():
        return _render(args)


#: The render settings the command line takes (:data:`core.settings.SETTINGS` with a flag).
_FLAGGED = tuple(setting for setting in SETTINGS if setting.flag)
#: Settings whose flag may be left out, and what is drawn then (every other flag defaults
#: to its setting's default).
_LEFT_OUT = {"distance_threshold": "the distance to the data set's centre",
             "distance_tolerance": "a quarter of the data set's radius"}
#: What the command line adds to a setting's help.
_NOTES = {"target_fps": "it adapts over frames, so use it with --repeat"}


def parse_arguments(argv=None):
    """
    The checked arguments of ``python -m molod_addon`` (`argv`, or the process'); a bad one
    exits with status 2 and one line on stderr naming it and its range.

    Parameters
    ----------
    argv : list of str, optional

    Returns
    -------
    argparse.Namespace
        A render setting's value is under the setting's name (``args.error_pixels``); a
        choice is in lower case.
    """
    parser = _Parser(prog="python -m molod_addon")
    commands = parser.add_subparsers(required=True, metavar="COMMAND", parser_class=_Parser)
    render = commands.add_parser("render", help="render a .lod file with the MOLOD engine")
    render.add_argument("file", type=Path)
    render.add_argument("-o", "--output", type=Path, required=True, help="PNG to write")
    render.add_argument("--width", type=int, default=1920)
    render.add_argument("--height", type=int, default=1080)
    render.add_argument("--lod", default="auto",
                        help="auto, distance, framerate, or a level such as 2 or 2.5")
    render.add_argument("--view", choices=("full", "far", "close"), default="full",
                        help="the whole data set, the whole from 4 times as far, or a "
                             "close-up of its near side (default full)")
    render.add_argument("--orthographic", action="store_true")
    render.add_argument("--camera-from", type=Path, help="JSON with view, projection, size")
    render.add_argument("--grid", type=int, default=1, metavar="N",
                        help="draw N×N×N copies of the data set, spaced by its size (an Empty "
                             f"each, sharing the GPU pages; 1..{MAX_GRID})")
    render.add_argument("--transparent", action="store_true", help="transparent film")
    render.add_argument("--dof-focus", type=float, metavar="D",
                        help="depth of field: the focus distance along the view axis, Å "
                             "(with --dof-fstop; the camera's lens: 50 mm, 36 mm sensor)")
    render.add_argument("--dof-fstop", type=float, metavar="F",
                        help="depth of field: the camera's f-stop (with --dof-focus; "
                             f"{FSTOP_RANGE[0]:g}..{FSTOP_RANGE[1]:g})")
    for setting in _FLAGGED:
        _add_setting(render, setting)
    render.add_argument("--stats", type=Path, help="JSON of what the frame did")
    render.add_argument("--depth-out", type=Path, help="the Z pass in Å, as a .npy array")
    render.add_argument("--repeat", type=int, default=1,
                        help="render N times (a static camera: later frames upload nothing); "
                             "the image and stats are those of the last")
    args = parser.parse_args(argv)
    try:
        _check_arguments(args)
        args.camera = _read_camera(args.camera_from, args) if args.camera_from else None
    except _Failed as error:
        parser.error(str(error))
    return args


def _add_setting(parser, setting):
    """The argument of a render setting: its flag, with the setting's default (or none, where
    :data:`_LEFT_OUT` says what leaving it out means) and its description as help."""
    if setting.kind == "BOOL":
        parser.add_argument(setting.flag, dest=setting.name, default=setting.default,
                            action="store_false" if setting.default else "store_true",
                            help=_escaped(f"{setting.label} {'off' if setting.default else 'on'}."
                                          f" {setting.description}"))
        return
    if setting.kind == "ENUM":
        # the choices in lower case, as a user types them
        options = dict(type=str.lower, default=setting.default.lower(),
                       choices=[identifier.lower() for identifier, _, _ in setting.items])
        more = [f"default {setting.default.lower()}"]
    else:
        unit = f" {setting.unit}" if setting.unit else ""
        options = dict(type=float if setting.kind == "FLOAT" else int,
                       default=None if setting.name in _LEFT_OUT else setting.default,
                       metavar=_METAVAR_OF_UNIT.get(setting.unit) or
                       ("X" if setting.kind == "FLOAT" else "N"))
        more = [f"{setting.minimum:g}..{setting.maximum:g}{unit}",
                f"default: {_LEFT_OUT[setting.name]}" if setting.name in _LEFT_OUT
                else f"default {setting.default:g}"]
    more += [_NOTES[setting.name]] if setting.name in _NOTES else []
    parser.add_argument(setting.flag, dest=setting.name, **options,
                        help=_escaped(f"{setting.description} ({'; '.join(more)})"))


_METAVAR_OF_UNIT = {"Å": "Å", "px": "PX", "MB": "MB", "fps": "FPS"}


def _escaped(help_text):
    """`help_text` as argparse takes it (which formats ``%``)."""
    return help_text.replace("%", "%%")


#: Lines Blender's C code prints during a background render that tell a user nothing: Mesa's
#: complaint, three times per process, that the EGL context made for offscreen drawing has no
#: window surface (harmless: nothing is drawn to a window), and Blender's "Saved:" line of the
#: temporary image (molod says what it wrote).
_NOISE = (re.compile(rb"EGL Error \(0x3009\): EGL_BAD_MATCH"),
          re.compile(rb"\|\s*Saved: '.*\.partial\.png'"))


@contextlib.contextmanager
def _without_noise():
    """Leave out the :data:`_NOISE` lines of what this process writes to its standard output
    and error meanwhile, at the file descriptors (where Blender's C code writes); everything
    else passes through unchanged and in order."""
    sys.stdout.flush()
    sys.stderr.flush()
    kept, readers = [], []
    for fd in (1, 2):
        read_end, write_end = os.pipe()
        original = os.dup(fd)
        os.dup2(write_end, fd)
        os.close(write_end)
        reader = threading.Thread(target=_pass_lines, args=(read_end, original), daemon=True)
        reader.start()
        kept.append((fd, original))
        readers.append(reader)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, original in kept:
            os.dup2(original, fd)  # closes the pipe's write end: its reader reaches the end
        for reader in readers:
            reader.join()
        for _, original in kept:
            os.close(original)


def _pass_lines(read_end, out):
    with os.fdopen(read_end, "rb") as pipe:
        for line in pipe:
            if not any(noise.search(line) for noise in _NOISE):
                os.write(out, line)


#: The focal length of the command line's camera: Blender's default camera (36 mm sensor).
_LENS_MM = 50.0
#: The largest entry of a camera matrix: Blender units (1 = 100 Å) far beyond any scene, and
#: within float32 precision for the products the renderer forms.
_CAMERA_ENTRY_MAX = 1e9
#: Image sizes the command line renders: Blender's smallest, and the largest texture side
#: the GPU module allocates here (supersampling included).
_IMAGE_SIDE = (4, 16384)


class _Failed(Exception):
    """A render that cannot be made; the message is the one line printed."""


def _check_arguments(args):
    """Every numeric argument within its range, before anything is opened or written."""
    for setting in _FLAGGED:
        value = getattr(args, setting.name)
        if setting.kind in ("FLOAT", "INT") and value is not None:
            _within(setting.flag, value, setting.minimum, setting.maximum)
    low, high = _IMAGE_SIDE
    for name in ("width", "height"):
        value = getattr(args, name)
        if not low <= value * args.supersampling <= high:
            raise _Failed(f"--{name} times --supersampling must be within {low}..{high} pixels "
                          f"(got {value} × {args.supersampling})")
    if (args.dof_focus is None) != (args.dof_fstop is None):
        raise _Failed("--dof-focus and --dof-fstop go together")
    if args.dof_focus is not None:
        if args.orthographic:
            raise _Failed("--dof-focus needs a perspective camera (not --orthographic)")
        focal_length = _LENS_MM / 1000 / WORLD_SCALE  # Å
        if not focal_length < args.dof_focus <= 1e9:
            raise _Failed(f"--dof-focus must lie beyond the lens' focal length, "
                          f"{focal_length:g} Å (got {args.dof_focus:g})")
        _within("--dof-fstop", args.dof_fstop, *FSTOP_RANGE)
    if args.repeat < 1:
        raise _Failed(f"--repeat must be at least 1 (got {args.repeat})")
    if not 1 <= args.grid <= MAX_GRID:
        raise _Failed(f"--grid must be within 1..{MAX_GRID} (got {args.grid})")
    if args.lod not in ("auto", "distance", "framerate"):
        try:
            level = float(args.lod)
        except ValueError:
            level = math.nan
        if not math.isfinite(level) or level < 0:
            raise _Failed(f"--lod must be auto, distance, framerate or a level ≥ 0 "
                          f"(got '{args.lod}')")
    if not args.output.parent.is_dir():
        raise _Failed(f"-o {args.output}: the folder {args.output.parent} does not exist")


def _within(name, value, low, high):
    if not low <= value <= high:  # (false for nan too)
        raise _Failed(f"{name} must be within {low:g}..{high:g} (got {value:g})")


def _read_camera(path, args):
    """View, projection (4×4, finite, invertible) and size of a camera JSON (the ``camera``
    of a ``--stats`` file, or that object alone), checked against the other arguments."""
    try:
        camera = json.loads(path.read_text())
        camera = camera.get("camera", camera)
        view = np.array(camera["view"], dtype=np.float64)
        projection = np.array(camera["projection"], dtype=np.float64)
        width, height = (int(side) for side in camera["size"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise _Failed(f"--camera-from {path}: not a camera JSON ({error})") from None
    for name, matrix in (("view", view), ("projection", projection)):
        if matrix.shape != (4, 4) or not (np.abs(matrix) <= _CAMERA_ENTRY_MAX).all():
            raise _Failed(f"--camera-from {path}: '{name}' must be a 4×4 matrix of numbers "
                          f"within ±{_CAMERA_ENTRY_MAX:g}")
        # a camera that maps space onto a plane (or past float precision) shows nothing
        if not np.linalg.cond(matrix) < 1e12:
            raise _Failed(f"--camera-from {path}: '{name}' is singular")
    low, high = _IMAGE_SIDE
    s = args.supersampling
    if not (low <= width * s <= high and low <= height * s <= high):
        raise _Failed(f"--camera-from {path}: 'size' times --supersampling must be within "
                      f"{low}..{high} pixels (got {width}×{height} × {s})")
    if args.dof_focus is not None and projection[3, 3] != 0:
        raise _Failed(f"--camera-from {path}: --dof-focus needs a perspective camera")
    return {"view": view.tolist(), "projection": projection.tolist(), "size": [width, height]}


def _render(args):
    import bpy

    from . import register
    from .blender import scene as molod_scene
    from .core.dataset import Dataset
    from .core.errors import LodFormatError

    # the image is rendered into a new file of its own and renamed once the frame succeeded
    handle, partial = tempfile.mkstemp(suffix=".partial.png", prefix=f".{args.output.stem}.",
                                       dir=args.output.parent)
    os.close(handle)
    partial = Path(partial)
    try:
        dataset = Dataset(args.file)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        register()
        scene = bpy.context.scene
        size = _place_camera(args, scene, dataset)
        _set_depth_of_field(args, scene)
        _set_scene(args, scene)
        _add_dataset(args, scene, dataset)
        _set_output(args, scene, size, partial)
        stats = _render_frames(args, size)
        os.replace(partial, args.output)
    except (LodFormatError, _Failed) as error:
        print(f"molod: error: {error}", file=sys.stderr)
        return 2
    finally:
        partial.unlink(missing_ok=True)
    if args.stats:
        args.stats.write_text(json.dumps(stats, indent=1))
    if stats["pages_overflow"]:
        print(f"molod: warning: the GPU budget of {args.gpu_budget_mb:g} MB held "
              f"{stats['pages_visible'] - stats['pages_overflow']} of the "
              f"{stats['pages_visible']} pages in view; the others were drawn as one sphere "
              f"per page (raise --gpu-budget-mb)", file=sys.stderr)
    molod_scene.release()  # free GPU resources before Blender's exit-time leak check
    print(f"molod: wrote {args.output} ({stats['points_drawn']:,} of {stats['points_total']:,}"
          f" points, {stats['pages_visible']} of {stats['pages_total']} pages visible, "
          f"{stats['frame_ms']:.0f} ms)", file=sys.stderr)
    return 0


def _place_camera(args, scene, dataset):
    """The scene camera: from ``--camera-from`` exactly, or framing the data set; returns
    the image size."""
    import bpy
    import mathutils

    from .blender.scene import CAMERA_OVERRIDE

    camera = args.camera
    if camera is None:
        size = (args.width, args.height)
        _add_camera(scene, dataset, args.view, args.orthographic, size, args.grid)
        return size
    scene[CAMERA_OVERRIDE] = json.dumps(
        {"view": camera["view"], "projection": camera["projection"]})
    # Blender renders only scenes with a camera: one placed where the view matrix says
    placed = bpy.data.objects.new("molod camera", bpy.data.cameras.new("molod camera"))
    placed.matrix_world = mathutils.Matrix(np.linalg.inv(camera["view"]).tolist())
    scene.collection.objects.link(placed)
    scene.camera = placed
    return tuple(camera["size"])


def _set_depth_of_field(args, scene):
    """The camera's depth of field from ``--dof-*``, as a Blender user sets it."""
    camera = scene.camera.data
    if args.dof_focus is None:
        return
    camera.dof.use_dof = True
    camera.dof.focus_distance = args.dof_focus * WORLD_SCALE
    camera.dof.aperture_fstop = args.dof_fstop


def _set_scene(args, scene):
    """The command line's settings of the scene (supersampling, the largest blur, ambient
    occlusion and edges, on unless ``--no-ao`` and ``--no-edges`` turn them off)."""
    _copy_settings(args, scene.molod, "SCENE")


def _copy_settings(args, settings, holder):
    """Each of `holder`'s render settings that the command line gave, into `settings` (its
    property group); a choice in Blender's upper case."""
    for setting in _FLAGGED:
        value = getattr(args, setting.name)
        if setting.holder == holder and value is not None:
            setattr(settings, setting.name, value.upper() if setting.kind == "ENUM" else value)


def _add_dataset(args, scene, dataset):
    """The data set's Empty with the command line's settings, and its copies of ``--grid``
    (Empties of the same file, as a user's duplicates are)."""
    import bpy

    from .blender.scene import place_lattice

    holder = bpy.data.objects.new(dataset.metadata["source"].get("name") or "molod", None)
    holder.scale = (WORLD_SCALE,) * 3
    scene.collection.objects.link(holder)
    _set_dataset(args, scene, dataset, holder)
    bounds = dataset.metadata["bounds"]
    place_lattice(holder, args.grid, bounds["min"], bounds["max"])


def _set_dataset(args, scene, dataset, holder):
    """The command line's settings of the data set's Empty."""
    settings = holder.molod
    settings.lod_path = str(args.file.resolve())
    missing = dataset.missing_for(args.colour_scheme.upper())
    if missing:
        raise _Failed(f"--colour {args.colour_scheme}: {dataset.path}: {missing[0].lower()}"
                      f"{missing[1:]}")
    # the mode and its level first: a distance given overrides the one the mode chooses
    _set_lod(settings, args.lod, dataset, scene)
    _copy_settings(args, settings, "DATA_SET")


def _set_output(args, scene, size, path):
    """The MOLOD engine, the image size and the PNG to write (`path`), colours as drawn."""
    scene.render.engine = "MOLOD"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = args.transparent
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"  # colours as drawn, no tone mapping
    scene.render.filepath = str(path.resolve())


def _render_frames(args, size):
    """Render ``--repeat`` times; the last frame's statistics, with every frame's time and
    CPU time and the camera. Writes the depth (``--depth-out``)."""
    import bpy

    from .blender import engine

    frame_ms, plan_ms = [], []
    for _ in range(max(args.repeat, 1)):
        engine.last_frame.clear()
        try:
            bpy.ops.render.render(write_still=True)
        except RuntimeError as error:  # what the engine reported, e.g. an unreadable page
            raise _Failed(_reported(error)) from None
        if not engine.last_frame:
            raise _Failed(f"{args.file}: nothing was rendered")
        frame_ms.append(engine.last_frame["stats"]["frame_ms"])
        plan_ms.append(engine.last_frame["stats"]["plan_ms"])
    stats = dict(engine.last_frame["stats"], frame_ms_all=frame_ms, plan_ms_all=plan_ms)
    if args.depth_out:
        depth = engine.last_frame["depth"]
        np.save(args.depth_out, np.where(depth < 1e9, depth / WORLD_SCALE, np.inf))
    stats["camera"] = {"view": engine.last_frame["view"].tolist(),
                       "projection": engine.last_frame["projection"].tolist(),
                       "size": list(size)}
    return stats


def _reported(error):
    """The engine's report from the RuntimeError Blender raises for it, on one line and
    without the prefixes Blender ("Error: ") and the engine ("molod: ") put before it."""
    message = " ".join(str(error).split())
    for prefix in ("Error: ", "molod: "):
        message = message.removeprefix(prefix)
    return message


def _set_lod(settings, lod, dataset, scene):
    if lod == "auto":
        settings.lod_mode = "AUTO"
    elif lod == "framerate":
        # the render engine keeps its renderer across the frames of --repeat, and renders
        # that adapt let the mode measure them and drop a level as it does in the viewport
        settings.lod_mode = "FRAMERATE"
        scene.molod.framerate_in_renders = "ADAPT"
    elif lod == "distance":
        settings.lod_mode = "DISTANCE"
        centre, radius = _bounding_sphere(dataset)
        camera = scene.camera
        distance = radius * 2 if camera is None else float(np.linalg.norm(
            np.array(camera.location) / WORLD_SCALE - centre))
        settings.distance_threshold = distance
        settings.distance_tolerance = radius / 4
    else:
        level = float(lod)  # a finite level ≥ 0: _check_arguments
        if level > dataset.n_levels - 1:
            raise _Failed(f"--lod {lod}: {dataset.path} has levels 0..{dataset.n_levels - 1}")
        settings.lod_mode = "MANUAL"
        settings.basic_level = int(math.floor(level))
        settings.render_level = level


def _bounding_sphere(dataset, grid=1):
    """Centre and radius (Å) of the data set's bounds, or of its ``--grid`` lattice's."""
    low, high = np.array(dataset.metadata["bounds"]["min"]), np.array(dataset.metadata["bounds"]["max"])
    high = high + (grid - 1) * (high - low)
    return (low + high) / 2, float(np.linalg.norm(high - low) / 2)


def _add_camera(scene, dataset, view, orthographic, size, grid=1):
    """A camera that frames the whole data set (every copy of a ``--grid``), or a region of
    its near side (Å -> world)."""
    import bpy
    import mathutils

    centre, radius = _bounding_sphere(dataset, grid)
    direction = _VIEW_DIRECTION / np.linalg.norm(_VIEW_DIRECTION)
    data = bpy.data.cameras.new("molod camera")
    aspect = size[0] / size[1]
    half_fov = data.angle / 2 if aspect >= 1 else math.atan(math.tan(data.angle / 2) * aspect)
    if view in ("full", "far"):
        target = centre
        distance = radius / math.sin(half_fov) * 1.02
        if view == "far":
            distance *= FAR_VIEW_DISTANCE
    else:
        # the nearest page along the view direction, seen from a few page sizes away
        page_centre = (dataset.box_min + dataset.box_max) / 2
        front = int(np.argmax((page_centre - centre) @ direction))
        target = page_centre[front]
        extent = float(np.linalg.norm(dataset.box_max[front] - dataset.box_min[front]))
        distance = 0.3 * extent
    location = target + direction * distance
    data.clip_start = max(distance - 2.2 * radius, 1e-3 * distance) * WORLD_SCALE
    # a close-up ends a few page sizes behind its region, as a user sets the clip end
    depth = 0.6 * extent if view == "close" else 2.2 * radius
    data.clip_end = (distance + depth) * WORLD_SCALE
    if orthographic:
        data.type = "ORTHO"
        data.ortho_scale = 2 * radius * WORLD_SCALE * max(aspect, 1.0) * 1.02
    camera = bpy.data.objects.new("molod camera", data)
    camera.location = location * WORLD_SCALE
    forward = mathutils.Vector((target - location).tolist())
    camera.rotation_euler = forward.to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(camera)
    scene.camera = camera

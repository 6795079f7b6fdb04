"""
``python -m molod_addon render FILE.lod -o OUT.png``: render a ``.lod`` with the MOLOD engine
in the ``bpy`` module, as ``blender -b`` would, and write the image and what the frame did.

The data set is an Empty at scale 0.01 (1 Blender unit = 100 Å); the camera frames it whole
(``--view full``) or one region of its near side (``--view close``), or is given exactly by
``--camera-from`` (a JSON with ``view``, ``projection`` and ``size``, such as the ``camera``
of an earlier ``--stats`` file).
"""

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from .core.surface import DEFAULT_SHARPNESS
from .core.units import BLENDER_UNITS_PER_ANGSTROM as WORLD_SCALE
_VIEW_DIRECTION = np.array([0.45, -0.75, 0.48])  # from the data set towards the camera


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"molod: error: {self.prog}: {message}", file=sys.stderr)
        sys.exit(2)


def main(argv=None):
    parser = _Parser(prog="python -m molod_addon")
    commands = parser.add_subparsers(required=True, metavar="COMMAND", parser_class=_Parser)
    render = commands.add_parser("render", help="render a .lod file with the MOLOD engine")
    render.add_argument("file", type=Path)
    render.add_argument("-o", "--output", type=Path, required=True, help="PNG to write")
    render.add_argument("--width", type=int, default=1920)
    render.add_argument("--height", type=int, default=1080)
    render.add_argument("--lod", default="auto", help="auto, distance, or a level such as 2 or 2.5")
    render.add_argument("--error-pixels", type=float, default=1.0, help="auto: pixel budget")
    render.add_argument("--distance-threshold", type=float, help="distance: Å (default: "
                        "the distance to the data set's centre)")
    render.add_argument("--distance-tolerance", type=float, help="distance: Å (default: a "
                        "quarter of the data set's radius)")
    render.add_argument("--view", choices=("full", "close"), default="full")
    render.add_argument("--orthographic", action="store_true")
    render.add_argument("--camera-from", type=Path, help="JSON with view, projection, size")
    render.add_argument("--colour", choices=("element", "chain"), default="element")
    render.add_argument("--style", choices=("spheres", "surface"), default="spheres",
                        help="van der Waals spheres, or the Gaussian surface")
    render.add_argument("--sharpness", type=float, default=DEFAULT_SHARPNESS,
                        help="surface: sharpness of the Gaussians, 0.5..16 (default "
                             f"{DEFAULT_SHARPNESS:g}, the closest to the solvent-excluded "
                             "surface)")
    render.add_argument("--gpu-budget-mb", type=float, default=2048.0)
    render.add_argument("--overlay", choices=("NONE", "AGE", "LEVEL"), default="NONE")
    render.add_argument("--transparent", action="store_true", help="transparent film")
    render.add_argument("--supersampling", type=int, default=1, choices=(1, 2, 3, 4),
                        help="samples per pixel edge, averaged (antialiasing; default 1)")
    render.add_argument("--stats", type=Path, help="JSON of what the frame did")
    render.add_argument("--depth-out", type=Path, help="the Z pass in Å, as a .npy array")
    render.add_argument("--repeat", type=int, default=1,
                        help="render N times (a static camera: later frames upload nothing); "
                             "the image and stats are those of the last")
    render.add_argument("--no-cull", action="store_true",
                        help="draw pages outside the view too (for comparisons)")
    render.add_argument("--no-occlusion", action="store_true",
                        help="draw hidden blocks of points too (for comparisons)")
    args = parser.parse_args(argv)
    if not 0.5 <= args.sharpness <= 16:  # (false for nan too)
        parser.error(f"--sharpness must be within 0.5..16 (got {args.sharpness:g})")
    return _render(args)


class _Failed(Exception):
    """A render that cannot be made; the message is the one line printed."""


def _render(args):
    import bpy

    from . import register
    from .blender import scene as molod_scene
    from .core.dataset import Dataset
    from .core.errors import LodFormatError

    try:
        dataset = Dataset(args.file)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        register()
        scene = bpy.context.scene
        size = _place_camera(args, scene, dataset)
        _add_dataset(args, scene, dataset)
        _set_output(args, scene, size)
        stats = _render_frames(args, size)
    except (LodFormatError, _Failed) as error:
        print(f"molod: error: {error}", file=sys.stderr)
        return 2
    if args.stats:
        args.stats.write_text(json.dumps(stats, indent=1))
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

    if not args.camera_from:
        size = (args.width, args.height)
        _add_camera(scene, dataset, args.view, args.orthographic, size)
        return size
    try:
        camera = json.loads(args.camera_from.read_text())
        camera = camera.get("camera", camera)
        camera["view"], camera["projection"], camera["size"]
    except (OSError, ValueError, KeyError, AttributeError) as error:
        raise _Failed(f"{args.camera_from}: not a camera JSON ({error})") from None
    scene[CAMERA_OVERRIDE] = json.dumps(
        {"view": camera["view"], "projection": camera["projection"]})
    # Blender renders only scenes with a camera: one placed where the view matrix says
    placed = bpy.data.objects.new("molod camera", bpy.data.cameras.new("molod camera"))
    placed.matrix_world = mathutils.Matrix(np.linalg.inv(camera["view"]).tolist())
    scene.collection.objects.link(placed)
    scene.camera = placed
    return tuple(camera["size"])


def _add_dataset(args, scene, dataset):
    """The data set's Empty with the command line's settings."""
    import bpy

    holder = bpy.data.objects.new(dataset.metadata["source"].get("name") or "molod", None)
    holder.scale = (WORLD_SCALE,) * 3
    scene.collection.objects.link(holder)
    settings = holder.molod
    settings.lod_path = str(args.file.resolve())
    settings.colour_scheme = args.colour.upper()
    settings.style = args.style.upper()
    settings.sharpness = args.sharpness
    settings.gpu_budget_mb = args.gpu_budget_mb
    settings.debug_overlay = args.overlay
    settings.error_pixels = args.error_pixels
    settings.frustum_culling = not args.no_cull
    settings.occlusion_culling = not args.no_occlusion
    _set_lod(settings, args.lod, dataset, scene)
    if args.distance_threshold is not None:
        settings.distance_threshold = args.distance_threshold
    if args.distance_tolerance is not None:
        settings.distance_tolerance = args.distance_tolerance


def _set_output(args, scene, size):
    """The MOLOD engine, the image size and the PNG to write, colours as drawn."""
    scene.render.engine = "MOLOD"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = args.transparent
    scene.molod.supersampling = args.supersampling
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"  # colours as drawn, no tone mapping
    scene.render.filepath = str(args.output.resolve())


def _render_frames(args, size):
    """Render ``--repeat`` times; the last frame's statistics, with every frame's time and
    the camera. Writes the depth (``--depth-out``)."""
    import bpy

    from .blender import engine

    frame_ms = []
    for _ in range(max(args.repeat, 1)):
        engine.last_frame.clear()
        try:
            bpy.ops.render.render(write_still=True)
        except RuntimeError as error:  # what the engine reported, e.g. an unreadable page
            raise _Failed(" ".join(str(error).split())) from None
        if not engine.last_frame:
            raise _Failed(f"{args.file}: nothing was rendered")
        frame_ms.append(engine.last_frame["stats"]["frame_ms"])
    stats = dict(engine.last_frame["stats"], frame_ms_all=frame_ms)
    if args.depth_out:
        depth = engine.last_frame["depth"]
        np.save(args.depth_out, np.where(depth < 1e9, depth / WORLD_SCALE, np.inf))
    stats["camera"] = {"view": engine.last_frame["view"].tolist(),
                       "projection": engine.last_frame["projection"].tolist(),
                       "size": list(size)}
    return stats


def _set_lod(settings, lod, dataset, scene):
    if lod == "auto":
        settings.lod_mode = "AUTO"
    elif lod == "distance":
        settings.lod_mode = "DISTANCE"
        centre, radius = _bounding_sphere(dataset)
        camera = scene.camera
        distance = radius * 2 if camera is None else float(np.linalg.norm(
            np.array(camera.location) / WORLD_SCALE - centre))
        settings.distance_threshold = distance
        settings.distance_tolerance = radius / 4
    else:
        try:
            level = float(lod)
        except ValueError:
            print(f"molod: error: --lod must be auto, distance or a level (got '{lod}')",
                  file=sys.stderr)
            sys.exit(2)
        settings.lod_mode = "MANUAL"
        settings.basic_level = int(math.floor(level))
        settings.render_level = level


def _bounding_sphere(dataset):
    low, high = np.array(dataset.metadata["bounds"]["min"]), np.array(dataset.metadata["bounds"]["max"])
    return (low + high) / 2, float(np.linalg.norm(high - low) / 2)


def _add_camera(scene, dataset, view, orthographic, size):
    """A camera that frames the whole data set, or a region of its near side (Å -> world)."""
    import bpy
    import mathutils

    centre, radius = _bounding_sphere(dataset)
    direction = _VIEW_DIRECTION / np.linalg.norm(_VIEW_DIRECTION)
    data = bpy.data.cameras.new("molod camera")
    aspect = size[0] / size[1]
    half_fov = data.angle / 2 if aspect >= 1 else math.atan(math.tan(data.angle / 2) * aspect)
    if view == "full":
        target = centre
        distance = radius / math.sin(half_fov) * 1.02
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
    depth = 2.2 * radius if view == "full" else 0.6 * extent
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

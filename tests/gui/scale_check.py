"""
A billion-atom scene in a real Blender window: the third script that ``tests/gui/run.py`` runs
through ``../shared/tools/blender-gui-rig.sh``, in a Blender of its own.

It installs molod from the zip (with the helpers of ``viewport_check.py``, staged beside the
inputs by run.py), imports 1M4X assembly 1 through the import operator (instanced: 1,680
copies of a 9,693-atom unit, one stored page), places a 4 × 4 × 4 lattice of it with
*Place Copies in a Lattice* (64 Empties of the one ``.lod``: 1,042,191,360 atoms), and checks
from the renderer's statistics of real redraws, Blender's own memory and screenshots:

1. the lattice's full view draws every copy, coarsely, from pages held once, within the
   memory of this machine;
2. a close view of the lattice's corner capsid draws it finer than the copies far behind it,
   which are coarse or culled;
3. Realize of the imported copy for the scene camera places its prototypes with Geometry
   Nodes instances.

Every check lands in ``/out/result.json``; screenshots in ``/out``. Inputs (``$MOLOD_SRC``,
default ``/src``): ``config.json`` (``zip``, ``scale_structure``, ``scale_assembly``), the
files it names and ``viewport_check.py``.
"""

import os
import sys
import time
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

SRC = Path(os.environ.get("MOLOD_SRC", "/src"))
sys.path.insert(0, str(SRC))
import viewport_check as base  # noqa: E402  (staged beside the inputs by run.py)
from viewport_check import (PACKAGE, RESULT, Failed, Frames, check, note,  # noqa: E402
                            override, redraw, save, screenshot, view3d)

STRUCTURE = SRC / base.CONFIG["scale_structure"]
ASSEMBLY = base.CONFIG.get("scale_assembly", "1")
OBJECT_NAME = f"{STRUCTURE.name.split('.')[0]} assembly {ASSEMBLY}"
GRID = 4
COPIES_ATOMS = 16_284_240  # 1M4X assembly 1: 1,680 copies of 9,693 atoms
#: Blender's peak resident memory allowed for the whole run (this machine has 24 GB).
PEAK_LIMIT_MB = 8000
#: The lattice's overview in Auto mode: each copy's error within this many pixels (a
#: billion atoms seen whole; the close view keeps it too).
ERROR_PIXELS = 3.0
FRAME_TIMEOUT = 420  # s: llvmpipe fills some 0.3 M impostors a second


def peak_memory_mb():
    """Blender's peak and current resident memory (VmHWM, VmRSS), MB."""
    status = Path("/proc/self/status").read_text().splitlines()
    values = {line.split(":")[0]: int(line.split()[1]) / 1024 for line in status
              if line.startswith(("VmHWM", "VmRSS"))}
    return round(values["VmHWM"]), round(values["VmRSS"])


def import_instanced():
    """Generator: import the structure's assembly as instances; returns its Empty."""
    started = time.time()
    with override():
        returned = bpy.ops.molod.import_structure(
            filepath=str(STRUCTURE), assembly=ASSEMBLY, cache_location="USER", instanced=True)
    if returned != {"RUNNING_MODAL"}:
        raise Failed(f"the import returned {sorted(returned)}")
    while OBJECT_NAME not in bpy.data.objects:
        if time.time() - started > 300:
            raise Failed(f"no object '{OBJECT_NAME}' 300 s after the import started")
        yield 0.25
    build_s = time.time() - started
    RESULT["timings"]["import_s"] = round(build_s, 1)
    obj = bpy.data.objects[OBJECT_NAME]
    lod = Path(bpy.path.abspath(obj.molod.lod_path))
    check("the instanced import of 1M4X assembly 1 builds in seconds into a small .lod",
          build_s < 120 and lod.stat().st_size < 5e6,
          f"'{obj.name}' after {build_s:.1f} s; {lod.name} {lod.stat().st_size / 1e6:.2f} MB")
    return obj


def lattice_objects(obj):
    return [o for o in bpy.data.objects if o.molod.lod_path == obj.molod.lod_path]


def place_lattice(obj):
    for other in bpy.data.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    with override():
        returned = bpy.ops.molod.place_lattice(count=GRID)
    copies = lattice_objects(obj)
    for copy in copies:
        copy.molod.error_pixels = ERROR_PIXELS
    check("Place Copies in a Lattice makes 4 × 4 × 4 Empties of the one .lod",
          returned == {"FINISHED"} and len(copies) == GRID ** 3,
          f"returned {sorted(returned)}; {len(copies)} Empties of {Path(obj.molod.lod_path).name}")
    return copies


def lattice_box(copies):
    """World box (lowest, highest corner) of the copies' Empties' data sets."""
    scene = sys.modules[f"{PACKAGE}.molod_addon.blender.scene"]
    placement = sys.modules[f"{PACKAGE}.molod_addon.core.placement"]
    boxes = np.array([placement.world_box(*scene.dataset_box(c)) for c in copies])
    return boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0), boxes


def look(target, direction, distance):
    """Put the 3D view at `distance` from `target`, looking along `direction`."""
    _, _, space = view3d()
    r3d = space.region_3d
    r3d.view_perspective = "PERSP"
    r3d.view_location = Vector(target)
    r3d.view_distance = float(distance)
    r3d.view_rotation = Vector((0.0, 0.0, -1.0)).rotation_difference(Vector(direction))
    space.clip_start, space.clip_end = float(distance) * 1e-3, float(distance) * 20


def frame_stats(copies, label):
    """Generator: redraw once; returns the frame's statistics of every copy and its seconds."""
    started = time.time()
    frames = yield from redraw(timeout=FRAME_TIMEOUT)
    seconds = time.time() - started
    stats = {}
    for frame in frames:
        stats.update({name: s for name, s in frame["stats"].items()
                      if name in {c.name for c in copies}})
    if len(stats) != len(copies):
        raise Failed(f"{label}: statistics of {len(stats)} of {len(copies)} copies")
    summary = {"label": label, "seconds": round(seconds, 1),
               "points_total": sum(s["points_total"] for s in stats.values()),
               "points_drawn": sum(s["points_drawn"] for s in stats.values()),
               "copies_drawn": sum(1 for s in stats.values() if s["points_drawn"]),
               # selected, but every point behind nearer copies (culled on the GPU)
               "copies_hidden": sum(1 for s in stats.values()
                                    if s["points_selected"] and not s["points_drawn"]),
               "levels": sorted({int(level) for s in stats.values()
                                 for level in s["points_drawn_per_level"]}),
               "gpu_mb": round(max(s["gpu_bytes"] for s in stats.values()) / 1e6, 2),
               "draw_calls": next(iter(stats.values()))["draw_calls"],  # the frame's
               "memory_mb": peak_memory_mb()}
    RESULT["stats"].append(summary)
    save()
    return stats, summary


def full_view(obj, copies):
    low, high, _ = lattice_box(copies)
    centre, radius = (low + high) / 2, np.linalg.norm(high - low) / 2
    look(centre, (-0.45, 0.8, -0.4), 2.4 * radius)
    stats, full = yield from frame_stats(copies, "the lattice's full view")
    check("full view: every copy counts its atoms (1.04 billion) and is drawn or hidden",
          full["points_total"] == GRID ** 3 * COPIES_ATOMS and full["copies_drawn"] > 0
          and full["copies_drawn"] + full["copies_hidden"] == len(copies),
          f"{full['points_total']:,} atoms in {len(copies)} Empties; {full['copies_drawn']} drawn, "
          f"{full['copies_hidden']} hidden behind nearer copies; "
          f"{full['points_drawn']:,} points at levels {full['levels']}; "
          f"{full['draw_calls']} draw calls; {full['seconds']} s")
    check("full view: coarse levels only, from GPU pages held once for all 64 copies",
          min(full["levels"]) >= 1 and full["gpu_mb"] < 64,
          f"levels {full['levels']}; {full['gpu_mb']} MB of GPU pages; "
          f"Blender's memory {full['memory_mb'][1]:,} MB (peak {full['memory_mb'][0]:,} MB)")
    yield from screenshot("lattice-full")
    shown = _molecule_fraction()
    check("full view: the screenshot shows the lattice", shown > 0.2,
          f"{shown:.0%} of the 3D view covered")
    return full


def close_view(obj, copies, full):
    _, _, boxes = lattice_box(copies)
    corner = boxes[0]  # the Empty at the lattice's lowest corner (the imported one)
    size = corner[1] - corner[0]
    look((corner[0] + corner[1]) / 2, (1.0, 1.0, 1.0), 0.9 * np.linalg.norm(size))
    stats, close = yield from frame_stats(copies, "close to the corner capsid")
    eye = (corner[0] + corner[1]) / 2 - 0.9 * size / np.sqrt(3)
    distance = {c.name: np.linalg.norm(box.mean(axis=0) - eye) for c, box in zip(copies, boxes)}
    finest = {name: min(map(int, s["points_drawn_per_level"])) for name, s in stats.items()
              if s["points_drawn"]}
    far = [name for name in stats if distance[name] > 2 * np.linalg.norm(size)]
    far_levels = sorted({finest[name] for name in far if name in finest})
    check("close view: the near capsid finer than every copy far behind it, those coarse",
          obj.name in finest and far and all(level > finest[obj.name] for level in far_levels)
          and all(level >= 2 for level in far_levels),
          f"the near copy from level {finest.get(obj.name)} "
          f"({stats[obj.name]['points_drawn']:,} points); {len(far)} copies over 2 capsids "
          f"away: {sum(name in finest for name in far)} drawn, from levels {far_levels}; "
          f"{close['points_drawn']:,} points in all ({full['points_drawn']:,} in the full "
          f"view), {close['copies_drawn']} copies drawn; {close['seconds']} s")
    yield from screenshot("lattice-close")
    peak, _ = peak_memory_mb()
    check("Blender's peak memory stays within this machine's", peak < PEAK_LIMIT_MB,
          f"peak resident {peak:,} MB (limit {PEAK_LIMIT_MB:,} MB)")


def realize_instances(obj):
    """Realize the imported copy for a small still: Blender instances of its prototype, in
    this Blender's Geometry Nodes."""
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 320, 180
    scene.render.resolution_percentage = 100
    for other in bpy.data.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    with override():
        framed = bpy.ops.molod.camera_frame_selected()
        started = time.time()
        returned = bpy.ops.molod.realize(frames="CURRENT")
    seconds = time.time() - started
    yield 0.1
    root = bpy.data.objects.get(f"{obj.name} (realized)")
    if framed != {"FINISHED"} or returned != {"FINISHED"} or root is None:
        raise Failed(f"Realize: framing returned {sorted(framed)}, Realize {sorted(returned)}")
    groups = list(root.children)
    held = sum(len(child.data.vertices) for group in groups for child in group.children)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    placed = [len(i.object.data.points) for i in depsgraph.object_instances
              if i.is_instance and i.parent.original in groups
              and isinstance(i.object.data, bpy.types.PointCloud)]
    check("Realize places the prototypes' points with Geometry Nodes instances",
          placed and sum(placed) > 10 * held,
          f"{len(groups)} prototypes; {len(placed):,} instances of {sum(placed):,} points from "
          f"{held:,} points held; {seconds:.1f} s")


def _molecule_fraction():
    """Share of the 3D view's pixels the screenshot shows other than the background."""
    shot = Frames.shot[..., :3].astype(np.int32)
    background = np.median(shot.reshape(-1, 3)[:: max(1, shot.size // 30000)], axis=0)
    return float((np.abs(shot - background).max(axis=2) > 12).mean())


def main():
    base.prepare_scene()
    bpy.types.SpaceView3D.draw_handler_add(base._pre_view, (), "WINDOW", "POST_VIEW")
    yield 0.5
    base.install()
    bpy.types.SpaceView3D.draw_handler_add(base._post_view, (), "WINDOW", "POST_VIEW")
    base.prepare_scene()
    Frames.patches = False
    bpy.data.objects.remove(bpy.data.objects["Cube"])  # the lattice alone
    yield from redraw()
    obj = yield from import_instanced()
    copies = place_lattice(obj)
    full = yield from full_view(obj, copies)
    yield from close_view(obj, copies, full)
    yield from realize_instances(obj)
    area, _, space = view3d()
    space.show_region_ui = True
    bpy.context.view_layer.objects.active = obj  # (the lines measured are molod's own)
    yield from redraw()
    base.sidebar_labels_fit(obj)
    note(f"timings: {RESULT['timings']}")


if __name__ == "__main__":
    base.start(main)

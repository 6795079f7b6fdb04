"""Application handlers: what happens to data sets when a .blend is loaded or saved, and what
a render of a frame a realized object was not made for says."""

import os

import bpy
from bpy.app.handlers import persistent

from . import colour_panel, external_data, operators

__all__ = ["register", "unregister", "missing_files"]


def missing_files():
    """(objects, path) of every ``.lod`` file that data sets draw and that is missing: the
    objects that draw it, and its absolute path."""
    return [(objects, path) for path, objects in external_data.data_sets_by_file().items()
            if not os.path.isfile(path)]


@persistent
def _load_pre(*args):
    operators.cancel_imports()  # their operators go with the old file
    external_data.forget_said()


@persistent
def _load_post(*args):
    for objects, path in missing_files():
        external_data.say(external_data.unopened_line(objects))
    for obj in bpy.data.objects:  # saved before chains were listed: list them now
        if obj.molod.lod_path and not len(obj.molod.chain_groups) and not obj.library:
            colour_panel.sync_chain_groups(obj.molod)


# (settings, property, path) of each path a save changed; a Save Copy puts them back after
_SAVED_PATHS = []


def _saved_to(args):
    """The path of the .blend being written, from a save handler's arguments."""
    return next((a for a in args if isinstance(a, str) and a), bpy.data.filepath)


@persistent
def _save_pre(*args):
    """Store the paths of data sets' files (the ``.lod`` and the structure file it was
    built from) for the .blend being written: relative to its folder where they lie inside
    it, so that the two move together, absolute elsewhere (such as the user cache). A ``//``
    path is read against where the .blend was, so that Save As elsewhere keeps finding the
    files, as Blender's *Remap Relative* does for its own paths (it knows nothing of
    molod's)."""
    _SAVED_PATHS.clear()
    filepath = _saved_to(args)
    if not filepath:
        return
    folder = os.path.dirname(os.path.abspath(filepath))
    for obj in bpy.data.objects:
        if external_data.library_of(obj) is not None:
            continue  # stored in its library's .blend
        for holder, name in ((obj.molod, "lod_path"), (obj.molod.source, "path")):
            path = getattr(holder, name)
            if not path or (path.startswith("//") and not bpy.data.filepath):
                continue
            absolute = os.path.abspath(bpy.path.abspath(path))
            stored = external_data.blend_relative(absolute, folder) or absolute
            if stored != path:
                _SAVED_PATHS.append((holder, name, path))
                setattr(holder, name, stored)


@persistent
def _save_post(*args):
    """A Save Copy leaves this file where it was: its paths go back to what they were."""
    if os.path.abspath(bpy.data.filepath) != os.path.abspath(_saved_to(args)):
        for holder, name, path in _SAVED_PATHS:
            setattr(holder, name, path)
    _SAVED_PATHS.clear()


@persistent
def _render_pre(scene, *args):
    """Realize makes geometry once, for the frames it was asked for, and a render farm's
    workers render what the .blend holds whatever frame range each is given: a frame
    outside those frames is rendered with what they needed (pages the camera sees only
    there are missing or coarse). Say so once per object, with any engine."""
    frame = scene.frame_current
    for obj in scene.objects:
        frames = obj.get(operators.REALIZED_FRAMES)
        if frames is not None and not frames[0] <= frame <= frames[1]:
            first, last = frames
            made = f"frame {first}" if first == last else f"frames {first}–{last}"
            external_data.say(f"{obj.name} holds what the camera needed at {made}: other "
                              "frames show the same points (Realize again over every frame "
                              "rendered)")


_HANDLERS = ((bpy.app.handlers.load_pre, _load_pre), (bpy.app.handlers.load_post, _load_post),
             (bpy.app.handlers.save_pre, _save_pre), (bpy.app.handlers.save_post, _save_post),
             (bpy.app.handlers.render_pre, _render_pre))


def register():
    for handlers, function in _HANDLERS:
        if function not in handlers:
            handlers.append(function)


def unregister():
    for handlers, function in _HANDLERS:
        while function in handlers:
            handlers.remove(function)

"""Application handlers: what happens to data sets when a .blend is loaded or saved."""

import os

import bpy
from bpy.app.handlers import persistent

from . import colour_panel, operators

__all__ = ["register", "unregister", "missing_files"]


def missing_files():
    """(object name, path) of every data set whose ``.lod`` file is missing."""
    missing = []
    for obj in bpy.data.objects:
        path = obj.molod.lod_path
        if path and not os.path.isfile(bpy.path.abspath(path)):
            missing.append((obj.name, os.path.abspath(bpy.path.abspath(path))))
    return missing


@persistent
def _load_pre(*args):
    operators.cancel_imports()  # their operators go with the old file


@persistent
def _load_post(*args):
    for name, path in missing_files():
        print(f"molod: warning: {path}: the .lod file of '{name}' is missing; it is not drawn")
    for obj in bpy.data.objects:  # saved before chains were listed: list them now
        if obj.molod.lod_path and not len(obj.molod.chain_groups) and not obj.library:
            colour_panel.sync_chain_groups(obj.molod)


@persistent
def _save_pre(*args):
    """Store the paths of data sets inside the .blend's folder relative to it, so the two
    can move together (Blender's "make paths relative" knows only its own file paths);
    files elsewhere, such as the user cache, keep absolute paths."""
    filepath = next((a for a in args if isinstance(a, str) and a), bpy.data.filepath)
    if not filepath:
        return
    folder = os.path.dirname(os.path.abspath(filepath))
    for obj in bpy.data.objects:
        path = obj.molod.lod_path
        if path and not path.startswith("//") and not obj.library:
            relative = operators.blend_relative(path, folder)
            if relative is not None:
                obj.molod.lod_path = relative


_HANDLERS = ((bpy.app.handlers.load_pre, _load_pre), (bpy.app.handlers.load_post, _load_post),
             (bpy.app.handlers.save_pre, _save_pre))


def register():
    for handlers, function in _HANDLERS:
        if function not in handlers:
            handlers.append(function)


def unregister():
    for handlers, function in _HANDLERS:
        while function in handlers:
            handlers.remove(function)

"""
What a .blend needs outside itself (Blender's *File ▸ External Data*): each data set's
``.lod`` file and the structure file it was built from. Where they are (``//`` paths, linked
objects' paths relative to their library), the one line a data set says when its ``.lod``
cannot be opened, and collecting the ``.lod`` files beside the .blend so that its folder
travels (the plan is :func:`core.collect.plan_collect`).
"""

import os
import sys
import time

import bpy

from ..core.collect import COLLECT_FOLDER, copy_into_place, inside, plan_collect
from ..core.import_job import BuildParameters

__all__ = ["lod_file", "source_file", "library_of", "blend_relative", "stored_path",
           "keep_source", "unopened_line", "say", "forget_said", "data_sets_by_file",
           "collect"]

# lines said on stderr since the file was loaded (:func:`say`)
_SAID = set()


def library_of(obj):
    """The library whose .blend holds `obj`'s settings: its own for a linked object, its
    reference's for a library override (molod's settings are not overridable); None for
    an object of this .blend."""
    if obj.library is not None:
        return obj.library
    override = obj.override_library
    return None if override is None or override.reference is None else override.reference.library


def _absolute(path, obj):
    return os.path.abspath(bpy.path.abspath(path, library=library_of(obj)))


def lod_file(obj):
    """The absolute path of data set `obj`'s ``.lod`` file (a ``//`` path is relative to
    the .blend that holds the object: a linked one's library); None without one."""
    path = obj.molod.lod_path
    return _absolute(path, obj) if path else None


def source_file(obj):
    """The absolute path of the structure file data set `obj` was built from; None where
    none is kept."""
    path = obj.molod.source.path
    return _absolute(path, obj) if path else None


def blend_relative(path, folder):
    """``//``-relative form of `path` when it lies inside `folder` (a .blend's), else None:
    a file outside, such as the user cache, is better kept absolute, so that the .blend can
    move without losing it."""
    path = os.path.abspath(path)
    if not inside(path, folder):
        return None
    return "//" + os.path.relpath(path, folder).replace(os.sep, "/")


def stored_path(path):
    """`path` as a data set stores it: relative to the saved .blend (``//...``) when it
    lies inside its folder, else absolute."""
    path = os.path.abspath(path)
    if bpy.data.filepath:
        relative = blend_relative(path, os.path.dirname(os.path.abspath(bpy.data.filepath)))
        if relative is not None:
            return relative
    return path


def keep_source(settings, dataset, path=None, pdb_id=""):
    """
    Keep in data set `settings` (an object's ``molod``) what its ``.lod`` was built from,
    for Rebuild: the structure file and its SHA-256 as the file's metadata gives them
    (``source``), or the file at `path` that was just imported (its bytes are the
    metadata's: the cache name says so), and the build parameters of the metadata. A file
    not built from a structure file (a script's atoms, the demo) keeps nothing.

    Parameters
    ----------
    settings : MolodDatasetSettings
    dataset : core.dataset.Dataset
    path : str or Path, optional
    pdb_id : str, optional
        The PDB entry `path` was fetched as.
    """
    metadata = dataset.metadata
    source = metadata.get("source") or {}
    path = path or source.get("path")
    if not path or not source.get("sha256"):
        return
    settings.source.keep(stored_path(path), source["sha256"],
                         BuildParameters.of_metadata(metadata), pdb_id)


def _names(objects):
    """``'1f2n'``, or ``'1M4X' and 63 other data sets`` (a lattice shares one file)."""
    first = f"'{objects[0].name}'"
    if len(objects) == 1:
        return first
    others = len(objects) - 1
    return f"{first} and {others} other data set{'s' if others > 1 else ''}"


def _rebuild_hint(obj):
    """What makes the ``.lod`` of `obj` again, from what it keeps; None where nothing is
    kept (a .blend saved before molod kept it, a file not built from a structure file)."""
    source = obj.molod.source
    if not source.kept:
        return None
    path = source_file(obj)
    if path is not None and os.path.isfile(path):
        return f"Rebuild in the molod sidebar makes it again from {path}"
    if source.pdb_id:
        return f"Rebuild in the molod sidebar fetches {source.pdb_id} from the PDB again"
    return f"its structure file {path} is missing too: import the structure again"


def unopened_line(objects, error=None):
    """
    The one line that says the data sets `objects`, which draw one ``.lod``, are not drawn
    because it cannot be opened: it names the file and what makes it again.

    Parameters
    ----------
    objects : list of bpy.types.Object
    error : str, optional
        Why the file did not open (a ``LodFormatError``'s message, which names it); for a
        file that is not there at all the line says it is missing.
    """
    path, hint = lod_file(objects[0]), _rebuild_hint(objects[0])
    if error is None or not os.path.exists(path):
        return (f"{path}: the .lod file of {_names(objects)} is missing; "
                f"{hint or 'it is not drawn'}")
    return f"{error}; {_names(objects)} not drawn" + (f"; {hint}" if hint else "")


def say(line):
    """Print `line` as molod's warning on stderr, once until another file is loaded: a
    background render (``blender -b``) says a missing file once, not on every frame."""
    if line not in _SAID:
        _SAID.add(line)
        print(f"molod: warning: {line}", file=sys.stderr)


def forget_said():
    """A file is loaded: what it says is new again."""
    _SAID.clear()


def data_sets_by_file(objects=None):
    """The data sets of `objects` (default: every object of the .blend) by the absolute path
    of their ``.lod`` file (dict of str to list of objects, in the .blend's order)."""
    by_file = {}
    for obj in bpy.data.objects if objects is None else objects:
        path = lod_file(obj)
        if path is not None:
            by_file.setdefault(path, []).append(obj)
    return by_file


def collect(blend_folder):
    """
    Copy the ``.lod`` file of every data set of this .blend into ``molod_cache/`` in
    `blend_folder` (each file once, however many data sets draw it) and point the data sets
    there by ``//`` paths; files already inside the folder stay and get ``//`` paths. A
    missing file, or one that cannot be copied, is left as it is and said; the rest is
    collected. Linked data sets are left to their library's .blend: their paths are stored
    there.

    Returns
    -------
    level : {"INFO", "WARNING"}
        WARNING where a file is missing or could not be copied.
    line : str
        What was done, in one line.
    """
    linked = [obj for obj in bpy.data.objects
              if obj.molod.lod_path and library_of(obj) is not None]
    by_file = data_sets_by_file(obj for obj in bpy.data.objects
                                if obj.molod.lod_path and library_of(obj) is None)
    plan = plan_collect(by_file, blend_folder)
    started = time.perf_counter()
    bytes_copied, failed = 0, {}
    for source, target in plan.copies.items():
        if target not in plan.reused:
            try:
                copy_into_place(source, target)
                bytes_copied += os.path.getsize(target)
            except OSError as error:
                failed[source] = f"{source}: {error.strerror or error}"
    seconds = time.perf_counter() - started
    moved = 0
    for path, objects in by_file.items():
        target = path if path in plan.beside else plan.copies.get(path)
        if target is None or path in failed:
            continue
        relative = blend_relative(target, os.path.abspath(blend_folder))
        for obj in objects:
            moved += 1
            if obj.molod.lod_path != relative:
                obj.molod.lod_path = relative
    return _collect_line(plan, by_file, failed, linked, moved, bytes_copied, seconds)


def _counted(n, noun):
    return f"{n:,} {noun}{'' if n == 1 else 's'}"


def _collect_line(plan, by_file, failed, linked, moved, bytes_copied, seconds):
    copied = [p for p, t in plan.copies.items() if t not in plan.reused and p not in failed]
    reused = [p for p, t in plan.copies.items() if t in plan.reused]
    parts = []
    if copied:
        parts.append(f"copied {_counted(len(copied), '.lod file')} "
                     f"({bytes_copied / 1e6:,.1f} MB in {seconds:.1f} s) into "
                     f"//{COLLECT_FOLDER}/")
    if reused:
        parts.append(f"{_counted(len(reused), 'file')} already in //{COLLECT_FOLDER}/ "
                     "used as they are")
    if plan.beside:
        parts.append(f"{_counted(len(plan.beside), 'file')} already beside the .blend")
    if not parts:
        parts.append("nothing to collect")
    else:
        parts[0] += f" for {_counted(moved, 'data set')}"
    if plan.missing:
        missing = ", ".join(f"{path} ({_names(by_file[path])})" for path in plan.missing)
        left = "it is" if len(plan.missing) == 1 else "they are"
        parts.append(f"{len(plan.missing):,} missing, left as {left}: {missing}")
    if failed:
        parts.append(f"{_counted(len(failed), 'file')} could not be copied: "
                     + ", ".join(failed.values()))
    if linked:
        parts.append(f"{_counted(len(linked), 'linked data set')} left to "
                     "its library's .blend")
    level = "WARNING" if plan.missing or failed else "INFO"
    return level, "molod: " + "; ".join(parts)

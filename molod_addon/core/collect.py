"""
Collecting a .blend's ``.lod`` files beside it, so that its folder can travel: which files are
copied, under which names in ``molod_cache/`` (the folder an import's "Beside the .blend"
cache uses), and which are beside it already or missing. Pure Python: the Blender layer
finds the files and sets the paths (``blender/external_data.py``).
"""

import filecmp
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["COLLECT_FOLDER", "CollectPlan", "plan_collect", "copy_into_place", "inside"]

#: Where collected files go, in the .blend's folder: the import's "Beside the .blend" cache,
#: so that a later import of the same structure finds the collected file.
COLLECT_FOLDER = "molod_cache"


@dataclass
class CollectPlan:
    """
    What collecting does with each distinct ``.lod`` file (absolute paths).

    Attributes
    ----------
    copies : dict of str to str
        File -> where its copy goes in the .blend's :data:`COLLECT_FOLDER`; each file once,
        however many data sets draw it.
    reused : set of str
        Of the copies' targets, those that hold the same bytes already (an earlier collect,
        or another .blend of the folder): nothing is copied there.
    beside : list of str
        Files inside the .blend's folder already: they travel with it as they are.
    missing : list of str
        Files that are not there: nothing to copy.
    """

    copies: dict = field(default_factory=dict)
    reused: set = field(default_factory=set)
    beside: list = field(default_factory=list)
    missing: list = field(default_factory=list)


def plan_collect(paths, blend_folder):
    """
    Where each of `paths` goes when its .blend's files are collected into `blend_folder`.

    A file inside `blend_folder` (at any depth) stays where it is. Any other is copied to
    ``blend_folder/molod_cache/`` under its own name; where that name holds a different file
    (two ``demo.lod`` from different folders, say), under ``NAME-2.lod``, ``NAME-3.lod``...;
    where it holds the same bytes, the file there is used.

    Parameters
    ----------
    paths : iterable of str
        Absolute paths of ``.lod`` files; repeats count once.
    blend_folder : str
        The saved .blend's folder, absolute.

    Returns
    -------
    CollectPlan
    """
    plan = CollectPlan()
    folder = os.path.abspath(blend_folder)
    into = Path(folder) / COLLECT_FOLDER
    for path in dict.fromkeys(os.path.abspath(p) for p in paths):
        if not os.path.isfile(path):
            plan.missing.append(path)
        elif inside(path, folder):
            plan.beside.append(path)
        else:
            target = _free_name(path, into, set(plan.copies.values()))
            plan.copies[path] = str(target)
            if target.exists():
                plan.reused.add(str(target))
    return plan


def copy_into_place(source, target):
    """
    Copy `source` to `target` through a temporary name beside it, so that a failed copy
    (a full disk) leaves no partial file under the name a .blend refers to.

    Raises
    ------
    OSError
        The copy failed; nothing is left at `target`.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.name}.partial")
    try:
        shutil.copyfile(source, partial)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)


def inside(path, folder):
    """Whether `path` lies in `folder`, at any depth (both absolute)."""
    try:
        return os.path.commonpath([path, folder]) == folder
    except ValueError:  # another drive (Windows)
        return False


def _free_name(path, into, taken):
    """The first of ``into/NAME.lod``, ``into/NAME-2.lod``... that is neither `taken` by
    another file of this collect nor holds other bytes than `path`."""
    stem, suffix = os.path.splitext(os.path.basename(path))
    number = 1
    while True:
        target = into / (f"{stem}{suffix}" if number == 1 else f"{stem}-{number}{suffix}")
        if str(target) not in taken and (
                not target.exists() or filecmp.cmp(path, target, shallow=False)):
            return target
        number += 1

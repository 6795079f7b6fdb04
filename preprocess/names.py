"""
File names made from what a structure file or its user supplies: the file's own name and the
ids of its assemblies. An assembly id comes from the file (``pdbx_struct_assembly.id``), so it
may hold anything, a ``/`` or ``..`` included; every such part passes :func:`file_name_part`
before it becomes part of a path, so that no name can leave the folder it is written in.
"""

import re
from pathlib import Path

from .structure import FORMATS

__all__ = ["file_name_part", "structure_stem", "default_output_name"]

# Characters kept in a file-derived part of a file name: those that mean the same on every
# file system and in a shell. Everything else (path separators included) becomes "_".
_UNSAFE = re.compile(r"[^A-Za-z0-9_+-]+")
# Longest part kept; file names are limited to 255 bytes and a part is one of several.
_MAX_PART = 64


def file_name_part(text, fallback="structure"):
    """
    `text` as one safe part of a file name.

    Runs of characters other than ASCII letters, digits, ``_``, ``+`` and ``-`` become one
    ``_`` (so ``/``, ``\\`` and ``.`` cannot build a path or a hidden name), and the result is
    cut to 64 characters.

    Parameters
    ----------
    text : str
    fallback : str
        Returned when nothing of `text` is left.

    Examples
    --------
    >>> file_name_part("1/../../../x")
    '1_x'
    >>> file_name_part("PAU")
    'PAU'
    """
    part = _UNSAFE.sub("_", text).strip("_")[:_MAX_PART]
    return part or fallback


def structure_stem(path):
    """
    The name of a structure file without its format ending and ``.gz``, made safe by
    :func:`file_name_part`: ``1sva.cif.gz`` -> ``1sva``.
    """
    name = Path(path).name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    stem, dot, ending = name.rpartition(".")
    if dot and f".{ending.lower()}" in FORMATS:
        name = stem
    return file_name_part(name)


def default_output_name(source, assembly):
    """``1sva.cif.gz`` + assembly ``1`` -> ``1sva-assembly1.lod``, in the current folder
    whatever the assembly id holds."""
    name = structure_stem(source)
    return f"{name}-assembly{file_name_part(assembly)}.lod" if assembly else f"{name}.lod"

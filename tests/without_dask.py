"""This Python without dask and distributed, as Blender's own Python is when molod's bundled
wheels are missing: a folder of links to this site-packages less those two, for a Python
started with ``-S`` (no site-packages of its own)."""

import sys
from pathlib import Path

import numpy

from conftest import ROOT

#: What a Python without Dask lacks (``preprocess/distributed.py`` imports them).
LEFT_OUT = ("dask", "distributed")


def site_without_dask(folder):
    """`folder`/site-packages: links to every entry of this site-packages but dask's and
    distributed's. Returns its path."""
    site = Path(numpy.__file__).resolve().parents[1]
    packages = Path(folder) / "site-packages"
    packages.mkdir(parents=True)
    for entry in site.iterdir():
        if not entry.name.lower().startswith(LEFT_OUT):
            (packages / entry.name).symlink_to(entry)
    return packages


def python_without_dask(folder):
    """An interpreter (a shell script in `folder`) that is this one started with ``-S`` on
    the project and :func:`site_without_dask`, whatever PYTHONPATH it is handed."""
    packages = site_without_dask(folder)
    script = Path(folder) / "python"
    script.write_text(f'#!/bin/sh\nPYTHONPATH="{ROOT}:{packages}" exec "{sys.executable}" '
                      '-S "$@"\n')
    script.chmod(0o755)
    return script

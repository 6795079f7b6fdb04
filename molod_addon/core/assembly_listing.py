"""
The assemblies a structure file defines, described for the import dialog without stalling it.

Parsing a large file takes seconds (1.9 s for ``1sva.cif.gz``), and the dialog redraws on
every mouse move: the description comes from ``python -m preprocess inspect --json`` in a
child process, polled by the caller. No ``bpy``.
"""

import json
import subprocess
import sys
import threading
from pathlib import Path

from .import_job import child_environment

__all__ = ["AssemblyListing", "assembly_line", "DEPOSITED_MODEL"]

#: What an empty assembly choice imports.
DEPOSITED_MODEL = "Empty: the deposited model (the file's coordinates, no copies)"

_ERROR_PREFIX = "molod: error: "


class AssemblyListing:
    """
    The assemblies of one structure file, read in a child process.

    Parameters
    ----------
    path : str or Path
        The structure file.
    package_root : str or Path
        Where ``preprocess`` is (see :func:`.import_job.child_environment`).
    python : str
        The interpreter to run.

    Attributes
    ----------
    state : {"running", "done", "failed"}
        As of the last :meth:`poll`.
    assemblies : list of dict or None
        When done: each assembly's ``id``, ``name``, ``operators``, ``chains`` (None for one
        too large to build) and ``atoms``, in the file's order.
    error : str or None
        When failed: the one-line reason (it names the file).
    """

    def __init__(self, path, package_root, python=sys.executable):
        self.path = Path(path)
        self.state = "running"
        self.assemblies = None
        self.error = None
        self._process = subprocess.Popen(
            [python, "-m", "preprocess", "inspect", str(self.path), "--json"],
            env=child_environment(package_root), stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._output = None
        # read while it runs: a description larger than a pipe's buffer would block the child
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def poll(self):
        """Take in the result once the child has exited; returns :attr:`state`. Never
        blocks."""
        if self.state == "running" and not self._reader.is_alive():
            stdout, stderr = self._output
            if self._process.returncode == 0:
                self.assemblies = json.loads(stdout)["assemblies"]
                self.state = "done"
            else:
                self.error = _error_line(stderr, self.path, self._process.returncode)
                self.state = "failed"
        return self.state

    def wait(self, timeout=None):
        """Block until the child has exited (for scripts and tests); returns :attr:`state`."""
        self._reader.join(timeout)
        return self.poll()

    def cancel(self):
        """Stop the child (the dialog closed, another file chosen)."""
        if self._process.poll() is None:
            self._process.kill()

    def _read(self):
        self._output = self._process.communicate()


def _error_line(stderr, path, returncode):
    errors = [line[len(_ERROR_PREFIX):] for line in stderr.splitlines()
              if line.startswith(_ERROR_PREFIX)]
    return errors[-1] if errors else f"{path}: cannot be read (exit status {returncode})"


def assembly_line(assembly):
    """
    One assembly as the dialog lists it.

    Parameters
    ----------
    assembly : dict
        As in :attr:`AssemblyListing.assemblies`.

    Returns
    -------
    str
        E.g. ``"1: author defined assembly, 60 copies, 360 chains, 958,980 atoms"``.
    """
    name = f": {assembly['name']}" if assembly["name"] else ""
    copies = assembly["operators"]
    chains = assembly["chains"]
    return (f"{assembly['id']}{name}, {copies:,} cop{'y' if copies == 1 else 'ies'}, "
            f"{'?' if chains is None else f'{chains:,}'} chains, {assembly['atoms']:,} atoms")

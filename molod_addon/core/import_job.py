"""
Preprocessing a structure file for Blender, in a separate process so the UI stays live.

The build runs ``python -m preprocess build`` in a child process (its own session, so a
cancel stops its clustering workers too) into a private temporary folder; only a finished
file is moved to its cache name, so a failure or a cancel leaves nothing behind. The cache
name encodes the source file's SHA-256 and the build parameters: importing the same file
with the same parameters again reuses the file. No ``bpy``.
"""

import hashlib
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

from ._preprocess import file_name_part, structure_stem

__all__ = ["BuildParameters", "cache_path", "BuildJob", "STAGES"]

#: Build stages as ``preprocess build`` reports them, with the share of the whole build each
#: one starts at (clustering dominates: see bench/results/preprocess.csv).
STAGES = {"reading": 0.0, "dividing into pages": 0.08, "clustering pages": 0.1,
          "writing": 0.95, "done": 1.0}
_PROGRESS_LINE = re.compile(r"^(?P<stage>[a-z ]+): (?P<done>\d+)/(?P<total>\d+)$")
_ERROR_PREFIX = "molod: error: "


@dataclass(frozen=True)
class BuildParameters:
    """What a ``.lod`` file is built with; part of its cache name."""

    assembly: str = ""  # "" is the deposited model
    max_atoms_per_page: int = 32768
    method: str = "centroid"

    def arguments(self):
        """``preprocess build`` options for these parameters."""
        options = ["--max-atoms-per-page", str(self.max_atoms_per_page), "--method", self.method]
        return options + (["--assembly", self.assembly] if self.assembly else [])


def cache_path(cache_dir, source, parameters, format_version):
    """
    Where the ``.lod`` of `source` built with `parameters` is cached.

    Parameters
    ----------
    cache_dir : str or Path
    source : str or Path
        The structure file; its bytes (not its name or date) identify it.
    parameters : BuildParameters
    format_version : str
        Version of the preprocessing code; a new one builds anew.

    Returns
    -------
    Path
        ``cache_dir / NAME[-assemblyID]-KEY.lod``: NAME and ID made safe as parts of a file
        name (an id from the file cannot lead out of `cache_dir`), KEY 16 hex digits of a
        SHA-256 over the source's SHA-256, the parameters and `format_version`.
    """
    digest = hashlib.sha256()
    with open(source, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    key = hashlib.sha256(
        f"{digest.hexdigest()} {parameters} {format_version}".encode()).hexdigest()[:16]
    name = structure_stem(source)
    suffix = f"-assembly{file_name_part(parameters.assembly)}" if parameters.assembly else ""
    return Path(cache_dir) / f"{name}{suffix}-{key}.lod"


class BuildJob:
    """
    One ``preprocess build`` running in a child process.

    Start it, then call :meth:`poll` now and then (a Blender timer or modal operator does);
    it never blocks. States: ``"running"``, ``"done"``, ``"failed"`` (see :attr:`error`),
    ``"cancelled"``.

    Parameters
    ----------
    source, output : str or Path
        The structure file, and where the finished ``.lod`` goes.
    parameters : BuildParameters
    package_root : str or Path
        The folder holding the ``preprocess`` package.
    python : str
        The Python interpreter to run (Blender's own, so its bundled wheels are found).
    jobs : int
        Clustering worker processes.
    """

    def __init__(self, source, output, parameters, package_root, python=sys.executable,
                 jobs=None):
        self.source = Path(source)
        self.output = Path(output)
        self.parameters = parameters
        self.state = "running"
        self.stage = "starting"
        self.fraction = 0.0
        self.error = None
        self._lines = queue.Queue()
        self._stderr = []
        self.output.parent.mkdir(parents=True, exist_ok=True)
        self._workdir = Path(tempfile.mkdtemp(prefix=".molod-build-", dir=self.output.parent))
        command = [python, "-m", "preprocess", "build", str(self.source),
                   "-o", str(self._workdir / self.output.name),
                   "--jobs", str(jobs or os.cpu_count() or 1), *parameters.arguments()]
        environment = dict(os.environ)
        # the child finds `preprocess` in the package root and the wheels on Blender's path
        environment["PYTHONPATH"] = os.pathsep.join([str(package_root)] + sys.path)
        environment["PYTHONUNBUFFERED"] = "1"
        posix = os.name == "posix"
        self._process = subprocess.Popen(
            command, env=environment, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, start_new_session=posix,
            creationflags=0 if posix else subprocess.CREATE_NEW_PROCESS_GROUP)
        self.pid = self._process.pid
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def poll(self):
        """Take in the child's progress and, once it has exited, its result; returns the
        state."""
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                break
            self._take(line)
        if self.state == "running" and self._process.poll() is not None:
            self._reader.join()
            while not self._lines.empty():
                self._take(self._lines.get_nowait())
            self._finish(self._process.returncode)
        return self.state

    def wait(self):
        """Block until the build ends (scripts and background mode); returns the state."""
        self._process.wait()
        return self.poll()

    def cancel(self):
        """Stop the build and its workers; nothing is written."""
        if self.state != "running":
            return
        if os.name == "posix":
            try:
                os.killpg(self._process.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        else:
            self._process.terminate()
        self._process.wait()
        self._reader.join()
        self.state = "cancelled"
        self._clean()

    def _read(self):
        for line in self._process.stderr:
            self._lines.put(line.rstrip("\n"))

    def _take(self, line):
        self._stderr.append(line)
        match = _PROGRESS_LINE.match(line)
        if match is None or match["stage"] not in STAGES:
            return
        start = STAGES[match["stage"]]
        following = [share for share in STAGES.values() if share > start]
        end = following[0] if following else 1.0
        done, total = int(match["done"]), max(int(match["total"]), 1)
        self.stage = match["stage"]
        self.fraction = start + (end - start) * min(done / total, 1.0)

    def _finish(self, returncode):
        built = self._workdir / self.output.name
        if returncode == 0 and built.is_file():
            os.replace(built, self.output)
            self.state, self.stage, self.fraction = "done", "done", 1.0
        else:
            self.state = "failed"
            self.error = self._error_message(returncode)
        self._clean()

    def _error_message(self, returncode):
        errors = [line[len(_ERROR_PREFIX):] for line in self._stderr
                  if line.startswith(_ERROR_PREFIX)]
        if errors:
            return errors[-1]
        last = next((line for line in reversed(self._stderr) if line.strip()), "no output")
        return f"{self.source}: preprocessing failed (exit status {returncode}): {last}"

    def _clean(self):
        shutil.rmtree(self._workdir, ignore_errors=True)

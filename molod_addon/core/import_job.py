"""
Preprocessing a structure file for Blender, in a separate process so the UI stays live.

The build runs ``python -m preprocess build`` in a child process (its own session, so a
cancel stops its clustering workers too) into a private temporary folder; only a finished
file is moved to its cache name, so a failure or a cancel leaves nothing behind. The cache
name encodes the source file's SHA-256 and the build parameters: importing the same file
with the same parameters again reuses the file. An :class:`ImportJob` puts the download of a
PDB entry (:mod:`.fetch`) before the build, as its first stage. No ``bpy``.

The build may cluster its pages on Dask (``build --scheduler``; the add-on's
:data:`SCHEDULER_SETTING`): :func:`scheduler_argument` checks the setting and that dask can
be imported before a build starts, so that a bad setting is one line and no child process
(a :class:`~.errors.SettingError`: the Blender layer adds where the setting is).
The file is the same either way, so the scheduler is no part of the cache name. So is the
add-on's :data:`MEMORY_LIMIT_SETTING` (``build --memory-limit``, :func:`memory_limit_argument`):
the deposited model of an mmCIF file is built out of core into the same file.
"""

import hashlib
import importlib.machinery
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, fields
from pathlib import Path

from ._preprocess import (VERSION_INSTANCED, InputError, file_name_part, file_sha256,
                          out_of_core_refusal, parse_memory_limit, structure_stem)
from .errors import SettingError

__all__ = ["BuildParameters", "cache_path", "child_environment", "BuildJob", "ImportJob",
           "STAGES", "SCHEDULER_SETTING", "MEMORY_LIMIT_SETTING", "DASK_MODULES",
           "build_command", "scheduler_argument", "memory_limit_argument",
           "memory_limit_setting", "dask_missing"]

#: Build stages as ``preprocess build`` reports them, with the share of the whole build each
#: one starts at (clustering dominates: see bench/results/preprocess.csv).
STAGES = {"reading": 0.0, "dividing into pages": 0.08, "clustering pages": 0.1,
          "writing": 0.95, "done": 1.0}
#: Seconds a cancelled build has to end on SIGTERM before it is killed.
CANCEL_SECONDS = 5
_PROGRESS_LINE = re.compile(r"^(?P<stage>[a-z ]+): (?P<done>\d+)/(?P<total>\d+)$")
_ERROR_PREFIX = "molod: error: "

#: The add-on's Dask scheduler setting, as messages name it (:attr:`.SettingError.setting`).
SCHEDULER_SETTING = "Dask scheduler"
#: The add-on's memory limit setting, as messages name it (:attr:`.SettingError.setting`).
MEMORY_LIMIT_SETTING = "Memory limit"
#: What ``build --scheduler`` imports (``preprocess/distributed.py``); the extension zips
#: bundle both with their dependencies (``tools/build_extension.py``).
DASK_MODULES = ("dask", "distributed")
# tcp://HOST:PORT as dask.distributed parses it: a host name, an IPv4 address or a
# bracketed IPv6 address, and a port (tcp only: tls:// needs certificates the build has not).
_ADDRESS = re.compile(r"tcp://(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?)"
                      r":(?P<port>[0-9]{1,5})")


def scheduler_argument(setting, path=None):
    """
    The ``--scheduler`` of a build from the add-on's Dask scheduler setting.

    Parameters
    ----------
    setting : str
        As the user typed it: empty (local processes, no Dask), ``local`` (a
        ``LocalCluster`` on this machine) or ``tcp://HOST:PORT`` (a running scheduler);
        spaces around it do not count.
    path : list of str, optional
        Where the build's child process finds its modules; default ``sys.path``, which
        :func:`child_environment` hands on to it.

    Returns
    -------
    str or None
        None for an empty setting, else the setting.

    Raises
    ------
    SettingError
        One line naming :data:`SCHEDULER_SETTING`: the setting is none of the three, or
        dask cannot be imported (:func:`dask_missing`).
    """
    text = setting.strip()
    if not text:
        return None
    if text != "local":
        match = _ADDRESS.fullmatch(text)
        if match is None or not 1 <= int(match["port"]) <= 65535:
            raise SettingError(SCHEDULER_SETTING,
                               f"{SCHEDULER_SETTING}: '{text}' is neither 'local' nor a dask "
                               "scheduler address tcp://HOST:PORT (port 1-65535); leave it "
                               "empty to build without Dask")
    missing = dask_missing(path)
    if missing is not None:
        raise SettingError(SCHEDULER_SETTING, missing)
    return text


def memory_limit_argument(setting, source, parameters):
    """
    The ``--memory-limit`` of a build from the add-on's memory limit setting.

    It applies where the preprocessing can build out of core, as it decides
    (``preprocess.build.out_of_core_refusal``: the deposited model of an mmCIF file); other
    imports build in memory whatever the setting.

    Parameters
    ----------
    setting : str
        As the user typed it: empty (in memory) or a size (``4GB``, ``512MiB``).
    source : str or Path
        The structure file (its name says its format; it may not be downloaded yet).
    parameters : BuildParameters

    Returns
    -------
    str or None

    Raises
    ------
    SettingError
        As :func:`memory_limit_setting`.
    """
    text = memory_limit_setting(setting)
    if text is None or out_of_core_refusal(source, parameters.assembly or None) is not None:
        return None
    return text


def memory_limit_setting(setting):
    """
    The add-on's memory limit setting checked: None when empty, else the size as typed.

    Raises
    ------
    SettingError
        One line naming :data:`MEMORY_LIMIT_SETTING`: the setting is not a memory size.
    """
    text = setting.strip()
    if not text:
        return None
    try:
        parse_memory_limit(text)
    except InputError:
        raise SettingError(MEMORY_LIMIT_SETTING,
                           f"{MEMORY_LIMIT_SETTING}: '{text}' is not a memory size (for "
                           "example 4GB or 512MiB); leave it empty to build in "
                           "memory") from None
    return text


def dask_missing(path=None):
    """
    Why a build with a scheduler cannot run here, in one line, or None when it can.

    Parameters
    ----------
    path : list of str, optional
        Where to look for :data:`DASK_MODULES` (default ``sys.path``). Found is not yet
        imported: a broken install fails the build itself, in one line too.

    Returns
    -------
    str or None
    """
    missing = [name for name in DASK_MODULES
               if importlib.machinery.PathFinder.find_spec(name, path) is None]
    if not missing:
        return None
    return (f"{SCHEDULER_SETTING} is set, but this Python cannot import "
            f"{' and '.join(missing)}: install molod's extension zip for this platform "
            "(it bundles them) or pip install dask distributed into this Python, or "
            "empty the setting to build without Dask")


@dataclass(frozen=True)
class BuildParameters:
    """What a ``.lod`` file is built with; part of its cache name."""

    assembly: str = ""  # "" is the deposited model
    max_atoms_per_page: int = 32768
    method: str = "centroid"
    altloc: str = "first"  # alternate locations: "first", "occupancy" or "all"
    instanced: bool = True  # an assembly's copies as instances (False: --flatten)
    model: int = 1  # the import builds model 1; a file built with --model keeps its own

    @classmethod
    def of_metadata(cls, metadata):
        """
        The parameters a ``.lod`` was built with, from its metadata: ``assembly``,
        ``model``, ``parameters`` (atoms per page, method), ``altloc`` (its policy; absent
        from files built before it was counted, which kept the first) and ``version`` (2:
        an assembly as instances, 1: flattened).

        Parameters
        ----------
        metadata : dict
            As :attr:`.dataset.Dataset.metadata`.

        Returns
        -------
        BuildParameters
        """
        assembly = metadata.get("assembly") or ""
        altloc = metadata.get("altloc") or {}
        built = metadata["parameters"]
        # a deposited model has no copies: instanced is the import's default there, so
        # that these parameters are the import's own
        instanced = metadata.get("version") == VERSION_INSTANCED or not assembly
        return cls(assembly, int(built["max_atoms_per_page"]), built["method"],
                   altloc.get("policy", "first"), instanced, int(metadata.get("model", 1)))

    def arguments(self):
        """``preprocess build`` options for these parameters."""
        options = ["--max-atoms-per-page", str(self.max_atoms_per_page), "--method", self.method,
                   "--altloc", self.altloc]
        if self.model != 1:
            options += ["--model", str(self.model)]
        if not self.assembly:
            return options
        return options + ["--assembly", self.assembly] + ([] if self.instanced else ["--flatten"])

    def cache_words(self):
        """These parameters as the cache name's key hashes them: the dataclass' words as
        they were before `model` was kept, so that files cached then keep their names, and
        the model only where it is not the first."""
        kept = [f for f in fields(self) if f.name != "model" or self.model != 1]
        words = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in kept)
        return f"{type(self).__name__}({words})"


def child_environment(package_root):
    """The environment of a ``python -m preprocess`` child: it finds ``preprocess`` in
    `package_root` and the wheels on this interpreter's path (Blender's, in Blender)."""
    environment = dict(os.environ)
    environment["PYTHONPATH"] = os.pathsep.join([str(package_root)] + sys.path)
    environment["PYTHONUNBUFFERED"] = "1"
    return environment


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
    key = hashlib.sha256(
        f"{file_sha256(source)} {parameters.cache_words()} {format_version}".encode()
    ).hexdigest()[:16]
    name = structure_stem(source)
    suffix = f"-assembly{file_name_part(parameters.assembly)}" if parameters.assembly else ""
    return Path(cache_dir) / f"{name}{suffix}-{key}.lod"


def build_command(python, source, output, parameters, jobs=None, scheduler=None,
                  memory_limit=None):
    """The command line of a :class:`BuildJob` (list of str): ``python -m preprocess build``
    of `source` into `output` with `parameters`, `jobs` workers (default: all cores),
    ``--scheduler`` when `scheduler` is given and ``--memory-limit`` when `memory_limit`
    is."""
    command = [str(python), "-m", "preprocess", "build", str(source), "-o", str(output),
               "--jobs", str(jobs or os.cpu_count() or 1), *parameters.arguments()]
    if scheduler is not None:
        command += ["--scheduler", scheduler]
    return command + (["--memory-limit", memory_limit] if memory_limit is not None else [])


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
        Clustering worker processes (those of the ``LocalCluster`` for ``"local"``).
    scheduler : str, optional
        ``build --scheduler``: ``"local"`` or ``tcp://HOST:PORT``, as
        :func:`scheduler_argument` returns it; None builds in local processes.
    memory_limit : str, optional
        ``build --memory-limit``, as :func:`memory_limit_argument` returns it; None builds
        in memory.
    """

    def __init__(self, source, output, parameters, package_root, python=sys.executable,
                 jobs=None, scheduler=None, memory_limit=None):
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
        command = build_command(python, self.source, self._workdir / self.output.name,
                                parameters, jobs, scheduler, memory_limit)
        posix = os.name == "posix"
        self._process = subprocess.Popen(
            command, env=child_environment(package_root), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=posix,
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
        self._stop(kill=False)
        try:
            self._process.wait(timeout=CANCEL_SECONDS)
        except subprocess.TimeoutExpired:
            # a build that does not end on SIGTERM (seen once, its pool's teardown stuck
            # under load) is killed: Esc must never hang Blender; its files are in the
            # job's own folder, removed below
            self._stop(kill=True)
            self._process.wait()
        self._reader.join()
        self.state = "cancelled"
        self._clean()

    def _stop(self, kill):
        """End the build and its workers: SIGTERM, or SIGKILL with `kill` (on Windows,
        which has no process groups here: terminate or kill the build)."""
        if os.name != "posix":
            (self._process.kill if kill else self._process.terminate)()
            return
        try:
            os.killpg(self._process.pid, signal.SIGKILL if kill else signal.SIGTERM)
        except ProcessLookupError:
            pass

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


class ImportJob:
    """
    An import as the user sees it: the structure fetched from the PDB (when a
    :class:`~.fetch.FetchJob` is given), then its ``.lod`` taken from the cache or built by a
    :class:`BuildJob`.

    The interface is :class:`BuildJob`'s: :meth:`poll` (never blocks), :meth:`wait`,
    :meth:`cancel`; :attr:`state`, :attr:`stage`, :attr:`fraction`, :attr:`error`. The
    fraction is that of the current stage (the download, then the build), None while a
    download's length is unknown.

    Parameters
    ----------
    source : str or Path
        The structure file (the fetch's target when fetching).
    cache_dir : str or Path
    parameters : BuildParameters
    package_root : str or Path
    format_version : str
        As for :func:`cache_path`.
    fetch : FetchJob, optional
        A download of `source`, started.
    python, jobs, scheduler, memory_limit
        As for :class:`BuildJob`.
    output : str or Path, optional
        Build into this file, whatever is there, instead of taking the cache's name (a
        data set's file made again: its Rebuild).
    sha256 : str, optional
        The SHA-256 (hex) `source` must have, checked once it is there (downloaded, when
        fetching) and before anything is built: a different file fails the job in one line.

    Attributes
    ----------
    name : str
        What is imported, for messages: the PDB ID, or the file's path.
    output : Path or None
        The ``.lod`` (None until the source is there).
    reused : bool
        The ``.lod`` was in the cache already (no build ran).
    scheduler : str or None
        Where a build clusters its pages (the `scheduler` parameter).
    """

    def __init__(self, source, cache_dir, parameters, package_root, format_version,
                 fetch=None, python=sys.executable, jobs=None, scheduler=None,
                 memory_limit=None, output=None, sha256=None):
        self.source = Path(source)
        self._wanted_output, self._sha256 = output, sha256
        self.name = fetch.pdb_id if fetch is not None else str(self.source)
        self.parameters = parameters
        self.output = None
        self.reused = False
        self.state = "running"
        self.error = None
        self._cache_dir, self._package_root = cache_dir, package_root
        self._format_version, self._python, self._jobs = format_version, python, jobs
        self.scheduler, self._memory_limit = scheduler, memory_limit
        self._fetch, self._build = fetch, None
        if fetch is None:
            self._start_build()

    @property
    def pid(self):
        """The build's process id; None while fetching or when the cache held the file."""
        return None if self._build is None else self._build.pid

    @property
    def stage(self):
        if self._build is not None:
            return self._build.stage
        if self._fetch is not None and self.state == "running":
            return self._fetch.stage
        return self.state

    @property
    def fraction(self):
        if self._build is not None:
            return self._build.fraction
        if self._fetch is not None and self.state == "running":
            return self._fetch.fraction
        return 1.0 if self.state == "done" else 0.0

    def poll(self):
        """Move on to the next stage when one ends; returns the state."""
        if self.state != "running":
            return self.state
        if self._build is not None:
            self._take(self._build.poll())
        elif self._fetch.poll() == "done":
            self._start_build()
        elif self._fetch.state != "running":
            self._take(self._fetch.state, self._fetch.error)
        return self.state

    def wait(self):
        """Block until the import ends (scripts and background mode); returns the state."""
        if self.state == "running" and self._build is None:
            self._fetch.wait()
            self.poll()
        if self.state == "running" and self._build is not None:
            self._take(self._build.wait())
        return self.state

    def cancel(self):
        """Stop the download or the build; nothing is written."""
        if self.state != "running":
            return
        (self._build or self._fetch).cancel()
        self.state = "cancelled"

    def _start_build(self):
        if self._sha256 is not None:
            found = file_sha256(self.source)
            if found != self._sha256:
                self.state = "failed"
                self.error = (f"{self.source} is not the file the data set was built from: "
                              f"its SHA-256 is {found[:16]}…, the data set's "
                              f"{self._sha256[:16]}…; nothing built")
                return
        if self._wanted_output is not None:
            self.output = Path(self._wanted_output)
        else:
            self.output = cache_path(self._cache_dir, self.source, self.parameters,
                                     self._format_version)
            if self.output.is_file():
                self.reused, self.state = True, "done"
                return
        self._build = BuildJob(self.source, self.output, self.parameters, self._package_root,
                               self._python, self._jobs, self.scheduler, self._memory_limit)

    def _take(self, state, error=None):
        if state != "running":
            self.state = state
            self.error = error if self._build is None else self._build.error

"""A build that is stopped from outside: SIGTERM cleans up as Ctrl-C does (one line, nothing
written, no worker left), a killed build's workers end with it and say nothing, and the
temporary files of builds that could not clean up are removed by the next one."""

import os
import signal
import subprocess
import sys
import time

from preprocess.build import build_lod_from_atoms
from preprocess.structure import read_structure

from conftest import ROOT, data_file


def _start_build(folder):
    """`preprocess build` of 1sva assembly 1 flattened (60 pages, about 8 s here) with two
    workers, returned once it is clustering pages."""
    build = subprocess.Popen(
        [sys.executable, "-m", "preprocess", "build", data_file("1sva.cif.gz"), "--assembly",
         "1", "--flatten", "-o", folder / "out.lod", "--jobs", "2"],
        cwd=ROOT, stderr=subprocess.PIPE, text=True)
    for line in build.stderr:
        if "clustering pages" in line:
            return build
    raise AssertionError(f"the build ended before clustering (exit {build.wait()})")


def _processes_writing(folder):
    """Processes whose command line names `folder` (the build and its forked workers)."""
    listed = subprocess.run(["ps", "-eo", "pid=,args="], capture_output=True, text=True).stdout
    return [line for line in listed.splitlines() if str(folder) in line and "ps -eo" not in line]


def _gone_within(folder, seconds):
    deadline = time.monotonic() + seconds
    while _processes_writing(folder) and time.monotonic() < deadline:
        time.sleep(0.1)
    return _processes_writing(folder)


def test_sigterm_stops_a_build_in_one_line_leaving_nothing(tmp_path):
    build = _start_build(tmp_path)
    build.send_signal(signal.SIGTERM)
    rest = build.stderr.read()
    assert build.wait(timeout=30) == 128 + signal.SIGTERM
    assert rest.strip().splitlines()[-1] == "molod: terminated; nothing was written"
    assert "Traceback" not in rest
    assert list(tmp_path.iterdir()) == []
    assert _gone_within(tmp_path, 5) == []


def test_the_workers_of_a_killed_build_end_with_it_without_a_word(tmp_path):
    build = _start_build(tmp_path)
    build.kill()  # SIGKILL: the build cannot clean up
    assert build.wait(timeout=30) == -signal.SIGKILL
    assert _gone_within(tmp_path, 5) == []
    assert "Traceback" not in build.stderr.read()


def test_the_next_build_removes_temporary_files_of_builds_that_are_gone(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a process id that no longer runs
    stale = tmp_path / f".out.lod.{dead.pid}.0123456789abcdef.partial"
    stale.write_bytes(b"\0" * 1000)
    live = tmp_path / f".out.lod.{os.getpid()}.fedcba9876543210.partial"  # a build running
    live.write_bytes(b"\0" * 1000)
    atoms = read_structure(data_file("1f2n.pdb"))
    build_lod_from_atoms(atoms, tmp_path / "out.lod", {"name": "1f2n.pdb"},
                         max_atoms_per_page=8000, jobs=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["out.lod", live.name])


def test_a_signal_whose_exception_a_finalizer_swallowed_still_ends_the_build():
    """Python ignores (reports) an exception raised in a finalizer: a SIGTERM or Ctrl-C whose
    handler runs there (a dead worker's process object collected just then) would be lost,
    and the build would go on to its end. It is sent again, and ends the command."""
    script = """if True:
        import signal, sys, time
        from preprocess import cli

        class Collected:
            def __del__(self):
                signal.raise_signal(int(sys.argv[1]))  # its handler runs in here

        sys.unraisablehook = cli._send_again
        signal.signal(signal.SIGTERM, cli._terminate)
        try:
            Collected()
            time.sleep(30)  # the build, going on
        except (cli._Terminated, KeyboardInterrupt) as stopped:
            print(type(stopped).__name__)
    """
    for signum, raised in ((signal.SIGTERM, "_Terminated"), (signal.SIGINT, "KeyboardInterrupt")):
        started = time.monotonic()
        ended = subprocess.run([sys.executable, "-c", script, str(int(signum))], cwd=ROOT,
                               capture_output=True, text=True, timeout=60)
        assert ended.stdout == f"{raised}\n", ended.stderr
        assert ended.stderr == ""
        assert time.monotonic() - started < 10

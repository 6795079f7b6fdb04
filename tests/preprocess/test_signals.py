"""A build that is stopped from outside: SIGTERM cleans up as Ctrl-C does (one line, nothing
written, no worker left), a killed build's workers end with it and say nothing, and the
temporaries of builds that could not clean up are removed by the next one, which never
touches those of a build still running."""

import pytest
import os
import signal
import subprocess
import sys
import time

from preprocess.build import build_lod
from preprocess.lodfile import LodFile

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


@pytest.mark.slow
def test_sigterm_stops_a_build_in_one_line_leaving_nothing(tmp_path):
    build = _start_build(tmp_path)
    build.send_signal(signal.SIGTERM)
    rest = build.stderr.read()
    assert build.wait(timeout=30) == 128 + signal.SIGTERM
    assert rest.strip().splitlines()[-1] == "molod: terminated; nothing was written"
    assert "Traceback" not in rest
    assert list(tmp_path.iterdir()) == []
    assert _gone_within(tmp_path, 5) == []


@pytest.mark.slow
def test_the_workers_of_a_killed_build_end_with_it_without_a_word(tmp_path):
    build = _start_build(tmp_path)
    build.kill()  # SIGKILL: the build cannot clean up
    assert build.wait(timeout=30) == -signal.SIGKILL
    assert _gone_within(tmp_path, 5) == []
    assert "Traceback" not in build.stderr.read()


def _held(path):
    """A process that holds `path` as a running build holds its temporaries (an exclusive
    flock), until it is killed."""
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time\n"
         "fcntl.flock(os.open(sys.argv[1], os.O_RDONLY), fcntl.LOCK_EX)\n"
         "print('held', flush=True)\ntime.sleep(600)", path],
        stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline() == "held\n"
    return holder


def _build_1f2n(output, **options):
    build_lod(data_file("1f2n.cif"), output, max_atoms_per_page=8000, jobs=1, **options)


def test_the_next_build_removes_what_no_build_holds_and_keeps_what_one_holds(tmp_path):
    """Whether a temporary's build runs is its lock, not the process id in its name: an
    in-memory build removes the .partial file and the .spill folder that no build holds
    (even one named by a running process), and keeps a held one (even one named by a process
    that is gone), until its holder dies."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a process id that no longer runs
    stale_file = tmp_path / f".out.lod.{os.getpid()}.0123456789abcdef.partial"
    stale_file.write_bytes(b"\0" * 1000)
    stale_spill = tmp_path / f".out.lod.{dead.pid}.0123456789abcdef.spill"
    stale_spill.mkdir()
    (stale_spill / "atoms").write_bytes(b"\0" * 1000)
    live = tmp_path / f".out.lod.{dead.pid}.fedcba9876543210.partial"
    live.write_bytes(b"\0" * 1000)
    holder = _held(live)
    try:
        _build_1f2n(tmp_path / "out.lod")
        assert _left_in(tmp_path) == sorted(["out.lod", live.name])
    finally:
        holder.kill()
        holder.wait()
    _build_1f2n(tmp_path / "out.lod", memory_limit=600 * 10**6)
    assert _left_in(tmp_path) == ["out.lod"]


@pytest.mark.slow
def test_cleaning_up_for_model_lod_spares_a_live_build_of_a_longer_name(tmp_path):
    """Builds of model.lod, in memory and out of core, while an out-of-core build of
    model.lod.N.lod runs (N no process id: above 2^22): that build's spill folder is not
    theirs to remove, and it finishes."""
    other = tmp_path / f"model.lod.{2**22 + 17}.lod"
    build = subprocess.Popen(
        [sys.executable, "-m", "preprocess", "crowd", "--capsids", "1", "--jobs", "1",
         "--memory-limit", "600MB", "-o", other], cwd=ROOT, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True)
    try:
        for line in build.stderr:
            if line.startswith("dividing into pages"):  # its spill folder made and held
                break
        build.send_signal(signal.SIGSTOP)  # a stopped build still holds what it made
        spills = list(tmp_path.glob(f".{other.name}.{build.pid}.*.spill"))
        assert len(spills) == 1
        _build_1f2n(tmp_path / "model.lod", memory_limit=600 * 10**6)
        _build_1f2n(tmp_path / "model.lod")
        assert spills[0].is_dir() and (spills[0] / "atoms").is_file()
    finally:
        build.send_signal(signal.SIGCONT)
        rest = build.stderr.read()
        code = build.wait(300)
    assert code == 0, rest
    assert _left_in(tmp_path) == sorted(["model.lod", other.name])
    assert LodFile(other).metadata["atoms"] == 943_680


@pytest.mark.slow
def test_a_killed_out_of_core_build_leaves_a_spill_that_an_in_memory_build_removes(tmp_path):
    build = subprocess.Popen(
        [sys.executable, "-m", "preprocess", "crowd", "--capsids", "1", "--jobs", "2",
         "--memory-limit", "600MB", "-o", tmp_path / "out.lod"], cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in build.stderr:
        if line.startswith("clustering pages"):
            break
    build.kill()  # SIGKILL: the build cannot clean up
    assert build.wait(30) == -signal.SIGKILL
    assert _gone_within(tmp_path, 5) == []
    assert [path.suffix for path in tmp_path.iterdir()] == [".spill"]
    _build_1f2n(tmp_path / "out.lod")
    assert _left_in(tmp_path) == ["out.lod"]


def _left_in(folder):
    return sorted(path.name for path in folder.iterdir())


def _set_and_sleep(event, seconds):
    """A forked child's work: say it runs, then outlive the test's build."""
    event.set()
    time.sleep(seconds)


def test_a_forked_child_does_not_keep_its_builds_temporaries_held(tmp_path):
    """A flock belongs to the open file description, which a fork shares: a forked worker
    that outlived its build would keep the build's spill folder "held", for ever stale."""
    import multiprocessing

    from preprocess.temporaries import Held, remove_stale_temporaries

    spill = Held(tmp_path / "out.lod", folder=True)
    fork = multiprocessing.get_context("fork")
    running = fork.Event()
    child = fork.Process(target=_set_and_sleep, args=(running, 60))
    child.start()
    # the child's target runs after its fork hooks: from here it has closed what it will
    assert running.wait(30)
    try:
        spill.release()  # as the build's death would: the child alone has it open, if any
        remove_stale_temporaries(tmp_path / "out.lod")
        assert _left_in(tmp_path) == []
    finally:
        child.kill()
        child.join()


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

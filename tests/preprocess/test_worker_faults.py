"""
A local clustering worker that dies mid-build (killed, out of memory, crashed): its page runs
again and the file is the same byte for byte, in memory and out of core; a page whose workers
keep dying ends the build in one line; and SIGTERM or Ctrl-C end a build whose worker was
replaced within 5 s, leaving nothing.

Each build is ``crowd --capsids 1`` (943,680 atoms in 73 pages, some 7 s with two workers),
run as a user runs it; workers are killed from outside, as the kernel's OOM killer or a user
would kill them.
"""

import glob
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow  # each test builds a 943,680-atom crowd

#: The two kinds of build: in memory, and out of core (workers reading pages from files).
KINDS = {"in memory": [], "out of core": ["--memory-limit", "600MB"]}


class _Build:
    """``python -m preprocess crowd --capsids 1 --jobs 2`` in `folder`, its stderr read
    line by line as it comes (so that the build never waits on a full pipe)."""

    def __init__(self, folder, kind):
        self.output = folder / "crowd.lod"
        self.process = subprocess.Popen(
            [sys.executable, "-m", "preprocess", "crowd", "--capsids", "1", "--jobs", "2",
             "-o", self.output, *KINDS[kind]],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, PYTHONPATH=str(ROOT)))
        self.lines, self.clustering = [], threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("clustering pages: "):
                self.clustering.set()
        self.clustering.set()  # ended: nobody waits for clustering any longer

    def workers(self):
        """The process ids of the build's children (its clustering workers)."""
        children = []
        for listing in glob.glob(f"/proc/{self.process.pid}/task/*/children"):
            try:
                children += [int(pid) for pid in Path(listing).read_text().split()]
            except FileNotFoundError:  # the build ended meanwhile
                pass
        return children

    def clustering_workers(self, timeout=120):
        """The workers, once the build clusters pages (two, or it failed)."""
        assert self.clustering.wait(timeout), "no clustering within 120 s"
        deadline = time.monotonic() + timeout
        while len(self.workers()) < 2:
            assert self.process.poll() is None, "\n".join(self.lines)
            assert time.monotonic() < deadline
            time.sleep(0.01)
        return self.workers()

    def kill_a_worker(self):
        """SIGKILL one clustering worker; its process id and when it was killed."""
        victim = self.clustering_workers()[0]
        os.kill(victim, signal.SIGKILL)
        return victim, time.monotonic()

    def replaced(self, victim, timeout=60):
        """Wait until a worker other than the first two took the killed one's place."""
        deadline = time.monotonic() + timeout
        while victim in self.workers() or len(self.workers()) < 2:
            assert self.process.poll() is None, "\n".join(self.lines)
            assert time.monotonic() < deadline, "the killed worker was not replaced"
            time.sleep(0.005)

    def wait(self, timeout):
        try:
            code = self.process.wait(timeout)
        finally:
            if self.process.poll() is None:  # hung: end it, so that the test fails alone
                self.process.kill()
                self.process.wait()
        self._reader.join(10)
        return code


def _undisturbed(folder):
    build = _Build(folder, "in memory")
    assert build.wait(300) == 0, "\n".join(build.lines)
    return build.output.read_bytes()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The bytes of a build that no one disturbed (the same in memory and out of core)."""
    return _undisturbed(tmp_path_factory.mktemp("reference"))


def _left_in(folder):
    return sorted(path.name for path in folder.iterdir())


@pytest.mark.parametrize("kind", KINDS)
def test_a_killed_worker_has_its_page_run_again_and_the_file_is_the_same(kind, reference,
                                                                         tmp_path):
    build = _Build(tmp_path, kind)
    victim, _ = build.kill_a_worker()
    assert build.wait(300) == 0, "\n".join(build.lines)
    assert build.output.read_bytes() == reference
    assert _left_in(tmp_path) == ["crowd.lod"]  # no .partial, no .spill
    # (none if it was killed between sending a result and being given the next page)
    reruns = [line for line in build.lines if line.startswith("molod: warning: ")]
    assert len(reruns) <= 1 and all(line.endswith(
        "(killed by SIGKILL); running the page again (death 1 of 3 allowed)")
        for line in reruns), build.lines
    assert "Traceback" not in "\n".join(build.lines)


def test_a_page_whose_workers_keep_dying_ends_the_build_in_one_line(tmp_path):
    """Every worker killed as soon as it is seen: some page's workers die a fourth time, and
    the build says so and writes nothing (where it would wait forever for a lost page)."""
    build = _Build(tmp_path, "in memory")
    build.clustering_workers()
    started = time.monotonic()
    killed = set()
    while build.process.poll() is None and time.monotonic() < started + 120:
        for worker in set(build.workers()) - killed:
            try:
                os.kill(worker, signal.SIGKILL)
            except ProcessLookupError:
                pass
            killed.add(worker)
        time.sleep(0.01)
    assert build.wait(10) == 2, "\n".join(build.lines)
    assert time.monotonic() - started < 120
    errors = [line for line in build.lines if line.startswith("molod: error: ")]
    assert errors == build.lines[-1:], build.lines
    assert f"{build.output}: a clustering worker died on page " in errors[0]
    assert errors[0].endswith("4 times, the last killed by SIGKILL; nothing was written")
    reruns = [line for line in build.lines if line.startswith("molod: warning: ")]
    assert len(reruns) >= 3 and all(
        line.startswith(f"molod: warning: {build.output}: a clustering worker died on page ")
        and " (killed by SIGKILL); running the page again (death " in line for line in reruns)
    assert "Traceback" not in "\n".join(build.lines)
    assert _left_in(tmp_path) == []


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("signum, code, said", [
    (signal.SIGTERM, 143, "molod: terminated; nothing was written"),
    (signal.SIGINT, 130, "molod: interrupted; nothing was written"),
])
def test_a_signal_ends_a_build_whose_worker_died_within_5_s(signum, code, said, kind,
                                                           tmp_path):
    build = _Build(tmp_path, kind)
    victim, _ = build.kill_a_worker()
    build.replaced(victim)
    workers = build.workers()
    sent = time.monotonic()
    build.process.send_signal(signum)
    assert build.wait(30) == code, "\n".join(build.lines)
    assert time.monotonic() - sent < 5
    assert build.lines[-1] == said
    assert "Traceback" not in "\n".join(build.lines)
    assert _left_in(tmp_path) == []
    assert not [pid for pid in workers if Path(f"/proc/{pid}").exists()]

"""
Benchmark of a clustering worker's death: how long ``crowd --capsids 1 --jobs 2`` (943,680
atoms, 73 pages), in memory and out of core (``--memory-limit 600MB``), takes to notice a
worker killed mid-build (SIGKILL), to fork its replacement and to finish, against an
undisturbed build; and how long a build whose worker was killed and replaced takes to end
on SIGTERM.

Prints a table of medians of ``--repeats`` runs (the machine is shared and noisy). Run with
``.venv/bin/python bench/bench_worker_faults.py``.
"""

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"in memory": [], "out of core": ["--memory-limit", "600MB"]}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"{'build':<12} {'figure':<44} {'median':>8}  runs (s)")
    for kind in KINDS:
        figures = {}
        for _ in range(args.repeats):
            for name, seconds in [*undisturbed(kind).items(), *killed(kind).items(),
                                  *terminated(kind).items()]:
                figures.setdefault(name, []).append(seconds)
        for name, runs in figures.items():
            print(f"{kind:<12} {name:<44} {statistics.median(runs):>8.3f}  "
                  + " ".join(f"{run:.3f}" for run in runs))


class Build:
    """The build in a folder of its own; stderr lines with the time each came."""

    def __init__(self, kind):
        self.folder = Path(tempfile.mkdtemp(prefix="molod-faults-"))
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "preprocess", "crowd", "--capsids", "1", "--jobs", "2",
             "-o", self.folder / "crowd.lod", *KINDS[kind]], cwd=ROOT,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines, self.clustering = [], threading.Event()
        self.reader = threading.Thread(target=self.read, daemon=True)
        self.reader.start()

    def read(self):
        for line in self.process.stderr:
            self.lines.append((time.monotonic(), line))
            if line.startswith("clustering pages"):
                self.clustering.set()

    def workers(self):
        children = []
        for task in Path(f"/proc/{self.process.pid}/task").glob("*"):
            try:
                children += map(int, (task / "children").read_text().split())
            except FileNotFoundError:
                pass
        return children

    def two_workers(self):
        self.clustering.wait()
        while len(self.workers()) < 2:
            time.sleep(0.001)
        return self.workers()

    def end(self):
        code = self.process.wait()
        self.ended = time.monotonic()
        self.reader.join()
        for path in self.folder.iterdir():
            path.unlink()
        self.folder.rmdir()
        return code


def undisturbed(kind):
    build = Build(kind)
    assert build.end() == 0
    return {"wall, undisturbed": build.ended - build.started}


def _kill_one(build):
    """SIGKILL a worker; the time of the kill and of its replacement's fork (polled)."""
    first = build.two_workers()
    os.kill(first[0], signal.SIGKILL)
    killed = time.monotonic()
    while first[0] in build.workers() or len(build.workers()) < 2:
        time.sleep(0.0005)
    return killed, time.monotonic()


def killed(kind):
    build = Build(kind)
    killed_at, replaced_at = _kill_one(build)
    assert build.end() == 0
    warned = next(at for at, line in build.lines if line.startswith("molod: warning: "))
    return {"kill -> warning (death noticed)": warned - killed_at,
            "kill -> replacement worker seen": replaced_at - killed_at,
            "wall, one worker killed": build.ended - build.started}


def terminated(kind):
    build = Build(kind)
    _kill_one(build)
    sent = time.monotonic()
    build.process.send_signal(signal.SIGTERM)
    assert build.end() == 128 + signal.SIGTERM
    return {"SIGTERM -> exit, worker killed and replaced": build.ended - sent}


if __name__ == "__main__":
    main()

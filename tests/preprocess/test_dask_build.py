"""
``build --scheduler``: pages clustered on ``dask.distributed`` give the same file, byte for
byte, as the local build; a worker killed mid-build loses no page; a scheduler that cannot be
reached is one line and writes nothing.
"""

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from distributed import Client, LocalCluster

from preprocess.build import build_lod

from cli_run import expect_one_line_error, run
from conftest import ROOT, data_file

#: 1f2n assembly 1 flattened, in pages of at most 4096 atoms: 283,800 atoms in 271 pages, so
#: that the tasks are many and a worker can be killed while most of them are still to come
#: (Dask is for what instancing cannot shrink: structures of distinct atoms).
SMALL_PAGES = 4096


@pytest.fixture(scope="module")
def local_1f2n(tmp_path_factory):
    """1f2n assembly 1 flattened, built without Dask (two local processes), in pages of
    SMALL_PAGES."""
    path = tmp_path_factory.mktemp("local") / "1f2n-1.lod"
    build_lod(data_file("1f2n.cif"), path, assembly="1", jobs=2, max_atoms_per_page=SMALL_PAGES,
              flatten=True)
    return path


@pytest.mark.slow
def test_a_local_cluster_builds_the_same_file_and_says_only_its_progress(local_1f2n, tmp_path):
    out = tmp_path / "dask.lod"
    built = run("build", data_file("1f2n.cif"), "--assembly", "1", "--flatten",
                "--max-atoms-per-page", SMALL_PAGES, "--scheduler", "local", "--jobs", "2",
                "-o", out)
    assert built.returncode == 0, built.stderr
    assert "clustering pages: 271/271" in built.stderr
    # no Dask log lines: every line on stderr is the build's own
    assert all(line.split(":")[0] in {"reading", "dividing into pages", "clustering pages",
                                      "writing", "done"} or line.startswith("wrote ")
               for line in built.stderr.splitlines()), built.stderr
    assert out.read_bytes() == local_1f2n.read_bytes()


@pytest.mark.slow
def test_1sva_through_dask_is_byte_identical(tmp_path):
    """1sva assembly 1 (958,980 atoms, 60 pages): both builds take some 2 min on 2 busy
    cores (55 s local, 70 s on Dask, which starts its workers)."""
    local, dask = tmp_path / "local.lod", tmp_path / "dask.lod"
    build_lod(data_file("1sva.cif.gz"), local, assembly="1", jobs=2, flatten=True)
    build_lod(data_file("1sva.cif.gz"), dask, assembly="1", jobs=2, scheduler="local",
              flatten=True)
    assert dask.read_bytes() == local.read_bytes()


@pytest.mark.slow
def test_a_worker_killed_mid_build_loses_no_page(local_1f2n, tmp_path):
    """Dask's scheduler runs the dead worker's tasks again (its nanny starts a new worker):
    the build completes, and the file is the local one."""
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster, \
            Client(cluster, set_as_default=False) as client:
        victim = next(iter(client.run(os.getpid).values()))

        def progress(stage, done, total):
            if stage == "clustering pages" and done == 10:  # 261 pages still to come
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        out = tmp_path / "killed.lod"
        build_lod(data_file("1f2n.cif"), out, assembly="1", max_atoms_per_page=SMALL_PAGES,
                  scheduler=cluster.scheduler_address, progress=progress, flatten=True)
        assert victim not in client.run(os.getpid).values()  # it did die
    assert killed == [victim]
    assert out.read_bytes() == local_1f2n.read_bytes()


@pytest.mark.slow
def test_a_scheduler_that_dies_mid_build_is_one_line_and_writes_nothing(tmp_path):
    """A cluster started as a user starts one (``dask scheduler``, ``dask worker``) loses its
    scheduler while pages are out: the build ends in one line instead of waiting for them."""
    dask = [str(Path(sys.executable).with_name("dask"))]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    address_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([*dask, "scheduler", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", address_file], **quiet)
    worker = None
    try:
        deadline = time.monotonic() + 30
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        worker = subprocess.Popen([*dask, "worker", "--scheduler-file", address_file,
                                   "--nthreads", "1", "--no-dashboard", "--death-timeout", "5"],
                                  **quiet)
        address = json.loads(address_file.read_text())["address"]
        out = tmp_path / "never.lod"
        build = subprocess.Popen(
            [sys.executable, "-m", "preprocess", "build", data_file("1f2n.cif"), "--assembly",
             "1", "--flatten", "--max-atoms-per-page", str(SMALL_PAGES), "--scheduler",
             address, "-o", out],
            cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
        for line in build.stderr:
            if "clustering pages" in line:
                scheduler.kill()
                break
        stderr = build.stderr.read()
        assert build.wait(timeout=60) == 2, stderr
        lines = stderr.strip().splitlines()
        assert lines[-1].startswith(f"molod: error: dask scheduler {address}: lost the "
                                    "connection"), stderr
        assert "Traceback" not in stderr and "distributed" not in stderr
        assert not out.exists()
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.kill()
                process.wait()


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path):
    with socket.socket() as probe:  # a port nothing listens on: bound, then let go
        probe.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{probe.getsockname()[1]}"
    out = tmp_path / "never.lod"
    started = time.monotonic()
    result = run("build", data_file("1f2n.cif"), "--scheduler", address, "-o", out)
    # the build's own 5 s connect timeout, not Dask's default of 30 s, before any reading
    assert time.monotonic() - started < 25
    expect_one_line_error(result, "cannot reach the dask scheduler", address, "within 5 s")
    assert "reading" not in result.stderr
    assert list(tmp_path.iterdir()) == []


class _Other:
    """A server of another protocol on a free port: an HTTP server (says nothing until
    asked), or one that greets every connection with an HTTP status line at once."""

    def __init__(self, greets):
        import http.server
        import socketserver
        import threading

        class Greeting(socketserver.BaseRequestHandler):
            def handle(self):
                self.request.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")

        handler = Greeting if greets else http.server.SimpleHTTPRequestHandler
        self.server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), handler)
        self.address = f"tcp://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.mark.slow
@pytest.mark.parametrize("greets, problem", [
    (False, "answers, but not as a dask scheduler (it sent nothing within 5 s)"),
    (True, "answers in another protocol than a dask scheduler's (it began b'HTTP/1.1')")])
def test_an_address_of_another_protocol_is_one_line_and_writes_nothing(tmp_path, greets,
                                                                       problem):
    # Dask read "HTTP/1.1" as a frame length and tried to allocate 3 EiB (57 lines)
    other = _Other(greets)
    try:
        started = time.monotonic()
        result = run("build", data_file("1f2n.cif"), "--scheduler", other.address, "-o",
                     tmp_path / "never.lod")
    finally:
        other.close()
    assert time.monotonic() - started < 25
    expect_one_line_error(result, f"{other.address} {problem}")
    assert "reading" not in result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_scheduler_without_workers_is_one_line_before_anything_is_read(tmp_path,
                                                                        monkeypatch):
    from preprocess import distributed
    from preprocess.errors import InputError

    monkeypatch.setattr(distributed, "WORKER_TIMEOUT", 2)
    stages = []
    with LocalCluster(n_workers=0, processes=False, protocol="tcp",
                      dashboard_address=":0") as empty:
        address = empty.scheduler_address
        started = time.monotonic()
        with pytest.raises(InputError) as raised:
            build_lod(data_file("1f2n.cif"), tmp_path / "never.lod", scheduler=address,
                      progress=lambda stage, done, total: stages.append(stage))
    assert time.monotonic() - started < 20  # the 2 s wait, not forever
    assert str(raised.value) == (f"the dask scheduler at {address} has no workers: none "
                                 f"joined within 2 s (start some with: dask worker {address})")
    assert stages == [] and list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("address", ["nonsense", "tcp://127.0.0.1", "ucx://127.0.0.1:8786"])
def test_an_address_dask_cannot_use_is_one_line(tmp_path, address):
    result = run("build", data_file("1f2n.cif"), "--scheduler", address, "-o",
                 tmp_path / "never.lod")
    expect_one_line_error(result, f"--scheduler {address}: not 'local' nor")
    assert list(tmp_path.iterdir()) == []

"""Fetching a PDB entry (no bpy, no internet): a local HTTP server on 127.0.0.1 serves the real
BinaryCIF of ../shared/data in place of the RCSB, by the fetch's base URL, and answers 404 for
other entries; closed ports and silent servers stand for an unreachable PDB."""

import errno
import http.server
import socket
import threading
import time
import urllib.error

import pytest

from molod_addon.core.errors import InputError
from molod_addon.core.fetch import FetchJob, check_pdb_id, fetch_error, fetch_target, pdb_url
from molod_addon.core.import_job import STAGES, BuildParameters, ImportJob
from preprocess import __version__
from preprocess.lodfile import LodFile

from conftest import ROOT, data_file


class _Handler(http.server.BaseHTTPRequestHandler):
    """``/1f2n.bcif`` (and 1cd3) as the RCSB serves them; under ``/slow/`` in small pieces,
    ``/short/`` half of the file it announces, ``/nolength/`` without a Content-Length,
    ``/busy/`` HTTP 503; anything else 404."""

    def do_GET(self):
        mode, _, name = self.path.strip("/").rpartition("/")
        if mode == "busy":
            return self.send_error(503, "Service Unavailable")
        try:
            body = data_file(name).read_bytes() if name.endswith(".bcif") else None
        except FileNotFoundError:
            body = None
        if body is None:
            return self.send_error(404, "Not Found")
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        if mode != "nolength":
            self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if mode == "short":
            body = body[: len(body) // 2]
        step = 4096 if mode == "slow" else len(body)
        for start in range(0, len(body), step):
            try:
                self.wfile.write(body[start:start + step])
                self.wfile.flush()
            except OSError:  # the client went away (a cancel)
                return
            if mode == "slow":
                time.sleep(0.01)

    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def server():
    """Base URL of the local PDB."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_port}/"
    httpd.shutdown()
    httpd.server_close()


def _closed_port():
    """A local port nothing listens on."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _fetched(pdb_id, folder, base_url, **options):
    job = FetchJob(pdb_id, fetch_target(folder, pdb_id), base_url, **options)
    job.wait()
    return job


def test_only_pdb_ids_are_accepted_upper_case():
    assert check_pdb_id(" 1f2n ") == "1F2N" and check_pdb_id("9BHH") == "9BHH"
    with pytest.raises(InputError) as raised:
        check_pdb_id("1A")
    assert str(raised.value) == ("1A is not a PDB ID (4 characters: a digit, then letters or "
                                 "digits, e.g. 1F2N)")
    for text in ("ab/c", "ABCD", "0ABC", "1F2N5", "1F2N.bcif", "../1f2"):
        with pytest.raises(InputError, match=f"^{text.replace('.', '[.]')} is not a PDB ID"):
            check_pdb_id(text)


def test_the_file_is_the_one_biotite_fetches():
    assert pdb_url("1F2N") == "https://models.rcsb.org/1f2n.bcif"  # biotite's _bcif_url
    assert fetch_target("/cache/pdb", "1F2N").name == "1f2n.bcif"


@pytest.mark.slow
def test_a_download_shows_its_progress_and_lands_complete_under_its_name(server, tmp_path):
    job = FetchJob("1F2N", fetch_target(tmp_path, "1F2N"), server + "slow/")
    fractions, stages = [], set()
    while job.poll() == "running":
        if job.fraction is not None:
            fractions.append(job.fraction)
            stages.add(job.stage)
        time.sleep(0.005)
    assert job.state == "done", job.error
    expected = data_file("1f2n.bcif").read_bytes()
    assert job.total == job.received == len(expected) and job.fraction == 1.0
    assert len(set(fractions)) > 3 and fractions == sorted(fractions)
    assert any(stage.endswith(" of 0.4 MB") and stage.startswith("downloading ")
               for stage in stages)
    assert (tmp_path / "1f2n.bcif").read_bytes() == expected
    assert [p.name for p in tmp_path.iterdir()] == ["1f2n.bcif"]  # no temporary file left


def test_without_a_length_the_progress_is_the_bytes_received(server, tmp_path):
    job = FetchJob("1CD3", fetch_target(tmp_path, "1CD3"), server + "nolength/")
    assert job.wait() == "done", job.error
    assert job.total is None and job.stage == "downloading 0.3 MB"
    assert (tmp_path / "1cd3.bcif").read_bytes() == data_file("1cd3.bcif").read_bytes()


@pytest.mark.parametrize("pdb_id, mode, message", [
    ("9ZZZ", "", "no PDB entry 9ZZZ"),
    ("1F2N", "busy/", "cannot fetch 1F2N from the PDB: 127.0.0.1 answered HTTP 503 Service "
                      "Unavailable"),
    ("1F2N", "short/", "cannot fetch 1F2N from the PDB: the download from 127.0.0.1 broke off "
                       "after 0.2 of 0.4 MB"),
], ids=["404", "503", "broken off"])
def test_a_refusal_or_a_broken_download_is_one_sentence_and_leaves_nothing(
        server, tmp_path, pdb_id, mode, message):
    job = _fetched(pdb_id, tmp_path, server + mode)
    assert (job.state, job.error) == ("failed", message)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_an_unreachable_pdb_is_one_sentence_and_leaves_nothing(tmp_path):
    job = _fetched("1F2N", tmp_path, f"http://127.0.0.1:{_closed_port()}/")
    assert job.error == "cannot reach the PDB to fetch 1F2N: 127.0.0.1 refused the connection"
    # a server that takes the connection and never answers
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen()
        started = time.monotonic()
        job = _fetched("1F2N", tmp_path, f"http://127.0.0.1:{silent.getsockname()[1]}/",
                       timeout=0.5)
    assert job.error == "cannot reach the PDB to fetch 1F2N: no answer from 127.0.0.1 in 0.5 s"
    assert time.monotonic() - started < 5
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("error, message", [
    (urllib.error.URLError(socket.gaierror(-3, "Temporary failure in name resolution")),
     "no network (models.rcsb.org cannot be resolved)"),
    (urllib.error.URLError(OSError(errno.ENETUNREACH, "Network is unreachable")),
     "no network (no route to models.rcsb.org)"),
    (urllib.error.URLError(TimeoutError("timed out")), "no answer from models.rcsb.org in 20 s"),
    (urllib.error.URLError(ConnectionResetError(errno.ECONNRESET, "Connection reset by peer")),
     "connection reset by peer (models.rcsb.org)"),
], ids=["name resolution", "no route", "timeout", "reset"])
def test_network_failures_say_what_failed_in_one_sentence(error, message):
    assert fetch_error("1ABC", error, "models.rcsb.org") == \
        f"cannot reach the PDB to fetch 1ABC: {message}"


def test_a_cancelled_download_stops_and_leaves_nothing(server, tmp_path):
    job = FetchJob("1F2N", fetch_target(tmp_path, "1F2N"), server + "slow/")
    while job.received == 0 and job.poll() == "running":
        time.sleep(0.005)
    started = time.monotonic()
    job.cancel()
    assert job.state == "cancelled" and time.monotonic() - started < 1
    job.wait()
    assert 0 < job.received < job.total and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_an_import_by_id_fetches_then_builds_and_then_reuses_both(server, tmp_path):
    source = fetch_target(tmp_path / "pdb", "1CD3")
    job = ImportJob(source, tmp_path, BuildParameters(), ROOT, __version__,
                    fetch=FetchJob("1CD3", source, server + "slow/"), jobs=1)
    assert job.name == "1CD3" and job.output is None
    stages = []
    while job.poll() == "running":  # as the operator's timer polls it
        stages.append(job.stage)
        time.sleep(0.01)
    assert job.state == "done", job.error
    downloading = [i for i, stage in enumerate(stages) if stage.startswith("downloading ")]
    building = [i for i, stage in enumerate(stages) if stage in ("starting", *STAGES)]
    assert downloading and building and max(downloading) < min(building)
    assert not job.reused and LodFile(job.output).metadata["atoms"] > 0
    assert job.output.parent == tmp_path and job.output.name.startswith("1cd3-")
    again = ImportJob(source, tmp_path, BuildParameters(), ROOT, __version__)
    assert again.state == "done" and again.reused and again.output == job.output


@pytest.mark.slow
def test_a_failed_fetch_fails_the_import_with_its_sentence(server, tmp_path):
    source = fetch_target(tmp_path / "pdb", "9ZZZ")
    job = ImportJob(source, tmp_path, BuildParameters(), ROOT, __version__,
                    fetch=FetchJob("9ZZZ", source, server))
    assert job.wait() == "failed" and job.error == "no PDB entry 9ZZZ"
    assert job.output is None and list((tmp_path / "pdb").iterdir()) == []

"""What the command line does when its output cannot be written or its input is no file: a
reader that closed the pipe (``| head``) ends it quietly with the .lod kept, a full disk
under stdout is one line and a nonzero exit, and a folder, FIFO or device given as a
structure, or a memory limit beyond any machine, is one line saying so."""

import os
import subprocess
import sys

import pytest

from preprocess.lodfile import LodFile

from cli_run import expect_one_line_error, run
from conftest import ROOT, data_file


def _closed_stdout(*args, cwd):
    """``python -m preprocess ARGS | true``: its stdout a pipe whose reader is gone."""
    process = subprocess.Popen([sys.executable, "-m", "preprocess", *map(str, args)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd,
                               env=dict(os.environ, PYTHONPATH=str(ROOT)))
    process.stdout.close()
    stderr = process.stderr.read().decode()
    return process.wait(timeout=120), stderr


def test_a_build_whose_reader_closed_the_pipe_ends_quietly_with_the_file(tmp_path):
    status, stderr = _closed_stdout("build", data_file("1f2n.cif"), "-o", tmp_path / "o.lod",
                                    "--jobs", "1", cwd=tmp_path)
    assert (status, "Traceback" in stderr, "Exception ignored" in stderr) == (0, False, False)
    assert LodFile(tmp_path / "o.lod").metadata["atoms"] == 4_730


@pytest.mark.parametrize("command", [["inspect", data_file("1f2n.cif"), "--json"],
                                     ["inspect", data_file("1f2n.cif")]])
def test_a_description_whose_reader_closed_the_pipe_ends_quietly(tmp_path, command):
    status, stderr = _closed_stdout(*command, cwd=tmp_path)
    assert (status, stderr) == (0, "")


def test_a_full_disk_under_stdout_is_one_line_and_keeps_the_file(tmp_path):
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            [sys.executable, "-m", "preprocess", "build", str(data_file("1f2n.cif")), "-o",
             str(tmp_path / "o.lod"), "--jobs", "1"], stdout=full, stderr=subprocess.PIPE,
            text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    expect_one_line_error(result, "cannot write the standard output: No space left on device")
    assert LodFile(tmp_path / "o.lod").metadata["atoms"] == 4_730


@pytest.mark.parametrize("make, kind", [(os.mkdir, "a folder"), (os.mkfifo, "a FIFO")])
def test_an_input_that_is_no_file_says_what_it_is(tmp_path, make, kind):
    path = tmp_path / "structure.cif"
    make(path)
    expect_one_line_error(run("build", path, "-o", tmp_path / "o.lod"),
                          f"{path}: {kind}, not a structure file")
    assert not (tmp_path / "o.lod").exists()


def test_a_device_as_input_says_what_it_is(tmp_path):
    expect_one_line_error(run("inspect", "/dev/zero"),
                          "/dev/zero: a character device, not a structure file")


@pytest.mark.parametrize("limit", ["1e400GB", "0.1B", "9e9TB"])
def test_a_memory_limit_beyond_any_machine_is_one_line(tmp_path, limit):
    expect_one_line_error(run("build", data_file("1f2n.cif"), "--memory-limit", limit,
                              "-o", tmp_path / "o.lod"),
                          f"--memory-limit {limit}: not a memory size")

"""The import job's Dask scheduler (no bpy): the add-on's setting checked as one line, the
build's command line, and real builds through ``--scheduler local``, with and without dask
in the build's Python."""

import os
import time

import pytest
from distributed.comm.addressing import parse_address, parse_host_port

from molod_addon.core.errors import InputError
from molod_addon.core.import_job import (SCHEDULER_SETTING, BuildJob, BuildParameters,
                                         build_command, dask_missing, scheduler_argument)
from preprocess.lodfile import LodFile

from conftest import ROOT, data_file
from without_dask import python_without_dask

ADDRESSES = ["tcp://127.0.0.1:8786", "tcp://scheduler.lab.example:8786", "tcp://node-7:1",
             "tcp://[::1]:65535", "tcp://10.0.0.2:40000"]
MALFORMED = ["loca", "Local", "127.0.0.1:8786", "tcp://127.0.0.1", "tcp://:8786",
             "tcp://host:0", "tcp://host:65536", "tcp://host:port", "tls://host:8786",
             "tcp://host name:8786", "tcp://host:8786/", "inproc://x"]


def test_an_empty_setting_builds_without_dask_and_local_or_an_address_pass_unchanged():
    assert scheduler_argument("") is None and scheduler_argument("   ") is None
    assert scheduler_argument(" local ") == "local"
    for address in ADDRESSES:
        assert scheduler_argument(address) == address
        protocol, location = parse_address(address)  # dask reads it as we do
        assert protocol == "tcp" and parse_host_port(location)[1] == int(address.split(":")[-1])


@pytest.mark.parametrize("setting", MALFORMED)
def test_a_malformed_scheduler_setting_is_one_line_naming_the_preference(setting):
    with pytest.raises(InputError) as raised:
        scheduler_argument(setting)
    message = str(raised.value)
    assert message.startswith(SCHEDULER_SETTING) and f"'{setting.strip()}'" in message
    assert "tcp://HOST:PORT" in message and "\n" not in message


def test_a_python_without_dask_is_named_before_any_build(tmp_path):
    assert dask_missing() is None  # this Python has both
    (tmp_path / "dask").mkdir()
    (tmp_path / "dask" / "__init__.py").write_text("")
    message = dask_missing([str(tmp_path)])
    assert message.startswith(SCHEDULER_SETTING) and "cannot import distributed:" in message
    assert "extension zip" in message and "empty the setting" in message
    with pytest.raises(InputError, match="cannot import dask and distributed"):
        scheduler_argument("local", path=[str(tmp_path / "nothing")])


def test_the_build_command_has_a_scheduler_only_when_one_is_set():
    plain = build_command("py", "in.cif", "out.lod", BuildParameters("1"), jobs=2)
    assert plain[:7] == ["py", "-m", "preprocess", "build", "in.cif", "-o", "out.lod"]
    assert "--scheduler" not in plain and plain[plain.index("--jobs") + 1] == "2"
    dask = build_command("py", "in.cif", "out.lod", BuildParameters("1"), 2, "tcp://h:1")
    assert dask == plain + ["--scheduler", "tcp://h:1"]


@pytest.mark.slow
def test_a_build_on_a_local_cluster_reports_each_page_and_writes_the_local_file(tmp_path):
    source = data_file("9bhh.bcif.gz")  # 92,756 atoms in one model
    local, on_dask = tmp_path / "local" / "9bhh.lod", tmp_path / "dask" / "9bhh.lod"
    parameters = BuildParameters(max_atoms_per_page=4096)
    assert BuildJob(source, local, parameters, ROOT, jobs=2).wait() == "done"
    job = BuildJob(source, on_dask, parameters, ROOT, jobs=2, scheduler="local")
    clustering = []
    while job.poll() == "running":
        if job.stage == "clustering pages":
            clustering.append(job.fraction)
        time.sleep(0.02)
    assert job.state == "done", job.error
    assert LodFile(on_dask).metadata["pages"] >= 20
    # the progress bar moves through clustering as pages come back (a line per tenth)
    assert len(set(clustering)) >= 4 and clustering == sorted(clustering), clustering
    assert on_dask.read_bytes() == local.read_bytes()
    assert sorted(p.name for p in on_dask.parent.iterdir()) == ["9bhh.lod"]


@pytest.mark.slow
def test_a_build_whose_python_has_no_dask_fails_in_one_line_and_writes_nothing(tmp_path):
    python = python_without_dask(tmp_path / "python")
    output = tmp_path / "cache" / "1f2n.lod"
    job = BuildJob(data_file("1f2n.cif"), output, BuildParameters(), ROOT, python=python,
                   jobs=1, scheduler="local")
    assert job.wait() == "failed"
    assert job.error.startswith("--scheduler needs dask and distributed"), job.error
    assert "No module named 'distributed'" in job.error and "\n" not in job.error
    assert os.listdir(output.parent) == []
    # the same interpreter builds without a scheduler: only Dask was missing
    assert BuildJob(data_file("1f2n.cif"), output, BuildParameters(), ROOT, python=python,
                    jobs=1).wait() == "done"

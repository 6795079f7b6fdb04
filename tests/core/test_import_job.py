"""The import job on its own (no bpy): a real ``preprocess build`` in a child process."""

import pytest
import os
import time
from pathlib import Path

from molod_addon.core.import_job import BuildJob, BuildParameters, cache_path
from preprocess import __version__
from preprocess.lodfile import LodFile

from conftest import ROOT, data_file



def _leftovers(folder):
    return sorted(p.name for p in Path(folder).iterdir())


def test_cache_name_follows_the_bytes_and_the_parameters(tmp_path):
    source = data_file("1cd3.cif")
    copy = tmp_path / "renamed.cif"
    copy.write_bytes(source.read_bytes())
    one = cache_path(tmp_path, source, BuildParameters("1"), __version__)
    assert one.name.startswith("1cd3-assembly1-") and one.suffix == ".lod"
    assert one == cache_path(tmp_path, source, BuildParameters("1"), __version__)
    # same bytes under another name: same key
    assert cache_path(tmp_path, copy, BuildParameters("1"), __version__).name.split("-")[-1] \
        == one.name.split("-")[-1]
    others = {cache_path(tmp_path, source, p, v) for p, v in [
        (BuildParameters("2"), __version__), (BuildParameters("1", method="ward"), __version__),
        (BuildParameters("1", max_atoms_per_page=4096), __version__),
        (BuildParameters("1", altloc="occupancy"), __version__),
        (BuildParameters("1", instanced=False), __version__),
        (BuildParameters("1"), "0.0.0")]}
    assert one not in others and len(others) == 6


@pytest.mark.slow
def test_a_build_reports_progress_and_moves_the_finished_file_into_place(tmp_path):
    output = tmp_path / "cache" / "1f2n.lod"
    # flattened: 64 pages to cluster, so that the progress has steps to show
    job = BuildJob(data_file("1f2n.cif"), output, BuildParameters("1", instanced=False), ROOT,
                   jobs=2)
    stages, fractions = set(), []
    while job.poll() == "running":
        stages.add(job.stage)
        fractions.append(job.fraction)
        time.sleep(0.05)
    assert job.state == "done", job.error
    assert "clustering pages" in stages
    assert fractions == sorted(fractions) and 0 < max(fractions) <= 1
    assert job.fraction == 1.0
    assert LodFile(output).metadata["atoms"] == 283_800
    assert _leftovers(output.parent) == ["1f2n.lod"]  # no temporary folder left


@pytest.mark.slow
def test_a_broken_file_fails_with_one_line_naming_it_and_writes_nothing(tmp_path):
    broken = tmp_path / "broken.cif"
    broken.write_text("data_broken\nloop_\n_atom_site.id\n_atom_site.Cartn_x\n1\n")
    output = tmp_path / "cache" / "broken.lod"
    job = BuildJob(broken, output, BuildParameters(), ROOT)
    assert job.wait() == "failed"
    assert str(broken) in job.error and "\n" not in job.error
    assert _leftovers(output.parent) == []


@pytest.mark.slow
def test_an_unknown_assembly_names_the_available_ones(tmp_path):
    output = tmp_path / "1cd3.lod"
    job = BuildJob(data_file("1cd3.cif"), output, BuildParameters("99"), ROOT)
    assert job.wait() == "failed"
    assert "no assembly '99'" in job.error and "available: 1" in job.error
    assert not output.exists()


@pytest.mark.slow
def test_cancel_stops_the_build_and_its_workers_and_leaves_nothing(tmp_path):
    output = tmp_path / "cache" / "1sva.lod"
    # flattened, so that the clustering lasts a minute (instanced, a few seconds)
    job = BuildJob(data_file("1sva.cif.gz"), output, BuildParameters("1", instanced=False),
                   ROOT, jobs=2)
    deadline = time.monotonic() + 120
    while job.poll() == "running" and job.stage != "clustering pages":
        assert time.monotonic() < deadline, "the build never reached clustering"
        time.sleep(0.05)
    assert job.state == "running", job.error
    started = time.monotonic()
    job.cancel()
    assert time.monotonic() - started < 10
    assert job.state == "cancelled" and job.poll() == "cancelled"
    assert _leftovers(output.parent) == []
    assert _group_ends(job.pid, within=10.0), "clustering workers outlived the cancel"


def _group_ends(group, within):
    """True once no process of `group` is left (killed workers linger as zombies until
    reaped, which takes a moment)."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        try:
            os.killpg(group, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def test_cache_names_stay_those_of_files_cached_before_the_model_was_kept(tmp_path):
    import hashlib

    from preprocess.lodparts import file_sha256

    source = data_file("1f2n.cif")
    # the key as it was made before BuildParameters had a model (its dataclass repr)
    words = ("BuildParameters(assembly='1', max_atoms_per_page=32768, method='centroid', "
             "altloc='first', instanced=True)")
    key = hashlib.sha256(f"{file_sha256(source)} {words} {__version__}".encode()).hexdigest()
    assert cache_path(tmp_path, source, BuildParameters("1"), __version__).name == \
        f"1f2n-assembly1-{key[:16]}.lod"
    second = cache_path(tmp_path, source, BuildParameters("1", model=2), __version__)
    assert second.name != f"1f2n-assembly1-{key[:16]}.lod"


@pytest.mark.slow
def test_build_parameters_come_back_from_a_files_metadata(lod_1f2n, lod_1f2n_flat, tmp_path):
    assert BuildParameters.of_metadata(LodFile(lod_1f2n).metadata) == BuildParameters("1")
    assert BuildParameters.of_metadata(LodFile(lod_1f2n_flat).metadata) == \
        BuildParameters("1", instanced=False)
    assert BuildParameters(model=2).arguments()[-2:] == ["--model", "2"]
    assert "--model" not in BuildParameters().arguments()


def test_a_job_for_a_file_of_other_bytes_fails_before_building(tmp_path):
    from molod_addon.core.import_job import ImportJob
    from preprocess.lodparts import file_sha256

    source = data_file("1f2n.cif")
    output = tmp_path / "cache" / "1f2n.lod"
    job = ImportJob(source, tmp_path, BuildParameters(), ROOT, __version__, output=output,
                    sha256="0" * 64)
    assert job.state == "failed" and job.poll() == "failed"
    assert job.error == (f"{source} is not the file the data set was built from: its SHA-256 "
                         f"is {file_sha256(source)[:16]}…, the data set's {'0' * 16}…; "
                         "nothing built")
    assert not output.parent.exists()

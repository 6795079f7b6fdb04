"""The import job's memory limit (no bpy): the add-on's setting checked as one line, which
imports it applies to, the build's command line, and a real build out of core that writes
the file an in-memory build writes."""

import pytest

from molod_addon.core.errors import InputError
from molod_addon.core.import_job import (MEMORY_LIMIT_SETTING, BuildJob, BuildParameters,
                                         build_command, memory_limit_argument)

from conftest import ROOT, data_file


def test_the_limit_applies_to_the_deposited_model_of_mmcif_files_only():
    deposited, assembly = BuildParameters(), BuildParameters("1")
    assert memory_limit_argument("", "x.cif", deposited) is None
    assert memory_limit_argument("  ", "x.cif", deposited) is None
    assert memory_limit_argument(" 4GB ", "x.cif", deposited) == "4GB"
    assert memory_limit_argument("512MiB", "x.CIF.gz", deposited) == "512MiB"
    assert memory_limit_argument("4GB", "x.mmcif", deposited) == "4GB"
    # built in memory: an assembly (stored as instances), formats read whole
    assert memory_limit_argument("4GB", "x.cif", assembly) is None
    for name in ("x.pdb", "x.ent.gz", "x.bcif"):
        assert memory_limit_argument("4GB", name, deposited) is None


@pytest.mark.parametrize("setting", ["4XB", "lots", "-2GB", "4 G B"])
def test_a_malformed_limit_is_one_line_naming_the_preference(setting):
    with pytest.raises(InputError) as raised:
        memory_limit_argument(setting, "x.pdb", BuildParameters())
    message = str(raised.value)
    assert message.startswith(MEMORY_LIMIT_SETTING) and f"'{setting}'" in message
    assert "leave it empty to build in memory" in message and "\n" not in message


def test_the_build_command_has_a_memory_limit_only_when_one_is_given():
    plain = build_command("py", "in.cif", "out.lod", BuildParameters(), jobs=2)
    limited = build_command("py", "in.cif", "out.lod", BuildParameters(), 2, None, "4GB")
    assert "--memory-limit" not in plain and limited == plain + ["--memory-limit", "4GB"]
    both = build_command("py", "in.cif", "out.lod", BuildParameters(), 2, "local", "4GB")
    assert both == plain + ["--scheduler", "local", "--memory-limit", "4GB"]


@pytest.mark.slow
def test_a_build_within_a_limit_writes_the_in_memory_file(tmp_path):
    source = data_file("1f2n.cif")
    in_memory, out_of_core = tmp_path / "memory" / "1f2n.lod", tmp_path / "ooc" / "1f2n.lod"
    parameters = BuildParameters(max_atoms_per_page=1024)
    assert BuildJob(source, in_memory, parameters, ROOT, jobs=1).wait() == "done"
    job = BuildJob(source, out_of_core, parameters, ROOT, jobs=1, memory_limit="1GB")
    assert job.wait() == "done", job.error
    assert out_of_core.read_bytes() == in_memory.read_bytes()
    assert sorted(p.name for p in out_of_core.parent.iterdir()) == ["1f2n.lod"]

"""The import operator with the add-on's memory limit preference, in the bpy wheel (real
Blender, background mode): an mmCIF model built out of core into the file an in-memory
import builds; a malformed setting fails the import in one line."""

import pytest

from conftest import data_file


@pytest.fixture
def commands(monkeypatch):
    """The command line of every build an import starts."""
    from molod_addon.core import import_job

    seen, command = [], import_job.build_command

    def recorded(*args):
        seen.append(command(*args))
        return seen[-1]

    monkeypatch.setattr(import_job, "build_command", recorded)
    return seen


def test_with_a_memory_limit_an_mmcif_model_is_built_out_of_core(preferences, tmp_path,
                                                                 commands):
    import bpy

    from molod_addon.blender.scene import open_dataset

    preferences.memory_limit = "1GB"
    assert bpy.ops.molod.import_structure(filepath=str(data_file("1f2n.cif")),
                                          max_atoms_per_page=1024,
                                          cache_location="BLEND") == {"FINISHED"}
    assert commands[-1][-2:] == ["--memory-limit", "1GB"]
    cached = list((tmp_path / "molod_cache").iterdir())
    assert len(cached) == 1 and cached[0].suffix == ".lod"  # and no spill folder
    dataset = open_dataset(cached[0])
    assert dataset.points_total == 4730 and dataset.n_pages == 8
    # the same file as an import in memory
    built = cached[0].read_bytes()
    cached[0].unlink()
    preferences.memory_limit = ""
    bpy.ops.molod.import_structure(filepath=str(data_file("1f2n.cif")),
                                   max_atoms_per_page=1024, cache_location="BLEND")
    assert "--memory-limit" not in commands[-1]
    assert cached[0].read_bytes() == built


def test_a_malformed_memory_limit_fails_the_import_in_one_line(preferences, tmp_path):
    import bpy

    preferences.memory_limit = "4XB"
    with pytest.raises(RuntimeError) as raised:
        bpy.ops.molod.import_structure(filepath=str(data_file("1f2n.cif")),
                                       cache_location="BLEND")
    assert ("Memory limit (Preferences > Add-ons > molod): '4XB' is not a memory size"
            in str(raised.value))
    assert len(str(raised.value).strip().splitlines()) == 1
    cache = tmp_path / "molod_cache"
    assert not cache.exists() or list(cache.iterdir()) == []
    assert [o.name for o in bpy.data.objects] == ["camera"]

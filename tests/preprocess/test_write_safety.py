"""Writing is confined to the file asked for: no link planted beside the output is written
through, and no name taken from a structure file leads out of the output folder."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from molod_addon.core.import_job import BuildParameters, cache_path
from preprocess import __version__
from preprocess.build import build_lod_from_atoms
from preprocess.errors import InputError
from preprocess.lodfile import LodFile
from preprocess.names import default_output_name, file_name_part, structure_stem
from preprocess.structure import read_structure

from cli_run import expect_one_line_error, run
from conftest import ROOT, data_file

# an assembly id as a hostile file could give it: three folders up, then a name
ESCAPING_ID = "2/../../../x"


@pytest.fixture
def atoms():
    return read_structure(data_file("1f2n.pdb"))


def _victim(folder):
    victim = folder / "victim.txt"
    victim.write_text("the user's file\n")
    return victim


def test_links_at_the_old_temporary_name_are_not_written_through(tmp_path, atoms):
    # the name every earlier build used, predictable from the output and the process id
    victim = _victim(tmp_path)
    output = tmp_path / "out.lod"
    (tmp_path / f".out.lod.{os.getpid()}.partial").symlink_to(victim)
    build_lod_from_atoms(atoms, output, {"name": "1f2n.pdb"}, max_atoms_per_page=8000, jobs=1)
    assert victim.read_text() == "the user's file\n"
    assert LodFile(output).metadata["atoms"] == len(atoms) == 4_730
    assert not list(tmp_path.glob(".out.lod.*.*.partial"))  # nothing of the build left


def test_a_link_at_the_temporary_name_itself_fails_the_build_and_writes_nothing(
        tmp_path, atoms, monkeypatch):
    # an attacker who could guess the name: the file is created only where nothing is
    import preprocess.temporaries

    monkeypatch.setattr(preprocess.temporaries.secrets, "token_hex", lambda n: "0" * 2 * n)
    victim = _victim(tmp_path)
    link = tmp_path / f".out.lod.{os.getpid()}.{'0' * 16}.partial"
    link.symlink_to(victim)
    with pytest.raises(InputError) as error:  # now found before the build, by its probe
        build_lod_from_atoms(atoms, tmp_path / "out.lod", {"name": "1f2n.pdb"},
                             max_atoms_per_page=8000, jobs=1)
    assert str(error.value) == f"{tmp_path / 'out.lod'}: cannot write (File exists)"
    assert victim.read_text() == "the user's file\n"
    assert link.is_symlink()  # the planted link is not ours to remove
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([link.name, victim.name])


def test_temporary_names_differ_between_builds_of_one_process(tmp_path, atoms):
    from preprocess.temporaries import temporary_name

    names = {temporary_name(tmp_path / "out.lod", ".partial").name for _ in range(3)}
    assert len(names) == 3


@pytest.mark.parametrize("text, part", [
    ("1", "1"), ("PAU", "PAU"), ("2/../../../x", "2_x"), ("..", "structure"),
    ("a\\b", "a_b"), ("1 2", "1_2"), (".hidden", "hidden"), ("x" * 300, "x" * 64),
])
def test_file_name_parts_cannot_build_a_path(text, part):
    assert file_name_part(text) == part


def test_structure_stems():
    assert [structure_stem(name) for name in (
        "1sva.cif.gz", "1f2n.BCIF", "3J6R.pdb", "model.v2.cif", "../../x.pdb", "notes")] \
        == ["1sva", "1f2n", "3J6R", "model_v2", "x", "notes"]
    assert default_output_name("1f2n.cif", ESCAPING_ID) == "1f2n-assembly2_x.lod"


def test_an_assembly_id_from_the_file_stays_in_the_cache_folder(tmp_path):
    source = _escaping_structure(tmp_path)
    cache = tmp_path / "cache"
    path = cache_path(cache, source, BuildParameters(ESCAPING_ID), __version__)
    assert path.parent == cache
    assert path.name.startswith("1f2n-assembly2_x-")
    # the id itself, not its safe form, is what the cache key follows
    assert path != cache_path(cache, source, BuildParameters("2_x"), __version__)


@pytest.mark.slow
def test_an_assembly_id_from_the_file_stays_in_the_working_directory(tmp_path):
    source = _escaping_structure(tmp_path)
    work = tmp_path / "a" / "b" / "c" / "work"
    work.mkdir(parents=True)
    before = set(tmp_path.rglob("*"))
    built = subprocess.run(
        [sys.executable, "-m", "preprocess", "build", str(source), "--assembly", ESCAPING_ID,
         "--jobs", "1"], capture_output=True, text=True, cwd=work,
        env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert built.returncode == 0, built.stderr
    written = sorted(str(p.relative_to(tmp_path)) for p in set(tmp_path.rglob("*")) - before)
    assert written == ["a/b/c/work/1f2n-assembly2_x.lod"]
    lod = LodFile(work / "1f2n-assembly2_x.lod")
    assert lod.metadata["assembly"] == ESCAPING_ID
    assert lod.metadata["atoms"] == 4_730  # assembly 2: the icosahedral asymmetric unit


def _escaping_structure(folder):
    """1f2n.cif with assembly 2 (one operator) renamed to :data:`ESCAPING_ID`."""
    text = data_file("1f2n.cif").read_text()
    for old, new in [("\n2 'icosahedral asymmetric unit' ", f"\n{ESCAPING_ID} 'asymmetric unit' "),
                     ("\n2 1                  A,", f"\n{ESCAPING_ID} 1 A,")]:
        assert text.count(old) == 1
        text = text.replace(old, new)
    path = folder / "1f2n.cif"
    path.write_text(text)
    return path


def _special(folder, kind):
    """Something at ``folder/out.lod`` that is not a regular file, and how to tell it is
    still there unchanged."""
    import socket
    import stat

    path = folder / "out.lod"
    if kind == "FIFO":
        os.mkfifo(path)
    elif kind == "socket":
        server = socket.socket(socket.AF_UNIX)
        server.bind(str(path))
        server.close()
    elif kind == "folder":
        path.mkdir()
    elif kind == "link to a device":
        path.symlink_to("/dev/null")
    elif kind == "link to nothing":
        path.symlink_to(folder / "missing.lod")
    return path, os.lstat(path).st_mode, stat.S_IFMT


@pytest.mark.parametrize("kind, problem", [
    ("FIFO", "a FIFO, not a file: choose another output"),
    ("socket", "a socket, not a file: choose another output"),
    ("folder", "a folder, not a file: choose another output"),
    ("link to a device", "a link to /dev/null, which is not a regular file"),
    ("link to nothing", "which does not exist")])
def test_an_output_that_is_not_a_regular_file_is_refused_before_any_work(tmp_path, kind,
                                                                         problem):
    path, mode, kind_of = _special(tmp_path, kind)
    result = run("build", data_file("1f2n.cif"), "-o", path)
    expect_one_line_error(result, f"{path}: ", problem)
    assert "reading" not in result.stderr  # refused before the structure was read
    assert kind_of(os.lstat(path).st_mode) == kind_of(mode)  # still there, not a file
    assert [p.name for p in tmp_path.iterdir()] == ["out.lod"]  # and nothing beside it


def test_the_null_device_stays_a_device(tmp_path):
    import stat

    result = run("build", data_file("1f2n.cif"), "-o", "/dev/null")
    expect_one_line_error(result, "/dev/null: a character device, not a file")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_link_of_ones_own_to_a_file_is_followed_and_kept(tmp_path):
    target = tmp_path / "kept" / "real.lod"
    target.parent.mkdir()
    target.write_bytes(b"an older build")
    link = tmp_path / "out.lod"
    link.symlink_to(target)
    assert run("build", data_file("1f2n.cif"), "-o", link, "--jobs", "1").returncode == 0
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert LodFile(target).metadata["atoms"] == 4_730


def test_a_link_another_user_planted_is_not_followed(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("needs root, to plant a link that another user owns")
    victim = _victim(tmp_path)
    link = tmp_path / "out.lod"
    link.symlink_to(victim)
    os.lchown(link, 65534, 65534)
    expect_one_line_error(run("build", data_file("1f2n.cif"), "-o", link),
                          f"{link}: a link of another user's, which a build does not follow")
    assert victim.read_text() == "the user's file\n"


def test_an_output_folder_that_cannot_be_written_is_refused_before_reading(tmp_path):
    output = tmp_path / "missing" / "out.lod"
    result = run("build", data_file("1sva.cif.gz"), "--assembly", "1", "--flatten",
                 "-o", output)
    expect_one_line_error(result, f"{output}: cannot write (No such file or directory)")
    assert "reading" not in result.stderr and "clustering" not in result.stderr

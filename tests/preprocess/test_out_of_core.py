"""
``build --memory-limit`` (issue 13): atoms read in chunks, the octree divided through files,
pages clustered and written from files give the same file, byte for byte, as the in-memory
build, with the memory of the build bounded by the setting, not by the atom count; bad
settings and failures are one line and leave nothing behind.

The stages that go through files are made to run on small inputs by a small ``in_core_atoms``
(a real limit divides nodes of a million atoms and more in memory) and a small
``ROWS_PER_CHUNK`` (rows per block of the mmCIF reader).
"""

import errno
import tracemalloc

import numpy as np
import pytest

import preprocess.formats.cif_chunks as cif_chunks
import preprocess.outofcore as outofcore
from preprocess.build import (BuildOptions, build_lod, build_lod_from_atoms,
                              build_lod_from_chunks)
from preprocess.errors import InputError
from preprocess.formats.cif_chunks import CIFChunks
from preprocess.lodfile import LodFile
from preprocess.memory import parse_memory_limit
from preprocess.outofcore import _b_factor_table, build_from_chunks, in_core_atoms_for
from preprocess.structure import Atoms, read_structure
from preprocess.synthetic import synthetic_crowd

from cli_run import expect_one_line_error, run
from conftest import data_file

SOURCE = {"name": "test atoms", "path": None, "sha256": None}


@pytest.fixture
def small_blocks(monkeypatch):
    """The mmCIF reader in blocks of 300 rows, so that residues and chunks straddle them."""
    monkeypatch.setattr(cif_chunks, "ROWS_PER_CHUNK", 300)


@pytest.fixture
def divided_sizes(monkeypatch):
    """The size of every node the out-of-core build divides in memory."""
    sizes = []
    divide = outofcore.build_pages

    def recorded(position, max_atoms_per_page):
        sizes.append(len(position))
        return divide(position, max_atoms_per_page)

    monkeypatch.setattr(outofcore, "build_pages", recorded)
    return sizes


@pytest.fixture
def nodes_of(monkeypatch):
    """``build --memory-limit`` dividing nodes of at most the given atoms in memory."""
    def limited(atoms):
        monkeypatch.setattr(outofcore, "in_core_atoms_for", lambda limit, jobs: atoms)
        return 1  # the limit build_lod is given

    return limited


@pytest.mark.slow
@pytest.mark.parametrize("name, pages", [("1f2n.cif", 64), ("1sva.cif.gz", 1024)])
def test_a_file_read_in_chunks_and_divided_through_files_is_byte_identical(
        name, pages, tmp_path, small_blocks, divided_sizes, nodes_of):
    """1f2n (B-factors, entities) and 1sva (gzip): every node of more than 1,000 atoms is
    split through files; the file is the in-memory build's, byte for byte, and nothing
    else is left beside it."""
    path = data_file(name)
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    build_lod(path, in_memory, max_atoms_per_page=pages, jobs=2)
    build_lod(path, out_of_core, max_atoms_per_page=pages, jobs=2, memory_limit=nodes_of(1000))
    assert out_of_core.read_bytes() == in_memory.read_bytes()
    atoms = len(read_structure(path))
    assert max(divided_sizes) <= 1000 and sum(divided_sizes) == atoms
    assert len(divided_sizes) >= atoms // 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["memory.lod", "ooc.lod"]


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["first", "occupancy", "all"])
def test_alternate_locations_across_blocks_are_resolved_as_biotite_does(
        policy, tmp_path, small_blocks, nodes_of):
    """1f2n with second locations for four atoms (test_altloc.py): each policy keeps the
    atoms the in-memory build keeps and stores the same counts."""
    from test_altloc import _cif_with_altlocs

    path = _cif_with_altlocs(tmp_path)
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    build_lod(path, in_memory, altloc=policy, max_atoms_per_page=256, jobs=1)
    build_lod(path, out_of_core, altloc=policy, max_atoms_per_page=256, jobs=1,
              memory_limit=nodes_of(700))
    assert out_of_core.read_bytes() == in_memory.read_bytes()


@pytest.mark.slow
def test_the_command_line_builds_the_same_file_within_a_limit(tmp_path):
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    assert run("build", data_file("1f2n.cif"), "-o", in_memory, "--jobs", "1").returncode == 0
    built = run("build", data_file("1f2n.cif"), "-o", out_of_core, "--jobs", "1",
                "--memory-limit", "1GB")
    assert built.returncode == 0, built.stderr
    assert out_of_core.read_bytes() == in_memory.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["memory.lod", "ooc.lod"]


def _two_models(folder, b_factor=None):
    """1f2n with a model 2, 10 Å along x of model 1, its last 100 B-factors `b_factor`
    where given (fields as in its atom_site loop: 10 x, 14 B-factor, 20 model)."""
    lines = data_file("1f2n.cif").read_text().splitlines()
    rows = [i for i, line in enumerate(lines) if line.startswith(("ATOM", "HETATM"))]
    second = []
    for number, line in enumerate(lines[i] for i in rows):
        fields = line.split()
        fields[10] = f"{float(fields[10]) + 10:.3f}"
        if b_factor is not None and number >= len(rows) - 100:
            fields[14] = b_factor
        fields[20] = "2"
        second.append(" ".join(fields))
    path = folder / "two-models.cif"
    path.write_text("\n".join(lines[:rows[-1] + 1] + second + lines[rows[-1] + 1:]) + "\n")
    return path


@pytest.mark.slow
def test_a_second_model_is_read_as_biotite_numbers_models(tmp_path, small_blocks):
    """Model 2 is the second in the file; model 3 is not there."""
    path = _two_models(tmp_path)
    chunks = list(CIFChunks(path, model=2).chunks())
    position = np.concatenate([chunk.position for chunk in chunks])
    assert np.array_equal(position, read_structure(path, model=2).position)
    assert np.allclose(position[:, 0], read_structure(path).position[:, 0] + 10, atol=1e-3)
    with pytest.raises(InputError, match="no model 3 \\(the file has 2\\)"):
        list(CIFChunks(path, model=3).chunks())


@pytest.mark.slow
def test_b_factors_missing_in_another_model_leave_them_out_as_in_memory(
        tmp_path, small_blocks, nodes_of):
    """Model 2's last 100 rows without B-factors ('?'): model 1 is stored without them
    both ways (biotite asks every row), although the blocks that hold its rows all have
    them."""
    path = _two_models(tmp_path, b_factor="?")
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    build_lod(path, in_memory, max_atoms_per_page=1024, jobs=1)
    build_lod(path, out_of_core, max_atoms_per_page=1024, jobs=1, memory_limit=nodes_of(2000))
    assert out_of_core.read_bytes() == in_memory.read_bytes()
    assert "b_factor" not in LodFile(out_of_core).metadata


@pytest.mark.slow
def test_a_crowd_in_chunks_is_the_crowd_in_memory(tmp_path, divided_sizes):
    """A crowd of 3 small capsids, each a chunk with chain names of its own."""
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    build_lod_from_chunks(synthetic_crowd(3, residues_per_chain=12), in_memory, SOURCE,
                          max_atoms_per_page=512, jobs=2)
    build_from_chunks(synthetic_crowd(3, residues_per_chain=12), out_of_core, SOURCE, 2000,
                      BuildOptions(max_atoms_per_page=512, jobs=2))
    assert out_of_core.read_bytes() == in_memory.read_bytes()
    assert max(divided_sizes) <= 2000


@pytest.mark.slow
def test_coincident_atoms_beyond_a_node_are_cut_into_runs_as_in_memory(tmp_path):
    """5,000 atoms at one place among 2,000 others: the node of the 5,000 is larger than
    the 1,000 divided in memory and is cut into equal runs of pages from its file."""
    rng = np.random.default_rng(3)
    position = np.concatenate([np.full((5000, 3), 7.0), rng.normal(scale=20, size=(2000, 3))])
    atoms = Atoms(position.astype(np.float32), np.full(7000, 1.7, np.float32),
                  np.zeros(7000, np.uint8), np.zeros(7000, np.uint32),
                  np.arange(7000, dtype=np.int32), ("C",), ("A",))
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    build_lod_from_atoms(atoms, in_memory, SOURCE, max_atoms_per_page=300, jobs=1)
    chunks = (atoms.take(slice(start, start + 900)) for start in range(0, 7000, 900))
    build_from_chunks(chunks, out_of_core, SOURCE, 1000,
                      BuildOptions(max_atoms_per_page=300, jobs=1))
    assert out_of_core.read_bytes() == in_memory.read_bytes()


@pytest.mark.slow
def test_a_cluster_on_dask_builds_the_same_file_out_of_core(tmp_path):
    in_memory, out_of_core = tmp_path / "memory.lod", tmp_path / "ooc.lod"
    build_lod_from_chunks(synthetic_crowd(1, residues_per_chain=12), in_memory, SOURCE,
                          max_atoms_per_page=512, jobs=2)
    build_from_chunks(synthetic_crowd(1, residues_per_chain=12), out_of_core, SOURCE, 1500,
                      BuildOptions(max_atoms_per_page=512, jobs=2, scheduler="local"))
    assert out_of_core.read_bytes() == in_memory.read_bytes()


def _peak_traced_bytes(build):
    tracemalloc.start()
    try:
        build()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_peak_memory_follows_the_setting_not_the_atoms(tmp_path):
    """numpy's allocations (tracemalloc) while building crowds of 4 and 12 small capsids
    (54,000 and 162,000 atoms) in one process: in memory, the peak grows with the atoms;
    out of core, with nodes of at most 6,000 atoms divided in memory, it stays within
    what such a node and one capsid take, whatever the crowd."""
    def in_memory(capsids):
        return _peak_traced_bytes(lambda: build_lod_from_chunks(
            synthetic_crowd(capsids, residues_per_chain=10), tmp_path / f"m{capsids}.lod",
            SOURCE, max_atoms_per_page=2048, jobs=1))

    def out_of_core(capsids):
        return _peak_traced_bytes(lambda: build_from_chunks(
            synthetic_crowd(capsids, residues_per_chain=10), tmp_path / f"o{capsids}.lod",
            SOURCE, 6000, BuildOptions(max_atoms_per_page=2048, jobs=1)))

    small, large = out_of_core(4), out_of_core(12)
    capsid = len(next(synthetic_crowd(1, residues_per_chain=10)))
    bound = 6000 * outofcore.IN_CORE_BYTES_PER_ATOM + capsid * 200
    assert large <= bound, (large, bound)
    assert large < 1.3 * small
    assert in_memory(12) > 2.5 * in_memory(4)
    assert in_memory(12) > 2 * large


def test_b_factor_percentiles_are_numpys(tmp_path):
    """The two-pass order statistics give numpy.percentile's value, bit for bit, for sizes
    where the percentile falls on a value and between two, with repeated and negative
    values."""
    rng = np.random.default_rng(11)
    for size in (1, 2, 3, 20, 21, 999, 100_001):
        values = np.round(rng.normal(30, 40, size), 1).astype(np.float32)
        path = tmp_path / f"b{size}"
        values.tofile(path)
        table = _b_factor_table(path, size)
        p5, p95 = np.percentile(values, [5, 95])
        assert (table["p5"], table["p95"]) == (float(p5), float(p95)), size
        assert (table["min"], table["max"]) == (float(values.min()), float(values.max()))


def test_memory_sizes_are_read_as_users_write_them():
    assert parse_memory_limit("4GB") == 4 * 10**9
    assert parse_memory_limit("512 MiB") == 512 * 2**20
    assert parse_memory_limit("2.5e9") == 2_500_000_000
    for bad in ("", "4XB", "-1GB", "GB", "0"):
        with pytest.raises(InputError, match="not a memory size"):
            parse_memory_limit(bad)
    # 4 GB with 2 workers: the base and the workers' share first, then 160 B per atom
    assert in_core_atoms_for(4 * 10**9, 2) == (4 * 10**9 - 400 * 10**6) // 160
    with pytest.raises(InputError, match="too small for a build with --jobs 8"):
        in_core_atoms_for(10**9, 8)


@pytest.mark.slow
@pytest.mark.parametrize("arguments, problem", [
    (["--memory-limit", "4XB"], "--memory-limit 4XB: not a memory size"),
    (["--memory-limit", "300MB"], "too small for a build with --jobs 2"),
    (["--memory-limit", "4GB", "--assembly", "1"], "--memory-limit builds the deposited model"),
])
def test_bad_settings_are_one_line_and_write_nothing(arguments, problem, tmp_path):
    result = run("build", data_file("1f2n.cif"), "-o", tmp_path / "out.lod", "--jobs", "2",
                 *arguments)
    expect_one_line_error(result, problem)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("name, format", [("1f2n.pdb", "PDB"), ("1f2n.bcif", "BinaryCIF")])
def test_formats_without_a_chunked_reader_are_refused(name, format, tmp_path):
    result = run("build", data_file(name), "-o", tmp_path / "out.lod", "--memory-limit", "4GB")
    expect_one_line_error(result, name, f"reads mmCIF files (.cif, .mmcif, optionally .gz) in "
                          f"chunks, not {format}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_rows_that_are_not_one_per_line_are_one_line(tmp_path):
    lines = data_file("1f2n.cif").read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if line.startswith("ATOM"))
    fields = lines[row].split()
    fields[3] = "'C A'"  # an atom name with a space inside its quotes
    lines[row] = " ".join(fields)
    path = tmp_path / "quoted.cif"
    path.write_text("\n".join(lines) + "\n")
    result = run("build", path, "-o", tmp_path / "out.lod", "--memory-limit", "4GB")
    expect_one_line_error(result, "quoted.cif: atom_site rows near row 1 are not one per "
                          "line of values without spaces")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["quoted.cif"]


@pytest.mark.parametrize("failure, message", [
    (InputError("crowd.cif: damaged after 2 chunks"), "crowd.cif: damaged after 2 chunks"),
    (OSError(errno.ENOSPC, "No space left on device", "atoms"),
     "out.lod: out-of-core build stopped: No space left on device (atoms)"),
])
def test_a_build_that_fails_midway_leaves_nothing_and_stale_spills_go(failure, message,
                                                                     tmp_path):
    """A chunk source that fails after two chunks were spilled (bad input, or a full disk:
    one line, not a traceback): no output and no spill folder; and a spill folder that a
    killed build left (its process gone: no pid is above 2^22) is removed by the next."""
    output = tmp_path / "out.lod"
    stale = tmp_path / f".out.lod.{2**22 + 17}.0123456789abcdef.spill"
    stale.mkdir()
    (stale / "atoms").write_bytes(b"x" * 100)

    def failing():
        chunks = synthetic_crowd(3, residues_per_chain=5)
        yield next(chunks)
        yield next(chunks)
        raise failure

    with pytest.raises(InputError) as raised:
        build_from_chunks(failing(), output, SOURCE, 2000, BuildOptions(jobs=1))
    assert str(raised.value).endswith(message) and "\n" not in str(raised.value)
    assert list(tmp_path.iterdir()) == []


def test_a_crowd_of_no_capsids_is_one_line(tmp_path):
    result = run("crowd", "--capsids", "0", "-o", tmp_path / "crowd.lod")
    expect_one_line_error(result, "--capsids must be at least 1 (got 0)")
